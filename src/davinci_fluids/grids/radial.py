"""The radial grid of a round pipe: functions of r only, per unit length of pipe."""

from __future__ import annotations

from functools import cached_property

import numpy as np

from davinci_fluids.errors import ConfigError
from davinci_fluids.grids.base import Grid


class RadialGrid(Grid):
    """r ∈ [0, R] in annular cells: the exact reduction of an axisymmetric 2D problem.

    A function v(r) on the disc of radius R integrates as ∫ v 2πr dr, so the cell measures are
    the annulus areas π(r₊² − r₋²) and the face measures the circumferences 2πr (THEORY.md §3;
    docs/axisymmetric.md).  The face at r = 0 has measure 0: the axis is no wall.

    Parameters
    ----------
    radius
        R [m].
    cells
        Number of radial cells.
    """

    def __init__(self, radius: float, cells: int) -> None:
        if not (np.isfinite(radius) and radius > 0):
            raise ConfigError("geometry.radius", f"must be > 0, got {radius!r}")
        super().__init__(("r",), (0.0,), (float(radius),), (cells,), (False,))

    @property
    def measure_per(self) -> str:
        """Per unit length of pipe (the cell measures are annulus areas)."""
        return "length"

    @property
    def radius(self) -> float:
        """R [m]."""
        return self.upper[0]

    @cached_property
    def cell_volumes(self) -> np.ndarray:
        faces = self.faces(0)
        return np.pi * (faces[1:] ** 2 - faces[:-1] ** 2)

    def face_areas(self, axis: int | str = 0) -> np.ndarray:
        return 2.0 * np.pi * self.faces(0)

    def axis_long_name(self, axis: int) -> str:
        return "cell centre distance r from the pipe axis"

    def refine(self, shape: tuple[int, ...]) -> RadialGrid:
        return RadialGrid(self.radius, shape[0])
