"""Closed-form channel solutions of THEORY.md §4, used by tests and figures.

All functions are NumPy-vectorised in ``t`` (and ``x`` where present).  Units: x [m],
t [s], velocities [m s⁻¹], ρ [kg m⁻³], σ [Pa], γ dimensionless.

References
----------
M. Schwartz and R. Blumenfeld, "Plug flow formation and growth in da Vinci fluids",
Granular Matter 13, 241–245 (2011): (ParaProfileZero), (ParaProfileT), (PlugAccel),
(PlugVelocity), (PlugPosition).
"""

from __future__ import annotations

import numpy as np


def monotone_profile(v0: np.ndarray, t: float | np.ndarray, gravity: float) -> np.ndarray:
    """Monotone initial profile with far or free walls: v(x, t) = v₀(x) + g t (THEORY §4.1).

    Valid away from plugs growing at the walls: friction fluxes are uniform where ``sgn ∂ₓv``
    does not change, so only gravity acts.
    """
    return np.asarray(v0) + gravity * np.asarray(t)


def parabolic_half_width(
    t: float | np.ndarray,
    *,
    friction: float,
    normal_stress: float,
    density: float,
    alpha: float,
    x0: float,
) -> np.ndarray:
    """Plug half-width around a parabolic maximum, (PlugPosition) read with α (THEORY §2.4).

    .. math:: l_p^3 = \\frac{3\\gamma\\sigma_{xx} x_0^2\\, t}{2\\rho\\alpha}

    for the initial profile v₀ = U − α (x/x₀)² of (ParaProfileZero).
    """  # fmt: skip
    t = np.asarray(t, dtype=float)
    return np.cbrt(3.0 * friction * normal_stress * x0**2 * t / (2.0 * density * alpha))


def parabolic_plug_velocity(
    t: float | np.ndarray,
    *,
    U: float,
    gravity: float,
    friction: float,
    normal_stress: float,
    density: float,
    alpha: float,
    x0: float,
) -> np.ndarray:
    """Plug velocity v_p = U + g t − α (l_p/x₀)², from continuity with (ParaProfileT)."""  # fmt: skip
    lp = parabolic_half_width(
        t, friction=friction, normal_stress=normal_stress, density=density, alpha=alpha, x0=x0
    )
    return U + gravity * np.asarray(t, dtype=float) - alpha * (lp / x0) ** 2


def parabolic_plug_acceleration(
    t: float | np.ndarray,
    *,
    gravity: float,
    friction: float,
    normal_stress: float,
    density: float,
    alpha: float,
    x0: float,
) -> np.ndarray:
    """Plug acceleration ∂ₜv_p = g − γσ_xx/(ρ l_p), (PlugAccel)."""  # fmt: skip
    lp = parabolic_half_width(
        t, friction=friction, normal_stress=normal_stress, density=density, alpha=alpha, x0=x0
    )
    return gravity - friction * normal_stress / (density * lp)


def parabolic_profile(
    x: np.ndarray,
    t: float,
    *,
    U: float,
    gravity: float,
    friction: float,
    normal_stress: float,
    density: float,
    alpha: float,
    x0: float,
) -> np.ndarray:
    """The full profile (ParaProfileT): v₀ + g t outside the plug, v_p inside abs(x) < l_p."""  # fmt: skip
    x = np.asarray(x, dtype=float)
    kw = dict(friction=friction, normal_stress=normal_stress, density=density, alpha=alpha, x0=x0)
    lp = parabolic_half_width(t, **kw)
    vp = parabolic_plug_velocity(t, U=U, gravity=gravity, **kw)
    outer = U - alpha * (x / x0) ** 2 + gravity * t
    return np.where(np.abs(x) < lp, vp, outer)


def power_law_half_width(
    t: float | np.ndarray,
    *,
    exponent: float,
    coefficient: float,
    friction: float,
    normal_stress: float,
    density: float,
) -> np.ndarray:
    """Half-width around a maximum v₀ ≈ U − c|x|^m (THEORY §4.3).

    .. math:: l^{m+1} = \\frac{(m+1)\\,\\gamma\\sigma\\, t}{m\\,\\rho\\, c}

    With m = 2 and c = α/x₀² this is (PlugPosition).
    """  # fmt: skip
    m = exponent
    t = np.asarray(t, dtype=float)
    return ((m + 1.0) * friction * normal_stress * t / (m * density * coefficient)) ** (
        1.0 / (m + 1.0)
    )


def free_end_plug_width(
    t: float | np.ndarray, *, slope: float, friction: float, normal_stress: float, density: float
) -> np.ndarray:
    """Width of the plug that grows at a free end where v₀ has slope s ≠ 0.

    The end layer feels friction from one side only: ρ w ∂ₜv_p = γσ (towards the interior
    velocity) and v_p = v₀(a) + abs(s) w + g t give w² = 2γσ t / (ρ abs(s)), a t^{1/2} law.
    """
    t = np.asarray(t, dtype=float)
    return np.sqrt(2.0 * friction * normal_stress * t / (density * abs(slope)))


def paraboloid_plug_radius(
    t: float | np.ndarray,
    *,
    friction: float,
    normal_stress: float,
    density: float,
    alpha: float,
    x0: float,
) -> np.ndarray:
    """Plug radius around an axisymmetric paraboloidal maximum, outer flow included.

    For v₀ = U − α (r/x₀)² in a round duct (lateral stress p), the outer flow is not
    v₀ + g t as in the channel: level sets are circles of curvature 1/r, and
    (1/r)∂ᵣ(rγp sgn ∂ᵣv) = −γp/r there, so v_out = v₀ + (g − γp/(ρr)) t.  The plug obeys
    (Accel) with friction 2πRγp over mass πR²ρ, and its edge matches v_out.  A self-similar
    R = A t^{1/3} solves both exactly, with

    .. math:: R^3 = \\frac{2\\gamma p\\, x_0^2\\, t}{\\rho\\alpha},

    4/3 of the channel's (PlugPosition) value: the paper's 1D argument fixes only the
    exponent in 2D (THEORY.md §3).  Derivation: docs/axisymmetric.md.
    """  # fmt: skip
    t = np.asarray(t, dtype=float)
    return np.cbrt(2.0 * friction * normal_stress * x0**2 * t / (density * alpha))


def paraboloid_plug_velocity(
    t: float | np.ndarray,
    *,
    U: float,
    gravity: float,
    friction: float,
    normal_stress: float,
    density: float,
    alpha: float,
    x0: float,
) -> np.ndarray:
    """Plug velocity V = U + g t − α (R/x₀)² − γp t/(ρR) (continuity with the outer flow)."""  # fmt: skip
    t = np.asarray(t, dtype=float)
    R = paraboloid_plug_radius(
        t, friction=friction, normal_stress=normal_stress, density=density, alpha=alpha, x0=x0
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        drag = np.where(t > 0, friction * normal_stress * t / (density * R), 0.0)
    return U + gravity * t - alpha * (R / x0) ** 2 - drag
