"""Plug diagnostics of a 2D cross-section run from its snapshots: plug maps, the plug table
with (PlugMass), (FrictionForce), (Accel) and area rates, ψ.  Pure functions of arrays, called
by the time loop's plug tracker (:mod:`davinci_fluids.simulation.plug_trackers`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from davinci_fluids._lazy import lazy_module
from davinci_fluids.analysis.plug_table import plug_rows, plug_table_variables
from davinci_fluids.analysis.plugs2d import (
    PlugTracker2D,
    add_area_rates_2d,
    find_plugs_2d,
    plug_table_2d,
    plug_tolerance_2d,
    psi_2d,
)

xr = lazy_module("xarray")  # loaded on first use: a validation does not need it

#: plugs.csv columns of a duct run: (units, long_name), per unit length of duct
PLUG_COLUMNS_2D = {
    "time": ("s", "time of the snapshot"),
    "plug_id": ("1", "persistent plug id"),
    "area": ("m2", "plug area (cells)"),
    "equivalent_radius": ("m", "radius of the disc of the plug's area (cells)"),
    "subcell_area": ("m2", "plug area inside its sub-cell edge"),
    "subcell_equivalent_radius": ("m", "radius of the disc of the sub-cell area"),
    "subcell_perimeter": ("m", "perimeter of the sub-cell edge"),
    "subcell_aspect_ratio": ("1", "minor over major axis of the sub-cell region (moments)"),
    "subcell_orientation": ("rad", "angle of the sub-cell region's major axis from x"),
    "centroid_x": ("m", "plug centroid x"),
    "centroid_y": ("m", "plug centroid y"),
    "bbox_x0": ("m", "bounding box: smallest x"),
    "bbox_x1": ("m", "bounding box: largest x"),
    "bbox_y0": ("m", "bounding box: smallest y"),
    "bbox_y1": ("m", "bounding box: largest y"),
    "cells": ("1", "number of cells in the plug"),
    "velocity": ("m s-1", "plug velocity V"),
    "mass": ("kg m-1", "plug mass per unit length along the duct"),
    "friction_force": ("N m-1", "net friction force on the plug per unit length"),
    "acceleration": ("m s-2", "plug acceleration dV/dt"),
    "touches_wall": ("1", "1 if the plug touches a wall"),
    "area_rate": ("m2 s-1", "dA/dt from the cell areas"),
    "psi_area_rate": ("m2 s-1", "dA/dt from psi (THEORY.md 2.3)"),
    "subcell_area_rate": ("m2 s-1", "dA/dt from the sub-cell areas"),
    "subcell_normal_speed": ("m s-1", "mean normal speed of the sub-cell edge"),
}


def section_plug_records(
    *,
    times: np.ndarray,
    velocity: np.ndarray,
    flux: np.ndarray,
    step_dt: np.ndarray,
    impulse: np.ndarray,
    unpolished_gap_abs: np.ndarray,
    mask: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    dx: float,
    dy: float,
    mass: np.ndarray,
    wall_cells: np.ndarray,
    periodic: tuple[bool, bool],
):
    """Plug maps, ψ, records and events of a cross-section's snapshots.

    A plug is a connected region (≥ ``min_cells`` cells) of equal velocity.  The solver's
    polish makes plugs bitwise uniform, so the comparison tolerance is the round-off bound.
    Where a step's polish was rejected (``unpolished_gap_abs`` finite), cells are only within
    ε = √(2 gap_abs / min m) of the exact solution, and neighbours within 2ε count as one
    plug (outside a plug, neighbours differ by about h|∇v|, far more).  Area rates: tracked
    (centred differences of the area between snapshots) and from (PsiNormal) on ψ.
    Arrays are (time, y, x); ``periodic`` is (in x, in y).
    """
    nt = times.size
    tracker = PlugTracker2D()
    id_maps = np.full(velocity.shape, -1, dtype=np.int32)
    psi = np.array([psi_2d(v, mask, dx, dy, periodic=periodic) for v in velocity])
    m_min = float(mass[mask].min())
    per_time: list[list[dict[str, float]]] = []
    for j in range(nt):
        u = velocity[j]
        tol = plug_tolerance_2d(u, mask)
        if np.isfinite(unpolished_gap_abs[j]):
            tol = max(tol, 2.0 * float(np.sqrt(2.0 * unpolished_gap_abs[j] / m_min)))
        labels = find_plugs_2d(u, mask, tol=tol, periodic=periodic)
        ids = tracker.assign(labels, float(times[j]))
        id_maps[j] = ids
        per_time.append(
            plug_table_2d(
                float(times[j]), u, ids, mask, x, y, dx, dy, mass,
                friction_impulse=flux[j], forcing_impulse=impulse[j], step_dt=step_dt[j],
                wall_cells=wall_cells, periodic=periodic,
            )
        )  # fmt: skip
    rows = [rec for records in per_time for rec in records]
    add_area_rates_2d(rows, times, id_maps, psi, velocity, dx, dy, mask=mask, periodic=periodic)
    return id_maps, psi, rows, tracker.events


def section_plug_variables(
    *,
    times: np.ndarray,
    id_maps: np.ndarray,
    psi: np.ndarray,
    rows: list[dict[str, float]],
    mask: np.ndarray,
    force_density: np.ndarray,
) -> dict[str, Any]:
    """The Dataset variables of 2D plug diagnostics on (time, y, x) and the plug table."""
    dims = ("time", "y", "x")
    outside = ~mask[None]
    out: dict[str, Any] = {
        "psi": (dims, psi, {"units": "s-2", "long_name": "psi = 1/2 |grad v|^2 (THEORY.md 2.3)"}),
        "plug_id": (dims, id_maps, {"units": "1", "long_name": "plug id (-1 outside plugs)"}),
        "friction_force_density": (dims, np.where(outside, np.nan, force_density),
                                   {"units": "N m-3", "long_name":
                                    "net friction force per volume, last step (div of the "
                                    "Coulomb stress; wall friction in wall cells)"}),
    }  # fmt: skip
    out.update(plug_table_variables(rows, times, PLUG_COLUMNS_2D))
    return out


def plug_records(ds: xr.Dataset) -> list[dict[str, Any]]:
    """The plug table of a duct Dataset as a list of dicts (either layout:
    :func:`davinci_fluids.analysis.plug_table.plug_table`); older files lack some columns."""
    return plug_rows(ds, list(PLUG_COLUMNS_2D))
