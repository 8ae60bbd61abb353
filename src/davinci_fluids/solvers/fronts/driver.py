"""The entry points: :func:`solve_fronts`, and :func:`check_supported` for what it refuses.

Validates the inputs (output times, event tolerance, the initial profile), refuses body
forces and frictional walls before any run, then runs the tracker and reports the states
at the output times as a :class:`FrontSolution`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from davinci_fluids.domains.channel import Channel
from davinci_fluids.errors import ConfigError
from davinci_fluids.model.material import DaVinciMaterial, Forcing
from davinci_fluids.model.profiles import Profile, as_profile

from .errors import FrontTrackingUnsupported
from .records import FrontSolution
from .tracker import _Tracker


def _check_supported(forcing: Forcing, channel: Channel) -> None:
    if forcing.body_force is not None:
        raise FrontTrackingUnsupported(
            "front tracking handles uniform gravity only, not a body force f(x, t) "
            "(it breaks the explicit outer flow v0 + a t)"
        )
    for wall in (channel.left, channel.right):
        if wall.has_friction:
            raise FrontTrackingUnsupported(
                f"front tracking handles free and periodic ends only, not the frictional "
                f"{wall.side} wall"
            )


def check_supported(material: DaVinciMaterial, forcing: Forcing, channel: Channel) -> None:
    """Refuse, before any run, what front tracking cannot do (names the grid solver)."""
    _check_supported(forcing, channel)


def _check_times(times: ArrayLike) -> np.ndarray:
    t = np.atleast_1d(np.asarray(times, dtype=float)).ravel()
    if t.size == 0:
        raise ConfigError("run.times", "need at least one output time")
    if not np.all(np.isfinite(t)) or np.any(t < 0):
        raise ConfigError("run.times", "output times must be finite and >= 0")
    if np.any(np.diff(t) < 0):
        raise ConfigError("run.times", "output times must be non-decreasing")
    return t


def solve_fronts(
    material: DaVinciMaterial,
    forcing: Forcing,
    channel: Channel,
    initial: Profile,
    times: ArrayLike,
    *,
    event_tolerance: float = 1e-10,
) -> FrontSolution:
    """Exact plug-flow solution of the 1D channel by front tracking.

    Parameters
    ----------
    material
        Density ρ(x) [kg m⁻³], normal stress σ_xx(x) [Pa] and friction γ.
    forcing
        Uniform gravity g [m s⁻²]; a body force is refused.
    channel
        [a, b] with free or periodic ends; the output is sampled at ``channel.centers``.
    initial
        The initial velocity v₀(x) [m s⁻¹], a :class:`Profile` in ``x`` (continuous).
    times
        Non-decreasing output times ≥ 0 [s].
    event_tolerance
        Relative accuracy in time of merge events (default 1e-10).

    Returns
    -------
    FrontSolution
        Velocities, plug-id maps, one record per plug per output time, and the events.

    Raises
    ------
    FrontTrackingUnsupported
        (a :class:`ConfigError` on ``run.method``) for body forces, frictional walls, and
        evolutions that need plugs to nucleate later, recede or break (non-uniform σ only).

    Notes
    -----
    Outside plugs ``v = v₀ + a(x) t``, ``a = g + sgn(∂ₓv₀) γσ'/ρ``.  A plug ``[l, r]``
    obeys (Accel) with (PlugMass) and (FrictionForce),

    .. math:: M\\dot V = \\int_l^r \\rho g\\,dx + F(r^+) - F(l^-), \\qquad
              M = \\int_l^r \\rho\\,dx,

    and its ends follow (PsiNormal), ``v_out(l, t) = V``.  These imply that the momentum
    deficit ``D = ∫ₗʳ ρ(v_out − V) dx`` grows at the constant rate
    ``Σₑ (s_L − s_R) γσ(mₑ)`` over the extrema the plug contains (free ends included), so
    each plug state is the root of one monotone scalar equation in V.  For
    ``v₀ = U − α(x/x₀)²`` it reduces to (PlugPosition), ``l³ = 3γσx₀²t/(2ρα)``, with
    (PlugAccel) and (PlugVelocity).  See the docstring of
    :mod:`davinci_fluids.solvers.fronts`.

    Examples
    --------
    >>> from davinci_fluids.domains.channel import Channel
    >>> from davinci_fluids.model.material import DaVinciMaterial, Forcing
    >>> from davinci_fluids.model.profiles import Profile
    >>> sol = solve_fronts(DaVinciMaterial(1.0, 1.0, 0.5), Forcing(0.0), Channel(-1, 1, 50),
    ...                    Profile("1 - x**2"), [0.0, 0.1])
    >>> sol.velocity.shape
    (2, 50)
    """
    _check_supported(forcing, channel)
    initial = as_profile(initial, ("x",), "initial.velocity")
    if "t" in initial.variables:
        raise ConfigError("initial.velocity", "must be a profile in x only")
    t = _check_times(times)
    tol = float(event_tolerance)
    if not (np.isfinite(tol) and 0 < tol < 1e-3):
        raise ConfigError("run.event_tolerance", f"must be in (0, 1e-3), got {event_tolerance}")
    tracker = _Tracker(material, forcing, channel, initial, float(t[-1]), tol)
    states, events = tracker.run(t)
    centres = np.asarray(channel.centers, dtype=float)
    return tracker.reporter.solution(t, states, events, centres)
