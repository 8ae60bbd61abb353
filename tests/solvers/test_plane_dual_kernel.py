"""The compiled inner loop of the certified dual solver against its readable twin."""

import math

import numba
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from davinci_fluids.model.pressure import make_equation_of_state
from davinci_fluids.prox.operators import (
    ForwardDifference,
    GroupNorm,
    SeparableSum,
    Stacked,
    WallTerm,
)
from davinci_fluids.prox.primal_dual import (
    _fista_iterations,
    _gram_bound,
    _Problem,
    solve_certified,
)
from davinci_fluids.solvers.plane._dual_kernel import compile_inner_loop, pairwise_sum
from davinci_fluids.solvers.plane.energy import StoredEnergy
from davinci_fluids.solvers.plane.mac import SparseOperator

pytestmark = pytest.mark.exact  # twins and certificates (docs/developer.md, "Tests")

LAWS = {
    "log": {"law": "log", "scale": 1.0 / np.log(2.0), "max_density": 2.0},
    "power": {"law": "power", "scale": 2.0, "max_density": 2.0, "exponent": 2.0},
}


def random_problem(seed: int, law: str = "log", group: int = 9):
    """A random ½‖u − w‖²_M + G(K₀u) + Σ κ‖K₁u‖ + Σ c|K₂u − V| with the plane's three block
    kinds: the stored energy of a closed-form law, group norms and wall terms."""
    rng = np.random.default_rng(seed)
    nu, cells, groups, walls = 30, 12, 7, 5
    mass = rng.uniform(0.5, 2.0, nu)
    data = rng.normal(size=nu)

    def block(rows):
        return sp.random(rows, nu, density=0.2, random_state=rng, format="csr") + sp.eye(
            rows, nu, format="csr"
        )

    eos = make_equation_of_state(**LAWS[law])
    rho = rng.uniform(0.2, 1.6, cells)
    phi = rng.normal(size=cells)
    ops = [SparseOperator(block(cells) * 0.3),
           SparseOperator(block(groups * group), range_shape=(groups, group)),
           SparseOperator(block(walls))]  # fmt: skip
    fns = [StoredEnergy(eos, rho, phi, area=0.7, scale=1.3),
           GroupNorm(rng.uniform(0.0, 0.5, groups), group_axes=(1,)),
           WallTerm(rng.uniform(0.0, 0.5, walls), rng.normal(size=walls))]  # fmt: skip
    return mass, data, ops, fns


def _problem(mass, data, ops, fns):
    K = Stacked(ops)
    return _Problem(mass, data, K, SeparableSum(fns, K.shapes))


@pytest.mark.parametrize("law", ["log", "power"])
@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), count=st.integers(1, 40))
def test_compiled_iterations_equal_the_python_twin(law, seed, count):
    """From the same random state, ``count`` compiled iterations give the twin's iterates: the
    same operations in the same order (bit for bit on this machine; 1e-12 allows a last-bit
    difference of exp/log between NumPy and the compiled libm)."""
    mass, data, ops, fns = random_problem(seed, law)
    prob = _problem(mass, data, ops, fns)
    inner = compile_inner_loop(prob.m, prob.w, prob.K, prob.g)
    assert inner is not None
    rng = np.random.default_rng(seed + 1)
    q = prob.g.project(rng.normal(size=prob.K.range_shape) * 0.1)
    q_old = prob.g.project(q + rng.normal(size=q.shape) * 0.01)
    z, z_old = prob.K.adjoint(q), prob.K.adjoint(q_old)
    tau = 1.0 / prob.lipschitz
    py = _fista_iterations(prob, count, 1.7, tau, q, q_old, z, z_old)
    nb = inner(count, 1.7, tau, q, q_old, z, z_old)
    assert nb[5] == py[5]  # restarts
    assert nb[4] == pytest.approx(py[4], rel=1e-12)  # the momentum parameter t
    for a, b in zip(nb[:4], py[:4], strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * float(np.max(np.abs(b))))


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="numba has one thread here")
def test_compiled_iterations_do_not_depend_on_the_threads():
    """The parallel loops compute each entry on one thread with a serial loop's operations:
    one thread and two give the same iterates, bit for bit."""

    def run():
        # a fresh problem each time: the stored energy's warm starts change as it runs
        prob = _problem(*random_problem(11, "log"))
        rng = np.random.default_rng(12)
        q = prob.g.project(rng.normal(size=prob.K.range_shape) * 0.1)
        z = prob.K.adjoint(q)
        inner = compile_inner_loop(prob.m, prob.w, prob.K, prob.g)
        return inner(60, 1.0, 1.0 / prob.lipschitz, q, q, z, z)

    _assert_thread_independent(run)


def _assert_thread_independent(run):
    """``run()`` under one numba thread and under two gives the same iterates, bit for bit."""
    results = []
    before = numba.get_num_threads()
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            results.append(run())
    finally:
        numba.set_num_threads(before)
    for a, b in zip(results[0][:5], results[1][:5], strict=True):
        assert np.array_equal(a, b)
    assert results[0][5] == results[1][5]


@pytest.mark.parametrize("law", ["log", "power"])
def test_compiled_solve_is_certified_and_agrees_with_python(law):
    """The whole certified solve, compiled and not: both converge, and their answers lie within
    the distance their certificates allow (½‖u − u*‖²_M ≤ gap_abs)."""
    mass, data, ops, fns = random_problem(7, law)
    runs = _assert_solves_agree(mass, data, ops, fns, tol=1e-10)
    assert runs[0].iterations == runs[1].iterations  # the same iterates, so the same checks


def _assert_solves_agree(mass, data, K, g, tol):
    """The certified solve with the Python loop and with the compiled one: both converge, and
    their answers lie within the distance their certificates allow (½‖u − u*‖²_M ≤ gap_abs).
    Returns the two results."""
    runs = [solve_certified(mass, data, K, g, tol=tol, rescale=False, inner_loop=loop)
            for loop in (None, compile_inner_loop)]  # fmt: skip
    for r in runs:
        assert r.converged, r.message
    bound = sum(math.sqrt(2.0 * max(r.gap_abs, 0.0)) for r in runs)
    dist = math.sqrt(float(np.sum(mass * (runs[0].u - runs[1].u) ** 2)))
    assert dist <= bound + 1e-14
    return runs


def test_pairwise_sum_rounds_as_numpy():
    rng = np.random.default_rng(3)
    for n in [0, 1, 7, 8, 9, 127, 128, 129, 1000, 4097, 100_003]:
        a = rng.normal(size=n) * 10.0 ** rng.uniform(-8, 8, size=n)
        assert pairwise_sum(a, 0, n) == np.sum(a)


def test_unsupported_parts_fall_back_to_python():
    """An operator without a CSR matrix, a law without a compiled twin or vector wall groups
    give None: the solver then keeps its Python loop."""
    mass, data, ops, fns = random_problem(1)
    assert compile_inner_loop(mass, data, Stacked(ops), SeparableSum(fns, Stacked(ops).shapes))
    expr = make_equation_of_state(law="expression", expression="rho**2/(2 - rho)",
                                  max_density=2.0)  # fmt: skip
    fns_expr = [StoredEnergy(expr, fns[0].rho, fns[0].phi, 0.7, 1.3), *fns[1:]]
    K = Stacked(ops)
    assert compile_inner_loop(mass, data, K, SeparableSum(fns_expr, K.shapes)) is None
    fd = ForwardDifference(np.ones((5, 6), dtype=bool))
    assert compile_inner_loop(1.0, np.zeros((5, 6)), fd, GroupNorm(0.1, (0,))) is None
    vec_wall = WallTerm(np.ones(5), np.zeros((5, 2)), group_axes=(1,))
    assert vec_wall.compiled_block((5, 2)) is None


@pytest.mark.parametrize("seed", [0, 3, 8])
def test_the_gram_bound_is_a_tight_upper_bound_of_the_dual_lipschitz_constant(seed):
    """Gershgorin's bound of M^{-1/2}KᵀK M^{-1/2}: above its largest eigenvalue (the dual
    gradient's Lipschitz constant, computed densely), never above the Schur bound the solver
    used before, and it is what _Problem steps with."""
    mass, data, ops, fns = random_problem(seed)
    prob = _problem(mass, data, ops, fns)
    A = np.vstack([op.matrix.toarray() for op in ops]) / np.sqrt(mass)
    lam = float(np.linalg.eigvalsh(A.T @ A).max())
    schur = prob.knorm**2 / prob.m_min
    assert lam <= prob.lipschitz * (1 + 1e-12)
    assert prob.lipschitz <= schur
    assert prob.lipschitz == pytest.approx(_gram_bound(prob.K, mass))


# --------------------------------------------------------------- the strain stencil (MAC grids)
LAYOUTS = [(nx, ny, px, py) for nx in (1, 2, 5) for ny in (1, 3, 4)
           for px in (False, True) for py in (False, True)]  # fmt: skip


@pytest.mark.parametrize(("nx", "ny", "px", "py"), LAYOUTS)
def test_the_strain_stencil_products_equal_the_matrix(nx, ny, px, py):
    """The compiled loop's matrix-free node groups: ``B u`` from the per-cell D_xx, D_yy and
    per-node shear, and ``Bᵀq`` from per-cell sums, equal the CSR matrix's products (the
    readable twin) to round-off on walled, periodic and degenerate (one-cell) grids."""
    from davinci_fluids.solvers.plane._dual_kernel import _strain_adjoint, _strain_rates
    from davinci_fluids.solvers.plane.mac import MacLayout, StrainOperator

    layout = MacLayout(nx, ny, 0.3, 0.2, (px, py))
    op = StrainOperator(layout, 1.7)
    st = op.stencil
    rng = np.random.default_rng(nx * 100 + ny * 10 + 2 * px + py)
    u = rng.normal(size=layout.n_unknowns)
    nodes = st.node_cells.shape[0]
    dxx, dyy, shear = np.empty(nx * ny), np.empty(nx * ny), np.empty(nodes)
    _strain_rates(u, st.cell_faces, st.inv_h, st.shear_faces, st.shear_coef, dxx, dyy, shear)
    # the groups as the kernel assembles them (_dual_step, kind STRAIN)
    cells = st.node_cells
    weight = st.node_weight[:, None]
    got = np.concatenate([1.7 * shear[:, None],
                          np.where(cells >= 0, 1.7 * (weight * dxx[np.maximum(cells, 0)]), 0.0),
                          np.where(cells >= 0, 1.7 * (weight * dyy[np.maximum(cells, 0)]), 0.0)],
                         axis=1)  # fmt: skip
    ref = op.apply(u)
    scale = max(float(np.max(np.abs(ref), initial=0.0)), 1e-300)
    np.testing.assert_allclose(got, ref, rtol=0, atol=4e-15 * scale)
    q = rng.normal(size=nodes * 9)
    z = np.zeros(layout.n_unknowns)
    _strain_adjoint(q, 0, 1.7, st.cell_slot, st.cell_weight, st.face_cells, st.face_sign,
                    st.face_nodes, st.face_node_coef, st.inv_h, st.n_u, np.empty(nx * ny),
                    np.empty(nx * ny), np.empty(nodes), z)  # fmt: skip
    ref_t = op.adjoint(q)
    scale = max(float(np.max(np.abs(ref_t), initial=0.0)), 1e-300)
    np.testing.assert_allclose(z, ref_t, rtol=0, atol=4e-15 * scale)


def _warm_start_restorer(stored: StoredEnergy):
    """A call that puts the stored energy's per-cell warm starts back to what they are now:
    every run of the loop updates them."""
    saved = stored.t_state.copy()

    def restore():
        stored.t_state[:] = saved

    return restore


def _captured_plane_problem(walls: str, gravity=(0.0, 0.0)):
    """The certified solve of a plane implicit step (MAC operators: divergence, strain-rate
    node groups, frictional walls), captured with a dual state from its iterations."""
    from plane_helpers import plane_solver, run_plane, walls_of

    import davinci_fluids.solvers.plane.implicit as implicit
    from davinci_fluids.model.boundary import Wall

    captured = {}

    def capture(mass, data, K, g):
        captured.setdefault("problem", (mass, data, K, g))
        return None  # the Python loop: the twin itself runs the solve

    sides = {}
    if walls == "shear":
        sides = {s: Wall(type="frictional", friction=0.4, velocity=v, side=s)
                 for s, v in (("bottom", -0.5), ("top", 0.5))}  # fmt: skip
    solver = plane_solver((7, 6), walls=walls_of(walls, **sides), friction=0.3,
                          gravity=gravity, tolerance=1e-8)  # fmt: skip
    original = implicit.compile_inner_loop
    implicit.compile_inner_loop = capture
    try:
        run_plane(solver, ["sin(6.28*y)", "0.5*cos(6.28*x)"], t_end=0.02, dt=0.02, snapshots=2)
    finally:
        implicit.compile_inner_loop = original
    return captured["problem"]


@pytest.mark.parametrize(("walls", "gravity"), [("periodic", (0.0, 0.0)),
                                                ("box", (0.0, -9.81)), ("shear", (0.0, 0.0))])  # fmt: skip
def test_compiled_iterations_with_the_strain_stencil_equal_the_python_twin(walls, gravity):
    """On the plane's own operators the compiled loop multiplies the node groups matrix-free
    (kind STRAIN): from the same state, 50 compiled iterations give the twin's iterates to
    round-off (the products' sums are ordered differently, so not bit for bit), and the
    whole certified solve agrees within its certificates."""
    from davinci_fluids.solvers.plane._dual_kernel import STRAIN

    mass, data, K, g = _captured_plane_problem(walls, gravity)
    prob = _Problem(mass, data, K, g)
    inner = compile_inner_loop(prob.m, prob.w, prob.K, prob.g)
    assert inner is not None and STRAIN in inner.kinds
    rng = np.random.default_rng(5)
    q = prob.g.project(rng.normal(size=prob.K.range_shape) * 1e-3)
    z = prob.K.adjoint(q)
    tau = 1.0 / prob.lipschitz
    restore = _warm_start_restorer(g.functionals[0])
    py = _fista_iterations(prob, 50, 1.0, tau, q, q, z, z)
    restore()
    nb = inner(50, 1.0, tau, q, q, z, z)
    assert nb[5] == py[5]
    for a, b in zip(nb[:4], py[:4], strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-11 * float(np.max(np.abs(b))))
    _assert_solves_agree(mass, data, K, g, tol=1e-9)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="numba has one thread here")
def test_the_strain_stencil_iterations_do_not_depend_on_the_threads():
    """The stencil's passes compute each entry on one thread in a fixed order: one thread and
    two give the same iterates, bit for bit."""
    mass, data, K, g = _captured_plane_problem("shear")
    prob = _Problem(mass, data, K, g)
    q = prob.g.project(np.random.default_rng(2).normal(size=prob.K.range_shape) * 1e-3)
    z = prob.K.adjoint(q)
    restore = _warm_start_restorer(g.functionals[0])

    def run():
        restore()
        inner = compile_inner_loop(prob.m, prob.w, prob.K, prob.g)
        return inner(40, 1.0, 1.0 / prob.lipschitz, q, q, z, z)

    _assert_thread_independent(run)


@pytest.mark.parametrize("law", ["log", "power"])
@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), infeasible=st.booleans())
def test_gap_terms_are_the_separate_calls_bit_for_bit(law, seed, infeasible):
    """``gap_terms`` (one pass per functional in a gap evaluation) returns exactly
    ``(f(y), f*(q), f(y) + f*(q) − <y, q>, sensitivity(|y|))`` of the separate methods, for
    the plane's stored energy, group norms, wall terms and their separable sum; with a dual
    outside a ball too (then f* and the Fenchel–Young term are +∞)."""
    mass, data, ops, fns = random_problem(seed, law)
    K = Stacked(ops)
    g = SeparableSum(fns, K.shapes)
    rng = np.random.default_rng(seed)
    y = rng.normal(size=K.range_shape) * 0.1
    q = g.project(rng.normal(size=K.range_shape) * 0.1)
    if infeasible:
        q = q * 100.0
    for f, a, b in [*zip(fns, g._split(y), g._split(q), strict=True), (g, y, q)]:
        expected = (f(a), f.conjugate(b), f.fenchel_young(a, b), f.sensitivity(np.abs(a)))
        assert f.gap_terms(a, b) == expected


@pytest.mark.parametrize("periodic", [(True, True), (False, True), (False, False)])
def test_the_strain_operator_reuses_the_grid_s_transpose_exactly(periodic):
    """StrainOperator scales the grid's cached Bᵀ and |B| instead of rebuilding them: the
    same CSR arrays and the same norm bound as a SparseOperator of the scaled matrix."""
    from davinci_fluids.solvers.plane.mac import MacLayout, SparseOperator, StrainOperator

    layout = MacLayout(9, 7, 0.1, 0.13, periodic)
    for factor in (0.37123, 2.5):
        cached = StrainOperator(layout, factor)
        fresh = SparseOperator(layout.strain_operator() * factor)
        for a, b in ((cached.matrix_t, fresh.matrix_t), (cached.abs_matrix, fresh.abs_matrix)):
            for part in ("indptr", "indices", "data"):
                assert np.array_equal(getattr(a, part), getattr(b, part))
        assert cached.norm_bound() == fresh.norm_bound()


@pytest.mark.parametrize("group_axes", [(), (0, 1)])
def test_a_strain_operator_under_other_groups_is_an_ordinary_csr_block(group_axes):
    """The stencil path assumes one ball per node group of nine: under scalar groups or one
    group over the whole block, the operator is multiplied by its CSR matrix, bit for bit the
    Python twin's iterates."""
    from davinci_fluids.solvers.plane._dual_kernel import STRAIN
    from davinci_fluids.solvers.plane.mac import MacLayout, StrainOperator

    layout = MacLayout(5, 4, 0.2, 0.25, (True, False))
    op = StrainOperator(layout, 1.3)
    rng = np.random.default_rng(4)
    mass = rng.uniform(0.5, 2.0, layout.n_unknowns)
    data = rng.normal(size=layout.n_unknowns)
    weights = 0.3 if group_axes else rng.uniform(0.0, 0.4, op.range_shape)
    K = Stacked([op])
    g = SeparableSum([GroupNorm(weights, group_axes=group_axes)], K.shapes)
    prob = _Problem(mass, data, K, g)
    inner = compile_inner_loop(prob.m, prob.w, prob.K, prob.g)
    assert inner is not None and STRAIN not in inner.kinds
    q = prob.g.project(rng.normal(size=prob.K.range_shape) * 0.1)
    z = prob.K.adjoint(q)
    tau = 1.0 / prob.lipschitz
    py = _fista_iterations(prob, 30, 1.0, tau, q, q, z, z)
    nb = inner(30, 1.0, tau, q, q, z, z)
    for a, b in zip(nb[:4], py[:4], strict=True):
        assert np.array_equal(a, b)
