"""Figures of a 1D run (channel or pipe), drawn from its Dataset (and summary) only.

No global backend is set: figures are :class:`matplotlib.figure.Figure` objects made without
pyplot (so importing or running the package leaves a notebook's backend alone), or drawn into
the ``ax`` a caller passes.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import matplotlib.ticker
import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.figure import Figure


def _figure(ax: Axes | None, figsize: tuple[float, float]) -> tuple[Figure, Axes]:
    """The caller's axes and their figure, or a new pyplot-free figure with one axes."""
    if ax is not None:
        return ax.get_figure(), ax
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.add_subplot()


def _finish(fig: Figure, path: str | Path | None) -> Figure:
    if path is not None:
        fig.savefig(path, dpi=130)
    return fig


def plot_profiles(
    ds: xr.Dataset, path: str | Path | None = None, max_curves: int = 6, *, ax: Axes | None = None
) -> Figure:
    """Velocity snapshots with plug regions shaded (after the paper's Fig. 1c).

    Draws into ``ax`` (or a new figure), saves to ``path`` if given, returns the figure.
    """
    times = ds.time.values
    pick = np.unique(
        np.linspace(0, times.size - 1, min(max_curves, times.size)).round().astype(int)
    )
    fig, ax = _figure(ax, (7.5, 4.5))
    colors = matplotlib.colormaps["viridis"](np.linspace(0, 0.9, pick.size))
    x = ds.x.values
    ptime = ds.plug_time.values
    for color, j in zip(colors, pick, strict=True):
        v = ds.velocity.values[j]
        ax.plot(x, v, color=color, lw=1.4, label=f"t = {times[j]:.4g} s")
        sel = np.flatnonzero(np.isclose(ptime, times[j]))
        for k in sel:
            left, right = ds.plug_left.values[k], ds.plug_right.values[k]
            spans = [(left, right)] if left <= right else [(left, x[-1]), (x[0], right)]
            for lo, hi in spans:
                ax.axvspan(lo, hi, color=color, alpha=0.12, lw=0)
                ax.hlines(ds.plug_velocity.values[k], lo, hi, color=color, lw=3.0, alpha=0.9)
    pipe = str(ds.attrs.get("geometry", "")).startswith("pipe")
    ax.set_xlabel("r (distance from the pipe axis) [m]" if pipe else "x [m]")
    ax.set_ylabel("velocity v [m/s]")
    ax.set_title("Velocity profiles; shaded: plug regions (thick: plug velocity)")
    ax.legend(fontsize=8, loc="best")
    return _finish(fig, path)


def plot_growth(
    ds: xr.Dataset, summary: list[dict], path: str | Path | None = None, *, ax: Axes | None = None
) -> Figure:
    """Log–log plug size against time, with the fitted and analytic growth laws.

    ``summary``: the ``plugs`` list of summary.json.  Returns the figure.
    """
    fig, ax = _figure(ax, (6.5, 4.5))
    pid = ds.plug_plug_id.values
    drawn = 0
    for entry, color in zip(summary, matplotlib.colormaps["tab10"].colors * 10, strict=False):
        sel = (pid == entry["plug_id"]) & (ds.plug_time.values > 0)
        t = ds.plug_time.values[sel]
        size = ds.plug_width.values[sel] / (2.0 if entry["size"] == "half_width" else 1.0)
        label = f"plug {entry['plug_id']} ({entry['kind']}, {entry['size'].replace('_', '-')})"
        ax.loglog(t, size, "o", ms=4, color=color, label=label)
        t0, t1 = entry["fit_time_range"]
        tt = np.geomspace(t0, t1, 50)
        ax.loglog(
            tt, entry["fit_prefactor"] * tt ** entry["fit_exponent"], "-", color=color,
            label=f"fit: {entry['fit_prefactor']:.3g} t^{entry['fit_exponent']:.3f}",
        )  # fmt: skip
        if entry["analytic_prefactor"] is not None:
            ax.loglog(
                tt, entry["analytic_prefactor"] * tt ** entry["analytic_exponent"], "--",
                color="k", lw=1,
                label=f"analytic: {entry['analytic_prefactor']:.3g} t^{entry['analytic_exponent']:.3f}",
            )  # fmt: skip
        drawn += 1
    if not drawn:
        ax.text(0.5, 0.5, "no plug grew from an extremum", transform=ax.transAxes, ha="center")
    # minor-tick labels of log axes collide on short ranges
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("t [s]")
    ax.set_ylabel("plug size [m]")
    ax.set_title("Plug growth")
    if drawn:
        ax.legend(fontsize=7, loc="best")
    return _finish(fig, path)
