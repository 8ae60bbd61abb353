"""The channel geometry: the interval [a, b] in x, its cells and its two walls."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from davinci_fluids.errors import ConfigError
from davinci_fluids.model.profiles import Profile, ProfileSpec, as_profile

WallType = Literal["free", "frictional", "periodic"]
WALL_TYPES: tuple[str, ...] = ("free", "frictional", "periodic")
MIN_CELLS = 3


@dataclass(frozen=True)
class Wall:
    """One end of the channel.

    Parameters
    ----------
    type
        ``"free"``: no traction; ``"frictional"``: Coulomb friction against a wall moving at
        ``velocity``, traction capacity ``friction`` · σ_xx at the wall; ``"periodic"``: the
        end is joined to the other end (both must be periodic).
    friction
        Wall friction γ_w ≥ 0 (frictional walls only) [dimensionless].
    velocity
        Wall velocity V_w along ẑ [m s⁻¹], a number or an expression in ``t``.
    side
        ``"left"`` or ``"right"``, for error messages.
    """

    type: WallType = "free"
    friction: float = 0.0
    velocity: Profile | ProfileSpec = 0.0
    side: str = "left"

    def __post_init__(self) -> None:
        key = f"walls.{self.side}"
        if self.type not in WALL_TYPES:
            raise ConfigError(
                f"{key}.type", f"must be one of {', '.join(WALL_TYPES)}, got {self.type!r}"
            )
        if not np.isfinite(self.friction) or self.friction < 0:
            raise ConfigError(f"{key}.friction", f"must be finite and >= 0, got {self.friction}")
        object.__setattr__(self, "velocity", as_profile(self.velocity, ("t",), f"{key}.velocity"))

    def velocity_at(self, t: float) -> float:
        """Wall velocity at time t [m s⁻¹]."""
        return float(self.velocity(t=np.float64(t)))  # type: ignore[operator]

    @property
    def has_friction(self) -> bool:
        """True for a frictional wall with γ_w > 0."""
        return self.type == "frictional" and self.friction > 0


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

    @property
    def periodic(self) -> bool:
        """True when the two ends are joined."""
        return self.left.type == "periodic"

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
