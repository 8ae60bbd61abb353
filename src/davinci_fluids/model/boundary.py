"""Boundary conditions: walls that are free, frictional (Coulomb, against a moving wall) or
periodic.  A wall knows nothing of grids; a domain says where its walls are.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from davinci_fluids.errors import ConfigError
from davinci_fluids.model.profiles import Profile, ProfileSpec, as_profile

WallType = Literal["free", "frictional", "periodic"]
WALL_TYPES: tuple[str, ...] = ("free", "frictional", "periodic")


@dataclass(frozen=True)
class Wall:
    """A wall of a domain: one end of a channel, the boundary of a duct section.

    Parameters
    ----------
    type
        ``"free"``: no traction; ``"frictional"``: Coulomb friction against a wall moving at
        ``velocity``, traction capacity ``friction`` · σ_xx at the wall; ``"periodic"``: the
        end is joined to the other end (both must be periodic).
    friction
        Wall friction γ_w ≥ 0 (frictional walls only) [dimensionless].
    velocity
        Wall velocity V_w [m s⁻¹], a number or an expression in ``t``: along ẑ for the
        unidirectional flows; or a sequence of them, one per component, for a wall moving in a
        plane (its tangential part is what friction acts against).
    side
        Where the wall is (``"left"``, ``"right"``, ``"duct"``), for error messages.
    """

    type: WallType = "free"
    friction: float = 0.0
    velocity: Profile | ProfileSpec | tuple[Profile | ProfileSpec, ...] = 0.0
    side: str = "left"

    def __post_init__(self) -> None:
        key = f"walls.{self.side}"
        if self.type not in WALL_TYPES:
            raise ConfigError(
                f"{key}.type", f"must be one of {', '.join(WALL_TYPES)}, got {self.type!r}"
            )
        if not np.isfinite(self.friction) or self.friction < 0:
            raise ConfigError(f"{key}.friction", f"must be finite and >= 0, got {self.friction}")
        if isinstance(self.velocity, list | tuple):
            components = tuple(
                as_profile(v, ("t",), f"{key}.velocity[{i}]") for i, v in enumerate(self.velocity)
            )
            object.__setattr__(self, "velocity", components)
        else:
            object.__setattr__(
                self, "velocity", as_profile(self.velocity, ("t",), f"{key}.velocity")
            )

    @property
    def components(self) -> int:
        """1 for a wall moving along ẑ, else the number of velocity components."""
        return len(self.velocity) if isinstance(self.velocity, tuple) else 1

    def velocity_at(self, t: float) -> float:
        """Wall velocity along ẑ at time t [m s⁻¹] (a one-component wall)."""
        if isinstance(self.velocity, tuple):
            raise ValueError("a wall moving in a plane has a vector velocity: velocity_vector_at")
        return float(self.velocity(t=np.float64(t)))

    def velocity_vector_at(self, t: float) -> np.ndarray:
        """Wall velocity vector at time t [m s⁻¹], shape (components,)."""
        profiles = self.velocity if isinstance(self.velocity, tuple) else (self.velocity,)
        return np.array([float(p(t=np.float64(t))) for p in profiles])

    def to_config(self) -> dict[str, object]:
        """The wall as a ``[walls]`` table (``type``, ``friction``, ``velocity``)."""
        velocity = (
            [p.to_config() for p in self.velocity]
            if isinstance(self.velocity, tuple)
            else self.velocity.to_config()
        )
        return {"type": self.type, "friction": self.friction, "velocity": velocity}

    @property
    def has_friction(self) -> bool:
        """True for a frictional wall with γ_w > 0."""
        return self.type == "frictional" and self.friction > 0


__all__ = ["WALL_TYPES", "Wall", "WallType"]
