"""Runs of the front-tracking solver, producing the same Dataset as the grid solver."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import xarray as xr

from davinci_fluids.geometry.channel import Channel
from davinci_fluids.model.material import DaVinciMaterial, Forcing
from davinci_fluids.model.profiles import Profile, ProfileSpec, as_profile
from davinci_fluids.simulation.results import add_psi_speeds, assemble
from davinci_fluids.simulation.simulation import snapshot_times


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
        return assemble(
            times=np.asarray(sol.times, dtype=float), x=ch.centers, dx=ch.dx, velocity=velocity,
            plug_map=np.asarray(sol.plug_id, dtype=np.int32), rows=rows, events=events,
            periodic=ch.periodic, budgets=budgets, friction_stress=None, attrs=attrs,
        )  # fmt: skip
