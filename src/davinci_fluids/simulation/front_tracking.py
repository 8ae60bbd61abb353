"""Runs of the front-tracking solver, producing the same Dataset as the grid solver."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from davinci_fluids._lazy import lazy_module
from davinci_fluids._version import __version__
from davinci_fluids.analysis.budgets import BUDGET_VARIABLES
from davinci_fluids.analysis.channel_records import add_psi_speeds, channel_plug_variables
from davinci_fluids.domains.channel import Channel
from davinci_fluids.model.material import DaVinciMaterial, Forcing
from davinci_fluids.model.profiles import Profile, ProfileSpec, as_profile
from davinci_fluids.simulation.cf import apply_cf_conventions
from davinci_fluids.simulation.schedules import snapshot_times
from davinci_fluids.simulation.trackers import events_attribute

xr = lazy_module("xarray")  # loaded on first use: a validation does not need it


class FrontTrackingSimulation:
    """The paper's method made general: plugs as rigid bodies with moving boundaries.

    Parameters mirror :class:`davinci_fluids.simulation.Simulation`; there is no time step,
    since plug motion is integrated by an adaptive ODE solver with located events
    (:func:`davinci_fluids.solvers.fronts.solve_fronts`).
    """

    name = "fronts"

    def __init__(
        self,
        material: DaVinciMaterial,
        forcing: Forcing,
        channel: Channel,
        initial_velocity: ProfileSpec | Profile,
        *,
        t_end: float,
        snapshots: int | Sequence[float] = 11,
        event_tolerance: float = 1e-10,
        provenance: dict[str, Any] | None = None,
    ) -> None:
        from davinci_fluids.solvers.fronts import check_supported

        forcing.along_flow()  # g along z, a number (else ConfigError)
        self.material = material
        self.forcing = forcing
        self.channel = channel
        self.initial = as_profile(initial_velocity, ("x",), "initial.velocity")
        self.times = snapshot_times(t_end, snapshots)
        self.t_end = float(t_end)
        self.event_tolerance = event_tolerance
        self.provenance = dict(provenance or {})
        check_supported(material, forcing, channel)
        v0 = self.initial(x=channel.centers)
        if not np.all(np.isfinite(v0)):
            from davinci_fluids.errors import ConfigError

            raise ConfigError("initial.velocity", "must be finite at every cell centre")

    def run(self) -> xr.Dataset:
        """Solve and return the Dataset (coordinates time, x; plug table from the fronts)."""
        from davinci_fluids.solvers.fronts import solve_fronts

        sol = solve_fronts(
            self.material, self.forcing, self.channel, self.initial, self.times,
            event_tolerance=self.event_tolerance,
        )  # fmt: skip
        ch = self.channel
        mass = self.material.density_at(ch.centers) * ch.widths
        velocity = np.asarray(sol.velocity)
        rows = []
        for rec in sol.plugs:
            row = {k: float(v) for k, v in rec.items()}
            row["plug_id"] = int(rec["plug_id"])
            cells = np.count_nonzero(
                sol.plug_id[np.argmin(np.abs(sol.times - rec["time"]))] == rec["plug_id"]
            )
            row["cells"] = int(cells)
            tol = 1e-9 * ch.length
            row["at_wall"] = int(
                not ch.periodic and (rec["left"] <= ch.a + tol or rec["right"] >= ch.b - tol)
            )
            rows.append(row)
        if not ch.periodic:
            add_psi_speeds(sol.times, velocity, np.asarray(sol.plug_id), rows, ch.dx)
        for row in rows:
            row.setdefault("psi_speed_left", np.nan)
            row.setdefault("psi_speed_right", np.nan)
        budgets = {
            "momentum": velocity @ mass,
            "kinetic_energy": 0.5 * (velocity**2) @ mass,
            "impulse_forcing": np.sum(mass) * self.forcing.gravity * sol.times,
        }
        events = [
            (float(e["time"]), str(e["kind"]), tuple(int(i) for i in e["plug_ids"]))
            for e in sol.events
        ]
        attrs = {
            "method": "fronts",
            "status": "complete",
            "t_end": self.t_end,
            "cells": ch.cells,
            "solver": "front tracking: rigid plugs (Accel), boundaries matching the outer profile "
            "(PlugVelocity)/(PsiNormal), adaptive ODE integration with located events",
            "event_tolerance": self.event_tolerance,
            **self.provenance,
        }
        times = np.asarray(sol.times, dtype=float)
        coords = {
            "time": ("time", times, {"units": "s", "long_name": "time"}),
            "x": ("x", ch.centers, {"units": "m", "long_name": ch.grid.axis_long_name(0)}),
        }
        data = {
            "velocity": (
                ("time", "x"),
                velocity,
                {"units": "m s-1", "long_name": "velocity along z"},
            ),
        }
        data.update(
            channel_plug_variables(
                times=times, x=ch.centers, dx=ch.dx, velocity=velocity,
                plug_map=np.asarray(sol.plug_id, dtype=np.int32), rows=rows, periodic=ch.periodic,
            )
        )  # fmt: skip
        for name, values in budgets.items():
            long_name, units = BUDGET_VARIABLES[name]
            data[name] = ("time", values, {"units": units, "long_name": long_name})
        ds = xr.Dataset(data, coords=coords)
        ds.attrs.update(attrs)
        ds.attrs["events"] = events_attribute(events)
        ds.attrs["package"] = "davinci-fluids"
        ds.attrs["version"] = __version__
        return apply_cf_conventions(ds)
