"""A new model through the public extension points only, run by the same machinery.

The model is implicit scalar diffusion ∂ₜT = κ ΔT on a periodic 2D grid, written here and
nowhere in the package.  It implements the :class:`~davinci_fluids.Stepper` protocol,
registers a diagnostic tracker with :func:`~davinci_fluids.register_diagnostic` and a config
kind with :func:`~davinci_fluids.register_kind`, and runs through the package's own
:class:`~davinci_fluids.Simulation`, default trackers (snapshots, budgets, certificates),
Dataset assembler, checkpoints and ``davinci_fluids.run``.  The asserts are exact properties of
the discrete scheme: the decay factor of a Fourier mode, conservation of ∫T, and the energy
identity of implicit Euler.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import xarray as xr

import davinci_fluids as dv
from davinci_fluids.analysis.budgets import BudgetIncrement, energy_residual, momentum_residual
from davinci_fluids.io.config import GeometryBase
from davinci_fluids.io.registry import unregister_kind
from davinci_fluids.simulation import Contribution, TimeInterval
from davinci_fluids.simulation.checkpoint import load_checkpoint

pytestmark = pytest.mark.exact


class HeatReport:
    """A step report: the new field and the diffusive impulse of each cell."""

    def __init__(self, velocity: np.ndarray, change: np.ndarray, dt: float) -> None:
        self.velocity = velocity
        self.dt = dt
        self.terms = {"diffusion": dv.Term(change, "cells", "K m2", "diffusive change per cell")}
        self.certificate = None


class Heat2D:
    """Implicit Euler for ∂ₜT = κ ΔT with the 5-point Laplacian on a periodic grid."""

    name = "heat"
    fields = (dv.FieldSpec("temperature", "K", "temperature"),)
    diagnostics = ("peak",)

    def __init__(self, grid: dv.CartesianGrid, kappa: float) -> None:
        self.grid = grid
        self.kappa = kappa
        self.mass = grid.cell_volumes
        n0, n1 = grid.shape
        h0, h1 = grid.spacing

        def second_difference(n, h):
            d = sp.diags([np.ones(n - 1), -2 * np.ones(n), np.ones(n - 1)], [-1, 0, 1]).tolil()
            d[0, -1] = d[-1, 0] = 1.0  # periodic
            return d.tocsr() / h**2

        self.laplacian = sp.kronsum(second_difference(n1, h1), second_difference(n0, h0)).tocsc()
        self._factor: dict[float, object] = {}

    def initial_velocity(self, spec):
        coords = self.grid.coordinates()
        if callable(spec):
            return np.asarray(spec(**coords), dtype=float)
        return dv.Profile(spec, tuple(self.grid.axes), "initial.velocity")(**coords)

    def _solve(self, dt: float):
        if dt not in self._factor:
            eye = sp.identity(self.grid.size, format="csc")
            self._factor[dt] = spla.factorized(eye - dt * self.kappa * self.laplacian)
        return self._factor[dt]

    def step(self, velocity, t, dt):
        new = self._solve(dt)(velocity.ravel()).reshape(self.grid.shape)
        return HeatReport(new, self.mass * (new - velocity), dt)

    def blank_terms(self):
        return {"diffusion": np.full(self.grid.shape, np.nan)}

    def budget_increment(self, before, report, t_new):
        # implicit Euler: ½|u|² − ½|v|² = −Δt κ ⟨∇u, ∇u⟩ − ½|u − v|²  (mass-weighted)
        u = report.velocity
        dirichlet = -report.dt * self.kappa * float(np.sum(self.mass * u * (self.laplacian @ u.ravel())
                                                     .reshape(u.shape)))  # fmt: skip
        return BudgetIncrement(dissipation_friction=dirichlet,
                               dissipation_numerical=float(0.5 * np.sum(self.mass * (u - before) ** 2)))  # fmt: skip

    def get_state(self):
        return None

    def set_state(self, state):
        pass

    def settings(self):
        return {"solver": "implicit Euler, 5-point Laplacian (test model)", "kappa": self.kappa}

    def describe(self):
        return {"geometry": {"kind": "heat2d", "cells": list(self.grid.shape)},
                "material": {"friction": self.kappa}}  # fmt: skip


class PeakTracker(dv.Tracker):
    """max T on a time schedule: a diagnostic the package knows nothing about."""

    name = "peak"

    def __init__(self, every: float) -> None:
        self.schedule = TimeInterval(every)

    def initialize(self, sim, state):
        return [(0.0, float(np.max(state.velocity)))]

    def handle(self, sim, state, step, record):
        record.append((step.t, float(np.max(step.report.velocity))))

    def finalize(self, sim, state):
        rec = np.array(state.records[self.name])
        return Contribution(
            variables={"peak": ("peak_time", rec[:, 1], {"units": "K"})},
            coords={"peak_time": ("peak_time", rec[:, 0], {"units": "s"})},
            attrs={"peak_tracker": "max T every 0.01 s"},
        )


@pytest.fixture(autouse=True)
def _peak_diagnostic():
    dv.register_diagnostic("peak", lambda stepper: PeakTracker(0.01))
    yield


def _grid(n=16):
    return dv.CartesianGrid(("y", "x"), (0.0, 0.0), (1.0, 1.0), (n, n), (True, True))


def mode(x, y):
    return np.cos(2 * np.pi * x) * np.cos(2 * np.pi * y)


def test_new_model_runs_through_simulation_trackers_and_dataset(tmp_path):
    n, kappa, dt, t_end = 16, 0.01, 0.005, 0.05
    grid = _grid(n)
    sim = dv.Simulation(Heat2D(grid, kappa), mode, t_end=t_end, dt=dt, snapshots=6,
                        checkpoint_dir=tmp_path)  # fmt: skip
    ds = sim.run()
    assert isinstance(ds, xr.Dataset) and ds.attrs["status"] == "complete"
    assert ds.temperature.dims == ("time", "y", "x") and ds.temperature.attrs["units"] == "K"
    assert ds.attrs["method"] == "heat" and ds.attrs["kappa"] == kappa
    # provenance as for any run: a config rebuilt from the objects, parameters, version
    assert 'kind = "heat2d"' in ds.attrs["config"] and "parameters" in ds.attrs
    # exact: the discrete Fourier mode decays by 1/(1 + Δt κ λ_h) per step
    h = 1.0 / n
    lam = 2 * (4 / h**2) * np.sin(np.pi * h) ** 2
    steps = np.rint(ds.time.values / dt)
    expected = (
        mode(*np.meshgrid(grid.centers("x"), grid.centers("y")))[None]
        * (1 + dt * kappa * lam) ** -steps[:, None, None]
    )
    np.testing.assert_allclose(ds.temperature.values, expected, rtol=0, atol=1e-13)
    # the package's budget tracker: ∫T conserved, energy identity closes to round-off
    assert np.ptp(ds.momentum.values) < 1e-14
    rec = sim.state.records["budgets"]
    assert abs(momentum_residual(rec.budget, rec.initial)) < 1e-14
    assert abs(energy_residual(rec.budget, rec.initial)) < 1e-15
    assert np.all(np.diff(ds.kinetic_energy.values) < 0)
    # the registered diagnostic ran on its own schedule, and the checkpoint carries it
    assert ds.peak.sizes["peak_time"] == 6 and ds.attrs["peak_tracker"]
    np.testing.assert_allclose(ds.peak.values, expected.max(axis=(1, 2)), atol=1e-13)
    assert "peak" in load_checkpoint(tmp_path).records


def test_resume_of_the_new_model_is_bitwise(tmp_path):
    grid = _grid(12)
    full = dv.Simulation(Heat2D(grid, 0.02), mode, t_end=0.04, dt=0.004, snapshots=5).run()
    sim = dv.Simulation(Heat2D(grid, 0.02), mode, t_end=0.04, dt=0.004, snapshots=5,
                        checkpoint_dir=tmp_path, checkpoint_every=3)  # fmt: skip
    part = load_partial(sim, tmp_path, steps=5)
    resumed = dv.Simulation(Heat2D(grid, 0.02), mode, t_end=0.04, dt=0.004, snapshots=5,
                            checkpoint_dir=tmp_path).run(resume=part)  # fmt: skip
    xr.testing.assert_identical(full.drop_attrs(), resumed.drop_attrs())


def load_partial(sim, directory, steps):
    """Run ``steps`` steps of ``sim`` by hand and return its last checkpoint's state."""
    state = sim._fresh_state()
    sim.state = state

    class _Bar:
        def update(self, n):
            pass

    for _ in range(steps):
        sim._step(state, _Bar())
    return load_checkpoint(directory)


class HeatGeometry(GeometryBase):
    """The ``[geometry]`` table of the test kind."""

    kind: Literal["heat2d"] = "heat2d"
    cells: tuple[int, int] = (16, 16)


def _build_heat(config):
    ny, nx = config.geometry.cells
    grid = dv.CartesianGrid(("y", "x"), (0.0, 0.0), (1.0, 1.0), (ny, nx), (True, True))
    return dv.Built(Heat2D(grid, config.material.friction), grid, {}, f"heat, {ny}x{nx}")


def test_a_registered_config_kind_runs_from_a_config_dict(tmp_path):
    dv.register_kind(dv.Kind("heat2d", HeatGeometry, _build_heat,
                             "cos(2*pi*x)*cos(2*pi*y)"))  # fmt: skip
    try:
        config = {"geometry": {"kind": "heat2d", "cells": [16, 16]},
                  "material": {"friction": 0.01},
                  "run": {"t_end": 0.05, "dt": 0.005, "snapshots": 6},
                  "output": {"figures": False}}  # fmt: skip
        ds = dv.run(config, out_dir=tmp_path)
        direct = dv.Simulation(Heat2D(_grid(16), 0.01), mode, t_end=0.05, dt=0.005,
                               snapshots=6).run()  # fmt: skip
        np.testing.assert_array_equal(ds.temperature.values, direct.temperature.values)
        assert (tmp_path / "result.nc").exists() and 'kind = "heat2d"' in ds.attrs["config"]
        with pytest.raises(dv.ConfigError, match="geometry.radius: not used by kind = 'heat2d'"):
            dv.run({"geometry": {"kind": "heat2d", "radius": 1.0}})
    finally:
        unregister_kind("heat2d")
    with pytest.raises(dv.ConfigError, match="geometry.kind: must be one of"):
        dv.run({"geometry": {"kind": "heat2d"}})
