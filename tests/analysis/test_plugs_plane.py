"""Plane plugs: labels across periodic edges, the rigid fit, the discrete Gauss theorem of the
boundary forces, ids over time, ψ and (PsiNormal)."""

from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from davinci_fluids.analysis.plugs_plane import (
    PlaneTracking,
    boundary_force,
    label_plane_plugs,
    link_components,
    plane_plug_records,
    plane_plug_table,
    plug_records_columns,
    psi_normal_speed,
    psi_plane,
)

pytestmark = pytest.mark.exact

FAST = settings(max_examples=60, deadline=None)


def grid(nx, ny, x0=0.0, y0=0.0, hx=0.1, hy=0.07):
    x = x0 + (np.arange(nx) + 0.5) * hx
    y = y0 + (np.arange(ny) + 0.5) * hy
    X, Y = np.meshgrid(x, y, indexing="ij")  # (nx, ny): axis 0 is x
    return x, y, hx, hy, X, Y


def flood_fill_labels(rigid, periodic, min_cells=1):
    """Reference: breadth-first search from each unvisited rigid cell in C order."""
    nx, ny = rigid.shape
    out = np.zeros((nx, ny), dtype=int)
    seen = np.zeros((nx, ny), dtype=bool)
    k = 0
    for i0 in range(nx):
        for j0 in range(ny):
            if not rigid[i0, j0] or seen[i0, j0]:
                continue
            seen[i0, j0] = True
            comp, queue = [], deque([(i0, j0)])
            while queue:
                i, j = queue.popleft()
                comp.append((i, j))
                for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                    a, b = i + di, j + dj
                    if periodic[0]:
                        a %= nx
                    if periodic[1]:
                        b %= ny
                    if 0 <= a < nx and 0 <= b < ny and rigid[a, b] and not seen[a, b]:
                        seen[a, b] = True
                        queue.append((a, b))
            if len(comp) >= min_cells:
                k += 1
                for c in comp:
                    out[c] = k
    return out


def cell_divergence_sum(inside, tx, ty, hx, hy, periodic):
    """Σ over the cells of `inside` of their own face differences (cell k: faces k, k+1)."""
    nx, ny = inside.shape
    total = np.zeros(2)
    for i, j in zip(*np.nonzero(inside), strict=True):
        hi_x = (i + 1) % tx.shape[1]
        hi_y = (j + 1) % ty.shape[2]
        total += (tx[:, hi_x, j] - tx[:, i, j]) * hy + (ty[:, i, hi_y] - ty[:, i, j]) * hx
    return total


def face_shapes(nx, ny, periodic):
    nfx = nx if periodic[0] else nx + 1
    nfy = ny if periodic[1] else ny + 1
    return (2, nfx, ny), (2, nx, nfy)


# --- labels ----------------------------------------------------------------------------------


def test_a_plug_across_the_periodic_edges_is_one_plug():
    rigid = np.zeros((6, 5), dtype=bool)
    rigid[[0, 0, 5, 5], [0, 4, 0, 4]] = True  # the four corners
    lab = label_plane_plugs(rigid, periodic=(True, True))
    assert lab.max() == 1 and np.array_equal(lab > 0, rigid)
    assert label_plane_plugs(rigid, periodic=(True, False)).max() == 2  # joined in x only
    assert label_plane_plugs(rigid, periodic=(False, True)).max() == 2
    assert label_plane_plugs(rigid).max() == 4


def test_labels_follow_the_first_cell_faces_only_and_drop_small_components():
    rigid = np.zeros((5, 5), dtype=bool)
    rigid[3:5, 3:5] = True  # 4 cells, first cell (3, 3)
    rigid[0, 2] = rigid[1, 3] = True  # two diagonal neighbours: separate single cells
    lab = label_plane_plugs(rigid)
    assert lab[0, 2] == 1 and lab[1, 3] == 2 and np.all(lab[3:, 3:] == 3)
    big = label_plane_plugs(rigid, min_cells=2)
    assert big.max() == 1 and np.array_equal(big == 1, lab == 3)


@FAST
@given(
    shape=st.tuples(st.integers(1, 7), st.integers(1, 7)),
    density=st.floats(0.0, 1.0),
    min_cells=st.integers(1, 4),
    seed=st.integers(0, 2**32 - 1),
)
def test_link_components_against_a_search_over_the_links(shape, density, min_cells, seed):
    """Random links (link_x[i, j] joins (i, j) to (i + 1 mod nx, j), link_y likewise): the
    labels of a breadth-first search over the links, numbered by their first cell in C order,
    components below ``min_cells`` and cells without a link dropped."""
    rng = np.random.default_rng(seed)
    nx, ny = shape
    link_x, link_y = rng.random(shape) < density, rng.random(shape) < density
    neighbours = {(i, j): [] for i in range(nx) for j in range(ny)}
    for i, j in zip(*np.nonzero(link_x), strict=True):
        neighbours[i, j].append(((i + 1) % nx, j))
        neighbours[(i + 1) % nx, j].append((i, j))
    for i, j in zip(*np.nonzero(link_y), strict=True):
        neighbours[i, j].append((i, (j + 1) % ny))
        neighbours[i, (j + 1) % ny].append((i, j))
    expected = np.zeros(shape, dtype=int)
    seen, k = set(), 0
    for start in sorted(neighbours):
        if start in seen or not neighbours[start]:
            continue
        comp, queue = [], deque([start])
        seen.add(start)
        while queue:
            cell = queue.popleft()
            comp.append(cell)
            for other in neighbours[cell]:
                if other not in seen:
                    seen.add(other)
                    queue.append(other)
        if len(comp) >= min_cells:
            k += 1
            for cell in comp:
                expected[cell] = k
    np.testing.assert_array_equal(link_components(link_x, link_y, min_cells), expected)


def test_a_one_cell_wide_periodic_axis_has_no_self_face():
    rigid = np.array([[True, False, True, True]])  # nx = 1
    lab = label_plane_plugs(rigid, periodic=(True, True))
    assert lab.tolist() == [[1, 0, 1, 1]]  # joined across the y seam only


@FAST
@given(
    nx=st.integers(1, 7), ny=st.integers(1, 7), px=st.booleans(), py=st.booleans(),
    fill=st.floats(0.2, 0.8), min_cells=st.integers(1, 3), seed=st.integers(0, 2**32 - 1),
)  # fmt: skip
def test_labels_equal_a_flood_fill(nx, ny, px, py, fill, min_cells, seed):
    rigid = np.random.default_rng(seed).random((nx, ny)) < fill
    lab = label_plane_plugs(rigid, (px, py), min_cells)
    assert np.array_equal(lab, flood_fill_labels(rigid, (px, py), min_cells))


# --- the plug table: rigid motion ------------------------------------------------------------


def rotating(X, Y, centre, V, omega, lengths=None):
    """v = V + ω ẑ × (x − centre), with minimum-image offsets on the periodic axes."""
    rx, ry = X - centre[0], Y - centre[1]
    if lengths is not None:
        lx, ly = lengths
        rx = (rx + lx / 2) % lx - lx / 2 if lx else rx
        ry = (ry + ly / 2) % ly - ly / 2 if ly else ry
    return V[0] - omega * ry, V[1] + omega * rx, rx, ry


def test_a_rigidly_rotating_disc_gives_its_centroid_velocity_and_omega():
    x, y, hx, hy, X, Y = grid(30, 25, x0=-1.0, y0=2.0)
    centre, V, omega = (0.4, 2.9), (0.3, -1.2), 2.5
    disc = (X - centre[0]) ** 2 + (Y - centre[1]) ** 2 < 0.55**2
    rho = 1.0 + 0.3 * np.sin(3 * X) * np.cos(2 * Y)  # non-uniform: the mass centre moves
    # the rotation is about a point other than the mass centre on purpose
    pivot = (0.1, 3.0)
    vx, vy, _, _ = rotating(X, Y, pivot, V, omega)
    lab = label_plane_plugs(disc)
    (row,) = plane_plug_table(lab, rho, vx, vy, x=x, y=y, hx=hx, hy=hy, time=1.5)
    m = rho[disc] * hx * hy
    cx, cy = np.sum(m * X[disc]) / m.sum(), np.sum(m * Y[disc]) / m.sum()
    assert row["time"] == 1.5 and row["label"] == 1
    assert row["cells"] == disc.sum() and row["area"] == pytest.approx(disc.sum() * hx * hy)
    assert row["mass"] == pytest.approx(m.sum(), rel=1e-14)
    assert (row["centroid_x"], row["centroid_y"]) == pytest.approx((cx, cy), rel=1e-13)
    # the velocity of the mass centre of a rigid motion
    vcx, vcy, _, _ = rotating(np.array(cx), np.array(cy), pivot, V, omega)
    assert (row["velocity_x"], row["velocity_y"]) == pytest.approx((vcx, vcy), rel=1e-12)
    assert row["angular_velocity"] == pytest.approx(omega, rel=1e-12)
    assert row["touches_wall"] == 0
    assert np.isnan(row["normal_force_x"]) and np.isnan(row["acceleration_y"])


@pytest.mark.parametrize("corner", [(0.0, 0.0), (3.0, 0.84)])
def test_a_rotating_disc_across_the_periodic_edges(corner):
    nx, ny = 30, 12
    x, y, hx, hy, X, Y = grid(nx, ny)
    lx, ly = nx * hx, ny * hy
    # centre just inside a box corner: the disc lies in all four corners of the box
    centre = (corner[0] + (0.03 if corner[0] == 0 else -0.03), corner[1] + 0.02)
    V, omega = (-0.7, 0.2), -1.7
    vx, vy, rx, ry = rotating(X, Y, centre, V, omega, lengths=(lx, ly))
    disc = rx**2 + ry**2 < 0.3**2
    assert disc[0, 0] and disc[-1, -1]  # it does cross both seams
    lab = label_plane_plugs(disc, periodic=(True, True))
    assert lab.max() == 1
    rho = np.full(disc.shape, 2.0)
    (row,) = plane_plug_table(lab, rho, vx, vy, x=x, y=y, hx=hx, hy=hy, periodic=(True, True))
    # mass centre: the centre plus the mean offset, wrapped into the box
    cx = (centre[0] + rx[disc].mean()) % lx
    cy = (centre[1] + ry[disc].mean()) % ly
    assert 0 <= row["centroid_x"] < lx and 0 <= row["centroid_y"] < ly
    assert (row["centroid_x"], row["centroid_y"]) == pytest.approx((cx, cy), abs=1e-12)
    assert row["angular_velocity"] == pytest.approx(omega, rel=1e-12)
    vcx = V[0] - omega * ry[disc].mean()
    vcy = V[1] + omega * rx[disc].mean()
    assert (row["velocity_x"], row["velocity_y"]) == pytest.approx((vcx, vcy), rel=1e-12)
    assert row["touches_wall"] == 0
    # the same disc without periodicity in y is cut in two plugs, both on a wall
    rows = plane_plug_table(
        label_plane_plugs(disc, periodic=(True, False)), rho, vx, vy,
        x=x, y=y, hx=hx, hy=hy, periodic=(True, False),
    )  # fmt: skip
    assert len(rows) == 2 and all(r["touches_wall"] == 1 for r in rows)


def test_a_band_around_a_periodic_axis_gets_a_circular_centroid():
    x, y, hx, hy, X, Y = grid(8, 6)
    band = np.zeros((8, 6), dtype=bool)
    band[:, 2:4] = True  # every column: closes around x
    lab = label_plane_plugs(band, periodic=(True, False))
    ones = np.ones(band.shape)
    (row,) = plane_plug_table(lab, ones, ones, 0 * ones, x=x, y=y, hx=hx, hy=hy,
                              periodic=(True, False))  # fmt: skip
    assert row["centroid_y"] == pytest.approx(3 * hy)
    assert row["centroid_x"] == pytest.approx(4 * hx)  # uniform band: the box centre
    assert row["angular_velocity"] == pytest.approx(0.0, abs=1e-14)
    assert row["touches_wall"] == 0


def test_a_plug_over_every_column_that_does_not_close_is_not_a_band():
    """Occupying every column of a periodic axis is not wrapping around it: no seam face of the
    plug joins its cells here, so its centroid is the plain mean (a circular one is wrong)."""
    x, y, hx, hy, X, Y = grid(6, 4)
    rigid = np.zeros((6, 4), dtype=bool)
    rigid[0:5, 0] = rigid[4, 1] = rigid[4:6, 2] = True  # columns 0..5, seam (5, 2)–(0, 2) open
    lab = label_plane_plugs(rigid, periodic=(True, False))
    assert lab.max() == 1
    ones = np.ones(rigid.shape)
    (row,) = plane_plug_table(lab, ones, ones, ones, x=x, y=y, hx=hx, hy=hy,
                              periodic=(True, False))  # fmt: skip
    assert row["centroid_x"] == pytest.approx(X[rigid].mean(), rel=1e-14)
    assert row["centroid_y"] == pytest.approx(Y[rigid].mean(), rel=1e-14)


def test_a_one_cell_plug_has_no_angular_velocity():
    x, y, hx, hy, X, Y = grid(4, 4)
    lab = np.zeros((4, 4), dtype=int)
    lab[0, 1] = 1
    ones = np.ones((4, 4))
    (row,) = plane_plug_table(lab, ones, ones, ones, x=x, y=y, hx=hx, hy=hy)
    assert np.isnan(row["angular_velocity"]) and row["touches_wall"] == 1
    assert (row["centroid_x"], row["centroid_y"]) == pytest.approx((x[0], y[1]), rel=1e-15)
    with pytest.raises(ValueError, match="≥ 0"):
        plane_plug_table(lab - 1, ones, ones, ones, x=x, y=y, hx=hx, hy=hy)


# --- forces ----------------------------------------------------------------------------------


@FAST
@given(
    nx=st.integers(1, 6), ny=st.integers(1, 6), px=st.booleans(), py=st.booleans(),
    fill=st.floats(0.0, 1.0), seed=st.integers(0, 2**32 - 1),
)  # fmt: skip
def test_the_boundary_force_is_the_sum_of_the_cell_divergences(nx, ny, px, py, fill, seed):
    """Discrete Gauss: Σ over ∂Ω of ±S·e ℓ = Σ over Ω of the cells' face differences."""
    rng = np.random.default_rng(seed)
    hx, hy = 0.3, 0.2
    sx, sy = face_shapes(nx, ny, (px, py))
    tx, ty = rng.normal(size=sx), rng.normal(size=sy)
    inside = rng.random((nx, ny)) < fill  # any set: connected or not, walls or not
    labels = np.where(inside, 3, rng.integers(0, 3, size=(nx, ny)))  # other labels around
    got = boundary_force(labels, 3, tx, ty, hx, hy, (px, py))
    want = cell_divergence_sum(inside, tx, ty, hx, hy, (px, py))
    assert got == pytest.approx(tuple(want), abs=1e-12 * (1 + np.abs(tx).sum() + np.abs(ty).sum()))


@FAST
@given(
    px=st.booleans(), py=st.booleans(), fill=st.floats(0.2, 0.8),
    seed=st.integers(0, 2**32 - 1),
)  # fmt: skip
def test_the_table_forces_are_the_boundary_forces(px, py, fill, seed):
    rng = np.random.default_rng(seed)
    nx, ny = 7, 5
    x, y, hx, hy, X, Y = grid(nx, ny)
    sx, sy = face_shapes(nx, ny, (px, py))
    normal = (rng.normal(size=sx), rng.normal(size=sy))
    friction = (rng.normal(size=sx), rng.normal(size=sy))
    lab = label_plane_plugs(rng.random((nx, ny)) < fill, (px, py))
    rho = 1 + rng.random((nx, ny))
    rows = plane_plug_table(lab, rho, X, Y, x=x, y=y, hx=hx, hy=hy, periodic=(px, py),
                            traction_normal=normal, traction_friction=friction)  # fmt: skip
    assert [r["label"] for r in rows] == list(range(1, lab.max() + 1))
    for r in rows:
        fn = boundary_force(lab, r["label"], *normal, hx, hy, (px, py))
        ff = boundary_force(lab, r["label"], *friction, hx, hy, (px, py))
        assert (r["normal_force_x"], r["normal_force_y"]) == pytest.approx(fn, abs=1e-13)
        assert (r["friction_force_x"], r["friction_force_y"]) == pytest.approx(ff, abs=1e-13)
        accel = (np.add(fn, ff)) / r["mass"]
        assert (r["acceleration_x"], r["acceleration_y"]) == pytest.approx(tuple(accel))


def uniform_faces(nx, ny, periodic, S):
    """S·e_x and S·e_y of one constant stress S (2×2) on every face."""
    sx, sy = face_shapes(nx, ny, periodic)
    tx = np.broadcast_to(np.asarray(S)[:, 0][:, None, None], sx).copy()
    ty = np.broadcast_to(np.asarray(S)[:, 1][:, None, None], sy).copy()
    return tx, ty


def test_a_uniform_stress_pushes_no_plug_and_a_wall_its_excess_stress():
    nx, ny, hx, hy = 8, 6, 0.5, 0.25
    S = np.array([[-3.0, 0.7], [0.7, -2.0]])  # pressure and a shear, tension-positive
    tx, ty = uniform_faces(nx, ny, (False, False), S)
    lab = np.zeros((nx, ny), dtype=int)
    lab[2:5, 1:4] = 1  # interior
    lab[0:2, 2:6] = 2  # on the low-x wall (2 rows of it) and the high-y wall (2 cells)
    for label in (1, 2):  # ∇·S = 0: no net force, walls or not
        assert boundary_force(lab, label, tx, ty, hx, hy) == pytest.approx((0, 0), abs=1e-14)
    # a wall that pushes with another stress: the plug feels the excess on its wall faces
    Sw = np.array([[-5.0, 0.0], [0.0, -4.5]])
    tx[:, 0, :] = Sw[:, 0][:, None]  # the low-x edge, face 0: the plug cell is its high side
    ty[:, :, -1] = Sw[:, 1][:, None]  # the high-y edge, face ny: the plug is on its low side
    want = -(Sw - S)[:, 0] * 4 * hy + (Sw - S)[:, 1] * 2 * hx
    assert boundary_force(lab, 2, tx, ty, hx, hy) == pytest.approx(tuple(want), rel=1e-14)
    assert boundary_force(lab, 1, tx, ty, hx, hy) == pytest.approx((0, 0), abs=1e-14)
    # a pressure p on a plug alone in the box: −p ∮ n ds = 0, and a pressure jump pushes
    p = np.zeros((nx + 1, ny))
    p[:3] = 2.0  # x-faces 0..2: the low faces of column 2 carry p = 2, its high faces 0
    tx = np.stack([-p, np.zeros_like(p)])
    ty = np.zeros((2, nx, ny + 1))
    assert boundary_force(lab, 1, tx, ty, hx, hy) == pytest.approx((2.0 * 3 * hy, 0.0))


def test_the_face_shapes_are_checked():
    lab = np.ones((3, 2), dtype=int)
    with pytest.raises(ValueError, match="tx must have shape"):
        boundary_force(lab, 1, np.zeros((2, 3, 2)), np.zeros((2, 3, 3)), 1.0, 1.0)
    with pytest.raises(ValueError, match="ty must have shape"):
        boundary_force(lab, 1, np.zeros((2, 3, 2)), np.zeros((2, 3, 3)), 1.0, 1.0, (True, True))


# --- tracking --------------------------------------------------------------------------------


def test_a_plug_translating_by_a_cell_keeps_its_id_across_the_seam():
    nx, ny = 10, 6
    tracking = PlaneTracking()
    block = np.zeros((nx, ny), dtype=bool)
    block[6:8, 1:4] = True  # two cells wide along x
    still = np.zeros((nx, ny), dtype=bool)
    still[1, 5] = True  # a second plug that stays put
    ids, still_ids = set(), set()
    for step in range(8):  # columns 6..7 → 13..14 ≡ 3..4: across the x seam
        rigid = np.roll(block, step, axis=0) | still
        id_map = tracking.assign(label_plane_plugs(rigid, (True, False)), time=0.1 * step)
        ids.add(int(id_map[(6 + step) % nx, 2]))
        still_ids.add(int(id_map[1, 5]))
        assert np.count_nonzero(id_map >= 0) == 7
    assert ids == {1} and still_ids == {0}  # the still plug's first cell comes first
    assert [e[1] for e in tracking.events] == ["nucleation", "nucleation"]
    # jumping by its own width (to columns 5..6), it overlaps nothing: the id is lost
    rigid = np.roll(block, 9, axis=0) | still
    id_map = tracking.assign(label_plane_plugs(rigid, (True, False)), time=1.0)
    assert id_map[5, 2] == 2 and id_map[1, 5] == 0
    assert [e[1:] for e in tracking.events if e[0] == 1.0] == [
        ("nucleation", (2,)),
        ("vanish", (1,)),
    ]


def test_merge_and_split_on_constructed_labels():
    tracking = PlaneTracking()
    a = np.zeros((6, 4), dtype=int)
    a[0:2, :] = 1
    a[4:6, :] = 2
    m0 = tracking.assign(a, time=0.0)
    merged = np.zeros_like(a)
    merged[0:6, 1:3] = 5  # any positive label: one plug over both
    m1 = tracking.assign(merged, time=1.0)
    assert set(np.unique(m1[m1 >= 0])) == {int(m0[0, 0])}  # the smaller id survives
    split = np.zeros_like(a)
    split[0:3, 1:3] = 1
    split[4:5, 1:3] = 2  # the smaller part gets a new id
    m2 = tracking.assign(split, time=2.0)
    assert m2[0, 1] == m0[0, 0] and m2[4, 1] == 2
    m3 = tracking.assign(np.zeros_like(a), time=3.0)
    assert np.all(m3 == -1)
    assert tracking.events == [
        (0.0, "nucleation", (0,)), (0.0, "nucleation", (1,)),
        (1.0, "merge", (0, 1)),
        (2.0, "split", (0, 2)),
        (3.0, "vanish", (0,)), (3.0, "vanish", (2,)),
    ]  # fmt: skip
    assert np.array_equal(tracking.previous, m3)


def test_records_of_a_moving_plug():
    nx, ny = 12, 8
    x, y, hx, hy, X, Y = grid(nx, ny)
    sx, sy = face_shapes(nx, ny, (False, False))
    snaps = []
    for k in range(3):
        rigid = np.zeros((nx, ny), dtype=bool)
        rigid[3 + k : 6 + k, 2:5] = True
        snap = dict(time=0.5 * k, rigid=rigid, rho=np.ones((nx, ny)), vx=np.full((nx, ny), 0.2),
                    vy=np.zeros((nx, ny)))  # fmt: skip
        if k == 1:
            snap["traction_normal"] = (np.zeros(sx), np.zeros(sy))
            snap["traction_friction"] = (np.ones(sx), np.ones(sy))
        snaps.append(snap)
    records, events = plane_plug_records(iter(snaps), x=x, y=y, hx=hx, hy=hy)
    assert [list(r) for r in records] == [list(plug_records_columns)] * 3
    assert [r["plug_id"] for r in records] == [0, 0, 0]
    assert [r["time"] for r in records] == [0.0, 0.5, 1.0]
    assert records[1]["centroid_x"] == pytest.approx(x[5])
    assert records[1]["velocity_x"] == 0.2  # bitwise: the plug's common value
    assert records[1]["acceleration_x"] == pytest.approx(0.0, abs=1e-15)
    assert np.isnan(records[0]["normal_force_x"]) and np.isnan(records[2]["acceleration_y"])
    assert events == [(0.0, "nucleation", (0,))]
    with pytest.raises(ValueError, match="traction_normal"):
        plane_plug_records([dict(snaps[0], tx=0, ty=0)], x=x, y=y, hx=hx, hy=hy)


# --- ψ and (PsiNormal) ---------------------------------------------------------------------


def test_psi_of_a_linear_field_is_exact_up_to_the_walls():
    x, y, hx, hy, X, Y = grid(7, 5)
    a, b, c, d = 0.3, -1.2, 2.0, 0.5
    psi = psi_plane(a * X + b * Y + 4.0, c * X + d * Y, hx, hy)
    assert np.allclose(psi, 0.5 * (a * a + b * b + c * c + d * d), rtol=1e-13)
    # periodic in x: a field uniform in x and linear in y
    psi = psi_plane(b * Y, d * Y, hx, hy, periodic=(True, False))
    assert np.allclose(psi, 0.5 * (b * b + d * d), rtol=1e-13)
    # a rigid motion has ψ = ½|ω|²·2 (antisymmetric T̃), uniform flow 0
    psi = psi_plane(1.0 - 0.7 * Y, 2.0 + 0.7 * X, hx, hy)
    assert np.allclose(psi, 0.49, rtol=1e-13)
    assert np.all(psi_plane(np.ones((3, 1)), np.ones((3, 1)), hx, hy) == 0)


def test_the_psi_normal_speed_of_a_travelling_ramp():
    x, y, hx, hy, X, Y = grid(9, 6)
    s, c, dt = (1.5, -0.5), (0.8, 0.3), 0.01  # ψ = s·(x − c t)

    def psi(t):
        return s[0] * (X - c[0] * t) + s[1] * (Y - c[1] * t) + 10.0

    vx, vy = psi_normal_speed(psi(0.2), psi(0.2 + dt), dt, hx, hy)
    # the level sets move with the component of c along ∇ψ = s
    want = np.dot(s, c) / np.dot(s, s) * np.array(s)
    assert np.allclose(vx, want[0], rtol=1e-9) and np.allclose(vy, want[1], rtol=1e-9)
    flat = np.ones_like(X)
    vx, vy = psi_normal_speed(flat, 2 * flat, dt, hx, hy, periodic=(True, True))
    assert np.all(np.isnan(vx)) and np.all(np.isnan(vy))
