"""The 2D TV prox: kernels = twins, an honest gap certificate, exact TV flows of calibrable sets."""

import numpy as np
import pytest
from seeds import stable_seed
from tv2d_cases import cell_average, centres, disc_in_disc

from davinci_fluids.prox import _tv2d_kernel as K
from davinci_fluids.prox import _tv2d_reference as R
from davinci_fluids.prox.tv2d import _reference_problem, _Setup, tv2d

pytestmark = pytest.mark.exact

SCHEMES = ["upwind", "sym4", "iso"]


# --------------------------------------------------------------------------- helpers
def random_setup(rng, scheme, walls, periodic=(False, False)):
    n0, n1 = rng.integers(1, 9, size=2) if any(periodic) else rng.integers(3, 9, size=2)
    w = rng.normal(size=(n0, n1))
    lam = rng.uniform(0.0, 1.5, size=(n0, n1))
    mass = rng.uniform(0.5, 2.0, size=(n0, n1))
    mask = rng.random((n0, n1)) < 0.8
    mask[0, 0] = True
    kw = {}
    if walls:
        kw = dict(wall_weight=rng.uniform(0, 1, (n0, n1)), wall_value=rng.normal(size=(n0, n1)))
    s = _Setup(w, lam, mass, mask, kw.get("wall_weight"), kw.get("wall_value"), scheme, periodic)
    return s, _reference_problem(s)


def feasible_dual(rng, s, prob):
    q = rng.normal(size=(s.ndual, *s.shape))
    return s.sanitize_dual(q)


# --------------------------------------------------------------------------- kernel = twin
PERIODIC = [(False, False), (True, False), (False, True), (True, True)]


@pytest.mark.parametrize("periodic", PERIODIC)
@pytest.mark.parametrize("walls", [False, True])
@pytest.mark.parametrize("scheme", SCHEMES)
def test_kernels_equal_their_twins(scheme, walls, periodic):
    rng = np.random.default_rng(stable_seed((scheme, walls, periodic)))
    for _ in range(10):
        s, prob = random_setup(rng, scheme, walls, periodic)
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


@pytest.mark.parametrize("periodic", PERIODIC)
@pytest.mark.parametrize("walls", [False, True])
def test_fused_upwind_kernels_equal_their_twins(walls, periodic):
    """The two-pass upwind iteration and its gap kernel against ``fista_step``/``gap_terms``."""
    rng = np.random.default_rng(stable_seed((walls, periodic, "fused")))
    for _ in range(15):
        s, prob = random_setup(rng, "upwind", walls, periodic)
        q = feasible_dual(rng, s, prob)
        q_old = feasible_dual(rng, s, prob)
        # gap at a random primal (0 outside, as the solver keeps it)
        u = rng.normal(size=s.shape) * s.inside
        got = K.upwind_gap(u, s.w, s.mass, s.radius, s.fx, s.fy, q, s.walls, s.cw, s.vw, s.span)
        np.testing.assert_allclose(got, R.gap_terms(prob, u, q), rtol=1e-12, atol=1e-12)
        # update pass: u(q) and the extrapolated primal
        z, z_old = R.apply_KT(prob, q), R.apply_KT(prob, q_old)
        uq = np.where(s.inside_bool, s.w - z_old / s.mass, 0.0)  # u(q_old)
        uy = np.zeros(s.shape)
        K.upwind_update(q, s.w, s.mass, uq, uy, 0.3, s.walls, s.span)
        u_q = (prob.w - z / prob.mass) * prob.inside
        np.testing.assert_allclose(uq, u_q, atol=1e-12)
        zy = z + 0.3 * (z - z_old)
        np.testing.assert_allclose(uy, (prob.w - zy / prob.mass) * prob.inside, atol=1e-12)
        # 5 iterations with restarts from (q, q_old) and momentum t = 1.7
        tau = 1.0 / s.lipschitz
        t0 = 1.7
        beta0 = (t0 - 1.0) / (0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t0 * t0)))
        uq = np.where(s.inside_bool, s.w - z_old / s.mass, 0.0)
        K.upwind_update(q, s.w, s.mass, uq, uy, beta0, s.walls, s.span)
        kq, kqo = q.copy(), q_old.copy()
        t, beta, kq, kqo = K.fista_upwind(s.w, s.mass, s.radius, s.fx, s.fy, s.walls, s.cw,
                                          s.vw, s.span, kq, kqo, uq, uy, tau, t0, beta0,
                                          5)  # fmt: skip
        rq, rqo, rz, rzo, rt = q, q_old, z, z_old, t0
        for _ in range(5):
            t_new = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * rt * rt))
            b = (rt - 1.0) / t_new
            q_new, z_new, restart = R.fista_step(prob, rq, rqo, rz, rzo, b, tau)
            rqo, rzo, rq, rz = rq, rz, q_new, z_new
            rt = 1.0 if restart > 0 else t_new
        assert t == pytest.approx(rt, rel=1e-14)
        np.testing.assert_allclose(kq, rq, atol=1e-11)
        np.testing.assert_allclose(kqo, rqo, atol=1e-11)
        np.testing.assert_allclose(uq, (prob.w - rz / prob.mass) * prob.inside, atol=1e-11)


@pytest.mark.parametrize("periodic", PERIODIC)
@pytest.mark.parametrize("walls", [False, True])
def test_fused_iso_kernels_equal_their_twins(walls, periodic):
    """The one-pass iso iteration and its gap kernel against ``fista_step``/``gap_terms``,
    with the rows cut into one chunk and into several (the threaded build's layout)."""
    rng = np.random.default_rng(stable_seed((walls, periodic, "fused iso")))
    for trial in range(15):
        s, prob = random_setup(rng, "iso", walls, periodic)
        n0 = s.shape[0]
        if trial % 2:  # random chunks, single rows included
            cuts = rng.choice(np.arange(1, n0), size=min(n0 - 1, 3), replace=False)
            chunks = np.unique(np.concatenate([[0, n0], cuts])).astype(np.int64)
        else:
            chunks = np.array([0, n0], dtype=np.int64)
        q = feasible_dual(rng, s, prob)
        q_old = feasible_dual(rng, s, prob)
        # gap at a random primal (0 outside, as the solver keeps it)
        u = rng.normal(size=s.shape) * s.inside
        got = K.iso_gap(u, s.w, s.mass, s.radius, s.fx, s.fy, q, s.walls, s.cw, s.vw, s.span)
        np.testing.assert_allclose(got, R.gap_terms(prob, u, q), rtol=1e-12, atol=1e-12)
        # u(q)
        z, z_old = R.apply_KT(prob, q), R.apply_KT(prob, q_old)
        ua, ub = np.zeros(s.shape), np.zeros(s.shape)
        K.iso_primal(q, s.w, s.mass, s.walls, s.span, ua)
        K.iso_primal(q_old, s.w, s.mass, s.walls, s.span, ub)
        np.testing.assert_allclose(ua, (prob.w - z / prob.mass) * prob.inside, atol=1e-12)
        # one pass, then 5 iterations with restarts from (q, q_old) and momentum t = 1.7
        tau = 1.0 / s.lipschitz
        t0 = 1.7
        f = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t0 * t0))
        beta0 = (t0 - 1.0) / f
        kq, kqo, kua, kub = q.copy(), q_old.copy(), ua.copy(), ub.copy()
        restart = K.iso_step(kua, kub, kq, kqo, s.w, s.mass, s.radius, s.fx, s.fy, s.walls, s.cw,
                             s.vw, s.span, chunks, beta0, tau)  # fmt: skip
        q1, z1, r1 = R.fista_step(prob, q, q_old, z, z_old, beta0, tau)
        assert restart == pytest.approx(r1, rel=1e-10, abs=1e-12)
        np.testing.assert_allclose(kqo, q1, atol=1e-12)
        np.testing.assert_allclose(kub, (prob.w - z1 / prob.mass) * prob.inside, atol=1e-12)
        np.testing.assert_array_equal(kq, q)  # q and u(q) are read only
        np.testing.assert_array_equal(kua, ua)
        kq, kqo, kua, kub = q.copy(), q_old.copy(), ua.copy(), ub.copy()
        t, beta, kq, kqo, kua, kub = K.fista_iso(s.w, s.mass, s.radius, s.fx, s.fy, s.walls,
                                                 s.cw, s.vw, s.span, chunks, kq, kqo, kua, kub,
                                                 tau, t0, beta0, 5)  # fmt: skip
        rq, rqo, rz, rzo, rt = q, q_old, z, z_old, t0
        for _ in range(5):
            t_new = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * rt * rt))
            b = (rt - 1.0) / t_new
            q_new, z_new, restart = R.fista_step(prob, rq, rqo, rz, rzo, b, tau)
            rqo, rzo, rq, rz = rq, rz, q_new, z_new
            rt = 1.0 if restart > 0 else t_new
        assert t == pytest.approx(rt, rel=1e-14)
        assert beta == pytest.approx((rt - 1.0) / (0.5 * (1.0 + np.sqrt(1.0 + 4.0 * rt * rt))))
        np.testing.assert_allclose(kq, rq, atol=1e-11)
        np.testing.assert_allclose(kqo, rqo, atol=1e-11)
        np.testing.assert_allclose(kua, (prob.w - rz / prob.mass) * prob.inside, atol=1e-11)
        np.testing.assert_allclose(kub, (prob.w - rzo / prob.mass) * prob.inside, atol=1e-11)


@pytest.mark.parametrize("periodic", PERIODIC)
def test_label_regions_equals_its_twin(periodic):
    rng = np.random.default_rng(stable_seed(periodic))
    for _ in range(20):
        s, prob = random_setup(rng, "upwind", False, periodic)
        u = np.round(rng.normal(size=s.shape), 1) * s.inside
        for delta in (0.0, 0.1, 0.5):
            labels = np.empty(s.shape, dtype=np.int64)
            k = K.label_regions(u, s.inside, s.fx, s.fy, delta, labels)
            ref, k_ref = R.label_regions(u, s.inside_bool, prob.fx, prob.fy, delta)
            assert k == k_ref
            np.testing.assert_array_equal(labels, ref)


@pytest.mark.parametrize("walls", [False, True])
def test_region_polish_equals_its_twin(walls):
    rng = np.random.default_rng(7 + walls)
    for _ in range(20):
        s, prob = random_setup(rng, "upwind", walls, PERIODIC[rng.integers(4)])
        u = np.round(rng.normal(size=s.shape), 1) * s.inside
        if walls:  # some regions near a common wall velocity, to exercise the snap
            s.vw[...] = np.round(rng.normal(size=s.shape), 0) * 0.1
        for delta in (0.0, 0.1, 0.5, 3.0):
            labels = np.empty(s.shape, dtype=np.int64)
            k = K.label_regions(u, s.inside, s.fx, s.fy, delta, labels)
            cand = np.full(s.shape, np.nan)
            n_plugs, dq = K.region_polish(u, s.mass, s.inside, labels, k, s.walls, s.cw, s.vw,
                                          delta, cand)  # fmt: skip
            ref, n_ref, dq_ref = R.region_polish(u, s.mass, s.inside_bool, labels, k,
                                                 s.cw if walls else None, s.vw, delta)  # fmt: skip
            assert n_plugs == n_ref
            np.testing.assert_allclose(cand, ref, rtol=1e-13, atol=1e-15)
            assert dq == pytest.approx(dq_ref, rel=1e-12, abs=1e-15)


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


# --------------------------------------------------------------------------- periodic
def test_periodic_translation_invariance_and_momentum():
    """A doubly periodic problem commutes with shifts, and free walls keep the momentum."""
    rng = np.random.default_rng(21)
    w = rng.normal(size=(10, 12))
    mass = rng.uniform(0.5, 2.0, (10, 12))
    lam = rng.uniform(0.2, 0.8, (10, 12))
    kw = dict(tol=1e-11, periodic=(True, True))
    u, info = tv2d(w, lam, mass=mass, **kw)
    assert info.converged
    assert np.sum(mass * u) == pytest.approx(np.sum(mass * w), abs=1e-9)
    shift = (3, -5)
    us, _ = tv2d(np.roll(w, shift, (0, 1)), np.roll(lam, shift, (0, 1)),
                 mass=np.roll(mass, shift, (0, 1)), **kw)  # fmt: skip
    np.testing.assert_allclose(us, np.roll(u, shift, (0, 1)), atol=1e-5)
    # without periodicity the shifted problem is a different one
    un, _ = tv2d(np.roll(w, shift, (0, 1)), np.roll(lam, shift, (0, 1)),
                 mass=np.roll(mass, shift, (0, 1)), tol=1e-11)  # fmt: skip
    assert np.abs(un - np.roll(u, shift, (0, 1))).max() > 1e-3


def test_periodic_equals_the_tiled_problem():
    """Two periods side by side along a periodic axis have the tiled solution."""
    rng = np.random.default_rng(22)
    w = rng.normal(size=(7, 6))
    lam = rng.uniform(0.2, 0.8, (7, 6))
    u, info = tv2d(w, lam, tol=1e-11, periodic=(True, False))
    assert info.converged
    u2, info2 = tv2d(np.tile(w, (2, 1)), np.tile(lam, (2, 1)), tol=1e-11, periodic=(True, False))
    assert info2.converged
    np.testing.assert_allclose(u2, np.tile(u, (2, 1)), atol=1e-5)


def test_periodic_channel_with_frictional_side_walls():
    """Periodic along x, frictional walls at the y edges only: x-invariant data stays x-invariant,
    and a mask-free periodic axis has no wall faces."""
    n0, n1 = 8, 10
    y = (np.arange(n1) + 0.5) / n1
    w = np.tile(1.0 + np.sin(np.pi * y), (n0, 1))
    u, info = tv2d(w, 0.05, wall_weight=0.2, wall_value=0.0, tol=1e-10, periodic=(True, False))
    assert info.converged
    np.testing.assert_allclose(u, np.tile(u[:1], (n0, 1)), atol=1e-5)
    s = _Setup(w, 0.05, None, None, 0.2, 0.0, "upwind", (True, False))
    assert not s.cw[:2].any()  # no E/W wall faces
    assert s.cw[2][:, -1].all() and s.cw[3][:, 0].all()
    # the walls take momentum out
    assert u.sum() < w.sum()


def test_periodic_multilevel_and_odd_sizes():
    """The coarse-to-fine start handles periodic axes (odd periodic sizes are not coarsened)."""
    rng = np.random.default_rng(23)
    for shape in [(64, 48), (66, 33)]:
        w = rng.normal(size=shape)
        kw = dict(tol=1e-8, periodic=(True, True), polish=False)
        a, ia = tv2d(w, 0.5, **kw)
        b, ib = tv2d(w, 0.5, multilevel=False, **kw)
        assert ia.converged and ib.converged
        np.testing.assert_allclose(a, b, atol=3e-3)
    assert ia.levels == 0  # 33 is odd along a periodic axis


# --------------------------------------------------------------------------- multilevel
def test_multilevel_start_is_feasible_and_agrees():
    rng = np.random.default_rng(24)
    n = 64
    X, Y = centres(n)
    mask = X**2 + Y**2 <= 0.9
    w = np.where(mask, (X**2 + Y**2 <= 0.2) + 0.1 * rng.normal(size=(n, n)), 0.0)
    kw = dict(mask=mask, wall_weight=0.02, wall_value=0.1, tol=1e-7)
    a, ia = tv2d(w, 0.1, **kw)
    b, ib = tv2d(w, 0.1, multilevel=False, **kw)
    assert ia.converged and ib.converged and ia.levels >= 1
    # both certified: ½‖a − b‖²_M ≤ 2(gap_a + gap_b)
    assert 0.5 * np.sum((a - b)[mask] ** 2) <= 2 * (ia.gap_abs + ib.gap_abs) + 1e-12
    s = _Setup(w, 0.1, None, mask, 0.02, 0.1, "upwind")
    from davinci_fluids.prox.tv2d import _coarsen, _prolong

    c = _coarsen(s)
    assert c.shape == (32, 32)
    assert c.mass.sum() == pytest.approx(s.mass[mask].sum() + (~c.inside_bool).sum())
    qc = feasible_dual(rng, c, None)
    q = _prolong(s, c, qc)
    prob = _reference_problem(s)
    np.testing.assert_allclose(R.project_all(prob, q), q, atol=1e-14)


def test_in_loop_polish_certificate_is_honest():
    """A solve stopped by the in-loop polish reports the true gap of the returned pair."""
    n = 48
    h = 2.0 / n
    chi = cell_average(lambda x, y: x * x + y * y <= 0.16, n)
    X, Y = centres(n)
    mask = X**2 + Y**2 <= 0.81
    w = np.where(mask, chi, 0.0)
    u, info = tv2d(w, 0.05 / h, mask=mask, wall_weight=0.01, wall_value=0.02, tol=1e-8)
    assert info.converged and info.polished
    assert "by the plug polish" in info.message
    s = _Setup(w, 0.05 / h, None, mask, 0.01, 0.02, "upwind")
    prob = _reference_problem(s)
    q = info.dual
    np.testing.assert_allclose(R.project_all(prob, q), q, atol=1e-14)
    ui = np.where(mask, u, 0.0)
    primal = 0.5 * np.sum(((ui - w) ** 2)[mask]) + R.tv_value(prob, ui)
    kt = R.apply_KT(prob, q)
    b = np.concatenate([np.zeros((4, n, n)), np.broadcast_to(s.vw, (4, n, n)) * (s.cw > 0)])
    dual = np.sum((w * kt)[mask]) - 0.5 * np.sum((kt**2)[mask]) - np.sum(b * q)
    assert (primal - dual) / primal <= 1e-8
    assert primal - dual == pytest.approx(info.gap_abs, rel=1e-5, abs=1e-12)


@pytest.mark.parametrize("scheme", ["upwind", "iso"])
def test_uniform_data_is_its_own_certified_minimiser_even_from_a_warm_start(scheme):
    """A section that is one plug with nothing acting on it: P(w) = 0 is the minimum, so q = 0
    certifies it exactly; from a warm-start dual both P and D tend to 0 together and their
    relative gap never falls (the small-disk duct run of issue 9 stopped on that)."""
    rng = np.random.default_rng(3)
    n = 16
    X, Y = centres(n)
    mask = X**2 + Y**2 < 0.9
    w = np.where(mask, 0.97, 0.0)
    warm = rng.uniform(0.0, 1e-3, size=(4 if scheme == "upwind" else 2, n, n))
    u, info = tv2d(w, 1e-3, mask=mask, scheme=scheme, tol=1e-8, dual0=warm)
    assert info.converged and info.gap == 0.0 and info.iterations == 0
    np.testing.assert_array_equal(u, w)
    # a non-uniform neighbour is solved as usual
    w2 = w.copy()
    w2[n // 2, n // 2] += 1e-3
    _, info2 = tv2d(w2, 1e-3, mask=mask, scheme=scheme, tol=1e-8)
    assert info2.converged and info2.iterations > 0
