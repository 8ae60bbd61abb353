"""One way in: config (or objects) → simulation → run → Dataset, shared with the CLI."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from davinci_fluids._version import __version__
from davinci_fluids.analysis.growth import fit_growth, fit_growth_2d
from davinci_fluids.errors import ConfigError
from davinci_fluids.geometry.channel import Channel, Wall
from davinci_fluids.geometry.duct import Duct, load_mask
from davinci_fluids.io.config import Config, config_to_toml, parse_config
from davinci_fluids.model.material import DaVinciMaterial, Forcing
from davinci_fluids.model.profiles import as_profile
from davinci_fluids.simulation.front_tracking import FrontTrackingSimulation
from davinci_fluids.simulation.simulation import Simulation
from davinci_fluids.solvers.channel_grid import ChannelGridSolver
from davinci_fluids.solvers.duct import DuctSolver

DEFAULT_CHANNEL_X = (-1.0, 1.0)
DEFAULT_CHANNEL_CELLS = 400
DEFAULT_DUCT_CELLS = (64, 64)
DEFAULT_TOLERANCE = 1e-8
DEFAULT_MAX_ITER = 200_000


def _wall(cfg, side: str) -> Wall:
    return Wall(type=cfg.type, friction=cfg.friction, velocity=cfg.velocity, side=side)


def build_duct(config: Config) -> Duct:
    """The cross-section of a ``kind = "duct"`` config."""
    g = config.geometry
    wall_cfg, _ = config.walls.resolved()
    wall = Wall(type=wall_cfg.type, friction=wall_cfg.friction, velocity=wall_cfg.velocity,
                side="duct")  # fmt: skip
    cells = tuple(g.cells) if g.cells is not None else DEFAULT_DUCT_CELLS
    shape = g.shape or "rectangle"
    center = tuple(g.center) if g.center is not None else (0.0, 0.0)
    if shape == "rectangle":
        return Duct.rectangle(g.x or (0.0, 1.0), g.y or (0.0, 1.0), cells, wall=wall,
                              periodic=tuple(g.periodic or (False, False)))  # fmt: skip
    if shape == "disk":
        return Duct.disk(g.radius, cells, center=center, wall=wall)
    if shape == "annulus":
        return Duct.annulus(g.radius, g.inner_radius, cells, center=center, wall=wall)
    mask = load_mask(g.mask)
    if g.cells is not None and cells != (mask.shape[1], mask.shape[0]):
        raise ConfigError(
            "geometry.cells",
            f"the mask {g.mask} has [nx, ny] = [{mask.shape[1]}, {mask.shape[0]}] cells, "
            f"got {list(cells)} (leave cells out for a mask)",
        )
    return Duct.from_mask(mask, g.x or (0.0, 1.0), g.y or (0.0, 1.0), wall=wall)


def build_model(config: Config) -> tuple[DaVinciMaterial, Forcing, Channel | Duct]:
    """The model and domain objects a config describes (validated on construction)."""
    m = config.material
    kind = config.geometry.kind
    coords = {"channel": ("x",), "duct": ("x", "y"), "pipe": ("r",)}[kind]
    material = DaVinciMaterial(
        density=m.density, normal_stress=m.normal_stress, friction=m.friction,
        coordinates=coords,
    )  # fmt: skip
    forcing = Forcing(
        gravity=config.forcing.gravity, body_force=config.forcing.body_force, coordinates=coords
    )
    if config.geometry.kind == "duct":
        duct = build_duct(config)
        inside = duct.mask
        X, Y = np.meshgrid(duct.x_centers, duct.y_centers)
        X, Y = X[inside], Y[inside]
        # evaluate every profile once on the grid, so bad expressions fail before any run
        material.density_at(X, Y)
        material.normal_stress_at(X, Y)
        forcing.body_force_at(X, 0.0, Y)
        forcing.body_force_at(X, config.run.t_end, Y)
        duct.wall.velocity_at(0.0)
        duct.wall.velocity_at(config.run.t_end)
        return material, forcing, duct
    left, right = config.walls.resolved()
    cells = config.geometry.cells if config.geometry.cells is not None else DEFAULT_CHANNEL_CELLS
    if kind == "pipe":
        # the radial reduction: r ∈ [0, R]; r = 0 is the axis (its face has no circumference,
        # so no friction acts there), the pipe wall is the right end
        channel = Channel(0.0, config.geometry.radius, cells, Wall(side="left"),
                          _wall(right, "right"))  # fmt: skip
    else:
        a, b = config.geometry.x or DEFAULT_CHANNEL_X
        channel = Channel(a, b, cells, _wall(left, "left"), _wall(right, "right"))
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
    v0 = config.initial.resolved(config.geometry.kind)
    if run.method == "fronts":
        return FrontTrackingSimulation(
            material, forcing, channel, v0, t_end=run.t_end,
            snapshots=run.snapshots, provenance=provenance,
        )  # fmt: skip
    if isinstance(channel, Duct):
        solver = DuctSolver(
            material, forcing, channel,
            tolerance=run.tolerance if run.tolerance is not None else DEFAULT_TOLERANCE,
            max_iter=run.max_iter if run.max_iter is not None else DEFAULT_MAX_ITER,
        )  # fmt: skip
    else:
        geometry = "axisymmetric" if config.geometry.kind == "pipe" else "planar"
        solver = ChannelGridSolver(material, forcing, channel, geometry=geometry)
    return Simulation(
        solver, v0, t_end=run.t_end, dt=run.dt, snapshots=run.snapshots,
        checkpoint_dir=checkpoint_dir, checkpoint_every=run.checkpoint_every, progress=progress,
        provenance=provenance,
    )  # fmt: skip


def _summarize_duct(ds: xr.Dataset, config: Config) -> list[dict[str, Any]]:
    from davinci_fluids.simulation.results_duct import plug_records

    material, _, duct = build_model(config)
    v0 = as_profile(config.initial.resolved("duct"), ("x", "y"), "initial.velocity")
    events = [tuple(e) for e in json.loads(ds.attrs.get("events", "[]"))]
    extent = max(duct.x[1] - duct.x[0], duct.y[1] - duct.y[0])
    return fit_growth_2d(
        plug_records(ds), events,
        initial=lambda x, y: v0(x=x, y=y), traction=material.traction_at,
        density=material.density_at, cell_size=duct.dx, extent=extent,
    )  # fmt: skip


def summarize(ds: xr.Dataset, config: Config) -> dict[str, Any]:
    """summary.json: growth-law fits per plug, with the analytic values where they exist."""
    if config.geometry.kind == "duct":
        events = [tuple(e) for e in json.loads(ds.attrs.get("events", "[]"))]
        gaps = ds.step_gap.values
        return {
            "method": "duct",
            "status": ds.attrs.get("status"),
            "t_end": float(ds.time.values[-1]),
            "snapshots": int(ds.sizes["time"]),
            "steps": int(gaps.size),
            "max_step_gap": float(gaps.max()) if gaps.size else None,
            "tolerance": float(ds.attrs["tolerance"]),
            "mean_iterations": float(ds.step_iterations.values.mean()) if gaps.size else None,
            "plugs": _summarize_duct(ds, config),
            "events": [list(e[:2]) + [list(e[2])] for e in events],
            "version": __version__,
        }
    material, _, channel = build_model(config)
    rows = [
        {
            c: ds[f"plug_{c}"].values[i].item()
            for c in ("time", "plug_id", "left", "right", "width", "cells", "at_wall")
        }
        for i in range(ds.sizes.get("plug_record", 0))
    ]
    events = [tuple(e) for e in json.loads(ds.attrs.get("events", "[]"))]
    pipe = config.geometry.kind == "pipe"
    names = ("r", "x") if pipe else ("x",)
    v0 = as_profile(config.initial.resolved(config.geometry.kind), names, "initial.velocity")
    fits = fit_growth(
        rows, events,
        initial=lambda x: v0(x=x, r=x), traction=material.traction_at,
        density=material.density_at, domain=(channel.a, channel.b), dx=channel.dx,
        periodic=channel.periodic,
        free_ends=(not channel.left.has_friction, not channel.right.has_friction), axis=pipe,
    )  # fmt: skip
    return {
        "method": ds.attrs.get("method"),
        "geometry": config.geometry.kind,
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
