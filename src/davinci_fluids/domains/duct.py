"""Duct cross-sections for 2D flows v = v(x, y, t) ẑ: rectangle, disk, annulus, any mask.

A cross-section is a uniform grid of cells over a bounding box, and a boolean mask of the cells
inside the section (the cell centre is inside the shape).  Faces between an inside and an
outside cell, and the faces on the box edge, are walls, unless the rectangle is periodic in
that direction.  The solver sees only the mask, the cell sizes and the wall faces.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from davinci_fluids.errors import ConfigError
from davinci_fluids.grids import CartesianGrid
from davinci_fluids.grids.base import MIN_CELLS
from davinci_fluids.model.boundary import Wall

SHAPES = ("rectangle", "disk", "annulus", "mask")


def _cells(cells: tuple[int, int] | list[int]) -> tuple[int, int]:
    try:
        nx, ny = (int(c) for c in cells)
    except (TypeError, ValueError):
        raise ConfigError("geometry.cells", f"must be [nx, ny], got {cells!r}") from None
    if nx != cells[0] or ny != cells[1] or min(nx, ny) < MIN_CELLS:
        raise ConfigError("geometry.cells", f"must be two integers >= {MIN_CELLS}, got {cells!r}")
    return nx, ny


def _interval(name: str, value) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"geometry.{name}", f"must be [lo, hi], got {value!r}") from None
    if not (np.isfinite(a) and np.isfinite(b) and a < b):
        raise ConfigError(
            f"geometry.{name}", f"must be [lo, hi] with finite lo < hi, got {value!r}"
        )
    return a, b


def load_mask(path: str | Path) -> np.ndarray:
    """A boolean mask from a ``.npy`` array or a ``.png`` image (rows are y, from the top).

    PNG: a pixel is inside where its grey level is above one half (white inside, black
    outside); the image's first row is the top of the section, so rows are flipped to make
    the first array row the smallest y.
    """
    path = Path(path)
    if not path.is_file():
        what = "is not a file" if path.exists() else "file not found"
        raise ConfigError("geometry.mask", f"{what}: {path}")
    try:
        if path.suffix.lower() == ".npy":
            mask = np.load(path, allow_pickle=False)
        elif path.suffix.lower() == ".png":
            import matplotlib.image

            img = np.asarray(matplotlib.image.imread(path), dtype=float)
            grey = img[..., :3].mean(axis=-1) if img.ndim == 3 else img
            mask = grey[::-1] > 0.5
        else:
            raise ConfigError("geometry.mask", f"must be a .npy or .png file, got {path.name}")
    except ConfigError:
        raise
    except (OSError, ValueError, SyntaxError, EOFError) as exc:  # not an image, an object array
        raise ConfigError("geometry.mask", f"cannot read {path}: {exc}") from None
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise ConfigError("geometry.mask", f"must be a 2D array, got shape {mask.shape}")
    if mask.dtype != bool:
        # a float or NaN array is not a mask: "inside" must not depend on a silent cast
        if mask.dtype.kind not in "iu" or not np.isin(mask, (0, 1)).all():
            raise ConfigError(
                "geometry.mask",
                f"a .npy mask holds booleans or 0/1 integers, got {mask.dtype} values",
            )
    return mask.astype(bool)


def resample_mask(mask: np.ndarray, cells: tuple[int, int]) -> np.ndarray:
    """The mask on a grid of ``cells = (nx, ny)`` over the same box: a cell is inside where at
    least half of its area is covered by inside pixels of the source.

    Source pixels and target cells are rectangles tiling the same box, so the covered share
    of every target cell is exact: ``Wy @ inside @ Wx.T`` with ``W[i, k]`` the length of the
    overlap of target interval i and source interval k over the target's length (rational
    arithmetic in floating point; a share within 1e-12 of one half counts as inside).  A
    source pixel is inside by the rule of :func:`load_mask` (grey level above one half; a
    colour's grey level is the mean of its R, G and B), *before* resampling: a grey edge
    pixel is not a half-inside pixel.  The section so made converges to the source's as the
    grid is refined: every cell that differs from the source's own rasterisation at its
    centre straddles the source's edge (tests/domains/test_mask_resampling.py).
    """
    source = np.asarray(mask, dtype=bool)
    nx, ny = (int(c) for c in cells)
    if source.shape == (ny, nx):
        return source.copy()

    def weights(n_target: int, n_source: int) -> np.ndarray:
        # the unit interval cut into n_target and n_source pieces: overlap lengths, in units
        # of the target piece (n_target * n_source is the common denominator)
        edges_t = np.arange(n_target + 1) * n_source
        edges_s = np.arange(n_source + 1) * n_target
        lo = np.maximum(edges_t[:-1, None], edges_s[None, :-1])
        hi = np.minimum(edges_t[1:, None], edges_s[None, 1:])
        return np.clip(hi - lo, 0, None) / n_source

    wy = weights(ny, source.shape[0])
    wx = weights(nx, source.shape[1])
    share = wy @ source.astype(float) @ wx.T
    return share >= 0.5 - 1e-12


@dataclass(frozen=True)
class Duct:
    """A duct cross-section on a uniform grid.

    Parameters
    ----------
    x, y
        The bounding box [m].
    mask
        (ny, nx) boolean array: cells inside the section (row j is y_j, column i is x_i).
    wall
        The wall around the section (``free`` or ``frictional``).
    periodic
        (in x, in y): periodic edges of the box (rectangles only); such edges are not walls.
    shape
        The shape's name, for provenance.
    """

    x: tuple[float, float]
    y: tuple[float, float]
    mask: np.ndarray
    wall: Wall = field(default_factory=lambda: Wall(side="duct"))
    periodic: tuple[bool, bool] = (False, False)
    shape: str = "mask"
    #: centre of a disk or annulus (its walls' normals are radial), else None
    center: tuple[float, float] | None = None
    #: inner radius of an annulus [m], else None
    inner_radius: float | None = None
    #: where the mask came from (a file path), for provenance
    source: str | None = None

    def __post_init__(self) -> None:
        mask = np.asarray(self.mask, dtype=bool)
        object.__setattr__(self, "mask", mask)
        if mask.ndim != 2 or min(mask.shape) < MIN_CELLS:
            raise ConfigError(
                "geometry.mask",
                f"must be 2D with at least {MIN_CELLS} cells a side, got {mask.shape}",
            )
        if not mask.any():
            raise ConfigError("geometry.mask", "has no cells inside the section")
        if self.wall.type == "periodic":
            raise ConfigError(
                "walls.type",
                "a duct wall is 'free' or 'frictional'; periodic edges are set per axis",
            )
        if any(self.periodic) and self.shape != "rectangle":
            raise ConfigError(
                "geometry.periodic", f"periodic edges need shape = 'rectangle', got {self.shape!r}"
            )

    # --- constructors --------------------------------------------------------------------
    @classmethod
    def rectangle(
        cls,
        x=(0.0, 1.0),
        y=(0.0, 1.0),
        cells=(64, 64),
        *,
        wall: Wall | None = None,
        periodic: tuple[bool, bool] = (False, False),
    ) -> Duct:
        """The full box [x0, x1] × [y0, y1]."""  # fmt: skip
        nx, ny = _cells(cells)
        return cls(_interval("x", x), _interval("y", y), np.ones((ny, nx), bool),
                   wall or Wall(side="duct"), tuple(bool(p) for p in periodic), "rectangle")  # fmt: skip

    @classmethod
    def disk(
        cls, radius: float, cells=(64, 64), *, center=(0.0, 0.0), wall: Wall | None = None
    ) -> Duct:
        """A disk of the given radius [m] in its bounding square."""
        return cls._ring(radius, 0.0, cells, center, wall, "disk")

    @classmethod
    def annulus(
        cls,
        radius: float,
        inner_radius: float,
        cells=(64, 64),
        *,
        center=(0.0, 0.0),
        wall: Wall | None = None,
    ) -> Duct:
        """inner_radius < r < radius, in the bounding square of the outer circle."""  # fmt: skip
        if not (np.isfinite(inner_radius) and 0 < inner_radius):
            raise ConfigError("geometry.inner_radius", f"must be > 0, got {inner_radius!r}")
        return cls._ring(radius, inner_radius, cells, center, wall, "annulus")

    @classmethod
    def _ring(cls, radius, inner, cells, center, wall, shape) -> Duct:
        if not (np.isfinite(radius) and radius > 0):
            raise ConfigError("geometry.radius", f"must be > 0, got {radius!r}")
        if inner >= radius:
            raise ConfigError(
                "geometry.inner_radius", f"must be smaller than radius = {radius}, got {inner}"
            )
        nx, ny = _cells(cells)
        cx, cy = (float(c) for c in center)
        if not (np.isfinite(cx) and np.isfinite(cy)):
            raise ConfigError("geometry.center", f"must be two finite numbers, got {center!r}")
        x, y = (cx - radius, cx + radius), (cy - radius, cy + radius)
        xc = x[0] + (np.arange(nx) + 0.5) * (2 * radius / nx)
        yc = y[0] + (np.arange(ny) + 0.5) * (2 * radius / ny)
        r = np.hypot(xc[None, :] - cx, yc[:, None] - cy)
        mask = (r < radius) & (r > inner)
        if not mask.any() or (inner > 0 and mask.all()):
            raise ConfigError("geometry.cells", f"too coarse to resolve the {shape}: {cells!r}")
        return cls(x, y, mask, wall or Wall(side="duct"), (False, False), shape, (cx, cy),
                   float(inner) if inner > 0 else None)  # fmt: skip

    @classmethod
    def from_mask(cls, mask, x=(0.0, 1.0), y=(0.0, 1.0), *, wall: Wall | None = None) -> Duct:
        """Any section: an (ny, nx) boolean array or a path to a .npy/.png file."""
        source = None
        if isinstance(mask, str | Path):
            source = str(mask)
            mask = load_mask(mask)
        return cls(
            _interval("x", x),
            _interval("y", y),
            np.asarray(mask, bool),
            wall or Wall(side="duct"),
            source=source,
        )

    # --- grid ----------------------------------------------------------------------------
    @cached_property
    def grid(self) -> CartesianGrid:
        """The section's 2D grid in array order: axes ``("y", "x")``, the mask, periodicity
        per axis (the config's ``periodic = [in_x, in_y]`` reversed into that order)."""
        ny, nx = self.mask.shape
        px, py = self.periodic
        return CartesianGrid(
            ("y", "x"), (self.y[0], self.x[0]), (self.y[1], self.x[1]), (ny, nx), (py, px),
            mask=self.mask,
        )  # fmt: skip

    def to_config(self) -> dict[str, object]:
        """The ``[geometry]`` table that builds this section (a mask given as an array from
        Python is named, not stored)."""
        nx, ny = self.cells
        table: dict[str, object] = {"kind": "duct", "shape": self.shape, "cells": [nx, ny]}
        if self.shape in ("disk", "annulus"):
            table["radius"] = 0.5 * (self.x[1] - self.x[0])
            if self.inner_radius is not None:
                table["inner_radius"] = self.inner_radius
            table["center"] = list(self.center or (0.0, 0.0))
            return table
        table["x"], table["y"] = list(self.x), list(self.y)
        if self.shape == "rectangle":
            table["periodic"] = [bool(p) for p in self.periodic]
        else:
            table["mask"] = self.source or "<array given from Python>"
            del table["cells"]
        return table

    @property
    def cells(self) -> tuple[int, int]:
        """(nx, ny)."""
        ny, nx = self.mask.shape
        return nx, ny

    @property
    def dx(self) -> float:
        return (self.x[1] - self.x[0]) / self.cells[0]

    @property
    def dy(self) -> float:
        return (self.y[1] - self.y[0]) / self.cells[1]

    @property
    def x_centers(self) -> np.ndarray:
        """Cell-centre x [m] (the grid's centres along its axis ``x``)."""
        return self.grid.centers("x")

    @property
    def y_centers(self) -> np.ndarray:
        """Cell-centre y [m]."""
        return self.grid.centers("y")

    @property
    def area(self) -> float:
        """Area of the section on the grid [m²]."""
        return float(self.mask.sum()) * self.dx * self.dy

    def wall_faces(self) -> tuple[np.ndarray, np.ndarray]:
        """Wall faces: (ny, nx+1) x-faces and (ny+1, nx) y-faces between inside and outside.

        The box edges count as outside unless the rectangle is periodic in that direction.
        """
        m = self.mask
        px, py = self.periodic
        padded_x = np.concatenate([m[:, -1:] if px else np.zeros_like(m[:, :1]), m,
                                   m[:, :1] if px else np.zeros_like(m[:, :1])], axis=1)  # fmt: skip
        padded_y = np.concatenate([m[-1:, :] if py else np.zeros_like(m[:1, :]), m,
                                   m[:1, :] if py else np.zeros_like(m[:1, :])], axis=0)  # fmt: skip
        fx = padded_x[:, 1:] != padded_x[:, :-1]
        fy = padded_y[1:, :] != padded_y[:-1, :]
        return fx, fy

    def perimeter(self) -> float:
        """Length of the wall on the grid (staircase) [m]."""
        fx, fy = self.wall_faces()
        return float(fx.sum()) * self.dy + float(fy.sum()) * self.dx

    def wall_normals(self) -> tuple[np.ndarray, np.ndarray]:
        """Unit normal (n_x, n_y) of the true wall near each cell, (ny, nx) arrays.

        Disk and annulus: radial (exact).  Rectangle: not needed (the wall is on faces).  A
        mask: the gradient of the mask smoothed with a Gaussian of σ = 2 cells, which recovers
        the direction of the boundary the pixels digitise (a digitised disk's wall length then
        comes out within 0.3 % at 128²–512²; σ = 1 cell leaves 0.6 %).
        """
        X, Y = np.meshgrid(self.x_centers, self.y_centers)
        if self.center is not None:
            nx, ny = X - self.center[0], Y - self.center[1]
        else:
            from scipy import ndimage

            smooth = ndimage.gaussian_filter(self.mask.astype(float), 2.0, mode="constant")
            ny, nx = np.gradient(smooth, self.dy, self.dx)
        norm = np.hypot(nx, ny)
        norm = np.where(norm > 0, norm, 1.0)
        return nx / norm, ny / norm

    def wall_length_factor(self) -> np.ndarray:
        """Per-cell factor that turns staircase wall faces into true wall length, (ny, nx).

        A wall of normal n digitised on square cells is a staircase of length
        (|n_x| + |n_y|)·ds for each length ds of wall (about 27 % too long around a disk,
        whose staircase has length 8R instead of 2πR).  Wall friction is a force per length of
        wall, so the wall faces of each cell are weighted by 1/(|n_x| + |n_y|): the total
        wall length then converges to the true one (tests/test_duct_geometry.py) and so does
        the wall's friction force.  Rectangles (walls on faces) get 1.
        """
        if self.shape == "rectangle":
            return np.ones(self.mask.shape)
        nx, ny = self.wall_normals()
        return 1.0 / np.maximum(np.abs(nx) + np.abs(ny), 1.0)

    def wall_length(self) -> float:
        """Wall length with the staircase correction of :meth:`wall_length_factor` [m]."""
        fx, fy = self.wall_faces()
        factor = self.wall_length_factor()
        # each wall face belongs to its inside cell; the factor is read there
        pad = np.pad(factor * self.mask, ((0, 0), (1, 1)))
        length_x = (fx * np.maximum(pad[:, 1:], pad[:, :-1])).sum() * self.dy
        pad = np.pad(factor * self.mask, ((1, 1), (0, 0)))
        length_y = (fy * np.maximum(pad[1:, :], pad[:-1, :])).sum() * self.dx
        return float(length_x + length_y)


__all__ = ["SHAPES", "Duct", "load_mask"]
