"""Writing a run's products: result.nc, plugs.csv, summary.json and figures, atomically.

Every file is written under a unique temporary name in the same directory (a random name,
created exclusively with ``O_EXCL``, so no planted symlink is followed), fsynced, and moved
into place with :func:`os.replace`: an interrupted write never leaves a truncated file, and an
existing file is replaced only by a complete new one.  result.nc is first made in memory, so a
full disk is an ordinary ``OSError`` on a plain write (HDF5 writing to a full disk can crash).
:func:`write_run` writes the manifest last (:mod:`davinci_fluids.io.rundir`).
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from davinci_fluids._files import temporary_file
from davinci_fluids._lazy import lazy_module
from davinci_fluids.analysis.channel_records import PLUG_COLUMNS
from davinci_fluids.analysis.plug_table import has_plug_table, plug_table
from davinci_fluids.analysis.plugs_plane import plane_table_columns as PLUG_COLUMNS_PLANE
from davinci_fluids.analysis.section_records import PLUG_COLUMNS_2D

xr = lazy_module("xarray")  # loaded on first use: a validation does not need it


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp_path)`` and move the result onto ``path`` in one step."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with temporary_file(path.parent, f".{path.stem}.", path.suffix) as tmp_path:
        write(tmp_path)
        with open(tmp_path, "rb+") as fh:  # on disk before it takes the real name
            os.fsync(fh.fileno())
        # created 0600 (as mkstemp does); give the result the usual permissions under the umask
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp_path, 0o666 & ~umask)
        os.replace(tmp_path, path)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))


#: variables of at least this many values are written compressed
COMPRESS_FROM = 1 << 14


def write_netcdf(ds: xr.Dataset, path: Path) -> None:
    """result.nc through xarray's h5netcdf engine (NetCDF-4), built in memory first.

    The Dataset is in memory, so no dask scheduler is needed to write it; one is pinned
    because under a ``dask.distributed`` client (a sweep's worker, a user's notebook) xarray
    would otherwise take a distributed lock named after the in-memory target, which the
    scheduler does not know ("Semaphore or Lock ... not known").
    """
    # large variables (maps over many snapshots) are compressed, losslessly: gzip level 1
    # with the byte shuffle, which costs little time and halves a smooth field's size
    encoding = {
        name: {"zlib": True, "complevel": 1, "shuffle": True}
        for name, var in ds.data_vars.items()
        if var.size >= COMPRESS_FROM and var.dtype.kind in "fiu"
    }
    import dask

    with dask.config.set(scheduler="synchronous"):
        data = ds.to_netcdf(engine="h5netcdf", encoding=encoding)
    atomic_write(path, lambda p: p.write_bytes(data))


def write_zarr(ds: xr.Dataset, path: Path) -> None:
    """A (large, possibly dask-backed) Dataset as a Zarr store, computed chunk by chunk, so
    that it never has to fit in memory at once; made under a temporary name and moved onto
    ``path`` in one step (an earlier store at ``path`` is replaced only once the new one is
    complete). Zarr's default codec compresses every chunk losslessly.

    Computed with the synchronous scheduler for the reason :func:`write_netcdf` gives, and
    because the chunks are reads of the members' files, which a local thread pool would only
    contend for.
    """
    import dask

    path.parent.mkdir(parents=True, exist_ok=True)
    for variable in ds.variables.values():
        variable.encoding = {}  # the members' netCDF encodings mean nothing to Zarr
    with (temporary_file(path.parent, f".{path.stem}.", ".zarr", is_directory=True) as tmp,
          temporary_file(path.parent, f".{path.stem}.", ".old.zarr", is_directory=True) as old):  # fmt: skip
        with dask.config.set(scheduler="synchronous"):
            # Zarr format 2: its specification covers the text variables (member configs and
            # summaries) that format 3 has no stable data type for yet, and every Zarr reader
            # reads it; consolidated metadata opens the store in one read
            ds.to_zarr(tmp, mode="w", zarr_format=2, consolidated=True)
        if path.exists():  # the old store, kept until the new one has its name, then removed
            os.replace(path, old)
        os.replace(tmp, path)


def plug_table_csv(ds: xr.Dataset) -> str:
    """The plug records as CSV text, one row per plug per saved time."""
    # the columns of the run's model: a plane run's plugs move in the plane (two velocity
    # components and a rotation), a duct's have areas, a 1D run's edges
    if "plug_angular_velocity" in ds:
        columns: tuple[str, ...] = PLUG_COLUMNS_PLANE
    else:
        columns = PLUG_COLUMNS_2D if "plug_area" in ds else PLUG_COLUMNS
    table = plug_table(ds)
    names = [c for c in columns if c in table] if has_plug_table(ds) else []  # none: no plugs
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(names)
    for row in zip(*(table[c] for c in names), strict=True):
        writer.writerow([_fmt(v) for v in row])
    return buf.getvalue()


def _finite(value: Any) -> Any:
    """The summary with every non-finite number written as null (JSON has no NaN): a fit that
    produced NaN is "no value", not a reason to lose the run's outputs."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if isinstance(value, float | np.floating) and not np.isfinite(value):
        return None
    return value


#: the Dataset attribute that holds summary.json (compact JSON, non-finite numbers as null)
SUMMARY_ATTRIBUTE = "summary"


def with_summary(ds: xr.Dataset, summary: dict[str, Any]) -> xr.Dataset:
    """``ds`` with its run summary (the growth fits, certificates and events of summary.json)
    stored as the ``summary`` attribute, in place: so the Dataset that :func:`davinci_fluids.run`
    returns, and result.nc, carry the summary themselves (``ds.davinci.summary``)."""
    ds.attrs[SUMMARY_ATTRIBUTE] = summary_json(summary)
    return ds


def summary_json(summary: dict[str, Any]) -> str:
    """A run summary as compact JSON, every non-finite number as null (summary.json's form)."""
    return json.dumps(_finite(summary), allow_nan=False)


def _fmt(v: Any) -> str:
    if isinstance(v, np.integer | int):
        return str(int(v))
    v = float(v)
    return "" if np.isnan(v) else repr(v)


def write_outputs(
    ds: xr.Dataset, out_dir: str | os.PathLike, summary: dict[str, Any], *, figures: bool = True
) -> list[Path]:
    """Write all products of a run into ``out_dir``; returns the paths written."""
    out = Path(out_dir)
    written = []
    if figures:
        from davinci_fluids.plotting import skipped_figures

        skipped = skipped_figures(ds, summary["plugs"])
        if skipped:
            summary = {**summary, "figures_skipped": skipped}
    with_summary(ds, summary)  # result.nc carries summary.json too
    write_netcdf(ds, out / "result.nc")
    written.append(out / "result.nc")
    atomic_write_text(out / "plugs.csv", plug_table_csv(ds))
    written.append(out / "plugs.csv")
    atomic_write_text(
        out / "summary.json", json.dumps(_finite(summary), indent=2, allow_nan=False) + "\n"
    )
    written.append(out / "summary.json")
    if figures:
        from davinci_fluids.plotting import figure_files

        for name, draw in figure_files(ds, summary["plugs"]).items():
            atomic_write(out / name, draw)
            written.append(out / name)
    return written


def write_run(
    ds: xr.Dataset, out_dir: str | os.PathLike, summary: dict[str, Any], *, figures: bool = True
) -> list[Path]:
    """Every output, then the manifest that says the run is finished (written last), then
    the checkpoint removed: the lifecycle of :mod:`davinci_fluids.io.rundir`."""
    from davinci_fluids.io.rundir import write_manifest
    from davinci_fluids.simulation.checkpoint import CHECKPOINT_NAME, fsync_directory

    out = Path(out_dir)
    written = write_outputs(ds, out, summary, figures=figures)
    status = str(ds.attrs.get("status", "complete"))
    if status == "complete" or status.startswith("failed"):
        # a finished run (complete, or failed for good): the manifest marks it final
        write_manifest(out, "complete" if status == "complete" else "failed", written,
                       atomic_write_text)  # fmt: skip
        (out / CHECKPOINT_NAME).unlink(missing_ok=True)
        fsync_directory(out)
    return written
