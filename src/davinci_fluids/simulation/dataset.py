"""The one Dataset assembler: a run's snapshots, its trackers' contributions and its
provenance, for every stepper and dimension.

The Dataset is the one product of a run, for the Python API and the CLI alike:

- coordinates ``time`` [s] and one per grid axis (cell centres [m]), in the grid's order;
- every field the stepper declares (:class:`~davinci_fluids.fields.FieldSpec`) on
  (time, *axes), NaN outside a masked domain; ``mask`` where the grid has one;
- what each tracker adds (budgets, certificates, plug diagnostics);
- attributes: ``method``, ``status``, ``dt``, ``t_end``, ``steps_done``, the stepper's
  settings, the provenance (``config``, ``parameters``, ``davinci_fluids_version``), the
  trackers' attributes (``events``, ``plug_tolerance``), ``package`` and ``version``.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

import numpy as np

from davinci_fluids._lazy import lazy_module
from davinci_fluids._toml import dumps as toml_dumps
from davinci_fluids._version import __version__
from davinci_fluids.fields import field_arrays
from davinci_fluids.simulation.cf import apply_cf_conventions

xr = lazy_module("xarray")  # loaded on first use: a validation does not need it

if TYPE_CHECKING:  # pragma: no cover
    from davinci_fluids.simulation.checkpoint import LoopState
    from davinci_fluids.simulation.simulation import Simulation


def provenance_attributes(sim: Simulation) -> dict[str, Any]:
    """``config``, ``parameters`` and the version: the same keys from Python and from a
    config file.  Without a given config, the config is the objects' own description."""
    parameters = sim.parameters()
    attrs = {
        "parameters": json.dumps(parameters, default=str),
        "davinci_fluids_version": __version__,
    }
    attrs.update(sim.provenance)
    attrs.setdefault("config", toml_dumps(parameters))
    return attrs


def assemble_dataset(sim: Simulation, state: LoopState) -> xr.Dataset:
    """The Dataset of a run from its loop state (see module docstring)."""
    solver = sim.solver
    grid = solver.grid
    axes = tuple(getattr(solver, "output_axes", grid.axes))
    snaps = state.records["snapshots"]
    times = np.array(snaps.time)
    coords: dict[str, Any] = {"time": ("time", times, {"units": "s", "long_name": "time"})}
    for a, name in enumerate(axes):
        coords[name] = (name, grid.centers(a), {"units": "m", "long_name": grid.axis_long_name(a)})
    data: dict[str, Any] = {}
    if grid.mask is not None:
        long_name = "1 inside the cross-section" if grid.ndim == 2 else "1 inside the domain"
        data["mask"] = (axes, grid.mask.astype(np.int8), {"long_name": long_name})
    outside = None if grid.mask is None else ~grid.mask
    stacked = [field_arrays(v, solver.fields) for v in snaps.velocity]
    for spec in solver.fields:
        values = np.array([f[spec.name] for f in stacked])
        dims: tuple[str, ...] = ("time", *axes)
        if spec.components:
            dims = ("time", f"{spec.name}_component", *axes)
            coords[f"{spec.name}_component"] = (f"{spec.name}_component", list(spec.components))
        if outside is not None:
            values = np.where(outside, np.nan, values)
        data[spec.name] = (dims, values, {"units": spec.units, "long_name": spec.long_name})
    ds = xr.Dataset(data, coords=coords)
    attrs: dict[str, Any] = {
        "method": solver.name,
        "status": state.status,
        "dt": sim.dt,
        "t_end": sim.t_end,
        "steps_done": state.steps_done,
        **solver.settings(),
    }
    for tracker in sim.trackers:
        contribution = tracker.finalize(sim, state)
        if contribution.coords:
            ds = ds.assign_coords(contribution.coords)
        for name, value in contribution.variables.items():
            ds[name] = value
        attrs.update(contribution.attrs)
    attrs.update(provenance_attributes(sim))
    attrs.setdefault("events", "[]")
    attrs["package"] = "davinci-fluids"
    attrs["version"] = __version__
    ds.attrs.update(attrs)
    return apply_cf_conventions(ds)


__all__ = ["assemble_dataset", "provenance_attributes"]
