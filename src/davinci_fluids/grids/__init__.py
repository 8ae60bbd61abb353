"""Grids of any dimension: axes, spacing, centres and faces, metric factors, masks, walls.

One convention everywhere: an array on a grid has ``shape == grid.shape`` and its axis ``i``
runs along ``grid.axes[i]``.  A duct cross-section is the grid with axes ``("y", "x")`` (row
order, as images and the outputs' dimensions are), a channel the grid with axes ``("x",)``, a
round pipe's radial reduction the :class:`RadialGrid` with axes ``("r",)``; the plane and 3D
are more axes of the same :class:`CartesianGrid`.
"""

from davinci_fluids.grids.base import Grid
from davinci_fluids.grids.cartesian import CartesianGrid
from davinci_fluids.grids.radial import RadialGrid

__all__ = ["CartesianGrid", "Grid", "RadialGrid"]
