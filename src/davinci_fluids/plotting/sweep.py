"""The figure of a sweep: each member's fitted growth laws against each varied key."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

#: the fitted quantities drawn, with their axis labels
QUANTITIES = (
    ("fit_exponent", "fitted exponent n", "analytic_exponent"),
    ("fit_prefactor", "fitted prefactor A  (size = A tⁿ)", "analytic_prefactor"),
)


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and np.isfinite(value)


def plot_sweep_fits(
    rows: Sequence[Mapping[str, Any]], keys: Sequence[str], path: str | Path | None = None
) -> Figure | None:
    """Fitted exponent and prefactor of every plug family against each numeric varied key.

    ``rows`` are the lines of a sweep's ``fits.csv`` as dicts (the varied keys' values, then
    the fit columns of summary.json).  A *family* is the plugs of one seed (kind, seed and
    origin) at fixed values of the other varied keys: one line each, with the analytic value
    dashed where a law exists.  Returns None (and writes nothing) when no key is numeric or
    no member has a fit: no empty figure.
    """
    numeric = [k for k in keys if rows and all(_number(r.get(k)) for r in rows)]
    fitted = [r for r in rows if _number(r.get("fit_exponent"))]
    if not numeric or not fitted:
        return None
    fig = Figure(figsize=(4.2 * len(numeric), 6.4), layout="constrained")
    axes = fig.subplots(len(QUANTITIES), len(numeric), squeeze=False)
    for col, key in enumerate(numeric):
        others = [k for k in keys if k != key]
        families: dict[tuple, list[Mapping[str, Any]]] = {}
        for r in fitted:
            family = (r.get("kind"), r.get("seed"), r.get("origin"),
                      *(str(r.get(k)) for k in others))  # fmt: skip
            families.setdefault(family, []).append(r)
        for row, (name, label, analytic) in enumerate(QUANTITIES):
            ax = axes[row][col]
            for family, members in families.items():
                members = sorted(members, key=lambda r: r[key])
                x = np.array([r[key] for r in members], dtype=float)
                y = np.array([r.get(name, np.nan) for r in members], dtype=float)
                err = np.array([r.get(f"{name}_error", np.nan) for r in members], dtype=float)
                tag = f"{family[0]} ({family[1]}"
                tag += f" at {family[2]:.3g})" if _number(family[2]) else ")"
                tag += "".join(f", {k.split('.')[-1]} = {v}" for k, v in
                               zip(others, family[3:], strict=True))  # fmt: skip
                line = ax.errorbar(x, y, yerr=np.where(np.isfinite(err), err, 0.0), marker="o",
                                   ms=4, capsize=2, label=tag)  # fmt: skip
                law = np.array([r.get(analytic, np.nan) for r in members], dtype=float)
                if np.isfinite(law).any():
                    ax.plot(x, law, ls="--", color=line[0].get_color(), lw=1.0)
            ax.set_xlabel(key)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, title="dashed: analytic law", title_fontsize=7)
    fig.suptitle(f"growth-law fits of {len({r.get('name') for r in fitted})} members")
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


__all__ = ["plot_sweep_fits"]
