"""The plane's dual solver set-up (stop 21): the friction block balanced against the pressure
block in the dual's metric, and the extrapolated warm start; and (stop 26) the averaged primal
candidate of the gap checks.  They change the solver's path, never the problem: the answers
agree within the certificates, the dual that leaves a step is in one form whatever the
balance, and a resumed run repeats the uninterrupted one bit for bit.
"""

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from plane_helpers import plane_solver, walls_of

import davinci_fluids.solvers.plane.implicit as implicit_module
from davinci_fluids.model.boundary import Wall
from davinci_fluids.solvers.plane.implicit import (
    AVERAGE_CHECKS,
    FRICTION_BLOCK_WEIGHT,
    dual_row_bound,
    friction_block_scale,
    implicit_step,
)

pytestmark = pytest.mark.exact

_F = "exp(-20*((x-0.5)**2+(y-0.5)**2))"
BUMP = [f"0.5*{_F}", _F]


# --- the row-sum bound ----------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), signed=st.booleans())
def test_the_row_bound_is_the_gram_row_sum_or_above_it(seed, signed):
    """max_i (|A| M⁻¹ |A|ᵀ 1)_i against the Gram matrix itself: equal to its largest row sum
    for a non-negative A, and never below the largest row sum of |A M⁻¹ Aᵀ| for a signed one
    (Gershgorin's bound of the block's dual curvature)."""
    rng = np.random.default_rng(seed)
    rows, cols = int(rng.integers(1, 30)), int(rng.integers(1, 30))
    A = sp.random(rows, cols, density=0.3, random_state=rng, format="csr")
    if signed:
        A.data = A.data * rng.choice([-1.0, 1.0], A.data.size)
    mass = rng.uniform(0.2, 5.0, cols)
    gram = (A @ sp.diags(1.0 / mass) @ A.T).toarray()
    exact = float(np.max(np.abs(gram).sum(axis=1), initial=0.0))
    bound = dual_row_bound(A, mass)
    if signed:
        assert bound >= exact * (1 - 1e-12)
    else:
        assert bound == pytest.approx(exact, rel=1e-12, abs=1e-300)


def test_the_block_scale_balances_the_bounds_and_none_is_unbalanced():
    rng = np.random.default_rng(3)
    P = sp.random(20, 30, density=0.2, random_state=rng, format="csr")
    F = sp.random(40, 30, density=0.2, random_state=rng, format="csr")
    mass = rng.uniform(0.5, 2.0, 30)
    s = friction_block_scale(P, F, mass, 3.0)
    assert dual_row_bound(s * F, mass) == pytest.approx(3.0 * dual_row_bound(P, mass), rel=1e-12)
    assert friction_block_scale(P, F, mass, None) == 1.0
    assert friction_block_scale(P, sp.csr_matrix((40, 30)), mass, 3.0) == 1.0


# --- one implicit step with and without the balance -------------------------------------------
def _step_problem(walled: bool, cells=(12, 12), velocity=BUMP, dt=0.01):
    """An implicit step of ``velocity`` (the bump) at friction 0.3: periodic on ``cells``, or
    in a 12 × 10 box with a moving frictional wall."""
    if walled:
        walls = walls_of("box", top=Wall(type="frictional", friction=0.4, velocity=0.5,
                                         side="top"))  # fmt: skip
        solver = plane_solver((12, 10), walls=walls, friction=0.3, gravity=(0.0, -1.0))
    else:
        solver = plane_solver(cells, friction=0.3)
    state = solver.initial_velocity(velocity)
    args = (solver.layout, solver.eos, state["density"], state["face_velocity_x"],
            state["face_velocity_y"], dt)  # fmt: skip
    kw = dict(friction=0.3, closure="strain_rate", background_stress=np.zeros((2, 2)),
              walls=solver._wall_specs(dt), gravity=solver.gravity_potential,
              potential=solver.potential)  # fmt: skip
    return solver, args, kw


def _velocity(res) -> np.ndarray:
    """The face velocities of an implicit step's result, as one unknown vector."""
    return np.concatenate([res.u.ravel(), res.w.ravel()])


@pytest.mark.parametrize("walled", [False, True])
def test_the_balance_changes_the_path_not_the_answer(walled):
    """Balanced (the default weight) and unbalanced solves of the same step: both certified,
    their velocities within the distance the two certificates allow (½‖v − v*‖²_M ≤ gap), and
    each one's dual warm-starts the other to a certificate at once, which it could not if the
    balanced dual left the step in its own scaling (checked: without the conversion back, the
    warm start took 354–397 iterations)."""
    solver, args, kw = _step_problem(walled)
    mass = np.concatenate([m.ravel() for m in solver.face_masses(args[2])])
    weights = (None, FRICTION_BLOCK_WEIGHT)
    runs = {w: implicit_step(*args, **kw, tol=1e-10, friction_weight=w) for w in weights}
    for r in runs.values():
        assert r.converged, r.message
    v = {w: _velocity(r) for w, r in runs.items()}
    dist = np.sqrt(np.sum(mass * (v[None] - v[FRICTION_BLOCK_WEIGHT]) ** 2))
    assert dist <= sum(np.sqrt(2 * r.gap_abs) for r in runs.values()) * (1 + 1e-6)
    for w, other in (weights, weights[::-1]):
        again = implicit_step(*args, **kw, tol=1e-10, friction_weight=w,
                              dual0=runs[other].dual)  # fmt: skip
        assert again.converged and again.iterations <= 20, (w, again.iterations)


def test_an_averaged_primal_is_certified_and_is_the_answer_within_the_certificates(monkeypatch):
    """The averaged primal candidate (``solve_certified``'s ``average_checks``): on a step of
    a weaker bump (half the benchmark's velocity, 32², the long-run benchmark's Δt) the
    certified primal is the mean of the last checks' iterates, and it is the minimiser within
    the certificate: its distance to a tolerance-1e-10 solve, and to the solve without the
    candidate, is at most what the two certificates allow (½‖v − v*‖²_M ≤ gap_abs each).
    Checked: this step is certified at 582 iterations with the candidate, 621 without."""
    solver, args, kw = _step_problem(False, cells=(32, 32), velocity=[f"0.2*{_F}", f"0.4*{_F}"],
                                     dt=0.9 * 0.4 / 32 / 1.5)  # fmt: skip
    mass = np.concatenate([m.ravel() for m in solver.face_masses(args[2])])
    averaged = implicit_step(*args, **kw, tol=1e-6)
    assert AVERAGE_CHECKS > 0 and averaged.converged, averaged.message
    assert "(averaged primal)" in averaged.message, averaged.message
    monkeypatch.setattr(implicit_module, "AVERAGE_CHECKS", 0)
    plain = implicit_step(*args, **kw, tol=1e-6)
    reference = implicit_step(*args, **kw, tol=1e-10)
    assert plain.converged and reference.converged
    assert "averaged" not in plain.message + reference.message
    for other in (plain, reference):
        dist = np.sqrt(np.sum(mass * (_velocity(averaged) - _velocity(other)) ** 2))
        bound = np.sqrt(2 * averaged.gap_abs) + np.sqrt(2 * other.gap_abs)
        assert dist <= bound * (1 + 1e-6), (dist, bound)


# --- the extrapolated warm start and the solver's state -------------------------------------
def _advance(solver, state, t, steps, dt):
    for _ in range(steps):
        state = solver.step(state, t, dt).velocity
        t += dt
    return state, t


def test_the_extrapolation_needs_two_substeps_of_the_same_size():
    solver = plane_solver((10, 10), friction=0.3, tolerance=1e-7)
    state = solver.initial_velocity(BUMP)
    dt = 0.004  # one CFL substep per step
    assert solver._extrapolated_dual(dt) == []
    state, t = _advance(solver, state, 0.0, 1, dt)
    assert solver._extrapolated_dual(dt) == []  # one substep only
    state, t = _advance(solver, state, t, 1, dt)
    assert solver._substep_sizes == (dt, dt)
    (guess,) = solver._extrapolated_dual(dt)
    np.testing.assert_array_equal(guess, 2 * solver._dual - solver._dual_previous)
    assert solver._extrapolated_dual(dt / 2) == []


def test_a_restored_state_continues_bit_for_bit():
    """Four steps in one go against two steps, the solver state through a new solver, and two
    more: the same fields, bit for bit (the extrapolation's second dual and the substep sizes
    are in the state).  A state written before stop 21 (no such keys) still runs."""
    dt = 0.004

    def make():
        return plane_solver((10, 10), friction=0.3, tolerance=1e-7)

    whole = make()
    end, _ = _advance(whole, whole.initial_velocity(BUMP), 0.0, 4, dt)
    first = make()
    mid, t = _advance(first, first.initial_velocity(BUMP), 0.0, 2, dt)
    saved = first.get_state()
    assert saved["dual_previous"] is not None and saved["substep_sizes"] == [dt, dt]
    second = make()
    second.set_state(saved)
    resumed, _ = _advance(second, mid, t, 2, dt)
    for name in ("density", "face_velocity_x", "face_velocity_y"):
        np.testing.assert_array_equal(resumed[name], end[name], err_msg=name)
    old = make()
    old.set_state({"dual": saved["dual"], "closure": saved["closure"]})
    legacy, _ = _advance(old, mid, t, 2, dt)
    scale = float(np.max(np.abs(end["face_velocity_y"])))
    np.testing.assert_allclose(legacy["face_velocity_y"], end["face_velocity_y"], rtol=0,
                               atol=1e-4 * scale)  # fmt: skip
