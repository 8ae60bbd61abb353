"""Time-step convergence of the channel's implicit Euler with time-dependent forcing (first order)."""

import numpy as np
import pytest

from davinci_fluids.geometry import Channel
from davinci_fluids.model import DaVinciMaterial, Forcing
from davinci_fluids.simulation import Simulation
from davinci_fluids.solvers import ChannelGridSolver

pytestmark = pytest.mark.convergence


def plug_table(ds, pid):
    sel = (ds.plug_plug_id.values == pid) & (ds.plug_time.values > 0)
    return {
        c: ds[f"plug_{c}"].values[sel]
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
