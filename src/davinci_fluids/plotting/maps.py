"""Figures of a 2D run (a duct cross-section), drawn from its Dataset (and summary) only.

No global backend is set (see :mod:`davinci_fluids.plotting.profiles`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from davinci_fluids.analysis.plug_table import plug_table
from davinci_fluids.plotting.profiles import (
    _figure,
    _finish,
    draw_fit_families,
    readable_log_axes,
)


def plot_velocity_maps(
    ds: xr.Dataset,
    path: str | Path | None = None,
    panels: int = 4,
    *,
    ax: Axes | Sequence[Axes] | None = None,
) -> Figure:
    """Velocity maps at ``panels`` times with every plug's outline (plug regions).

    All panels share one colour scale (one colour bar), so the panels compare at a glance;
    plugs are outlined in white, stagnant zones (plugs touching the wall) in black, and cells
    at rest (v = 0 exactly: a plug held by the wall) hatched; a panel whose whole section is
    at rest says so ("at rest": a jammed duct).  ``ax``: one axes per panel (a single axes
    draws the last time only); returns the figure.
    """
    times = ds.time.values
    pick = np.unique(np.linspace(0, times.size - 1, min(panels, times.size)).round().astype(int))
    x, y = ds.x.values, ds.y.values
    extent = (
        x[0] - 0.5 * (x[1] - x[0]), x[-1] + 0.5 * (x[1] - x[0]),
        y[0] - 0.5 * (y[1] - y[0]), y[-1] + 0.5 * (y[1] - y[0]),
    )  # fmt: skip
    if ax is None:
        fig = Figure(figsize=(3.4 * pick.size + 0.6, 3.6), layout="constrained")
        axes = fig.subplots(1, pick.size, squeeze=False)
    else:
        given = [ax] if isinstance(ax, Axes) else list(ax)
        pick = pick[-len(given) :]
        axes = [given]
        fig = given[0].get_figure()
    mask = ds.mask.values.astype(bool)
    table = plug_table(ds)
    ptime = table["time"]
    shown = ds.velocity.values[pick][:, mask]
    vmin, vmax = float(np.nanmin(shown)), float(np.nanmax(shown))
    if vmin == vmax:  # a uniform field (a section at rest): any scale around it
        vmin, vmax = vmin - 0.5, vmax + 0.5
    for ax, j in zip(axes[0], pick, strict=True):
        v = ds.velocity.values[j]
        im = ax.imshow(v, origin="lower", extent=extent, cmap="viridis", interpolation="nearest",
                       vmin=vmin, vmax=vmax)  # fmt: skip
        rest = mask & (v == 0.0)
        if mask.any() and (rest == mask).all():
            ax.text(0.5, 0.5, "at rest", transform=ax.transAxes, ha="center", va="center",
                    fontsize=12, color="w", bbox={"facecolor": "k", "alpha": 0.5})  # fmt: skip
        elif rest.any():
            ax.contourf(x, y, rest.astype(float), levels=[0.5, 1.5], colors="none",
                        hatches=["////"])  # fmt: skip
        ids = ds.plug_id.values[j]
        at_this = np.isclose(ptime, times[j])
        wall_ids = set(table["plug_id"][at_this & (table["touches_wall"] == 1)])
        for pid in np.unique(ids[ids >= 0]):
            region = (ids == pid).astype(float)
            ax.contour(
                x, y, region, levels=[0.5], linewidths=1.2,
                colors="k" if pid in wall_ids else "w",
            )  # fmt: skip
        ax.contour(x, y, mask.astype(float), levels=[0.5], colors="0.4", linewidths=0.8)
        ax.set_title(f"t = {times[j]:.4g} s", fontsize=10)
        ax.set_xlabel("x [m]")
        ax.set_aspect("equal")
    fig.colorbar(im, ax=list(axes[0]), shrink=0.8, label="v [m/s] (one scale for all panels)")
    axes[0][0].set_ylabel("y [m]")
    fig.suptitle("duct velocity; plug outlines (white: moving, black: at the wall); "
                 "hatched: at rest")  # fmt: skip
    return _finish(fig, path)


def plot_flow_rate(ds: xr.Dataset, path: str | Path | None = None, *, ax: Axes | None = None
                   ) -> Figure:  # fmt: skip
    """The flow rate Q(t) = ∫ v dA over the section [m³ s⁻¹], from the snapshots."""
    fig, ax = _figure(ax, (6.0, 3.8))
    mask = ds.mask.values.astype(bool)
    dx = float(ds.x.values[1] - ds.x.values[0])
    dy = float(ds.y.values[1] - ds.y.values[0])
    q = np.array([np.sum(v[mask]) for v in ds.velocity.values]) * dx * dy
    ax.plot(ds.time.values, q, "o-", ms=3)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("flow rate Q = ∫ v dA [m³/s]")
    ax.set_title("Flow rate through the section")
    ax.grid(alpha=0.3)
    return _finish(fig, path)


def plot_plug_growth_2d(
    ds: xr.Dataset, fits: list[dict], path: str | Path | None = None, *, ax: Axes | None = None
) -> Figure:
    """Equivalent plug radius against time on log–log axes, with the fits and analytic laws.

    Plugs with a growth fit (summary.json) are drawn in colour with their fit and, where it
    exists, the analytic law; every other plug (wall fragments, short-lived plugs) in grey.
    """
    fig, ax = _figure(ax, (6.5, 4.5))
    table = plug_table(ds)
    t_all, pid_all = table["time"], table["plug_id"]
    # the radius the fits use: the sub-cell edge where the table has it
    subcell = "subcell_equivalent_radius" in table
    r_all = table["subcell_equivalent_radius" if subcell else "equivalent_radius"]
    fitted = {int(f["plug_id"]): f for f in fits}
    others = (t_all > 0) & ~np.isin(pid_all, list(fitted))
    if others.any():
        ax.loglog(t_all[others], r_all[others], ".", ms=4, color="0.7", label="other plugs")

    def sizes(fit: dict) -> tuple[np.ndarray, np.ndarray]:
        sel = (pid_all == int(fit["plug_id"])) & (t_all > 0)
        return t_all[sel], r_all[sel]

    draw_fit_families(ax, [fitted[pid] for pid in sorted(fitted)], sizes)
    if not (others.any() or fitted):
        ax.text(0.5, 0.5, "no plugs", transform=ax.transAxes, ha="center")
    readable_log_axes(ax)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("equivalent radius sqrt(area/pi) [m]" + (", sub-cell edge" if subcell else ""))
    ax.grid(True, which="both", alpha=0.3)
    if others.any() or fitted:
        ax.legend(fontsize=8, loc="best")
    return _finish(fig, path)
