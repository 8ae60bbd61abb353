"""Front tracking for the 1D channel: rigid plugs, an explicit outer flow, and events.

This is the paper's own method (Schwartz & Blumenfeld 2011), made general: plugs nucleate at
the extrema of the initial velocity and at free ends, move rigidly, grow, and merge.  Between
the plugs the profile is monotone and evolves explicitly.

Model (THEORY.md §3, dissipative sign and Coulomb normalisation of §2.1–2.2)

.. math::

    \\rho(x)\\,\\partial_t v = \\rho g + \\partial_x F,\\qquad
    F = c(x)\\operatorname{sgn}\\partial_x v,\\qquad c = \\gamma\\sigma_{xx}(x),

with ``sgn`` set-valued at 0 (THEORY §2.5).  ``F`` is the friction flux [Pa] and ``c`` the
traction capacity [Pa].

Outer flow
    Where ``sgn ∂ₓv = s`` is fixed, the flux is ``s c(x)``, so every streamline accelerates
    at its own constant rate: ``v_out(x, t) = v₀(x) + a(x) t`` with
    ``a = g + s c'(x)/ρ(x)`` (for uniform σ this is ``v₀ + g t``, THEORY §4.1).

Plugs
    A plug ``[l, r]`` moves rigidly at ``V(t)``.  Its mass per unit area is
    ``M = ∫ₗʳ ρ dx`` (PlugMass) and the friction on it is ``F(r+) − F(l−)``
    (FrictionForce, with the dissipative sign: ``−c(l) − c(r)`` around a maximum); so
    ``M dV/dt = ∫ₗʳ ρ g dx + F(r+) − F(l−)`` (Accel; (PlugAccel) for the paper's example).
    Its ends are where the unchanged outer profile matches the plug, ``v_out(l, t) = V(t)``,
    which moves them at ``dl/dt = (dV/dt − a(l)) / ∂ₓv_out(l, t)`` (PsiNormal, and
    (PlugVelocity) in the paper's example).

The momentum deficit: exact plug states without time integration
    Let ``D(t) = ∫ₗʳ ρ (v_out − V) dx``, the momentum the plug region has lost relative to
    the outer profile continued through it.  Because ``v_out = V`` at both ends, the moving
    ends contribute nothing, and (Accel) gives

    .. math::

        \\frac{dD}{dt} = \\int_l^r \\rho a\\,dx - M\\dot V
                      = \\sum_{e} (s_{L,e} - s_{R,e})\\, c(m_e),

    a constant: one term per extremum ``m_e`` swallowed by the plug (``+2c`` for a
    maximum, ``−2c`` for a minimum), ``−s c(a)`` / ``+s c(b)`` for a free end (where
    ``F = 0``).  So ``D(t) = Q(t)`` with ``Q`` linear in ``t``; at a merge the two
    deficits add because the closing gap has zero width.  Since ``∂D/∂V = −M < 0``, the
    plug velocity at any time is the unique root of ``D(V, t) = Q(t)`` with
    ``l(V, t)``, ``r(V, t)`` the matching points on the monotone outer pieces.  For
    ``v₀ = U − α(x/x₀)²`` this is ``(4/3) ρ α l³/x₀² = 2γσ t``, i.e. (PlugPosition) read
    with α as THEORY §2.4 says; for ``U − k|x|^m`` it gives THEORY §4.3, at a free end the
    ``t^{1/2}`` law.  No regularisation, no small starting time and no integration drift:
    the state at each output time is exact up to root finding and quadrature.  The ODEs
    (Accel) and (PsiNormal) are then evaluated from that state for the reported
    acceleration and boundary speeds (the tests integrate them independently with
    :func:`scipy.integrate.solve_ivp` and recover the same trajectory).

Events
    Two neighbouring plugs on a monotone piece of sign ``s`` are separated while
    ``s (V_right − V_left) > 0``; they touch when it vanishes (the velocities are then
    equal, so the merge conserves momentum) and merge into one plug that keeps the smaller
    id.  The merge time is bracketed by steps whose length is limited by the predicted
    closing time and located with :func:`scipy.optimize.brentq` to ``event_tolerance``
    relative in time.  A plug reaching a free end merges with the end plug (event kind
    ``"wall"``).  Periodic ends are not special: pieces and plugs wrap across ``x = a ≡ b``.

Limitations (refused with :class:`FrontTrackingUnsupported`, a :class:`ConfigError` on
``run.method``, never silently ignored)
    * body forces ``f(x, t)`` and frictional walls;
    * with a non-uniform σ: a new extremum of the outer profile (``∂ₓv_out`` changes sign
      where ``(c'/ρ)' < 0``), a receding plug end, or a plug whose internal friction
      would exceed its capacity (plug breaking) — the grid solver handles these;
    * periodic ends with ``v₀`` or σ discontinuous across the seam.
    With a uniform σ (any density) none of these can happen.  Features of ``v₀`` narrower
    than the sampling interval ``(b − a)/N`` (``N ≥ 20000``) are not resolved; ``v₀``
    should be continuous and σ, ρ smooth (σ is differentiated numerically).

References
----------
M. Schwartz and R. Blumenfeld, "Plug flow formation and growth in da Vinci fluids",
Granular Matter 13, 241–245 (2011): (PlugMass), (FrictionForce), (Accel), (PsiNormal),
(ParaProfileZero), (PlugAccel), (PlugVelocity), (PlugPosition).

Modules (one concept each)
--------------------------
``driver``
    :func:`solve_fronts` and :func:`check_supported`: input checks and the entry point.
``tracker``
    ``_Tracker``: assembles the parts of one run and marches over the output times.
``events``
    Gap indicators, step control, event location with brentq, and merges.
``states``
    Exact plug states at a time from the deficit identity (plug dynamics, (Accel)).
``outer``
    The outer flow ``v₀ + a t`` on monotone pieces, fold times, and end matching.
``integrals``
    Gauss–Legendre interval integrals, (PlugMass) and the plug deficit integral.
``plugs``
    Plug bookkeeping: initial plugs, merged plugs, deficit rates, first guesses.
``consistency``
    The refusals during a run: receding ends, breaking plugs, new extrema.
``report``
    Plug records and velocities at the cell centres, end speeds (PsiNormal).
``sampling``, ``seeds``
    The sampled v₀, the seam check, the seeds of nucleation and the sampling nodes.
``fields``
    Point evaluation of v₀, ρ, c = γσ and κ = c'/ρ with their derivatives.
``records``, ``errors``, ``numerics``
    The data records and :class:`FrontSolution`; :class:`FrontTrackingUnsupported`;
    quadrature, stencils and the Hermite root.
"""

from __future__ import annotations

from .driver import check_supported, solve_fronts
from .errors import FrontTrackingUnsupported
from .records import FrontSolution
from .sampling import MIN_SAMPLES

__all__ = [
    "MIN_SAMPLES",
    "FrontSolution",
    "FrontTrackingUnsupported",
    "check_supported",
    "solve_fronts",
]
