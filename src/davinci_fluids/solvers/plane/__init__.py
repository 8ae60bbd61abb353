"""The plane: the full compressible da Vinci fluid on a rectangle (docs/plane.md).

- :mod:`~davinci_fluids.solvers.plane.mac`: the staggered grid and its sparse operators;
- :mod:`~davinci_fluids.solvers.plane.energy`: the stored energy as a convex functional;
- :mod:`~davinci_fluids.solvers.plane.implicit`: the implicit pressure–friction step;
- :mod:`~davinci_fluids.solvers.plane.transport`: momentum transport;
- :mod:`~davinci_fluids.solvers.plane.solver`: the stepper (substeps, retries, budgets).
"""

from davinci_fluids.solvers.plane.solver import PlaneSolver, plane_grid

__all__ = ["PlaneSolver", "plane_grid"]
