"""Plug diagnostics of a 1D run (channel or pipe) from its snapshots: the plug map, the plug
table with (FrictionForce)/(Accel) and tracked and (PsiNormal) boundary speeds, ψ, the
friction stress on faces.  Pure functions of arrays: the time loop's plug tracker
(:mod:`davinci_fluids.simulation.plug_trackers`) and the front-tracking driver both call
:func:`channel_plug_variables`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from davinci_fluids._lazy import lazy_module
from davinci_fluids.analysis.plug_table import plug_table_variables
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

xr = lazy_module("xarray")  # loaded on first use: a validation does not need it

#: how plugs are told apart, written as the Dataset's ``plug_tolerance`` attribute
PLUG_TOLERANCE_RULE = "2*N*eps*max|u| (rounding bound of the kernel's local sums)"

#: plugs.csv columns: (units, long_name)
PLUG_COLUMNS = {
    "time": ("s", "time of the snapshot"),
    "plug_id": ("1", "persistent plug id"),
    "left": ("m", "left edge of the plug (sub-cell, from the outer field)"),
    "right": ("m", "right edge of the plug (sub-cell, from the outer field)"),
    "width": ("m", "plug width right - left"),
    "cells": ("1", "number of cells in the plug"),
    "velocity": ("m s-1", "plug velocity V"),
    "mass": ("kg m-2", "plug mass per unit area"),
    "friction_force": ("Pa", "net friction force on the plug per unit area"),
    "acceleration": ("m s-2", "plug acceleration dV/dt"),
    "at_wall": ("1", "1 if the plug touches a wall"),
    "boundary_speed_left": ("m s-1", "speed of the left edge, from the edge positions"),
    "boundary_speed_right": ("m s-1", "speed of the right edge, from the edge positions"),
    "psi_speed_left": ("m s-1", "speed of the left edge from psi (THEORY.md 2.3)"),
    "psi_speed_right": ("m s-1", "speed of the right edge from psi (THEORY.md 2.3)"),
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


def channel_plug_variables(
    *,
    times: np.ndarray,
    x: np.ndarray,
    dx: float,
    velocity: np.ndarray,
    plug_map: np.ndarray,
    rows: list[dict[str, float]],
    periodic: bool,
    friction_stress: np.ndarray | None = None,
    radial: bool = False,
) -> dict[str, Any]:
    """The Dataset variables of 1D plug diagnostics: ``psi``, ``plug_id``, the plug table
    keyed by (time, plug) (:mod:`davinci_fluids.analysis.plug_table`) and (with
    ``friction_stress``) the stress on faces with its ``x_face`` coordinate; ``times`` are the
    saved times the rows belong to.

    ``radial``: a round pipe's radial reduction, whose integrals are per unit length of pipe
    (plug masses and face forces get those units).
    """
    psi = np.array([psi_cells(v, dx, periodic=periodic) for v in velocity])
    out: dict[str, Any] = {
        "psi": (
            ("time", "x"), psi,
            {"units": "s-2", "long_name": "psi = 1/2 (dv/dx)^2, mean of the two face values (THEORY.md 2.3)"},
        ),
        "plug_id": (
            ("time", "x"), plug_map,
            {"units": "1", "long_name": "plug id (-1 outside plugs)"},
        ),
    }  # fmt: skip
    if friction_stress is not None:
        faces = np.concatenate((x - 0.5 * dx, [x[-1] + 0.5 * dx]))
        out["x_face"] = xr.DataArray(faces, dims=("x_face",), attrs={"units": "m"})
        long_name = "friction stress gamma*sigma_xx*sgn(dv/dx) on faces, last step"
        units = "Pa"
        if radial:
            long_name = (
                "friction force per unit length gamma*p*2*pi*r*sgn(dv/dr) on faces, last step"
            )
            units = "N m-1"
        out["friction_stress"] = (
            ("time", "x_face"),
            friction_stress,
            {"units": units, "long_name": long_name},
        )
    table = plug_table_variables(rows, times, PLUG_COLUMNS)
    if radial:
        # per unit length of pipe (integrals over the cross-section), not per unit area
        table["plug_mass"].attrs["units"] = "kg m-1"
        table["plug_friction_force"].attrs["units"] = "N m-1"
    out.update(table)
    return out
