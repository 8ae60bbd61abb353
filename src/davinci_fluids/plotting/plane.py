"""Figures of a plane run (the compressible 2D flow), drawn from its Dataset only.

- :func:`plot_plane_field`: one map (density, speed or any variable on (time, x, y)) at one
  time, with the plug outlines and a quiver of the velocity;
- :func:`plot_plane_maps`: density and speed maps at up to four times, one colour scale per
  row (``plane_maps.png``);
- :func:`plot_plane_budgets`: the budgets against time: mass drift, the energies, the
  cumulative dissipations and works (``plane_budgets.png``).

The plane's arrays are indexed ``[i, j] = (x_i, y_j)`` (axis 0 is x); images are drawn with
x to the right and y up.  No global backend is set (see :mod:`davinci_fluids.plotting.profiles`):
every function takes ``ax=`` and returns the :class:`~matplotlib.figure.Figure`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from davinci_fluids.analysis.plug_table import plug_table
from davinci_fluids.plotting.profiles import _figure, _finish

#: arrows per axis of the velocity quiver (the cells are subsampled to about this many)
QUIVER_ARROWS = 12
#: labels of the maps' quantities: name -> (title, colour-bar label, colour map)
MAP_LABELS = {
    "density": ("density", "ρ [kg/m³]", "cividis"),
    "speed": ("speed", "|v| [m/s]", "viridis"),
    "pressure": ("pressure", "p [Pa]", "magma"),
    "psi": ("ψ", "ψ [1/s²]", "magma"),
}


def is_plane(ds: xr.Dataset) -> bool:
    """Whether ``ds`` is a plane run's Dataset (density and two velocity components)."""
    return all(name in ds for name in ("density", "velocity_x", "velocity_y"))


def _field(ds: xr.Dataset, name: str) -> np.ndarray:
    """Values of a map quantity on (time, x, y): a variable, or ``speed`` = |v|."""
    if name == "speed":
        return np.hypot(ds.velocity_x.values, ds.velocity_y.values)
    return np.asarray(ds[name].values, dtype=float)


def _pick(times: np.ndarray, panels: int) -> np.ndarray:
    """Indices of up to ``panels`` times, evenly spread from the first to the last."""
    return np.unique(np.linspace(0, times.size - 1, min(panels, times.size)).round().astype(int))


def _extent(ds: xr.Dataset) -> tuple[float, float, float, float]:
    x, y = ds.x.values, ds.y.values
    hx = x[1] - x[0] if x.size > 1 else 1.0
    hy = y[1] - y[0] if y.size > 1 else 1.0
    return (x[0] - 0.5 * hx, x[-1] + 0.5 * hx, y[0] - 0.5 * hy, y[-1] + 0.5 * hy)


def _limits(values: np.ndarray, *, from_zero: bool = False) -> tuple[float, float]:
    """One colour scale for all panels: the finite range of ``values`` (widened where flat)."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return 0.0, 1.0
    lo, hi = (0.0 if from_zero else float(finite.min())), float(finite.max())
    if hi <= lo:
        pad = max(abs(hi), 1.0) * 1e-3
        lo, hi = lo - (0.0 if from_zero else pad), hi + pad
    return lo, hi


def _wall_plugs(ds: xr.Dataset, time: float) -> set[int]:
    """Ids of the plugs that touch a wall at ``time``."""
    table = plug_table(ds)
    if "touches_wall" not in table:
        return set()
    at = np.isclose(table["time"], time)
    return {int(p) for p in table["plug_id"][at & (table["touches_wall"] == 1)]}


def _whole_box(ds: xr.Dataset, j: int) -> str:
    """A note for the title when one plug fills the box (it has no outline to draw)."""
    if "plug_id" not in ds:
        return ""
    ids = ds.plug_id.values[j]
    return (
        " (one plug fills the box)"
        if ids.size and ids.min() >= 0 and ids.min() == ids.max()
        else ""
    )


def _draw(
    ax: Axes,
    ds: xr.Dataset,
    values: np.ndarray,
    j: int,
    vmin: float,
    vmax: float,
    cmap: str,
    *,
    plugs: bool,
    quiver: float | None,
):
    """One panel: the map at time index ``j``, plug outlines and the velocity quiver."""
    x, y = ds.x.values, ds.y.values
    im = ax.imshow(values[j].T, origin="lower", extent=_extent(ds), cmap=cmap, vmin=vmin,
                   vmax=vmax, interpolation="nearest")  # fmt: skip
    if plugs and "plug_id" in ds:
        ids = ds.plug_id.values[j]
        walls = _wall_plugs(ds, float(ds.time.values[j]))
        # one ghost cell copied outwards on every side: outlines run on to the box's edges
        # (a plug across a periodic edge is not cut short there), and none is drawn along them
        pad = x.size > 1 and y.size > 1
        gx = np.concatenate([[2 * x[0] - x[1]], x, [2 * x[-1] - x[-2]]]) if pad else x
        gy = np.concatenate([[2 * y[0] - y[1]], y, [2 * y[-1] - y[-2]]]) if pad else y
        for pid in np.unique(ids[ids >= 0]):
            region = (ids == pid).astype(float)
            if region.min() == region.max():  # the whole box is one plug: no outline
                continue
            if pad:
                region = np.pad(region, 1, mode="edge")
            ax.contour(gx, gy, region.T, levels=[0.5], linewidths=1.3,
                       colors="k" if int(pid) in walls else "w")  # fmt: skip
    if quiver is not None and quiver > 0:
        k = max(1, int(np.ceil(max(x.size, y.size) / QUIVER_ARROWS)))
        sx, sy = slice(k // 2, None, k), slice(k // 2, None, k)
        X, Y = np.meshgrid(x[sx], y[sy], indexing="ij")
        u = ds.velocity_x.values[j][sx, sy]
        w = ds.velocity_y.values[j][sx, sy]
        # arrows below 2 % of the largest speed would be dots: left out
        still = ~(np.hypot(u, w) > 0.02 * quiver)
        u, w = np.ma.masked_where(still, u), np.ma.masked_where(still, w)
        # one arrow length per speed on every panel: the fastest arrow is 0.9 of a spacing
        spacing = k * min(x[1] - x[0] if x.size > 1 else 1.0, y[1] - y[0] if y.size > 1 else 1.0)
        ax.quiver(X, Y, u, w, angles="xy", scale_units="xy", scale=quiver / (0.9 * spacing),
                  color="0.95", edgecolor="0.15", linewidth=0.4, width=0.006)  # fmt: skip
    ax.set_xlim(*_extent(ds)[:2])
    ax.set_ylim(*_extent(ds)[2:])
    ax.set_aspect("equal")
    return im


def plot_plane_field(
    ds: xr.Dataset,
    name: str = "density",
    time_index: int = -1,
    path: str | Path | None = None,
    *,
    ax: Axes | None = None,
    plugs: bool = True,
    quiver: bool = True,
) -> Figure:
    """One map of a plane run at one time, with plug outlines and the velocity quiver.

    Parameters
    ----------
    ds
        A plane run's Dataset.
    name
        ``"density"``, ``"speed"`` (|v|) or any variable on (time, x, y) (``pressure``,
        ``psi``).
    time_index
        Index along ``time`` (default the last).
    path
        Where to save the figure (optional).
    ax
        Axes to draw into (default a new figure).
    plugs, quiver
        Draw the plug outlines (white: moving, black: touching a wall) and the arrows.

    Returns
    -------
    Figure
    """
    fig, ax = _figure(ax, (4.6, 4.0))
    values = _field(ds, name)
    j = int(np.arange(ds.sizes["time"])[time_index])
    title, label, cmap = MAP_LABELS.get(name, (name, name, "viridis"))
    vmin, vmax = _limits(values[j], from_zero=name == "speed")
    speed = float(np.nanmax(np.hypot(ds.velocity_x.values[j], ds.velocity_y.values[j])))
    im = _draw(ax, ds, values, j, vmin, vmax, cmap, plugs=plugs,
               quiver=(speed if speed > 0 else None) if quiver else None)  # fmt: skip
    fig.colorbar(im, ax=ax, shrink=0.85, label=label)
    ax.set_title(f"{title}, t = {ds.time.values[j]:.4g} s{_whole_box(ds, j)}", fontsize=10)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return _finish(fig, path)


def plot_plane_maps(
    ds: xr.Dataset,
    path: str | Path | None = None,
    panels: int = 4,
    *,
    ax: Axes | Sequence[Axes] | np.ndarray | None = None,
) -> Figure:
    """Density (top row) and speed (bottom row) at up to ``panels`` times.

    Each row has one colour scale for all its panels (so that a change of density or speed
    reads as a change of colour); the arrows have one length per speed on every panel.  Plugs
    (``plug_id``) are outlined in white, those touching a wall in black; a plug that fills
    the whole box has no outline.

    Parameters
    ----------
    ds
        A plane run's Dataset.
    path
        Where to save the figure (optional).
    panels
        Most times shown (evenly spread from the first to the last snapshot).
    ax
        ``2 k`` axes (the density panels, then the speed panels; a (2, k) array too) for the
        last ``k`` of the chosen times, or one axes for the density at the last time.

    Returns
    -------
    Figure
    """
    times = ds.time.values
    pick = _pick(times, panels)
    if ax is None:
        fig = Figure(figsize=(3.2 * pick.size + 1.2, 6.4), layout="constrained")
        grid = fig.subplots(2, pick.size, squeeze=False)
    elif isinstance(ax, Axes):
        return plot_plane_field(ds, "density", -1, path, ax=ax)
    else:
        given = list(np.asarray(ax, dtype=object).ravel())
        if len(given) % 2:
            raise ValueError(f"ax: give 2 k axes (density, then speed), got {len(given)}")
        k = len(given) // 2
        pick = pick[-k:] if k <= pick.size else _pick(times, k)
        grid = np.array(given[: 2 * pick.size], dtype=object).reshape(2, pick.size)
        fig = grid[0, 0].get_figure()
    speed_all = _field(ds, "speed")
    top = float(np.nanmax(speed_all[pick])) if np.any(np.isfinite(speed_all[pick])) else 0.0
    for row, name in enumerate(("density", "speed")):
        values = _field(ds, name)
        vmin, vmax = _limits(values[pick], from_zero=name == "speed")
        title, label, cmap = MAP_LABELS[name]
        im = None
        for col, j in enumerate(pick):
            a = grid[row, col]
            im = _draw(a, ds, values, int(j), vmin, vmax, cmap, plugs=True,
                       quiver=top if top > 0 else None)  # fmt: skip
            a.set_title(f"{title}, t = {times[j]:.4g} s{_whole_box(ds, int(j))}", fontsize=9)
            a.set_xlabel("x [m]")
            a.set_ylabel("y [m]" if col == 0 else "")
        fig.colorbar(im, ax=list(grid[row]), shrink=0.85, label=label)
    fig.suptitle("plane: density and speed; arrows: velocity; plug outlines "
                 "(white: moving plugs, black: at a wall)", fontsize=10)  # fmt: skip
    return _finish(fig, path)


#: the energies of the budget panel: (variable, label)
_ENERGIES = (
    ("kinetic_energy", "kinetic"), ("stored_energy", "stored ∫ρe"),
    ("potential_energy", "potential ∫ρφ"),
)  # fmt: skip
#: the cumulative dissipations and works: (variable, label, line style)
_LOSSES = (
    ("friction_dissipation", "friction dissipation", "-"),
    ("numerical_dissipation", "numerical dissipation", "--"),
    ("work_walls", "work of the walls", ":"),
    ("work_body_force", "work of the body force", "-."),
)


def plot_plane_budgets(
    ds: xr.Dataset, path: str | Path | None = None, *, ax: Sequence[Axes] | None = None
) -> Figure:
    """The budgets of a plane run against time, in three panels.

    1. mass drift ``(M(t) − M(0))/M(0)`` (round-off for a closed or periodic box);
    2. the change of each energy since t = 0 (kinetic, stored, potential, their sum) and the
       balance ``ΔE + D_f + D_num − W_walls − W_body`` (zero by the definition of the
       numerical dissipation: a check of the bookkeeping);
    3. the cumulative friction and numerical dissipation and the works of the walls and the
       body force [J m⁻¹].

    Parameters
    ----------
    ds
        A plane run's Dataset.
    path
        Where to save the figure (optional).
    ax
        Three axes to draw into (default a new figure).

    Returns
    -------
    Figure
    """
    if ax is None:
        fig = Figure(figsize=(13.5, 4.0), layout="constrained")
        axes = list(fig.subplots(1, 3))
    else:
        axes = list(np.asarray(ax, dtype=object).ravel())
        if len(axes) != 3:
            raise ValueError(f"ax: give three axes (mass, energies, dissipation), got {len(axes)}")
        fig = axes[0].get_figure()
    t = ds.time.values
    a = axes[0]
    if "mass" in ds:
        mass = ds.mass.values
        drift = (mass - mass[0]) / mass[0] if mass[0] != 0 else mass - mass[0]
        a.plot(t, drift, "o-", ms=3, color="C0",
               label=f"max |drift| = {np.nanmax(np.abs(drift)):.2e}")  # fmt: skip
        a.legend(fontsize=7, loc="best")
        # symmetric about 0, and no axis of ±0.05 for an exactly conserved mass
        top = float(np.nanmax(np.abs(drift))) if np.any(np.isfinite(drift)) else 0.0
        a.set_ylim(-max(1.3 * top, 1e-16), max(1.3 * top, 1e-16))
    a.axhline(0.0, color="0.6", lw=0.8)
    a.set_title("mass drift (M(t) − M(0)) / M(0)", fontsize=10)
    a.set_xlabel("t [s]")
    a.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))

    a = axes[1]
    total = np.zeros_like(t, dtype=float)
    for k, (name, label) in enumerate(_ENERGIES):
        if name in ds:
            e = np.asarray(ds[name].values, dtype=float)
            total = total + e - e[0]
            a.plot(t, e - e[0], "-", color=f"C{k}", label=f"Δ {label}")
    a.plot(t, total, "-", color="k", lw=1.6, label="Δ total E")
    balance = total.copy()
    for name, sign in (("friction_dissipation", 1), ("numerical_dissipation", 1),
                       ("work_walls", -1), ("work_body_force", -1)):  # fmt: skip
        if name in ds:
            balance = balance + sign * np.asarray(ds[name].values, dtype=float)
    a.plot(t, balance, ".", color="C3", ms=5, label="ΔE + D_f + D_num − W (balance)")
    a.axhline(0.0, color="0.6", lw=0.8)
    a.set_title("energies: change since t = 0 [J/m]", fontsize=10)
    a.set_xlabel("t [s]")
    a.legend(fontsize=7, loc="best")

    a = axes[2]
    for name, label, style in _LOSSES:
        if name in ds:
            a.plot(t, ds[name].values, style, lw=1.5, label=label)
    a.axhline(0.0, color="0.6", lw=0.8)
    a.set_title("cumulative dissipation and work [J/m]", fontsize=10)
    a.set_xlabel("t [s]")
    a.legend(fontsize=7, loc="best")
    if ax is None:
        fig.suptitle(f"plane budgets ({ds.attrs.get('closure', '?')} closure)", fontsize=10)
    return _finish(fig, path)


__all__ = ["is_plane", "plot_plane_budgets", "plot_plane_field", "plot_plane_maps"]
