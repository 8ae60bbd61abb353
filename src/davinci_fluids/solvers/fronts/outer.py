"""The outer flow between the plugs, and the matching of plug ends to it.

Where ``sgn ∂ₓv = s`` is fixed, the friction flux is ``s c(x)``, so every streamline
accelerates at its own constant rate: ``v_out(x, t) = v₀(x) + a(x) t`` with
``a = g + s c'(x)/ρ(x)`` (for uniform σ this is ``v₀ + g t``, THEORY §4.1).  Between two
seeds the profile is monotone (a *piece*, sampled at the nodes); a plug end is where the
unchanged outer profile matches the plug, ``v_out(l, t) = V(t)``, found here by a root on
the piece.  With a non-uniform σ the outer slope ``s ∂ₓv_out = |v₀'| + κ' t`` may vanish
(a new extremum would form): the *fold times* say when.
"""

from __future__ import annotations

import numpy as np

from .fields import _Fields
from .numerics import _EPS, _hermite_root
from .records import _Piece
from .sampling import _Sampling


class _OuterFlow:
    """The monotone pieces of the outer profile, their signs and fold times, and matching.

    Attributes
    ----------
    pieces
        One :class:`_Piece` right of each seed (``seeds[e].q`` to ``seeds[e + 1].p``).
    fold_t
        At each node, when the outer slope would change sign (inf if never).
    fold_schedule
        The local minima of ``fold_t`` in (0, t_end], where the run stops to check.
    """

    def __init__(self, f: _Fields, sampling: _Sampling, t_end: float) -> None:
        self.f = f
        self.sampling = sampling
        self.t_end = float(t_end)
        self._build_pieces()
        self._build_fold_times()
        self._piece_cache: tuple[float, list] | None = None

    # ---------------------------------------------------------------- construction

    def _build_pieces(self) -> None:
        f = self.f
        sp = self.sampling
        seeds = sp.seeds
        ns = len(seeds)
        self.pieces: list[_Piece] = []
        if ns == 0:
            return
        npieces = ns if f.periodic else ns - 1
        base = slice(0, -1) if f.periodic else slice(None)
        xn = sp.nodes[base]
        if f.periodic:  # three periods cover every piece, including one that crosses b
            reps = 3
            xe = np.concatenate([xn + k * f.length for k in range(reps)])
            tile = lambda arr: np.tile(arr[base], reps)  # noqa: E731
        else:
            xe = xn
            tile = lambda arr: arr  # noqa: E731
        v0e, dv0e = tile(sp.v0_n), tile(sp.dv0_n)
        ke, dke = tile(sp.kappa_n), tile(sp.dkappa_n)
        margin = 1e-6 * sp.h
        for e in range(npieces):
            x0 = seeds[e].q
            x1 = seeds[(e + 1) % ns].p + (f.length if e == ns - 1 and f.periodic else 0.0)
            s = seeds[e].s_right
            inside = (xe > x0 + margin) & (xe < x1 - margin)
            ends = np.array([x0, x1])
            span = max(x1 - x0, 1e-300)
            hd = min(1e-2 * sp.h, span / 8)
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

    def _build_fold_times(self) -> None:
        """When the outer slope would change sign: s ∂ₓv_out = |v₀'| + κ' t (σ non-uniform)."""
        sp = self.sampling
        self.fold_t = np.full(sp.nodes.size, np.inf)
        self.fold_schedule: list[float] = []
        if self.f.sigma_uniform or not self.pieces:
            return
        sign = self.sign_at(sp.nodes)
        with np.errstate(divide="ignore", invalid="ignore"):
            tf = np.where(sp.dkappa_n < 0, np.abs(sp.dv0_n) / -sp.dkappa_n, np.inf)
        tf[sign == 0] = np.inf
        self.fold_t = tf
        # Local minima of the fold time are where new extrema would first appear: the run
        # stops there to check whether the point is still outside every plug.
        interior = tf[1:-1]
        is_min = (interior <= tf[:-2]) & (interior <= tf[2:]) & np.isfinite(interior)
        times = np.unique(interior[is_min])
        self.fold_schedule = [float(t) for t in times if 0 < t <= self.t_end]

    def sign_at(self, x: np.ndarray) -> np.ndarray:
        """sgn ∂ₓv used by the outer profile at base positions x (0 at unresolved spots)."""
        f = self.f
        x = np.asarray(x, dtype=float)
        out = np.zeros(x.shape, dtype=int)
        shifts = (-f.length, 0.0, f.length) if f.periodic else (0.0,)
        for piece in self.pieces:
            for sh in shifts:
                out[(x + sh >= piece.x[0]) & (x + sh <= piece.x[-1])] = piece.s
        for seed in self.sampling.seeds:
            for sh in shifts:
                y = x + sh
                out[(y >= seed.p) & (y < seed.m)] = seed.s_left
                out[(y >= seed.m) & (y <= seed.q)] = seed.s_right
        return out

    # ---------------------------------------------------------------- the profile at time t

    def piece_values(self, t: float) -> list[tuple[np.ndarray, np.ndarray]]:
        """v_out and ∂ₓv_out at the nodes of every piece at time t (cached)."""
        if self._piece_cache is not None and self._piece_cache[0] == t:
            return self._piece_cache[1]
        g = self.f.g
        vals = [(p.v0 + (g + p.s * p.kappa) * t, p.dv0 + p.s * p.dkappa * t) for p in self.pieces]
        self._piece_cache = (t, vals)
        return vals

    def vout(self, x: np.ndarray, s: np.ndarray, t: float) -> np.ndarray:
        """Exact outer profile v₀(x) + (g + s κ(x)) t."""
        out = self.f.v0(x) + self.f.g * t
        if not self.f.sigma_uniform and t != 0:
            out = out + s * self.f.kappa(x) * t
        return out

    # ---------------------------------------------------------------- matching plug ends

    def roots(self, t: float, piece_ids: np.ndarray, target: np.ndarray):
        """Where the outer profile on each piece equals ``target``.

        Sampled values bracket the root in one sampling interval, a cubic Hermite guess
        follows, and Newton steps on the exact profile (bisection-safeguarded) finish.
        Returns the roots (piece coordinates) and −1/0/+1 where the value lies below, in or
        above the piece's range (then the root is clamped to the piece end).
        """
        n = piece_ids.size
        pv = self.piece_values(t)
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
        return self._newton(t, x, deriv, x0, x1, s, clamp, target), clamp

    def _newton(self, t, x, deriv, x0, x1, s, clamp, target) -> np.ndarray:
        """Safeguarded Newton steps on the exact profile from the Hermite guess ``x``."""
        h = self.sampling.h
        lo, hi = x0.copy(), x1.copy()
        active = (x1 > x0) & (clamp == 0)
        for _ in range(30):
            if not active.any():
                break
            idx = np.flatnonzero(active)
            fx = self.vout(x[idx], s[idx], t) - target[idx]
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
            done = (fx == 0) | ((step <= 1e-8 * h) & ~out)
            done |= (hi[idx] - lo[idx]) <= 4 * _EPS * (np.abs(x[idx]) + self.f.length)
            active[idx[done]] = False
        return x
