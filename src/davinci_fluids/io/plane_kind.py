"""The ``[geometry] kind = "plane"`` kind: the compressible 2D da Vinci fluid on a rectangle.

Registered through :func:`davinci_fluids.io.registry.register_kind` with its own whole-config
schema (:class:`~davinci_fluids.io.plane_config.PlaneConfig`).  :func:`build_plane` makes the
equation of state, the material, the forcing, the four walls, the grid and the stepper
(:class:`~davinci_fluids.solvers.plane.PlaneSolver`), and evaluates every profile once on the
grid, so that a bad input fails (exit code 2, the key named) before any run.
:func:`summarize_plane` writes summary.json from the run's Dataset.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from davinci_fluids._version import __version__
from davinci_fluids.errors import ConfigError
from davinci_fluids.io.plane_config import (
    PLANE_SIDES,
    PLANE_WALL_TYPES,
    PlaneConfig,
    PlaneGeometry,
)
from davinci_fluids.io.registry import Built, Kind, register_kind
from davinci_fluids.model.boundary import Wall
from davinci_fluids.model.plane import PlaneForcing, PlaneMaterial, PlaneWalls


def _walls(config: PlaneConfig) -> PlaneWalls:
    """The four walls (``free_slip`` is the model's ``"free"``), each velocity evaluated at
    t = 0 and t = t_end."""
    walls = PlaneWalls(
        {
            side: Wall(
                type=PLANE_WALL_TYPES[cfg.type],
                friction=cfg.friction,
                velocity=cfg.velocity,
                side=side,
            )  # fmt: skip
            for side, cfg in config.walls.resolved().items()
        }
    )
    for side in PLANE_SIDES:
        walls[side].velocity_at(0.0)
        walls[side].velocity_at(config.run.t_end)
    return walls


def _wall_error(config: PlaneConfig, exc: ConfigError) -> ConfigError:
    """A wall's error in the config's words: the model's type ``'free'`` is the config's
    ``'free_slip'``, and an error about one side is renamed to the ``[walls]`` key where the
    config gave one wall for all four sides (``walls.left.velocity`` → ``walls.velocity``)."""
    if not exc.key.startswith("walls."):
        return exc
    message = exc.message.replace("'free'", "'free_slip'")
    parts = exc.key.split(".")
    if not config.walls.per_side and len(parts) >= 3 and parts[1] in PLANE_SIDES:
        return ConfigError(".".join([parts[0], *parts[2:]]), message)
    return ConfigError(exc.key, message)


def build_plane(config: PlaneConfig) -> Built:
    """The model objects, grid and stepper of a plane config (validated on construction).

    Parameters
    ----------
    config
        A validated ``kind = "plane"`` config.

    Returns
    -------
    Built
        ``stepper`` (:class:`~davinci_fluids.solvers.plane.PlaneSolver`), ``domain`` (the
        cell grid) and ``model`` (``pressure``, ``material``, ``forcing``, ``walls``).

    Raises
    ------
    ConfigError
        For every input the model refuses: the initial density outside [0, max_density) on
        the grid, a pressure law that is not a valid equation of state, a profile that does
        not evaluate (or is not finite) on the grid at t = 0 and t = t_end, periodic walls on
        one side only.
    """
    # deferred: the equation of state and the stepper are the heaviest imports of the kind
    from davinci_fluids.model.pressure import make_equation_of_state
    from davinci_fluids.solvers.plane import PlaneSolver, plane_grid

    g, m, run = config.geometry, config.material, config.run
    p = m.pressure
    eos = make_equation_of_state(
        p.law, max_density=m.max_density, scale=p.scale, exponent=p.exponent,
        expression=p.expression, key="material.pressure",
    )  # fmt: skip
    material = PlaneMaterial(
        pressure=eos, density=m.density, friction=m.friction, closure=m.closure,
        background_stress=[list(row) for row in m.background_stress],
    )  # fmt: skip
    f = config.forcing
    forcing = PlaneForcing(
        gravity=tuple(f.gravity), body_force=None if f.body_force is None else list(f.body_force)
    )
    try:
        walls = _walls(config)
    except ConfigError as exc:
        raise _wall_error(config, exc) from None
    grid = plane_grid(tuple(g.x), tuple(g.y), tuple(g.cells), walls)
    X, Y = np.meshgrid(grid.centers(0), grid.centers(1), indexing="ij")
    material.density_at(X, Y)
    stepper = PlaneSolver(material, forcing, walls, grid, cfl=run.cfl,
                          tolerance=run.tolerance, max_iter=run.max_iter, order=run.order)  # fmt: skip
    # the body force where the stepper evaluates it (the x- and y-faces, the box's edges
    # included) and at the cell centres, at both ends of the run
    for points in ((X, Y), stepper.face_x, stepper.face_y):
        for t in (0.0, run.t_end):
            forcing.body_force_at(*points, t)
    stepper.initial_velocity(config.initial.resolved())  # the initial profiles on the faces
    nx, ny = grid.shape
    sides = "/".join(config.walls.resolved()[s].type for s in PLANE_SIDES)
    description = (
        f"plane {nx}x{ny} grid on [{g.x[0]:g}, {g.x[1]:g}] x [{g.y[0]:g}, {g.y[1]:g}], "
        f"walls left/right/bottom/top {sides}, {p.law} pressure law, {m.closure} closure"
    )
    model = {"pressure": eos, "material": material, "forcing": forcing, "walls": walls}
    return Built(stepper, grid, model, description)


def _number(value: Any) -> float | None:
    value = float(value)
    return value if np.isfinite(value) else None


def _plug_summaries(ds: Any) -> list[dict[str, Any]]:
    """One short entry per plug id: when it was seen, its largest area, whether it touched a
    wall."""
    from davinci_fluids.analysis.plug_table import plug_table

    table = plug_table(ds)
    ids, times = table["plug_id"], table["time"]
    if ids.size == 0:
        return []
    area = table.get("area", np.full(ids.shape, np.nan))
    cells = table.get("cells", np.zeros(ids.shape))
    wall = table.get("touches_wall", np.zeros(ids.shape))
    out = []
    for pid in np.unique(ids):
        sel = ids == pid
        out.append(
            {
                "plug_id": int(pid),
                "first_time": float(times[sel].min()),
                "last_time": float(times[sel].max()),
                "snapshots": int(sel.sum()),
                "max_area": _number(np.nanmax(area[sel])) if np.any(np.isfinite(area[sel])) else None,
                "max_cells": int(np.max(cells[sel])),
                "touched_wall": bool(np.any(wall[sel] == 1)),
            }
        )  # fmt: skip
    return out


def _step_series(ds: Any, *names: str) -> np.ndarray | None:
    """The first of ``names`` that the Dataset holds, as an array (None: none of them)."""
    for name in names:
        if name in ds:
            return np.asarray(ds[name].values, dtype=float)
    return None


def summarize_plane(ds: Any, config: PlaneConfig) -> dict[str, Any]:
    """summary.json of a plane run.

    Parameters
    ----------
    ds
        The run's Dataset (:mod:`davinci_fluids.simulation.dataset`).
    config
        The run's config (unused beyond the kind: everything is read from the Dataset).

    Returns
    -------
    dict
        ``method``, ``geometry``, ``status``, ``t_end``, ``snapshots``; the certificates:
        ``steps``, ``max_step_gap``, ``tolerance``, ``mean_iterations``, ``substeps``,
        ``smallest_substep`` [s] and ``outer_failures`` (where the Dataset has them);
        ``closure``, ``cfl``; ``mass_drift`` (max |M(t) − M(0)|/M(0)),
        ``max_numerical_dissipation_negativity`` (max of 0 and −D_num(t), the cumulative
        numerical dissipation [J m⁻¹]; positive would mean the scheme made energy),
        ``final_numerical_dissipation`` [J m⁻¹]; ``plugs`` (per plug id: first and last
        time seen, snapshots, largest area [m²] and cell count, whether it touched a wall),
        ``events`` and ``version``.
    """
    del config
    gaps = _step_series(ds, "step_gap")
    steps = 0 if gaps is None else int(gaps.size)
    iterations = _step_series(ds, "step_iterations")
    substeps = _step_series(ds, "step_substeps")
    smallest = _step_series(ds, "step_smallest_substep")
    failures = _step_series(ds, "step_outer_failures", "outer_failures")
    summary: dict[str, Any] = {
        "method": ds.attrs.get("method", "plane"),
        "geometry": "plane",
        "status": ds.attrs.get("status"),
        "t_end": float(ds.time.values[-1]),
        "snapshots": int(ds.sizes["time"]),
        "steps": steps,
        "max_step_gap": float(np.nanmax(gaps)) if steps else None,
        "tolerance": float(ds.attrs["tolerance"]) if "tolerance" in ds.attrs else None,
        "mean_iterations": float(np.mean(iterations)) if steps and iterations is not None else None,
        "substeps": int(np.sum(substeps)) if steps and substeps is not None else None,
        "smallest_substep": float(np.min(smallest)) if steps and smallest is not None else None,
        "closure": ds.attrs.get("closure"),
        "cfl": float(ds.attrs["cfl"]) if "cfl" in ds.attrs else None,
    }  # fmt: skip
    if failures is not None:
        summary["outer_failures"] = int(np.nansum(failures))
    if "mass" in ds:
        mass = np.asarray(ds.mass.values, dtype=float)
        summary["mass_drift"] = (
            float(np.max(np.abs(mass - mass[0])) / mass[0]) if mass[0] > 0 else None
        )
    if "numerical_dissipation" in ds:
        d = np.asarray(ds.numerical_dissipation.values, dtype=float)
        summary["max_numerical_dissipation_negativity"] = float(max(0.0, -np.nanmin(d)))
        summary["final_numerical_dissipation"] = float(d[-1])
    summary["plugs"] = _plug_summaries(ds)
    events = json.loads(ds.attrs.get("events", "[]"))
    summary["events"] = [
        [e[0], e[1], list(e[2]) if isinstance(e[2], list | tuple) else e[2]]
        if isinstance(e, list | tuple) and len(e) >= 3 else e
        for e in events
    ]  # fmt: skip
    summary["version"] = __version__
    return summary


register_kind(Kind("plane", PlaneGeometry, build_plane, ["0", "0"], check=None,
                   summarize=summarize_plane, config_schema=PlaneConfig), replace=True)  # fmt: skip

__all__ = ["build_plane", "summarize_plane"]
