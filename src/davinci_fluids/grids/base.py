"""The grid notion shared by every dimension (no physics, no solver).

A :class:`Grid` is a tensor-product finite-volume grid over a box: ``ndim`` axes with names,
``shape[i]`` cells along ``axes[i]`` between ``lower[i]`` and ``upper[i]``, each axis
periodic or not, and an optional boolean ``mask`` of the cells that belong to the domain.
Subclasses fix the metric: :class:`~davinci_fluids.grids.CartesianGrid` (volumes are products
of widths) and :class:`~davinci_fluids.grids.RadialGrid` (annuli of a round pipe).

Faces
-----
The face ``k`` of axis ``a`` at multi-index ``i`` joins cell ``i`` to the cell one step further
along ``a`` (``i + e_a``).  It is *interior* when both cells are inside the mask; across the
last index it exists only on a periodic axis (it then joins the last cell to the first one).
An inside cell's face that is not interior is a *wall face*.  This is the face structure the
prox layer works on (:func:`davinci_fluids.prox._tv2d_reference.interior_faces` is its 2D
twin, and tests hold the two equal).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from davinci_fluids.errors import ConfigError

#: fewest cells an axis may have (a face difference on both sides of a cell)
MIN_CELLS = 3


def interior_faces(inside: np.ndarray, periodic: tuple[bool, ...]) -> tuple[np.ndarray, ...]:
    """Per axis, boolean array of ``inside.shape``: the face after cell ``i`` along that axis
    joins two inside cells (across the last index only on a periodic axis)."""
    out = []
    for a in range(inside.ndim):
        face = inside & np.roll(inside, -1, axis=a)
        if not periodic[a]:
            last = [slice(None)] * inside.ndim
            last[a] = -1
            face[tuple(last)] = False
        out.append(face)
    return tuple(out)


def wall_faces(inside: np.ndarray, periodic: tuple[bool, ...]) -> np.ndarray:
    """``(2·ndim, *shape)`` booleans: the high and low face of each inside cell along each axis
    (axis 0 high, axis 0 low, axis 1 high, …) is a wall face; in 2D the E, W, N, S order of
    the prox layer.  Faces across the array edge are walls unless that axis is periodic."""
    parts = []
    for a, face in enumerate(interior_faces(inside, periodic)):
        parts.append(~face)
        parts.append(~np.roll(face, 1, axis=a))
    return np.stack(parts) & inside[None]


@dataclass(frozen=True, eq=False)
class Grid:
    """A finite-volume grid over a box, in any number of dimensions.

    Parameters
    ----------
    axes
        Names of the axes, in array order (``"x"``, ``"y"``, ``"z"``, ``"r"``).
    lower, upper
        The box [m]: ``lower[i] < upper[i]`` along ``axes[i]``.
    shape
        Cells along each axis, at least :data:`MIN_CELLS`.
    periodic
        Per axis: the two ends of the axis are joined (default: none).
    mask
        Boolean array of ``shape``: the cells inside the domain (default: all).
    key
        Config key named in error messages about the cell counts.
    """

    axes: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    shape: tuple[int, ...]
    periodic: tuple[bool, ...] | None = None
    mask: np.ndarray | None = None
    key: str = field(default="geometry.cells", repr=False)

    def __post_init__(self) -> None:
        n = len(self.axes)
        if not (len(self.lower) == len(self.upper) == len(self.shape) == n) or n == 0:
            raise ValueError("axes, lower, upper and shape must have one entry per axis")
        object.__setattr__(self, "axes", tuple(str(a) for a in self.axes))
        object.__setattr__(self, "lower", tuple(float(v) for v in self.lower))
        object.__setattr__(self, "upper", tuple(float(v) for v in self.upper))
        for name, lo, hi in zip(self.axes, self.lower, self.upper, strict=True):
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise ConfigError(
                    f"geometry.{name}", f"must be [lo, hi] with finite lo < hi, got [{lo}, {hi}]"
                )
        for c in self.shape:
            if int(c) != c or c < MIN_CELLS:
                raise ConfigError(
                    self.key, f"must be integers >= {MIN_CELLS}, got {list(self.shape)}"
                )
        object.__setattr__(self, "shape", tuple(int(c) for c in self.shape))
        for name, lo, hi, cells in zip(self.axes, self.lower, self.upper, self.shape, strict=True):
            # cells must be told apart in double precision: an extent that does not overflow,
            # and a width above 1e-12 of the coordinates' size and above the smallest normals
            width = (hi - lo) / cells
            size = max(abs(lo), abs(hi))
            tiny = np.finfo(float).tiny / np.finfo(float).eps
            if not (np.isfinite(hi - lo) and width > 1e-12 * size and width > tiny):
                raise ConfigError(
                    f"geometry.{name}", f"[{lo}, {hi}] in {cells} cells cannot be resolved in "
                    "double precision (cells of width 1e-12 of the coordinates or more, and "
                    "an extent below 1.8e308)",
                )  # fmt: skip
        periodic = (False,) * n if self.periodic is None else tuple(bool(p) for p in self.periodic)
        if len(periodic) != n:
            raise ValueError("periodic must have one entry per axis")
        object.__setattr__(self, "periodic", periodic)
        if self.mask is not None:
            mask = np.asarray(self.mask, dtype=bool)
            if mask.shape != self.shape:
                raise ValueError(f"mask must have shape {self.shape}, got {mask.shape}")
            mask.setflags(write=False)
            object.__setattr__(self, "mask", mask)

    # --- sizes -------------------------------------------------------------------------
    @property
    def ndim(self) -> int:
        """Number of axes."""
        return len(self.axes)

    @property
    def size(self) -> int:
        """Number of cells of the box (inside or not)."""
        return int(np.prod(self.shape))

    @property
    def inside(self) -> np.ndarray:
        """Boolean array of ``shape``: cells of the domain (all True without a mask)."""
        return np.ones(self.shape, dtype=bool) if self.mask is None else self.mask

    @property
    def cells_inside(self) -> int:
        """Number of cells inside the domain."""
        return self.size if self.mask is None else int(np.count_nonzero(self.mask))

    def axis(self, name: str) -> int:
        """Index of the axis called ``name``."""
        try:
            return self.axes.index(name)
        except ValueError:
            raise KeyError(f"no axis {name!r}; the axes are {self.axes}") from None

    # --- coordinates -------------------------------------------------------------------
    def faces(self, axis: int | str) -> np.ndarray:
        """The ``shape[axis] + 1`` face positions along an axis [m], ends included."""
        a = self.axis(axis) if isinstance(axis, str) else axis
        return np.linspace(self.lower[a], self.upper[a], self.shape[a] + 1)

    def centers(self, axis: int | str) -> np.ndarray:
        """Cell-centre positions along an axis [m] (midpoints of the faces)."""
        f = self.faces(axis)
        return 0.5 * (f[1:] + f[:-1])

    def widths(self, axis: int | str) -> np.ndarray:
        """Cell widths along an axis [m]."""
        return np.diff(self.faces(axis))

    @property
    def spacing(self) -> tuple[float, ...]:
        """Uniform cell size along each axis [m]."""
        return tuple(
            (hi - lo) / n for lo, hi, n in zip(self.lower, self.upper, self.shape, strict=True)
        )

    @property
    def lengths(self) -> tuple[float, ...]:
        """Extent of the box along each axis [m]."""
        return tuple(hi - lo for lo, hi in zip(self.lower, self.upper, strict=True))

    def coordinates(self) -> dict[str, np.ndarray]:
        """Cell-centre coordinates as arrays of ``shape``, by axis name (``ij`` indexing)."""
        mesh = np.meshgrid(*(self.centers(a) for a in range(self.ndim)), indexing="ij")
        return dict(zip(self.axes, mesh, strict=True))

    def inside_coordinates(self) -> dict[str, np.ndarray]:
        """Coordinates of the inside cells only (flat, in C order), by axis name."""
        inside = self.inside
        return {name: values[inside] for name, values in self.coordinates().items()}

    # --- metric (subclasses) -----------------------------------------------------------
    @property
    def measure_per(self) -> str:
        """What the grid's integrals are per: ``"area"`` (1D: per unit area of the planes
        x = const), ``"length"`` (2D, and radial: per unit length along the missing axis) or
        ``"volume"`` (3D: totals)."""
        return {1: "area", 2: "length", 3: "volume"}[self.ndim]

    @cached_property
    def cell_volumes(self) -> np.ndarray:
        """Measure of each cell, array of ``shape`` [m^ndim, or per unit length/area]."""
        raise NotImplementedError

    def face_areas(self, axis: int | str) -> np.ndarray:
        """Measure of the faces normal to ``axis`` [m^(ndim−1)], one per face position."""
        raise NotImplementedError

    # --- faces ---------------------------------------------------------------------------
    def interior_faces(self) -> tuple[np.ndarray, ...]:
        """Per axis, boolean array of ``shape``: face ``i`` of that axis is interior."""
        return interior_faces(self.inside, self.periodic)

    def wall_faces(self) -> np.ndarray:
        """``(2·ndim, *shape)``: which faces of each inside cell are walls (:func:`wall_faces`)."""
        return wall_faces(self.inside, self.periodic)

    def axis_long_name(self, axis: int) -> str:
        """``long_name`` of the axis's cell-centre coordinate in outputs."""
        return "cell centre position" if self.ndim == 1 else f"cell centre {self.axes[axis]}"

    def refine(self, shape: tuple[int, ...]) -> Grid:
        """The same box with other cell counts (no mask: masks are resampled by domains)."""
        if self.mask is not None:
            raise ValueError("a masked grid is refined by its domain, which rebuilds the mask")
        return type(self)(self.axes, self.lower, self.upper, tuple(shape), self.periodic)

    def describe(self) -> dict[str, object]:
        """Plain values for provenance attributes (JSON-serialisable)."""
        return {
            "kind": type(self).__name__,
            "axes": list(self.axes),
            "lower": list(self.lower),
            "upper": list(self.upper),
            "shape": list(self.shape),
            "periodic": [bool(p) for p in self.periodic],
            "masked": self.mask is not None,
        }
