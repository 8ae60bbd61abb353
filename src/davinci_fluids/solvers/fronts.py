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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import brentq, minimize_scalar

from davinci_fluids.errors import ConfigError, SimulationError
from davinci_fluids.geometry.channel import Channel
from davinci_fluids.model.material import DaVinciMaterial, Forcing
from davinci_fluids.model.profiles import Profile, as_profile

__all__ = ["FrontSolution", "FrontTrackingUnsupported", "solve_fronts"]

_EPS = float(np.finfo(float).eps)
#: Minimum number of sampling intervals of v₀ on [a, b].
MIN_SAMPLES = 20000
#: Gauss–Legendre rule used on every sampling interval (exact to degree 9).
_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)
_OFFSETS = np.arange(-2.0, 3.0)
#: Relative slack for the physical-consistency checks (non-uniform σ only).
_CHECK_RTOL = 1e-7


class FrontTrackingUnsupported(ConfigError):
    """A configuration or an evolution that front tracking cannot represent exactly.

    Raised on the key ``run.method`` with advice to use the grid solver.
    """

    def __init__(self, message: str) -> None:
        super().__init__("run.method", f'{message}; use method = "grid"')


@dataclass
class FrontSolution:
    """Result of :func:`solve_fronts`.

    Attributes
    ----------
    times
        (nt,) the requested output times [s].
    x
        (nx,) cell centres of the channel [m].
    velocity
        (nt, nx) front-tracking velocity at the cell centres [m s⁻¹]: the plug velocity
        inside plugs, ``v₀ + a t`` outside.
    plugs
        One dict per plug per output time, keys ``time`` [s], ``plug_id``, ``left``,
        ``right`` [m] (in [a, b); ``left > right`` for a plug wrapped across a periodic
        seam), ``width`` [m], ``velocity`` [m s⁻¹], ``mass`` (∫ρ dx, kg m⁻²),
        ``friction_force`` (``F(r+) − F(l−)``, N m⁻²), ``acceleration`` [m s⁻²],
        ``boundary_speed_left``, ``boundary_speed_right`` [m s⁻¹].  At t = 0 a plug of zero
        width has infinite deceleration and boundary speeds (reported as ±inf).
    events
        Dicts with ``time`` [s], ``kind`` (``"nucleation"``, ``"merge"`` or ``"wall"``)
        and ``plug_ids`` (the surviving, smallest id first).
    plug_id
        (nt, nx) int: the id of the plug containing each cell centre, −1 outside plugs.
    """

    times: np.ndarray
    x: np.ndarray
    velocity: np.ndarray
    plugs: list[dict]
    events: list[dict]
    plug_id: np.ndarray


# ----------------------------------------------------------------------------------------
# Small numerical helpers
# ----------------------------------------------------------------------------------------


def _fd_weights() -> np.ndarray:
    """Weights (shift, order, k) of 5-point stencils at offsets k − 2 + shift."""
    out = np.empty((5, 3, 5))
    for i, shift in enumerate(range(-2, 3)):
        vander = np.vander(_OFFSETS + shift, 5, increasing=True).T
        for order in range(3):
            rhs = np.zeros(5)
            rhs[order] = math.factorial(order)
            out[i, order] = np.linalg.solve(vander, rhs)
    return out


_FD = _fd_weights()


def _hermite_root(x0, x1, y0, y1, d0, d1, target):
    """Root of the cubic Hermite interpolant on [x0, x1] (vectorised Newton in τ ∈ [0, 1]).

    Returns the root and the interpolant's slope there; only a first guess, which the
    caller corrects with the exact profile.
    """
    dx = x1 - x0
    dy = y1 - y0
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(dy != 0, (target - y0) / np.where(dy != 0, dy, 1.0), 0.5)
    tau = np.clip(tau, 0.0, 1.0)
    slope = dy
    for _ in range(6):
        t2 = tau * tau
        t3 = t2 * tau
        h = (
            (2 * t3 - 3 * t2 + 1) * y0
            + (t3 - 2 * t2 + tau) * dx * d0
            + (-2 * t3 + 3 * t2) * y1
            + (t3 - t2) * dx * d1
        )
        slope = (
            (6 * t2 - 6 * tau) * y0
            + (3 * t2 - 4 * tau + 1) * dx * d0
            + (-6 * t2 + 6 * tau) * y1
            + (3 * t2 - 2 * tau) * dx * d1
        )
        ok = slope * dy > 0  # a slope of the wrong sign means bad data: keep the guess
        step = np.where(ok, (h - target) / np.where(ok, slope, 1.0), 0.0)
        tau = np.clip(tau - step, 0.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        deriv = np.where(slope * dy > 0, slope, dy) / np.where(dx > 0, dx, 1.0)
    return x0 + tau * dx, deriv


# ----------------------------------------------------------------------------------------
# Fields: v₀, ρ, σ and their derivatives, with the periodic wrap
# ----------------------------------------------------------------------------------------


class _Fields:
    """Point evaluation of the initial velocity and the material fields."""

    def __init__(
        self, material: DaVinciMaterial, forcing: Forcing, channel: Channel, initial: Profile
    ) -> None:
        self.material = material
        self.initial = initial
        self.a = float(channel.a)
        self.b = float(channel.b)
        self.length = self.b - self.a
        self.periodic = bool(channel.periodic)
        self.gamma = float(material.friction)
        self.g = float(forcing.gravity)
        self.rho_uniform = bool(material.density.is_constant)  # type: ignore[union-attr]
        # c' = 0 when σ is uniform or there is no friction: then a(x) = g exactly.
        self.sigma_uniform = bool(material.normal_stress.is_constant) or self.gamma == 0  # type: ignore[union-attr]
        # σ and ρ are smooth: a wide 5-point step balances truncation and round-off.
        self.h_smooth = 1e-3 * self.length

    def wrap(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self.periodic:
            return self.a + np.mod(x - self.a, self.length)
        return np.clip(x, self.a, self.b)

    def v0(self, x) -> np.ndarray:
        return self.initial(x=self.wrap(x))

    def rho(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self.rho_uniform:
            return np.full(x.shape, float(self.material.density.spec))  # type: ignore[union-attr]
        return self.material.density_at(self.wrap(x))

    def traction(self, x) -> np.ndarray:
        """Coulomb traction capacity c = γσ_xx [Pa]."""
        x = np.asarray(x, dtype=float)
        if self.material.normal_stress.is_constant:  # type: ignore[union-attr]
            sigma = float(self.material.normal_stress.spec)  # type: ignore[union-attr]
            return np.full(x.shape, self.gamma * sigma)
        return self.gamma * self.material.normal_stress_at(self.wrap(x))

    def _shifts(self, x: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Stencil shifts that keep all five points inside [a, b] (free ends)."""
        if self.periodic:
            return np.zeros(x.shape, dtype=int)
        room_lo = np.floor((x - self.a) / h + 1e-9)
        room_hi = np.floor((self.b - x) / h + 1e-9)
        shift = np.where(room_lo < 2, 2 - room_lo, 0.0)
        shift = np.where(room_hi < 2, -(2 - room_hi), shift)
        return np.clip(shift, -2, 2).astype(int)

    def stencil(self, fun, x, h, shift=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value, first and second derivative of ``fun`` by 5-point (4th/3rd order) stencils."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        h = np.broadcast_to(np.asarray(h, dtype=float), x.shape)
        if shift is None:
            shift = self._shifts(x, h)
        shift = np.broadcast_to(np.asarray(shift, dtype=int), x.shape)
        pts = x[:, None] + h[:, None] * (_OFFSETS[None, :] + shift[:, None])
        vals = np.asarray(fun(pts.ravel()), dtype=float).reshape(pts.shape)
        w = _FD[shift + 2]  # (n, 3, 5)
        f0 = vals[np.arange(x.size), 2 - shift]
        f1 = np.einsum("nk,nk->n", w[:, 1], vals) / h
        f2 = np.einsum("nk,nk->n", w[:, 2], vals) / h**2
        return f0, f1, f2

    def kappa(self, x, derivative: bool = False):
        """κ = c'/ρ = γσ'/ρ [m s⁻²] (and κ' if asked), so that a = g + s κ."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        if self.sigma_uniform:
            zero = np.zeros(x.shape)
            return (zero, zero.copy()) if derivative else zero
        _, s1, s2 = self.stencil(self.traction, x, self.h_smooth)
        if derivative:
            if self.rho_uniform:
                r0, r1 = self.rho(x), np.zeros(x.shape)
            else:
                r0, r1, _ = self.stencil(self.rho, x, self.h_smooth)
            return s1 / r0, s2 / r0 - s1 * r1 / r0**2
        return s1 / self.rho(x)


# ----------------------------------------------------------------------------------------
# Seeds, pieces and plugs
# ----------------------------------------------------------------------------------------


@dataclass
class _Seed:
    """Where a plug nucleates at t = 0: an extremum, a plateau or a free end.

    ``p ≤ m ≤ q`` in extended coordinates (``p`` in [a, b)); ``[p, q]`` is flat at t = 0
    (``p = q = m`` for a point extremum).  ``m`` is where sgn ∂ₓv jumps from ``s_left`` to
    ``s_right`` (0 stands for a free end, where the flux vanishes).
    """

    p: float
    q: float
    m: float
    s_left: int
    s_right: int
    kind: str  # "max", "min", "step" or "end"
    c_m: float = 0.0

    @property
    def rate(self) -> float:
        """dD/dt contributed by this seed [Pa]: (s_L − s_R) c(m)."""
        return (self.s_left - self.s_right) * self.c_m


@dataclass
class _Piece:
    """A monotone stretch of the outer profile between two seeds, sampled at nodes."""

    x: np.ndarray
    v0: np.ndarray
    dv0: np.ndarray
    kappa: np.ndarray
    dkappa: np.ndarray
    s: int


@dataclass
class _Plug:
    """A plug: the consecutive seeds ``first..last`` (cyclic when periodic)."""

    id: int
    first: int
    last: int
    rate: float  # dD/dt [Pa]: the momentum deficit is Q(t) = rate·t [kg m⁻¹ s⁻¹]
    inner: float  # Σ s (c(m_{j+1}) − c(m_j)) over the swallowed seeds [Pa]
    whole: bool = False
    contact: float = math.nan
    guess_t: float = math.nan
    guess_v: float = math.nan
    guess_dv: float = math.nan


@dataclass
class _State:
    """Exact plug states at one time (arrays over ``plugs``)."""

    t: float
    plugs: list
    V: np.ndarray
    l: np.ndarray
    r: np.ndarray
    M: np.ndarray
    FL: np.ndarray
    FR: np.ndarray
    Vdot: np.ndarray
    clamped: np.ndarray


def _runs(sgn: np.ndarray) -> list[tuple[int, int, int]]:
    """Runs of equal sign: (sign, first interval, last interval)."""
    change = np.flatnonzero(np.diff(sgn)) + 1
    starts = np.r_[0, change]
    ends = np.r_[change, sgn.size] - 1
    return [(int(sgn[s]), int(s), int(e)) for s, e in zip(starts, ends, strict=True)]


# ----------------------------------------------------------------------------------------
# The tracker
# ----------------------------------------------------------------------------------------


class _Tracker:
    def __init__(
        self,
        material: DaVinciMaterial,
        forcing: Forcing,
        channel: Channel,
        initial: Profile,
        t_end: float,
        event_tolerance: float,
    ) -> None:
        f = self.f = _Fields(material, forcing, channel, initial)
        self.channel = channel
        self.tol = max(float(event_tolerance), 4 * _EPS)
        self.t_end = float(t_end)
        a, b, length = f.a, f.b, f.length
        # Sampling: an even multiple of the cells, so that every cell centre is a node.
        k = max(2, 2 * math.ceil(MIN_SAMPLES / (2 * channel.cells)))
        n = k * channel.cells
        self.h = length / n
        xs = a + self.h * np.arange(n + 1)
        xs[-1] = b
        vs = f.v0(xs)
        self.v_ref = float(np.mean(vs))
        self.v_range = float(np.ptp(vs))
        self.v_scale = float(np.max(np.abs(vs))) + self.v_range
        if f.periodic:
            # Evaluate the raw profiles at both ends (the wrapped ones would agree trivially).
            ends = np.array([a, b])
            raw = initial(x=ends)
            seam = abs(raw[1] - raw[0])
            if seam > 1e-9 * self.v_scale + 1e-300:
                raise FrontTrackingUnsupported(
                    f"the initial velocity jumps by {seam:.3g} m/s across the periodic seam "
                    f"x = {a:g} ≡ {b:g}; front tracking needs a continuous v0"
                )
            sig = material.normal_stress_at(ends)
            if abs(sig[1] - sig[0]) > 1e-9 * max(abs(sig[0]), 1e-300):
                raise FrontTrackingUnsupported(
                    "the normal stress is discontinuous across the periodic seam"
                )
        self.seeds = self._find_seeds(xs, vs)
        for seed in self.seeds:
            seed.c_m = float(f.traction(np.array([seed.m]))[0])
        self._build_nodes(xs)
        self._build_pieces()
        self._build_cumulative()
        self._build_fold_times()
        self.rho_max = float(np.max(self.rho_n))
        self.c_max = float(np.max(self.c_n)) if self.c_n.size else 0.0
        self.kappa_max = float(np.max(np.abs(self.kappa_n))) if self.kappa_n.size else 0.0
        self._piece_cache: tuple[float, list] | None = None

    # ---------------------------------------------------------------- initial analysis

    def _find_seeds(self, xs: np.ndarray, vs: np.ndarray) -> list[_Seed]:
        """Extrema, plateaus and free ends of v₀ from the signs of sampled differences.

        A difference counts as zero (flat) when it is below the round-off of the two
        values; a run of flat intervals is a plateau, which is a plug at t = 0.
        """
        f = self.f
        n = xs.size - 1
        if f.periodic:
            v = vs[:-1]
            dv = np.roll(v, -1) - v
            mag = np.abs(v) + np.abs(np.roll(v, -1))
        else:
            dv = np.diff(vs)
            mag = np.abs(vs[:-1]) + np.abs(vs[1:])
        flat = np.abs(dv) <= 8 * _EPS * mag + 4 * _EPS * self.v_range
        sgn = np.where(flat, 0, np.sign(dv)).astype(int)
        if np.all(sgn == 0):
            return []  # a uniform v0: the whole channel is one plug
        if f.periodic:
            starts = np.flatnonzero((sgn != 0) & (sgn != np.roll(sgn, 1)))
            if starts.size == 0:
                raise FrontTrackingUnsupported("v0 is monotone around the periodic channel")
            i0 = int(starts[0])
            sgn = np.roll(sgn, -i0)
        else:
            i0 = 0
        a, b = f.a, f.b

        def pos(j: int) -> float:
            if f.periodic:
                return a + (j + i0) * self.h
            return float(xs[j])

        runs = _runs(sgn)
        seeds: list[_Seed] = []
        cyclic = f.periodic
        if cyclic:
            lo_k, hi_k = 0, len(runs) - 1
        else:
            if runs[0][0] == 0:
                seeds.append(_Seed(a, pos(runs[0][2] + 1), a, 0, runs[1][0], "end"))
                lo_k = 1
            else:
                seeds.append(_Seed(a, a, a, 0, runs[0][0], "end"))
                lo_k = 0
            if runs[-1][0] == 0:
                right = _Seed(pos(runs[-1][1]), b, b, runs[-2][0], 0, "end")
                hi_k = len(runs) - 2
            else:
                right = _Seed(b, b, b, runs[-1][0], 0, "end")
                hi_k = len(runs) - 1
        nr = len(runs)
        for kk in range(lo_k, hi_k + 1):
            sign, s0, e0 = runs[kk]
            if sign == 0:
                before = runs[(kk - 1) % nr][0]
                after = runs[(kk + 1) % nr][0]
                width = e0 - s0 + 1
                if before != after:
                    kind = "max" if before > 0 else "min"
                    if width <= 2:  # a sampled extremum that happens to look flat
                        m = self._refine_extremum(pos(s0 - 1), pos(e0 + 2), before)
                        seeds.append(_Seed(m, m, m, before, after, kind))
                    else:
                        p, q = pos(s0), pos(e0 + 1)
                        seeds.append(_Seed(p, q, 0.5 * (p + q), before, after, kind))
                elif width >= 2:  # a terrace inside a monotone stretch
                    p, q = pos(s0), pos(e0 + 1)
                    seeds.append(_Seed(p, q, 0.5 * (p + q), before, after, "step"))
                continue
            if not cyclic and kk == hi_k:
                break
            nxt_sign, nxt_start, _ = runs[(kk + 1) % nr]
            if nxt_sign != 0:
                j = nxt_start + (n if kk == nr - 1 else 0)
                kind = "max" if sign > 0 else "min"
                m = self._refine_extremum(pos(j - 1), pos(j + 1), sign)
                seeds.append(_Seed(m, m, m, sign, nxt_sign, kind))
        if cyclic:
            for seed in seeds:
                shift = math.floor((seed.p - a) / f.length) * f.length
                seed.p, seed.m, seed.q = seed.p - shift, seed.m - shift, seed.q - shift
            seeds.sort(key=lambda s: s.p)
        else:
            seeds.append(right)
        for s0_, s1_ in zip(seeds, seeds[1:] + (seeds[:1] if cyclic else []), strict=False):
            if s0_.s_right != s1_.s_left:  # pragma: no cover - guards the bookkeeping
                raise SimulationError("inconsistent monotone pieces between plug seeds")
        return seeds

    def _refine_extremum(self, lo: float, hi: float, s_left: int) -> float:
        """Locate an extremum bracketed by samples (brentq on a central difference)."""
        f = self.f
        hd = 1e-3 * self.h
        if not f.periodic:
            lo, hi = max(lo, f.a + 2 * hd), min(hi, f.b - 2 * hd)

        def slope(x: float) -> float:
            v = f.v0(np.array([x - hd, x + hd]))
            return s_left * float(v[1] - v[0])

        d_lo, d_hi = slope(lo), slope(hi)
        if d_lo > 0 > d_hi:
            return float(brentq(slope, lo, hi, xtol=4 * _EPS * f.length, rtol=4 * _EPS))
        res = minimize_scalar(
            lambda x: -s_left * float(f.v0(np.array([x]))[0]),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-9 * self.h},
        )
        return float(res.x)

    def _build_nodes(self, xs: np.ndarray) -> None:
        """Sampling nodes = uniform grid ∪ seed points, so no kink of v₀ lies inside."""
        f = self.f
        pts = np.array([f.wrap(z) for s in self.seeds for z in (s.p, s.q, s.m)], dtype=float)
        if f.periodic:
            pts = pts[pts < f.b]
        keep = np.ones(xs.size, dtype=bool)
        if pts.size:
            # Drop grid nodes that (nearly) coincide with a seed point: the seed point wins.
            j = np.clip(np.searchsorted(xs, pts), 1, xs.size - 1)
            for idx in (j - 1, j):
                keep[idx[np.abs(xs[idx] - pts) < 1e-6 * self.h]] = False
            keep[0] = keep[-1] = True  # a and b stay nodes
        nodes = np.unique(np.concatenate([xs[keep], pts]))
        self.nodes = nodes
        self.v0_n = f.v0(nodes)
        self.rho_n = f.rho(nodes)
        self.c_n = f.traction(nodes)
        _, self.dv0_n, _ = f.stencil(f.v0, nodes, 1e-2 * self.h)
        self.kappa_n, self.dkappa_n = f.kappa(nodes, derivative=True)

    def _build_pieces(self) -> None:
        f = self.f
        seeds = self.seeds
        ns = len(seeds)
        self.pieces: list[_Piece] = []
        if ns == 0:
            return
        npieces = ns if f.periodic else ns - 1
        base = slice(0, -1) if f.periodic else slice(None)
        xn = self.nodes[base]
        if f.periodic:  # three periods cover every piece, including one that crosses b
            reps = 3
            xe = np.concatenate([xn + k * f.length for k in range(reps)])
            tile = lambda arr: np.tile(arr[base], reps)  # noqa: E731
        else:
            xe = xn
            tile = lambda arr: arr  # noqa: E731
        v0e, dv0e = tile(self.v0_n), tile(self.dv0_n)
        ke, dke = tile(self.kappa_n), tile(self.dkappa_n)
        margin = 1e-6 * self.h
        for e in range(npieces):
            x0 = seeds[e].q
            x1 = seeds[(e + 1) % ns].p + (f.length if e == ns - 1 and f.periodic else 0.0)
            s = seeds[e].s_right
            inside = (xe > x0 + margin) & (xe < x1 - margin)
            ends = np.array([x0, x1])
            span = max(x1 - x0, 1e-300)
            hd = min(1e-2 * self.h, span / 8)
            _, d_start, _ = f.stencil(f.v0, ends[:1], hd, shift=2)
            _, d_end, _ = f.stencil(f.v0, ends[1:], hd, shift=-2)
            k_end, dk_end = f.kappa(ends, derivative=True)
            self.pieces.append(
                _Piece(
                    x=np.concatenate([[x0], xe[inside], [x1]]),
                    v0=np.concatenate([f.v0(ends[:1]), v0e[inside], f.v0(ends[1:])]),
                    dv0=np.concatenate([d_start, dv0e[inside], d_end]),
                    kappa=np.concatenate([k_end[:1], ke[inside], k_end[1:]]),
                    dkappa=np.concatenate([dk_end[:1], dke[inside], dk_end[1:]]),
                    s=s,
                )
            )

    def _build_cumulative(self) -> None:
        """∫ρ dx and ∫ρ(v₀ − v_ref) dx on each sampling interval (Gauss–Legendre).

        The running mass serves the breaking check only: plug integrals are summed afresh
        over their own intervals (see :meth:`_plug_integrals`), because a difference of two
        running sums carries the round-off of every term before them.
        """
        f = self.f
        x = self.nodes
        half = 0.5 * np.diff(x)
        mid = 0.5 * (x[1:] + x[:-1])
        pts = mid[:, None] + half[:, None] * _GL_X[None, :]
        v = f.v0(pts.ravel()).reshape(pts.shape)
        r = f.rho(pts.ravel()).reshape(pts.shape)
        self.I_rho = half * (r @ _GL_W)
        self.I_mom = half * ((r * (v - self.v_ref)) @ _GL_W)
        self.C_rho = np.r_[0.0, np.cumsum(self.I_rho)]
        self.M_total = math.fsum(self.I_rho)
        self.P_total = math.fsum(self.I_mom)

    def _build_fold_times(self) -> None:
        """When the outer slope would change sign: s ∂ₓv_out = |v₀'| + κ' t (σ non-uniform)."""
        self.fold_t = np.full(self.nodes.size, np.inf)
        self.fold_schedule: list[float] = []
        if self.f.sigma_uniform or not self.pieces:
            return
        sign = self._sign_at(self.nodes)
        with np.errstate(divide="ignore", invalid="ignore"):
            tf = np.where(self.dkappa_n < 0, np.abs(self.dv0_n) / -self.dkappa_n, np.inf)
        tf[sign == 0] = np.inf
        self.fold_t = tf
        # Local minima of the fold time are where new extrema would first appear: the run
        # stops there to check whether the point is still outside every plug.
        interior = tf[1:-1]
        is_min = (interior <= tf[:-2]) & (interior <= tf[2:]) & np.isfinite(interior)
        times = np.unique(interior[is_min])
        self.fold_schedule = [float(t) for t in times if 0 < t <= self.t_end]

    def _sign_at(self, x: np.ndarray) -> np.ndarray:
        """sgn ∂ₓv used by the outer profile at base positions x (0 at unresolved spots)."""
        f = self.f
        x = np.asarray(x, dtype=float)
        out = np.zeros(x.shape, dtype=int)
        shifts = (-f.length, 0.0, f.length) if f.periodic else (0.0,)
        for piece in self.pieces:
            for sh in shifts:
                out[(x + sh >= piece.x[0]) & (x + sh <= piece.x[-1])] = piece.s
        for seed in self.seeds:
            for sh in shifts:
                y = x + sh
                out[(y >= seed.p) & (y < seed.m)] = seed.s_left
                out[(y >= seed.m) & (y <= seed.q)] = seed.s_right
        return out

    # ---------------------------------------------------------------- plugs and pieces

    def initial_plugs(self) -> list[_Plug]:
        if not self.seeds:
            return [_Plug(0, 0, -1, 0.0, 0.0, whole=True, contact=self.f.a)]
        return [_Plug(i, i, i, s.rate, 0.0) for i, s in enumerate(self.seeds)]

    def is_end(self, plug: _Plug) -> bool:
        if self.f.periodic or plug.whole:
            return False
        return plug.first == 0 or plug.last == len(self.seeds) - 1

    def merged(self, left: _Plug, right: _Plug) -> _Plug:
        ns = len(self.seeds)
        s_mid = self.seeds[left.last].s_right
        link = s_mid * (self.seeds[right.first].c_m - self.seeds[left.last].c_m)
        plug = _Plug(
            min(left.id, right.id),
            left.first,
            right.last,
            left.rate + right.rate,
            left.inner + link + right.inner,
        )
        if not self.f.periodic and plug.first == 0 and plug.last == ns - 1:
            plug.whole = True
        return plug

    def _piece_values(self, t: float) -> list[tuple[np.ndarray, np.ndarray]]:
        """v_out and ∂ₓv_out at the nodes of every piece at time t (cached)."""
        if self._piece_cache is not None and self._piece_cache[0] == t:
            return self._piece_cache[1]
        g = self.f.g
        vals = [(p.v0 + (g + p.s * p.kappa) * t, p.dv0 + p.s * p.dkappa * t) for p in self.pieces]
        self._piece_cache = (t, vals)
        return vals

    def _vout(self, x: np.ndarray, s: np.ndarray, t: float) -> np.ndarray:
        """Exact outer profile v₀(x) + (g + s κ(x)) t."""
        out = self.f.v0(x) + self.f.g * t
        if not self.f.sigma_uniform and t != 0:
            out = out + s * self.f.kappa(x) * t
        return out

    def _roots(self, t: float, piece_ids: np.ndarray, target: np.ndarray):
        """Where the outer profile on each piece equals ``target``.

        Sampled values bracket the root in one sampling interval, a cubic Hermite guess
        follows, and Newton steps on the exact profile (bisection-safeguarded) finish.
        Returns the roots (piece coordinates) and −1/0/+1 where the value lies below, in or
        above the piece's range (then the root is clamped to the piece end).
        """
        n = piece_ids.size
        pv = self._piece_values(t)
        x0 = np.empty(n)
        x1 = np.empty(n)
        y0 = np.empty(n)
        y1 = np.empty(n)
        d0 = np.empty(n)
        d1 = np.empty(n)
        s = np.empty(n)
        clamp = np.zeros(n, dtype=int)
        for i in range(n):
            piece = self.pieces[piece_ids[i]]
            vals, ders = pv[piece_ids[i]]
            sv = piece.s * vals
            tv = piece.s * target[i]
            s[i] = piece.s
            if tv <= sv[0] or tv >= sv[-1]:
                at = 0 if tv <= sv[0] else -1
                clamp[i] = -1 if tv < sv[0] else (1 if tv > sv[-1] else 0)
                x0[i] = x1[i] = piece.x[at]
                y0[i] = y1[i] = vals[at]
                d0[i] = d1[i] = ders[at]
                continue
            j = int(np.clip(np.searchsorted(sv, tv, side="right") - 1, 0, sv.size - 2))
            x0[i], x1[i] = piece.x[j], piece.x[j + 1]
            y0[i], y1[i] = vals[j], vals[j + 1]
            d0[i], d1[i] = ders[j], ders[j + 1]
        x, deriv = _hermite_root(x0, x1, y0, y1, d0, d1, target)
        lo, hi = x0.copy(), x1.copy()
        active = (x1 > x0) & (clamp == 0)
        for _ in range(30):
            if not active.any():
                break
            idx = np.flatnonzero(active)
            fx = self._vout(x[idx], s[idx], t) - target[idx]
            right = s[idx] * fx < 0  # the root lies towards larger v_out, i.e. ahead
            lo[idx] = np.where(right, x[idx], lo[idx])
            hi[idx] = np.where(right, hi[idx], x[idx])
            d = deriv[idx]
            ok = (d * s[idx] > 0) & np.isfinite(d)
            xn = np.where(ok, x[idx] - fx / np.where(ok, d, 1.0), 0.5 * (lo[idx] + hi[idx]))
            out = (xn < lo[idx]) | (xn > hi[idx])
            xn = np.where(out, 0.5 * (lo[idx] + hi[idx]), xn)
            step = np.abs(xn - x[idx])
            x[idx] = xn
            # A Newton correction this small leaves an error far below round-off.
            done = (fx == 0) | ((step <= 1e-8 * self.h) & ~out)
            done |= (hi[idx] - lo[idx]) <= 4 * _EPS * (np.abs(x[idx]) + self.f.length)
            active[idx[done]] = False
        return x, clamp

    def _mass_to(self, x: np.ndarray) -> np.ndarray:
        """∫ₐˣ ρ dx at extended positions x (running sum plus a partial interval)."""
        f = self.f
        x = np.asarray(x, dtype=float)
        if f.periodic:
            k = np.floor((x - f.a) / f.length)
            xr = x - k * f.length
        else:
            k = np.zeros(x.shape)
            xr = np.clip(x, f.a, f.b)
        nodes = self.nodes
        j = np.clip(np.searchsorted(nodes, xr, side="right") - 1, 0, nodes.size - 2)
        half = 0.5 * (xr - nodes[j])
        pts = (nodes[j] + half)[:, None] + half[:, None] * _GL_X[None, :]
        r = f.rho(pts.ravel()).reshape(pts.shape)
        return k * self.M_total + self.C_rho[j] + half * (r @ _GL_W)

    def _plug_integrals(self, l: np.ndarray, r: np.ndarray, V: np.ndarray):
        """(M, ∫ₗʳ ρ (v₀ − V) dx) for plugs [l, r] (extended coordinates).

        Whole sampling intervals use their stored Gauss–Legendre integrals (pairwise
        summed, with V subtracted interval by interval, so nothing large cancels); the two
        partial intervals at the ends get their own Gauss–Legendre rule.
        """
        f = self.f
        nodes = self.nodes
        nint = nodes.size - 1
        l = np.asarray(l, dtype=float)
        r = np.asarray(r, dtype=float)

        def locate(x):
            if f.periodic:
                k = np.floor((x - f.a) / f.length)
                xr = x - k * f.length
            else:
                k = np.zeros(x.shape)
                xr = np.clip(x, f.a, f.b)
            j = np.clip(np.searchsorted(nodes, xr, side="right") - 1, 0, nint - 1)
            return (k * nint + j).astype(np.int64), j, xr

        Jl, jl, xl = locate(l)
        Jr, jr, xr = locate(r)
        same = Jl >= Jr
        b1 = np.where(same, r, l + (nodes[jl + 1] - xl))
        a2 = np.where(same, r, r - (xr - nodes[jr]))
        seg_a = np.concatenate([l, a2])
        seg_b = np.concatenate([b1, r])
        half = 0.5 * (seg_b - seg_a)
        pts = (seg_a + half)[:, None] + half[:, None] * _GL_X[None, :]
        v = f.v0(pts.ravel()).reshape(pts.shape)
        rho = f.rho(pts.ravel()).reshape(pts.shape)
        Vs = np.concatenate([V, V])
        part_r = half * (rho @ _GL_W)
        part_d = half * ((rho * (v - Vs[:, None])) @ _GL_W)
        n = l.size
        mass = part_r[:n] + part_r[n:]
        defi = part_d[:n] + part_d[n:]
        for i in range(n):
            if Jr[i] - Jl[i] < 2:
                continue
            js = np.arange(Jl[i] + 1, Jr[i]) % nint
            ir = self.I_rho[js]
            mass[i] += np.sum(ir)
            defi[i] += np.sum(self.I_mom[js] - (V[i] - self.v_ref) * ir)
        return mass, defi

    # ---------------------------------------------------------------- exact plug states

    def solve(self, t: float, plugs: list[_Plug]) -> _State:
        """Plug velocities and ends at time t from the deficit identity D(V, t) = Q(t)."""
        f = self.f
        n = len(plugs)
        V = np.zeros(n)
        l = np.zeros(n)
        r = np.zeros(n)
        M = np.zeros(n)
        FL = np.zeros(n)
        FR = np.zeros(n)
        clamped = np.zeros(n, dtype=bool)
        ns = len(self.seeds)
        part = [i for i, p in enumerate(plugs) if not p.whole]
        for i, p in enumerate(plugs):
            if p.whole:
                # ∫ρ v_out over the channel minus the deficit, divided by the total mass.
                sc = self._whole_inner() if ns else 0.0
                mom = self.P_total + self.v_ref * self.M_total + t * (f.g * self.M_total + sc)
                V[i] = (mom - p.rate * t) / self.M_total
                M[i] = self.M_total
                l[i], r[i] = (p.contact, p.contact + f.length) if f.periodic else (f.a, f.b)
        if part:
            self._solve_partial(t, [plugs[i] for i in part], part, V, l, r, M, FL, FR, clamped)
        with np.errstate(divide="ignore", invalid="ignore"):
            force = FR - FL
            Vdot = np.where(M > 0, f.g + force / np.where(M > 0, M, 1.0), f.g)
            Vdot = np.where((M <= 0) & (force != 0), np.sign(force) * np.inf, Vdot)
        return _State(t, list(plugs), V, l, r, M, FL, FR, Vdot, clamped)

    def _whole_inner(self) -> float:
        seeds = self.seeds
        ns = len(seeds)
        total = 0.0
        for j in range(ns if self.f.periodic else ns - 1):
            nxt = seeds[(j + 1) % ns]
            total += seeds[j].s_right * (nxt.c_m - seeds[j].c_m)
        return total

    def _solve_partial(self, t, plugs, where, V, l, r, M, FL, FR, clamped) -> None:
        f = self.f
        seeds = self.seeds
        ns = len(seeds)
        n = len(plugs)
        has_l = np.array([not (not f.periodic and p.first == 0) for p in plugs])
        has_r = np.array([not (not f.periodic and p.last == ns - 1) for p in plugs])
        lp = np.array([(p.first - 1) % ns for p in plugs])
        rp = np.array([p.last for p in plugs])
        lshift = np.array([-f.length if (f.periodic and p.first == 0) else 0.0 for p in plugs])
        rshift = np.array([f.length if (f.periodic and p.last < p.first) else 0.0 for p in plugs])
        sl = np.array([seeds[p.first].s_left for p in plugs], dtype=float)
        sr = np.array([seeds[p.last].s_right for p in plugs], dtype=float)
        cmf = np.array([seeds[p.first].c_m for p in plugs])
        cml = np.array([seeds[p.last].c_m for p in plugs])
        inner = np.array([p.inner for p in plugs])
        Q = np.array([p.rate for p in plugs]) * t
        where = np.asarray(where)

        if t == 0:  # the seeds themselves: D = 0 at the flat value
            for k, p in enumerate(plugs):
                i = where[k]
                if p.first != p.last:  # pragma: no cover - merges happen at t > 0
                    raise SimulationError("merged plug at t = 0")
                seed = seeds[p.first]
                l[i], r[i] = seed.p, seed.q
                V[i] = float(f.v0(np.array([seed.m]))[0])
            M[where], _ = self._plug_integrals(l[where], r[where], V[where])
            cl, cr = f.traction(l[where]), f.traction(r[where])
            FL[where] = sl * cl
            FR[where] = sr * cr
            return

        pv = self._piece_values(t)
        lo = np.full(n, -np.inf)
        hi = np.full(n, np.inf)
        for k in range(n):
            for has, pid in ((has_l[k], lp[k]), (has_r[k], rp[k])):
                if has:
                    vals = pv[pid][0]
                    lo[k] = max(lo[k], min(vals[0], vals[-1]))
                    hi[k] = min(hi[k], max(vals[0], vals[-1]))
        if np.any(lo > hi + 1e-12 * self.v_scale):
            k = int(np.flatnonzero(lo > hi)[0])
            raise FrontTrackingUnsupported(
                f"plug {plugs[k].id} lost contact with the outer profile at t = {t:.6g} s "
                "(its ends receded)"
            )
        hi = np.maximum(hi, lo)
        guess = np.array(
            [
                p.guess_v + (p.guess_dv if np.isfinite(p.guess_dv) else 0.0) * (t - p.guess_t)
                for p in plugs
            ]
        )
        wide = np.where(Q >= 0, lo, hi)  # Newton converges monotonically from the wide side
        Vk = np.where(np.isfinite(guess), np.clip(guess, lo, hi), wide)
        t_scale = abs(f.g) * t + self.kappa_max * t
        tol_d = (
            2 * _EPS * (self.rho_max * f.length * (self.v_scale + t_scale) + np.abs(Q) + 1e-300)
        )
        tol_v = 4 * _EPS * (np.abs(Vk) + self.v_scale + t_scale)
        active = np.ones(n, dtype=bool)
        final = np.zeros(n, dtype=bool)
        lk = np.where(has_l, 0.0, f.a)
        rk = np.where(has_r, 0.0, f.b)
        Mk = np.zeros(n)
        Dk = np.zeros(n)
        cl = np.zeros(n)
        cr = np.zeros(n)
        for _ in range(200):
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            il = idx[has_l[idx]]
            ir = idx[has_r[idx]]
            if il.size:
                xl, _ = self._roots(t, lp[il], Vk[il])
                lk[il] = xl + lshift[il]
            if ir.size:
                xr, _ = self._roots(t, rp[ir], Vk[ir])
                rk[ir] = xr + rshift[ir]
            Mk[idx], dev = self._plug_integrals(lk[idx], rk[idx], Vk[idx])
            cl[idx] = np.where(has_l[idx], f.traction(lk[idx]), 0.0)
            cr[idx] = np.where(has_r[idx], f.traction(rk[idx]), 0.0)
            # ∫ρ a = g M + Σ s Δc along the plug (a jumps where sgn ∂ₓv does).
            sc = sl[idx] * (cmf[idx] - cl[idx]) + inner[idx] + sr[idx] * (cr[idx] - cml[idx])
            Dk[idx] = dev + t * (f.g * Mk[idx] + sc)
            F = Dk[idx] - Q[idx]
            conv = (np.abs(F) <= tol_d[idx]) | final[idx]
            # F = D − Q decreases with V (∂D/∂V = −M): bracket, then safeguarded Newton.
            lo[idx] = np.where(F > 0, Vk[idx], lo[idx])
            hi[idx] = np.where(F < 0, Vk[idx], hi[idx])
            with np.errstate(divide="ignore", invalid="ignore"):
                Vn = Vk[idx] + F / Mk[idx]
            bad = ~np.isfinite(Vn) | (Vn <= lo[idx]) | (Vn >= hi[idx])
            Vn = np.where(bad, 0.5 * (lo[idx] + hi[idx]), Vn)
            tiny = np.abs(Vn - Vk[idx]) <= tol_v[idx]
            narrow = (hi[idx] - lo[idx]) <= tol_v[idx]
            upd = ~conv
            Vk[idx[upd]] = Vn[upd]
            final[idx[upd & (tiny | narrow)]] = True
            active[idx[conv]] = False
        if active.any():  # pragma: no cover - the bracket halves at worst
            raise SimulationError(f"plug velocity iteration did not converge at t = {t:.6g}")
        # A residual left means V sits at the end of its range: the root lies beyond it.
        clamp_any = np.abs(Dk - Q) > 1e3 * tol_d
        V[where] = Vk
        l[where] = lk
        r[where] = rk
        M[where] = Mk
        FL[where] = sl * cl
        FR[where] = sr * cr
        clamped[where] = clamp_any

    # ---------------------------------------------------------------- time marching

    def gaps(self, st: _State) -> tuple[np.ndarray, np.ndarray]:
        """Gap indicators s (V_right − V_left) > 0 and their rates, gap k right of plug k."""
        n = len(st.plugs)
        if n == 1 and st.plugs[0].whole:
            return np.zeros(0), np.zeros(0)
        count = n if self.f.periodic else n - 1
        G = np.empty(count)
        Gd = np.empty(count)
        for k in range(count):
            j = (k + 1) % n
            s = self.pieces[st.plugs[k].last].s
            G[k] = s * (st.V[j] - st.V[k])
            Gd[k] = s * (st.Vdot[j] - st.Vdot[k])
        return G, Gd

    def remember(self, st: _State) -> None:
        for i, p in enumerate(st.plugs):
            p.guess_t, p.guess_v = st.t, float(st.V[i])
            p.guess_dv = float(st.Vdot[i]) if np.isfinite(st.Vdot[i]) else math.nan

    def run(self, times: np.ndarray) -> tuple[list[_State], list[dict]]:
        plugs = self.initial_plugs()
        events = [{"time": 0.0, "kind": "nucleation", "plug_ids": [p.id]} for p in plugs]
        st = self.solve(0.0, plugs)
        self.remember(st)
        t_cur = 0.0
        self.dt_max = self.t_end / 32 if self.t_end > 0 else 0.0
        states = []
        for t_out in times:
            while t_cur < t_out:
                t_cur, st, plugs = self._advance(t_cur, st, plugs, float(t_out), events)
            states.append(st)
        return states, events

    def _step(self, t0: float, st: _State) -> float:
        if t0 <= 0:
            return 1e-6 * self.t_end
        dt = min(t0, self.dt_max)  # at most doubling: plugs grow like t^(1/3)
        G, Gd = self.gaps(st)
        closing = (Gd < 0) & (G > 0)
        if closing.any():
            # 1.5 × the linear prediction: a quadratic G cannot close and reopen unseen.
            dt = min(dt, float(np.min(1.5 * G[closing] / -Gd[closing])))
        return max(dt, self.tol * t0)

    def _advance(self, t0, st0, plugs, t_out, events):
        t1 = min(t_out, t0 + self._step(t0, st0))
        for tf in self.fold_schedule:
            if t0 < tf * (1 + 1e-9) < t1:
                t1 = tf * (1 + 1e-9)
                break
        st1 = self.solve(t1, plugs)
        G1, _ = self.gaps(st1)
        closing = np.flatnonzero(G1 <= 0)
        if closing.size == 0:
            self._check(st1, t1)
            self.remember(st1)
            return t1, st1, plugs
        n = len(plugs)
        found = []
        for k in closing:
            pair = [plugs[k], plugs[(k + 1) % n]]
            s = self.pieces[plugs[k].last].s

            def gap(t: float, pair=pair, s=s) -> float:
                sub = self.solve(t, pair)
                return s * float(sub.V[1] - sub.V[0])

            if gap(t0) <= 0:  # pragma: no cover - closed gaps are merged when found
                te = t0
            else:
                te = brentq(gap, t0, t1, xtol=1e-300, rtol=self.tol, maxiter=200)
            found.append((te, k))
        t_e = min(te for te, _ in found)
        group = [k for te, k in found if te <= t_e * (1 + 4 * self.tol)]
        plugs = self._merge(plugs, group, t_e, events, self.solve(t_e, plugs))
        st = self.solve(t_e, plugs)
        # Gaps that closed at the same instant (within the tolerance) merge now too.
        while True:
            G, _ = self.gaps(st)
            again = np.flatnonzero(G <= 0)
            if again.size == 0:
                break
            plugs = self._merge(plugs, list(again), t_e, events, st)
            st = self.solve(t_e, plugs)
        self._check(st, t_e)
        self.remember(st)
        return t_e, st, plugs

    def _merge(self, plugs, gap_ids, t_e, events, st):
        n = len(plugs)
        pairs = [(plugs[k].id, plugs[(k + 1) % n].id) for k in gap_ids]
        vel = {p.id: float(st.V[i]) for i, p in enumerate(st.plugs)}
        ends = {p.id: float(st.r[i]) for i, p in enumerate(st.plugs)}
        plugs = list(plugs)
        alias = {p.id: p.id for p in plugs}

        def find(pid: int) -> int:
            while alias[pid] != pid:
                pid = alias[pid]
            return pid

        for left_id, right_id in pairs:
            li, ri = find(left_id), find(right_id)
            if li == ri:
                continue  # the second gap of the last two plugs of a periodic channel
            pos = {p.id: i for i, p in enumerate(plugs)}
            left, right = plugs[pos[li]], plugs[pos[ri]]
            new = self.merged(left, right)
            kind = "wall" if (self.is_end(left) or self.is_end(right)) else "merge"
            # Velocities are equal at contact: either is a good first guess.
            new.guess_t, new.guess_v = t_e, vel.get(left_id, vel.get(right_id, math.nan))
            if self.f.periodic and len(plugs) == 2:
                new.whole = True
                new.contact = float(self.f.wrap(ends.get(left_id, self.f.a)))
            alias[li] = alias[ri] = new.id
            alias[new.id] = new.id
            i_left, i_right = pos[li], pos[ri]
            if i_right == 0:  # merging across the wrap: the new plug leads the list
                plugs = [new] + plugs[1:i_left]
            else:
                plugs = plugs[:i_left] + [new] + plugs[i_right + 1 :]
            events.append(
                {"time": float(t_e), "kind": kind, "plug_ids": sorted({left.id, right.id})}
            )
        return plugs

    # ---------------------------------------------------------------- consistency checks

    def _check(self, st: _State, t: float) -> None:
        """Refuse evolutions front tracking cannot follow (only possible for non-uniform σ)."""
        if np.any(st.clamped):
            i = int(np.flatnonzero(st.clamped)[0])
            raise SimulationError(
                f"plug {st.plugs[i].id} has no consistent state at t = {t:.6g} s (a missed "
                "event); report this with the configuration"
            )
        if self.f.sigma_uniform:
            return
        f = self.f
        ns = len(self.seeds)
        inside = np.zeros(self.nodes.size, dtype=bool)
        for i, p in enumerate(st.plugs):
            if p.whole:
                inside[:] = True
                continue
            lo, hi = st.l[i], st.r[i]
            scale = abs(f.g) + self.kappa_max + abs(st.FR[i] - st.FL[i]) / max(st.M[i], 1e-300)
            tol = _CHECK_RTOL * scale
            for side, x, s in (
                ("left", lo, self.seeds[p.first].s_left),
                ("right", hi, self.seeds[p.last].s_right),
            ):
                free = not f.periodic and (
                    (side == "left" and p.first == 0) or (side == "right" and p.last == ns - 1)
                )
                if free or st.M[i] <= 0:
                    continue
                acc = f.g + s * float(f.kappa(np.array([x]))[0])
                growth = s * (st.Vdot[i] - acc) * (1 if side == "left" else -1)
                if growth > tol:
                    raise FrontTrackingUnsupported(
                        f"the {side} end of plug {p.id} would recede at t = {t:.6g} s "
                        f"(x = {float(f.wrap(x)):.6g} m), which front tracking does not "
                        "follow (non-uniform normal stress)"
                    )
            # Inside the plug the friction flux F(x) = F(l) + (V' − g) ∫ₗˣρ must fit |F| ≤ c.
            xs = self.nodes
            for sh in (-f.length, 0.0, f.length) if f.periodic else (0.0,):
                y = xs + sh
                mask = (y >= lo) & (y <= hi)  # closed: a free end is a plug edge
                if not mask.any():
                    continue
                inside |= mask
                Rl = self._mass_to(np.array([lo]))
                Ry = self.C_rho[mask] + (sh / f.length) * self.M_total
                flux = st.FL[i] + (st.Vdot[i] - f.g) * (Ry - Rl[0])
                excess = np.abs(flux) - self.c_n[mask] * (1 + _CHECK_RTOL) - 1e-12 * self.c_max
                if np.any(excess > 0):
                    xb = float(y[mask][int(np.argmax(excess))])
                    raise FrontTrackingUnsupported(
                        f"plug {p.id} would break at t = {t:.6g} s (internal friction exceeds "
                        f"the Coulomb capacity at x = {float(f.wrap(xb)):.6g} m)"
                    )
        folded = (~inside) & (self.fold_t <= t)
        if np.any(folded):
            j = int(np.flatnonzero(folded)[np.argmin(self.fold_t[folded])])
            raise FrontTrackingUnsupported(
                f"a new extremum of the outer profile forms at x = {self.nodes[j]:.6g} m, "
                f"t = {self.fold_t[j]:.6g} s (non-uniform normal stress); front tracking "
                "does not nucleate plugs after t = 0"
            )

    # ---------------------------------------------------------------- reporting

    def report(self, st: _State, t: float, centres: np.ndarray, sign_c, v0_c, kappa_c):
        """Velocity at the centres, the plug-id map and one dict per plug."""
        f = self.f
        vel = v0_c + (f.g + sign_c * kappa_c) * t
        ids = np.full(centres.size, -1, dtype=int)
        dicts = []
        ns = len(self.seeds)
        for i, p in enumerate(st.plugs):
            if p.whole:
                mask = np.ones(centres.size, dtype=bool)
                width = f.length
            elif f.periodic:
                width = st.r[i] - st.l[i]
                mask = np.mod(centres - st.l[i], f.length) <= width * (1 + 1e-14)
            else:
                width = st.r[i] - st.l[i]
                mask = (centres >= st.l[i]) & (centres <= st.r[i])
            vel[mask] = st.V[i]
            ids[mask] = p.id
            speeds = [0.0, 0.0]
            if not p.whole:
                for k, (x, s, outward) in enumerate(
                    ((st.l[i], self.seeds[p.first].s_left, -1),
                     (st.r[i], self.seeds[p.last].s_right, 1))
                ):  # fmt: skip
                    free = not f.periodic and (
                        (k == 0 and p.first == 0) or (k == 1 and p.last == ns - 1)
                    )
                    if free:
                        continue
                    speeds[k] = self._boundary_speed(x, s, outward, st.Vdot[i], t, p, k)
            if f.periodic and p.whole:
                left = right = float(f.wrap(p.contact))
            else:
                left, right = float(f.wrap(st.l[i])), float(f.wrap(st.r[i]))
            dicts.append(
                {
                    "time": float(t),
                    "plug_id": int(p.id),
                    "left": left,
                    "right": right,
                    "width": float(width),
                    "velocity": float(st.V[i]),
                    "mass": float(st.M[i]),
                    "friction_force": float(st.FR[i] - st.FL[i]),
                    "acceleration": float(st.Vdot[i]),
                    "boundary_speed_left": float(speeds[0]),
                    "boundary_speed_right": float(speeds[1]),
                }
            )
        return vel, ids, dicts

    def _boundary_speed(self, x, s, outward, vdot, t, plug, side) -> float:
        """(PsiNormal): dx/dt = (dV/dt − a(x)) / ∂ₓv_out(x, t) at a plug end."""
        f = self.f
        piece = self.pieces[(plug.first - 1) % len(self.seeds) if side == 0 else plug.last]
        dist = (x - piece.x[0]) if side == 0 else (piece.x[-1] - x)
        if f.periodic:
            dist = float(np.mod(dist, f.length))
        # One-sided stencil into the outer piece, within one sampling interval.
        hd = max(min(0.2 * self.h, dist / 4.1), 1e-3 * self.h)
        _, dv0, _ = f.stencil(f.v0, np.array([x]), hd, shift=2 * outward)
        kap, dkap = f.kappa(np.array([x]), derivative=True)
        num = vdot - (f.g + s * kap[0])
        den = dv0[0] + s * dkap[0] * t
        if num == 0:
            return 0.0
        if den == 0 or not np.isfinite(num):
            # A zero-width plug at t = 0: the end moves off at infinite speed (t^(-2/3)).
            return float(np.sign(num) * s * np.inf)
        return float(num / den)


# ----------------------------------------------------------------------------------------
# Public entry point
# ----------------------------------------------------------------------------------------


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
    (PlugAccel) and (PlugVelocity).  See the module docstring.

    Examples
    --------
    >>> from davinci_fluids.geometry.channel import Channel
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
    sign_c = tracker._sign_at(centres)
    v0_c = tracker.f.v0(centres)
    kappa_c = tracker.f.kappa(centres)
    velocity = np.empty((t.size, centres.size))
    ids = np.empty((t.size, centres.size), dtype=int)
    plugs: list[dict] = []
    for k, (tk, st) in enumerate(zip(t, states, strict=True)):
        velocity[k], ids[k], dicts = tracker.report(st, float(tk), centres, sign_c, v0_c, kappa_c)
        plugs.extend(dicts)
    return FrontSolution(
        times=t, x=centres, velocity=velocity, plugs=plugs, events=events, plug_id=ids
    )
