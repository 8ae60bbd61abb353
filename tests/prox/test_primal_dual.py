"""The certified primal–dual driver: the same answers as tv2d and as a brute-force dual, plugs
of rigid motion, and a certificate that is scale-free or says it failed."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize
from tensor_loops import dense, symmetric_gradient_matrix, wall_trace_matrix

from davinci_fluids.prox.operators import (
    ForwardDifference,
    GroupNorm,
    MatrixOperator,
    SeparableSum,
    Stacked,
    SymmetricGradient,
    WallTerm,
    WallTrace,
    rigid_motion_basis,
)
from davinci_fluids.prox.primal_dual import duality_gap, solve_certified
from davinci_fluids.prox.tv2d import tv2d

pytestmark = pytest.mark.exact  # identities, twins, certificates (docs/developer.md, "Tests")


def certified_abs(res):
    """The absolute gap bound of a result, round-off estimate included."""
    return res.gap_abs + res.rounding * max(abs(res.primal), abs(res.dual_value))


# --------------------------------------------------------------------------- (b) = tv2d iso
@pytest.mark.parametrize("periodic", [(False, False), (True, False)])
@pytest.mark.parametrize("walls", [False, True])
def test_scalar_problem_agrees_with_tv2d_iso(walls, periodic):
    rng = np.random.default_rng(11 + 2 * walls + periodic[0])
    n0, n1 = 14, 12
    w = rng.normal(size=(n0, n1))
    lam = rng.uniform(0.0, 1.0, (n0, n1))
    mass = rng.uniform(0.5, 2.0, (n0, n1))
    mask = rng.random((n0, n1)) < 0.85
    K = [ForwardDifference(mask, periodic=periodic)]
    g = [GroupNorm(lam * mask, group_axes=(0,))]  # tv2d: radius λ_c on inside cells
    kw = {}
    if walls:
        ww = rng.uniform(0, 1, (n0, n1))
        vw = rng.normal(size=(n0, n1))
        T = WallTrace(mask, periodic=periodic)
        K.append(T)
        g.append(WallTerm(T.walls * ww, vw))  # every wall face of a cell carries its ww
        kw = dict(wall_weight=ww, wall_value=vw)
    res = solve_certified(mass, w, K, g, tol=1e-10)
    u2, info = tv2d(w, lam, mass=mass, mask=mask, scheme="iso", tol=1e-10, periodic=periodic,
                    **kw)  # fmt: skip
    assert res.converged and info.converged, (res.message, info.message)
    g1, g2 = certified_abs(res), info.gap_abs
    # P is 1-strongly convex in the M norm: (1/8)‖u1 − u2‖² ≤ ½(P(u1) + P(u2)) − P* ≤ ½(g1 + g2)
    assert 0.5 * np.sum(mass * (res.u - u2) ** 2) <= 2 * (g1 + g2)
    assert abs(res.primal - info.primal) <= g1 + g2
    # cross-certificates: tv2d's dual is a dual of *this* problem (same faces, weights, walls),
    # so each primal is certified by the other solver's dual
    q2 = info.dual.ravel()  # (groups, then E, W, N, S walls): the Stacked layout
    for u, q in ((res.u, q2), (u2, res.dual)):
        cross, _, _ = duality_gap(mass, w, K, g, u, q)
        assert cross <= (g1 + g2) * (1 + 1e-6) + 1e-12
    # outside the mask the answer is the data
    np.testing.assert_array_equal(res.u[~mask], w[~mask])


# --------------------------------------------------------------------------- (c) brute force
def tensor_problem(rng, case):
    """A 2-component field on a 6×5 grid with the symmetric-gradient friction (+ walls)."""
    shape = (6, 5)
    if case == "open":
        mask, periodic = np.ones(shape, dtype=bool), (False, False)
    else:
        mask = np.ones(shape, dtype=bool)
        mask[2:4, 1:3] = False  # an obstacle: walls inside the grid
        periodic = (True, False)
    w = rng.normal(size=(2, *shape))
    mass = rng.uniform(0.5, 2.0, shape)
    lam = rng.uniform(0.05, 0.6, shape) * mask
    K = [SymmetricGradient(mask, periodic=periodic, spacing=(0.5, 0.7))]
    g = [GroupNorm(lam, group_axes=(0, 1))]
    mats = [symmetric_gradient_matrix(mask, periodic, (0.5, 0.7))]
    radii = [lam.ravel()]
    groups = [np.arange(4 * mask.size).reshape(2, 2, -1).reshape(4, -1).T]  # rows of cell c
    offsets = [np.zeros(4 * mask.size)]
    if case != "open":
        T = WallTrace(mask, periodic=periodic, ncomp=2)
        cw = rng.uniform(0.1, 0.8, (4, *shape)) * T.walls
        V = rng.normal(size=(4, 2, *shape))
        K.append(T)
        g.append(WallTerm(cw, V, group_axes=(1,)))
        mats.append(wall_trace_matrix(mask, periodic, 2))
        radii.append(cw.ravel())
        n = 4 * 2 * mask.size
        rows = np.arange(n).reshape(4, 2, mask.size)  # group (s, c) = rows (s, :, c)
        groups.append(rows.transpose(0, 2, 1).reshape(-1, 2) + 4 * mask.size)
        offsets.append(V.ravel())
    # groups: one (rows, radii) block per kind of group (4 rows per cell, 2 per wall face)
    ref = dict(A=np.vstack(mats), blocks=list(zip(groups, radii, strict=True)),
               b=np.concatenate(offsets))  # fmt: skip
    return w, np.broadcast_to(mass, w.shape).copy(), K, g, ref


def loop_primal(ref, mass, w, u):
    """P(u) = ½‖u − w‖²_M + Σ_g r_g ‖(A u − b)_g‖ from the loop-built matrix."""
    y = ref["A"] @ u.ravel() - ref["b"]
    friction = sum(np.sum(r * np.sqrt(np.sum(y[rows] ** 2, axis=1))) for rows, r in ref["blocks"])
    return 0.5 * np.sum(mass * (u - w) ** 2) + friction


def loop_dual(ref, mass, w, q):
    """D(q) = <w, Aᵀq> − ½‖Aᵀq‖²_{M⁻¹} − <q, b>, for q in the balls (else −inf)."""
    for rows, r in ref["blocks"]:
        if np.any(np.sqrt(np.sum(q[rows] ** 2, axis=1)) > r * (1 + 1e-10) + 1e-300):
            return -np.inf
    z = ref["A"].T @ q
    return w.ravel() @ z - 0.5 * np.sum(z * z / mass.ravel()) - q @ ref["b"]


def brute_force_dual(ref, mass, w):
    """The dual QP max D(q) s.t. ‖q_g‖ ≤ r_g by SLSQP, on the groups with r_g > 0."""
    live = [(rows[r > 0], r[r > 0]) for rows, r in ref["blocks"]]
    cols = np.concatenate([rows.ravel() for rows, _ in live])
    A = ref["A"][cols]
    H = (A / mass.ravel()) @ A.T
    c = A @ w.ravel() - ref["b"][cols]
    # variable slices of each group, and their radii
    sizes = np.concatenate([np.full(len(r), rows.shape[1]) for rows, r in live])
    rad = np.concatenate([r for _, r in live])
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])

    def fun(x):
        return 0.5 * x @ H @ x - c @ x, H @ x - c

    def cons(x):
        return np.array([rad[i] ** 2 - np.sum(x[s : s + k] ** 2)
                         for i, (s, k) in enumerate(zip(starts, sizes, strict=True))])  # fmt: skip

    def cons_jac(x):
        J = np.zeros((rad.size, x.size))
        for i, (s, k) in enumerate(zip(starts, sizes, strict=True)):
            J[i, s : s + k] = -2 * x[s : s + k]
        return J

    r = minimize(fun, np.zeros(cols.size), jac=True, method="SLSQP",
                 constraints=[{"type": "ineq", "fun": cons, "jac": cons_jac}],
                 options={"ftol": 1e-16, "maxiter": 2000})  # fmt: skip
    # back onto the balls (SLSQP may sit a hair outside), then into the full dual layout
    x = r.x.copy()
    for i, (s, k) in enumerate(zip(starts, sizes, strict=True)):
        nrm = np.sqrt(np.sum(x[s : s + k] ** 2))
        if nrm > rad[i]:
            x[s : s + k] *= rad[i] / nrm
    q = np.zeros(ref["A"].shape[0])
    q[cols] = x
    return q


@pytest.mark.parametrize("case", ["open", "obstacle_walls"])
def test_tensor_problem_against_a_brute_force_dual(case):
    rng = np.random.default_rng(21 if case == "open" else 22)
    w, mass, K, g, ref = tensor_problem(rng, case)
    Kop = Stacked(K)
    np.testing.assert_allclose(dense(Kop), ref["A"], atol=1e-14)  # the loop twin
    res = solve_certified(mass, w, K, g, tol=1e-11)
    assert res.converged, res.message
    # the driver's numbers are those of the loop-built definitions
    assert res.primal == pytest.approx(loop_primal(ref, mass, w, res.u), rel=1e-12)
    assert res.dual_value == pytest.approx(loop_dual(ref, mass, w, res.dual), rel=1e-12)
    # an independent solver: SLSQP on the dual QP, its primal from u(q) = w − M⁻¹Aᵀq
    q_s = brute_force_dual(ref, mass, w)
    u_s = w - (ref["A"].T @ q_s).reshape(w.shape) / mass
    p_s, d_s = loop_primal(ref, mass, w, u_s), loop_dual(ref, mass, w, q_s)
    assert p_s - d_s <= 1e-6 * p_s  # the brute force converged (it can fail: then this fails)
    # weak duality across solvers, and the driver's certificate against the best lower bound
    lb = max(res.dual_value, d_s)
    p_d = res.primal
    assert d_s <= p_d + 1e-12 * p_d and res.dual_value <= p_s + 1e-12 * p_s
    assert p_d - lb <= certified_abs(res) * (1 + 1e-9)
    dist = np.sqrt(np.sum(mass * (res.u - u_s) ** 2))
    assert dist <= np.sqrt(2 * (p_d - lb)) + np.sqrt(2 * (p_s - lb)) + 1e-12
    assert dist <= 1e-2  # not a vacuous bound: both are the same field to SLSQP accuracy

    # a loose solve: its gap bounds its true error (measured against the best primal)
    loose = solve_certified(mass, w, K, g, tol=1e-3)
    assert loose.converged and loose.iterations < res.iterations
    p_best = min(p_d, p_s)
    true_error_lower = loop_primal(ref, mass, w, loose.u) - p_best
    assert true_error_lower <= certified_abs(loose)
    assert np.sqrt(np.sum(mass * (loose.u - res.u) ** 2)) <= (
        np.sqrt(2 * certified_abs(loose)) + np.sqrt(2 * certified_abs(res)) + 1e-12
    )


def test_three_dimensional_tensor_problem():
    rng = np.random.default_rng(4)
    mask = rng.random((4, 4, 3)) < 0.9
    K = SymmetricGradient(mask, periodic=(False, True, False))
    w = rng.normal(size=K.domain_shape)
    res = solve_certified(1.0, w, K, GroupNorm(0.2 * mask, (0, 1)), tol=1e-8)
    assert res.converged, res.message
    gap, p, d = duality_gap(1.0, w, K, GroupNorm(0.2 * mask, (0, 1)), res.u, res.dual)
    assert (
        gap / p <= 1e-8 and p == pytest.approx(res.primal) and d == pytest.approx(res.dual_value)
    )


# --------------------------------------------------------------------------- (d) plugs
def rigid_projection(u, mass, basis, mask):
    """M-orthogonal projection of u (on the mask) onto the span of the rigid motions."""
    B = basis[:, :, mask]  # (nb, ndim, ncells)
    m = mass[mask]
    G = np.einsum("ikc,jkc,c->ij", B, B, m)
    rhs = np.einsum("ikc,kc,c->i", B, u[:, mask], m)
    out = u.copy()
    out[:, mask] = np.einsum("i,ikc->kc", np.linalg.solve(G, rhs), B)
    return out


@pytest.mark.parametrize("periodic", [(False, False), (True, True)])
def test_a_rigid_plug_is_certified_and_polished(periodic):
    """Data = rigid motion + noise, large friction: the minimiser is the M-projection of the
    data onto the rigid motions (a plug), and the dual certifies it."""
    rng = np.random.default_rng(8)
    shape = (8, 7)
    mask = np.ones(shape, dtype=bool)
    basis = rigid_motion_basis(shape, periodic=periodic)
    assert len(basis) == (3 if periodic == (False, False) else 2)
    w = np.tensordot([0.7, -0.4, 0.9][: len(basis)], basis, axes=1)
    w = w + 0.05 * rng.normal(size=w.shape)
    mass = rng.uniform(0.5, 2.0, shape)
    K = SymmetricGradient(mask, periodic=periodic)
    g = GroupNorm(5.0, group_axes=(0, 1))
    res = solve_certified(mass, w, K, g, tol=1e-9)
    assert res.converged, res.message
    plug = rigid_projection(w, mass, basis, mask)
    gap_plug, p_plug, _ = duality_gap(mass, w, K, g, plug, res.dual)
    assert gap_plug <= 1e-8 * p_plug  # the rigid motion is certified optimal by the same dual
    m = np.broadcast_to(mass, w.shape)
    assert 0.5 * np.sum(m * (res.u - plug) ** 2) <= 2 * (certified_abs(res) + gap_plug)
    # with the projection as polish, the answer is a rigid motion to round-off
    pol = solve_certified(mass, w, K, g, tol=1e-9,
                          polish=lambda u: rigid_projection(u, mass, basis, mask))  # fmt: skip
    assert pol.converged and pol.polished, pol.message
    assert np.max(np.abs(K.apply(pol.u))) <= 1e-14
    np.testing.assert_allclose(pol.u, plug, atol=1e-13)
    # small friction: no plug, and the certificate says so (the test can fail)
    weak = solve_certified(mass, w, K, GroupNorm(0.01, (0, 1)), tol=1e-9)
    gap_weak, p_weak, _ = duality_gap(mass, w, K, GroupNorm(0.01, (0, 1)), plug, weak.dual)
    assert weak.converged and gap_weak > 1e-3 * p_weak


# --------------------------------------------------------------------------- (e) scale-free
@pytest.fixture(scope="module")
def wall_problem():
    rng = np.random.default_rng(31)
    w, mass, K, g, _ = tensor_problem(rng, "obstacle_walls")
    return mass, w, K, g  # the argument order of solve_certified


def scaled(problem, S, Sm):
    """The same problem in other units: velocities × S, masses × Sm (minimiser × S)."""
    mass, w, K, g = problem
    fr, wall = g
    g2 = [GroupNorm(fr.weights * (S * Sm), fr.group_axes),
          WallTerm(wall.weights * (S * Sm), wall.value * S, wall.group_axes)]  # fmt: skip
    return mass * Sm, w * S, K, g2


@pytest.fixture(scope="module")
def wall_base(wall_problem):
    base = solve_certified(*wall_problem, tol=1e-9)
    assert base.converged, base.message
    return base


@pytest.mark.parametrize(("S", "Sm"), [(1e-160, 1.0), (1e160, 1.0), (1.0, 1e-200),
                                       (1e150, 1e-250), (2.0**-600, 1.0)])  # fmt: skip
def test_certificate_is_scale_free(wall_problem, wall_base, S, Sm):
    base = wall_base
    res = solve_certified(*scaled(wall_problem, S, Sm), tol=1e-9)
    assert res.converged, res.message
    assert res.gap + res.rounding <= 1e-9
    assert res.iterations == pytest.approx(base.iterations, abs=2 * 10)
    # both within their certified distance of the same minimiser (in the base units)
    m = wall_problem[0]
    dist = np.sqrt(np.sum(m * (res.u / S - base.u) ** 2))
    bound = np.sqrt(2 * base.gap_abs * (1 + base.rounding / max(base.gap, 1e-300)))
    assert dist <= 2 * bound + 1e-12
    if S == 2.0**-600:  # a power of two: bit for bit the same solve
        np.testing.assert_array_equal(res.u, base.u * S)
        assert res.gap == base.gap and res.iterations == base.iterations


@pytest.mark.parametrize("S", [1e-160, 1e160])
def test_without_rescaling_extreme_units_fail_honestly(wall_problem, S):
    with np.errstate(all="ignore"):
        res = solve_certified(*scaled(wall_problem, S, 1.0), tol=1e-9, rescale=False,
                              max_iter=2000)  # fmt: skip
    assert not res.converged
    assert ("below 1e-300" in res.message) if S < 1 else ("not finite" in res.message)


def test_subnormal_data_either_solves_or_says_so(wall_problem):
    S = 1e-310
    base = solve_certified(*wall_problem, tol=1e-7)
    res = solve_certified(*scaled(wall_problem, S, 1.0), tol=1e-7)
    if res.converged:
        # the data lost digits as subnormals: compare at that precision
        np.testing.assert_allclose(res.u / S, base.u, atol=1e-6 * np.abs(base.u).max())
    else:
        assert "not converged" in res.message


def test_zero_data_is_exact():
    mask = np.ones((4, 3), dtype=bool)
    K = SymmetricGradient(mask)
    res = solve_certified(1.0, np.zeros(K.domain_shape), K, GroupNorm(1.0, (0, 1)), tol=1e-12)
    assert res.converged and res.gap_abs == 0.0 and np.all(res.u == 0)


def test_zero_minimum_exact_or_honest():
    """Uniform data: K w = 0 exactly, P(w) = 0 = min P, an exact certificate.  Exactly rigid
    rotation data with h = 0.3: K w is round-off, the relative gap is meaningless; without
    atol the driver says so, with an absolute tolerance on the data's energy it certifies."""
    mask = np.ones((6, 5), dtype=bool)
    K = SymmetricGradient(mask, spacing=0.3)
    g = GroupNorm(1.0, (0, 1))
    w = np.full(K.domain_shape, 3.7)
    res = solve_certified(2.0, w, K, g, tol=1e-10)
    assert res.converged and np.all(res.u == w) and "exact" in res.message
    basis = rigid_motion_basis(mask.shape, spacing=0.3)
    w = 0.3 * basis[0] - 1.1 * basis[2]
    res = solve_certified(2.0, w, K, g, tol=1e-10)
    assert not res.converged and "round-off" in res.message
    energy = 0.5 * np.sum(2.0 * w * w)
    res = solve_certified(2.0, w, K, g, tol=1e-10, atol=1e-10 * energy)
    assert res.converged and res.gap_abs <= 1e-10 * energy
    np.testing.assert_allclose(res.u, w, atol=1e-13)


@settings(max_examples=20, deadline=None, database=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([1e-4, 1e-8]))
def test_dense_problems_weak_duality_and_certificate(seed, tol):
    """Random dense K and mixed functionals: the certificate holds against random primals
    (P(v) ≥ D(q) for all v) and the reported numbers are the definitions."""
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(2, 7)), int(rng.integers(2, 9))
    A = MatrixOperator(rng.normal(size=(m, n)))
    T = MatrixOperator(np.eye(n))
    # a weighted ℓ¹ of A u, and an ℓ¹ pull of u towards V
    g = [GroupNorm(rng.uniform(0, 1, m), group_axes=()),
         WallTerm(rng.uniform(0, 1, n), rng.normal(size=n))]  # fmt: skip
    mass = rng.uniform(0.3, 3.0, n)
    w = rng.normal(size=n) * rng.choice([0.01, 1.0, 100.0])
    res = solve_certified(mass, w, [A, T], g, tol=tol)
    assert res.converged, res.message
    gap, p, d = duality_gap(mass, w, [A, T], g, res.u, res.dual)
    assert p == pytest.approx(res.primal, rel=1e-12) and d == pytest.approx(res.dual_value,
                                                                             rel=1e-9, abs=1e-12)  # fmt: skip
    for _ in range(20):
        v = res.u + rng.normal(size=n) * rng.choice([1e-6, 1e-3, 1.0]) * (1 + np.abs(w).max())
        _, pv, _ = duality_gap(mass, w, [A, T], g, v, res.dual)
        assert pv >= d - 1e-12 * abs(d)
        # the certified distance: ½‖u − u*‖² ≤ gap, and u* is no worse than v
        assert res.primal <= pv + certified_abs(res)


# --------------------------------------------------------------------------- stopping rules
def test_never_converged_by_iteration_count(wall_problem):
    res = solve_certified(*wall_problem, tol=1e-9, max_iter=5)
    assert not res.converged and "max_iter" in res.message and res.iterations == 5


def test_tolerance_below_round_off_is_reported(wall_problem):
    res = solve_certified(*wall_problem, tol=1e-17)
    assert not res.converged
    assert "round-off" in res.message
    assert res.iterations <= 20_000


def test_the_atol_limit_accepts_the_round_off_floor_and_no_more(wall_problem):
    """A target below the gap's round-off (tol 1e-17) fails; with ``atol_limit`` the gap at its
    round-off floor is certified, and the certificate then holds within that limit; a limit
    below the round-off changes nothing; a limit the ordinary target already meets changes
    nothing either."""
    mass, w, K, g = wall_problem
    base = solve_certified(mass, w, K, g, tol=1e-9)
    energy = 0.5 * float(np.sum(mass * w * w))
    floor = solve_certified(mass, w, K, g, tol=1e-17, atol_limit=1e-9 * energy)
    assert floor.converged and "round-off floor" in floor.message, floor.message
    assert floor.gap_abs <= floor.rounding * max(abs(floor.primal), abs(floor.dual_value))
    assert floor.gap_abs <= 1e-9 * energy
    assert floor.iterations >= base.iterations
    # a limit below the round-off: the honest failure, as without it
    tight = solve_certified(mass, w, K, g, tol=1e-17, atol_limit=1e-30 * energy)
    assert not tight.converged and "round-off" in tight.message
    # a limit the ordinary target meets: bit for bit the solve without it
    same = solve_certified(mass, w, K, g, tol=1e-9, atol_limit=1e-12 * energy)
    np.testing.assert_array_equal(same.u, base.u)
    assert same.iterations == base.iterations
    with pytest.raises(ValueError, match="atol_limit"):
        solve_certified(mass, w, K, g, atol_limit=-1.0)


def test_a_polish_that_never_helps_is_tried_once_per_decade_of_the_gap(wall_problem):
    """After a candidate that was not better, the next is tried only once the gap has fallen
    tenfold: from 10³ times the target down to it, at most four tries (checked: trying at
    every check within reach made 8 tries here, now 2); the answer is the unpolished solve's."""
    mass, w, K, g = wall_problem
    tries = []

    def useless(u):
        tries.append(1)
        return u + 1.0  # never better

    base = solve_certified(mass, w, K, g, tol=1e-9)
    res = solve_certified(mass, w, K, g, tol=1e-9, polish=useless)
    assert res.converged and not res.polished
    assert 1 <= len(tries) <= 4, len(tries)
    np.testing.assert_array_equal(res.u, base.u)
    assert res.iterations == base.iterations


def test_warm_start_and_list_form(wall_problem):
    mass, w, K, g = wall_problem
    res = solve_certified(mass, w, K, g, tol=1e-9)
    again = solve_certified(mass, w, K, g, tol=1e-9, dual0=res.dual)
    assert again.converged and again.iterations <= 10
    Kst = Stacked(K)
    explicit = solve_certified(mass, w, Kst, SeparableSum(g, Kst.shapes), tol=1e-9)
    np.testing.assert_array_equal(explicit.u, res.u)
    with pytest.raises(ValueError, match="dual0"):
        solve_certified(mass, w, K, g, dual0=np.zeros(3))
    with pytest.raises(ValueError, match="domain shape"):
        solve_certified(mass, w[0], K, g)
    with pytest.raises(ValueError, match="tol"):
        solve_certified(mass, w, K, g, tol=0.0)


def test_the_start_is_the_warm_start_of_the_largest_dual_value(wall_problem):
    """Among ``dual0`` and its alternatives the solve starts from the one of the largest dual
    objective: a near-exact dual among worse ones certifies at the first check wherever it is
    in the list, and the answer is certified either way."""
    mass, w, K, g = wall_problem
    exact = solve_certified(mass, w, K, g, tol=1e-11)
    cold = solve_certified(mass, w, K, g, tol=1e-9)
    zero = np.zeros_like(exact.dual)
    for dual0, others in ((zero, [exact.dual]), (exact.dual, [zero, 1e3 * exact.dual]),
                          (zero, [1e3 * exact.dual, exact.dual])):  # fmt: skip
        res = solve_certified(mass, w, K, g, tol=1e-9, dual0=dual0, dual0_alternatives=others)
        assert res.converged and res.iterations <= 10 < cold.iterations, res.iterations
    worse = solve_certified(mass, w, K, g, tol=1e-9, dual0=zero, dual0_alternatives=[zero])
    assert worse.converged and worse.iterations == cold.iterations
    with pytest.raises(ValueError, match="dual0_alternatives"):
        solve_certified(mass, w, K, g, dual0=zero, dual0_alternatives=[np.zeros(3)])


# --------------------------------------------------------------------------- adaptive checks
def test_next_check_follows_the_rate():
    """A gap decaying as exp(−it/100): the spacing is half the predicted remainder, clipped to
    [base, 8 base]; no history or no progress gives base."""
    from davinci_fluids.prox.primal_dual import _next_check

    its = list(range(0, 310, 10))
    best = [float(np.exp(-i / 100)) for i in its]
    for target, expect in ((np.exp(-3.2), 10), (np.exp(-3.5), 25), (np.exp(-5.0), 80),
                           (np.exp(-20.0), 80)):  # fmt: skip
        assert _next_check(its, best, target, 10) == expect
    assert _next_check(its[:3], best[:3], np.exp(-5.0), 10) == 10  # under 50 iterations of history
    assert _next_check(its, [1.0] * len(its), 0.1, 10) == 10  # no progress
    assert _next_check(its, best, 2.0, 10) == 10  # already below the target


@settings(max_examples=15, deadline=None, database=None)
@given(st.integers(0, 2**32 - 1))
def test_adaptive_checks_certify_the_same_tolerance(seed):
    """Random problems solved with fixed and with adaptive checks: both certified to the same
    tolerance, their answers within the distance the two certificates allow."""
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(3, 12)), int(rng.integers(3, 12))
    ops = [MatrixOperator(rng.normal(size=(m, n))), MatrixOperator(np.eye(n))]
    fns = [GroupNorm(rng.uniform(0, 1, m), group_axes=()),
           WallTerm(rng.uniform(0, 1, n), rng.normal(size=n))]  # fmt: skip
    mass = rng.uniform(0.3, 3.0, n)
    w = rng.normal(size=n)
    runs = [solve_certified(mass, w, ops, fns, tol=1e-9, adaptive_checks=a) for a in (False, True)]
    for r in runs:
        assert r.converged, r.message
        gap, _, _ = duality_gap(mass, w, ops, fns, r.u, r.dual)
        assert gap <= 1e-9 * max(abs(r.primal), abs(r.dual_value)) + certified_abs(r)
    dist = np.sqrt(np.sum(mass * (runs[0].u - runs[1].u) ** 2))
    assert dist <= sum(np.sqrt(2 * certified_abs(r)) for r in runs) + 1e-12
