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
    coordinates
        The variables of the profiles: ``("x",)`` for the channel, ``("x", "y")`` for a duct
        cross-section, where ``normal_stress`` is the isotropic lateral stress
        p = σ_xx = σ_yy (THEORY.md §3), ``("r",)`` for a round pipe (the radial reduction).
        The ``*_at`` methods take the positions in this order.
    """

    density: Profile | ProfileSpec = 1.0
    normal_stress: Profile | ProfileSpec = 1.0
    friction: float = 1.0
    coordinates: tuple[str, ...] = ("x",)

    def __post_init__(self) -> None:
        coords = self.coordinates
        object.__setattr__(self, "density", as_profile(self.density, coords, "material.density"))
        object.__setattr__(
            self,
            "normal_stress",
            as_profile(self.normal_stress, coords, "material.normal_stress"),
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

    def to_config(self) -> dict[str, object]:
        """The ``[material]`` table of these parameters."""
        return {
            "density": self.density.to_config(),  # type: ignore[union-attr]
            "friction": self.friction,
            "normal_stress": self.normal_stress.to_config(),  # type: ignore[union-attr]
        }

    def density_at(self, *positions: np.ndarray | None) -> np.ndarray:
        """ρ at positions given in the order of ``coordinates`` [kg m⁻³]; ConfigError where not
        positive (``density_at(x)``, ``density_at(x, y)``, …)."""
        rho = self.density(**_named(self.coordinates, positions))  # type: ignore[operator]
        _check_nonnegative(rho, "material.density", strictly=True)
        return rho

    def normal_stress_at(self, *positions: np.ndarray | None) -> np.ndarray:
        """σ_xx (duct: p) at positions in the order of ``coordinates`` [Pa]; ConfigError where
        negative."""
        sigma = self.normal_stress(**_named(self.coordinates, positions))  # type: ignore[operator]
        _check_nonnegative(sigma, "material.normal_stress")
        return sigma

    def traction_at(self, *positions: np.ndarray | None) -> np.ndarray:
        """Coulomb traction capacity γ σ_xx (duct: γ p) [Pa] (THEORY.md §2.2)."""
        return self.friction * self.normal_stress_at(*positions)


def _named(names: tuple[str, ...], positions: tuple) -> dict[str, np.ndarray]:
    """The positions under the profile variable names, in order (trailing Nones dropped)."""
    values = list(positions)
    while values and values[-1] is None:
        values.pop()
    if len(values) != len(names):
        raise ValueError(f"expected {len(names)} coordinate arrays ({', '.join(names)})")
    return dict(zip(names, values, strict=True))


@dataclass(frozen=True)
class Forcing:
    """Body forces along the flow direction ẑ.

    Parameters
    ----------
    gravity
        Body acceleration g [m s⁻²]: a number, along ẑ for the unidirectional flows, or a vector
        with one component per axis of a model in the plane or in space
        (:attr:`gravity_vector`).
    body_force
        Optional extra force density f(x, t) [N m⁻³] (a stirring force); number or expression
        in ``x`` and ``t`` (duct: ``x``, ``y`` and ``t``).
    coordinates
        Spatial variables: ``("x",)`` (channel), ``("x", "y")`` (duct) or ``("r",)`` (pipe).
    """

    gravity: float | tuple[float, ...] = 0.0
    body_force: Profile | ProfileSpec | None = field(default=None)
    coordinates: tuple[str, ...] = ("x",)

    def __post_init__(self) -> None:
        if isinstance(self.gravity, list | tuple | np.ndarray):
            object.__setattr__(self, "gravity", tuple(float(g) for g in self.gravity))
        if not np.all(np.isfinite(self.gravity)):
            raise ConfigError("forcing.gravity", f"must be finite, got {self.gravity}")
        if self.body_force is not None:
            bf = as_profile(self.body_force, (*self.coordinates, "t"), "forcing.body_force")
            object.__setattr__(self, "body_force", None if bf.is_constant and bf.spec == 0 else bf)

    @property
    def gravity_vector(self) -> np.ndarray:
        """g as a vector (one component for a scalar g along ẑ) [m s⁻²]."""
        return np.atleast_1d(np.asarray(self.gravity, dtype=float))

    def along_flow(self) -> float:
        """g along ẑ, the flow direction of the unidirectional models [m s⁻²]; a vector g is
        refused there (those models have no other direction)."""
        if isinstance(self.gravity, tuple):
            raise ConfigError("forcing.gravity", "a unidirectional flow takes g along z: a number")
        return float(self.gravity)

    def to_config(self) -> dict[str, object]:
        """The ``[forcing]`` table."""
        body = 0.0 if self.body_force is None else self.body_force.to_config()  # type: ignore[union-attr]
        gravity = list(self.gravity) if isinstance(self.gravity, tuple) else self.gravity
        return {"gravity": gravity, "body_force": body}

    def body_force_at(
        self, x: np.ndarray, t: float, y: np.ndarray | None = None, z: np.ndarray | None = None
    ) -> np.ndarray:
        """f(x, t) (duct: f(x, y, t)) [N m⁻³]; zeros without a body force."""
        if self.body_force is None:
            shapes = [np.shape(v) for v in (x, y, z) if v is not None]
            return np.zeros(np.broadcast_shapes(*shapes))
        return self.body_force(**_named(self.coordinates, (x, y, z)), t=t)  # type: ignore[operator]


#: Gauss–Legendre nodes per interval of the lithostatic integral (exact for a density that is
#: a polynomial of degree <= 15 between the evaluation points)
LITHOSTATIC_ORDER = 8


def lithostatic_stress(
    density: Profile, *, surface: float, gravity: float, surcharge: float = 0.0
) -> Profile:
    r"""The normal stress of a granular layer under its own weight, a profile in x [Pa].

    .. math:: \sigma_{xx}(x) = P_0 + g_n \int_{\min(x, x_s)}^{\max(x, x_s)} \rho(x')\,dx'

    the weight per unit area of the material between x and the free surface x_s (a channel
    end) plus the surcharge P₀ on that surface: the loading of a layer of grains under gravity
    g_n across it (THEORY.md §2.2 leaves σ_xx to the user; this is the common choice of the
    discrete-layer codes).  The integral is composite Gauss–Legendre with
    :data:`LITHOSTATIC_ORDER` nodes between consecutive evaluation points, so it is exact to
    rounding for a density that is polynomial there, and the stress is monotone away from the
    surface for any positive density.

    Parameters
    ----------
    density : the density profile ρ(x) [kg m⁻³] (variables ``("x",)``).
    surface : x_s [m], the free surface.
    gravity : g_n > 0 [m s⁻²], gravity across the layer.
    surcharge : P₀ >= 0 [Pa].
    """
    nodes, weights = np.polynomial.legendre.leggauss(LITHOSTATIC_ORDER)

    def sigma(x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        points = np.unique(np.append(x.ravel(), surface))
        lo, hi = points[:-1], points[1:]
        mid, half = (lo + hi) / 2, (hi - lo) / 2
        rho = density(x=mid[:, None] + half[:, None] * nodes[None, :])
        running = np.concatenate([[0.0], np.cumsum((rho * weights).sum(axis=1) * half)])
        at_x = running[np.searchsorted(points, x)]
        at_surface = running[np.searchsorted(points, surface)]
        above = np.where(x <= surface, at_surface - at_x, at_x - at_surface)  # ∫ from x to x_s
        return surcharge + gravity * above

    return Profile(sigma, ("x",), "material.lithostatic")
