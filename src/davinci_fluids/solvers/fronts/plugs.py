"""Plug bookkeeping: plugs as runs of seeds, their deficit rates, merging, first guesses.

A plug is the run of consecutive seeds ``first..last`` it has swallowed.  Its momentum
deficit grows at the constant rate ``Σₑ (s_L − s_R) c(mₑ)`` over those seeds, so merging
two plugs adds their rates (the closing gap has zero width); the ``inner`` sum
``Σ s (c(m_{j+1}) − c(m_j))`` over the pieces it covers completes ``∫ρ a`` along it.
"""

from __future__ import annotations

import math

import numpy as np

from .fields import _Fields
from .records import _Plug, _Seed, _State


class _PlugBook:
    """The rules that turn seeds into plugs and two touching plugs into one."""

    def __init__(self, f: _Fields, seeds: list[_Seed]) -> None:
        self.f = f
        self.seeds = seeds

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

    def whole_inner(self) -> float:
        """The ``inner`` sum of a plug covering the whole channel [Pa]."""
        seeds = self.seeds
        ns = len(seeds)
        total = 0.0
        for j in range(ns if self.f.periodic else ns - 1):
            nxt = seeds[(j + 1) % ns]
            total += seeds[j].s_right * (nxt.c_m - seeds[j].c_m)
        return total


def remember(st: _State) -> None:
    """Store each plug's state as the first guess of its next solve."""
    for i, p in enumerate(st.plugs):
        p.guess_t, p.guess_v = st.t, float(st.V[i])
        p.guess_dv = float(st.Vdot[i]) if np.isfinite(st.Vdot[i]) else math.nan
