"""CF conventions on every Dataset a run makes (issue 12): the data explains itself.

:func:`apply_cf_conventions` is the last step of assembling a run's Dataset, from Python and
from the command line alike.  It

- sets the global ``Conventions`` (CF-1.10), ``title``, ``source`` and ``references``;
- gives the coordinates ``axis`` (T, X, Y), ``standard_name = "time"`` to time, and cell
  bounds (``x_bounds`` from the faces, or the midpoints of a uniform grid) named by the
  coordinate's ``bounds``;
- copies the physical parameters (γ, ρ, σ, g, walls, tolerances, ``[parameters]``: every
  number and text of the effective config in the ``config`` attribute) into one scalar
  attribute each, ``material_friction = 0.5``, ``parameters_rho0 = 1.5``, so a tool that reads
  attributes needs no TOML;
- documents ``plug_id`` with its flag meaning (``-1``: not in a plug).

Nothing is invented: a variable without ``units`` and ``long_name`` stays without them, and the
test that every variable has both (tests/simulation/test_cf.py) fails, naming it.
"""

from __future__ import annotations

import tomllib
from typing import Any

import numpy as np

from davinci_fluids._lazy import lazy_module

xr = lazy_module("xarray")  # loaded on first use: a validation does not need it

CONVENTIONS = "CF-1.10"
REFERENCES = (
    "M. Schwartz and R. Blumenfeld, Plug flow formation and growth in da Vinci fluids; "
    "the package's conventions: docs/theory.md"
)
#: CF axis of each spatial coordinate name the grids use
AXES = {"x": "X", "y": "Y", "time": "T"}


def _flat_parameters(parameters: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"material": {"friction": 0.5}}`` as ``{"material_friction": 0.5}`` (numbers, text
    and lists of numbers; booleans as 0/1, which netCDF attributes can hold)."""
    out: dict[str, Any] = {}
    for key, value in parameters.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flat_parameters(value, f"{name}_"))
        elif isinstance(value, bool):
            out[name] = int(value)
        elif isinstance(value, int | float | str):
            out[name] = value
        elif (
            isinstance(value, list)
            and value
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        ):
            out[name] = np.asarray(value, dtype=float)
    return out


def _bounds(ds: xr.Dataset, name: str) -> np.ndarray | None:
    """(n, 2) cell bounds of a cell-centre coordinate: from its faces where the Dataset has
    them, else the midpoints of a uniform grid (None where the spacing is not uniform)."""
    centres = np.asarray(ds[name].values, dtype=float)
    faces = f"{name}_face"
    if faces in ds.coords and ds.sizes[faces] == centres.size + 1:
        edge = np.asarray(ds[faces].values, dtype=float)
        return np.stack([edge[:-1], edge[1:]], axis=1)
    if centres.size < 2:
        return None
    step = np.diff(centres)
    if not np.allclose(step, step[0], rtol=1e-9, atol=0.0):
        return None
    half = step[0] / 2
    return np.stack([centres - half, centres + half], axis=1)


def apply_cf_conventions(ds: xr.Dataset) -> xr.Dataset:
    """The Dataset with the CF attributes and cell bounds of this module's docstring."""
    ds.attrs["Conventions"] = CONVENTIONS
    ds.attrs.setdefault("title", f"davinci-fluids run ({ds.attrs.get('method', '?')})")
    ds.attrs["source"] = f"davinci-fluids {ds.attrs.get('version', '')}".strip()
    ds.attrs["references"] = REFERENCES
    for name, axis in AXES.items():
        if name in ds.coords:
            ds[name].attrs["axis"] = axis
    if "time" in ds.coords:
        ds["time"].attrs["standard_name"] = "time"
    for name in ("x", "y", "r"):
        if name not in ds.coords or ds[name].ndim != 1 or ds[name].dims != (name,):
            continue
        bounds = _bounds(ds, name)
        if bounds is None:
            continue
        ds[f"{name}_bounds"] = xr.DataArray(
            bounds, dims=(name, "nv"),
            attrs={"units": ds[name].attrs.get("units", "m"),
                   "long_name": f"cell bounds of {name}"},
        )  # fmt: skip
        ds[name].attrs["bounds"] = f"{name}_bounds"
    for face in ("x_face", "y_face"):
        if face in ds.coords:
            ds[face].attrs.setdefault("long_name", f"cell face position along {face[0]}")
            ds[face].attrs.setdefault("units", "m")
    if "mask" in ds:
        ds["mask"].attrs.setdefault("units", "1")
        ds["mask"].attrs.update(flag_values=np.array([0, 1], dtype=np.int8),
                                flag_meanings="outside inside")  # fmt: skip
    if "plug_id" in ds:
        ds["plug_id"].attrs.update(flag_values=np.array([-1], dtype=ds["plug_id"].dtype),
                                   flag_meanings="not_in_a_plug")  # fmt: skip
    try:  # the effective config (the objects' own description for a run made in Python)
        parameters = tomllib.loads(str(ds.attrs.get("config", "")))
    except tomllib.TOMLDecodeError:
        parameters = {}
    parameters.pop("output", None)  # where the files went: not a parameter of the flow
    for key, value in _flat_parameters(parameters).items():
        ds.attrs.setdefault(key, value)
    return ds


__all__ = ["CONVENTIONS", "apply_cf_conventions"]
