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

from davinci_fluids.plotting.profiles import _figure, _finish


def plot_velocity_maps(
    ds: xr.Dataset,
    path: str | Path | None = None,
    panels: int = 4,
    *,
    ax: Axes | Sequence[Axes] | None = None,
) -> Figure:
    """Velocity maps at ``panels`` times with every plug's outline (plug regions).

    Each panel has its own colour scale (the flow accelerates under gravity); plugs are
    outlined in white, and stagnant zones (plugs touching the wall) in black.  ``ax``: one
    axes per panel (a single axes draws the last time only); returns the figure.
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
    ptime = ds.plug_time.values
    for ax, j in zip(axes[0], pick, strict=True):
        v = ds.velocity.values[j]
        im = ax.imshow(v, origin="lower", extent=extent, cmap="viridis", interpolation="nearest")
        ids = ds.plug_id.values[j]
        at_this = np.isclose(ptime, times[j])
        wall_ids = set(ds.plug_plug_id.values[at_this & (ds.plug_touches_wall.values == 1)])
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
        fig.colorbar(im, ax=ax, shrink=0.8, label="v [m/s]")
    axes[0][0].set_ylabel("y [m]")
    fig.suptitle("duct velocity; plug outlines (white: moving plugs, black: at the wall)")
    return _finish(fig, path)


def plot_plug_growth_2d(
    ds: xr.Dataset, fits: list[dict], path: str | Path | None = None, *, ax: Axes | None = None
) -> Figure:
    """Equivalent plug radius against time on log–log axes, with the fits and analytic laws.

    Plugs with a growth fit (summary.json) are drawn in colour with their fit and, where it
    exists, the analytic law; every other plug (wall fragments, short-lived plugs) in grey.
    """
    fig, ax = _figure(ax, (6.5, 4.5))
    t_all = ds.plug_time.values
    pid_all = ds.plug_plug_id.values
    # the radius the fits use: the sub-cell edge where the table has it
    subcell = "plug_subcell_equivalent_radius" in ds
    r_all = (ds.plug_subcell_equivalent_radius if subcell else ds.plug_equivalent_radius).values
    fitted = {int(f["plug_id"]): f for f in fits}
    others = (t_all > 0) & ~np.isin(pid_all, list(fitted))
    if others.any():
        ax.loglog(t_all[others], r_all[others], ".", ms=4, color="0.7", label="other plugs")
    for k, (pid, fit) in enumerate(sorted(fitted.items())):
        color = f"C{k % 10}"
        sel = (pid_all == pid) & (t_all > 0)
        ax.loglog(t_all[sel], r_all[sel], "o", ms=4, color=color,
                  label=f"plug {pid} ({fit['kind']})")  # fmt: skip
        t0, t1 = fit["fit_time_range"]
        tt = np.geomspace(t0, t1, 50)
        ax.loglog(tt, fit["fit_prefactor"] * tt ** fit["fit_exponent"], "-", color=color,
                  label=f"fit {fit['fit_prefactor']:.3g} t^{fit['fit_exponent']:.3f}")  # fmt: skip
        if fit["analytic_prefactor"] is not None:
            ax.loglog(tt, fit["analytic_prefactor"] * tt ** fit["analytic_exponent"], "--",
                      color="k", lw=1,
                      label=f"analytic {fit['analytic_prefactor']:.3g} t^(1/3)")  # fmt: skip
    if not (others.any() or fitted):
        ax.text(0.5, 0.5, "no plugs", transform=ax.transAxes, ha="center")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("equivalent radius sqrt(area/pi) [m]" + (", sub-cell edge" if subcell else ""))
    ax.grid(True, which="both", alpha=0.3)
    if others.any() or fitted:
        ax.legend(fontsize=8, loc="best")
    return _finish(fig, path)
