"""The 2D TV prox: kernels = twins, an honest gap certificate, exact TV flows of calibrable sets."""

import numpy as np
import pytest

from davinci_fluids.prox import _tv2d_kernel as K
from davinci_fluids.prox import _tv2d_reference as R
from davinci_fluids.prox.tv2d import _reference_problem, _Setup, tv2d

SCHEMES = ["upwind", "sym4", "iso"]


# --------------------------------------------------------------------------- helpers
def cell_average(indicator, n, half_width=1.0, sub=6):
    """Cell averages of an indicator on the square [-L, L]² cut into n×n cells."""
    h = 2.0 * half_width / n
    off = (np.arange(sub) + 0.5) / sub * h
    x = (-half_width + np.arange(n) * h)[:, None] + off[None, :]
    x = x.ravel()
    vals = indicator(x[:, None], x[None, :]).astype(float)
    return vals.reshape(n, sub, n, sub).mean(axis=(1, 3))


def centres(n, half_width=1.0):
    h = 2.0 * half_width / n
    x = -half_width + (np.arange(n) + 0.5) * h
    return np.meshgrid(x, x, indexing="ij")


def random_setup(rng, scheme, walls):
    n0, n1 = rng.integers(3, 9, size=2)
    w = rng.normal(size=(n0, n1))
    lam = rng.uniform(0.0, 1.5, size=(n0, n1))
    mass = rng.uniform(0.5, 2.0, size=(n0, n1))
    mask = rng.random((n0, n1)) < 0.8
    mask[0, 0] = True
    kw = {}
    if walls:
        kw = dict(wall_weight=rng.uniform(0, 1, (n0, n1)), wall_value=rng.normal(size=(n0, n1)))
    s = _Setup(w, lam, mass, mask, kw.get("wall_weight"), kw.get("wall_value"), scheme)
    return s, _reference_problem(s)


def feasible_dual(rng, s, prob):
    q = rng.normal(size=(s.ndual, *s.shape))
    return s.sanitize_dual(q)


# --------------------------------------------------------------------------- kernel = twin
@pytest.mark.parametrize("walls", [False, True])
@pytest.mark.parametrize("scheme", SCHEMES)
def test_kernels_equal_their_twins(scheme, walls):
    rng = np.random.default_rng(hash((scheme, walls)) % 2**32)
    for _ in range(20):
        s, prob = random_setup(rng, scheme, walls)
        q = feasible_dual(rng, s, prob)
        q_old = feasible_dual(rng, s, prob)
        # adjoint
        z = np.empty(s.shape)
        K.adjoint(s.code, q, s.inside, s.fx, s.fy, s.walls, z)
        np.testing.assert_allclose(z, R.apply_KT(prob, q), atol=1e-13)
        # gap terms at a random primal
        u = rng.normal(size=s.shape) * s.inside
        ax, ay = np.zeros(s.shape), np.zeros(s.shape)
        K.face_differences(u, s.fx, s.fy, ax, ay)
        rax, ray = R.face_differences(u, prob.fx, prob.fy)
        np.testing.assert_allclose(ax, rax, atol=1e-14)
        np.testing.assert_allclose(ay, ray, atol=1e-14)
        got = K.gap_terms(s.code, ax, ay, u, s.w, s.mass, s.inside, s.radius, q, s.walls, s.cw,
                          s.vw)  # fmt: skip
        np.testing.assert_allclose(got, R.gap_terms(prob, u, q), rtol=1e-12, atol=1e-12)
        # a few FISTA iterations (with restarts) from a random start
        z_old = R.apply_KT(prob, q_old)
        tau = 1.0 / s.lipschitz
        kq, kqo, kz, kzo = q.copy(), q_old.copy(), z.copy(), z_old.copy()
        ax, ay = np.zeros(s.shape), np.zeros(s.shape)
        t, kq, kqo, kz, kzo = K.fista(s.code, s.w, s.mass, s.inside, s.fx, s.fy, s.radius,
                                      s.walls, s.cw, s.vw, kq, kqo, kz, kzo, np.empty(s.shape),
                                      ax, ay, tau, 1.7, 4)  # fmt: skip
        rq, rqo, rz, rzo, rt = q, q_old, z, z_old, 1.7
        for _ in range(4):
            t_new = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * rt * rt))
            beta = (rt - 1.0) / t_new
            q_new, z_new, restart = R.fista_step(prob, rq, rqo, rz, rzo, beta, tau)
            rqo, rzo, rq, rz = rq, rz, q_new, z_new
            rt = 1.0 if restart > 0 else t_new
        assert t == rt
        np.testing.assert_allclose(kq, rq, atol=1e-12)
        np.testing.assert_allclose(kz, rz, atol=1e-12)


def test_reference_solver_loop_matches_tv2d():
    """The NumPy solver (twin of the whole loop) and tv2d reach the same minimiser."""
    rng = np.random.default_rng(4)
    w = rng.normal(size=(7, 6))
    lam = rng.uniform(0, 1, (7, 6))
    mass = rng.uniform(0.5, 2, (7, 6))
    mask = rng.random((7, 6)) < 0.85
    ww, vw = rng.uniform(0, 1, (7, 6)), rng.normal(size=(7, 6))
    u, info = tv2d(w, lam, mass=mass, mask=mask, wall_weight=ww, wall_value=vw, tol=1e-11)
    assert info.converged
    prob = _reference_problem(_Setup(w, lam, mass, mask, ww, vw, "upwind"))
    u_ref, _, rel, _ = R.solve_reference(prob, tol=1e-11)
    assert rel <= 1e-11
    np.testing.assert_allclose(u[mask], u_ref[mask], atol=1e-5)


# --------------------------------------------------------------------------- certificate
@pytest.mark.parametrize("scheme", SCHEMES)
def test_gap_certificate_is_honest(scheme):
    """Weak duality checked independently, and against a long Chambolle–Pock run."""
    rng = np.random.default_rng(17)
    n = 6
    w = rng.normal(size=(n, n))
    lam = rng.uniform(0.1, 1.0, (n, n))
    mass = rng.uniform(0.5, 2.0, (n, n))
    mask = np.ones((n, n), bool)
    mask[0, :2] = False
    u, info = tv2d(w, lam, mass=mass, mask=mask, wall_weight=0.3, wall_value=0.5, tol=1e-7,
                   scheme=scheme)  # fmt: skip
    assert info.converged and info.gap <= 1e-7
    s = _Setup(w, lam, mass, mask, 0.3, 0.5, scheme)
    prob = _reference_problem(s)
    q = info.dual
    # q feasible: projecting it changes nothing
    np.testing.assert_allclose(R.project_all(prob, q), q, atol=1e-14)
    # primal and dual objectives evaluated from their definitions
    ui = np.where(mask, u, 0.0)
    primal = 0.5 * np.sum((mass * (ui - w) ** 2)[mask]) + R.tv_value(prob, ui)
    kt = R.apply_KT(prob, q)
    b = np.concatenate([np.zeros((s.ncomp, n, n)), np.broadcast_to(s.vw, (4, n, n)) * (s.cw > 0)])
    dual = np.sum((w * kt)[mask]) - 0.5 * np.sum((kt**2 / mass)[mask]) - np.sum(b * q)
    assert primal - dual == pytest.approx(info.gap_abs, rel=1e-6, abs=1e-13)
    assert primal == pytest.approx(info.primal, rel=1e-12)
    # brute force: a different algorithm (accelerated Chambolle–Pock), with its own certificate
    u_cp, q_cp, rel_cp, _ = R.solve_chambolle_pock(prob, tol=1e-9, max_iter=5000, check_every=50)
    primal_cp = 0.5 * np.sum((mass * (u_cp - w) ** 2)[mask]) + R.tv_value(prob, u_cp)
    kt_cp = R.apply_KT(prob, q_cp)
    dual_cp = np.sum((w * kt_cp)[mask]) - 0.5 * np.sum((kt_cp**2 / mass)[mask]) - np.sum(b * q_cp)
    assert primal_cp >= dual - 1e-12  # nothing beats tv2d's certified lower bound
    assert primal >= dual_cp - 1e-12  # and tv2d's answer does not beat CP's
    assert primal - primal_cp <= info.gap_abs + (primal_cp - dual_cp) + 1e-12
    # random primal points never go below the certified lower bound
    for _ in range(200):
        v = np.where(mask, ui + rng.normal(size=(n, n)) * rng.choice([1e-6, 1e-3, 0.1]), 0.0)
        assert 0.5 * np.sum((mass * (v - w) ** 2)[mask]) + R.tv_value(prob, v) >= dual - 1e-12
    # strong convexity: ½‖u − u_cp‖²_M ≤ gap(u) + gap(u_cp)
    assert (
        0.5 * np.sum((mass * (ui - u_cp) ** 2)[mask])
        <= 2 * (info.gap_abs + primal_cp - dual_cp) + 1e-12
    )


# --------------------------------------------------------------------------- exact TV flows
def disc_in_disc(n, t=0.05, r_in=0.4, r_out=0.9, **kw):
    """Indicator of a disc inside a circular duct with free walls: an exact two-plug solution.

    Both the disc (Per/|C| = 2/R) and the annulus around it (flux 2πR t spread over its area,
    radially calibrable) stay flat: heights 1 − 2t/R and 2Rt/(R_out² − R²).
    """
    h = 2.0 / n
    chi = cell_average(lambda x, y: x * x + y * y <= r_in**2, n)
    X, Y = centres(n)
    mask = X**2 + Y**2 <= r_out**2
    w = np.where(mask, chi, 0.0)
    u, info = tv2d(w, t / h, mask=mask, **kw)
    a = 1.0 - 2.0 * t / r_in
    b = 2.0 * r_in * t / (r_out**2 - r_in**2)
    exact = np.where(mask, a * chi + b * (1 - chi), 0.0)
    l1 = np.sum(np.abs(u - exact)[mask]) * h * h / (np.pi * r_in**2)
    return u, info, l1, abs(u[n // 2, n // 2] - a)


def test_disc_is_calibrable_error_shrinks_under_refinement():
    errors = []
    for n in (24, 48, 96):
        _, info, l1, height = disc_in_disc(n, tol=1e-6)
        assert info.converged
        errors.append((l1, height))
    l1 = np.array([e[0] for e in errors])
    orders = np.log2(l1[:-1] / l1[1:])
    print("disc L1 errors", l1, "orders", orders)
    assert np.all(np.diff(l1) < 0)
    assert l1[-1] < 0.02
    assert errors[-1][1] < 0.01  # plateau height within 1 % of 1 − 2t/R


def test_rounded_square_is_calibrable_with_mass_weights():
    """A square of side a with corners rounded to radius a/3 ≥ a/(2+√π) is calibrable.

    Convex sets are calibrable iff their curvature ≤ Per/|C| (Alter–Caselles–Chambolle); here
    1/r = 3/a ≤ Per/|C|.  With uniform density ρ its plateau drops at rate Per/(ρ|C|).
    """
    side, r, t, rho = 0.8, 0.8 / 3, 0.04, 2.0
    area = side**2 - (4 - np.pi) * r**2
    per = 4 * side - (8 - 2 * np.pi) * r
    assert 1 / r <= per / area
    exact = 1.0 - t * per / (rho * area)
    c = side / 2 - r

    def shape(x, y):
        dx = np.maximum(np.abs(x) - c, 0)
        dy = np.maximum(np.abs(y) - c, 0)
        return (np.abs(x) <= side / 2) & (np.abs(y) <= side / 2) & (dx * dx + dy * dy <= r * r)

    errs = []
    for n in (24, 96):
        h = 2.0 / n
        w = cell_average(shape, n)
        u, info = tv2d(w, t * h, mass=rho * h * h, tol=1e-6)  # physical scaling m = ρh², λ = th
        assert info.converged
        errs.append(abs(u[n // 2, n // 2] - exact))
        # a plug: the centre region is exactly uniform after the polish
        if info.polished:
            core = u[n // 2 - 3 : n // 2 + 3, n // 2 - 3 : n // 2 + 3]
            assert np.unique(core).size == 1
    print("rounded square plateau errors", errs, "order", np.log2(errs[0] / errs[1]) / 2)
    # the error oscillates with the digitisation of the shape (docs/tv2d.md); over a factor 4
    # in h it falls clearly
    assert errs[1] < 0.5 * errs[0]
    assert errs[1] < 5e-3


def test_square_corners_round_off():
    """A square is not calibrable: its plateau (the Cheeger set) drops at (2+√π)/a, corners lower."""
    n, side, t = 48, 0.8, 0.04
    h = 2.0 / n
    w = cell_average(lambda x, y: (np.abs(x) <= side / 2) & (np.abs(y) <= side / 2), n)
    u, info = tv2d(w, t / h, tol=1e-6)
    assert info.converged
    plateau = 1 - t * (2 + np.sqrt(np.pi)) / side
    assert abs(u.max() - plateau) < 0.02
    k = int(round((1 - side / 2) / h))  # first cell inside the square
    assert u[k, k] < u[n // 2, k] < u[n // 2, n // 2] + 1e-12


# --------------------------------------------------------------------------- masks and walls
def test_mask_outside_untouched_and_free_walls_conserve_mass():
    rng = np.random.default_rng(8)
    w = rng.normal(size=(12, 10))
    mass = rng.uniform(0.5, 2, (12, 10))
    X, Y = np.meshgrid(np.arange(12), np.arange(10), indexing="ij")
    mask = (X - 5.5) ** 2 + (Y - 4.5) ** 2 <= 20
    u, info = tv2d(w, 0.7, mass=mass, mask=mask, tol=1e-10)
    assert info.converged
    np.testing.assert_array_equal(u[~mask], w[~mask])
    assert np.sum((mass * u)[mask]) == pytest.approx(np.sum((mass * w)[mask]), abs=1e-9)


def test_disconnected_mask_components_are_independent():
    rng = np.random.default_rng(9)
    w = rng.normal(size=(9, 9))
    left = np.zeros((9, 9), bool)
    left[:, :4] = True
    right = np.zeros((9, 9), bool)
    right[:, 5:] = True
    u, _ = tv2d(w, 0.5, mask=left | right, tol=1e-11)
    ul, _ = tv2d(w, 0.5, mask=left, tol=1e-11)
    ur, _ = tv2d(w, 0.5, mask=right, tol=1e-11)
    np.testing.assert_allclose(u[left], ul[left], atol=1e-5)
    np.testing.assert_allclose(u[right], ur[right], atol=1e-5)


def test_strong_frictional_wall_holds_the_fluid_exactly():
    """Capacity beyond the fluid's momentum: everything jams at the wall velocity, exactly."""
    rng = np.random.default_rng(10)
    w = 0.3 + 0.1 * rng.normal(size=(8, 8))
    u, info = tv2d(w, 10.0, wall_weight=10.0, wall_value=0.25, tol=1e-9)
    assert info.converged and info.polished
    np.testing.assert_array_equal(u, np.full((8, 8), 0.25))


def test_scalar_and_field_weights_agree():
    rng = np.random.default_rng(12)
    w = rng.normal(size=(10, 7))
    a, _ = tv2d(w, 0.4, tol=1e-10, polish=False)
    b, _ = tv2d(w, np.full((10, 7), 0.4), mass=np.ones((10, 7)), tol=1e-10, polish=False)
    np.testing.assert_array_equal(a, b)


# --------------------------------------------------------------------------- solver behaviour
def test_warm_start_reduces_iterations():
    n = 32
    h = 2.0 / n
    w = cell_average(lambda x, y: x * x + y * y <= 0.25, n)
    u, info = tv2d(w, 0.05 / h, tol=1e-8)
    X, _ = centres(n)
    w2 = w + 1e-4 * np.sin(3 * X)  # the next time step of a slowly changing flow
    _, warm = tv2d(w2, 0.05 / h, tol=1e-8, dual0=info.dual)
    _, cold = tv2d(w2, 0.05 / h, tol=1e-8)
    assert warm.converged and cold.converged
    assert warm.iterations < 0.75 * cold.iterations


def test_non_convergence_is_reported():
    n = 24
    w = cell_average(lambda x, y: x * x + y * y <= 0.25, n)
    u, info = tv2d(w, 2.0, tol=1e-12, max_iter=20)
    assert not info.converged
    assert "max_iter" in info.message and info.gap > 1e-12
    assert not info.polished
    u, info = tv2d(w, 2.0, tol=1e-19, max_iter=10**6)
    assert not info.converged
    assert "stagnates" in info.message


def test_plugs_are_exactly_uniform_after_polish():
    u, info, _, _ = disc_in_disc(32, tol=1e-9)
    assert info.converged and info.polished and info.n_plugs >= 2
    centre = info.plug_labels[16, 16]
    inner = info.plug_labels == centre
    assert np.unique(u[inner]).size == 1
    assert inner.sum() > 50


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(w=np.full((3, 3), np.nan), lam=1.0), "w must be finite"),
        (dict(w=np.zeros(4), lam=1.0), "2D"),
        (dict(w=np.zeros((3, 3)), lam=-1.0), "lam must be >= 0"),
        (dict(w=np.zeros((3, 3)), lam=np.ones((2, 3))), "lam must be"),
        (dict(w=np.zeros((3, 3)), lam=1.0, mass=0.0), "mass must be > 0"),
        (dict(w=np.zeros((3, 3)), lam=1.0, mask=np.zeros((3, 3), bool)), "no cells"),
        (dict(w=np.zeros((3, 3)), lam=1.0, tol=0.0), "tol"),
        (dict(w=np.zeros((3, 3)), lam=1.0, scheme="condat"), "scheme"),
        (dict(w=np.zeros((3, 3)), lam=1.0, dual0=np.zeros((2, 3, 3))), "dual0"),
    ],
)
def test_bad_input_is_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        tv2d(**kwargs)
