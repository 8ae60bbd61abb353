"""Builders for the plane's tests (tests/solvers/test_plane*.py)."""

from __future__ import annotations

import numpy as np

from davinci_fluids.model.boundary import Wall
from davinci_fluids.model.plane import PlaneForcing, PlaneMaterial, PlaneWalls
from davinci_fluids.model.pressure import make_equation_of_state
from davinci_fluids.simulation import Simulation
from davinci_fluids.solvers.plane import PlaneSolver, plane_grid

#: a log law with P(1) = 1 at ρ_c = 2: σ_xx = 1 at the channel's density 1
LOG_P1 = {"law": "log", "max_density": 2.0, "scale": 1.0 / np.log(2.0)}


def walls_of(kind: str, **sides) -> PlaneWalls:
    """``kind``: "periodic" (all four), "box" (free slip all four), "channel" (free slip
    left/right, periodic bottom/top), "shear" (periodic x, frictional bottom/top); ``sides``
    override single sides with a :class:`Wall`."""
    per = {s: Wall(type="periodic", side=s) for s in ("left", "right", "bottom", "top")}
    free = {s: Wall(side=s) for s in ("left", "right", "bottom", "top")}
    table = {
        "periodic": per,
        "box": free,
        "channel": {**per, "left": free["left"], "right": free["right"]},
        "shear": {**per, "bottom": free["bottom"], "top": free["top"]},
    }[kind]
    table.update(sides)
    return PlaneWalls(table)


def plane_solver(cells=(16, 16), *, x=(0.0, 1.0), y=(0.0, 1.0), walls="periodic", eos=None,
                 density=1.0, friction=0.5, closure="strain_rate", gravity=(0.0, 0.0),
                 body_force=None, background_stress=((0.0, 0.0), (0.0, 0.0)), **options):  # fmt: skip
    """A :class:`PlaneSolver` with the log law of :data:`LOG_P1` unless ``eos`` is given."""
    eos = eos or make_equation_of_state(**LOG_P1)
    w = walls if isinstance(walls, PlaneWalls) else walls_of(walls)
    material = PlaneMaterial(eos, density=density, friction=friction, closure=closure,
                             background_stress=background_stress)  # fmt: skip
    forcing = PlaneForcing(gravity=gravity, body_force=body_force)
    return PlaneSolver(material, forcing, w, plane_grid(x, y, cells, w), **options)


def run_plane(solver, velocity, *, t_end, dt, snapshots=3, **kw):
    """Run a plane solver with the time loop and return the Dataset."""
    return Simulation(solver, velocity, t_end=t_end, dt=dt, snapshots=snapshots,
                      progress=False, **kw).run()  # fmt: skip


def total_energy(ds) -> np.ndarray:
    """Kinetic + stored + potential energy at the output times [J m⁻¹]."""
    return (ds.kinetic_energy + ds.stored_energy + ds.potential_energy).values
