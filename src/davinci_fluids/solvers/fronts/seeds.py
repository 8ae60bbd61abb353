"""Nucleation at t = 0: the seeds of the plugs, found from the sampled initial velocity.

Plugs nucleate at the extrema of v₀, on its plateaus (a plateau is a plug at t = 0), on
terraces inside a monotone stretch, and at free ends.  They are read off the signs of the
sampled differences of v₀; a point extremum is then refined between its samples.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from davinci_fluids.errors import SimulationError

from .errors import FrontTrackingUnsupported
from .fields import _Fields
from .numerics import _EPS
from .records import _Seed


def _runs(sgn: np.ndarray) -> list[tuple[int, int, int]]:
    """Runs of equal sign: (sign, first interval, last interval)."""
    change = np.flatnonzero(np.diff(sgn)) + 1
    starts = np.r_[0, change]
    ends = np.r_[change, sgn.size] - 1
    return [(int(sgn[s]), int(s), int(e)) for s, e in zip(starts, ends, strict=True)]


def _difference_signs(f: _Fields, vs: np.ndarray, v_range: float) -> np.ndarray:
    """Sign of each sampled difference of v₀ (cyclic when periodic), 0 where flat.

    A difference counts as zero (flat) when it is below the round-off of the two values.
    """
    if f.periodic:
        v = vs[:-1]
        dv = np.roll(v, -1) - v
        mag = np.abs(v) + np.abs(np.roll(v, -1))
    else:
        dv = np.diff(vs)
        mag = np.abs(vs[:-1]) + np.abs(vs[1:])
    flat = np.abs(dv) <= 8 * _EPS * mag + 4 * _EPS * v_range
    return np.where(flat, 0, np.sign(dv)).astype(int)


def find_seeds(
    f: _Fields, xs: np.ndarray, vs: np.ndarray, h: float, v_range: float
) -> list[_Seed]:
    """Extrema, plateaus and free ends of v₀ from the signs of sampled differences.

    ``xs`` are the uniform samples (spacing ``h``) of [a, b] and ``vs`` the values of v₀
    there.  A run of flat intervals is a plateau, which is a plug at t = 0.
    """
    n = xs.size - 1
    sgn = _difference_signs(f, vs, v_range)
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
            return a + (j + i0) * h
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
                    m = refine_extremum(f, h, pos(s0 - 1), pos(e0 + 2), before)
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
            m = refine_extremum(f, h, pos(j - 1), pos(j + 1), sign)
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


def refine_extremum(f: _Fields, h: float, lo: float, hi: float, s_left: int) -> float:
    """Locate an extremum bracketed by samples (brentq on a central difference)."""
    hd = 1e-3 * h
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
        options={"xatol": 1e-9 * h},
    )
    return float(res.x)
