"""Assemble a duct run's snapshots into an :class:`xarray.Dataset` with 2D plug diagnostics.

The Dataset of a duct run (``method = "duct"``):

- coordinates ``time`` [s], ``y``, ``x`` [m] (cell centres), ``step`` (every time step);
- ``mask`` (y, x): 1 inside the section;
- ``velocity``, ``psi``, ``plug_id``, ``friction_force_density`` on (time, y, x), NaN (−1)
  outside the section;
- ``gap`` (time): certified relative duality gap of the step that ended at each snapshot;
  ``step_time``, ``step_gap``, ``step_iterations`` (step): the same for every step;
- budget time series (:data:`davinci_fluids.analysis.budgets.BUDGET_VARIABLES_2D`, per
  unit length of duct);
- the plug table on dimension ``plug_record`` (variables ``plug_<column>``,
  :data:`PLUG_COLUMNS_2D`);
- attributes: the config, package version, solver settings, status, events.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import xarray as xr

from davinci_fluids._version import __version__
from davinci_fluids.analysis.budgets import BUDGET_VARIABLES_2D
from davinci_fluids.analysis.plugs2d import (
    PlugTracker2D,
    add_area_rates_2d,
    find_plugs_2d,
    plug_table_2d,
    plug_tolerance_2d,
    psi_2d,
)
from davinci_fluids.simulation.results import records_to_variables

#: plugs.csv columns of a duct run, with units (per unit length of duct)
PLUG_COLUMNS_2D = {
    "time": "s",
    "plug_id": "1",
    "area": "m2",
    "equivalent_radius": "m",
    "centroid_x": "m",
    "centroid_y": "m",
    "bbox_x0": "m",
    "bbox_x1": "m",
    "bbox_y0": "m",
    "bbox_y1": "m",
    "cells": "1",
    "velocity": "m s-1",
    "mass": "kg m-1",
    "friction_force": "N m-1",
    "acceleration": "m s-2",
    "touches_wall": "1",
    "area_rate": "m2 s-1",
    "psi_area_rate": "m2 s-1",
}
_INTEGER_COLUMNS = ("plug_id", "cells", "touches_wall")


def duct_plug_records(sim, times, velocity, flux, step_dt, impulse, unpolished_gap_abs):
    """Plug maps, records and events of a duct run's snapshots.

    A plug is a connected region (≥ ``min_cells`` cells) of equal velocity.  The solver's
    polish makes plugs bitwise uniform, so the comparison tolerance is the round-off bound.
    Where a step's polish was rejected (``unpolished_gap_abs`` finite), cells are only within
    ε = √(2 gap_abs / min m) of the exact solution, and neighbours within 2ε count as one
    plug (outside a plug, neighbours differ by about h|∇v|, far more).  Area rates: tracked
    (centred differences of the area between snapshots) and from (PsiNormal) on ψ.
    """
    solver = sim.solver
    duct = solver.duct
    mask = solver.mask
    x, y = duct.x_centers, duct.y_centers
    nt = times.size
    tracker = PlugTracker2D()
    id_maps = np.full(velocity.shape, -1, dtype=np.int32)
    psi = np.array([psi_2d(v, mask, duct.dx, duct.dy, periodic=duct.periodic) for v in velocity])
    m_min = float(solver.mass[mask].min())
    per_time: list[list[dict[str, float]]] = []
    for j in range(nt):
        u = velocity[j]
        tol = plug_tolerance_2d(u, mask)
        if np.isfinite(unpolished_gap_abs[j]):
            tol = max(tol, 2.0 * float(np.sqrt(2.0 * unpolished_gap_abs[j] / m_min)))
        labels = find_plugs_2d(u, mask, tol=tol, periodic=duct.periodic)
        ids = tracker.assign(labels, float(times[j]))
        id_maps[j] = ids
        per_time.append(
            plug_table_2d(
                float(times[j]), u, ids, mask, x, y, duct.dx, duct.dy, solver.mass,
                friction_impulse=flux[j], forcing_impulse=impulse[j], step_dt=step_dt[j],
                wall_cells=solver.wall_cells, periodic=duct.periodic,
            )
        )  # fmt: skip
    rows = [rec for records in per_time for rec in records]
    add_area_rates_2d(
        rows, times, id_maps, psi, velocity, duct.dx, duct.dy, mask=mask, periodic=duct.periodic
    )
    return id_maps, psi, rows, tracker.events


def build_duct_dataset(sim, state) -> xr.Dataset:
    """Dataset of a duct run (see module docstring)."""
    solver = sim.solver
    duct = solver.duct
    mask = solver.mask
    snaps = state.snapshots
    times, velocity, flux, step_dt, impulse = snaps.arrays()
    log = np.array(state.step_log, dtype=float).reshape(-1, 5)
    step_time, step_gap, step_iter = log[:, 0], log[:, 1], log[:, 2].astype(np.int64)
    # the step that ended at each snapshot (t = 0: none): its gap and whether it was polished
    gap = np.full(times.size, np.nan)
    gap_abs = np.full(times.size, np.nan)
    polished = np.ones(times.size, dtype=bool)
    where = {float(t): k for k, t in enumerate(step_time)}
    for j, t in enumerate(times[1:], start=1):
        k = where.get(float(t))
        if k is not None:
            gap[j], gap_abs[j], polished[j] = log[k, 1], log[k, 3], bool(log[k, 4])
    id_maps, psi, rows, events = duct_plug_records(
        sim, times, velocity, flux, step_dt, impulse, np.where(polished, np.nan, gap_abs)
    )
    outside = ~mask[None]
    with np.errstate(invalid="ignore", divide="ignore"):
        force_density = flux / (step_dt[:, None, None] * duct.dx * duct.dy)
    coords = {
        "time": ("time", times, {"units": "s", "long_name": "time"}),
        "y": ("y", duct.y_centers, {"units": "m", "long_name": "cell centre y"}),
        "x": ("x", duct.x_centers, {"units": "m", "long_name": "cell centre x"}),
    }
    dims = ("time", "y", "x")
    data = {
        "mask": (("y", "x"), mask.astype(np.int8), {"long_name": "1 inside the cross-section"}),
        "velocity": (dims, np.where(outside, np.nan, velocity),
                     {"units": "m s-1", "long_name": "velocity along the duct (z)"}),
        "psi": (dims, psi, {"units": "s-2", "long_name": "psi = 1/2 |grad v|^2 (THEORY.md 2.3)"}),
        "plug_id": (dims, id_maps, {"units": "1", "long_name": "plug id (-1 outside plugs)"}),
        "friction_force_density": (dims, np.where(outside, np.nan, force_density),
                                   {"units": "N m-3", "long_name":
                                    "net friction force per volume, last step (div of the "
                                    "Coulomb stress; wall friction in wall cells)"}),
        "gap": ("time", gap, {"units": "1", "long_name":
                              "certified relative duality gap of the step ending here"}),
        "step_time": ("step", step_time, {"units": "s", "long_name": "end time of each step"}),
        "step_gap": ("step", step_gap, {"units": "1",
                                        "long_name": "certified relative duality gap"}),
        "step_iterations": ("step", step_iter, {"units": "1",
                                                "long_name": "dual iterations of the step"}),
    }  # fmt: skip
    ds = xr.Dataset(data, coords=coords)
    for name, (long_name, units) in BUDGET_VARIABLES_2D.items():
        values = np.array([b[name] for b in snaps.budget])
        ds[name] = ("time", values, {"units": units, "long_name": long_name})
    ds = ds.assign(records_to_variables(rows, PLUG_COLUMNS_2D, _INTEGER_COLUMNS))
    ds.attrs.update(
        {
            "method": "duct",
            "status": state.status,
            "dt": sim.dt,
            "t_end": sim.t_end,
            "cells": list(duct.cells),
            "shape": duct.shape,
            "tolerance": solver.tolerance,
            "solver": "implicit Euler; certified 2D weighted TV prox (davinci_fluids.prox.tv2d,"
            " upwind TV, dual FISTA with restart, plug polish)",
            "steps_done": state.steps_done,
            **sim.provenance,
        }
    )
    ds.attrs["events"] = json.dumps([[t, kind, [int(i) for i in ids]] for t, kind, ids in events])
    ds.attrs["package"] = "davinci-fluids"
    ds.attrs["version"] = __version__
    return ds


def plug_records(ds: xr.Dataset) -> list[dict[str, Any]]:
    """The plug table of a duct Dataset as a list of dicts."""
    n = ds.sizes.get("plug_record", 0)
    return [{c: ds[f"plug_{c}"].values[i].item() for c in PLUG_COLUMNS_2D} for i in range(n)]
