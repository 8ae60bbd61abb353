"""Figures from a run's Dataset, chosen by the data's dimension.

- :func:`plot_velocity`: profiles with plugs shaded (1D) or maps with plug outlines (2D);
- :func:`plot_plug_growth`: plug size against time with the fitted and analytic laws;
- :func:`plot_plane_maps`, :func:`plot_plane_budgets`: a plane run's density and speed
  maps and its budgets (:mod:`davinci_fluids.plotting.plane`);
- :func:`plot_plug_diagram` (a channel's plugs in x and t), :func:`plot_flow_rate` (a duct's
  Q(t));
- :func:`figure_files`: the files a run writes (``profiles.png`` and ``plug_diagram.png``, or
  ``velocity_maps.png`` and ``flow_rate.png``, and ``plug_growth.png`` where a plug grew from
  an extremum (:func:`skipped_figures` says when not); a plane run ``plane_maps.png`` and
  ``plane_budgets.png``).

Every function takes ``ax=`` and returns the :class:`~matplotlib.figure.Figure`; none sets a
matplotlib backend (figures are built without pyplot), so a notebook's inline backend keeps
working.  In a notebook, ``plot_velocity(ds)`` returns a figure that displays itself.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import xarray as xr
from matplotlib.figure import Figure

from davinci_fluids.analysis.plug_table import has_plug_table, plug_table
from davinci_fluids.plotting.maps import plot_flow_rate, plot_plug_growth_2d, plot_velocity_maps
from davinci_fluids.plotting.plane import (
    is_plane,
    plot_plane_budgets,
    plot_plane_field,
    plot_plane_maps,
)
from davinci_fluids.plotting.profiles import (
    plot_growth,
    plot_plug_diagram,
    plot_profiles,
    readable_log_axes,
)


def spatial_dims(ds: xr.Dataset) -> int:
    """Number of spatial dimensions of the run's ``velocity`` (time excluded)."""
    return ds.velocity.ndim - 1


def plot_velocity(ds: xr.Dataset, path: str | Path | None = None, *, ax: Any = None) -> Figure:
    """Profiles (1D) or maps (2D) of the velocity with the plugs marked (a plane run: its
    density and speed maps, :func:`plot_plane_maps`)."""
    if is_plane(ds):
        return plot_plane_maps(ds, path, ax=ax)
    draw = {1: plot_profiles, 2: plot_velocity_maps}.get(spatial_dims(ds))
    if draw is None:
        raise ValueError(f"no velocity figure for {spatial_dims(ds)}D data yet")
    return draw(ds, path, ax=ax)


def plot_plug_growth(
    ds: xr.Dataset, fits: list[dict], path: str | Path | None = None, *, ax: Any = None
) -> Figure:
    """Plug size against time (half-width or width in 1D, equivalent radius in 2D)."""
    draw = {1: plot_growth, 2: plot_plug_growth_2d}.get(spatial_dims(ds))
    if draw is None:
        raise ValueError(f"no plug-growth figure for {spatial_dims(ds)}D data yet")
    return draw(ds, fits, path, ax=ax)


def figure_files(ds: xr.Dataset, fits: list[dict]) -> dict[str, Callable[[Path], Figure]]:
    """File name → drawing function (taking the path) of every figure a run writes."""
    if is_plane(ds):  # density and a velocity in the plane: maps and budgets
        return {
            "plane_maps.png": lambda p: plot_plane_maps(ds, p),
            "plane_budgets.png": lambda p: plot_plane_budgets(ds, p),
        }
    velocity = _velocity_figure(ds)
    if velocity is None:
        return {}
    files = {velocity: lambda p: plot_velocity(ds, p)}
    if fits:  # no empty figure: nothing grew from an extremum (skipped_figures says so)
        files["plug_growth.png"] = lambda p: plot_plug_growth(ds, fits, p)
    if spatial_dims(ds) == 1 and len(plug_table(ds)["time"]):
        files["plug_diagram.png"] = lambda p: plot_plug_diagram(ds, p)
    if spatial_dims(ds) == 2:
        files["flow_rate.png"] = lambda p: plot_flow_rate(ds, p)
    return files


def skipped_figures(ds: xr.Dataset, fits: list[dict]) -> dict[str, str]:
    """The figures :func:`figure_files` leaves out, with the reason (written to
    summary.json and printed by the command line)."""
    if is_plane(ds) or _velocity_figure(ds) is None or fits:
        return {}
    return {"plug_growth.png": "no plug grew from an extremum (no growth fit to draw)"}


def _velocity_figure(ds: xr.Dataset) -> str | None:
    """The velocity figure of a channel, pipe or duct run (None where the Dataset has no flow
    with plugs to draw: these figures show a flow and its plugs)."""
    if "velocity" not in ds or not has_plug_table(ds):
        return None
    return {1: "profiles.png", 2: "velocity_maps.png"}.get(spatial_dims(ds))


__all__ = [
    "figure_files",
    "plot_flow_rate",
    "plot_plug_diagram",
    "skipped_figures",
    "plot_growth",
    "plot_plane_budgets",
    "plot_plane_field",
    "plot_plane_maps",
    "plot_plug_growth",
    "plot_plug_growth_2d",
    "plot_profiles",
    "plot_velocity",
    "plot_velocity_maps",
    "readable_log_axes",
    "spatial_dims",
]
