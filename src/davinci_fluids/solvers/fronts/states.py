"""Exact plug states at a time t: the plug dynamics solved through the momentum deficit.

A plug ``[l, r]`` moves rigidly at ``V(t)``, with mass ``M = ∫ₗʳ ρ dx`` (PlugMass) and
friction ``F(r+) − F(l−)`` (FrictionForce), so ``M dV/dt = ∫ₗʳ ρ g dx + F(r+) − F(l−)``
(Accel).  The deficit ``D(t) = ∫ₗʳ ρ (v_out − V) dx`` then grows at a constant rate,
``D = Q(t)`` with Q linear in t, and since ``∂D/∂V = −M < 0`` the plug velocity is the
unique root of ``D(V, t) = Q(t)`` with ``l(V, t)``, ``r(V, t)`` the matching points on the
outer pieces.  The root is found by a bracketed, safeguarded Newton iteration; (Accel) is
then evaluated from the state for the reported acceleration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from davinci_fluids.errors import SimulationError

from .errors import FrontTrackingUnsupported
from .fields import _Fields
from .integrals import _Integrals
from .numerics import _EPS
from .outer import _OuterFlow
from .plugs import _PlugBook
from .records import _Plug, _Seed, _State
from .sampling import _Sampling


@dataclass
class _Ends:
    """What the ends of each partial plug touch (arrays over the plugs).

    ``has_l``/``has_r``: the end meets an outer piece (not a free end); ``lp``/``rp``: the
    piece left/right of the plug; ``lshift``/``rshift``: the period added to roots on that
    piece (a plug across the periodic seam); ``sl``/``sr``: sgn ∂ₓv outside each end;
    ``cmf``/``cml``: c at the first/last swallowed seed; ``inner``: the plug's inner sum.
    """

    has_l: np.ndarray
    has_r: np.ndarray
    lp: np.ndarray
    rp: np.ndarray
    lshift: np.ndarray
    rshift: np.ndarray
    sl: np.ndarray
    sr: np.ndarray
    cmf: np.ndarray
    cml: np.ndarray
    inner: np.ndarray

    @classmethod
    def of(cls, f: _Fields, seeds: list[_Seed], plugs: list[_Plug]) -> _Ends:
        ns = len(seeds)
        return cls(
            has_l=np.array([not (not f.periodic and p.first == 0) for p in plugs]),
            has_r=np.array([not (not f.periodic and p.last == ns - 1) for p in plugs]),
            lp=np.array([(p.first - 1) % ns for p in plugs]),
            rp=np.array([p.last for p in plugs]),
            lshift=np.array([-f.length if (f.periodic and p.first == 0) else 0.0 for p in plugs]),
            rshift=np.array(
                [f.length if (f.periodic and p.last < p.first) else 0.0 for p in plugs]
            ),
            sl=np.array([seeds[p.first].s_left for p in plugs], dtype=float),
            sr=np.array([seeds[p.last].s_right for p in plugs], dtype=float),
            cmf=np.array([seeds[p.first].c_m for p in plugs]),
            cml=np.array([seeds[p.last].c_m for p in plugs]),
            inner=np.array([p.inner for p in plugs]),
        )


class _StateSolver:
    """Plug velocities, ends, masses and end fluxes at any time from D(V, t) = Q(t)."""

    def __init__(
        self,
        f: _Fields,
        sampling: _Sampling,
        outer: _OuterFlow,
        integrals: _Integrals,
        book: _PlugBook,
    ) -> None:
        self.f = f
        self.sampling = sampling
        self.seeds = sampling.seeds
        self.outer = outer
        self.integrals = integrals
        self.book = book

    def solve(self, t: float, plugs: list[_Plug]) -> _State:
        """Plug velocities and ends at time t from the deficit identity D(V, t) = Q(t)."""
        f = self.f
        ig = self.integrals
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
                sc = self.book.whole_inner() if ns else 0.0
                mom = ig.P_total + self.sampling.v_ref * ig.M_total + t * (f.g * ig.M_total + sc)
                V[i] = (mom - p.rate * t) / ig.M_total
                M[i] = ig.M_total
                l[i], r[i] = (p.contact, p.contact + f.length) if f.periodic else (f.a, f.b)
        if part:
            self._solve_partial(t, [plugs[i] for i in part], part, V, l, r, M, FL, FR, clamped)
        with np.errstate(divide="ignore", invalid="ignore"):
            force = FR - FL
            Vdot = np.where(M > 0, f.g + force / np.where(M > 0, M, 1.0), f.g)
            Vdot = np.where((M <= 0) & (force != 0), np.sign(force) * np.inf, Vdot)
        return _State(t, list(plugs), V, l, r, M, FL, FR, Vdot, clamped)

    def _solve_partial(self, t, plugs, where, V, l, r, M, FL, FR, clamped) -> None:
        f = self.f
        sp = self.sampling
        n = len(plugs)
        e = _Ends.of(f, self.seeds, plugs)
        Q = np.array([p.rate for p in plugs]) * t
        where = np.asarray(where)

        if t == 0:  # the seeds themselves: D = 0 at the flat value
            self._solve_at_seeds(plugs, where, e, V, l, r, M, FL, FR)
            return

        lo, hi = self._bracket(t, plugs, e)
        guess = np.array(
            [
                p.guess_v + (p.guess_dv if np.isfinite(p.guess_dv) else 0.0) * (t - p.guess_t)
                for p in plugs
            ]
        )
        wide = np.where(Q >= 0, lo, hi)  # Newton converges monotonically from the wide side
        Vk = np.where(np.isfinite(guess), np.clip(guess, lo, hi), wide)
        t_scale = abs(f.g) * t + sp.kappa_max * t
        tol_d = 2 * _EPS * (sp.rho_max * f.length * (sp.v_scale + t_scale) + np.abs(Q) + 1e-300)
        tol_v = 4 * _EPS * (np.abs(Vk) + sp.v_scale + t_scale)
        active = np.ones(n, dtype=bool)
        final = np.zeros(n, dtype=bool)
        lk = np.where(e.has_l, 0.0, f.a)
        rk = np.where(e.has_r, 0.0, f.b)
        Mk = np.zeros(n)
        Dk = np.zeros(n)
        cl = np.zeros(n)
        cr = np.zeros(n)
        for _ in range(200):
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            self._deficit(t, e, idx, Vk, lk, rk, Mk, Dk, cl, cr)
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
        FL[where] = e.sl * cl
        FR[where] = e.sr * cr
        clamped[where] = clamp_any

    def _solve_at_seeds(self, plugs, where, e: _Ends, V, l, r, M, FL, FR) -> None:
        """States at t = 0: each plug is its seed, at the flat value of v₀ there (D = 0)."""
        f = self.f
        for k, p in enumerate(plugs):
            i = where[k]
            if p.first != p.last:  # pragma: no cover - merges happen at t > 0
                raise SimulationError("merged plug at t = 0")
            seed = self.seeds[p.first]
            l[i], r[i] = seed.p, seed.q
            V[i] = float(f.v0(np.array([seed.m]))[0])
        M[where], _ = self.integrals.plug_integrals(l[where], r[where], V[where])
        cl, cr = f.traction(l[where]), f.traction(r[where])
        FL[where] = e.sl * cl
        FR[where] = e.sr * cr

    def _bracket(self, t: float, plugs, e: _Ends) -> tuple[np.ndarray, np.ndarray]:
        """The velocities each plug can take: within the range of every piece it touches."""
        n = len(plugs)
        pv = self.outer.piece_values(t)
        lo = np.full(n, -np.inf)
        hi = np.full(n, np.inf)
        for k in range(n):
            for has, pid in ((e.has_l[k], e.lp[k]), (e.has_r[k], e.rp[k])):
                if has:
                    vals = pv[pid][0]
                    lo[k] = max(lo[k], min(vals[0], vals[-1]))
                    hi[k] = min(hi[k], max(vals[0], vals[-1]))
        if np.any(lo > hi + 1e-12 * self.sampling.v_scale):
            k = int(np.flatnonzero(lo > hi)[0])
            raise FrontTrackingUnsupported(
                f"plug {plugs[k].id} lost contact with the outer profile at t = {t:.6g} s "
                "(its ends receded)"
            )
        hi = np.maximum(hi, lo)
        return lo, hi

    def _deficit(self, t, e: _Ends, idx, Vk, lk, rk, Mk, Dk, cl, cr) -> None:
        """D(V, t) of the plugs ``idx`` at trial velocities Vk, with their ends, M and c.

        Fills ``lk``, ``rk`` (matching points), ``Mk``, ``Dk``, ``cl``, ``cr`` at ``idx``.
        """
        f = self.f
        il = idx[e.has_l[idx]]
        ir = idx[e.has_r[idx]]
        if il.size:
            xl, _ = self.outer.roots(t, e.lp[il], Vk[il])
            lk[il] = xl + e.lshift[il]
        if ir.size:
            xr, _ = self.outer.roots(t, e.rp[ir], Vk[ir])
            rk[ir] = xr + e.rshift[ir]
        Mk[idx], dev = self.integrals.plug_integrals(lk[idx], rk[idx], Vk[idx])
        cl[idx] = np.where(e.has_l[idx], f.traction(lk[idx]), 0.0)
        cr[idx] = np.where(e.has_r[idx], f.traction(rk[idx]), 0.0)
        # ∫ρ a = g M + Σ s Δc along the plug (a jumps where sgn ∂ₓv does).
        sc = e.sl[idx] * (e.cmf[idx] - cl[idx]) + e.inner[idx] + e.sr[idx] * (cr[idx] - e.cml[idx])
        Dk[idx] = dev + t * (f.g * Mk[idx] + sc)
