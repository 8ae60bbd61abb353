"""Events: when neighbouring plugs touch, located in time, and the merges they cause.

Two neighbouring plugs on a monotone piece of sign ``s`` are separated while
``s (V_right − V_left) > 0``; they touch when it vanishes (the velocities are then equal, so
the merge conserves momentum) and merge into one plug that keeps the smaller id.  The merge
time is bracketed by steps whose length is limited by the predicted closing time and
located with :func:`scipy.optimize.brentq` to ``event_tolerance`` relative in time.  A plug
reaching a free end merges with the end plug (event kind ``"wall"``).  Periodic ends are
not special: plugs wrap across ``x = a ≡ b``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from .consistency import _Checker
from .fields import _Fields
from .outer import _OuterFlow
from .plugs import _PlugBook, remember
from .records import _State
from .states import _StateSolver


class _Events:
    """One step of the march: the step length, the gaps, event location and merging."""

    def __init__(
        self,
        f: _Fields,
        outer: _OuterFlow,
        states: _StateSolver,
        checker: _Checker,
        book: _PlugBook,
        t_end: float,
        tol: float,
    ) -> None:
        self.f = f
        self.outer = outer
        self.states = states
        self.checker = checker
        self.book = book
        self.t_end = float(t_end)
        self.tol = tol
        self.dt_max = self.t_end / 32 if self.t_end > 0 else 0.0

    def gaps(self, st: _State) -> tuple[np.ndarray, np.ndarray]:
        """Gap indicators s (V_right − V_left) > 0 and their rates, gap k right of plug k."""
        n = len(st.plugs)
        if n == 1 and st.plugs[0].whole:
            return np.zeros(0), np.zeros(0)
        count = n if self.f.periodic else n - 1
        G = np.empty(count)
        Gd = np.empty(count)
        pieces = self.outer.pieces
        for k in range(count):
            j = (k + 1) % n
            s = pieces[st.plugs[k].last].s
            G[k] = s * (st.V[j] - st.V[k])
            Gd[k] = s * (st.Vdot[j] - st.Vdot[k])
        return G, Gd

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

    def advance(self, t0, st0, plugs, t_out, events):
        """One step from t0 towards t_out, stopping at the first merge (or fold check)."""
        solve = self.states.solve
        t1 = min(t_out, t0 + self._step(t0, st0))
        for tf in self.outer.fold_schedule:
            if t0 < tf * (1 + 1e-9) < t1:
                t1 = tf * (1 + 1e-9)
                break
        st1 = solve(t1, plugs)
        G1, _ = self.gaps(st1)
        closing = np.flatnonzero(G1 <= 0)
        if closing.size == 0:
            self.checker.check(st1, t1)
            remember(st1)
            return t1, st1, plugs
        t_e, group = self._locate(t0, t1, plugs, closing)
        plugs = self._merge(plugs, group, t_e, events, solve(t_e, plugs))
        st = solve(t_e, plugs)
        # Gaps that closed at the same instant (within the tolerance) merge now too.
        while True:
            G, _ = self.gaps(st)
            again = np.flatnonzero(G <= 0)
            if again.size == 0:
                break
            plugs = self._merge(plugs, list(again), t_e, events, st)
            st = solve(t_e, plugs)
        self.checker.check(st, t_e)
        remember(st)
        return t_e, st, plugs

    def _locate(self, t0, t1, plugs, closing) -> tuple[float, list]:
        """The first time in (t0, t1] a gap closes, and the gaps that close with it."""
        n = len(plugs)
        pieces = self.outer.pieces
        found = []
        for k in closing:
            pair = [plugs[k], plugs[(k + 1) % n]]
            s = pieces[plugs[k].last].s

            def gap(t: float, pair=pair, s=s) -> float:
                sub = self.states.solve(t, pair)
                return s * float(sub.V[1] - sub.V[0])

            if gap(t0) <= 0:  # pragma: no cover - closed gaps are merged when found
                te = t0
            else:
                te = brentq(gap, t0, t1, xtol=1e-300, rtol=self.tol, maxiter=200)
            found.append((te, k))
        t_e = min(te for te, _ in found)
        group = [k for te, k in found if te <= t_e * (1 + 4 * self.tol)]
        return t_e, group

    def _merge(self, plugs, gap_ids, t_e, events, st):
        """Merge the plugs on both sides of each gap in ``gap_ids``; log the events."""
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
            new = self.book.merged(left, right)
            kind = "wall" if (self.book.is_end(left) or self.book.is_end(right)) else "merge"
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
