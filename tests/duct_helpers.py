"""Shared by the duct tests: one duct run through the time loop, and the paraboloid's plug."""

import davinci_fluids as dv
from davinci_fluids.analysis.plug_table import plug_table
from davinci_fluids.geometry.duct import Duct
from davinci_fluids.solvers.duct import DuctSolver

XY = ("x", "y")


def duct_run(duct, *, gravity=0.0, friction=1.0, v0=0.0, t_end=0.05, dt=5e-4, snapshots=11,
             tolerance=1e-8, density=1.0, pressure=1.0, body_force=None, **kw):  # fmt: skip
    material = dv.DaVinciMaterial(density, pressure, friction, coordinates=XY)
    forcing = dv.Forcing(gravity, body_force=body_force, coordinates=XY)
    solver = DuctSolver(material, forcing, duct, tolerance=tolerance)
    sim = dv.Simulation(solver, v0, t_end=t_end, dt=dt, snapshots=snapshots, progress=False, **kw)
    return solver, sim.run()


def paraboloid_radius_2d(n, radius=0.7):
    """Equivalent radius of the central plug of v₀ = 1 − α r²/x₀² in a free round duct."""
    duct = Duct.disk(radius, (n, n))
    _, ds = duct_run(duct, gravity=9.81, friction=0.5, v0="1 - 0.5*(x**2 + y**2)/0.25")
    centre = (
        (plug_table(ds)["centroid_x"] ** 2 + plug_table(ds)["centroid_y"] ** 2 < duct.dx**2)
        & (plug_table(ds)["time"] >= 0.02)
        & (plug_table(ds)["touches_wall"] == 0)  # not the wall's ring plug (same centroid)
    )
    return plug_table(ds)["time"][centre], plug_table(ds)["equivalent_radius"][centre], ds
