"""One way in: config (or objects) → simulation → run → Dataset, shared with the CLI."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import xarray as xr

from davinci_fluids._version import __version__
from davinci_fluids.analysis.growth import fit_growth
from davinci_fluids.errors import ConfigError
from davinci_fluids.geometry.channel import Channel, Wall
from davinci_fluids.io.config import Config, config_to_toml, parse_config
from davinci_fluids.model.material import DaVinciMaterial, Forcing
from davinci_fluids.model.profiles import as_profile
from davinci_fluids.simulation.front_tracking import FrontTrackingSimulation
from davinci_fluids.simulation.simulation import Simulation
from davinci_fluids.solvers.channel_grid import ChannelGridSolver


def _wall(cfg, side: str) -> Wall:
    return Wall(type=cfg.type, friction=cfg.friction, velocity=cfg.velocity, side=side)


def build_model(config: Config) -> tuple[DaVinciMaterial, Forcing, Channel]:
    """The model and domain objects a config describes (validated on construction)."""
    m = config.material
    material = DaVinciMaterial(
        density=m.density, normal_stress=m.normal_stress, friction=m.friction
    )
    forcing = Forcing(gravity=config.forcing.gravity, body_force=config.forcing.body_force)
    left, right = config.walls.resolved()
    a, b = config.geometry.x
    channel = Channel(a, b, config.geometry.cells, _wall(left, "left"), _wall(right, "right"))
    # evaluate every profile once on the grid, so bad expressions fail before any run
    material.density_at(channel.faces)
    material.normal_stress_at(channel.faces)
    forcing.body_force_at(channel.centers, 0.0)
    forcing.body_force_at(channel.centers, config.run.t_end)
    for wall in (channel.left, channel.right):
        wall.velocity_at(0.0)
        wall.velocity_at(config.run.t_end)
    return material, forcing, channel


def build_simulation(
    config: Config | dict[str, Any],
    *,
    checkpoint_dir: str | Path | None = None,
    progress: bool | None = None,
) -> Simulation | FrontTrackingSimulation:
    """A ready-to-run simulation from a config (a :class:`Config` or a dict as in TOML)."""  # fmt: skip
    if not isinstance(config, Config):
        config = parse_config(config)
    material, forcing, channel = build_model(config)
    provenance = {
        "config": config_to_toml(config),
        "davinci_fluids_version": __version__,
    }
    run = config.run
    if run.method == "fronts":
        return FrontTrackingSimulation(
            material, forcing, channel, config.initial.velocity, t_end=run.t_end,
            snapshots=run.snapshots, provenance=provenance,
        )  # fmt: skip
    solver = ChannelGridSolver(material, forcing, channel)
    return Simulation(
        solver, config.initial.velocity, t_end=run.t_end, dt=run.dt, snapshots=run.snapshots,
        checkpoint_dir=checkpoint_dir, checkpoint_every=run.checkpoint_every, progress=progress,
        provenance=provenance,
    )  # fmt: skip


def summarize(ds: xr.Dataset, config: Config) -> dict[str, Any]:
    """summary.json: growth-law fits per plug, with the analytic values where they exist."""
    material, _, channel = build_model(config)
    rows = [
        {
            c: ds[f"plug_{c}"].values[i].item()
            for c in ("time", "plug_id", "left", "right", "width", "cells", "at_wall")
        }
        for i in range(ds.sizes.get("plug_record", 0))
    ]
    import json

    events = [tuple(e) for e in json.loads(ds.attrs.get("events", "[]"))]
    v0 = as_profile(config.initial.velocity, ("x",), "initial.velocity")
    fits = fit_growth(
        rows, events,
        initial=lambda x: v0(x=x), traction=material.traction_at, density=material.density_at,
        domain=(channel.a, channel.b), dx=channel.dx, periodic=channel.periodic,
        free_ends=(not channel.left.has_friction, not channel.right.has_friction),
    )  # fmt: skip
    return {
        "method": ds.attrs.get("method"),
        "status": ds.attrs.get("status"),
        "t_end": float(ds.time.values[-1]),
        "snapshots": int(ds.sizes["time"]),
        "plugs": fits,
        "events": [list(e[:2]) + [list(e[2])] for e in events],
        "version": __version__,
    }


def run(config: Config | dict[str, Any], out_dir: str | Path | None = None) -> xr.Dataset:
    """Run a config; with ``out_dir``, also write result.nc, plugs.csv, summary.json, figures."""
    if not isinstance(config, Config):
        config = parse_config(config)
    sim = build_simulation(config, checkpoint_dir=out_dir)
    ds = sim.run()
    if out_dir is not None:
        from davinci_fluids.io.output import write_outputs

        write_outputs(ds, out_dir, summarize(ds, config), figures=config.output.figures)
    return ds


__all__ = ["ConfigError", "build_model", "build_simulation", "run", "summarize"]
