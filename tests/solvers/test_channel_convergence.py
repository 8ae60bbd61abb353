"""Time-step convergence of the channel's implicit Euler with time-dependent forcing (first order)."""

import numpy as np
import pytest

from davinci_fluids.analysis.plug_table import plug_table
from davinci_fluids.geometry import Channel
from davinci_fluids.model import DaVinciMaterial, Forcing
from davinci_fluids.simulation import Simulation
from davinci_fluids.solvers import ChannelGridSolver

pytestmark = pytest.mark.convergence


def plug_series(ds, pid):
    sel = (plug_table(ds)["plug_id"] == pid) & (plug_table(ds)["time"] > 0)
    return {
        c: plug_table(ds)[c][sel]
        for c in ("time", "left", "right", "width", "velocity", "acceleration", "at_wall")
    }


def test_first_order_in_dt_with_time_dependent_forcing():
    """Implicit Euler: error ∝ Δt when a time-dependent, non-uniform force acts."""
    material = DaVinciMaterial(1.0, 1.0, 0.3)
    channel = Channel(-1.0, 1.0, 400)
    solver = ChannelGridSolver(material, Forcing(0.0, "3*sin(2*pi*x)*cos(8*t)"), channel)
    profile = "cos(pi*x)"

    def final(dt):
        return Simulation(solver, profile, t_end=0.4, dt=dt, snapshots=2).run().velocity.values[-1]

    reference = final(0.4 / 1024)
    dts = 0.4 / np.array([16, 32, 64])
    errors = [np.sqrt(np.mean((final(dt) - reference) ** 2)) for dt in dts]
    order = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert 0.85 < order < 1.15, (errors, order)


def test_plug_half_width_converges_at_second_order_in_space():
    """Free parabola without forcing: each step is the exact TV flow in time (THEORY.md §3),
    so the error of the half-width against (PlugPosition) is the grid's alone.  Sub-cell
    plug edges make it second order (measured 3.3e-4 at 500 cells to 3.0e-7 at 16 000)."""
    from davinci_fluids import analytic

    errors = []
    sizes = (500, 1000, 2000, 4000, 8000, 16000)
    for n in sizes:
        solver = ChannelGridSolver(DaVinciMaterial(1.0, 1.0, 0.5), Forcing(0.0), Channel(-1, 1, n))
        ds = Simulation(solver, "1 - 0.5*(x/0.5)**2", t_end=0.05, dt=0.01, snapshots=6).run()
        sel = (plug_table(ds)["at_wall"] == 0) & (plug_table(ds)["time"] > 0)
        t, half = plug_table(ds)["time"][sel], plug_table(ds)["width"][sel] / 2
        exact = analytic.parabolic_half_width(
            t, friction=0.5, normal_stress=1.0, density=1.0, alpha=0.5, x0=0.5
        )
        errors.append(np.max(np.abs(half / exact - 1)))
    order = -np.polyfit(np.log(sizes), np.log(errors), 1)[0]
    assert order > 1.8, (errors, order)
    assert errors[-1] < 1e-6
