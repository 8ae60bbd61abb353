"""Plugs of the plane flow: labels, ids over time, the plug table with forces, ψ and (PsiNormal).

The plane solver evolves a compressible granular flow, density ρ and velocity v = (vx, vy), on
the box [x0, x1] × [y0, y1] with nx × ny cells of size hx × hy.  Arrays are indexed
``[i, j]`` = (x_i, y_j): **axis 0 is x, axis 1 is y** (the duct module
:mod:`davinci_fluids.analysis.plugs2d` uses (y, x)).  Either axis may be periodic.

A plug (paper, "Plug regions") is a connected region that moves rigidly.  The solver marks, per
snapshot, the cells whose strain rate vanishes within its certified precision (``rigid``); this
module does not decide rigidity, it only groups, measures and follows those cells:

- :func:`label_plane_plugs`: connected components of ``rigid`` (faces, periodic edges too);
- :func:`plane_plug_table`: per plug its area, (PlugMass), mass-weighted centroid, velocity and
  angular velocity of the least-squares rigid motion, (NormalForce), (FrictionForce) and
  (Accel) from face tractions (:func:`boundary_force`);
- :class:`PlaneTracking`: persistent ids and nucleation/merge/split/vanish events, by cell
  overlap (:class:`~davinci_fluids.analysis.plugs2d.PlugTracker2D`);
- :func:`plane_plug_records`: all of it over a sequence of snapshots, one flat record per plug
  and snapshot, in the column order :data:`plug_records_columns` of ``plugs.csv``;
- :func:`psi_plane` and :func:`psi_normal_speed`: ψ = ½ T̃:T̃ (THEORY.md §2.3) and the
  (PsiNormal) boundary velocity at cell centres.

Reference: M. Schwartz and R. Blumenfeld, Granular Matter 13, 241–245 (2011).

Units.  With a volumetric density ρ [kg m⁻³] and stresses [Pa], masses and forces are per unit
depth ([kg m⁻¹], [N m⁻¹]); with an areal density [kg m⁻²] and 2D stresses [N m⁻¹] they are
[kg] and [N].  Velocities, accelerations and ψ are the same either way.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from davinci_fluids._lazy import lazy_module
from davinci_fluids.analysis.plugs2d import PlugTracker2D

# SciPy loaded on first use (the analysis of a run), not by a validation (davinci_fluids._lazy)
sp = lazy_module("scipy.sparse")


def link_components(link_x: np.ndarray, link_y: np.ndarray, min_cells: int = 2) -> np.ndarray:
    """Labels (0: none, 1..k in C order of their first cell) of the connected sets of cells
    joined by links; a cell without any link is in no plug."""
    nx, ny = link_x.shape
    idx = np.arange(nx * ny).reshape(nx, ny)
    ex = np.nonzero(link_x)
    ey = np.nonzero(link_y)
    a = np.concatenate([idx[ex], idx[ey]])
    b = np.concatenate([idx[(ex[0] + 1) % nx, ex[1]], idx[ey[0], (ey[1] + 1) % ny]])
    graph = sp.coo_matrix((np.ones(a.size), (a, b)), shape=(nx * ny, nx * ny))
    _, comp = sp.csgraph.connected_components(graph, directed=False)
    linked = np.zeros(nx * ny, dtype=bool)
    linked[a] = True
    linked[b] = True
    labels = np.zeros(nx * ny, dtype=np.int64)
    if not linked.any():
        return labels.reshape(nx, ny)
    sizes = np.bincount(comp[linked], minlength=comp.max() + 1)
    cells = np.flatnonzero(linked & (sizes[comp] >= min_cells))  # in C order
    if cells.size:
        # number the components by their first cell (np.unique gives each one's first index
        # in ``cells``), as a loop over the cells in C order would
        found, first = np.unique(comp[cells], return_index=True)
        number = np.zeros(comp.max() + 1, dtype=np.int64)
        number[found[np.argsort(first)]] = np.arange(1, found.size + 1)
        labels[cells] = number[comp[cells]]
    return labels.reshape(nx, ny)


__all__ = [
    "link_components",
    "PlaneTracking",
    "boundary_force",
    "label_plane_plugs",
    "plane_plug_records",
    "plane_plug_table",
    "plane_table_columns",
    "plug_records_columns",
    "psi_normal_speed",
    "psi_plane",
]

Periodic = tuple[bool, bool]
#: face tractions (tx, ty): tx of shape (2, nfx, ny), ty of shape (2, nx, nfy) [Pa]
Tractions = tuple[np.ndarray, np.ndarray]

#: column order of ``plugs.csv``: the keys of every record of :func:`plane_plug_records`
plug_records_columns: tuple[str, ...] = (
    "time", "plug_id", "cells", "area", "mass", "centroid_x", "centroid_y",
    "velocity_x", "velocity_y", "angular_velocity", "normal_force_x", "normal_force_y",
    "friction_force_x", "friction_force_y", "acceleration_x", "acceleration_y", "touches_wall",
)  # fmt: skip
#: the columns of a plane run's ``plugs.csv``: the records, then the gravity and body force on
#: the plug that the plane's tracker adds for (Accel)
plane_table_columns: tuple[str, ...] = (*plug_records_columns, "body_force_x", "body_force_y")


# --- faces and connectivity ------------------------------------------------------------------


def _joins(values: np.ndarray, periodic: Periodic) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Faces joining two cells of one non-zero value: flat indices (a, b) and the seam axis.

    ``axis`` is −1 for a face inside the box, 0 for an x-seam face (a = (nx−1, j), b = (0, j))
    and 1 for a y-seam face (a = (i, ny−1), b = (i, 0)); crossing a seam from a to b adds one
    box length to the unwrapped coordinate.  A one-cell-wide periodic axis has no seam face:
    it would join a cell to itself.
    """
    nx, ny = values.shape
    on = values != 0
    idx = np.arange(nx * ny).reshape(nx, ny)
    a_parts, b_parts, axis_parts = [], [], []

    def add(a_cells: np.ndarray, b_cells: np.ndarray, ok: np.ndarray, axis: int) -> None:
        a_parts.append(a_cells[ok])
        b_parts.append(b_cells[ok])
        axis_parts.append(np.full(int(ok.sum()), axis, dtype=np.int8))

    add(idx[:-1], idx[1:], on[:-1] & (values[:-1] == values[1:]), -1)
    add(idx[:, :-1], idx[:, 1:], on[:, :-1] & (values[:, :-1] == values[:, 1:]), -1)
    px, py = periodic
    if px and nx > 1:
        add(idx[-1], idx[0], on[-1] & (values[-1] == values[0]), 0)
    if py and ny > 1:
        add(idx[:, -1], idx[:, 0], on[:, -1] & (values[:, -1] == values[:, 0]), 1)
    return np.concatenate(a_parts), np.concatenate(b_parts), np.concatenate(axis_parts)


def _components(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Connected component of each of n nodes, for the undirected edges (a, b)."""
    graph = sp.coo_matrix((np.ones(a.size, dtype=np.int8), (a, b)), shape=(n, n))
    return sp.csgraph.connected_components(graph, directed=False)[1]


def label_plane_plugs(
    rigid: np.ndarray, periodic: Periodic = (False, False), min_cells: int = 1
) -> np.ndarray:
    """Label the connected regions of rigid cells: the plugs of one snapshot.

    Two rigid cells belong to one plug when a path of rigid cells joins them, each step
    crossing a face (4-connectivity: cells meeting at a corner only are not joined, since no
    stress is transmitted through a corner in the finite-volume sense).  On a periodic axis
    the cells of the first and last column (row) share the seam face, so a plug crossing the
    box edge is one plug.

    Parameters
    ----------
    rigid : ndarray of bool, shape (nx, ny)
        Cells whose strain rate vanishes within the solver's certified precision.
    periodic : (bool, bool)
        Periodic in x (axis 0) and in y (axis 1).
    min_cells : int
        Components with fewer cells are dropped (labelled 0).  The default 1 keeps every
        rigid cell; the solver's certificate already says it is rigid.

    Returns
    -------
    ndarray of int, shape (nx, ny)
        0 outside plugs, 1..k inside, numbered by the C-order position (i·ny + j) of each
        plug's first cell, so the numbering depends on the cells alone.
    """
    rigid = np.asarray(rigid, dtype=bool)
    if rigid.ndim != 2:
        raise ValueError(f"rigid must be a 2D (nx, ny) array, got shape {rigid.shape}")
    if min_cells < 1:
        raise ValueError("min_cells must be ≥ 1")
    nx, ny = rigid.shape
    n = nx * ny
    out = np.zeros(n, dtype=np.int64)
    if n == 0 or not rigid.any():
        return out.reshape(nx, ny)
    a, b, _ = _joins(rigid.astype(np.int8), periodic)
    comp = _components(n, a, b)
    on = np.flatnonzero(rigid.ravel())
    comp_on = comp[on]
    sizes = np.bincount(comp_on, minlength=comp.max() + 1)
    # first cell (C order) of each component: `on` is increasing, so np.unique's first index
    roots, first = np.unique(comp_on, return_index=True)
    keep = sizes[roots] >= min_cells
    roots, first = roots[keep], first[keep]
    new = np.zeros(comp.max() + 1, dtype=np.int64)
    new[roots[np.argsort(first, kind="stable")]] = np.arange(1, roots.size + 1)
    out[on] = new[comp_on]
    return out.reshape(nx, ny)


def _unwrapping(labels: np.ndarray, periodic: Periodic) -> tuple[np.ndarray, np.ndarray, dict]:
    """Per cell, the box lengths (ox, oy) to add so each plug is one contiguous piece.

    Each plug is cut at the seams into pieces connected inside the box; the pieces are then
    walked along the seam faces, each crossing shifting the next piece by one box length.  A
    plug that closes a loop around the torus (a band across a periodic axis) meets a piece
    again with another shift: it *wraps* along that axis, where no unwrapping exists.

    Returns
    -------
    ox, oy : ndarray of int, shape (nx, ny)
        Shifts in box lengths (0 for plugs that do not cross a seam).
    wraps : dict
        ``label → (wraps in x, wraps in y)`` for the plugs that cross a seam.
    """
    nx, ny = labels.shape
    a, b, axis = _joins(labels, periodic)
    inner = axis < 0
    piece = _components(nx * ny, a[inner], b[inner])
    ox_piece = np.zeros(piece.max() + 1, dtype=np.int64)
    oy_piece = np.zeros_like(ox_piece)
    seam_a, seam_b, seam_axis = piece[a[~inner]], piece[b[~inner]], axis[~inner]
    neighbours: dict[int, list[tuple[int, int, int]]] = {}
    for p, q, ax in zip(seam_a.tolist(), seam_b.tolist(), seam_axis.tolist(), strict=True):
        dx, dy = (1, 0) if ax == 0 else (0, 1)
        neighbours.setdefault(p, []).append((q, dx, dy))
        neighbours.setdefault(q, []).append((p, -dx, -dy))
    flat_labels = labels.ravel()
    piece_label = np.zeros(piece.max() + 1, dtype=np.int64)
    piece_label[piece] = flat_labels
    seen: set[int] = set()
    wraps: dict[int, tuple[bool, bool]] = {}
    # walk from the pieces in increasing order: the lowest piece of a plug keeps shift (0, 0)
    for root in sorted(neighbours):
        if root in seen:
            continue
        seen.add(root)
        stack = [root]
        wx = wy = False
        while stack:
            p = stack.pop()
            for q, dx, dy in neighbours[p]:
                sx, sy = ox_piece[p] + dx, oy_piece[p] + dy
                if q in seen:
                    wx |= bool(ox_piece[q] != sx)
                    wy |= bool(oy_piece[q] != sy)
                    continue
                seen.add(q)
                ox_piece[q], oy_piece[q] = sx, sy
                stack.append(q)
        lab = int(piece_label[root])
        old = wraps.get(lab, (False, False))
        wraps[lab] = (old[0] or wx, old[1] or wy)
    return ox_piece[piece].reshape(nx, ny), oy_piece[piece].reshape(nx, ny), wraps


# --- forces ----------------------------------------------------------------------------------


def _face_force_sums(
    labels: np.ndarray,
    t: np.ndarray,
    face_length: float,
    axis: int,
    periodic: bool,
    n_labels: int,
) -> np.ndarray:
    """Σ ± t·(face length) over the faces of one axis, per label (index 0: unused).

    Face k of the axis lies between cells k−1 (low side) and k (high side); outside the box
    counts as label 0.  A face between two different labels adds +t to the low side's label
    and −t to the high side's (the convention of :func:`boundary_force`).
    """
    lab = np.moveaxis(labels, axis, 0)
    n, m = lab.shape
    nf = n if periodic else n + 1
    t = np.moveaxis(np.asarray(t, dtype=float), axis + 1, 1)
    if t.shape != (2, nf, m):
        which = "tx" if axis == 0 else "ty"
        want = (2, nf, m) if axis == 0 else (2, m, nf)
        got = np.moveaxis(t, 1, axis + 1).shape
        raise ValueError(f"{which} must have shape {want} (periodic={periodic}), got {got}")
    if periodic:
        low, high = np.roll(lab, 1, axis=0), lab
    else:
        padded = np.zeros((n + 2, m), dtype=lab.dtype)
        padded[1:-1] = lab
        low, high = padded[:-1], padded[1:]
    cut = low != high
    out = np.zeros((n_labels + 1, 2))
    for c in range(2):
        w = t[c][cut] * face_length
        out[:, c] = np.bincount(low[cut], weights=w, minlength=n_labels + 1) - np.bincount(
            high[cut], weights=w, minlength=n_labels + 1
        )
    out[0] = 0.0  # label 0 is "not a plug" (and the outside of the box)
    return out


def _boundary_forces(
    labels: np.ndarray, tractions: Tractions, hx: float, hy: float, periodic: Periodic
) -> np.ndarray:
    """(n_labels + 1, 2): the boundary force on every label at once (row 0 unused)."""
    tx, ty = tractions
    n_labels = max(int(labels.max()) if labels.size else 0, 1)
    # an x-face has length hy, a y-face length hx
    return _face_force_sums(labels, tx, hy, 0, periodic[0], n_labels) + _face_force_sums(
        labels, ty, hx, 1, periodic[1], n_labels
    )


def boundary_force(
    labels: np.ndarray,
    label: int,
    tx: np.ndarray,
    ty: np.ndarray,
    hx: float,
    hy: float,
    periodic: Periodic = (False, False),
) -> tuple[float, float]:
    r"""Force ∮_∂Ω S·n ds on the cells Ω = {labels == label} through their boundary [N m⁻¹].

    **Faces** (MAC layout).  Along x, face k (k = 0..nfx−1) lies between cell k−1 (its *low*
    side) and cell k (its *high* side), at x0 + k·hx.  Without periodicity nfx = nx + 1: face 0
    is the box edge x0 (no low cell) and face nx the box edge x1 (no high cell).  With x
    periodic nfx = nx and face 0 is the seam between cell nx−1 and cell 0.  Along y likewise,
    nfy = ny + 1 or ny.

    **Tractions.**  ``tx[:, k, j]`` is the 2-vector S·e_x on x-face (k, j) and ``ty[:, i, k]``
    is S·e_y on y-face (i, k), with S the Cauchy stress counted *tension-positive* [Pa]:
    the material on the high side of a face exerts the force +S·e·ℓ on the material on its
    low side, and the low side exerts −S·e·ℓ on the high side, ℓ the face length (hy for an
    x-face, hx for a y-face).  On a box-edge face the wall is the missing side and exerts the
    face's stress.  (A pressure p is S = −p I: pass tx = (−p, 0), ty = (0, −p).)

    **Sum.**  With sign +1 when the cell of Ω is on the face's low side and −1 when it is on
    the high side,

    .. math::

        F = \sum_{f:\ \text{one side in } \Omega,\ \text{other side not}}
            \pm\, (S\cdot e)_f\, \ell_f ,

    the discrete ∮ S·n ds with n the outward normal of Ω.  Faces between two cells of Ω cancel
    in pairs, so F equals Σ_{c ∈ Ω} [(S·e_x)_{k+1} − (S·e_x)_k] hy + [(S·e_y)_{k+1} −
    (S·e_y)_k] hx over the cells' own faces: the discrete Gauss theorem F = ∫_Ω ∇·S dA, exactly
    for any face field and any set of cells (connected or not).

    Parameters
    ----------
    labels : ndarray of int, shape (nx, ny)
        Cell labels.
    label : int
        The label of Ω.
    tx : ndarray, shape (2, nfx, ny)
        S·e_x on the x-faces [Pa].
    ty : ndarray, shape (2, nx, nfy)
        S·e_y on the y-faces [Pa].
    hx, hy : float
        Cell sizes [m].
    periodic : (bool, bool)
        Periodic in x (axis 0), y (axis 1); fixes nfx, nfy as above.

    Returns
    -------
    (float, float)
        (Fx, Fy) [N m⁻¹] (per unit depth; [N] for a 2D stress in N m⁻¹).
    """
    inside = (np.asarray(labels) == label).astype(np.int64)
    force = _boundary_forces(inside, (tx, ty), hx, hy, periodic)
    return float(force[1, 0]), float(force[1, 1])


# --- the plug table --------------------------------------------------------------------------


def _axis_centroid(
    pos: np.ndarray, raw: np.ndarray, m: np.ndarray, origin: float, length: float, how: str
) -> tuple[float, np.ndarray]:
    """Mass-weighted centroid along one axis [m] and the cells' offsets r from it [m].

    ``how`` is ``"line"`` (a non-periodic axis), ``"unwrapped"`` (periodic, the plug made
    contiguous: ``pos`` are its unwrapped coordinates; the centroid is wrapped back into the
    box, r is taken from the unwrapped one) or ``"circle"`` (the plug closes around the
    periodic axis, so there is no unwrapping: circular mean of ``raw``, or the box centre
    when that mean vanishes, and r the minimum-image offsets).
    """
    mass = float(np.sum(m))
    if how == "circle":
        z = np.sum(m * np.exp(2j * np.pi * (raw - origin) / length))
        if abs(z) > 1e-12 * mass:
            c = origin + (np.angle(z) % (2 * np.pi)) / (2 * np.pi) * length
        else:
            c = origin + 0.5 * length
        r = (raw - c + 0.5 * length) % length - 0.5 * length
        return float(c), r
    c = float(np.sum(m * pos) / mass)
    r = pos - c
    if how == "unwrapped":
        c = origin + (c - origin) % length
    return c, r


def _plug_velocity(values: np.ndarray, m: np.ndarray, mass: float) -> float:
    """Momentum / mass; the common value itself when the cells are bitwise equal.

    A plug polished by the solver is bitwise uniform; report that value rather than a sum
    rounded back to it (as :func:`davinci_fluids.analysis.plugs2d.plug_table_2d` does).
    """
    if np.all(values == values[0]):
        return float(values[0])
    return float(np.sum(m * values) / mass)


def plane_plug_table(
    labels: np.ndarray,
    rho: np.ndarray,
    vx: np.ndarray,
    vy: np.ndarray,
    *,
    x: np.ndarray,
    y: np.ndarray,
    hx: float,
    hy: float,
    periodic: Periodic = (False, False),
    traction_normal: Tractions | None = None,
    traction_friction: Tractions | None = None,
    time: float | None = None,
) -> list[dict]:
    r"""One record per plug: geometry, rigid motion, (PlugMass), forces and (Accel).

    For the plug Ω with cells c (mass m_c = ρ_c hx hy, centre x_c, velocity v_c):

    - area A = N hx hy [m²] (N cells); (PlugMass) M = Σ_c ρ_c hx hy [kg m⁻¹];
    - centroid X = Σ m_c x_c / M [m].  On a periodic axis the plug is first unwrapped (cut at
      the seams and glued back by its seam faces, so it is contiguous), averaged, and the
      centroid is wrapped back into [x0, x1).  A plug that closes around a periodic axis (a
      band) has no unwrapping: it gets the mass-weighted circular mean along that axis;
    - velocity V = Σ m_c v_c / M [m s⁻¹] (the bitwise common value when the cells are equal);
    - angular velocity of the least-squares rigid motion v ≈ V + ω ẑ × r, r = x_c − X:

      .. math::

          \omega = \frac{\sum_c m_c\, r_c \times (v_c - V)}{\sum_c m_c |r_c|^2}\quad[s^{-1}],
          \qquad r \times u = r_x u_y - r_y u_x ,

      exact for a rigid motion (NaN for a one-cell plug, where Σ m|r|² = 0).  Across a band
      the offsets r are minimum-image ones; a band cannot rotate rigidly, so ω is then only
      a measure of shear;
    - (NormalForce) F_n and (FrictionForce) F_f: :func:`boundary_force` of the normal and of
      the friction face tractions, the discrete ∮_∂Ω S·n ds of the stresses just outside the
      plug (box edges included: there the wall exerts the face's stress);
    - (Accel) a = (F_n + F_f) / M [m s⁻²].

    Parameters
    ----------
    labels : ndarray of int, shape (nx, ny)
        0 outside plugs, a positive label per plug (as from :func:`label_plane_plugs`; each
        label one connected region).
    rho : ndarray, shape (nx, ny)
        Density [kg m⁻³].
    vx, vy : ndarray, shape (nx, ny)
        Velocity components [m s⁻¹].
    x, y : ndarray, shapes (nx,), (ny,)
        Cell centres [m] (uniform spacing hx, hy); the box is [x[0] − hx/2, x[0] + (nx − ½)hx]
        and likewise in y.
    hx, hy : float
        Cell sizes [m].
    periodic : (bool, bool)
        Periodic in x (axis 0), y (axis 1).
    traction_normal, traction_friction : (tx, ty), optional
        Face tractions of the normal and of the friction stress, tx of shape (2, nfx, ny),
        ty of shape (2, nx, nfy) [Pa], in the layout and sign convention of
        :func:`boundary_force`.  A missing one gives NaN for its force and for the
        acceleration (pass zeros for a stress that is known to vanish).
    time : float, optional
        Snapshot time [s], stored as ``time`` when given.

    Returns
    -------
    list of dict
        Sorted by label, with keys ``label``, ``cells``, ``area`` [m²], ``mass`` [kg m⁻¹],
        ``centroid_x``, ``centroid_y`` [m], ``velocity_x``, ``velocity_y`` [m s⁻¹],
        ``angular_velocity`` [s⁻¹], ``normal_force_x``, ``normal_force_y``,
        ``friction_force_x``, ``friction_force_y`` [N m⁻¹], ``acceleration_x``,
        ``acceleration_y`` [m s⁻²], ``touches_wall`` (1 when a cell of the plug has a face
        on a non-periodic box edge, else 0), and ``time`` [s] when given.
    """
    labels = np.asarray(labels)
    if labels.ndim != 2:
        raise ValueError(f"labels must be a 2D (nx, ny) array, got shape {labels.shape}")
    if labels.size and labels.min() < 0:
        raise ValueError("labels must be ≥ 0 (0 off plugs); an id map with −1 is not a label map")
    labels = labels.astype(np.int64)
    nx, ny = labels.shape
    arrays = [np.asarray(a, dtype=float) for a in (rho, vx, vy)]
    for name, arr in zip(("rho", "vx", "vy"), arrays, strict=True):
        if arr.shape != labels.shape:
            raise ValueError(f"{name} has shape {arr.shape}, labels {labels.shape}")
    rho, vx, vy = arrays
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.shape != (nx,) or y.shape != (ny,):
        raise ValueError(f"x, y must have shapes ({nx},), ({ny},), got {x.shape}, {y.shape}")
    px, py = periodic
    x0, y0 = float(x[0]) - 0.5 * hx, float(y[0]) - 0.5 * hy
    lx, ly = nx * hx, ny * hy
    ox, oy, wraps = _unwrapping(labels, periodic)
    forces = {
        name: _boundary_forces(labels, tr, hx, hy, periodic) if tr is not None else None
        for name, tr in (("normal", traction_normal), ("friction", traction_friction))
    }
    # a face on a non-periodic box edge: first/last column (row) of a non-periodic axis
    wall = np.zeros(labels.shape, dtype=bool)
    if not px:
        wall[[0, -1], :] = True
    if not py:
        wall[:, [0, -1]] = True
    flat = labels.ravel()
    order = np.argsort(flat, kind="stable")  # cells of each label together, in C order
    present, start, count = np.unique(flat[order], return_index=True, return_counts=True)
    nan = float("nan")
    rows: list[dict] = []
    for lab, s, n in zip(present.tolist(), start.tolist(), count.tolist(), strict=True):
        if lab == 0:
            continue
        ii, jj = np.unravel_index(order[s : s + n], labels.shape)
        m = rho[ii, jj] * (hx * hy)
        mass = float(np.sum(m))
        wx, wy = wraps.get(lab, (False, False))
        how_x = "circle" if wx else ("unwrapped" if px else "line")
        how_y = "circle" if wy else ("unwrapped" if py else "line")
        cx, rx = _axis_centroid(x[ii] + ox[ii, jj] * lx, x[ii], m, x0, lx, how_x)
        cy, ry = _axis_centroid(y[jj] + oy[ii, jj] * ly, y[jj], m, y0, ly, how_y)
        ux, uy = vx[ii, jj], vy[ii, jj]
        vel_x, vel_y = _plug_velocity(ux, m, mass), _plug_velocity(uy, m, mass)
        inertia = float(np.sum(m * (rx * rx + ry * ry)))
        spin = float(np.sum(m * (rx * (uy - vel_y) - ry * (ux - vel_x))))
        omega = spin / inertia if inertia > 0 else nan
        row: dict = {} if time is None else {"time": float(time)}
        row.update(
            label=int(lab), cells=int(n), area=n * hx * hy, mass=mass, centroid_x=cx,
            centroid_y=cy, velocity_x=vel_x, velocity_y=vel_y, angular_velocity=omega,
        )  # fmt: skip
        total = np.zeros(2)
        for name in ("normal", "friction"):
            f = forces[name]
            fxy = (f[lab, 0], f[lab, 1]) if f is not None else (nan, nan)
            row[f"{name}_force_x"], row[f"{name}_force_y"] = float(fxy[0]), float(fxy[1])
            total += fxy
        # (Accel) needs both parts: a missing one is unknown, not zero
        row["acceleration_x"], row["acceleration_y"] = (float(c) for c in total / mass)
        row["touches_wall"] = int(np.any(wall[ii, jj]))
        rows.append(row)
    return rows


# --- tracking --------------------------------------------------------------------------------


@dataclass
class PlaneTracking:
    """Persistent plug ids over plane snapshots, with nucleation/merge/split/vanish events.

    A thin layer over :class:`~davinci_fluids.analysis.plugs2d.PlugTracker2D`, whose matching
    only compares two id maps of one shape cell by cell and so has no (y, x) assumption: the
    (x, y) plane arrays go through unchanged.  This layer turns the labels of
    :func:`label_plane_plugs` (0 off plugs, 1..k) into the tracker's (−1 off plugs, 0..k−1,
    compacted so that a missing label cannot pose as a nucleation).

    **Matching is by overlap.**  A plug keeps its id while it shares at least one cell with
    its predecessor in the previous snapshot; on a periodic axis the cells are the box's, so
    a plug moving across the seam keeps its id too.  The tracker's rules: a merged plug keeps
    the smallest (oldest) id of its predecessors; of the parts of a split, the one with the
    largest overlap keeps the id and the others get new ids; a plug overlapping none gets a
    new id (``"nucleation"``); a previous plug overlapping none is gone (``"vanish"``).

    **Snapshots must be close enough.**  A plug that moves by its own extent or more along
    its motion (|V| Δt ≥ its length in that direction, e.g. one cell for a one-cell-wide
    plug moving across its width) between two snapshots overlaps nothing: it is reported as
    a ``"vanish"`` of the old id and a ``"nucleation"`` of a new one at the same time.  If it
    lands on the old place of another plug, it takes *that* plug's id.  Neither can be told
    from the labels alone; keep |V| Δt below the smallest plug's extent (in practice, save
    snapshots every few steps of a CFL-limited solver, |V| Δt_step ≤ h).

    Attributes
    ----------
    tracker : PlugTracker2D
        The matching state (last id map, next id, events).
    """

    tracker: PlugTracker2D = field(default_factory=PlugTracker2D)

    @property
    def events(self) -> list[tuple[float, str, tuple[int, ...]]]:
        """``(time, kind, ids)``: kind ``"nucleation"`` (ids = (new,)), ``"merge"`` (the
        predecessors' ids, ascending), ``"split"`` ((old id, new ids of the parts that did not
        keep it...)) or ``"vanish"`` ((old,)); within one time merges, splits, nucleations,
        vanishes."""
        return self.tracker.events

    @property
    def previous(self) -> np.ndarray | None:
        """The last id map returned (shape (nx, ny), −1 off plugs), or None."""
        return self.tracker.previous

    def assign(self, labels: np.ndarray, time: float) -> np.ndarray:
        """Persistent ids for this snapshot's plugs.

        Parameters
        ----------
        labels : ndarray of int, shape (nx, ny)
            0 off plugs, positive labels (:func:`label_plane_plugs`; any positive values).
        time : float
            Snapshot time [s], recorded with the events.

        Returns
        -------
        ndarray of int32, shape (nx, ny)
            The id map: the persistent id (0, 1, ...) of each plug cell, −1 elsewhere.
        """
        labels = np.asarray(labels)
        if labels.size and labels.min() < 0:
            raise ValueError("labels must be ≥ 0 (0 off plugs)")
        # compact to 0..k−1 (−1 off plugs): PlugTracker2D counts every label up to the largest
        values, inverse = np.unique(labels, return_inverse=True)
        shift = 1 if values.size and values[0] == 0 else 0
        compact = inverse.reshape(labels.shape).astype(np.int64) - shift
        return self.tracker.assign(compact, time)


def _ids_of_labels(labels: np.ndarray, id_map: np.ndarray) -> dict[int, int]:
    """``label → persistent id``, read at each label's first cell."""
    flat = labels.ravel()
    values, first = np.unique(flat, return_index=True)
    ids = id_map.ravel()[first]
    return {int(v): int(i) for v, i in zip(values, ids, strict=True) if v != 0}


def plane_plug_records(
    snapshots: Iterable[Mapping],
    *,
    x: np.ndarray,
    y: np.ndarray,
    hx: float,
    hy: float,
    periodic: Periodic = (False, False),
    min_cells: int = 1,
    tracking: PlaneTracking | None = None,
) -> tuple[list[dict], list[tuple[float, str, tuple[int, ...]]]]:
    """The plug records of a sequence of snapshots, with persistent ids, and the events.

    Each snapshot is labelled (:func:`label_plane_plugs`), matched to the previous one
    (:class:`PlaneTracking`: read its notes on snapshot spacing) and measured
    (:func:`plane_plug_table`).

    Parameters
    ----------
    snapshots : iterable of mapping
        In time order, each with ``time`` [s], ``rigid`` (bool, (nx, ny)), ``rho``, ``vx``,
        ``vy`` ((nx, ny)) and optionally ``traction_normal`` and ``traction_friction``, each
        a pair (tx, ty) of face tractions as in :func:`boundary_force`.
    x, y, hx, hy, periodic
        The grid, as in :func:`plane_plug_table`.
    min_cells : int
        Passed to :func:`label_plane_plugs`.
    tracking : PlaneTracking, optional
        A tracker to continue (e.g. over snapshots delivered in chunks); default a new one.

    Returns
    -------
    records : list of dict
        One per plug and snapshot, in time order then by ``plug_id``; the keys are exactly
        :data:`plug_records_columns`, in that order (forces and accelerations NaN where the
        snapshot has no tractions).
    events : list of (time, kind, ids)
        The events of these snapshots (:attr:`PlaneTracking.events`).
    """
    tracking = PlaneTracking() if tracking is None else tracking
    n_before = len(tracking.events)
    records: list[dict] = []
    for snap in snapshots:
        if ("tx" in snap or "ty" in snap) and not (
            "traction_normal" in snap or "traction_friction" in snap
        ):
            raise ValueError(
                "give face tractions as traction_normal=(tx, ty) and traction_friction=(tx, ty)"
            )
        time = float(snap["time"])
        labels = label_plane_plugs(snap["rigid"], periodic, min_cells)
        id_map = tracking.assign(labels, time)
        ids = _ids_of_labels(labels, id_map)
        rows = plane_plug_table(
            labels, snap["rho"], snap["vx"], snap["vy"], x=x, y=y, hx=hx, hy=hy,
            periodic=periodic, traction_normal=snap.get("traction_normal"),
            traction_friction=snap.get("traction_friction"), time=time,
        )  # fmt: skip
        for row in rows:
            row["plug_id"] = ids[row["label"]]
        rows.sort(key=lambda r: r["plug_id"])
        records += [{c: row[c] for c in plug_records_columns} for row in rows]
    return records, list(tracking.events[n_before:])


# --- ψ and (PsiNormal) -----------------------------------------------------------------------


def _centred(f: np.ndarray, h: float, axis: int, periodic: bool) -> np.ndarray:
    """∂f along one axis at cell centres: centred, one-sided (first order) at non-periodic
    box edges, 0 on a one-cell axis (no neighbour to difference with)."""
    if f.shape[axis] == 1:
        return np.zeros_like(f)
    if periodic:
        return (np.roll(f, -1, axis=axis) - np.roll(f, 1, axis=axis)) / (2.0 * h)
    return np.gradient(f, h, axis=axis)  # (f[i+1] − f[i−1])/2h inside, one-sided at the ends


def psi_plane(
    vx: np.ndarray, vy: np.ndarray, hx: float, hy: float, periodic: Periodic = (False, False)
) -> np.ndarray:
    r"""ψ = ½ T̃:T̃ = ½ Σ_ij (∂_i v_j)² at cell centres [s⁻²] (THEORY.md §2.3; paper (Psi)).

    .. math::

        \psi = \tfrac12\left[(\partial_x v_x)^2 + (\partial_x v_y)^2
               + (\partial_y v_x)^2 + (\partial_y v_y)^2\right],

    with T̃_ij = ∂_i v_j by centred differences, (v_{i+1} − v_{i−1})/2h, and one-sided ones,
    (v_1 − v_0)/h, at non-periodic box edges.  Exact for a linear velocity field.  Being
    centred, ψ is 0 inside a plug only away from its edge: a plug cell next to a deforming
    cell sees half that cell's jump (unlike the face-based
    :func:`davinci_fluids.analysis.plugs2d.psi_2d`, which is bitwise 0 in every cell whose
    faces join equal values).

    Parameters
    ----------
    vx, vy : ndarray, shape (nx, ny)
        Velocity components [m s⁻¹].
    hx, hy : float
        Cell sizes [m].
    periodic : (bool, bool)
        Periodic in x (axis 0), y (axis 1).

    Returns
    -------
    ndarray, shape (nx, ny)
        ψ [s⁻²].
    """
    vx, vy = np.asarray(vx, dtype=float), np.asarray(vy, dtype=float)
    if vx.ndim != 2 or vx.shape != vy.shape:
        raise ValueError(f"vx, vy must be 2D arrays of one shape, got {vx.shape}, {vy.shape}")
    total = np.zeros_like(vx)
    for v in (vx, vy):
        for axis, h in ((0, hx), (1, hy)):
            total += _centred(v, h, axis, periodic[axis]) ** 2
    return 0.5 * total


def psi_normal_speed(
    psi_prev: np.ndarray,
    psi_next: np.ndarray,
    dt: float,
    hx: float,
    hy: float,
    periodic: Periodic = (False, False),
) -> tuple[np.ndarray, np.ndarray]:
    r"""(PsiNormal): the velocity of the level sets of ψ, V = −∂ₜψ ∇ψ/|∇ψ|² [m s⁻¹].

    A level set of ψ moving with normal velocity V keeps ψ constant along it,
    ∂ₜψ + V·∇ψ = 0, and V ∥ ∇ψ gives

    .. math::

        V = -\,\partial_t\psi\,\frac{\nabla\psi}{|\nabla\psi|^2},

    evaluated at cell centres and mid-time: ∂ₜψ = (ψ_next − ψ_prev)/Δt and ∇ψ by the centred
    differences of :func:`psi_plane` applied to ½(ψ_prev + ψ_next), so V is second order in
    time and space for smooth ψ, and exact when ψ is linear in x, y and t.  This is the paper's
    pointwise form.  At a plug edge ψ jumps, ∂ₜψ and ∇ψ both carry a δ on the edge, and the
    pointwise quotient is only an O(1) estimate there; for a plug's area rate use a weak form
    (as :func:`davinci_fluids.analysis.plugs2d.psi_area_rate` does on the duct).

    Parameters
    ----------
    psi_prev, psi_next : ndarray, shape (nx, ny)
        ψ at two snapshots Δt apart [s⁻²] (:func:`psi_plane`).
    dt : float
        Time between them [s], > 0.
    hx, hy : float
        Cell sizes [m].
    periodic : (bool, bool)
        Periodic in x (axis 0), y (axis 1).

    Returns
    -------
    (ndarray, ndarray), each shape (nx, ny)
        (Vx, Vy) [m s⁻¹], NaN where ∇ψ = 0 (no level set to move).
    """
    a, b = np.asarray(psi_prev, dtype=float), np.asarray(psi_next, dtype=float)
    if a.ndim != 2 or a.shape != b.shape:
        raise ValueError(f"psi_prev, psi_next must be 2D of one shape, got {a.shape}, {b.shape}")
    if not dt > 0:
        raise ValueError("dt must be > 0")
    rate = (b - a) / dt
    mid = 0.5 * (a + b)
    gx = _centred(mid, hx, 0, periodic[0])
    gy = _centred(mid, hy, 1, periodic[1])
    g2 = gx * gx + gy * gy
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(g2 > 0, -rate / g2, np.nan)
    return scale * gx, scale * gy
