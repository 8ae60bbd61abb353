"""The built-in kinds: the channel, the round pipe (exact radial reduction) and the duct
cross-section, registered through :func:`davinci_fluids.io.registry.register_kind` exactly as
an extension registers its own.

Each builder evaluates every profile once on the grid, so that a bad expression fails before
any run (exit code 2 with the key named), and builds the stepper with the solver's own
defaults where the config leaves a setting out (the schema's defaults are the only other
ones).
"""

from __future__ import annotations

import dataclasses
import json
from typing import TYPE_CHECKING, Any

import numpy as np

from davinci_fluids._version import __version__
from davinci_fluids.domains import Channel, Duct, Wall
from davinci_fluids.domains.duct import load_mask, resample_mask
from davinci_fluids.errors import ConfigError
from davinci_fluids.io.config import (
    DEFAULT_DUCT_CELLS,
    ChannelGeometry,
    Config,
    DuctGeometry,
    PipeGeometry,
    check_duct,
    check_exact,
    check_pipe,
    inline_parameters,
)
from davinci_fluids.io.registry import Built, Kind, kind_of, register_kind
from davinci_fluids.model.material import DaVinciMaterial, Forcing, lithostatic_stress
from davinci_fluids.model.profiles import as_profile
from davinci_fluids.solvers.channel_grid import ChannelGridSolver
from davinci_fluids.solvers.duct import DuctSolver

if TYPE_CHECKING:
    from davinci_fluids.analysis.growth import End


def _wall(cfg, side: str) -> Wall:
    return Wall(type=cfg.type, friction=cfg.friction, velocity=cfg.velocity, side=side)


def _model(config: Config, coords: tuple[str, ...]) -> tuple[DaVinciMaterial, Forcing]:
    m = config.material
    normal_stress = m.normal_stress
    if m.lithostatic is not None:  # the weight above plus a surcharge (a channel's layer)
        load = m.lithostatic
        a, b = config.geometry.x
        normal_stress = lithostatic_stress(
            as_profile(m.density, coords, "material.density"), surface=b if load.surface ==
            "right" else a, gravity=load.gravity, surcharge=load.surcharge,
        )  # fmt: skip
    material = DaVinciMaterial(
        density=m.density, normal_stress=normal_stress, friction=m.friction,
        coordinates=coords,
    )  # fmt: skip
    forcing = Forcing(
        gravity=config.forcing.gravity, body_force=config.forcing.body_force, coordinates=coords
    )
    return material, forcing


def _check_walls(config: Config, walls: tuple[Wall, ...]) -> None:
    for wall in walls:
        wall.velocity_at(0.0)
        wall.velocity_at(config.run.t_end)


# --- the channel and the pipe -------------------------------------------------------------
def _channel_profiles(config: Config, material, forcing, channel: Channel) -> None:
    material.density_at(channel.faces)
    material.normal_stress_at(channel.faces)
    forcing.body_force_at(channel.centers, 0.0)
    forcing.body_force_at(channel.centers, config.run.t_end)
    _check_walls(config, (channel.left, channel.right))


def build_channel(config: Config) -> Built:
    """A channel: x ∈ [a, b], two walls, the exact taut-string stepper."""
    g = config.geometry
    material, forcing = _model(config, ("x",))
    left, right = config.walls.resolved()
    channel = Channel(g.x[0], g.x[1], g.cells, _wall(left, "left"), _wall(right, "right"))
    _channel_profiles(config, material, forcing, channel)
    stepper = (
        ChannelGridSolver(material, forcing, channel) if config.run.method == "grid" else None
    )
    return Built(stepper, channel, {"material": material, "forcing": forcing},
                 f"channel, {channel.cells} cells")  # fmt: skip


def build_pipe(config: Config) -> Built:
    """A round pipe by its radial reduction: r ∈ [0, R]; r = 0 is the axis (its face has no
    circumference, so no friction acts there), the pipe wall is the right end."""
    g = config.geometry
    material, forcing = _model(config, ("r",))
    _, right = config.walls.resolved()
    try:
        channel = Channel(0.0, g.radius, g.cells, Wall(side="left"), _wall(right, "right"))
    except ConfigError as exc:  # the radial interval is the pipe's radius: name its key
        if exc.key != "geometry.x":
            raise
        raise ConfigError("geometry.radius", exc.message.replace("[0.0, ", "[0, ")) from None
    _channel_profiles(config, material, forcing, channel)
    stepper = ChannelGridSolver(material, forcing, channel, metric="radial")
    return Built(stepper, channel, {"material": material, "forcing": forcing},
                 f"pipe of radius {channel.b:g}, {channel.cells} radial cells")  # fmt: skip


def _fronts(config: Config, built: Built, provenance: dict[str, Any], **_: Any):
    from davinci_fluids.simulation.front_tracking import FrontTrackingSimulation

    run = config.run
    return FrontTrackingSimulation(
        built.model["material"], built.model["forcing"], built.domain,
        config.initial.resolved(config.geometry.kind), t_end=run.t_end,
        snapshots=run.snapshots, provenance=provenance,
    )  # fmt: skip


def _summary_events(ds) -> list:
    return [tuple(e) for e in json.loads(ds.attrs.get("events", "[]"))]


def growth_ends(channel, material, t_end: float) -> tuple[End, End]:
    """The two ends of a channel or pipe as the growth fits see them (type, γ_w σ, the wall
    velocity at t = 0 and whether it is steady)."""
    # the analysis (SciPy) is loaded by the summaries only, so that `davinci validate` and the
    # build of a run do not pay for it
    from davinci_fluids.analysis.growth import End

    def end(wall, x: float) -> End:
        if channel.periodic:
            return End("periodic")
        if not wall.has_friction:
            return End("free")
        v0, v1 = wall.velocity_at(0.0), wall.velocity_at(t_end)
        capacity = wall.friction * float(material.normal_stress_at(np.array([x]))[0])
        return End("frictional", capacity, v0, steady=v0 == v1 == wall.velocity_at(0.5 * t_end))

    return end(channel.left, channel.a), end(channel.right, channel.b)


def summarize_channel(ds, config: Config) -> dict[str, Any]:
    """summary.json of a channel or pipe run: growth fits with the analytic laws."""
    from davinci_fluids.analysis.growth import fit_growth
    from davinci_fluids.analysis.plug_table import plug_rows

    built = kind_of(config).build(config)
    material, channel = built.model["material"], built.domain
    rows = plug_rows(ds, ("time", "plug_id", "left", "right", "width", "cells", "at_wall"))
    events = _summary_events(ds)
    pipe = config.geometry.kind == "pipe"
    names = ("r", "x") if pipe else ("x",)
    v0 = as_profile(config.initial.resolved(config.geometry.kind), names, "initial.velocity")
    # a pipe's profile is a function of the distance r ≥ 0 from the axis, even across it: a
    # fit's finite-difference stencil at the axis reads v₀(|r|), never v₀ at r < 0
    radial = (lambda x: np.abs(x)) if pipe else (lambda x: x)
    fits = fit_growth(
        rows, events,
        initial=lambda x: v0(x=radial(x), r=radial(x)),
        traction=lambda x: material.traction_at(radial(x)),
        density=lambda x: material.density_at(radial(x)), domain=(channel.a, channel.b), dx=channel.dx,
        ends=growth_ends(channel, material, config.run.t_end),
        gravity=built.model["forcing"].gravity, axis=pipe,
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


# --- the duct -------------------------------------------------------------------------------
def build_duct_domain(config: Config) -> Duct:
    """The cross-section of a ``kind = "duct"`` config."""
    g = config.geometry
    wall_cfg, _ = config.walls.resolved()
    wall = Wall(type=wall_cfg.type, friction=wall_cfg.friction, velocity=wall_cfg.velocity,
                side="duct")  # fmt: skip
    cells = tuple(g.cells) if g.cells is not None else DEFAULT_DUCT_CELLS
    center = tuple(g.center) if g.center is not None else (0.0, 0.0)
    if g.shape == "rectangle":
        return Duct.rectangle(g.x or (0.0, 1.0), g.y or (0.0, 1.0), cells, wall=wall,
                              periodic=tuple(g.periodic or (False, False)))  # fmt: skip
    if g.shape == "disk":
        return Duct.disk(g.radius, cells, center=center, wall=wall)
    if g.shape == "annulus":
        return Duct.annulus(g.radius, g.inner_radius, cells, center=center, wall=wall)
    mask = load_mask(g.mask)
    duct = Duct.from_mask(g.mask, g.x or (0.0, 1.0), g.y or (0.0, 1.0), wall=wall)
    if g.cells is not None and cells != (mask.shape[1], mask.shape[0]):
        # the image resampled to the grid asked for (the area rule of resample_mask)
        duct = dataclasses.replace(duct, mask=resample_mask(mask, cells))
    return duct


def build_duct(config: Config) -> Built:
    """A duct cross-section with the certified 2D stepper."""
    material, forcing = _model(config, ("x", "y"))
    duct = build_duct_domain(config)
    inside = duct.mask
    coords = duct.grid.coordinates()
    X, Y = coords["x"][inside], coords["y"][inside]
    material.density_at(X, Y)
    material.normal_stress_at(X, Y)
    forcing.body_force_at(X, 0.0, Y)
    forcing.body_force_at(X, config.run.t_end, Y)
    _check_walls(config, (duct.wall,))
    run = config.run
    options = {k: v for k, v in (("tolerance", run.tolerance), ("max_iter", run.max_iter))
               if v is not None}  # fmt: skip
    stepper = DuctSolver(material, forcing, duct, **options)
    nx, ny = duct.cells
    return Built(stepper, duct, {"material": material, "forcing": forcing},
                 f"duct {duct.shape}, {nx}x{ny} grid, {int(duct.mask.sum())} cells inside")  # fmt: skip


def summarize_duct(ds, config: Config) -> dict[str, Any]:
    """summary.json of a duct run: certificates and 2D growth fits."""
    from davinci_fluids.analysis.growth import fit_growth_2d
    from davinci_fluids.analysis.section_records import plug_records

    built = build_duct(config)
    material, duct = built.model["material"], built.domain
    events = _summary_events(ds)
    gaps = ds.step_gap.values
    v0 = as_profile(config.initial.resolved("duct"), ("x", "y"), "initial.velocity")
    extent = max(duct.x[1] - duct.x[0], duct.y[1] - duct.y[0])
    coords = duct.grid.coordinates()
    fits = fit_growth_2d(
        plug_records(ds), events,
        initial=lambda x, y: v0(x=x, y=y), traction=material.traction_at,
        density=material.density_at, mask=duct.mask, X=coords["x"], Y=coords["y"],
        cell_size=duct.dx, extent=extent,
    )  # fmt: skip
    return {
        "method": "duct",
        "status": ds.attrs.get("status"),
        "t_end": float(ds.time.values[-1]),
        "snapshots": int(ds.sizes["time"]),
        "steps": int(gaps.size),
        "max_step_gap": float(gaps.max()) if gaps.size else None,
        "tolerance": float(ds.attrs["tolerance"]),
        "mean_iterations": float(ds.step_iterations.values.mean()) if gaps.size else None,
        "plugs": fits,
        "events": [list(e[:2]) + [list(e[2])] for e in events],
        "version": __version__,
    }


register_kind(Kind("channel", ChannelGeometry, build_channel, "1 - x**2", check_exact,
                   summarize_channel, driver=_fronts), replace=True)  # fmt: skip
register_kind(Kind("pipe", PipeGeometry, build_pipe, "1 - r**2", check_pipe,
                   summarize_channel), replace=True)  # fmt: skip
register_kind(Kind("duct", DuctGeometry, build_duct, "1 - x**2 - y**2", check_duct,
                   summarize_duct), replace=True)  # fmt: skip

# the plane registers itself beside the built-ins (its own schema and builder)
import davinci_fluids.io.plane_kind  # noqa: E402, F401


def summarize(ds, config: Config) -> dict[str, Any]:
    """summary.json of a run of any registered kind: growth-law fits per plug, with the
    analytic values where they exist (``[parameters]`` substituted first), and the run's
    arrest (:func:`davinci_fluids.analysis.arrest.arrest_summary`: its final state, and since
    when it was rigid and at rest)."""
    from davinci_fluids.analysis.arrest import arrest_summary

    config = inline_parameters(config)
    kind = kind_of(config)
    if kind.summarize is None:
        summary = {"method": ds.attrs.get("method"), "status": ds.attrs.get("status"),
                   "t_end": float(ds.time.values[-1]), "plugs": [], "version": __version__}  # fmt: skip
    else:
        summary = kind.summarize(ds, config)
    if "plug_id" in ds:  # every built-in kind: when the domain went rigid, and came to rest
        gravity = float(np.linalg.norm(np.atleast_1d(np.asarray(config.forcing.gravity, float))))
        summary["arrest"] = arrest_summary(ds, acceleration=gravity)
    return summary


__all__ = ["build_channel", "build_duct", "build_duct_domain", "build_pipe"]
