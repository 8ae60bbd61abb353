"""Operator objects: exact adjoints, norm bounds, loop twins, rigid-motion kernels, proxes."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize
from tensor_loops import dense, gradient_matrix, symmetric_gradient_matrix, wall_trace_matrix

from davinci_fluids.prox import _tv2d_reference as R
from davinci_fluids.prox.operators import (
    ForwardDifference,
    GroupNorm,
    MatrixOperator,
    SeparableSum,
    Stacked,
    SymmetricGradient,
    WallTerm,
    WallTrace,
    WeightedSquare,
    interior_faces,
    rigid_motion_basis,
    wall_faces,
)

pytestmark = pytest.mark.exact  # identities, twins, certificates (docs/developer.md, "Tests")

# no example database on disk (the repository does not ignore .hypothesis/)
PROPS = settings(max_examples=60, deadline=None, database=None,
                 suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
FEW = settings(max_examples=25, deadline=None, database=None,
               suppress_health_check=[HealthCheck.too_slow])  # fmt: skip


@st.composite
def grids(draw, max_dim=3, min_side=1):
    """(mask, periodic, spacing, rng) on a small random n-D grid."""
    ndim = draw(st.integers(1, max_dim))
    side = {1: 7, 2: 5, 3: 4}[ndim]
    shape = tuple(draw(st.integers(min_side, side)) for _ in range(ndim))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    fill = draw(st.sampled_from([1.0, 0.8, 0.5]))
    mask = rng.random(shape) < fill
    mask.flat[int(rng.integers(mask.size))] = True
    periodic = tuple(draw(st.booleans()) for _ in range(ndim))
    spacing = tuple(draw(st.sampled_from([1.0, 0.5, 0.3, 2.0])) for _ in range(ndim))
    return mask, periodic, spacing, rng


def assert_adjoint(op, rng, trials=3):
    for _ in range(trials):
        u = rng.normal(size=op.domain_shape)
        q = rng.normal(size=op.range_shape)
        lhs = float(np.sum(op.apply(u) * q))
        rhs = float(np.sum(u * op.adjoint(q)))
        scale = np.sum(np.abs(op.apply_abs(u) * q)) + 1.0
        assert abs(lhs - rhs) <= 1e-13 * scale, (lhs, rhs)


def operators_on(mask, periodic, spacing):
    ndim = mask.ndim
    return [
        ForwardDifference(mask, periodic=periodic, spacing=spacing),
        ForwardDifference(mask, periodic=periodic, spacing=spacing, ncomp=2),
        ForwardDifference(mask, periodic=periodic, spacing=spacing, ncomp=ndim, one_sided=True),
        SymmetricGradient(mask, periodic=periodic, spacing=spacing),
        WallTrace(mask, periodic=periodic),
        WallTrace(mask, periodic=periodic, ncomp=ndim),
        Stacked(
            [
                SymmetricGradient(mask, periodic=periodic, spacing=spacing),
                WallTrace(mask, periodic=periodic, ncomp=ndim),
            ]
        ),  # fmt: skip
    ]


# --------------------------------------------------------------------------- adjoints, norms
@PROPS
@given(grids())
def test_adjoints_are_exact(grid):
    mask, periodic, spacing, rng = grid
    for op in operators_on(mask, periodic, spacing):
        assert_adjoint(op, rng)
        # Kᵀq vanishes outside the support, and K does not see u there
        z = op.adjoint(rng.normal(size=op.range_shape))
        assert np.all(z[~op.support] == 0)
        u = rng.normal(size=op.domain_shape)
        u2 = np.where(op.support, u, 1e3 * rng.normal(size=u.shape))
        np.testing.assert_array_equal(op.apply(u), op.apply(u2))


@FEW
@given(grids())
def test_norm_bound_and_abs_operator(grid):
    mask, periodic, spacing, rng = grid
    for op in operators_on(mask, periodic, spacing):
        A = dense(op)
        assert np.linalg.norm(A, 2) <= op.norm_bound() * (1 + 1e-12) + 1e-12
        u = rng.normal(size=op.domain_shape)
        absolute = np.ravel(op.apply_abs(u))
        expected = np.abs(A) @ np.abs(np.ravel(u))
        assert np.all(absolute >= expected * (1 - 1e-14))
        assert np.all(absolute >= np.abs(np.ravel(op.apply(u))))
        if not any(p and n == 1 for p, n in zip(periodic, mask.shape, strict=True)):
            # (a periodic axis of one cell has faces from a cell to itself: |K| counts both ends)
            np.testing.assert_allclose(absolute, expected, rtol=1e-14, atol=1e-14)


@FEW
@given(grids())
def test_grid_operators_equal_their_loop_twins(grid):
    mask, periodic, spacing, _ = grid
    for ncomp, one_sided in ((None, False), (2, False), (None, True), (2, True)):
        op = ForwardDifference(mask, periodic=periodic, spacing=spacing, ncomp=ncomp,
                               one_sided=one_sided)  # fmt: skip
        np.testing.assert_allclose(dense(op), gradient_matrix(mask, periodic, spacing, ncomp,
                                                              one_sided), atol=1e-15)  # fmt: skip
    op = SymmetricGradient(mask, periodic=periodic, spacing=spacing)
    np.testing.assert_allclose(dense(op), symmetric_gradient_matrix(mask, periodic, spacing),
                               atol=1e-15)  # fmt: skip
    op = WallTrace(mask, periodic=periodic, ncomp=2)
    np.testing.assert_array_equal(dense(op), wall_trace_matrix(mask, periodic, 2))


def test_matrix_operator_and_stacked():
    rng = np.random.default_rng(1)
    A = MatrixOperator(rng.normal(size=(7, 6)), domain_shape=(2, 3), range_shape=(7,))
    B = MatrixOperator(rng.normal(size=(4, 6)), domain_shape=(2, 3), range_shape=(2, 2))
    S = Stacked([A, B])
    assert S.range_shape == (11,) and S.shapes == [(7,), (2, 2)]
    assert_adjoint(A, rng)
    assert_adjoint(S, rng)
    full = np.vstack([A.matrix, B.matrix])
    assert np.linalg.norm(full, 2) <= S.norm_bound()
    u = rng.normal(size=(2, 3))
    parts = S.split(S.apply(u))
    np.testing.assert_allclose(parts[1], B.apply(u))
    with pytest.raises(ValueError, match="domain"):
        Stacked([A, MatrixOperator(np.ones((2, 5)))])


# --------------------------------------------------------------------------- same grid as tv2d
@PROPS
@given(grids(max_dim=2, min_side=2).filter(lambda g: g[0].ndim == 2))
def test_forward_difference_and_walls_are_the_tv2d_ones(grid):
    mask, periodic, _, rng = grid
    fx, fy = R.interior_faces(mask, periodic)
    faces = interior_faces(mask, periodic)
    np.testing.assert_array_equal(faces[0], fx)
    np.testing.assert_array_equal(faces[1], fy)
    np.testing.assert_array_equal(wall_faces(mask, periodic), R.wall_faces(mask, periodic))
    u = rng.normal(size=mask.shape)
    ax, ay = R.face_differences(u, fx, fy)
    # unit spacing: the very same floating-point differences as the iso scheme's groups
    np.testing.assert_array_equal(ForwardDifference(mask, periodic=periodic).apply(u),
                                  R.groups(ax, ay, "iso"))  # fmt: skip


# --------------------------------------------------------------------------- rigid motions
@PROPS
@given(grids(min_side=1))
def test_rigid_motions_are_annihilated_on_any_mask(grid):
    mask, periodic, spacing, rng = grid
    op = SymmetricGradient(mask, periodic=periodic, spacing=spacing)
    basis = rigid_motion_basis(mask.shape, spacing=spacing, periodic=periodic)
    coef = rng.normal(size=len(basis))
    u = np.tensordot(coef, basis, axes=1) + 3.0
    Ku = op.apply(u)
    scale = np.max(np.abs(op.apply_abs(u)), initial=0.0)
    assert np.max(np.abs(Ku), initial=0.0) <= 4e-16 * scale
    if all(h == 1.0 for h in spacing):
        for r in basis:  # exact: every difference of a basis field is an exact small number
            assert np.all(op.apply(r) == 0)


@pytest.mark.parametrize(
    ("shape", "periodic", "nullity"),
    [((5, 4), False, 3), ((2, 2), False, 3), ((5, 4), (True, False), 2), ((4, 6), True, 2),
     ((4, 3, 3), False, 6), ((3, 4, 3), (False, False, True), 4), ((3, 3, 3), True, 3),
     ((6,), False, 1), ((6,), True, 1)],
)  # fmt: skip
def test_kernel_on_a_full_box_is_exactly_the_rigid_motions(shape, periodic, nullity):
    mask = np.ones(shape, dtype=bool)
    op = SymmetricGradient(mask, periodic=periodic, spacing=0.5)
    _, sv, vt = np.linalg.svd(dense(op), full_matrices=False)
    ker = vt[sv <= 1e-10 * sv.max()].T
    assert ker.shape[1] == nullity
    basis = rigid_motion_basis(shape, spacing=0.5, periodic=periodic).reshape(nullity, -1).T
    # the null space is spanned by the documented rigid motions
    coef, *_ = np.linalg.lstsq(basis, ker, rcond=None)
    np.testing.assert_allclose(basis @ coef, ker, atol=1e-10)


def test_plain_forward_differences_would_not_annihilate_rotations():
    """Why SymmetricGradient uses one-sided derivatives at walls: read missing faces as 0 and
    the top row of a box carries shear from a rigid rotation."""
    mask = np.ones((5, 4), dtype=bool)
    rot = rigid_motion_basis(mask.shape)[2]
    G = ForwardDifference(mask, ncomp=2).apply(rot)
    naive = 0.5 * (G + np.swapaxes(G, 0, 1))
    assert np.abs(naive).max() == 0.5
    assert np.all(SymmetricGradient(mask).apply(rot) == 0)


def test_unidirectional_shear_carries_the_scalar_gradient():
    """u = (0, v(x_0)): ‖D‖_F = |∂_0 v|/√2 at every cell with an x-derivative."""
    rng = np.random.default_rng(3)
    mask = np.ones((6, 4), dtype=bool)
    v = np.repeat(rng.normal(size=(6, 1)), 4, axis=1)
    u = np.stack([np.zeros_like(v), v])
    D = SymmetricGradient(mask, periodic=(False, True), spacing=0.25).apply(u)
    frob = np.sqrt(np.sum(D * D, axis=(0, 1)))
    dv = ForwardDifference(mask, periodic=(False, True), spacing=0.25, one_sided=True).apply(v)[0]
    np.testing.assert_allclose(frob, np.abs(dv) / np.sqrt(2.0), rtol=1e-14)


# --------------------------------------------------------------------------- functionals
@st.composite
def group_problems(draw, tiny=False):
    """(functional, y shape, rng): group norms and wall terms with random layouts."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    kind = draw(st.sampled_from(["tensor", "vector", "l1", "wall", "wall_vector"]))
    cells = (1, 2) if tiny else (int(rng.integers(1, 4)), int(rng.integers(1, 4)))
    zero_frac = draw(st.sampled_from([0.0, 0.3]))

    def weights(shape):
        w = rng.uniform(0, 2, size=shape)
        return np.where(rng.random(shape) < zero_frac, 0.0, w)

    if kind == "tensor":
        shape = (2, 2, *cells)
        f = GroupNorm(weights(cells), group_axes=(0, 1))
    elif kind == "vector":
        shape = (3, *cells)
        f = GroupNorm(weights(cells), group_axes=(0,))
    elif kind == "l1":
        shape = (2, *cells)
        f = GroupNorm(weights(shape), group_axes=())
    elif kind == "wall":
        shape = (4, *cells)
        f = WallTerm(weights(shape), rng.normal(size=shape))
    else:
        shape = (4, 2, *cells)
        f = WallTerm(weights((4, *cells)), rng.normal(size=(2, *cells)), group_axes=(1,))
    return f, shape, rng


@PROPS
@given(group_problems(), st.sampled_from([1e-3, 0.1, 1.0, 7.0]))
def test_moreau_identity_group_norms(problem, tau):
    f, shape, rng = problem
    y = rng.normal(size=shape) * rng.choice([0.1, 1.0, 5.0])
    lhs = f.prox(y, tau) + tau * f.proxdual(y / tau, 1.0 / tau)
    np.testing.assert_allclose(lhs, y, rtol=1e-12, atol=1e-12)
    # the dual prox lands in the dual feasible set; Fenchel–Young is ≥ 0 there and vanishes
    # for the subgradient pair (x, (y − x)/τ) of the prox
    q = f.proxdual(y, tau)
    assert np.isfinite(f.conjugate(q))
    x = f.prox(y, tau)
    qx = f.proxdual(y / tau, 1.0 / tau)  # = (y − x)/τ, feasible by construction
    assert f.fenchel_young(x, qx) <= 1e-12 * (1 + f(np.abs(x)) + np.sum(np.abs(y)))
    assert f.fenchel_young(y, f.project(rng.normal(size=shape))) >= 0
    # the definition of the Fenchel–Young gap
    qf = f.project(rng.normal(size=shape))
    direct = f(y) + f.conjugate(qf) - float(np.sum(y * qf))
    assert f.fenchel_young(y, qf) == pytest.approx(direct, abs=1e-12 * (1 + f(np.abs(y))))


@PROPS
@given(st.integers(0, 2**32 - 1), st.sampled_from([1e-3, 0.5, 1.0, 20.0]))
def test_moreau_identity_weighted_square_and_separable_sum(seed, tau):
    rng = np.random.default_rng(seed)
    f = WeightedSquare(rng.uniform(0.2, 3, size=(2, 3)), rng.normal(size=(2, 3)))
    y = rng.normal(size=(2, 3))
    np.testing.assert_allclose(f.prox(y, tau) + tau * f.proxdual(y / tau, 1 / tau), y,
                               rtol=1e-12, atol=1e-12)  # fmt: skip
    z = rng.normal(size=(2, 3))
    assert f.fenchel_young(y, z) == pytest.approx(f(y) + f.conjugate(z) - np.sum(y * z),
                                                  rel=1e-9, abs=1e-12)  # fmt: skip
    g = SeparableSum([GroupNorm(rng.uniform(0, 1, (3,)), (0,)),
                      WallTerm(rng.uniform(0, 1, (4,)), rng.normal(size=(4,)))],
                     [(2, 3), (4,)])  # fmt: skip
    y = rng.normal(size=10) * 2
    np.testing.assert_allclose(g.prox(y, tau) + tau * g.proxdual(y / tau, 1 / tau), y,
                               rtol=1e-12, atol=1e-12)  # fmt: skip
    # block by block
    np.testing.assert_allclose(g.prox(y, tau)[6:], g.functionals[1].prox(y[6:], tau))


def _brute_prox(obj, y, starts=2, seed=0):
    """Best of a few Powell runs on a tiny non-smooth objective."""
    rng = np.random.default_rng(seed)
    best = None
    for s in range(starts):
        x0 = y.ravel() if s == 0 else y.ravel() + rng.normal(size=y.size)
        r = minimize(obj, x0, method="Powell", options={"xtol": 1e-12, "ftol": 1e-15,
                                                       "maxfev": 40_000})  # fmt: skip
        if best is None or r.fun < best.fun:
            best = r
    return best


@settings(max_examples=8, deadline=None, database=None)
@given(group_problems(tiny=True), st.sampled_from([0.1, 1.0, 3.0]))
def test_prox_is_the_minimiser_brute_force(problem, tau):
    f, shape, rng = problem
    y = rng.normal(size=shape)

    def obj(x):
        x = x.reshape(shape)
        return f(x) + float(np.sum((x - y) ** 2)) / (2 * tau)

    x = f.prox(y, tau)
    r = _brute_prox(obj, y)
    assert obj(x.ravel()) <= r.fun + 1e-12
    # strong convexity (modulus 1/τ): the brute-force point is within √(2τ·excess) of x
    excess = r.fun - obj(x.ravel())
    assert np.linalg.norm(r.x - x.ravel()) <= np.sqrt(2 * tau * max(excess, 0)) + 1e-6


def test_proxdual_is_the_constrained_minimiser_brute_force():
    """prox of τf* for a wall term: argmin_q τ<q, V> + ½‖q − y‖² over ‖q_f‖ ≤ c_f."""
    rng = np.random.default_rng(5)
    c = np.array([0.7, 0.2, 1.3])
    V = rng.normal(size=(3, 2))
    f = WallTerm(c, V, group_axes=(1,))
    tau = 0.6
    cons = [{"type": "ineq", "fun": (lambda x, i=i: c[i] ** 2 - np.sum(x.reshape(3, 2)[i] ** 2))}
            for i in range(3)]  # fmt: skip
    for _ in range(3):
        y = 2 * rng.normal(size=(3, 2))

        def obj(x, y=y):
            x = x.reshape(3, 2)
            return tau * np.sum(x * V) + 0.5 * np.sum((x - y) ** 2)

        q = f.proxdual(y, tau)
        r = minimize(obj, np.zeros(6), method="SLSQP", constraints=cons,
                     options={"ftol": 1e-14, "maxiter": 500})  # fmt: skip
        assert r.success
        np.testing.assert_allclose(q.ravel(), r.x, atol=1e-6)
        # SLSQP may sit a hair outside the balls; the exact answer is never worse than it
        # by more than that slack allows
        assert obj(q.ravel()) <= r.fun + 1e-7


def test_weighted_square_prox_brute_force():
    rng = np.random.default_rng(6)
    m, w = rng.uniform(0.3, 2, 4), rng.normal(size=4)
    f = WeightedSquare(m, w)
    y, tau = rng.normal(size=4), 0.7
    r = minimize(lambda x: f(x) + np.sum((x - y) ** 2) / (2 * tau), y, method="BFGS",
                 options={"gtol": 1e-12})  # fmt: skip
    np.testing.assert_allclose(f.prox(y, tau), r.x, atol=1e-7)


def test_rescaled_functionals_are_exact_changes_of_units():
    rng = np.random.default_rng(7)
    y = rng.normal(size=(4, 2, 3))
    fs = [GroupNorm(rng.uniform(0, 1, (3,)), (0, 1)),
          WallTerm(rng.uniform(0, 1, (4, 3)), rng.normal(size=(4, 2, 3)), (1,)),
          WeightedSquare(rng.uniform(0.5, 2, (4, 2, 3)), rng.normal(size=(4, 2, 3)))]  # fmt: skip
    for f in fs:
        for a, b in ((3, 5), (-40, -90), (500, 1060)):
            # h(y) = f(2^a y) / 2^b, even where 2^b itself is not a float64
            expected = float(np.ldexp(f(np.ldexp(y, a)), -b))
            assert f.rescaled(a, b)(y) == pytest.approx(expected, rel=1e-13)
        h = f.rescaled(3, 5)
        assert np.all(np.isfinite(h.prox(y, 0.3)))


def test_validation_messages():
    mask = np.ones((3, 3), dtype=bool)
    with pytest.raises(ValueError, match="boolean"):
        ForwardDifference(np.ones((3, 3)))
    with pytest.raises(ValueError, match="one per axis"):
        ForwardDifference(mask, periodic=(True, False, True))
    with pytest.raises(ValueError, match="spacing"):
        SymmetricGradient(mask, spacing=0.0)
    with pytest.raises(ValueError, match="shape"):
        ForwardDifference(mask).apply(np.zeros((3, 4)))
    with pytest.raises(ValueError, match=">= 0"):
        GroupNorm(-1.0)
    with pytest.raises(ValueError, match="broadcast"):
        GroupNorm(np.ones(4), (0,))(np.ones((2, 3)))
