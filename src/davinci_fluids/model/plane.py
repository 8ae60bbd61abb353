r"""The compressible da Vinci fluid in a plane: material, forcing and walls (no grid here).

The unknowns are the density ρ(x, y, t) and the velocity v = (v_x, v_y), with (THEORY.md §1,
§2, §6; the paper's (Continuity) and (Newton))

.. math::

    ∂_t ρ + ∇·(ρv) = 0, \qquad
    ∂_t(ρv) + ∇·(ρ v⊗v) = −∇·σⁿ + ∇·τ + ρg + f,

σⁿ = σ⁰ + P(ρ) I (compression positive, σ⁰ constant, so ∇·σⁿ = ∇P), and the friction stress
τ = 2γ sym(σⁿ·T) read with the dissipative sign of THEORY.md §2.1.  Two closures of T
(THEORY.md §6), both set-valued where their rate vanishes:

- ``"paper"``: T = ∇v/|∇v|, as printed: τ = 2γ p D/|∇v| (not monotone: the implicit step is
  a fixed point, iterated on convex problems);
- ``"strain_rate"``: τ = √2 γ p D/|D|, the subgradient of √2∫γ p|D| (convex).

Here ``p`` is the *mean* normal stress P(ρ) + ½ tr σ⁰: for an isotropic σ⁰ this is exactly the
paper's sym(σⁿ·T) = p T; with an anisotropic σ⁰ the deviatoric part of σ⁰ would make the
friction anisotropic and the strain-rate closure non-variational, so the friction strength
keeps only its isotropic part (docs/plane.md, "Background stress").  Walls use their own normal
stress component P + σ⁰_nn.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from davinci_fluids.errors import ConfigError
from davinci_fluids.model.boundary import Wall
from davinci_fluids.model.profiles import Profile, ProfileSpec, as_profile

CLOSURES = ("paper", "strain_rate")
#: the four sides of the rectangle; left/right are x = x0/x1, bottom/top are y = y0/y1
PLANE_SIDES = ("left", "right", "bottom", "top")


def _finite(value: float, key: str, *, positive: bool = False, nonnegative: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(key, f"must be a number, got {value!r}") from None
    if not np.isfinite(x) or (positive and x <= 0) or (nonnegative and x < 0):
        what = "> 0" if positive else ">= 0" if nonnegative else "finite"
        raise ConfigError(key, f"must be finite and {what}, got {value!r}")
    return x


@dataclass(frozen=True)
class PlaneMaterial:
    """Material of a plane flow.

    Parameters
    ----------
    density
        Initial density ρ(x, y, 0) [kg m⁻³], a number or an expression in x, y; checked
        in ``[0, max_density)`` on the grid by the solver.
    friction
        γ ≥ 0 [dimensionless].
    pressure
        The equation of state (:mod:`davinci_fluids.model.pressure`); its ``max_density`` is
        ρ_c [kg m⁻³].
    closure
        ``"paper"`` or ``"strain_rate"`` (module docstring).
    background_stress
        σ⁰, a symmetric 2×2 constant stress [Pa], compression positive (default 0).
    """

    pressure: Any
    density: Profile | ProfileSpec = 1.0
    friction: float = 0.5
    closure: str = "strain_rate"
    background_stress: Any = ((0.0, 0.0), (0.0, 0.0))

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "density", as_profile(self.density, ("x", "y"), "material.density")
        )
        object.__setattr__(self, "friction", _finite(self.friction, "material.friction",
                                                     nonnegative=True))  # fmt: skip
        if self.closure not in CLOSURES:
            raise ConfigError("material.closure",
                              f"must be one of {', '.join(map(repr, CLOSURES))}, got {self.closure!r}")  # fmt: skip
        s = np.asarray(self.background_stress, dtype=object)
        if s.shape != (2, 2):
            raise ConfigError("material.background_stress",
                              "must be [[sxx, sxy], [sxy, syy]] (a symmetric 2x2 stress in Pa)")  # fmt: skip
        s = np.array([[_finite(v, "material.background_stress") for v in row] for row in s])
        if s[0, 1] != s[1, 0]:
            raise ConfigError("material.background_stress",
                              f"must be symmetric (sxy = syx), got {s.tolist()}")  # fmt: skip
        s.setflags(write=False)
        object.__setattr__(self, "background_stress", s)

    @property
    def max_density(self) -> float:
        """ρ_c [kg m⁻³]."""
        return float(self.pressure.max_density)

    def density_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """ρ(x, y, 0), checked in [0, ρ_c)."""
        rho = np.broadcast_to(np.asarray(self.density(x=x, y=y), dtype=float), np.shape(x))
        if not np.all(np.isfinite(rho)) or np.any(rho < 0):
            raise ConfigError("material.density",
                              f"must be finite and >= 0 everywhere, got minimum {np.nanmin(rho):.6g}")  # fmt: skip
        if np.any(rho >= self.max_density):
            raise ConfigError("material.density",
                              f"must stay below max_density = {self.max_density:g} everywhere, "
                              f"got maximum {rho.max():.6g}")  # fmt: skip
        return np.array(rho, dtype=float)

    def to_config(self) -> dict[str, object]:
        """The ``[material]`` table."""
        return {
            "density": self.density.to_config(),
            "friction": self.friction,
            "max_density": self.max_density,
            "closure": self.closure,
            "background_stress": self.background_stress.tolist(),
            "pressure": self.pressure.to_config(),
        }


@dataclass(frozen=True)
class PlaneForcing:
    """Gravity (a constant vector in the plane) and an optional body force field.

    Parameters
    ----------
    gravity
        (g_x, g_y) [m s⁻²].
    body_force
        (f_x, f_y) [N m⁻³], numbers or expressions in x, y, t; or None.
    """

    gravity: Any = (0.0, 0.0)
    body_force: Any = None

    def __post_init__(self) -> None:
        g = self.gravity
        if not isinstance(g, list | tuple | np.ndarray) or len(g) != 2:
            raise ConfigError(
                "forcing.gravity", f"must be a 2-vector [gx, gy] in the plane, got {g!r}"
            )
        object.__setattr__(self, "gravity", np.array([_finite(v, "forcing.gravity") for v in g]))
        f = self.body_force
        if f is not None:
            if not isinstance(f, list | tuple) or len(f) != 2:
                raise ConfigError("forcing.body_force",
                                  f'must be a 2-vector ["fx", "fy"] of expressions in x, y, t, got {f!r}')  # fmt: skip
            object.__setattr__(self, "body_force", tuple(
                as_profile(v, ("x", "y", "t"), f"forcing.body_force[{i}]") for i, v in enumerate(f)))  # fmt: skip

    def potential(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """φ = −g·x [J kg⁻¹]."""
        return -(self.gravity[0] * x + self.gravity[1] * y)

    def body_force_at(self, x, y, t: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(f_x, f_y) at the points (x, y) and time t, or None."""
        if self.body_force is None:
            return None
        out = []
        for prof in self.body_force:
            v = np.broadcast_to(
                np.asarray(prof(x=x, y=y, t=np.float64(t)), dtype=float), np.shape(x)
            )
            if not np.all(np.isfinite(v)):
                raise ConfigError(prof.key, f"is not finite at t = {t:g}")
            out.append(np.array(v))
        return out[0], out[1]

    def to_config(self) -> dict[str, object]:
        """The ``[forcing]`` table."""
        out: dict[str, object] = {"gravity": self.gravity.tolist()}
        if self.body_force is not None:
            out["body_force"] = [p.to_config() for p in self.body_force]
        return out


@dataclass(frozen=True)
class PlaneWalls:
    """The four sides: each a :class:`~davinci_fluids.model.boundary.Wall` whose ``type`` is
    ``"periodic"``, ``"free"`` (free slip: no normal flow, no tangential traction) or
    ``"frictional"`` (no normal flow, Coulomb traction γ_w σ_nn against the slip relative to
    the wall's tangential velocity)."""

    sides: dict[str, Wall] = field(default_factory=dict)

    def __post_init__(self) -> None:
        sides = {s: self.sides.get(s, Wall(side=s)) for s in PLANE_SIDES}
        for a, b, axis in (("left", "right", "x"), ("bottom", "top", "y")):
            pa, pb = sides[a].type == "periodic", sides[b].type == "periodic"
            if pa != pb:
                raise ConfigError(f"walls.{a if not pa else b}.type",
                                  f"periodic walls come in pairs: {a} and {b} must both be periodic "
                                  f"(the {axis} axis), got {sides[a].type!r} and {sides[b].type!r}")  # fmt: skip
        object.__setattr__(self, "sides", sides)

    @property
    def periodic(self) -> tuple[bool, bool]:
        """(x periodic, y periodic)."""
        return (self.sides["left"].type == "periodic", self.sides["bottom"].type == "periodic")

    def __getitem__(self, side: str) -> Wall:
        return self.sides[side]

    def to_config(self) -> dict[str, object]:
        """The ``[walls.<side>]`` tables (``free`` written as ``free_slip``)."""
        out = {}
        for side, wall in self.sides.items():
            table = wall.to_config()
            if table["type"] == "free":
                table["type"] = "free_slip"
            out[side] = table
        return out


__all__ = ["CLOSURES", "PLANE_SIDES", "PlaneForcing", "PlaneMaterial", "PlaneWalls"]
