"""Assemble a run's snapshots into an :class:`xarray.Dataset` with plug diagnostics.

The Dataset is the one product of a run, for the Python API and the CLI alike:

- coordinates ``time`` [s], ``x`` [m] (cell centres), ``x_face`` [m];
- ``velocity``, ``psi``, ``plug_id`` on (time, x); ``friction_stress`` on (time, x_face);
- budget time series (:data:`davinci_fluids.analysis.budgets.BUDGET_VARIABLES`);
- the plug table on dimension ``plug_record`` (variables ``plug_<column>``);
- attributes: the config, package version, solver settings and status.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import xarray as xr

from davinci_fluids._version import __version__
from davinci_fluids.analysis.budgets import BUDGET_VARIABLES, BUDGET_VARIABLES_2D
from davinci_fluids.analysis.plugs import (
    PlugRun,
    PlugTracker,
    cells_of,
    edge_position,
    find_plugs,
    plug_tolerance,
    psi_cells,
    psi_faces,
    psi_front_speed,
)

#: plugs.csv columns, with units
PLUG_COLUMNS = {
    "time": "s",
    "plug_id": "1",
    "left": "m",
    "right": "m",
    "width": "m",
    "cells": "1",
    "velocity": "m s-1",
    "mass": "kg m-2",
    "friction_force": "Pa",
    "acceleration": "m s-2",
    "at_wall": "1",
    "boundary_speed_left": "m s-1",
    "boundary_speed_right": "m s-1",
    "psi_speed_left": "m s-1",
    "psi_speed_right": "m s-1",
}


def grid_plug_records(
    times: np.ndarray,
    velocity: np.ndarray,
    flux: np.ndarray,
    step_dt: np.ndarray,
    impulse: np.ndarray,
    x: np.ndarray,
    dx: float,
    mass: np.ndarray,
    periodic: bool,
    axis: bool = False,
) -> tuple[np.ndarray, list[dict[str, float]], list[tuple[float, str, tuple[int, ...]]]]:
    """Detect and track plugs in gridded snapshots; forces from the face fluxes.

    ``axis``: the left end is a round pipe's axis r = 0, not a wall (``at_wall`` is then set
    only by the right end, the pipe wall).

    Returns the (time, x) plug-id map, one record per plug per snapshot, and the events.
    The friction force on a plug is the boundary integral (FrictionForce): the friction stress
    on its two end faces, (s_stop − s_start)/Δt; the acceleration is (Accel), total force over
    (PlugMass).  Tracked boundary speeds are centred differences of the edges between
    snapshots; ψ speeds come from (PsiNormal) in weak form on the same snapshots.
    """
    nt, n = velocity.shape
    tracker = PlugTracker(n)
    plug_map = np.full((nt, n), -1, dtype=np.int32)
    per_time: list[dict[int, dict[str, float]]] = []
    runs_at: list[dict[int, Any]] = []
    # ψ on faces, where the gradients live: a face next to a plug edge carries ½((u_out − V)/Δx)²,
    # which varies continuously as the true edge crosses the cell, so the weak-form (PsiNormal)
    # speed is not quantised to whole cells
    psi = np.array([psi_faces(v, dx) for v in velocity])
    for j in range(nt):
        u = velocity[j]
        runs = find_plugs(u, periodic=periodic, tol=plug_tolerance(u))
        ids = tracker.assign(runs, float(times[j]))
        records: dict[int, dict[str, float]] = {}
        for run, pid in zip(runs, ids, strict=True):
            cells = cells_of(run, n)
            plug_map[j, cells] = pid
            whole = run.stop - run.start >= n
            at_wall = (not periodic) and ((run.start == 0 and not axis) or run.stop == n)
            if whole:
                left, right = x[0] - 0.5 * dx, x[-1] + 0.5 * dx
            else:
                left = (
                    x[0] - 0.5 * dx
                    if (run.start == 0 and not periodic)
                    else edge_position(u, x, dx, run.start, run.start - 1, n, periodic)
                )
                right = (
                    x[-1] + 0.5 * dx
                    if (run.stop == n and not periodic)
                    else edge_position(u, x, dx, run.stop - 1, run.stop, n, periodic)
                )
            plug_mass = float(np.sum(mass[cells]))
            if np.isfinite(step_dt[j]):
                # the plug's end faces; a whole periodic plug has the seam on both sides (net 0)
                stop_face = run.stop % n if periodic else run.stop
                fr = float(flux[j, stop_face] - flux[j, run.start]) / step_dt[j]
                accel = (fr + float(np.sum(impulse[j, cells])) / step_dt[j]) / plug_mass
            else:  # t = 0: no step has acted yet
                fr = accel = float("nan")
            width = right - left
            if periodic:  # report edges inside [a, b); a plug across the seam has left > right
                a = x[0] - 0.5 * dx
                left, right = a + (left - a) % (n * dx), a + (right - a) % (n * dx)
            records[pid] = dict(
                time=float(times[j]), plug_id=pid, left=left, right=right, width=width,
                cells=int(cells.size), velocity=float(u[cells[0]]), mass=plug_mass,
                friction_force=fr, acceleration=accel, at_wall=int(at_wall),
            )  # fmt: skip
        per_time.append(records)
        runs_at.append(dict(zip(ids, runs, strict=True)))
    _boundary_speeds(times, per_time, runs_at, psi, dx, n, periodic)
    rows = [rec for records in per_time for rec in records.values()]
    return plug_map, rows, tracker.events


def _boundary_speeds(times, per_time, runs_at, psi, dx, n, periodic, tracked=True) -> None:
    """Fill tracked and (PsiNormal) boundary speeds for plugs seen at neighbouring times.

    ``runs_at[j][pid]`` is the plug's cell run at snapshot j and ``psi`` ψ on faces.  With
    ``tracked=False`` the records keep their own boundary speeds (front tracking reports
    exact ones) and only the ψ speeds are added.
    """
    nt = len(per_time)
    for j in range(nt):
        for pid, rec in per_time[j].items():
            for side in ("left", "right"):
                if tracked:
                    rec[f"boundary_speed_{side}"] = float("nan")
                rec[f"psi_speed_{side}"] = float("nan")
            lo_j, hi_j = max(j - 1, 0), min(j + 1, nt - 1)
            if lo_j == hi_j or pid not in runs_at[lo_j] or pid not in runs_at[hi_j]:
                continue
            span = times[hi_j] - times[lo_j]
            if tracked:
                a, b = per_time[lo_j][pid], per_time[hi_j][pid]
                for side in ("left", "right"):
                    rec[f"boundary_speed_{side}"] = (b[side] - a[side]) / span
            run_a, run_b = runs_at[lo_j][pid], runs_at[hi_j][pid]
            if periodic or run_a.stop - run_a.start >= n:
                continue  # windows across the seam are not needed for the diagnostics here
            # windows of faces containing the edge at both times, 3 cells of margin; the jump
            # [ψ] is the outer value one face beyond the edge face, at both times
            if run_a.start > 1 and run_b.start > 1:
                lo = max(min(run_a.start, run_b.start) - 4, 0)
                hi = min(max(run_a.start, run_b.start) + 2, n - 1)
                outer = 0.5 * (psi[lo_j][run_a.start - 2] + psi[hi_j][run_b.start - 2])
                rec["psi_speed_left"] = psi_front_speed(
                    psi[lo_j], psi[hi_j], span, dx, lo, hi, -outer
                )
            if run_a.stop < n - 1 and run_b.stop < n - 1:
                lo = max(min(run_a.stop, run_b.stop) - 3, 0)
                hi = min(max(run_a.stop, run_b.stop) + 3, n - 1)
                outer = 0.5 * (psi[lo_j][run_a.stop] + psi[hi_j][run_b.stop])
                rec["psi_speed_right"] = psi_front_speed(
                    psi[lo_j], psi[hi_j], span, dx, lo, hi, outer
                )


def add_psi_speeds(
    times: np.ndarray,
    velocity: np.ndarray,
    plug_map: np.ndarray,
    rows: list[dict[str, float]],
    dx: float,
) -> None:
    """(PsiNormal) edge speeds for plugs given as an id map (front tracking), in place."""
    nt, n = plug_map.shape
    per_time: list[dict[int, dict[str, float]]] = [{} for _ in range(nt)]
    index = {float(t): j for j, t in enumerate(times)}
    for rec in rows:
        per_time[index[float(rec["time"])]][int(rec["plug_id"])] = rec
    runs_at = []
    for j in range(nt):
        runs = {}
        for pid in per_time[j]:
            cells = np.flatnonzero(plug_map[j] == pid)
            if cells.size >= 2 and cells[-1] - cells[0] + 1 == cells.size:  # contiguous
                runs[pid] = PlugRun(int(cells[0]), int(cells[-1]) + 1)
        runs_at.append(runs)
    psi = np.array([psi_faces(v, dx) for v in velocity])
    _boundary_speeds(times, per_time, runs_at, psi, dx, n, periodic=False, tracked=False)


def records_to_variables(
    rows: list[dict[str, float]],
    columns: dict[str, str] = PLUG_COLUMNS,
    integer_columns: tuple[str, ...] = ("plug_id", "cells", "at_wall"),
) -> dict[str, xr.DataArray]:
    """The plug table as Dataset variables ``plug_<column>`` on dimension ``plug_record``."""
    out = {}
    for col, units in columns.items():
        values = np.array([r.get(col, np.nan) for r in rows], dtype=float)
        if col in integer_columns:
            values = values.astype(np.int64)
        out[f"plug_{col}"] = xr.DataArray(values, dims=("plug_record",), attrs={"units": units})
    return out


def assemble(
    *,
    times: np.ndarray,
    x: np.ndarray,
    dx: float,
    velocity: np.ndarray,
    plug_map: np.ndarray,
    rows: list[dict[str, float]],
    events: list,
    periodic: bool,
    budgets: dict[str, np.ndarray] | None,
    friction_stress: np.ndarray | None,
    attrs: dict[str, Any],
    budget_meta: dict[str, tuple[str, str]] = BUDGET_VARIABLES,
) -> xr.Dataset:
    """Build the Dataset from arrays (shared by the grid and front-tracking paths)."""
    psi = np.array([psi_cells(v, dx, periodic=periodic) for v in velocity])
    coords = {
        "time": ("time", times, {"units": "s", "long_name": "time"}),
        "x": ("x", x, {"units": "m", "long_name": "cell centre position"}),
    }
    data = {
        "velocity": (("time", "x"), velocity, {"units": "m s-1", "long_name": "velocity along z"}),
        "psi": (
            ("time", "x"), psi,
            {"units": "s-2", "long_name": "psi = 1/2 (dv/dx)^2, mean of the two face values (THEORY.md 2.3)"},
        ),
        "plug_id": (
            ("time", "x"), plug_map,
            {"units": "1", "long_name": "plug id (-1 outside plugs)"},
        ),
    }  # fmt: skip
    ds = xr.Dataset(data, coords=coords)
    if friction_stress is not None:
        ds = ds.assign_coords(
            x_face=("x_face", np.concatenate((x - 0.5 * dx, [x[-1] + 0.5 * dx])), {"units": "m"})
        )
        ds["friction_stress"] = (
            ("time", "x_face"), friction_stress,
            {"units": "Pa", "long_name": "friction stress gamma*sigma_xx*sgn(dv/dx) on faces, last step"},
        )  # fmt: skip
    for name, values in (budgets or {}).items():
        long_name, units = budget_meta[name]
        ds[name] = ("time", values, {"units": units, "long_name": long_name})
    ds = ds.assign(records_to_variables(rows))
    ds.attrs.update(attrs)
    ds.attrs["events"] = json.dumps([[t, kind, list(ids)] for t, kind, ids in events])
    ds.attrs["package"] = "davinci-fluids"
    ds.attrs["version"] = __version__
    return ds


def build_dataset(sim, state) -> xr.Dataset:
    """Dataset of a grid-solver run (see module docstring); duct runs: 2D layout."""
    solver = sim.solver
    if getattr(solver, "name", "") == "duct":
        from davinci_fluids.simulation.results_duct import build_duct_dataset

        return build_duct_dataset(sim, state)
    snaps = state.snapshots
    times, velocity, flux, step_dt, impulse = snaps.arrays()
    dx = solver.channel.dx
    periodic = solver.channel.periodic
    pipe = getattr(solver, "geometry", "planar") == "axisymmetric"
    plug_map, rows, events = grid_plug_records(
        times, velocity, flux, step_dt, impulse, solver.x, dx, solver.mass, periodic, pipe
    )
    budgets = {name: np.array([b[name] for b in snaps.budget]) for name in BUDGET_VARIABLES}
    with np.errstate(invalid="ignore"):
        stress = flux / step_dt[:, None]
    attrs = {
        "method": "grid",
        "status": state.status,
        "dt": sim.dt,
        "t_end": sim.t_end,
        "cells": solver.channel.cells,
        "solver": "implicit Euler; exact weighted taut-string TV prox (davinci_fluids.prox.tv1d)",
        "plug_tolerance": "2*N*eps*max|u| (rounding bound of the kernel's local sums)",
        "steps_done": state.steps_done,
        **sim.provenance,
    }
    if pipe:
        attrs["geometry"] = "pipe (exact radial reduction: x is the distance r from the axis)"
    ds = assemble(
        times=times, x=solver.x, dx=dx, velocity=velocity, plug_map=plug_map, rows=rows,
        events=events, periodic=periodic, budgets=budgets, friction_stress=stress, attrs=attrs,
        budget_meta=BUDGET_VARIABLES_2D if pipe else BUDGET_VARIABLES,
    )  # fmt: skip
    if pipe:
        # per unit length of pipe (integrals over the cross-section), not per unit area
        ds.x.attrs["long_name"] = "cell centre distance r from the pipe axis"
        ds.plug_mass.attrs["units"] = "kg m-1"
        ds.plug_friction_force.attrs["units"] = "N m-1"
        ds.friction_stress.attrs["long_name"] = (
            "friction force per unit length gamma*p*2*pi*r*sgn(dv/dr) on faces, last step"
        )
        ds.friction_stress.attrs["units"] = "N m-1"
    return ds
