"""The da Vinci fluid: material parameters and forcing, independent of any grid.

The unidirectional channel flow ``v = v(x, t) ẑ`` obeys (THEORY.md §3, with the dissipative
sign and Coulomb normalisation of THEORY.md §2.1–2.2)

.. math::

    \\rho\\,\\partial_t v = \\rho g + f(x, t)
        + \\partial_x\\big(\\gamma\\,\\sigma_{xx}\\,\\operatorname{sgn}\\partial_x v\\big),

with ``sgn`` set-valued at 0 (THEORY.md §2.5).  This is the paper's (Newton) with the friction
term read as ``+∇·τ``, ``τ = 2γ sym(σⁿ·T)``: the printed ``−γ∇·S`` would inject energy, while
(PlugAccel) has friction slowing the plug, so the physical sign is the one the paper's own
example uses.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from davinci_fluids.errors import ConfigError
from davinci_fluids.model.profiles import Profile, ProfileSpec, as_profile


def _check_nonnegative(values: np.ndarray, key: str, strictly: bool = False) -> None:
    bad = values <= 0 if strictly else values < 0
    if np.any(bad):
        what = "positive" if strictly else "non-negative"
        raise ConfigError(key, f"must be {what} everywhere, got minimum {values.min():.6g}")


@dataclass(frozen=True)
class DaVinciMaterial:
    """Material parameters of a da Vinci fluid.

    Parameters
    ----------
    density
        Mass density ρ(x) [kg m⁻³], a positive number or profile in ``x``.
    normal_stress
        Normal stress σ_xx(x) on planes x = const [Pa], compression positive; a non-negative
        number or profile.  It sets the friction traction γ σ_xx (THEORY.md §2.2).
    friction
        Friction strength γ ≥ 0 [dimensionless], proportional to the intergranular friction
        coefficient.
    """

    density: Profile | ProfileSpec = 1.0
    normal_stress: Profile | ProfileSpec = 1.0
    friction: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "density", as_profile(self.density, ("x",), "material.density"))
        object.__setattr__(
            self,
            "normal_stress",
            as_profile(self.normal_stress, ("x",), "material.normal_stress"),
        )
        if not np.isfinite(self.friction) or self.friction < 0:
            raise ConfigError("material.friction", f"must be finite and >= 0, got {self.friction}")
        for prof in (self.density, self.normal_stress):
            if prof.is_constant:  # type: ignore[union-attr]
                _check_nonnegative(
                    np.array([float(prof.spec)]),  # type: ignore[union-attr]
                    prof.key,  # type: ignore[union-attr]
                    strictly=prof is self.density,
                )

    def density_at(self, x: np.ndarray) -> np.ndarray:
        """ρ at positions ``x`` [kg m⁻³]; raises :class:`ConfigError` where not positive."""
        rho = self.density(x=x)  # type: ignore[operator]
        _check_nonnegative(rho, "material.density", strictly=True)
        return rho

    def normal_stress_at(self, x: np.ndarray) -> np.ndarray:
        """σ_xx at positions ``x`` [Pa]; raises :class:`ConfigError` where negative."""
        sigma = self.normal_stress(x=x)  # type: ignore[operator]
        _check_nonnegative(sigma, "material.normal_stress")
        return sigma

    def traction_at(self, x: np.ndarray) -> np.ndarray:
        """Coulomb traction capacity γ σ_xx at ``x`` [Pa] (THEORY.md §2.2)."""
        return self.friction * self.normal_stress_at(x)


@dataclass(frozen=True)
class Forcing:
    """Body forces along the flow direction ẑ.

    Parameters
    ----------
    gravity
        Body acceleration g along ẑ [m s⁻²].
    body_force
        Optional extra force density f(x, t) [N m⁻³] (a stirring force); number or expression
        in ``x`` and ``t``.
    """

    gravity: float = 0.0
    body_force: Profile | ProfileSpec | None = field(default=None)

    def __post_init__(self) -> None:
        if not np.isfinite(self.gravity):
            raise ConfigError("forcing.gravity", f"must be finite, got {self.gravity}")
        if self.body_force is not None:
            bf = as_profile(self.body_force, ("x", "t"), "forcing.body_force")
            object.__setattr__(self, "body_force", None if bf.is_constant and bf.spec == 0 else bf)

    def body_force_at(self, x: np.ndarray, t: float) -> np.ndarray:
        """f(x, t) [N m⁻³] (zeros without a body force)."""
        if self.body_force is None:
            return np.zeros_like(np.asarray(x, dtype=float))
        return self.body_force(x=x, t=t)  # type: ignore[operator]
