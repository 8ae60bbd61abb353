"""The duct solver against exact results: calibrable sets, the paraboloid law, jamming, budgets.

Exact results from THEORY.md §4 and docs/duct.md; every tolerance below is set from a
measured error, and the refinement tests assert that the error shrinks.
"""

import numpy as np
import pytest
from duct_helpers import duct_run

import davinci_fluids as dv
from davinci_fluids.analysis.budgets import energy_residual, momentum_residual
from davinci_fluids.analysis.plug_table import plug_table
from davinci_fluids.errors import ConfigError, SimulationError
from davinci_fluids.geometry.duct import Duct
from davinci_fluids.solvers.duct import DuctSolver

pytestmark = pytest.mark.exact

XY = ("x", "y")


def test_elliptic_maximum_grows_as_cube_root_with_self_similar_shape():
    """v₀ = 1 − (x²/a² + y²/b²)/2: R_eq ∝ t^{1/3} and a shape that only scales (§4.4)."""
    duct = Duct.rectangle((-1, 1), (-1, 1), (64, 64))
    _, ds = duct_run(duct, v0="1 - 0.5*(x**2/0.25 + y**2)", t_end=0.08, dt=1e-3,
                     snapshots=9)  # fmt: skip
    sel = (np.hypot(plug_table(ds)["centroid_x"], plug_table(ds)["centroid_y"]) < 1e-9) & (
        plug_table(ds)["time"] > 0.015
    )
    t, R = plug_table(ds)["time"][sel], plug_table(ds)["equivalent_radius"][sel]
    slope = np.polyfit(np.log(t), np.log(R), 1)[0]
    aspect = (plug_table(ds)["bbox_x1"] - plug_table(ds)["bbox_x0"])[sel] / (
        plug_table(ds)["bbox_y1"] - plug_table(ds)["bbox_y0"]
    )[sel]
    print(f"elliptic: exponent {slope:.4f}, aspect ratios {np.round(aspect, 3)}")
    assert abs(slope - 1 / 3) < 0.03
    assert np.ptp(aspect) < 0.15 * aspect.mean()  # self-similar: the aspect ratio is kept
    assert aspect.mean() < 0.8  # narrower along x, where the curvature is 4× larger


@pytest.mark.parametrize("friction", [0.5, 1.0])
def test_round_duct_jams_below_threshold_and_slides_above(friction):
    """g* = 2 min(γ, γ_w) p/(ρR) (docs/duct.md): exactly at rest below, rigid slide above."""
    gamma_w, R = 0.5, 1.0
    g_star = 2 * min(friction, gamma_w) / R
    duct = Duct.disk(R, (64, 64), wall=dv.Wall("frictional", gamma_w, side="duct"))
    _, below = duct_run(duct, gravity=0.97 * g_star, friction=friction, t_end=0.05, dt=0.01,
                        snapshots=6)  # fmt: skip
    assert np.all(below.velocity.values[:, duct.mask] == 0.0)  # exactly at rest
    _, above = duct_run(duct, gravity=1.03 * g_star, friction=friction, t_end=0.05, dt=0.01,
                        snapshots=6)  # fmt: skip
    v = above.velocity.values[-1][duct.mask]
    assert v.max() > 0
    accel = v.max() / 0.05
    # rigid slide at g − g* (to the 0.4 % threshold error of the 64² grid)
    assert accel == pytest.approx(0.03 * g_star, abs=0.01 * g_star)
    if friction > gamma_w:
        assert np.ptp(v) == 0.0  # one rigid plug


def test_square_duct_corners_stay_stagnant_while_the_middle_flows():
    """γ = γ_w = 1, p = ρ = 1: flow starts at the Cheeger constant g_C = (2 + √π)/a (docs/duct.md).

    From rest, u = t φ with φ the prox of the constant g (one implicit step is exact): its
    top plateau g − g_C covers the Cheeger set (the square with corners rounded to
    a/(2 + √π)), and the corners outside the union of discs of radius 1/g stay exactly at
    rest.  The plateau converges at first order; the stagnant corners are exactly 0.
    """
    a = 1.0
    g_cheeger = (2 + np.sqrt(np.pi)) / a
    wall = dv.Wall("frictional", 1.0, side="duct")
    _, jammed = duct_run(Duct.rectangle((0, a), (0, a), (48, 48), wall=wall),
                         gravity=0.95 * g_cheeger, t_end=0.3, dt=0.1, snapshots=4)  # fmt: skip
    assert np.all(jammed.velocity.values == 0.0)
    g = 1.5 * g_cheeger
    errors = []
    for n in (32, 64):
        _, ds = duct_run(Duct.rectangle((0, a), (0, a), (n, n), wall=wall), gravity=g,
                         t_end=0.1, dt=0.1, snapshots=2)  # fmt: skip
        phi = ds.velocity.values[-1] / 0.1
        errors.append(abs(phi.max() - (g - g_cheeger)))
        assert phi[n // 2, n // 2] == phi.max() == phi[0, n // 2]  # the plateau reaches the walls
        for corner in (phi[0, 0], phi[0, -1], phi[-1, 0], phi[-1, -1]):
            assert corner == 0.0  # stagnant zones
        # at rest only near the corners: within the r × r corner squares, r = 1/g
        X, Y = np.meshgrid((np.arange(n) + 0.5) / n, (np.arange(n) + 0.5) / n)
        near = (np.minimum(X, 1 - X) < 1 / g + 1 / n) & (np.minimum(Y, 1 - Y) < 1 / g + 1 / n)
        assert np.all(near[phi == 0.0])
    order = np.log2(errors[0] / errors[1])
    print(f"square duct: plateau errors {np.round(errors, 4)} (n = 32, 64), order {order:.2f}")
    assert errors[1] < 0.1 and order > 0.7


def test_budgets_close_with_moving_wall_body_force_and_fields():
    """Momentum and energy identities of every step (THEORY.md §3), from the step's dual."""
    duct = Duct.disk(1.0, (40, 40), wall=dv.Wall("frictional", 0.7, "0.3*sin(20*t)", side="duct"))
    solver, ds = duct_run(
        duct, gravity=1.0, friction=0.6, v0="sin(3*x)*cos(2*y)", t_end=0.1, dt=0.005,
        density="1 + 0.3*x*y", pressure="1 + 0.2*y", body_force="2*sin(3*x)*cos(5*t)",
        tolerance=1e-10,
    )  # fmt: skip
    from davinci_fluids.analysis.budgets import Budget

    b0 = Budget(momentum=float(ds.momentum[0]), kinetic_energy=float(ds.kinetic_energy[0]))
    scale = float(np.max(np.abs(ds.kinetic_energy))) + float(np.max(ds.dissipation_friction))
    for j in range(1, ds.sizes["time"]):
        b = Budget(**{name: float(ds[name][j]) for name in Budget.__dataclass_fields__})
        assert abs(momentum_residual(b, b0)) < 1e-11 * max(1.0, abs(b.momentum))
        assert abs(energy_residual(b, b0)) < 1e-11 * scale
    assert np.all(np.diff(ds.dissipation_friction.values) >= 0)
    assert np.all(np.diff(ds.dissipation_numerical.values) >= 0)
    assert ds.impulse_walls.values[-1] != 0.0
    assert np.all(ds.step_gap.values <= 1e-10)


def test_plug_forces_are_boundary_integrals_of_the_step():
    """(FrictionForce), (Accel): the boundary flux of the step's dual moves the plug's momentum.

    The recorded acceleration, (friction force + gravity·mass)/mass, must equal the plug's
    momentum change over the last step, Σ_plug m (u − v)/(M Δt), computed from the velocity
    fields alone.
    """
    duct = Duct.disk(0.7, (42, 42))
    solver, ds = duct_run(duct, gravity=9.81, friction=0.5, v0="1 - 2*(x**2 + y**2)",
                          t_end=0.02, dt=1e-3, snapshots=[0.019, 0.02])  # fmt: skip
    t = plug_table(ds)["time"]
    checked = 0
    for rec in np.flatnonzero(t == 0.02):
        pid = plug_table(ds)["plug_id"][rec]
        cells = ds.plug_id.values[2] == pid
        m = solver.mass[cells]
        change = np.sum(m * (ds.velocity.values[2][cells] - ds.velocity.values[1][cells]))
        expected = change / (m.sum() * 1e-3)
        assert plug_table(ds)["acceleration"][rec] == pytest.approx(expected, rel=1e-9, abs=1e-9)
        checked += 1
    assert checked >= 2  # the central plug and the wall's ring
    centre = (t == 0.02) & (
        np.hypot(plug_table(ds)["centroid_x"], plug_table(ds)["centroid_y"]) < 1e-9
    )
    centre &= plug_table(ds)["touches_wall"] == 0
    # the central plug is slowed by friction on its rim: force < 0, acceleration < g (PlugAccel)
    assert plug_table(ds)["friction_force"][centre][0] < 0
    assert plug_table(ds)["acceleration"][centre][0] < 9.81


def test_resumed_duct_run_is_bitwise_equal(tmp_path):
    """A checkpoint carries the warm-start dual: resuming reproduces the run exactly."""
    from davinci_fluids.simulation.simulation import load_checkpoint

    duct = Duct.disk(0.7, (24, 24))
    _, full = duct_run(duct, gravity=1.0, friction=0.5, v0="1 - 2*(x**2 + y**2)",
                       t_end=0.01, dt=1e-3, snapshots=3)  # fmt: skip
    # run the first half, keep its checkpoint, and continue from it
    _, _ = duct_run(duct, gravity=1.0, friction=0.5, v0="1 - 2*(x**2 + y**2)", t_end=0.01,
                    dt=1e-3, snapshots=3, checkpoint_dir=tmp_path, checkpoint_every=1)  # fmt: skip
    state = load_checkpoint(tmp_path)
    assert state.status == "complete"
    material = dv.DaVinciMaterial(1.0, 1.0, 0.5, coordinates=XY)
    solver = DuctSolver(material, dv.Forcing(1.0, coordinates=XY), duct)
    sim = dv.Simulation(solver, "1 - 2*(x**2 + y**2)", t_end=0.01, dt=1e-3, snapshots=3,
                        progress=False)  # fmt: skip
    import pickle

    # rebuild the state of the first snapshot by running half and resuming
    half = dv.Simulation(DuctSolver(material, dv.Forcing(1.0, coordinates=XY), duct),
                         "1 - 2*(x**2 + y**2)", t_end=0.01, dt=1e-3, snapshots=3,
                         progress=False)  # fmt: skip
    half.plan = half.plan[:1]
    half.run()
    mid = pickle.loads(pickle.dumps(half.state))
    mid.solver_state = half.solver.get_state()
    resumed = sim.run(resume=mid)
    assert np.array_equal(resumed.velocity.values, full.velocity.values, equal_nan=True)
    assert np.array_equal(resumed.step_gap.values, full.step_gap.values)


def test_bad_duct_input_is_refused():
    duct = Duct.disk(1.0, (16, 16))
    material = dv.DaVinciMaterial(1.0, 1.0, 0.5, coordinates=XY)
    with pytest.raises(ConfigError, match="run.tolerance"):
        DuctSolver(material, dv.Forcing(0.0, coordinates=XY), duct, tolerance=1e-15)
    with pytest.raises(ConfigError, match="square"):
        DuctSolver(material, dv.Forcing(0.0, coordinates=XY),
                   Duct.rectangle((0, 2), (0, 1), (16, 16)))  # fmt: skip
    with pytest.raises(ConfigError, match="material.density"):
        DuctSolver(dv.DaVinciMaterial("1/(x - x)", 1.0, 0.5, coordinates=XY),
                   dv.Forcing(0.0, coordinates=XY), duct)  # fmt: skip
    with pytest.raises(ConfigError, match="no cells"):
        Duct.from_mask(np.zeros((8, 8), bool))
    # a gap that cannot be reached in the iteration budget: a clear error, not a wrong answer
    solver = DuctSolver(material, dv.Forcing(1.0, coordinates=XY), duct, max_iter=3)
    sim = dv.Simulation(solver, "1 - x**2 - y**2", t_end=0.01, dt=0.01, snapshots=2,
                        progress=False)  # fmt: skip
    with pytest.raises(SimulationError, match="could not certify"):
        sim.run()


def test_rectangle_periodic_in_x_is_the_channel():
    """A duct periodic in x with data uniform in x is the 1D channel in y, exactly.

    The 2D step must keep the field uniform in x (to the certificate) and reproduce the exact
    taut-string channel solver; its plugs are the channel's plugs, as bands.
    """
    ny, nx = 64, 16
    wall = dv.Wall("frictional", 0.3, side="duct")
    duct = Duct.rectangle((0, 0.25), (0, 1), (nx, ny), wall=wall, periodic=(True, False))
    _, ds = duct_run(duct, gravity=1.0, friction=0.5, v0="1 - 4*(y - 0.5)**2", t_end=0.1,
                     dt=0.005, snapshots=3, tolerance=1e-10)  # fmt: skip
    v = ds.velocity.values[-1]
    assert np.abs(v - v[:, :1]).max() <= 1e-12
    channel = dv.Channel(0.0, 1.0, ny, dv.Wall("frictional", 0.3, side="left"),
                         dv.Wall("frictional", 0.3, side="right"))  # fmt: skip
    solver = dv.ChannelGridSolver(dv.DaVinciMaterial(1.0, 1.0, 0.5), dv.Forcing(1.0), channel)
    one = dv.Simulation(solver, "1 - 4*(x - 0.5)**2", t_end=0.1, dt=0.005, snapshots=3,
                        progress=False).run()  # fmt: skip
    assert np.abs(v[:, 0] - one.velocity.values[-1]).max() < 1e-10
    last = plug_table(ds)["time"] == 0.1
    widths_2d = sorted(np.round((plug_table(ds)["bbox_y1"] - plug_table(ds)["bbox_y0"])[last], 12))
    last_1d = plug_table(one)["time"] == 0.1
    cells_1d = sorted(np.round(plug_table(one)["cells"][last_1d] / ny, 12))
    assert widths_2d == cells_1d  # the same plugs, as bands across the periodic direction
    band = plug_table(ds)["bbox_y1"][last] - plug_table(ds)["bbox_y0"][last]
    assert plug_table(ds)["area"][last] == pytest.approx(band * 0.25, rel=1e-12)
