"""Duct plugs: labels, ids over time, the plug table, ψ and the weak (PsiNormal) area rate."""

import numpy as np
import pytest

from davinci_fluids import analytic
from davinci_fluids.analysis.plugs2d import (
    PlugTracker2D,
    add_area_rates_2d,
    find_plugs_2d,
    plug_table_2d,
    plug_tolerance_2d,
    psi_2d,
    psi_area_rate,
    wall_cells_of,
)

pytestmark = pytest.mark.exact

EPS = np.finfo(float).eps


def grid(nx, ny, lx=1.0, ly=1.0):
    dx, dy = lx / nx, ly / ny
    x = (np.arange(nx) + 0.5) * dx
    y = (np.arange(ny) + 0.5) * dy
    X, Y = np.meshgrid(x, y)  # (ny, nx): axis 0 is y
    return x, y, dx, dy, X, Y


def disc(X, Y, cx, cy, r):
    return (X - cx) ** 2 + (Y - cy) ** 2 < r**2


# --- tolerance and labels ---------------------------------------------------------------------


def test_tolerance_is_the_rounding_bound_or_the_certified_error():
    u = np.array([[1.0, -3.0], [2.0, 100.0]])
    mask = np.array([[True, True], [True, False]])  # the 100 is outside: not counted
    assert plug_tolerance_2d(u, mask) == 2 * 3 * EPS * 3.0
    assert plug_tolerance_2d(u, mask, scale=10.0) == 2 * 3 * EPS * 10.0
    assert plug_tolerance_2d(u, mask, certified=1e-7) == 2e-7


def test_two_uniform_discs_on_a_smooth_ramp():
    x, y, dx, dy, X, Y = grid(40, 30)
    u = 3.0 * X + 0.1 * Y  # no two neighbours equal
    a, b = disc(X, Y, 0.7, 0.3, 0.12), disc(X, Y, 0.25, 0.6, 0.15)
    u[a], u[b] = 1.0, 2.5
    mask = np.ones_like(a)
    lab = find_plugs_2d(u, mask)
    assert lab.max() == 1
    # numbered by first cell in C order: the low-y disc a comes first
    assert np.array_equal(lab == 0, a) and np.array_equal(lab == 1, b)
    assert np.all(lab[~(a | b)] == -1)


def test_a_plug_across_a_periodic_edge_is_one_plug():
    x, y, dx, dy, X, Y = grid(12, 10)
    u = X + 10 * Y
    block = np.zeros_like(u, bool)
    block[3:7, [0, 1, 10, 11]] = True
    u[block] = -5.0
    mask = np.ones_like(block)
    assert find_plugs_2d(u, mask, periodic=(False, False)).max() == 1  # two halves
    lab = find_plugs_2d(u, mask, periodic=(True, False))
    assert lab.max() == 0 and np.array_equal(lab == 0, block)
    # and across the y edge
    assert find_plugs_2d(u.T.copy(), mask.T.copy(), periodic=(False, True)).max() == 0
    # a whole periodic section of one value is one plug
    assert np.all(
        find_plugs_2d(np.ones((5, 6)), np.ones((5, 6), bool), periodic=(True, True)) == 0
    )


def test_cells_chain_within_tol_even_when_the_ends_differ_more():
    tol = 1e-6
    u = np.arange(8 * 9, dtype=float).reshape(8, 9)  # steps of 1 and 9: nothing fused
    u[2:5, 1:7] = 5.0 + 0.6 * tol * np.arange(6)  # each step 0.6 tol, ends 3 tol apart
    lab = find_plugs_2d(u, np.ones(u.shape, bool), tol=tol)
    assert lab.max() == 0 and np.count_nonzero(lab == 0) == 18
    assert np.ptp(u[lab == 0]) > tol


def test_min_cells_and_the_mask_separate_regions():
    u = np.arange(7 * 10, dtype=float).reshape(7, 10)
    u[0, 1:5] = 7.0  # a line of 4 equal cells with gradients across it: a level curve
    mask = np.ones(u.shape, bool)
    assert np.all(find_plugs_2d(u, mask, min_cells=1) == -1)  # no core cell: not a plug
    u[0:2, 1:3] = 7.0  # now a 2×2 block at the wall: its wall-row cells are core cells
    assert np.count_nonzero(find_plugs_2d(u, mask) == 0) == 6
    assert np.all(find_plugs_2d(u, mask, min_cells=7) == -1)
    # one value on both sides of an outside column: two plugs (no face through the wall)
    u = np.arange(7 * 10, dtype=float).reshape(7, 10)
    u[2:5, 2:9] = 1.0
    mask[:, 5] = False
    lab = find_plugs_2d(u, mask)
    assert lab.max() == 1 and np.all(lab[:, 5] == -1)
    assert np.count_nonzero(lab == 0) == np.count_nonzero(lab == 1) == 9
    # NaN cells are never fused
    u[2, 2] = np.nan
    assert np.count_nonzero(find_plugs_2d(u, mask) == 0) == 8


# --- tracking -----------------------------------------------------------------------------------


def labels_of(*regions):
    lab = np.full(regions[0].shape, -1)
    for k, r in enumerate(regions):
        lab[r] = k
    return lab


def test_tracker_merge_split_vanish_nucleation():
    x, y, dx, dy, X, Y = grid(40, 40)
    tr = PlugTracker2D()
    a, b = disc(X, Y, 0.3, 0.5, 0.1), disc(X, Y, 0.7, 0.5, 0.1)
    ids = tr.assign(labels_of(a, b), 0.0)
    assert set(np.unique(ids)) == {-1, 0, 1} and np.all(ids[b] == 1)
    # they grow and keep their ids
    a2, b2 = disc(X, Y, 0.3, 0.5, 0.15), disc(X, Y, 0.7, 0.5, 0.15)
    ids = tr.assign(labels_of(b2, a2), 1.0)  # label order must not matter
    assert np.all(ids[a2] == 0) and np.all(ids[b2] == 1)
    # merge into one band: keeps the smallest id
    band = (np.abs(Y - 0.5) < 0.1) & (X > 0.15) & (X < 0.85)
    ids = tr.assign(labels_of(band), 2.0)
    assert np.all(ids[band] == 0) and (2.0, "merge", (0, 1)) in tr.events
    # split: the larger part keeps 0 even though the smaller one is labelled first
    small, big = band & (X < 0.35), band & (X > 0.4)
    ids = tr.assign(labels_of(small, big), 3.0)
    assert np.all(ids[big] == 0) and np.all(ids[small] == 2)
    assert (3.0, "split", (0, 2)) in tr.events
    # the small part vanishes, a new plug nucleates elsewhere
    new = disc(X, Y, 0.5, 0.15, 0.08)
    ids = tr.assign(labels_of(big, new), 4.0)
    assert np.all(ids[new] == 3) and np.all(ids[big] == 0)
    assert (4.0, "vanish", (2,)) in tr.events and (4.0, "nucleation", (3,)) in tr.events
    kinds = [e[1] for e in tr.events]
    assert kinds == ["nucleation"] * 2 + ["merge", "split", "nucleation", "vanish"]
    # nothing left: everything vanishes
    tr.assign(np.full(X.shape, -1), 5.0)
    assert tr.events[-2:] == [(5.0, "vanish", (0,)), (5.0, "vanish", (3,))]


def test_merge_and_split_at_once_reuses_a_predecessor_id():
    """A takes most of 0; B takes the rest of 0 and all of 1: B keeps 1, not a new id."""
    lab0 = np.full((4, 10), -1)
    lab0[:, 0:6], lab0[:, 7:10] = 0, 1
    lab1 = np.full((4, 10), -1)
    lab1[:, 0:4], lab1[:, 5:10] = 0, 1
    tr = PlugTracker2D()
    tr.assign(lab0, 0.0)
    ids = tr.assign(lab1, 1.0)
    assert np.all(ids[:, 0:4] == 0) and np.all(ids[:, 5:10] == 1) and tr.next_id == 2
    assert (1.0, "merge", (0, 1)) in tr.events and (1.0, "split", (0, 1)) in tr.events


# --- plug table ---------------------------------------------------------------------------------


def test_plug_table_geometry_mass_and_wall_contact():
    x, y, dx, dy, X, Y = grid(50, 40, 1.0, 0.8)
    a = disc(X, Y, 0.5, 0.4, 0.2)  # centred on a cell vertex: symmetric digitisation
    corner = (X < 0.1) & (Y < 0.08)
    u = X + 3 * Y
    u[a], u[corner] = 4.0, -1.0
    mask = np.ones(a.shape, bool)
    mass = 2.0 * dx * dy * np.ones(a.shape)
    ids = find_plugs_2d(u, mask)
    rows = plug_table_2d(0.0, u, ids, mask, x, y, dx, dy, mass)
    assert [r["plug_id"] for r in rows] == [0, 1]
    c, d = rows[0], rows[1]
    assert c["cells"] == 20 and d["cells"] == np.count_nonzero(a)
    assert d["area"] == pytest.approx(np.count_nonzero(a) * dx * dy, rel=1e-14)
    assert d["area"] == pytest.approx(np.pi * 0.2**2, rel=0.03)  # the digitised disc
    assert d["equivalent_radius"] == pytest.approx(np.sqrt(d["area"] / np.pi), rel=1e-14)
    assert d["centroid_x"] == pytest.approx(0.5, abs=1e-12)
    assert d["centroid_y"] == pytest.approx(0.4, abs=1e-12)
    assert (d["bbox_x0"], d["bbox_x1"]) == pytest.approx((0.3, 0.7), abs=1e-12)
    assert (d["bbox_y0"], d["bbox_y1"]) == pytest.approx((0.2, 0.6), abs=1e-12)
    assert d["velocity"] == 4.0 and d["mass"] == pytest.approx(2.0 * d["area"], rel=1e-13)
    assert (c["bbox_x0"], c["bbox_x1"], c["bbox_y0"], c["bbox_y1"]) == pytest.approx(
        (0.0, 0.1, 0.0, 0.08)
    )
    assert c["touches_wall"] == 1 and d["touches_wall"] == 0
    assert np.isnan(d["friction_force"]) and np.isnan(d["acceleration"])  # t = 0
    keys = ["time", "plug_id", "area", "equivalent_radius", "subcell_area",
            "subcell_equivalent_radius", "subcell_perimeter", "subcell_aspect_ratio",
            "subcell_orientation", "centroid_x", "centroid_y",
            "bbox_x0", "bbox_x1", "bbox_y0", "bbox_y1", "cells", "velocity", "mass",
            "friction_force", "acceleration", "touches_wall"]  # fmt: skip
    assert list(d) == keys


def test_centroid_and_box_across_a_periodic_edge():
    x, y, dx, dy, X, Y = grid(12, 10, 1.2, 1.0)
    u = X + 10 * Y
    block = np.zeros(u.shape, bool)
    block[3:7, [0, 1, 2, 11]] = True  # 3 columns right of the edge, 1 left of it
    u[block] = -5.0
    mask = np.ones(u.shape, bool)
    ids = find_plugs_2d(u, mask, periodic=(True, False))
    (r,) = plug_table_2d(1.0, u, ids, mask, x, y, dx, dy, 1.0, periodic=(True, False))
    # unwrapped columns −1, 0, 1, 2: centres −0.05 … 0.25, mean 0.1
    assert r["centroid_x"] == pytest.approx(0.1, abs=1e-12)
    assert r["bbox_x0"] == pytest.approx(1.1) and r["bbox_x1"] == pytest.approx(0.3)
    assert r["centroid_y"] == pytest.approx(0.5, abs=1e-12)
    assert r["touches_wall"] == 0  # x edges are not walls; y walls are 3 rows away
    # a block centred on the edge sits at the edge
    block2 = np.zeros(u.shape, bool)
    block2[3:7, [0, 1, 10, 11]] = True
    u2 = X + 10 * Y
    u2[block2] = 7.0
    ids2 = find_plugs_2d(u2, mask, periodic=(True, False))
    (r2,) = plug_table_2d(1.0, u2, ids2, mask, x, y, dx, dy, 1.0, periodic=(True, False))
    assert min(r2["centroid_x"], 1.2 - r2["centroid_x"]) < 1e-12
    # the same block and field moved off the edge has the same shape (nearest images)
    shift = 5
    r_off = plug_table_2d(1.0, np.roll(u2, shift, axis=1), np.roll(ids2, shift, axis=1), mask,
                          x, y, dx, dy, 1.0, periodic=(True, False))[0]  # fmt: skip
    for key in ("subcell_aspect_ratio", "subcell_orientation"):
        assert np.isfinite(r2[key]) and r2[key] == pytest.approx(r_off[key], rel=1e-12)
    # a full band around the periodic direction: the whole box
    band = np.zeros(u.shape, bool)
    band[4:7, :] = True  # three rows: the middle row has ∇v = 0 in both directions
    u3 = X + 10 * Y
    u3[band] = 0.0
    (r3,) = plug_table_2d(
        0.0, u3, find_plugs_2d(u3, mask, periodic=(True, False)), mask, x, y, dx, dy, 1.0,
        periodic=(True, False),
    )  # fmt: skip
    assert (r3["bbox_x0"], r3["bbox_x1"]) == pytest.approx((0.0, 1.2))
    assert np.isnan(r3["subcell_aspect_ratio"]) and np.isnan(r3["subcell_orientation"])


def test_friction_force_is_the_boundary_flux_and_accel_is_force_over_mass():
    """Cell impulses from random face fluxes: a plug's sum is the flux through its outline."""
    rng = np.random.default_rng(3)
    ny, nx = 20, 24
    x, y, dx, dy, X, Y = grid(nx, ny)
    mask = disc(X, Y, 0.5, 0.5, 0.48)
    walls = wall_cells_of(mask)
    # fluxes on x-faces (ny, nx+1) and y-faces (ny+1, nx), +x / +y, zero through outside cells
    fx = rng.normal(size=(ny, nx + 1))
    fy = rng.normal(size=(ny + 1, nx))
    pad = np.pad(mask, 1)
    fx[~(pad[1:-1, :-1] | pad[1:-1, 1:])] = 0.0
    fy[~(pad[:-1, 1:-1] | pad[1:, 1:-1])] = 0.0
    impulse = (fx[:, :-1] - fx[:, 1:]) + (fy[:-1, :] - fy[1:, :])  # net inflow per cell
    plug = disc(X, Y, 0.45, 0.55, 0.25) & mask
    u = np.where(plug, 1.0, X + 2 * Y)
    ids = find_plugs_2d(u, mask)
    dt, m = 0.01, 0.5 * dx * dy
    forcing = np.full(u.shape, 0.3 * m)
    (r,) = plug_table_2d(0.2, u, ids, mask, x, y, dx, dy, m, friction_impulse=impulse,
                         forcing_impulse=forcing, step_dt=dt, wall_cells=walls)  # fmt: skip
    # flux through the outline, from the face arrays directly
    p = np.pad(plug, 1)
    into_x = fx * (p[1:-1, 1:] & ~p[1:-1, :-1]) - fx * (p[1:-1, :-1] & ~p[1:-1, 1:])
    into_y = fy * (p[1:, 1:-1] & ~p[:-1, 1:-1]) - fy * (p[:-1, 1:-1] & ~p[1:, 1:-1])
    outline = into_x.sum() + into_y.sum()
    assert r["friction_force"] == pytest.approx(outline / dt, rel=1e-12)
    n = np.count_nonzero(plug)
    assert r["acceleration"] == pytest.approx((outline + 0.3 * m * n) / (dt * m * n), rel=1e-12)
    assert r["mass"] == pytest.approx(m * n, rel=1e-14) and r["time"] == 0.2


# --- ψ --------------------------------------------------------------------------------------------


def test_psi_of_linear_and_quadratic_fields():
    x, y, dx, dy, X, Y = grid(16, 12, 1.0, 0.6)
    mask = np.ones(X.shape, bool)
    psi = psi_2d(2.0 * X - 3.0 * Y, mask, dx, dy)
    np.testing.assert_allclose(psi, 0.5 * (2.0**2 + 3.0**2), rtol=1e-12)  # walls too
    c = 1.5
    psi_q = psi_2d(c * X**2, mask, dx, dy)
    # mean of the two face values ½(2c x_f)²: ½(∂v)² + (h²/8)(∂²v)² in the interior
    expected = 0.5 * (2 * c * X) ** 2 + dx**2 / 8 * (2 * c) ** 2
    np.testing.assert_allclose(psi_q[:, 1:-1], expected[:, 1:-1], rtol=1e-12)
    # a wall cell uses its one face: ½(2c x_{1/2... })² of the face beside it
    np.testing.assert_allclose(psi_q[:, 0], 0.5 * (2 * c * dx) ** 2, rtol=1e-12)
    # periodic: the wrap faces make every column an interior one
    L = 1.0
    u = np.sin(2 * np.pi * X / L)
    psi_p = psi_2d(u, mask, dx, dy, periodic=(True, False))
    right = 0.5 * ((np.roll(u, -1, 1) - u) / dx) ** 2
    np.testing.assert_allclose(psi_p, 0.5 * (right + np.roll(right, 1, 1)), rtol=1e-12)
    # outside the mask: NaN, and no face to it
    mask[:, 8:] = False
    psi_m = psi_2d(2.0 * X - 3.0 * Y, mask, dx, dy)
    assert np.all(np.isnan(psi_m[:, 8:]))
    np.testing.assert_allclose(psi_m[:, :8], 6.5, rtol=1e-12)


def test_psi_is_exactly_zero_inside_uniform_regions():
    x, y, dx, dy, X, Y = grid(30, 30)
    plug = disc(X, Y, 0.5, 0.5, 0.3)
    u = np.where(plug, 0.123456789, np.sin(5 * X) * np.cos(3 * Y))
    psi = psi_2d(u, np.ones(u.shape, bool), dx, dy)
    core = (
        plug
        & np.roll(plug, 1, 0)
        & np.roll(plug, -1, 0)
        & np.roll(plug, 1, 1)
        & np.roll(plug, -1, 1)
    )
    assert np.all(psi[core] == 0.0)
    assert np.all(psi[plug & ~core] > 0)  # edge cells carry half the edge face
    assert np.all(psi[~plug] > 0)


# --- (PsiNormal): the plug's area rate on the exact axisymmetric solution ---------------------------

KW = dict(friction=0.5, normal_stress=1.0, density=1.0, alpha=0.5, x0=0.5)


def paraboloid_snapshots(n, times, half=0.6):
    """Exact round-duct flow from v₀ = U − α r²/x₀² (docs/axisymmetric.md) at cell centres.

    Plug r < R(t) at V(t), outer flow v₀ + (g − γp/(ρr))t, exactly uniform plug values.
    """
    h = 2 * half / n
    x = -half + (np.arange(n) + 0.5) * h
    X, Y = np.meshgrid(x, x)
    r = np.hypot(X, Y)
    mask = r < half
    c = KW["friction"] * KW["normal_stress"] / KW["density"]
    us = []
    for t in times:
        R = float(analytic.paraboloid_plug_radius(t, **KW))
        V = float(analytic.paraboloid_plug_velocity(t, U=1.0, gravity=9.81, **KW))
        outer = 1.0 - KW["alpha"] * r**2 / KW["x0"] ** 2 + (9.81 - c / np.maximum(r, h)) * t
        us.append(np.where(r < R, V, outer))
    return x, h, mask, np.array(us)


def psi_normal_ratios(n, times):
    x, h, mask, us = paraboloid_snapshots(n, times)
    tracker = PlugTracker2D()
    id_maps, rows, psi = [], [], []
    for t, u in zip(times, us, strict=True):
        ids = tracker.assign(find_plugs_2d(u, mask), t)
        id_maps.append(ids)
        rows += plug_table_2d(t, u, ids, mask, x, x, h, h, h * h)
        psi.append(psi_2d(u, mask, h, h))
    assert [e[1] for e in tracker.events] == ["nucleation"]  # one plug, id 0, throughout
    add_area_rates_2d(rows, times, np.array(id_maps), np.array(psi), us, h, h)
    rows = rows[1:-1]  # centred differences only
    R = analytic.paraboloid_plug_radius(times, **KW)
    exact = np.pi * (R[2:] ** 2 - R[:-2] ** 2) / (times[2:] - times[:-2])
    tracked = np.array([r["area_rate"] for r in rows]) / exact
    weak = np.array([r["psi_area_rate"] for r in rows]) / exact
    return tracked, weak, R / h


def test_psi_normal_area_rate_matches_the_paraboloid_plug():
    """∮Vₙ ds from (PsiNormal) in weak form against dA/dt of R³ = 2γp x₀² t/(ρα).

    Measured (t = 0.01 … 0.05, R = 0.17 … 0.29): at n = 128 (R/h = 18 … 31) the weak form is
    within 3.5 % of the exact rate at every time (mean 0.992, std 1.4 %), while the tracked
    centred difference of the area is off by up to 14 % (std 5.5 %: whole rings of cells
    join at once).  At n = 64 (R/h = 9 … 16) the weak form is within 13 % (mean 0.95), at
    n = 192 (R/h = 27 … 47) within 1.9 % (mean 1.001): the error is O(h/R).
    """
    times = np.linspace(0.01, 0.05, 21)
    tracked, weak, r_cells = psi_normal_ratios(128, times)
    assert r_cells.min() > 18
    assert np.all(np.abs(weak - 1) < 0.04) and abs(np.mean(weak) - 1) < 0.015
    assert np.std(weak) < 0.3 * np.std(tracked)  # far smoother than counting cells
    assert abs(np.mean(tracked) - 1) < 0.05  # the tracked rate is right on average
    tracked64, weak64, _ = psi_normal_ratios(64, times)
    assert np.max(np.abs(weak - 1)) < np.max(np.abs(weak64 - 1))  # converges with R/h


def test_psi_area_rate_needs_a_clean_band():
    x, h, mask, us = paraboloid_snapshots(64, [0.02, 0.024])
    labs = [find_plugs_2d(u, mask) for u in us]
    psi = [psi_2d(u, mask, h, h) for u in us]
    kw = dict(u_before=us[0], u_after=us[1])
    assert np.isfinite(psi_area_rate(psi[0], psi[1], labs[0], labs[1], 0, 0.004, h, h, **kw))
    assert np.isnan(psi_area_rate(psi[0], psi[1], labs[0], labs[1], 5, 0.004, h, h, **kw))
    crowded = labs[1].copy()
    crowded[np.flatnonzero((labs[1] >= 0).any(axis=1))[0] - 2, 30:34] = 1  # another plug beside it
    assert np.isnan(psi_area_rate(psi[0], psi[1], labs[0], crowded, 0, 0.004, h, h, **kw))
