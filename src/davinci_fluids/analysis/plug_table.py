"""The plug table of a run's Dataset, keyed by (time, plug): one writer, one reader.

A run's plugs are recorded at its saved times; each has a persistent id, kept until it merges
or splits. In the Dataset (and result.nc) the table is a set of variables ``plug_<column>``
on the dimensions (``time``, ``plug``), where the coordinate ``plug`` holds every id the run
ever had, so that ``ds.plug_width.sel(time=0.05, plug=3)`` is plug 3's width at t = 0.05 and a
sweep's members align on their plug ids. A plug that does not exist at a time is NaN there
(every column, integer counts included, is stored as a float for that reason); the flag of
the per-cell map ``plug_id`` (−1 outside plugs) is separate.

Files written before this layout (issue 12) have the table flattened on one dimension
``plug_record``, with the key as variables ``plug_time`` and ``plug_plug_id``.
:func:`plug_table` reads both, and every reader of the package (plugs.csv, the summaries, the
figures, ``ds.davinci.plugs()``) goes through it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from davinci_fluids._lazy import lazy_module

xr = lazy_module("xarray")  # loaded on first use: a validation does not need it

#: columns that count or flag: read back as integers (plugs.csv writes them so)
INTEGER_COLUMNS = frozenset({"plug_id", "cells", "at_wall", "touches_wall"})
#: the table's key columns, which are the coordinates (time, plug) of the keyed layout
KEY_COLUMNS = ("time", "plug_id")
#: the plug id coordinate's attributes
PLUG_COORDINATE_ATTRS = {
    "units": "1",
    "long_name": "persistent plug id (kept until the plug merges or splits)",
}


def plug_table_variables(
    rows: Sequence[Mapping[str, Any]],
    times: Sequence[float] | np.ndarray,
    columns: Mapping[str, tuple[str, str]],
) -> dict[str, Any]:
    """The plug table as Dataset variables ``plug_<column>`` on (``time``, ``plug``).

    Parameters
    ----------
    rows : one record per plug and saved time, with at least ``time`` and ``plug_id``; a
        column a record lacks is NaN.
    times : the run's saved times (the Dataset's ``time``): every record's time is one.
    columns : ``{column: (units, long_name)}``, ``time`` and ``plug_id`` among them (they
        become the key, not variables).

    Returns
    -------
    dict
        ``plug`` (the coordinate of every id, ascending) and one DataArray per other column.
    """
    ids = sorted({int(r["plug_id"]) for r in rows})
    at_time = {float(t): j for j, t in enumerate(np.asarray(times, dtype=float))}
    at_plug = {pid: k for k, pid in enumerate(ids)}
    where = [(at_time[float(r["time"])], at_plug[int(r["plug_id"])]) for r in rows]
    j, k = (np.array(a, dtype=np.intp) for a in zip(*where, strict=True)) if where else ([], [])
    out: dict[str, Any] = {
        "plug": xr.DataArray(
            np.array(ids, dtype=np.int64), dims=("plug",), attrs=dict(PLUG_COORDINATE_ATTRS)
        ),  # fmt: skip
    }
    for col, (units, long_name) in columns.items():
        if col in KEY_COLUMNS:
            continue
        values = np.full((len(at_time), len(ids)), np.nan)
        values[j, k] = [float(r.get(col, np.nan)) for r in rows]
        attrs = {"units": units, "long_name": long_name + " (NaN where the plug does not exist)"}
        out[f"plug_{col}"] = xr.DataArray(values, dims=("time", "plug"), attrs=attrs)
    return out


def has_plug_table(ds: Any) -> bool:
    """Whether a Dataset has a plug table, in either layout (module docstring)."""
    return "plug" in ds.dims or "plug_time" in ds


def _columns(ds: Any, dims: tuple[str, ...]) -> list[str]:
    return [str(n)[len("plug_"):] for n in ds.data_vars
            if str(n).startswith("plug_") and ds[n].dims == dims]  # fmt: skip


def plug_table(ds: Any) -> dict[str, np.ndarray]:
    """The plug table of a run's Dataset as columns, one entry per plug and saved time, in
    time order and then by plug id: ``time``, ``plug_id`` and every ``plug_<column>``
    without its prefix (integer columns as integers). Empty columns where there is none.

    Reads the keyed layout (``time`` × ``plug``, a record wherever any column is finite) and
    the flattened one of older files (``plug_record``).
    """
    if "plug" in ds.dims:
        names = _columns(ds, ("time", "plug"))
        values = {c: np.asarray(ds[f"plug_{c}"].values, dtype=float) for c in names}
        present = np.zeros((ds.sizes["time"], ds.sizes["plug"]), dtype=bool)
        for v in values.values():
            present |= np.isfinite(v)
        j, k = np.nonzero(present)  # row-major: time first, then ascending plug id
        table = {"time": np.asarray(ds["time"].values, dtype=float)[j],
                 "plug_id": np.asarray(ds["plug"].values)[k].astype(np.int64)}  # fmt: skip
        table.update({c: v[j, k] for c, v in values.items()})
    elif "plug_time" in ds:
        table = {c: np.asarray(ds[f"plug_{c}"].values) for c in _columns(ds, ("plug_record",))}
        finite = np.isfinite(np.asarray(table["time"], dtype=float))  # a sweep's old padding
        table = {c: v[finite] for c, v in table.items()}
    else:
        return {"time": np.zeros(0), "plug_id": np.zeros(0, dtype=np.int64)}
    for c in INTEGER_COLUMNS & table.keys():
        table[c] = np.asarray(table[c]).astype(np.int64)
    return table


def plug_rows(ds: Any, columns: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """The plug table as one dict per record (Python numbers), with the given columns (all by
    default; a column the Dataset lacks is left out)."""
    table = plug_table(ds)
    names = [c for c in (columns or table) if c in table]
    n = len(table["time"])
    return [{c: table[c][i].item() for c in names} for i in range(n)]


__all__ = [
    "INTEGER_COLUMNS",
    "has_plug_table",
    "plug_rows",
    "plug_table",
    "plug_table_variables",
]
