"""Issue 11, item 3: 2D plug edges to better than a cell, from the level set of the outer field.

The free disc of the issue: radius 1, free wall, v₀ = 1 − r², γp/ρ = 0.02.  The axisymmetric
law (docs/axisymmetric.md) gives the plug radius exactly: R³ = 2γp t/(ρk) with k = 1, so
R(0.25) = 0.01^(1/3) = 0.2154.  The fused cells miss it by 4–7 % (a cell or two); the sub-cell
edge must not.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import map_coordinates

import davinci_fluids as dv
from davinci_fluids.analysis.plug_table import plug_table
from davinci_fluids.analysis.plugs2d import subcell_plug_fraction, subcell_shape

pytestmark = pytest.mark.exact

R_LAW = (2 * 0.02 * 0.25) ** (1 / 3)


def _disc_config(cells: int, velocity: str, snapshots: int) -> dict:
    """The free disc of radius 1, γp/ρ = 0.02, to t = 0.25 in 50 steps at tolerance 1e-8."""
    return {
        "material": {"density": 1.0, "friction": 0.5, "normal_stress": 0.04},
        "forcing": {"gravity": 0.0},
        "geometry": {"kind": "duct", "shape": "disk", "radius": 1.0, "cells": [cells, cells]},
        "walls": {"type": "free"},
        "initial": {"velocity": velocity},
        "run": {"t_end": 0.25, "dt": 0.005, "snapshots": snapshots, "tolerance": 1e-8},
        "output": {"figures": False},
    }


@functools.cache
def _free_disc(cells: int):
    return dv.run(_disc_config(cells, "1 - (x**2 + y**2)", 2))


def _central(ds, cells):
    """(u, plug cells, fraction, X, Y, h) of the plug at the centre at t = 0.25."""
    u = ds.velocity.values[-1]
    ids = ds.plug_id.values[-1]
    x, y = ds.x.values, ds.y.values
    X, Y = np.meshgrid(x, y)
    h = float(x[1] - x[0])
    plug = ids == ids[cells // 2, cells // 2]
    frac = subcell_plug_fraction(u, plug, np.hypot(X, Y) < 1.0, h, h)
    return u, plug, frac, x, y, h


def _ray_radius(field, x, y, h, angles) -> float:
    """Mean distance from the centre to where the bilinear interpolant of ``field`` falls
    through ½, along rays at ``angles``."""
    radii = []
    r = np.linspace(0.0, 0.5, 5001)
    for a in angles:
        f = map_coordinates(field.astype(float), [(r * np.sin(a) - y[0]) / h,
                                                  (r * np.cos(a) - x[0]) / h], order=1)  # fmt: skip
        k = int(np.argmax(f < 0.5))
        radii.append(r[k - 1] + (f[k - 1] - 0.5) / (f[k - 1] - f[k]) * (r[k] - r[k - 1]))
    return float(np.mean(radii))


#: rays within ±4° of the axes, and of the diagonals
AXES = np.concatenate([np.radians([-4, -2, 0, 2, 4]) + k * np.pi / 2 for k in range(4)])
DIAGONALS = AXES + np.pi / 4


@pytest.mark.parametrize("cells", [64, 128, pytest.param(256, marks=pytest.mark.slow)])
def test_the_subcell_radius_of_the_free_disc_plug_meets_the_law(cells):
    """Sub-cell R_eq: +0.62 % / −0.56 % / −0.18 % at 64² / 128² / 256² (cells: −4.6 / −7.4 /
    −4.4 %).  The goal: 1 % at 128², 0.5 % at 256²."""
    ds = _free_disc(cells)
    _, plug, frac, x, y, h = _central(ds, cells)
    r_sub = np.sqrt(frac.sum() * h * h / np.pi)
    r_cells = np.sqrt(plug.sum() * h * h / np.pi)
    bound = {64: 0.01, 128: 0.01, 256: 0.005}[cells]
    assert abs(r_sub / R_LAW - 1) <= bound
    assert abs(r_sub - R_LAW) < abs(r_cells - R_LAW)  # and better than the fused cells
    # the plug table reports it too
    last = plug_table(ds)["time"] == plug_table(ds)["time"].max()
    pid = ds.plug_id.values[-1][cells // 2, cells // 2]
    k = int(np.flatnonzero(last & (plug_table(ds)["plug_id"] == pid))[0])
    assert plug_table(ds)["subcell_equivalent_radius"][k] == pytest.approx(r_sub, rel=1e-12)
    assert plug_table(ds)["equivalent_radius"][k] == pytest.approx(r_cells, rel=1e-12)


@pytest.mark.parametrize("cells", [64, 128, pytest.param(256, marks=pytest.mark.slow)])
def test_the_subcell_plug_is_round(cells):
    """Radius along the axes minus along the diagonals: +0.16 h / +0.17 h / +0.03 h with the
    sub-cell edge, against +1.0 h / +2.3 h / +2.75 h for the fused cells."""
    _, plug, frac, x, y, h = _central(_free_disc(cells), cells)
    sub = _ray_radius(frac, x, y, h, AXES) - _ray_radius(frac, x, y, h, DIAGONALS)
    fused = _ray_radius(plug, x, y, h, AXES) - _ray_radius(plug, x, y, h, DIAGONALS)
    assert abs(sub) < 0.5 * h
    assert abs(sub) < abs(fused)


def test_the_fraction_is_exact_for_a_plug_in_an_exactly_quadratic_outer_field():
    """A plug at a maximum of an exactly quadratic field (plug value V on the disc where the
    field exceeds V): the fitted quadratics are exact, so the sub-cell area is the disc's
    area to the sub-sampling (8² points per cell), whatever cells the solver fused."""
    n, h = 64, 1.0 / 32
    x = (np.arange(n) + 0.5) * h - 1.0
    X, Y = np.meshgrid(x, x)
    radius = 0.3
    field = 1.0 - (X**2 + Y**2)
    value = 1.0 - radius**2
    mask = np.ones((n, n), bool)
    for shrink in (0.0, 1.5 * h):  # fused cells exact, or a cell and a half short
        plug = np.hypot(X, Y) <= radius - shrink
        # the unfused cells inside the true edge carry a small defect below V (as the
        # solver's straddling cells do); the field outside the edge is exact
        u = np.where(plug, value, np.where(field >= value, value - 1e-6, field))
        area = subcell_plug_fraction(u, plug, mask, h, h).sum() * h * h
        assert area == pytest.approx(np.pi * radius**2, rel=0.01)


#: the elliptic plug's window: from t = 0.125 to 1, over which it doubles in size (R ∝ t^⅓);
#: from there on its short semi-axis spans at least 9 cells at 128²
ELLIPSE_WINDOW = (0.125, 1.0)


@functools.cache
def _elliptic_shapes(cells: int) -> dict[str, np.ndarray]:
    """The central plug of v₀ = 1 − (2x² + y²) in the free disc, t = 1/16 … 1: its aspect
    ratio and orientation from the plug table (moments of the sub-cell region), the same
    moments of the fused cells, and the ray ratio (x half-extent over y half-extent along
    the axes) of the sub-cell fraction."""
    cfg = _disc_config(cells, "1 - (2*x**2 + y**2)", 17)
    cfg["run"]["t_end"] = 1.0
    ds = dv.run(cfg)
    table = plug_table(ds)
    x, y = ds.x.values, ds.y.values
    X, Y = np.meshgrid(x, y)
    h = float(x[1] - x[0])
    out: dict[str, list] = {k: [] for k in ("time", "aspect", "orientation", "fused", "rays")}
    for j in range(1, ds.sizes["time"]):
        t = float(ds.time.values[j])
        ids = ds.plug_id.values[j]
        pid = ids[cells // 2, cells // 2]
        k = int(np.flatnonzero((table["time"] == t) & (table["plug_id"] == pid))[0])
        plug = ids == pid
        frac = subcell_plug_fraction(ds.velocity.values[j], plug, np.hypot(X, Y) < 1.0, h, h)
        cx, cy = table["centroid_x"][k], table["centroid_y"][k]
        out["time"].append(t)
        out["aspect"].append(table["subcell_aspect_ratio"][k])
        out["orientation"].append(table["subcell_orientation"][k])
        out["fused"].append(subcell_shape(plug.astype(float), cx, cy, x, y, h, h)[0])
        out["rays"].append(_ray_radius(frac, x, y, h, [0.0, np.pi])
                           / _ray_radius(frac, x, y, h, [np.pi / 2, -np.pi / 2]))  # fmt: skip
    return {k: np.array(v) for k, v in out.items()}


def _spread(r: np.ndarray) -> float:
    return float(np.ptp(r) / np.mean(r))


def _in_window(shapes: dict[str, np.ndarray], key: str) -> np.ndarray:
    t = shapes["time"]
    return shapes[key][(t >= ELLIPSE_WINDOW[0] - 1e-9) & (t <= ELLIPSE_WINDOW[1] + 1e-9)]


@pytest.mark.slow
@pytest.mark.parametrize("cells", [128, 256])
def test_an_elliptic_plug_keeps_its_aspect_ratio_within_2_percent(cells):
    """The plug of an exactly quadratic maximum is self-similar (THEORY.md §4.4: the flow is
    invariant under x → bx, t → b³t, v → b²v): its aspect ratio is constant in time.  Over
    t ∈ [0.125, 1] (the plug doubles in size) the sub-cell aspect ratio spreads by 1.2 % at
    128² and 0.5 % at 256² (the fused cells' moments: 6.6 % and 1.2 %); its major axis is y,
    the less curved direction.  Earlier, while the short semi-axis spans fewer than 9 cells at
    128², the ratio is low by up to 4 % (docs/duct.md, "Plug growth")."""
    shapes = _elliptic_shapes(cells)
    aspect = _in_window(shapes, "aspect")
    assert _spread(aspect) <= 0.02
    assert _spread(aspect) < _spread(_in_window(shapes, "fused"))
    assert np.all((aspect > 0.8) & (aspect < 0.9))  # narrower along the more curved x
    assert np.allclose(np.abs(_in_window(shapes, "orientation")), np.pi / 2, atol=0.01)


@pytest.mark.slow
def test_the_elliptic_plug_s_aspect_ratio_converges():
    """The two grids' ratios over the window agree to 0.5 % (means 0.863 and 0.863; at 512²
    0.861–0.863 over t ∈ [0.1, 0.25], docs/duct.md): the constant is the shape's, not the
    grid's."""
    coarse, fine = (_in_window(_elliptic_shapes(n), "aspect") for n in (128, 256))
    assert np.mean(coarse) == pytest.approx(np.mean(fine), rel=0.005)


@pytest.mark.slow
def test_the_subcell_edge_moves_at_the_law_s_speed():
    """The mean normal speed of the sub-cell edge (its area rate over its perimeter, centred
    differences over ±0.025 s) against dR/dt = R/(3t): −1.5 % at t = 0.125 and +0.6 % at
    t = 0.25 at 128² (the fused cells' rate over 2πR_eq: +6 % and −35 %)."""
    ds = dv.run(_disc_config(128, "1 - (x**2 + y**2)", 11))
    t, pid = plug_table(ds)["time"], plug_table(ds)["plug_id"]
    for j in (5, 10):
        centre = ds.plug_id.values[j][64, 64]
        k = int(np.flatnonzero((t == ds.time.values[j]) & (pid == centre))[0])
        radius = (2 * 0.02 * t[k]) ** (1 / 3)
        exact = radius / (3 * t[k])
        speed = plug_table(ds)["subcell_normal_speed"][k]
        cells = plug_table(ds)["area_rate"][k] / (
            2 * np.pi * plug_table(ds)["equivalent_radius"][k]
        )
        assert speed == pytest.approx(exact, rel=0.03)
        assert abs(speed - exact) < abs(cells - exact)
        assert plug_table(ds)["subcell_perimeter"][k] == pytest.approx(
            2 * np.pi * radius, rel=0.02
        )


@settings(max_examples=60, deadline=None)
@given(a=st.integers(1, 12), b=st.integers(1, 12), i0=st.integers(0, 19), j0=st.integers(0, 15),
       periodic=st.booleans())  # fmt: skip
def test_the_shape_of_a_rectangle_of_whole_cells_is_exact(a, b, i0, j0, periodic):
    """A plug of a × b whole cells has the moments of the rectangle (each cell's own moment
    included), so its aspect ratio is min(a, b)/max(a, b) to round-off and its major axis the
    longer side; across a periodic edge it is the same plug."""
    nx, ny, h = 20, 16, 0.1
    x = (np.arange(nx) + 0.5) * h
    y = (np.arange(ny) + 0.5) * h
    fraction = np.zeros((ny, nx))
    if not periodic:
        i0, j0 = min(i0, nx - a), min(j0, ny - b)
    rows, cols = (np.arange(j0, j0 + b) % ny), (np.arange(i0, i0 + a) % nx)
    fraction[np.ix_(rows, cols)] = 1.0
    # the reference point a cell and a half off the centre: the moments are central anyway
    cx = ((i0 + 0.5 * a + 1.5) * h) % (nx * h)
    cy = ((j0 + 0.5 * b - 1.5) * h) % (ny * h)
    aspect, orientation = subcell_shape(fraction, cx, cy, x, y, h, h, (periodic, periodic))
    assert aspect == pytest.approx(min(a, b) / max(a, b), rel=1e-12)
    if a == b:
        assert np.isnan(orientation)
    else:
        assert abs(orientation) == pytest.approx(0.0 if a > b else np.pi / 2, abs=1e-12)


def test_the_shape_of_a_rotated_ellipse():
    """The fraction of a sampled ellipse of semi-axes 0.3 and 0.6 rotated by 30°: aspect
    0.5 and orientation 30° to the sampling (16² points per cell, 80² cells); a band along a
    periodic axis has no shape."""
    n, h, sub = 80, 2.0 / 80, 16
    x = (np.arange(n) + 0.5) * h - 1.0
    offsets = ((np.arange(sub) + 0.5) / sub - 0.5) * h
    fine = (x[:, None] + offsets[None, :]).ravel()
    FX, FY = np.meshgrid(fine, fine)
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    inside = ((c * FX + s * FY) / 0.6) ** 2 + ((-s * FX + c * FY) / 0.3) ** 2 <= 1.0
    fraction = inside.reshape(n, sub, n, sub).mean(axis=(1, 3))
    aspect, orientation = subcell_shape(fraction, 0.0, 0.0, x, x, h, h)
    assert aspect == pytest.approx(0.5, rel=2e-3)
    assert orientation == pytest.approx(np.pi / 6, abs=2e-3)
    # the moments are about the region's own centroid: a reference point a few cells off (as
    # a plug's cell centroid is off its sub-cell centroid) changes nothing but round-off
    for ref in ((0.07, -0.05), (-0.2, 0.13)):
        moved = subcell_shape(fraction, *ref, x, x, h, h)
        assert moved == pytest.approx((aspect, orientation), rel=1e-12)
        moved = subcell_shape(fraction, *ref, x, x, h, h, (True, True))  # far from the edges
        assert moved == pytest.approx((aspect, orientation), rel=1e-12)
    band = np.zeros((n, n))
    band[30:40, :] = 1.0
    assert np.isnan(subcell_shape(band, 0.0, 0.0, x, x, h, h, (True, False), (True, False))[0])
