"""Reporting: plug states at the output times turned into the :class:`FrontSolution`.

The velocity at the cell centres is the plug velocity inside plugs and the outer profile
``v₀ + a t`` outside; each plug gets one record per output time, with its acceleration
(Accel) and the speeds of its ends from (PsiNormal),
``dl/dt = (dV/dt − a(l)) / ∂ₓv_out(l, t)``.
"""

from __future__ import annotations

import numpy as np

from .fields import _Fields
from .outer import _OuterFlow
from .records import FrontSolution, _Plug, _State
from .sampling import _Sampling


class _Reporter:
    """Samples plug states at the cell centres and writes the plug records."""

    def __init__(self, f: _Fields, sampling: _Sampling, outer: _OuterFlow) -> None:
        self.f = f
        self.sampling = sampling
        self.seeds = sampling.seeds
        self.outer = outer

    def solution(
        self, times: np.ndarray, states: list[_State], events: list[dict], centres: np.ndarray
    ) -> FrontSolution:
        """The :class:`FrontSolution` of the states at the output times."""
        sign_c = self.outer.sign_at(centres)
        v0_c = self.f.v0(centres)
        kappa_c = self.f.kappa(centres)
        velocity = np.empty((times.size, centres.size))
        ids = np.empty((times.size, centres.size), dtype=int)
        plugs: list[dict] = []
        for k, (tk, st) in enumerate(zip(times, states, strict=True)):
            velocity[k], ids[k], dicts = self.report(st, float(tk), centres, sign_c, v0_c, kappa_c)
            plugs.extend(dicts)
        return FrontSolution(
            times=times, x=centres, velocity=velocity, plugs=plugs, events=events, plug_id=ids
        )

    def report(self, st: _State, t: float, centres: np.ndarray, sign_c, v0_c, kappa_c):
        """Velocity at the centres, the plug-id map and one dict per plug."""
        f = self.f
        vel = v0_c + (f.g + sign_c * kappa_c) * t
        ids = np.full(centres.size, -1, dtype=int)
        dicts = []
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
            speeds = self._end_speeds(st, i, p, t)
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

    def _end_speeds(self, st: _State, i: int, p: _Plug, t: float) -> list[float]:
        """Speeds of the left and right end of plug i (0 at a free end or a whole plug)."""
        f = self.f
        ns = len(self.seeds)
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
        return speeds

    def _boundary_speed(self, x, s, outward, vdot, t, plug, side) -> float:
        """(PsiNormal): dx/dt = (dV/dt − a(x)) / ∂ₓv_out(x, t) at a plug end."""
        f = self.f
        h = self.sampling.h
        piece = self.outer.pieces[(plug.first - 1) % len(self.seeds) if side == 0 else plug.last]
        dist = (x - piece.x[0]) if side == 0 else (piece.x[-1] - x)
        if f.periodic:
            dist = float(np.mod(dist, f.length))
        # One-sided stencil into the outer piece, within one sampling interval.
        hd = max(min(0.2 * h, dist / 4.1), 1e-3 * h)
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
