"""Compare two davinci run directories: the project's "behaviour kept" check.

A reference directory (``result.nc``, ``plugs.csv``, ``summary.json``, optionally
``config.toml``) is compared with a new one.  Everything the reference holds must be in the
new output (additions are fine), and the values must agree:

- Exact solvers (channel and pipe with ``method = "grid"``, and ``method = "fronts"``): every
  float to ``1e-12`` of its scale, integers exactly, NaNs at the same places.
- Ducts (``method = "duct"``): the solution is only defined up to the certified duality gap
  of each step, so floats agree to ``1e-6`` of their scale, and the plug maps (``plug_id``,
  and the integer plug columns derived from them) exactly.  The solver's own diagnostics
  (gaps, iteration counts) may change, as long as every new gap still meets the tolerance;
  their changes are reported as notes, not differences.

The scale of a variable is its range over the reference, but at least 1 % of its largest
magnitude: a quantity that barely varies (a conserved momentum, whose range is round-off)
is then not judged against its own round-off.  An absolute floor of 1e-300 keeps all-zero
variables exact.  Scalars in ``summary.json`` and the attributes are compared relative to
their magnitude.

Usage::

    python tools/compare_outputs.py REF_DIR NEW_DIR

prints the differences and the largest deviations seen, and exits 1 if there is any
difference.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

#: relative tolerance of the exact solvers (grid channel and pipe, fronts)
RTOL_EXACT = 1e-12
#: relative tolerance of the duct solver (certified to a duality gap, not exact)
RTOL_DUCT = 1e-6
#: absolute floor of every tolerance, so that an all-zero variable must stay zero
ATOL_FLOOR = 1e-300
#: a variable's scale is at least this fraction of its largest magnitude
MIN_SCALE_FRACTION = 1e-2

#: attributes that name the package version: they may differ freely
VERSION_ATTRS = frozenset({"version", "davinci_fluids_version"})
#: summary.json keys that may differ freely
IGNORED_SUMMARY_KEYS = frozenset({"version"})
#: duct solver diagnostics: how the answer was found, not what it is (see module docstring)
DUCT_DIAGNOSTIC_VARS = frozenset({"gap", "step_gap", "step_iterations"})
DUCT_DIAGNOSTIC_SUMMARY = frozenset({"max_step_gap", "mean_iterations"})
DUCT_GAP_VARS = frozenset({"gap", "step_gap"})
#: plug-table columns that count cells or flag plugs: exact even for a duct (they follow from
#: the plug maps, which must be equal)
INTEGER_PLUG_COLUMNS = frozenset({"plug_id", "cells", "at_wall", "touches_wall"})


@dataclass
class Deviation:
    """The largest deviation seen in one compared item."""

    where: str
    diff: float
    tol: float

    @property
    def ratio(self) -> float:
        """The deviation in units of its tolerance (above 1 is a difference)."""
        return self.diff / self.tol if self.tol > 0 else (math.inf if self.diff > 0 else 0.0)


@dataclass
class Comparison:
    """The outcome of :func:`compare_dirs`.

    Attributes
    ----------
    differences : list of str
        Human-readable differences; empty means the outputs agree.
    notes : list of str
        Changes that are allowed but worth seeing (duct solver diagnostics).
    deviations : list of Deviation
        The largest deviation of every numeric item compared, for reporting.
    method : str or None
        The reference run's method (``grid``, ``fronts`` or ``duct``).
    rtol : float
        The relative tolerance applied to the float values.
    """

    differences: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    deviations: list[Deviation] = field(default_factory=list)
    method: str | None = None
    rtol: float = RTOL_EXACT

    def diff(self, text: str) -> None:
        self.differences.append(text)

    def record(self, where: str, diff: float, tol: float) -> bool:
        """Keep the deviation of one item; returns whether it is within tolerance."""
        self.deviations.append(Deviation(where, float(diff), float(tol)))
        return diff <= tol

    def largest(self, n: int = 5) -> list[Deviation]:
        """The ``n`` deviations largest relative to their tolerance (non-zero ones only)."""
        nonzero = [d for d in self.deviations if d.diff > 0]
        return sorted(nonzero, key=lambda d: d.ratio, reverse=True)[:n]


# ---------------------------------------------------------------------------------------------
# numbers


def _scale(values: np.ndarray) -> float:
    """The scale a float array's differences are measured against (module docstring)."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return 0.0
    span = float(finite.max() - finite.min())
    return max(span, MIN_SCALE_FRACTION * float(np.abs(finite).max()))


def _compare_floats(
    cmp: Comparison, where: str, ref: np.ndarray, new: np.ndarray, rtol: float
) -> None:
    ref = np.asarray(ref, dtype=float)
    new = np.asarray(new, dtype=float)
    # NaN and ±inf mark "no value" / "outside": they must sit at the same places
    for name, test in (("NaN", np.isnan), ("+inf", np.isposinf), ("-inf", np.isneginf)):
        moved = test(ref) != test(new)
        if moved.any():
            cmp.diff(f"{where}: {name} at different places ({int(moved.sum())} entries)")
            return
    finite = np.isfinite(ref)
    if not finite.any():
        return
    delta = np.abs(new[finite] - ref[finite])
    tol = rtol * _scale(ref) + ATOL_FLOOR
    worst = int(np.argmax(delta))
    if not cmp.record(where, delta[worst], tol):
        index = np.unravel_index(np.flatnonzero(finite)[worst], ref.shape)
        cmp.diff(
            f"{where}: max |new - ref| = {delta[worst]:.3e} > tol {tol:.3e} at index "
            f"{tuple(int(i) for i in index)} (ref {float(ref[index])!r}, new {float(new[index])!r}); "
            f"{int((delta > tol).sum())} of {delta.size} values out of tolerance"
        )


def _compare_arrays(
    cmp: Comparison, where: str, ref: np.ndarray, new: np.ndarray, rtol: float, exact: bool
) -> None:
    """Compare two arrays of the same shape: floats to tolerance, anything else exactly."""
    if ref.dtype.kind == "f" and not exact:
        _compare_floats(cmp, where, ref, new, rtol)
    elif ref.dtype.kind in "iub" or ref.dtype.kind == "f":
        bad = ref != new
        if ref.dtype.kind == "f":
            bad &= ~(np.isnan(ref) & np.isnan(np.asarray(new, dtype=float)))
        if bad.any():
            cmp.diff(
                f"{where}: {int(np.sum(bad))} of {ref.size} values differ "
                f"(must be exactly equal); first at index "
                f"{tuple(int(i) for i in np.argwhere(bad)[0])}"
            )
        else:
            cmp.record(where, 0.0, 0.0)
    elif not np.array_equal(ref, new):
        cmp.diff(f"{where}: values differ (compared exactly, dtype {ref.dtype})")


def _close(a: float, b: float, rtol: float) -> tuple[bool, float, float]:
    """Scalar comparison relative to the magnitude: (within, |a - b|, tolerance)."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b), 0.0, 0.0
    if math.isinf(a) or math.isinf(b):
        return a == b, 0.0, 0.0
    delta = abs(a - b)
    tol = rtol * max(abs(a), abs(b)) + ATOL_FLOOR
    return delta <= tol, delta, tol


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)


def _compare_json(
    cmp: Comparison, where: str, ref: Any, new: Any, rtol: float, ignore: frozenset = frozenset()
) -> None:
    """Compare parsed JSON: ref keys present in new, lists elementwise, numbers to tolerance."""
    if isinstance(ref, dict):
        if not isinstance(new, dict):
            cmp.diff(f"{where}: expected a table, got {type(new).__name__}")
            return
        for key, value in ref.items():
            if key in ignore:
                continue
            if key not in new:
                cmp.diff(f"{where}.{key}: missing")
                continue
            _compare_json(cmp, f"{where}.{key}", value, new[key], rtol)
    elif isinstance(ref, list):
        if not isinstance(new, list) or len(new) != len(ref):
            got = len(new) if isinstance(new, list) else type(new).__name__
            cmp.diff(f"{where}: expected a list of {len(ref)}, got {got}")
            return
        for i, (a, b) in enumerate(zip(ref, new, strict=True)):
            _compare_json(cmp, f"{where}[{i}]", a, b, rtol)
    elif _is_number(ref) and _is_number(new):
        if isinstance(ref, int | np.integer) and isinstance(new, int | np.integer):
            if ref != new:
                cmp.diff(f"{where}: {new!r} != reference {ref!r} (integers must be equal)")
            return
        ok, delta, tol = _close(float(ref), float(new), rtol)
        cmp.record(where, delta, tol)
        if not ok:
            cmp.diff(f"{where}: {new!r} vs reference {ref!r} (|diff| {delta:.3e} > {tol:.3e})")
    elif ref != new:
        cmp.diff(f"{where}: {new!r} != reference {ref!r}")


# ---------------------------------------------------------------------------------------------
# config text


def _normalise_config(data: dict[str, Any]) -> dict[str, Any]:
    """A parsed config with machine-specific parts removed.

    The loader resolves ``geometry.mask`` to an absolute path, which depends on where the
    checkout lives, so only the file name is kept.
    """
    geometry = data.get("geometry")
    if isinstance(geometry, dict) and isinstance(geometry.get("mask"), str):
        geometry = dict(geometry, mask=Path(geometry["mask"]).name)
        data = dict(data, geometry=geometry)
    return data


def _compare_config_text(cmp: Comparison, where: str, ref: str, new: str) -> None:
    """The reference config's keys and values must all be in the new one."""
    try:
        ref_data = _normalise_config(tomllib.loads(ref))
    except tomllib.TOMLDecodeError as exc:
        cmp.diff(f"{where}: the reference is not valid TOML ({exc})")
        return
    try:
        new_data = _normalise_config(tomllib.loads(new))
    except tomllib.TOMLDecodeError as exc:
        cmp.diff(f"{where}: not valid TOML ({exc})")
        return
    # config values are inputs, copied through: they must be equal, not close
    _compare_json(cmp, where, ref_data, new_data, rtol=0.0)


# ---------------------------------------------------------------------------------------------
# result.nc


def _open(path: Path) -> xr.Dataset:
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        return ds.load()


#: attributes that hold an input file's path (the CF scalar copy of ``[geometry] mask``):
#: compared by file name, as the config's mask is, since a clone elsewhere has another path
PATH_ATTRS = frozenset({"geometry_mask"})


def _compare_attr(cmp: Comparison, where: str, key: str, ref: Any, new: Any, rtol: float) -> None:
    if key == "config" and isinstance(ref, str) and isinstance(new, str):
        _compare_config_text(cmp, where, ref, new)
        return
    if key in PATH_ATTRS and isinstance(ref, str) and isinstance(new, str):
        ref, new = Path(ref).name, Path(new).name
    if isinstance(ref, str):
        if not isinstance(new, str):
            cmp.diff(f"{where}: expected text, got {type(new).__name__} {new!r}")
            return
        # JSON-valued text (the event list) is compared by value, so that event times are
        # judged like the other floats rather than by their printed digits
        if ref.startswith(("[", "{")):
            try:
                ref_json, new_json = json.loads(ref), json.loads(new)
            except json.JSONDecodeError:
                pass
            else:
                if (
                    key == "parameters"
                    and isinstance(ref_json, dict)
                    and isinstance(new_json, dict)
                ):
                    # the model's parameters carry the config's tables, mask path included
                    ref_json, new_json = _normalise_config(ref_json), _normalise_config(new_json)
                _compare_json(cmp, where, ref_json, new_json, rtol)
                return
        if ref != new:
            cmp.diff(f"{where}: {new!r} != reference {ref!r}")
        return
    ref_arr, new_arr = np.asarray(ref), np.asarray(new)
    if ref_arr.shape != new_arr.shape:
        cmp.diff(f"{where}: shape {new_arr.shape} != reference {ref_arr.shape}")
        return
    if ref_arr.dtype.kind in "iub":
        if new_arr.dtype.kind not in "iub" or not np.array_equal(ref_arr, new_arr):
            cmp.diff(f"{where}: {new!r} != reference {ref!r}")
        return
    if ref_arr.dtype.kind == "f":
        if new_arr.dtype.kind not in "iuf":
            cmp.diff(f"{where}: {new!r} != reference {ref!r}")
            return
        for a, b in zip(ref_arr.ravel(), new_arr.ravel(), strict=True):
            ok, delta, tol = _close(float(a), float(b), rtol)
            cmp.record(where, delta, tol)
            if not ok:
                cmp.diff(f"{where}: {new!r} vs reference {ref!r} (|diff| {delta:.3e})")
                return
        return
    if not np.array_equal(ref_arr, new_arr):
        cmp.diff(f"{where}: {new!r} != reference {ref!r}")


def _compare_attrs(cmp: Comparison, where: str, ref: dict, new: dict, rtol: float) -> None:
    for key, value in ref.items():
        if key in VERSION_ATTRS:
            continue
        if key not in new:
            cmp.diff(f"{where}attrs[{key!r}]: missing")
            continue
        _compare_attr(cmp, f"{where}attrs[{key!r}]", key, value, new[key], rtol)


def _compare_duct_diagnostic(
    cmp: Comparison, name: str, ref: xr.DataArray, new: xr.DataArray, tolerance: float | None
) -> None:
    """Gaps and iteration counts: the certificate must hold; changes are only noted."""
    r, n = ref.values, new.values
    if name in DUCT_GAP_VARS and tolerance is not None:
        over = np.isfinite(n) & (n > tolerance)
        if over.any():
            cmp.diff(
                f"{name}: {int(over.sum())} gaps above the tolerance {tolerance:g} "
                f"(largest {float(np.nanmax(n)):.3e}): the certificate does not hold"
            )
        if (np.isnan(r) != np.isnan(n)).any():
            cmp.diff(f"{name}: NaN at different places")
    if not np.array_equal(r, n, equal_nan=r.dtype.kind == "f"):
        if r.dtype.kind == "f":
            cmp.notes.append(
                f"{name}: changed (max {float(np.nanmax(n)):.3e}, reference "
                f"{float(np.nanmax(r)):.3e})"
            )
        else:
            cmp.notes.append(
                f"{name}: changed (mean {float(n.mean()):.1f}, reference {float(r.mean()):.1f})"
            )


def compare_netcdf(cmp: Comparison, ref_path: Path, new_path: Path) -> None:
    """Compare two result.nc files into ``cmp`` (its ``method`` and ``rtol`` already set)."""
    compare_datasets(cmp, _open(ref_path), _open(new_path))


#: the note the keyed plug table's long names gained (issue 12)
KEYED_NOTE = " (NaN where the plug does not exist)"


def _sorted_records(ds: xr.Dataset) -> xr.Dataset:
    """A flattened plug table (``plug_record``) in the order (time, plug_id): the order of a
    keyed table, which has no other."""
    if "plug_record" not in ds.dims or "plug_time" not in ds:
        return ds
    order = np.lexsort((ds["plug_plug_id"].values, ds["plug_time"].values))
    return ds.isel(plug_record=order)


def _flattened_like(new: xr.Dataset, ref: xr.Dataset) -> xr.Dataset:
    """A keyed plug table (``time`` × ``plug``, issue 12) as the flattened one of a reference
    written before it, so that an older reference judges the new values: the records in
    (time, plug_id) order, the keys' attributes as the reference's, the long names without
    the keyed layout's note."""
    if "plug" not in new.dims or "plug_record" not in ref.dims:
        return new
    from davinci_fluids.analysis.plug_table import plug_table

    table = plug_table(new)
    keyed = [n for n in new.data_vars if new[n].dims == ("time", "plug")]
    attrs = {n: dict(new[n].attrs) for n in keyed}
    out = new.drop_vars([*keyed, "plug"])
    for column, values in table.items():
        name = f"plug_{column}"
        a = (
            dict(ref[name].attrs)
            if column in ("time", "plug_id") and name in ref
            else attrs.get(name, {})
        )
        if "long_name" in a:
            a["long_name"] = str(a["long_name"]).replace(KEYED_NOTE, "")
        out[name] = xr.DataArray(values, dims=("plug_record",), attrs=a)
    return out


def compare_datasets(cmp: Comparison, ref: xr.Dataset, new: xr.Dataset) -> None:
    """Compare two loaded result datasets into ``cmp`` (its ``method`` and ``rtol`` set).

    A reference with the flattened plug table and a new run with the keyed one are compared
    record by record (:func:`_flattened_like`)."""
    ref, new = _sorted_records(ref), _sorted_records(_flattened_like(new, ref))
    duct = cmp.method == "duct"
    rtol = cmp.rtol
    for dim, size in ref.sizes.items():
        if dim not in new.sizes:
            cmp.diff(f"result.nc: dimension {dim!r} missing")
        elif new.sizes[dim] != size:
            cmp.diff(f"result.nc: dimension {dim!r} has {new.sizes[dim]} entries, not {size}")
    tolerance = ref.attrs.get("tolerance")
    tolerance = float(tolerance) if tolerance is not None else None
    for name in ref.variables:
        r = ref[name]
        kind = "coordinate" if name in ref.coords else "variable"
        where = f"result.nc {kind} {name!r}"
        if name not in new.variables:
            cmp.diff(f"{where}: missing")
            continue
        n = new[name]
        if (name in ref.coords) != (name in new.coords):
            cmp.diff(f"{where}: is a {'data variable' if kind == 'coordinate' else 'coordinate'}")
        if n.dims != r.dims:
            cmp.diff(f"{where}: dimensions {n.dims} != reference {r.dims}")
            continue
        if n.shape != r.shape:
            cmp.diff(f"{where}: shape {n.shape} != reference {r.shape}")
            continue
        if n.dtype != r.dtype:
            cmp.diff(f"{where}: dtype {n.dtype} != reference {r.dtype}")
            if n.dtype.kind != r.dtype.kind:
                continue
        _compare_attrs(cmp, f"{where} ", dict(r.attrs), dict(n.attrs), rtol)
        if duct and name in DUCT_DIAGNOSTIC_VARS:
            _compare_duct_diagnostic(cmp, name, r, n, tolerance)
            continue
        _compare_arrays(cmp, where, r.values, n.values, rtol, exact=False)
    _compare_attrs(cmp, "result.nc ", dict(ref.attrs), dict(new.attrs), rtol)


# ---------------------------------------------------------------------------------------------
# plugs.csv, summary.json, config.toml


def _read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    """The header and the rows, in (time, plug_id) order: a plug table's records have no other
    (the keyed table of issue 12 writes them so; older files in the order plugs were found)."""
    with path.open(newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows:
        return [], []
    head, body = rows[0], rows[1:]
    if "time" in head and "plug_id" in head:
        t, p = head.index("time"), head.index("plug_id")
        body.sort(key=lambda r: (float(r[t]), int(r[p])))
    return head, body


def _column_values(cells: list[str]) -> np.ndarray | None:
    """A CSV column as floats (empty = NaN), or None if some entry is not a number."""
    try:
        return np.array([float(c) if c != "" else math.nan for c in cells], dtype=float)
    except ValueError:
        return None


def compare_csv(cmp: Comparison, ref_path: Path, new_path: Path) -> None:
    """Compare two plugs.csv files: reference columns present, same rows, values close."""
    ref_head, ref_rows = _read_csv(ref_path)
    new_head, new_rows = _read_csv(new_path)
    missing = [c for c in ref_head if c not in new_head]
    if missing:
        cmp.diff(f"plugs.csv: columns missing: {', '.join(missing)}")
    if len(new_rows) != len(ref_rows):
        cmp.diff(f"plugs.csv: {len(new_rows)} rows, reference has {len(ref_rows)}")
        return
    for col in ref_head:
        if col in missing:
            continue
        i, j = ref_head.index(col), new_head.index(col)
        r_cells = [row[i] for row in ref_rows]
        n_cells = [row[j] for row in new_rows]
        where = f"plugs.csv column {col!r}"
        r, n = _column_values(r_cells), _column_values(n_cells)
        if r is None or n is None:
            if r_cells != n_cells:
                cmp.diff(f"{where}: text values differ")
            continue
        _compare_arrays(cmp, where, r, n, cmp.rtol, exact=col in INTEGER_PLUG_COLUMNS)


def compare_summary(cmp: Comparison, ref_path: Path, new_path: Path) -> None:
    """Compare two summary.json files: reference keys present, numbers close."""
    ref = json.loads(ref_path.read_text(encoding="utf-8"))
    new = json.loads(new_path.read_text(encoding="utf-8"))
    ignore = IGNORED_SUMMARY_KEYS
    if cmp.method == "duct" and isinstance(ref, dict) and isinstance(new, dict):
        ignore = ignore | DUCT_DIAGNOSTIC_SUMMARY
        for key in DUCT_DIAGNOSTIC_SUMMARY & ref.keys():
            if key not in new:
                cmp.diff(f"summary.json.{key}: missing")
            elif new[key] != ref[key]:
                cmp.notes.append(f"summary.json.{key}: {new[key]!r} (reference {ref[key]!r})")
        tolerance, gap = new.get("tolerance", ref.get("tolerance")), new.get("max_step_gap")
        if _is_number(gap) and _is_number(tolerance) and gap > tolerance:
            cmp.diff(f"summary.json.max_step_gap: {gap:.3e} above the tolerance {tolerance:g}")
    _compare_json(cmp, "summary.json", ref, new, cmp.rtol, ignore=ignore)


def compare_config_file(cmp: Comparison, ref_path: Path, new_path: Path) -> None:
    """Compare the config.toml a CLI run writes (reference keys and values present)."""
    _compare_config_text(
        cmp, "config.toml", ref_path.read_text(encoding="utf-8"), new_path.read_text("utf-8")
    )


# ---------------------------------------------------------------------------------------------
# entry points


def compare_dirs(ref_dir: str | Path, new_dir: str | Path) -> Comparison:
    """Compare a run directory with a reference run directory.

    Parameters
    ----------
    ref_dir : str or Path
        The reference: ``result.nc``, ``plugs.csv``, ``summary.json`` (all required) and
        ``config.toml`` (compared when present in both).
    new_dir : str or Path
        The run to check.

    Returns
    -------
    Comparison
        The differences (empty: the behaviour is kept), notes and largest deviations.
    """
    ref_dir, new_dir = Path(ref_dir), Path(new_dir)
    cmp = Comparison()
    ref_nc = ref_dir / "result.nc"
    if not ref_nc.is_file():
        cmp.diff(f"{ref_nc}: reference missing")
        return cmp
    # opening a result.nc costs more than comparing it: the reference is opened once
    try:
        ref_ds = _open(ref_nc)
    except Exception as exc:
        cmp.diff(f"{ref_nc}: reference unreadable ({type(exc).__name__}: {exc})")
        return cmp
    cmp.method = ref_ds.attrs.get("method")
    cmp.rtol = RTOL_DUCT if cmp.method == "duct" else RTOL_EXACT

    def netcdf(cmp: Comparison, _ref: Path, new_path: Path) -> None:
        compare_datasets(cmp, ref_ds, _open(new_path))

    checks = [
        ("result.nc", netcdf, True),
        ("plugs.csv", compare_csv, True),
        ("summary.json", compare_summary, True),
        ("config.toml", compare_config_file, False),
    ]
    for name, check, required in checks:
        ref_file, new_file = ref_dir / name, new_dir / name
        if not ref_file.is_file():
            if required:
                cmp.diff(f"{ref_file}: reference missing")
            continue
        if not new_file.is_file():
            # config.toml is optional: the Python API writes none, only a CLI run does
            if required:
                cmp.diff(f"{name}: missing from {new_dir}")
            continue
        try:
            check(cmp, ref_file, new_file)
        except Exception as exc:  # a malformed file is a difference, not a crash
            cmp.diff(f"{name}: could not be compared ({type(exc).__name__}: {exc})")
    return cmp


def compare_outputs(ref_dir: str | Path, new_dir: str | Path) -> list[str]:
    """The differences between a run directory and its reference (empty: equal).

    Parameters
    ----------
    ref_dir, new_dir : str or Path
        The reference run directory and the run to check (see :func:`compare_dirs`).

    Returns
    -------
    list of str
        Human-readable differences; an empty list means the behaviour is kept.
    """
    return compare_dirs(ref_dir, new_dir).differences


def format_report(cmp: Comparison, n_largest: int = 5) -> str:
    """Differences, notes and the largest deviations as text, verdict on the last line."""
    lines = [f"DIFF  {d}" for d in cmp.differences]
    lines += [f"note  {n}" for n in cmp.notes]
    largest = cmp.largest(n_largest)
    if largest:
        lines.append("largest deviations (|new - ref|, tolerance):")
        lines += [f"  {d.where}: {d.diff:.3e} (tol {d.tol:.3e})" for d in largest]
    elif not cmp.differences:
        lines.append("largest deviation: none (bitwise equal values)")
    verdict = "DIFFERENT" if cmp.differences else "equal"
    n = len(cmp.differences)
    count = f", {n} difference{'s' if n != 1 else ''}" if n else ""
    lines.append(f"{verdict} (method {cmp.method}, rtol {cmp.rtol:g}{count})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """CLI: compare two run directories; exit status 1 if they differ."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("ref_dir", help="reference run directory")
    parser.add_argument("new_dir", help="run directory to check")
    parser.add_argument("--largest", type=int, default=5, help="deviations to list (5)")
    args = parser.parse_args(argv)
    cmp = compare_dirs(args.ref_dir, args.new_dir)
    print(format_report(cmp, args.largest))
    return 1 if cmp.differences else 0


if __name__ == "__main__":
    sys.exit(main())
