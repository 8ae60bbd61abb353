"""Figures of a 1D run (channel or pipe), drawn from its Dataset (and summary) only.

No global backend is set: figures are :class:`matplotlib.figure.Figure` objects made without
pyplot (so importing or running the package leaves a notebook's backend alone), or drawn into
the ``ax`` a caller passes.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import matplotlib.cm
import matplotlib.colors
import matplotlib.ticker
import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from davinci_fluids.analysis.plug_table import plug_table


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


def readable_log_axes(ax: Axes) -> None:
    """Tick labels a reader can use on log axes that span less than 2.5 decades, where
    matplotlib labels one or two powers of ten or none: 2 and 5 times each power (and 3 below
    1.3 decades) are labelled too, as plain numbers.  Wider axes keep the powers of ten."""
    for axis, (lo, hi) in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
        if axis.get_scale() != "log" or lo <= 0 or hi <= 0:
            continue
        plain = matplotlib.ticker.FuncFormatter(lambda v, _pos: f"{v:g}")
        decades = np.log10(hi / lo)
        if decades < 2.5:  # label 2 and 5 (and 3 on short spans) times each power too
            subs = (2.0, 3.0, 5.0) if decades < 1.3 else (2.0, 5.0)
            axis.set_minor_locator(matplotlib.ticker.LogLocator(subs=subs))
            axis.set_minor_formatter(plain)
            axis.set_major_formatter(plain)
        else:  # minor labels would collide
            axis.set_minor_formatter(matplotlib.ticker.NullFormatter())


def time_colorbar(fig: Figure, ax: Axes, times: np.ndarray, cmap: str = "viridis") -> None:
    """A colour bar of the snapshot times the curves are coloured by (in place of a legend
    entry per curve)."""
    norm = matplotlib.colors.Normalize(vmin=float(times.min()), vmax=float(times.max()) or 1.0)
    mappable = matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(mappable, ax=ax, label="t [s]", pad=0.02)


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
    span = float(times[pick].max()) or 1.0
    colors = matplotlib.colormaps["viridis"](times[pick] / span)  # the time colour bar's
    x = ds.x.values
    table = plug_table(ds)
    ptime = table["time"]
    for color, j in zip(colors, pick, strict=True):
        v = ds.velocity.values[j]
        ax.plot(x, v, color=color, lw=1.4)
        sel = np.flatnonzero(np.isclose(ptime, times[j]))
        for k in sel:
            spans = plug_spans(table["left"][k], table["right"][k], table["width"][k], x)
            for lo, hi in spans:
                ax.axvspan(lo, hi, color=color, alpha=0.12, lw=0)
                ax.hlines(table["velocity"][k], lo, hi, color=color, lw=3.0, alpha=0.9)
    pipe = str(ds.attrs.get("geometry", "")).startswith("pipe")
    ax.set_xlabel("r (distance from the pipe axis) [m]" if pipe else "x [m]")
    ax.set_ylabel("velocity v [m/s]")
    ax.set_title("Velocity profiles; shaded: plug regions (thick: plug velocity)")
    time_colorbar(fig, ax, times[pick])
    return _finish(fig, path)


def draw_fit_families(
    ax: Axes,
    fits: list[dict],
    sizes,
    *,
    size_in_label: bool = False,
    marker_alpha: float | None = None,
) -> None:
    """A growth figure's fitted plugs on log–log axes: one colour and one legend entry per
    family (the plugs of one kind and seed, such as the two free ends of a symmetric channel),
    each fit drawn over its window and labelled A t^n on its line (once per family where the
    exponents agree), the analytic law dashed with one legend entry.

    ``sizes(fit)`` gives the (t, size) records of the fit's plug; ``size_in_label`` adds the
    size measured (half-width, width) to the family's legend entry.
    """
    families: dict[tuple, list[dict]] = {}
    for entry in fits:
        families.setdefault((entry["kind"], entry.get("seed", "")), []).append(entry)
    analytic_drawn = False
    for (kind, seed), color in zip(families, matplotlib.colormaps["tab10"].colors * 10,
                                   strict=False):  # fmt: skip
        members = families[(kind, seed)]
        for n, entry in enumerate(members):
            label = None
            if n == 0:
                plural = "s" if len(members) > 1 else ""
                label = f"{kind} plug{plural} ({str(seed).replace('_', ' ')})"
                if size_in_label:
                    label += f", {entry['size'].replace('_', '-')}"
            ax.loglog(*sizes(entry), "o", ms=4, color=color, label=label, alpha=marker_alpha)
            t0, t1 = entry["fit_time_range"]
            tt = np.geomspace(t0, t1, 50)
            fit = entry["fit_prefactor"] * tt ** entry["fit_exponent"]
            ax.loglog(tt, fit, "-", color=color)
            if n == 0 or not np.isclose(entry["fit_exponent"], members[0]["fit_exponent"]):
                ax.annotate(f"{entry['fit_prefactor']:.3g} t^{entry['fit_exponent']:.3f}",
                            (tt[-1], fit[-1]), textcoords="offset points", xytext=(4, -10),
                            fontsize=7, color=color)  # fmt: skip
            if entry["analytic_prefactor"] is not None:
                ax.loglog(tt, entry["analytic_prefactor"] * tt ** entry["analytic_exponent"],
                          "--", color="k", lw=1,
                          label=None if analytic_drawn else "analytic law")  # fmt: skip
                analytic_drawn = True


def plug_spans(left: float, right: float, width: float, x: np.ndarray
               ) -> list[tuple[float, float]]:  # fmt: skip
    """The intervals of x a 1D plug covers, from its plug-table edges: one; two where it
    crosses a periodic channel's seam (``left > right``); the whole domain, face to face,
    where it fills a periodic channel (its edges then coincide and its width is the
    domain's length)."""
    dx = float(x[1] - x[0]) if x.size > 1 else 0.0
    a, b = float(x[0]) - 0.5 * dx, float(x[-1]) + 0.5 * dx
    if width >= (b - a) * (1.0 - 1e-9):
        return [(a, b)]
    if left <= right:
        return [(left, right)]
    return [(left, b), (a, right)]


def plot_growth(
    ds: xr.Dataset, summary: list[dict], path: str | Path | None = None, *, ax: Axes | None = None
) -> Figure:
    """Log–log plug size against time, with the fitted and analytic growth laws.

    ``summary``: the ``plugs`` list of summary.json.  Returns the figure.
    """
    fig, ax = _figure(ax, (6.5, 4.5))
    table = plug_table(ds)
    pid, times = table["plug_id"], table["time"]

    def sizes(entry: dict) -> tuple[np.ndarray, np.ndarray]:
        sel = (pid == entry["plug_id"]) & (times > 0)
        half = 2.0 if entry["size"] == "half_width" else 1.0
        return times[sel], table["width"][sel] / half

    draw_fit_families(ax, summary, sizes, size_in_label=True, marker_alpha=0.8)
    drawn = bool(summary)
    if not drawn:  # figure_files skips this figure then; drawn on request, it says why
        ax.text(0.5, 0.5, "no plug grew from an extremum", transform=ax.transAxes, ha="center")
    readable_log_axes(ax)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("plug size [m]")
    ax.set_title("Plug growth (lines: fits, labelled A t^n)")
    if drawn:
        ax.legend(fontsize=7, loc="best")
    return _finish(fig, path)


def plot_plug_diagram(
    ds: xr.Dataset, path: str | Path | None = None, *, ax: Axes | None = None
) -> Figure:
    """The x–t plug diagram of a channel: every plug's extent [left, right] at every
    snapshot, one colour per plug id, so nucleation, growth, merging and jamming read at a
    glance (time upwards)."""
    fig, ax = _figure(ax, (7.0, 4.5))
    table = plug_table(ds)
    t, ids = table["time"], table["plug_id"]
    times = np.unique(t)
    # each snapshot's band reaches halfway to its neighbours
    edges = np.concatenate([[times[0]], (times[1:] + times[:-1]) / 2, [times[-1]]])
    x = ds.x.values
    colors = matplotlib.colormaps["tab10"].colors
    for k in range(t.size):
        j = int(np.searchsorted(times, t[k]))
        lo_t, hi_t = edges[j], edges[j + 1]
        for lo, hi in plug_spans(table["left"][k], table["right"][k], table["width"][k], x):
            ax.fill_between([lo, hi], lo_t, hi_t, color=colors[int(ids[k]) % 10], lw=0)
    pipe = str(ds.attrs.get("geometry", "")).startswith("pipe")
    ax.set_xlim(x[0] - 0.5 * (x[1] - x[0]), x[-1] + 0.5 * (x[1] - x[0]))
    if times[-1] > times[0]:  # a run that failed at its first snapshot has one time only
        ax.set_ylim(times[0], times[-1])
    ax.set_xlabel("r [m]" if pipe else "x [m]")
    ax.set_ylabel("t [s]")
    ax.set_title("Plugs in x and t (one colour per plug id)")
    return _finish(fig, path)
