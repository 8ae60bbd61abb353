"""Cartesian grids in 1, 2 or 3 dimensions."""

from __future__ import annotations

from functools import cached_property

import numpy as np

from davinci_fluids.grids.base import Grid


class CartesianGrid(Grid):
    """A uniform Cartesian grid: cell volumes are products of widths, faces products of the
    other axes' widths (per unit length or area of the axes the grid does not carry)."""

    @cached_property
    def cell_volumes(self) -> np.ndarray:
        widths = [self.widths(a) for a in range(self.ndim)]
        if self.ndim == 1:
            return widths[0]
        return np.prod(np.meshgrid(*widths, indexing="ij"), axis=0)

    def face_areas(self, axis: int | str) -> np.ndarray:
        a = self.axis(axis) if isinstance(axis, str) else axis
        if self.ndim == 1:
            return np.ones(self.shape[0] + 1)
        others = [
            self.widths(b) if b != a else np.ones(self.shape[a] + 1) for b in range(self.ndim)
        ]
        return np.prod(np.meshgrid(*others, indexing="ij"), axis=0)
