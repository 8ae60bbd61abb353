"""Domains: a grid with its walls.

- :class:`Channel`: the interval [a, b] in x with a wall at each end (also the radial interval
  [0, R] of a round pipe, whose solver puts the radial metric on it);
- :class:`Duct`: a 2D cross-section (rectangle, disk, annulus or any mask) with one wall;
- :class:`~davinci_fluids.model.boundary.Wall`: what a wall does (free, frictional, periodic).

Each domain exposes its :class:`~davinci_fluids.grids.Grid` as ``.grid``.
"""

from davinci_fluids.domains.channel import Channel
from davinci_fluids.domains.duct import Duct
from davinci_fluids.model.boundary import Wall

__all__ = ["Channel", "Duct", "Wall"]
