"""``ds.davinci``: the plug table, the growth fits, the figures and the config of a run's
Dataset (issue 12), on the Dataset itself.

Registered by the names that make run Datasets (``dv.run``, ``dv.sweep``,
``dv.build_simulation``, ``dv.Simulation``), when ``davinci_fluids`` is imported after xarray,
or by ``import davinci_fluids.accessor`` (needed only for a Dataset opened from a file before
any of these was used)::

    ds = xr.open_dataset("runs/a/result.nc")
    ds.davinci.plugs()            # the plug table, indexed by (time, plug_id)
    ds.davinci.summary            # summary.json as a dict (dv.run returns it on the Dataset)
    ds.davinci.growth()           # the growth-law fits of summary.json, recomputed
    ds.davinci.plot("growth")     # a figure (``ax=`` to draw into your axes)
    ds.davinci.config             # the effective config as a dict

A sweep's stacked Dataset holds many runs: select one first (``ds.sel(friction=0.5)``).
"""

from __future__ import annotations

import json
import tomllib
from typing import Any

import xarray as xr

from davinci_fluids.analysis.plug_table import has_plug_table, plug_table

#: the figures ``plot`` draws
FIGURES = ("velocity", "growth")


@xr.register_dataset_accessor("davinci")
class DavinciAccessor:
    """The davinci-fluids view of a run's Dataset."""

    def __init__(self, ds: xr.Dataset) -> None:
        self._ds = ds

    def _one_run(self, what: str) -> xr.Dataset:
        ds = self._ds
        extra = [d for d in ds.dims if d not in {"time", "x", "y", "x_face", "y_face", "step",
                                                "plug", "plug_record", "nv"}
                 and not d.endswith("_component")]  # fmt: skip
        if extra or not has_plug_table(ds):
            raise ValueError(
                f"{what} needs one run's Dataset (result.nc); this one has dimensions "
                f"{', '.join(map(str, extra)) or 'and no plug table'}: select one member "
                "first, e.g. ds.sel(friction=0.5)"
            )
        return ds

    @property
    def summary(self) -> dict[str, Any]:
        """The run's summary (summary.json: growth fits and their verdicts, certificates,
        events), as :func:`davinci_fluids.run` returns it on the Dataset; recomputed from the
        stored config for a file written before the ``summary`` attribute existed."""
        text = self._ds.attrs.get("summary")
        if text is not None:
            return json.loads(str(text))
        from davinci_fluids.io.config import parse_config
        from davinci_fluids.io.kinds import summarize
        from davinci_fluids.io.output import summary_json

        summary = summarize(self._one_run("summary"), parse_config(self.config))
        return json.loads(summary_json(summary))  # the stored form: NaN as None, lists

    @property
    def config(self) -> dict[str, Any]:
        """The effective config the run was made with (its ``config`` attribute)."""
        return tomllib.loads(str(self._ds.attrs.get("config", "")))

    def plugs(self) -> Any:
        """The plug table as a pandas DataFrame indexed by (time, plug_id), one column per
        plug-table variable without its ``plug_`` prefix (plugs.csv as a table)."""
        import pandas as pd

        table = plug_table(self._one_run("plugs()"))
        return pd.DataFrame(table).set_index(["time", "plug_id"]).sort_index()

    def growth(self) -> list[dict[str, Any]]:
        """The growth-law fits (summary.json's ``plugs``), recomputed from this Dataset and
        its stored config (:func:`davinci_fluids.api.summarize`)."""
        from davinci_fluids.io.config import parse_config
        from davinci_fluids.io.kinds import summarize

        ds = self._one_run("growth()")
        return summarize(ds, parse_config(self.config))["plugs"]

    def plot(self, which: str = "velocity", *, ax: Any = None) -> Any:
        """A figure of the run: ``"velocity"`` (profiles or maps with the plugs) or
        ``"growth"`` (plug sizes with the fitted and analytic laws); returns the Figure."""
        from davinci_fluids.plotting import plot_plug_growth, plot_velocity

        if which not in FIGURES:
            raise ValueError(f"which must be one of {', '.join(FIGURES)}, got {which!r}")
        ds = self._one_run("plot()")
        if which == "velocity":
            return plot_velocity(ds, ax=ax)
        return plot_plug_growth(ds, self.growth(), ax=ax)


__all__ = ["DavinciAccessor"]
