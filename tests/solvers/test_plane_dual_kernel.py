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
    results = []
    before = numba.get_num_threads()
    try:
        for threads in (1, 2):
            # a fresh problem each time: the stored energy's warm starts change as it runs
            prob = _problem(*random_problem(11, "log"))
            rng = np.random.default_rng(12)
            q = prob.g.project(rng.normal(size=prob.K.range_shape) * 0.1)
            z = prob.K.adjoint(q)
            numba.set_num_threads(threads)
            inner = compile_inner_loop(prob.m, prob.w, prob.K, prob.g)
            results.append(inner(60, 1.0, 1.0 / prob.lipschitz, q, q, z, z))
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
    runs = [solve_certified(mass, data, ops, fns, tol=1e-10, rescale=False, inner_loop=loop)
            for loop in (None, compile_inner_loop)]  # fmt: skip
    for r in runs:
        assert r.converged, r.message
    bound = sum(math.sqrt(2.0 * max(r.gap_abs, 0.0)) for r in runs)
    dist = math.sqrt(float(np.sum(mass * (runs[0].u - runs[1].u) ** 2)))
    assert dist <= bound + 1e-14
    assert runs[0].iterations == runs[1].iterations  # the same iterates, so the same checks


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
