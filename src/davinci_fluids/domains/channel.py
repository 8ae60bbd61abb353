"""The channel domain: the interval [a, b] in x, its grid of cells and its two walls."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from davinci_fluids.errors import ConfigError
from davinci_fluids.grids import CartesianGrid
from davinci_fluids.grids.base import MIN_CELLS
from davinci_fluids.model.boundary import WALL_TYPES, Wall, WallType


@dataclass(frozen=True)
class Channel:
    """Uniform finite-volume grid on [a, b] with walls at both ends.

    Parameters
    ----------
    a, b
        Wall positions [m], a < b.
    cells
        Number of finite-volume cells (at least 3).
    left, right
        The two walls; periodic ends must come in pairs.
    """

    a: float = -1.0
    b: float = 1.0
    cells: int = 400
    left: Wall = field(default_factory=lambda: Wall(side="left"))
    right: Wall = field(default_factory=lambda: Wall(side="right"))

    def __post_init__(self) -> None:
        if not (np.isfinite(self.a) and np.isfinite(self.b)) or self.b <= self.a:
            raise ConfigError(
                "geometry.x", f"must be [a, b] with finite a < b, got [{self.a}, {self.b}]"
            )
        if int(self.cells) != self.cells or self.cells < MIN_CELLS:
            raise ConfigError(
                "geometry.cells", f"must be an integer >= {MIN_CELLS}, got {self.cells}"
            )
        if (self.left.type == "periodic") != (self.right.type == "periodic"):
            raise ConfigError("walls", "periodic ends must be set on both walls, or on neither")
        _ = self.grid  # the grid's own checks (cells resolvable in double precision) now

    @property
    def periodic(self) -> bool:
        """True when the two ends are joined."""
        return self.left.type == "periodic"

    def to_config(self) -> dict[str, object]:
        """The ``[geometry]`` table of this channel."""
        return {"kind": "channel", "x": [self.a, self.b], "cells": int(self.cells)}

    @cached_property
    def grid(self) -> CartesianGrid:
        """The channel's 1D grid (axis ``x``; periodic when the ends are joined)."""
        return CartesianGrid(("x",), (self.a,), (self.b,), (int(self.cells),), (self.periodic,))

    @property
    def length(self) -> float:
        """b − a [m]."""
        return self.b - self.a

    @property
    def dx(self) -> float:
        """Cell width [m]."""
        return self.length / self.cells

    @property
    def faces(self) -> np.ndarray:
        """The cells + 1 face positions [m], walls included."""
        return np.linspace(self.a, self.b, self.cells + 1)

    @property
    def centers(self) -> np.ndarray:
        """Cell centres [m]."""
        f = self.faces
        return 0.5 * (f[1:] + f[:-1])

    @property
    def widths(self) -> np.ndarray:
        """Cell widths h_i [m]."""
        return np.diff(self.faces)

    def refine(self, cells: int) -> Channel:
        """The same channel with another number of cells."""
        return Channel(self.a, self.b, cells, self.left, self.right)


__all__ = ["MIN_CELLS", "WALL_TYPES", "Channel", "Wall", "WallType"]
