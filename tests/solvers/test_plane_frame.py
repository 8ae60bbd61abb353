"""The plane's solver scales are taken in the frame of the mean flow (Galilean invariance).

A uniform velocity along a periodic axis without frictional walls along it is a symmetry of the
implicit step's problem.  The stopping rule's energy scale and the rigid links' strain tolerance
are therefore measured relative to the mean flow along such axes: a carried flow is solved to
the same certificate and diagnosed with the same plugs as the flow at rest (docs/plane.md,
"Galilean invariance"; benchmarks/RESULTS.md 2c).
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plane_helpers import plane_solver, walls_of

from davinci_fluids.model.boundary import Wall
from davinci_fluids.solvers.plane.implicit import WallSpec, galilean_components, implicit_step
from davinci_fluids.solvers.plane.mac import MacLayout

pytestmark = pytest.mark.exact

_F = "exp(-20*((x-0.5)**2+(y-0.5)**2))"
BUMP = [f"0.5*{_F}", _F]


def _specs(**types):
    sides = {s: WallSpec("periodic") for s in ("left", "right", "bottom", "top")}
    for side, (kind, friction) in types.items():
        sides[side] = WallSpec(kind, friction)
    return sides


def test_which_axes_carry_a_galilean_symmetry():
    assert galilean_components((True, True), _specs()) == (True, True)
    # free-slip walls across y leave a uniform x velocity free; frictional ones fix the frame
    assert galilean_components((True, False), _specs(bottom=("free", 0.0),
                                                     top=("free", 0.0))) == (True, False)  # fmt: skip
    assert galilean_components((True, False), _specs(bottom=("frictional", 0.5),
                                                     top=("free", 0.0))) == (False, False)  # fmt: skip
    # a frictional wall without friction exerts no traction: as free slip
    assert galilean_components((True, False), _specs(bottom=("frictional", 0.0),
                                                     top=("free", 0.0))) == (True, False)  # fmt: skip
    walled_y = _specs(left=("free", 0.0), right=("frictional", 0.3))
    assert galilean_components((False, True), walled_y) == (False, False)
    # the model's walls answer the same questions
    walls = walls_of("shear", bottom=Wall(type="frictional", friction=0.5, side="bottom"))
    assert galilean_components(walls.periodic, walls) == (False, False)
    assert galilean_components(walls_of("channel").periodic, walls_of("channel")) == (False, True)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), px=st.booleans(), py=st.booleans(),
       sx=st.booleans(), sy=st.booleans())  # fmt: skip
def test_the_relative_velocity_has_no_mean_and_leaves_other_components_alone(seed, px, py, sx, sy):
    rng = np.random.default_rng(seed)
    nx, ny = (int(n) for n in rng.integers(2, 9, 2))
    lay = MacLayout(nx, ny, 1.0 / nx, 1.0 / ny, (px, py))
    v = rng.normal(size=lay.n_unknowns) + rng.normal(0, 10, 2).repeat([lay.n_u, lay.n_w])
    mass = rng.uniform(0.1, 3.0, lay.n_unknowns)
    rel = lay.relative_to_mean(v, mass, (sx, sy))
    for part, selected in ((slice(0, lay.n_u), sx), (slice(lay.n_u, None), sy)):
        if selected:
            scale = float(np.sum(mass[part] * np.abs(v[part])))
            assert abs(float(np.sum(mass[part] * rel[part]))) <= 1e-12 * scale
            # a shift, not a rescaling: the differences are kept
            assert np.allclose(np.diff(rel[part]), np.diff(v[part]), rtol=0, atol=1e-12 * scale)
        else:
            assert np.array_equal(rel[part], v[part])


def _step(solver, V, tol):
    """One implicit step of the bump carried by (V, 0) at uniform density: the problem is then
    exactly the one at rest shifted by V (the mass flux of a uniform velocity through a uniform
    density has no divergence, and a uniform velocity no strain)."""
    state = solver.initial_velocity([f"{V} + {BUMP[0]}", BUMP[1]])
    kw = dict(friction=0.3, closure="strain_rate", background_stress=np.zeros((2, 2)),
              walls=solver._wall_specs(0.01), gravity=solver.gravity_potential,
              potential=solver.potential, tol=tol)  # fmt: skip
    return implicit_step(solver.layout, solver.eos, state["density"], state["face_velocity_x"],
                         state["face_velocity_y"], 0.01, **kw)  # fmt: skip


@pytest.mark.parametrize("V", [0.5, 4.0])
def test_a_carried_step_is_solved_as_the_step_at_rest(V):
    """The same iterations, the same velocities less V to round-off, the same certified gap and
    the same rigid links.  Checked: with the scales of the lab frame (before stop 22) the step
    at rest took 114 iterations and the carried one 100 (V = 0.5) and 30 (V = 4), whose
    velocities were 1.7e-4 and 1.5e-3 away from the step at rest; the strain tolerance grew
    from 0.0106 to 0.0113 and 0.053, and 2 and 48 rigid links differed."""
    solver = plane_solver((12, 12), friction=0.3)
    rest, carried = _step(solver, 0.0, 1e-6), _step(solver, V, 1e-6)
    assert rest.converged and carried.converged
    assert carried.iterations == rest.iterations
    assert np.max(np.abs(carried.u - V - rest.u)) <= 1e-12 * (1 + V)
    assert np.max(np.abs(carried.w - rest.w)) <= 1e-12 * (1 + V)
    assert carried.gap_abs == pytest.approx(rest.gap_abs, rel=1e-6, abs=1e-300)
    # equal but for the round-off floor, which is the lab frame's by design (1e3 ε max|v| / h)
    floor = 1e3 * np.finfo(float).eps * (abs(V) + 2.0) / solver.layout.hx
    assert abs(solver.strain_tolerance(carried) - solver.strain_tolerance(rest)) <= floor
    for a, b in zip(solver.rigid_links(carried), solver.rigid_links(rest), strict=True):
        assert np.array_equal(a, b)


def test_a_uniform_translation_is_certified_at_the_round_off_floor():
    """No relative motion at all (uniform density and velocity): the frame-invariant energy
    scale vanishes, and so do |P| and |D|.  The step is certified at the gap's round-off
    floor, within the lab frame's target (``solve_certified``'s ``atol_limit``), and it
    leaves the translation exactly as it is.  Checked: without ``atol_limit`` every substep
    fails ("tol below the round-off estimate") and the run stops."""
    solver = plane_solver((10, 10), friction=0.3)
    state = solver.initial_velocity(["1.5", "0"])
    rep = solver.step(state, 0.0, 0.01)
    assert np.array_equal(rep.velocity["face_velocity_x"], state["face_velocity_x"])
    assert np.array_equal(rep.velocity["face_velocity_y"], state["face_velocity_y"])
    assert np.array_equal(rep.velocity["density"], state["density"])


def test_a_jammed_box_is_certified_against_the_pressure_friction_holds():
    """A jammed flow has no relative motion, but the pressure gradient that friction holds
    does not vanish.  The frame-invariant velocity scale is floored by the speed that held
    force gives in one step (``implicit.pressure_force_speed``, from the warm start): the
    steps after the first are certified against that scale, not at float64's round-off, the
    translation stays exactly uniform (the rigid polish) and every link reads rigid.

    The box: periodic, translating at (0.2, 0.1) as one plug, its density varying along x; the
    stress friction must supply, |P − P̄| ≲ 0.15, is well inside γP ≈ 0.5.  Checked: without
    the floor the later steps were certified at the round-off floor in 76–105 iterations
    (0–30 with it), their velocity was uniform only to 9e-11, and none of their links read
    rigid."""
    solver = plane_solver((16, 16), friction=0.5, density="1 + 0.1*sin(2*pi*x)")
    results = []
    substep = solver._substep

    def spy(*args, **kwargs):
        res, impulse = substep(*args, **kwargs)
        results.append(res)
        return res, impulse

    solver._substep = spy
    state = solver.initial_velocity(["0.2", "0.1"])
    reports = []
    dt = 0.01
    for k in range(4):
        reports.append(solver.step(state, k * dt, dt))
        state = reports[-1].velocity
    assert len(results) == 4  # one substep each
    u, w = state["face_velocity_x"], state["face_velocity_y"]
    # one rigid translation, uniform to the transport's round-off (its momenta divided by the
    # new masses), against 9e-11 without the floor; along y, where the density is uniform,
    # at its speed of the start (along x the pressure force ρ̂∇h gives the box a small
    # impulse: docs/plane.md, "Budgets")
    eps = np.finfo(float).eps
    assert np.ptp(u) <= 8 * eps * 0.2 and np.ptp(w) <= 8 * eps * 0.2
    assert w.flat[0] == pytest.approx(0.1, rel=1e-12)
    # the floor: Δt max|∂P/∂x| / ρ, with the log law's P' = P₀/(ρ_c − ρ) = 1/ln 2 at ρ = 1
    # where the gradient 0.1·2π of ρ is steepest (the discrete gradient of 16 cells: 0.6 %
    # less)
    held = dt * 0.1 * 2 * np.pi / np.log(2.0)
    assert results[0].force_speed == 0.0  # no warm start
    for res, rep in zip(results[1:], reports[1:], strict=True):
        assert res.converged and "at the round-off floor" not in res.message
        assert res.force_speed == pytest.approx(held, rel=0.02)
        for links in (rep.terms["rigid_links_x"].values, rep.terms["rigid_links_y"].values):
            assert np.all(links == 1.0)
