"""Round pipe: the exact 1D radial reduction of the duct's TV flow, against the derived law."""

import numpy as np
import pytest

import davinci_fluids as dv
from davinci_fluids import analytic
from davinci_fluids.analysis.plug_table import plug_table

pytestmark = pytest.mark.exact

KW = dict(friction=0.5, normal_stress=1.0, density=1.0, alpha=0.5, x0=0.5)


def pipe_run(cells, **extra):
    material = dv.DaVinciMaterial(KW["density"], KW["normal_stress"], KW["friction"])
    channel = dv.Channel(0.0, 1.0, cells, right=extra.pop("wall", dv.Wall(side="right")))
    solver = dv.ChannelGridSolver(
        material, dv.Forcing(extra.pop("gravity", 9.81)), channel, geometry="axisymmetric"
    )
    return dv.Simulation(
        solver, "1 - 0.5*(x/0.5)**2", t_end=0.05, dt=2.5e-4, snapshots=11, **extra
    ).run()


def centre_plug(ds):
    sel = (plug_table(ds)["left"] <= 1e-12) & (plug_table(ds)["time"] > 0)
    return (
        plug_table(ds)["time"][sel],
        plug_table(ds)["right"][sel],
        plug_table(ds)["velocity"][sel],
    )


def test_paraboloid_plug_radius_and_velocity_with_outer_flow():
    """R³ = 2γp x₀² t/(ρα) and V = U + gt − αR²/x₀² − γp t/(ρR) (docs/axisymmetric.md)."""
    errors = []
    for cells in (500, 1000, 2000):
        t, R, V = centre_plug(pipe_run(cells))
        R_exact = analytic.paraboloid_plug_radius(t, **KW)
        V_exact = analytic.paraboloid_plug_velocity(t, U=1.0, gravity=9.81, **KW)
        errors.append(np.max(np.abs(R / R_exact - 1)))
        assert np.max(np.abs(V / V_exact - 1)) < 1e-5
    assert errors[-1] < 1e-4 and errors[-1] < errors[0]
    # the channel's (PlugPosition) would be 4/3 smaller in R³: the 2D prefactor differs
    assert np.all(np.abs(R / analytic.parabolic_half_width(t, **KW) - (4 / 3) ** (1 / 3)) < 1e-3)


def test_pipe_budgets_and_jamming():
    """A column at rest in a frictional pipe jams iff ρgπR² ≤ γ_w p 2πR."""
    material = dv.DaVinciMaterial(1.0, 1.0, 0.5)
    threshold = 2 * 0.3 * 1.0 / (1.0 * 1.0)  # g* = 2γ_w p/(ρR)
    for g, moves in ((0.99 * threshold, False), (1.2 * threshold, True)):
        channel = dv.Channel(0.0, 1.0, 200, right=dv.Wall("frictional", 0.3, 0.0, "right"))
        solver = dv.ChannelGridSolver(material, dv.Forcing(g), channel, geometry="axisymmetric")
        ds = dv.Simulation(solver, 0.0, t_end=0.5, dt=0.01, snapshots=6).run()
        if moves:
            np.testing.assert_allclose(ds.velocity.values[-1], (g - threshold) * 0.5, rtol=1e-12)
        else:
            assert np.all(ds.velocity.values == 0.0)
        dp = ds.momentum - ds.momentum[0] - ds.impulse_forcing - ds.impulse_walls
        assert float(np.max(np.abs(dp))) < 1e-12


def test_axisymmetric_requires_r_from_zero():
    with pytest.raises(dv.ConfigError, match="geometry.x"):
        dv.ChannelGridSolver(
            dv.DaVinciMaterial(), dv.Forcing(), dv.Channel(0.5, 1.0, 10), geometry="axisymmetric"
        )
