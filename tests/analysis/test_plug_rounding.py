"""Issue 11, item 1: a rigid plug is one plug, whatever its speed and its history.

A plug at its Coulomb capacity on every face cannot flatten the rounding the taut string's
sums leave in it, so before the fix that rounding piled up over the steps and one rigid region
was read as many (:func:`davinci_fluids.prox.tv1d.fuse_rounding_plugs`).  The case of the
issue: a channel at rest between a fixed bottom and a top wall moving at 1.
"""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import davinci_fluids as dv
from davinci_fluids.prox.tv1d import fuse_rounding_plugs

pytestmark = pytest.mark.exact

EPS = float(np.finfo(float).eps)


def _moving_wall(cells: int, shift: float = 0.0, extra_steps: int = 1) -> dict:
    """σ = 1 + 10(1 − x), γ = γ_w = 0.5, v₀ = 4x(1 − x), dt = 0.1/N, snapshots every step to
    t = 0.15 (+ ``extra_steps``); ``shift`` adds a uniform velocity to the walls and v₀ (the
    1D flow is then the same flow plus ``shift``, exactly in exact arithmetic)."""
    dt = 0.1 / cells
    steps = round(0.15 / dt) + extra_steps
    return {
        "material": {"density": 1.0, "friction": 0.5, "normal_stress": "1 + 10*(1 - x)"},
        "forcing": {"gravity": 0.0},
        "geometry": {"kind": "channel", "x": [0.0, 1.0], "cells": cells},
        "walls": {
            "left": {"type": "frictional", "friction": 0.5, "velocity": shift},
            "right": {"type": "frictional", "friction": 0.5, "velocity": 1.0 + shift},
        },
        "initial": {"velocity": f"4*x*(1 - x) + {shift!r}"},
        "run": {"t_end": steps * dt, "dt": dt, "snapshots": steps + 1},
        "output": {"figures": False},
    }


@functools.cache
def _run(cells: int, shift: float = 0.0):
    return dv.run(_moving_wall(cells, shift))


def _plugs(ds, j: int) -> list[np.ndarray]:
    ids = ds.plug_id.values[j]
    return [np.flatnonzero(ids == pid) for pid in np.unique(ids[ids >= 0])]


def _event_kinds(ds) -> list[str]:
    return [kind for _, kind, _ in json.loads(ds.attrs["events"])]


@pytest.mark.parametrize("cells", [100, 200, 400, 800])
def test_a_plug_at_capacity_stays_one_plug_at_every_resolution(cells):
    """The issue's case at t = 0.15.  Note: the issue saw "one rigid plug, nearly stopped
    (v ≈ 2.1e-6)" reported as 11–30 plugs.  The discrete flow there has two rigid regions,
    not one: the bottom quarter is held by the fixed wall and is exactly at rest, and the rest
    of the channel still slides at about 1/(3N²) (2.1e-6 at N = 400).  Their speeds differ by
    far more than any rounding, so two plugs is the right answer, at every N; one step later
    the sliding region stops too and the whole channel is one plug."""
    ds = _run(cells)
    times = ds.time.values
    j = int(np.argmin(np.abs(times - 0.15)))
    v = ds.velocity.values[j]
    # t = 0.15: two rigid regions (the docstring's note): the bottom quarter stuck to the
    # fixed wall, exactly at rest, and the rest of the channel still sliding at a speed that
    # vanishes as the grid is refined (1/(3N²) here)
    plugs = _plugs(ds, j)
    assert len(plugs) == 2
    rest, sliding = sorted(plugs, key=lambda c: c[0])
    np.testing.assert_array_equal(rest, np.arange(cells // 4))
    np.testing.assert_array_equal(sliding, np.arange(cells // 4, cells))
    assert np.all(v[rest] == 0.0)
    assert np.ptp(v[sliding]) == 0.0 and 0.0 < v[sliding[0]] < 1.0 / cells**2
    # one step later the sliding region has stopped: one plug, the whole channel, at rest
    assert [c.size for c in _plugs(ds, -1)] == [cells]
    assert np.all(ds.velocity.values[-1] == 0.0)
    # and no event the flow did not make: three plugs are born (at the maximum, at the moving
    # wall, at the fixed wall), two merges, never a split
    assert sorted(_event_kinds(ds)) == ["merge"] * 2 + ["nucleation"] * 3
    assert all(len(_plugs(ds, k)) <= 3 for k in range(times.size))


def test_a_plug_slowed_to_1e_9_stays_one_plug():
    """The same flow shifted so that the sliding plug is at 1e-9 at t = 0.15: a tolerance
    scaled by the current speed (≈ 1e-21 here) would split it by the rounding of its O(1)
    past; it is one plug, and the shift leaves the plug map unchanged."""
    cells = 200
    base = _run(cells)
    j = int(np.argmin(np.abs(base.time.values - 0.15)))
    v_slide = float(base.velocity.values[j, -1])
    shifted = _run(cells, shift=1e-9 - v_slide)
    v = shifted.velocity.values[j]
    rest, sliding = sorted(_plugs(shifted, j), key=lambda c: c[0])
    assert sliding.size == cells - cells // 4 and np.ptp(v[sliding]) == 0.0
    np.testing.assert_allclose(v[sliding[0]], 1e-9, rtol=1e-4)
    np.testing.assert_array_equal(shifted.plug_id.values, base.plug_id.values)
    assert "split" not in _event_kinds(shifted)


def _fixed_walls(t_end: float, snapshots: int) -> dict:
    """The issue's channel with both walls at rest (γ_w = 0.5), N = 200, dt = 0.1/N."""
    cfg = _moving_wall(200)
    cfg["walls"] = {"type": "frictional", "friction": 0.5}
    cfg["run"] = {"t_end": t_end, "dt": 0.1 / 200, "snapshots": snapshots}
    return cfg


@pytest.mark.parametrize("speed", [1e-9, 1e-12])
def test_a_plug_decelerating_between_fixed_walls_stays_one_plug_down_to_tiny_speeds(speed):
    """Between walls at rest every speed in the channel is the plug's own, so a tolerance
    scaled by the current speed would be ≈ Nε·speed (1e-23 at 1e-9), far below the rounding
    its O(1) past left in it.  The run is stopped when the sliding plug is at ``speed`` (its
    deceleration measured on a first run); it is one bitwise-uniform plug, next to the part
    held at rest by the bottom wall, and no split was reported."""
    first = dv.run(_fixed_walls(0.3, 601))
    top = np.abs(first.velocity.values).max(axis=1)
    k = int(np.flatnonzero(top > 0)[-1])  # the last snapshot in motion
    t = first.time.values
    decel = (top[k - 1] - top[k]) / (t[k] - t[k - 1])  # uniform: one plug slides
    ds = dv.run(_fixed_walls(float(t[k] + (top[k] - speed) / decel), 2))
    v = ds.velocity.values[-1]
    moving = v != 0.0
    assert 0 < np.count_nonzero(moving) < v.size
    np.testing.assert_allclose(v[moving].max(), speed, rtol=0.05)
    plugs = _plugs(ds, -1)
    assert len(plugs) == 2  # at rest, and sliding
    sliding = [c for c in plugs if np.any(moving[c])]
    assert len(sliding) == 1 and np.array_equal(sliding[0], np.flatnonzero(moving))
    assert np.ptp(v[moving]) == 0.0
    assert "split" not in _event_kinds(ds)


# --- the polish itself ----------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(
    pieces=st.lists(
        st.tuples(st.integers(1, 12), st.floats(-5, 5, allow_nan=False)), min_size=1, max_size=8
    ),
    seed=st.integers(0, 2**31 - 1),
    periodic=st.booleans(),
)
@example(pieces=[(1, 0.0), (1, 5.0), (1, 0.0)], seed=0, periodic=True)
def test_the_polish_flattens_rounding_runs_and_nothing_else(pieces, seed, periodic):
    """Pieces separated by jumps ≫ tol, each with noise ≤ tol/(2·length) (so its spread is
    below tol): each piece of ≥ 2 cells becomes exactly uniform at its mass-weighted mean; the
    momentum is kept to rounding; single cells and faces with a real jump are untouched."""
    rng = np.random.default_rng(seed)
    tol = 1e-12
    levels = np.cumsum([1.0 + abs(v) for _, v in pieces])  # neighbouring pieces differ by ≥ 1
    sizes = [k for k, _ in pieces]
    if periodic and len(sizes) > 1 and sizes[-1]:
        # keep the seam a real jump, and the last piece's jump from its left neighbour too
        # (replacing the level outright could make it equal that neighbour's: Hypothesis found
        # pieces [(1, 0), (1, 5), (1, 0)], levels 1, 7, 7)
        levels[-1] = max(levels[-1], levels[0] + 2 * len(sizes))
    u = np.concatenate([np.full(k, lv) for k, lv in zip(sizes, levels, strict=True)])
    n = u.size
    noise = rng.uniform(-1, 1, n) * tol / (4 * n)
    noisy = u + noise
    mass = rng.uniform(0.5, 2.0, n)
    out = fuse_rounding_plugs(noisy, mass, tol, periodic=periodic)
    start = 0
    for k in sizes:
        piece = slice(start, start + k)
        if k >= 2 and not (periodic and len(sizes) == 1):
            expected = np.sum(mass[piece] * noisy[piece]) / np.sum(mass[piece])
            assert np.ptp(out[piece]) == 0.0
            assert abs(out[piece][0] - expected) <= 4 * EPS * abs(expected)
        elif k == 1 and len(sizes) > 1:
            assert out[piece][0] == noisy[piece][0]
        start += k
    if periodic and len(sizes) == 1 and n >= 2:
        assert np.ptp(out) == 0.0  # the whole cycle is one plug
    momentum = np.sum(mass * noisy)
    assert abs(np.sum(mass * out) - momentum) <= 8 * n * EPS * np.sum(mass * np.abs(noisy))


def test_a_slow_drift_is_not_a_plug():
    """Steps below tol that add up to more than tol are a (very flat) profile, not a plug."""
    u = np.arange(50) * 0.5e-12
    out = fuse_rounding_plugs(u, np.ones(50), 1e-12)
    np.testing.assert_array_equal(out, u)


def test_the_seam_joins_the_two_end_runs():
    u = np.array([1.0, 1.0 + 1e-15, 3.0, 3.0, 1.0 - 1e-15, 1.0])
    out = fuse_rounding_plugs(u, np.ones(6), 1e-13, periodic=True)
    assert out[0] == out[1] == out[4] == out[5]
    np.testing.assert_allclose(out[0], 1.0, rtol=0, atol=1e-15)
    out = fuse_rounding_plugs(u, np.ones(6), 1e-13, periodic=False)
    assert out[0] == out[1] and out[4] == out[5] and out[0] != out[5]
