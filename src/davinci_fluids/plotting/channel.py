"""Figures of a channel run, drawn from its Dataset (and summary) only."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")  # files only: no display is needed or assumed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402


def plot_profiles(ds: xr.Dataset, path: str | Path, max_curves: int = 6) -> None:
    """Velocity snapshots with plug regions shaded (after the paper's Fig. 1c)."""
    times = ds.time.values
    pick = np.unique(
        np.linspace(0, times.size - 1, min(max_curves, times.size)).round().astype(int)
    )
    fig, ax = plt.subplots(figsize=(7.5, 4.5), constrained_layout=True)
    colors = plt.cm.viridis(np.linspace(0, 0.9, pick.size))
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
    fig.savefig(path, dpi=130)
    plt.close(fig)


def plot_growth(ds: xr.Dataset, summary: list[dict], path: str | Path) -> None:
    """Log–log plug size against time, with the fitted and analytic growth laws."""
    fig, ax = plt.subplots(figsize=(6.5, 4.5), constrained_layout=True)
    pid = ds.plug_plug_id.values
    drawn = 0
    for entry, color in zip(summary, plt.cm.tab10.colors * 10, strict=False):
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
    fig.savefig(path, dpi=130)
    plt.close(fig)
