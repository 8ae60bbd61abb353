"""Plug detection, tracking and forces on a duct cross-section; ψ and (PsiNormal) in 2D.

A duct flow is v(x, y, t) ẑ on a cell grid of the cross-section (arrays of shape (ny, nx):
axis 0 is y, axis 1 is x; ``mask`` marks the cells inside the section).  A plug (paper,
"Plug regions") is a region where ∇v = 0.  On the grid it is a connected set of cells whose
neighbours across interior faces carry equal velocities.  Each implicit step is solved by
:func:`davinci_fluids.prox.tv2d.tv2d`, whose *polish* sets every near-uniform connected
region to one value, bitwise; an unpolished answer is only certified to within
ε = √(2 gap_abs / m) per cell.  "Equal" therefore means "within ``tol``", with ``tol`` the
round-off bound of :func:`plug_tolerance_2d` for polished output, or twice the certified ε
for unpolished output.

The module gives, per snapshot, the plug labels (:func:`find_plugs_2d`), persistent ids with
nucleation/merge/split/vanish events (:class:`PlugTracker2D`), one record per plug with its
geometry, (PlugMass), (FrictionForce) and (Accel) (:func:`plug_table_2d`), ψ = ½|∇v|² at
cell centres (:func:`psi_2d`, THEORY.md §2.3) and the plug's area rate predicted by
(PsiNormal) in weak form (:func:`psi_area_rate`), with :func:`add_area_rates_2d` filling the
tracked and ψ area rates of a whole table.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from davinci_fluids._lazy import lazy_module
from davinci_fluids.grids.base import wall_faces

# SciPy loaded on first use (the analysis of a run), not by a validation (davinci_fluids._lazy)
ndimage = lazy_module("scipy.ndimage")
sparse = lazy_module("scipy.sparse")

__all__ = [
    "PlugTracker2D",
    "add_area_rates_2d",
    "find_plugs_2d",
    "plug_table_2d",
    "plug_tolerance_2d",
    "psi_2d",
    "psi_area_rate",
    "subcell_plug_fraction",
    "wall_cells_of",
]

Periodic = tuple[bool, bool]


def _check_shapes(u: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    u = np.asarray(u, dtype=float)
    mask = np.asarray(mask, dtype=bool)
    if u.ndim != 2 or u.shape != mask.shape:
        raise ValueError(f"u and mask must be 2D arrays of one shape, got {u.shape}, {mask.shape}")
    return u, mask


def plug_tolerance_2d(
    u: np.ndarray,
    mask: np.ndarray,
    scale: float | None = None,
    *,
    certified: float | None = None,
) -> float:
    """Velocity difference below which neighbouring cells count as one plug [m s⁻¹].

    Polished plugs of ``tv2d`` are bitwise uniform, so any tolerance ≥ 0 finds them; the
    default is a round-off bound like the channel's, ``2 N ε_mach max|u|`` with N the number
    of inside cells (the worst-case error of an N-term sum, e.g. a plug's mass-weighted
    mean), so that a plug whose value was computed from sums is still one plug.  Genuinely
    distinct neighbours near a plug edge differ by O(|∇²v| h²), orders of magnitude more.

    Parameters
    ----------
    u : ndarray, shape (ny, nx)
        Cell velocities [m s⁻¹]; values outside ``mask`` are ignored.
    mask : ndarray of bool, shape (ny, nx)
        Cells inside the section.
    scale : float, optional
        A larger magnitude to use instead of max|u| [m s⁻¹] (e.g. max|w| of the step).
    certified : float, optional
        The solver's certified per-cell error ε = √(2 gap_abs / min m) [m s⁻¹] for an
        *unpolished* ``tv2d`` answer: cells of one true plug then differ by up to 2ε, and the
        tolerance is ``max(round-off bound, 2ε)`` (the same δ ``tv2d``'s polish starts from).

    Returns
    -------
    float
        The tolerance [m s⁻¹].
    """
    u, mask = _check_shapes(u, mask)
    n = int(np.count_nonzero(mask))
    inside = u[mask]
    biggest = float(np.max(np.abs(inside))) if inside.size else 0.0
    magnitude = max(biggest if np.isfinite(biggest) else 0.0, scale or 0.0, np.finfo(float).tiny)
    tol = 2.0 * max(n, 1) * np.finfo(float).eps * magnitude
    if certified is not None:
        tol = max(tol, 2.0 * float(certified))
    return tol


def _face_pairs(mask: np.ndarray, periodic: Periodic) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices (a, b) of the interior faces: x-faces, then y-faces, then wrap faces.

    An interior face joins two inside cells; with ``periodic`` the first and last column
    (row) are joined too.  A one-cell-wide periodic direction has no wrap face (it would join
    a cell to itself).
    """
    ny, nx = mask.shape
    idx = np.arange(ny * nx).reshape(ny, nx)
    px, py = periodic
    a_parts, b_parts = [], []
    # x-faces: (j, i) – (j, i+1); with px also (j, nx-1) – (j, 0)
    left, right = idx, np.roll(idx, -1, axis=1)
    ok_x = mask & np.roll(mask, -1, axis=1)
    if not (px and nx > 1):
        ok_x[:, -1] = False
    a_parts.append(left[ok_x])
    b_parts.append(right[ok_x])
    # y-faces: (j, i) – (j+1, i); with py also (ny-1, i) – (0, i)
    low, high = idx, np.roll(idx, -1, axis=0)
    ok_y = mask & np.roll(mask, -1, axis=0)
    if not (py and ny > 1):
        ok_y[-1, :] = False
    a_parts.append(low[ok_y])
    b_parts.append(high[ok_y])
    return np.concatenate(a_parts), np.concatenate(b_parts)


def find_plugs_2d(
    u: np.ndarray,
    mask: np.ndarray,
    *,
    tol: float | None = None,
    periodic: Periodic = (False, False),
    min_cells: int = 4,
) -> np.ndarray:
    """Label the plugs (paper, "Plug regions": ∇v = 0) of one cross-section snapshot.

    Two inside cells sharing an interior face are *fused* when their velocities differ by at
    most ``tol``; a plug is a connected component of the fused-face graph (4-connectivity,
    periodic wrap faces included) that contains a *core* cell, one whose interior faces are
    all fused (∇v = 0 in both directions).  A line of equal cells without a core (a level
    curve of a flow that is uniform along it) is not a plug.  This is chaining: cells a, c with |u_a − u_c| > tol are
    one plug if a fused path joins them, which is what a polished ``tv2d`` region, or an
    unpolished one within its certified ε, looks like.  The components are found with
    :func:`scipy.sparse.csgraph.connected_components` on the graph of fused faces
    (``ndimage.label`` would need a single threshold on values, not on neighbour differences).

    Parameters
    ----------
    u : ndarray, shape (ny, nx)
        Cell velocities [m s⁻¹].  Cells outside ``mask`` (and NaN cells) are never fused.
    mask : ndarray of bool, shape (ny, nx)
        Cells inside the section.
    tol : float, optional
        Largest |Δu| across a fused face [m s⁻¹]; default :func:`plug_tolerance_2d`.
    periodic : (bool, bool)
        Periodic in x (axis 1) and in y (axis 0): the wrap faces join regions across the
        edges.  Only meaningful for a full rectangle.
    min_cells : int
        Components with fewer cells are not plugs.  One cell is always "uniform", so it cannot
        be told from a smooth flow; two cells mirrored about a face at a symmetric extremum
        are equal by symmetry alone.  The default 4 is the smallest block (2×2) on which
        ∇v = 0 is resolved in both directions.

    Returns
    -------
    ndarray of int32, shape (ny, nx)
        −1 outside plugs and outside the mask; 0..k−1 for the plugs, numbered in the C order
        of their first cell (deterministic).
    """
    u, mask = _check_shapes(u, mask)
    if min_cells < 1:
        raise ValueError("min_cells must be ≥ 1")
    tol = plug_tolerance_2d(u, mask) if tol is None else float(tol)
    ny, nx = u.shape
    n = ny * nx
    a, b = _face_pairs(mask, periodic)
    flat = u.ravel()
    fused = np.abs(flat[a] - flat[b]) <= tol  # NaN compares False: never fused
    # ∇v = 0 needs both directions: a *core* cell has all its interior faces fused, and a
    # plug must contain one.  A line of equal cells with gradients across it (a level curve,
    # e.g. every row of a flow that is uniform in x) has no core cell and is not a plug
    faces_per_cell = np.bincount(a, minlength=n) + np.bincount(b, minlength=n)
    fused_per_cell = np.bincount(a[fused], minlength=n) + np.bincount(b[fused], minlength=n)
    core = (faces_per_cell > 0) & (fused_per_cell == faces_per_cell)
    graph = sparse.coo_matrix((np.ones(int(fused.sum())), (a[fused], b[fused])), shape=(n, n))
    _, comp = sparse.csgraph.connected_components(graph, directed=False)
    comp_inside = comp[mask.ravel()]
    sizes = np.bincount(comp_inside, minlength=comp.max() + 1)
    has_core = np.bincount(comp[core], minlength=comp.max() + 1) > 0
    out = np.full(n, -1, dtype=np.int32)
    keep = (sizes >= min_cells) & has_core
    if not keep.any():
        return out.reshape(ny, nx)
    # number kept components by their first cell in C order
    first = np.full(comp.max() + 1, n, dtype=np.int64)
    inside_idx = np.flatnonzero(mask.ravel())
    np.minimum.at(first, comp_inside, inside_idx)
    kept = np.flatnonzero(keep)
    order = kept[np.argsort(first[kept], kind="stable")]
    new_label = np.full(comp.max() + 1, -1, dtype=np.int32)
    new_label[order] = np.arange(order.size, dtype=np.int32)
    out[inside_idx] = new_label[comp_inside]
    return out.reshape(ny, nx)


@dataclass
class PlugTracker2D:
    """Persistent plug ids over snapshots of a cross-section (the 2D twin of PlugTracker).

    A plug keeps its id while it overlaps its predecessor (shares at least one cell).  Rules,
    applied to the cell overlaps between the previous id map and the new labels:

    - **merge**: a plug overlapping several previous plugs keeps the smallest (oldest) id;
    - **split**: of the parts of one previous plug, the part with the largest overlap with it
      keeps the id, the others get new ids;
    - **nucleation**: a plug overlapping no previous plug gets a new id;
    - **vanish**: a previous plug overlapping no current plug is gone.

    Ids are handed out by visiting previous ids in increasing order; each goes to the
    unassigned current plug with the largest overlap with it (ties: the lower label).  So a
    merged plug gets the smallest of its predecessors' ids unless a bigger part of a
    simultaneous split took that one, in which case it gets its next predecessor's id.
    Current plugs left without an id get new ones in label order.

    Attributes
    ----------
    next_id : int
        The next unused id.
    previous : ndarray or None
        The last id map returned (shape (ny, nx), −1 off plugs).
    events : list of (time, kind, ids)
        ``kind`` is ``"nucleation"`` (ids = (new,)), ``"merge"`` (ids = the predecessors'
        ids, ascending), ``"split"`` (ids = (old id, new ids of the parts that did not keep
        it...)) or ``"vanish"`` (ids = (old,)).  Within one time: merges, splits,
        nucleations, vanishes.
    """

    next_id: int = 0
    previous: np.ndarray | None = None
    events: list[tuple[float, str, tuple[int, ...]]] = field(default_factory=list)

    def assign(self, labels: np.ndarray, time: float) -> np.ndarray:
        """Persistent ids for this snapshot's plug labels.

        Parameters
        ----------
        labels : ndarray of int, shape (ny, nx)
            Labels as from :func:`find_plugs_2d` (−1 off plugs, 0..k−1).
        time : float
            Snapshot time [s], recorded with the events.

        Returns
        -------
        ndarray of int32, shape (ny, nx)
            The id map: the persistent id of each plug cell, −1 elsewhere.
        """
        labels = np.asarray(labels)
        if self.previous is not None and self.previous.shape != labels.shape:
            raise ValueError(f"labels shape {labels.shape} != previous {self.previous.shape}")
        k = int(labels.max()) + 1 if labels.size and labels.max() >= 0 else 0
        prev = self.previous if self.previous is not None else np.full(labels.shape, -1)
        prev_ids = np.unique(prev[prev >= 0])
        both = (labels >= 0) & (prev >= 0)
        # overlap[c, p]: cells shared by current label c and previous id prev_ids[p]
        overlap = np.zeros((k, prev_ids.size), dtype=np.int64)
        if both.any():
            np.add.at(
                overlap, (labels[both], np.searchsorted(prev_ids, prev[both])), 1
            )  # small (k × previous) table: plugs are few
        new_of = np.full(k, -1, dtype=np.int64)
        for p in range(prev_ids.size):
            cand = np.flatnonzero((overlap[:, p] > 0) & (new_of < 0))
            if cand.size:
                new_of[cand[np.argmax(overlap[cand, p])]] = prev_ids[p]
        kinds: list[tuple[str, tuple[int, ...]]] = []
        nucleated: list[int] = []
        for c in range(k):
            preds = prev_ids[overlap[c] > 0]
            if preds.size > 1:
                kinds.append(("merge", tuple(int(p) for p in preds)))
            if new_of[c] < 0:
                new_of[c] = self.next_id
                self.next_id += 1
                if preds.size == 0:
                    nucleated.append(int(new_of[c]))
        for p in range(prev_ids.size):
            parts = np.flatnonzero(overlap[:, p] > 0)
            if parts.size > 1:
                others = sorted(int(new_of[c]) for c in parts if new_of[c] != prev_ids[p])
                kinds.append(("split", (int(prev_ids[p]), *others)))
        kinds += [("nucleation", (i,)) for i in nucleated]
        gone = prev_ids[overlap.sum(axis=0) == 0] if k else prev_ids
        kinds += [("vanish", (int(p),)) for p in gone]
        self.events += [(float(time), kind, ids) for kind, ids in kinds]
        id_map = np.full(labels.shape, -1, dtype=np.int32)
        on = labels >= 0
        id_map[on] = new_of[labels[on]]
        self.previous = id_map
        return id_map.copy()


def wall_cells_of(mask: np.ndarray, periodic: Periodic = (False, False)) -> np.ndarray:
    """Inside cells with a wall face: a face to an outside cell or to a non-periodic box edge.

    ``periodic`` is (in x, in y), as everywhere in this module, whose arrays are (y, x).  The
    faces are the grid's (:func:`davinci_fluids.grids.base.wall_faces`, in array-axis order),
    which the duct solver and tv2d use too, so analysis and solver agree by construction.
    """
    px, py = periodic
    return wall_faces(np.asarray(mask, dtype=bool), (py, px)).any(axis=0)


def _unwrapped(index: np.ndarray, n: int, periodic: bool) -> np.ndarray:
    """Cell indices along one axis, shifted so that a periodic plug is contiguous.

    The circle of n cells is cut at the widest run of columns (rows) the plug does not meet,
    so a plug across the edge gets indices beyond n − 1 instead of a split in two.
    """
    if not periodic:
        return index.astype(float)
    occupied = np.zeros(n, dtype=bool)
    occupied[index] = True
    if occupied.all():
        return index.astype(float)
    # start the unwrapped range just after the widest empty gap
    empty = ~occupied
    doubled = np.concatenate([empty, empty])
    best_len, best_end, run = -1, 0, 0
    for i, e in enumerate(doubled):
        run = run + 1 if e else 0
        if run > best_len and run <= n:
            best_len, best_end = run, i
    start = (best_end + 1) % n
    return ((index - start) % n + start).astype(float)


def _axis_geometry(
    index: np.ndarray, n: int, origin: float, h: float, periodic: bool
) -> tuple[float, float, float]:
    """Centroid and face extents [m] of a plug along one axis (cell centres origin + (i+½)h).

    Periodic: the plug is unwrapped at its widest gap, so the centroid is the exact centroid
    of its contiguous copy and a plug across the edge gets a sensible one; values are mapped
    back into the box, centroid and x0 into [a, b), x1 into (a, b] (x0 > x1 when the plug
    crosses the edge).  A plug meeting every column uses the circular mean (the angle of the
    mean of exp(2πi(x − a)/L)), or the box centre when that mean vanishes (a full band).
    """
    length = n * h
    pos = _unwrapped(index, n, periodic)
    lo = origin + pos.min() * h
    hi = origin + (pos.max() + 1.0) * h
    if periodic and np.unique(index).size == n:
        z = np.mean(np.exp(2j * np.pi * (index + 0.5) / n))
        if abs(z) > 1e-9:
            centroid = origin + (np.angle(z) % (2 * np.pi)) / (2 * np.pi) * length
        else:
            centroid = origin + 0.5 * length
        return float(centroid), origin, origin + length
    centroid = origin + (pos.mean() + 0.5) * h
    if periodic:
        centroid = origin + (centroid - origin) % length
        lo = origin + (lo - origin) % length
        hi = origin + length - (origin + length - hi) % length
    return float(centroid), float(lo), float(hi)


def plug_table_2d(
    time: float,
    u: np.ndarray,
    id_map: np.ndarray,
    mask: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    dx: float,
    dy: float,
    mass: float | np.ndarray,
    *,
    friction_impulse: np.ndarray | None = None,
    forcing_impulse: np.ndarray | None = None,
    step_dt: float = float("nan"),
    wall_cells: np.ndarray | None = None,
    periodic: Periodic = (False, False),
) -> list[dict]:
    """One record per plug: geometry, (PlugMass), (FrictionForce) and (Accel).

    Forces come from the impulses of the step that produced ``u`` (of length ``step_dt``).
    ``friction_impulse`` is each cell's net friction impulse per unit duct length: the sum of
    the friction fluxes through its faces, walls included.  Summed over a plug the fluxes
    through its interior faces cancel, leaving the boundary integral over the plug's outline,
    (FrictionForce), ∮ τ·n ds (walls included), which is the 2D version of the channel's
    end-face flux difference.  (Accel) is then (F_f + F_forcing)/M_P with (PlugMass)
    M_P = Σ m over the plug.

    Parameters
    ----------
    time : float
        Snapshot time [s].
    u : ndarray, shape (ny, nx)
        Cell velocities [m s⁻¹].
    id_map : ndarray of int, shape (ny, nx)
        Plug ids (from :class:`PlugTracker2D`, or labels), −1 off plugs.
    mask : ndarray of bool, shape (ny, nx)
        Cells inside the section.
    x, y : ndarray, shapes (nx,), (ny,)
        Cell centres [m] (uniform spacing).
    dx, dy : float
        Cell sizes [m].
    mass : float or ndarray, shape (ny, nx)
        Mass of each cell per unit duct length [kg m⁻¹] (ρ dx dy).
    friction_impulse : ndarray, shape (ny, nx), optional
        Net friction impulse of the last step on each cell [N s m⁻¹].  Without it the
        force and acceleration are NaN.
    forcing_impulse : ndarray, shape (ny, nx), optional
        Impulse of gravity and forcing of the last step on each cell [N s m⁻¹]; default 0.
    step_dt : float
        Length of the last step [s]; NaN (t = 0: no step has acted) gives NaN forces.
    wall_cells : ndarray of bool, shape (ny, nx), optional
        Cells with a wall face; default :func:`wall_cells_of` (faces to outside cells and to
        non-periodic box edges).
    periodic : (bool, bool)
        Periodic in x, y: centroids and boxes are taken across the edges.

    Returns
    -------
    list of dict
        Sorted by ``plug_id``, with keys ``time`` [s], ``plug_id``, ``area`` [m²] (cells·dx·dy),
        ``equivalent_radius`` √(area/π) [m], ``subcell_area`` [m²] and
        ``subcell_equivalent_radius`` [m] (the area inside the level set of the outer field,
        :func:`subcell_plug_fraction`), ``subcell_perimeter`` [m] (the isotropic total
        variation of that fraction field), ``subcell_aspect_ratio`` and
        ``subcell_orientation`` [rad] (the shape of the sub-cell region from its second
        moments, :func:`subcell_shape`), ``centroid_x``, ``centroid_y`` [m],
        ``bbox_x0``, ``bbox_x1``, ``bbox_y0``, ``bbox_y1`` [m] (cell-face extents; across a
        periodic edge x0 > x1), ``cells``, ``velocity`` [m s⁻¹] (the plug's value; the
        mass-weighted mean if its cells are not bitwise equal), ``mass`` [kg m⁻¹]
        (PlugMass), ``friction_force`` [N m⁻¹] (FrictionForce), ``acceleration`` [m s⁻²]
        (Accel), ``touches_wall`` (0/1).
    """
    u, mask = _check_shapes(u, mask)
    id_map = np.asarray(id_map)
    ny, nx = u.shape
    px, py = periodic
    mass_arr = np.broadcast_to(np.asarray(mass, dtype=float), u.shape)
    walls = wall_cells_of(mask, periodic) if wall_cells is None else np.asarray(wall_cells, bool)
    have_force = friction_impulse is not None and np.isfinite(step_dt)
    x0_face = float(x[0]) - 0.5 * dx
    y0_face = float(y[0]) - 0.5 * dy
    rows: list[dict] = []
    on = (id_map >= 0) & mask
    for pid in np.unique(id_map[on]):
        jj, ii = np.nonzero(on & (id_map == pid))
        ncell = int(jj.size)
        area = ncell * dx * dy
        cx, bx0, bx1 = _axis_geometry(ii, nx, x0_face, dx, px)
        cy, by0, by1 = _axis_geometry(jj, ny, y0_face, dy, py)
        values = u[jj, ii]
        m_cells = mass_arr[jj, ii]
        plug_mass = float(np.sum(m_cells))
        # a polished plug is bitwise uniform: report that value, not a rounded mean of it
        if np.all(values == values[0]):
            velocity = float(values[0])
        else:
            velocity = float(np.sum(m_cells * values) / plug_mass)
        if have_force:
            f_imp = float(np.sum(np.asarray(friction_impulse)[jj, ii]))
            g_imp = (
                float(np.sum(np.asarray(forcing_impulse)[jj, ii]))
                if forcing_impulse is not None
                else 0.0
            )
            friction = f_imp / step_dt
            accel = (f_imp + g_imp) / (step_dt * plug_mass)
        else:  # t = 0, or no impulses: no step has acted that we can account for
            friction = accel = float("nan")
        cells_of_plug = np.zeros(u.shape, dtype=bool)
        cells_of_plug[jj, ii] = True
        fraction = subcell_plug_fraction(u, cells_of_plug, mask, dx, dy, periodic)
        subcell_area = float(np.sum(fraction)) * dx * dy
        # the perimeter of the sub-cell region: the isotropic total variation of its fraction
        # field (central differences, the field changing from 1 to 0 over about a cell)
        gy, gx = np.gradient(fraction, dy, dx)
        subcell_perimeter = float(np.sum(np.hypot(gx, gy))) * dx * dy
        aspect, orientation = subcell_shape(fraction, cx, cy, x, y, dx, dy, periodic,
                                            spans=(np.unique(ii).size == nx and px,
                                                   np.unique(jj).size == ny and py))  # fmt: skip
        rows.append(
            dict(
                time=float(time), plug_id=int(pid), area=area,
                equivalent_radius=float(np.sqrt(area / np.pi)),
                subcell_area=subcell_area,
                subcell_equivalent_radius=float(np.sqrt(subcell_area / np.pi)),
                subcell_perimeter=subcell_perimeter,
                subcell_aspect_ratio=aspect, subcell_orientation=orientation,
                centroid_x=cx, centroid_y=cy, bbox_x0=bx0, bbox_x1=bx1, bbox_y0=by0,
                bbox_y1=by1, cells=ncell, velocity=velocity, mass=plug_mass,
                friction_force=friction, acceleration=accel,
                touches_wall=int(np.any(walls[jj, ii])),
            )
        )  # fmt: skip
    return rows


#: :func:`subcell_shape`: eigenvalues closer than this (relative) leave the axis undefined
ROUND_PLUG = 1e-3


def subcell_shape(
    fraction: np.ndarray,
    cx: float,
    cy: float,
    x: np.ndarray,
    y: np.ndarray,
    dx: float,
    dy: float,
    periodic: Periodic = (False, False),
    spans: tuple[bool, bool] = (False, False),
) -> tuple[float, float]:
    r"""Aspect ratio and orientation of a plug from the second moments of its sub-cell
    fraction field (issue 11).

    With φ the fraction of each cell inside the plug (:func:`subcell_plug_fraction`),
    (ξ, η) the offsets of the cell centres from a reference point (c_x, c_y) near the plug
    (its cells' centroid; nearest periodic image) and (ξ̄, η̄) = Σ φ (ξ, η) / Σ φ the offset
    of the sub-cell region's own centroid, the central inertia tensor

    .. math::

        J = \sum_{\text{cells}} φ \begin{pmatrix} (ξ - ξ̄)^2 & (ξ - ξ̄)(η - η̄) \\
            (ξ - ξ̄)(η - η̄) & (η - η̄)^2 \end{pmatrix}
            + \sum φ \begin{pmatrix} Δx^2/12 & 0 \\ 0 & Δy^2/12 \end{pmatrix}

    has eigenvalues λ₁ ≤ λ₂.  The second sum is each cell's own moment, exact for a whole
    cell, so a plug made of whole cells gets the moments of its union of squares exactly.
    The aspect ratio is √(λ₁/λ₂) ∈ (0, 1] (1: as round as a disc or a square; an ellipse of
    semi-axes a ≤ b gives exactly a/b), and the orientation is the angle of the major axis
    (the eigenvector of λ₂) from the x axis, in (−π/2, π/2] [rad].  An axis has no sign, so
    a major axis near the y axis may read either side of ±π/2.  The orientation is NaN for a
    plug rounder than λ₂ − λ₁ ≤ 10⁻³ λ₂ (aspect ratio above 0.9995), whose axis is below
    what the sub-cell edge resolves (the ratio of a self-similar plug moves by up to 0.35 %
    between snapshots at 128², docs/duct.md).  Both are invariant under a uniform scaling of
    the plug, so a self-similar plug (THEORY.md §4.4) keeps them constant in time.  They use
    every cell of the edge, so they are far less noisy than extents along a few rays.  A plug
    that meets every row or column along a periodic axis (``spans``: a band) has no finite
    moments there: both are NaN.

    Parameters
    ----------
    fraction : (ny, nx) fractions in [0, 1] (0 outside the plug's edge band).
    cx, cy : the reference point [m], within about half the box of the plug along a periodic
        axis (:func:`plug_table_2d` passes its cells' centroid).
    x, y : cell centres [m], shapes (nx,), (ny,).
    dx, dy : cell sizes [m].
    periodic : periodic in (x, y): offsets to the nearest image.
    spans : the plug meets every column (x) or row (y) along a periodic axis.

    Returns
    -------
    (aspect_ratio, orientation) : dimensionless, rad.
    """
    if spans[0] or spans[1]:
        return float("nan"), float("nan")
    fraction = np.asarray(fraction, dtype=float)
    total = float(np.sum(fraction))
    if not total > 0.0:
        return float("nan"), float("nan")
    offsets = []
    for centres, c, h, per in ((x, cx, dx, periodic[0]), (y, cy, dy, periodic[1])):
        d = np.asarray(centres, dtype=float) - c
        if per:
            length = d.size * h
            d = (d + 0.5 * length) % length - 0.5 * length
        offsets.append(d)
    xi, eta = np.meshgrid(offsets[0], offsets[1])
    # about the sub-cell region's own centroid, not the reference point
    xi = xi - float(np.sum(fraction * xi)) / total
    eta = eta - float(np.sum(fraction * eta)) / total
    jxx = float(np.sum(fraction * xi * xi)) + total * dx * dx / 12.0
    jyy = float(np.sum(fraction * eta * eta)) + total * dy * dy / 12.0
    jxy = float(np.sum(fraction * xi * eta))
    lam_small, lam_large = np.linalg.eigvalsh(np.array([[jxx, jxy], [jxy, jyy]]))
    aspect = float(np.sqrt(max(lam_small, 0.0) / lam_large))
    if lam_large - lam_small <= ROUND_PLUG * lam_large:
        return aspect, float("nan")
    # the direction that maximises eᵀJe: 2θ = atan2(2 J_xy, J_xx − J_yy), θ ∈ (−π/2, π/2]
    return aspect, 0.5 * float(np.arctan2(2.0 * jxy, jxx - jyy))


def _psi_direction(u: np.ndarray, mask: np.ndarray, h: float, axis: int, per: bool) -> np.ndarray:
    """Cell value of ½(∂v)² along one axis: the mean of the cell's two face values.

    Face values ½(Δu/h)² live on interior faces; a cell with one face missing (a wall, free
    or frictional, carries no gradient of the interior field) uses the other, with both
    missing it gets 0.
    """
    n = u.shape[axis]
    nxt = np.roll(u, -1, axis=axis)
    ok = mask & np.roll(mask, -1, axis=axis)
    if not (per and n > 1):
        sl = [slice(None), slice(None)]
        sl[axis] = slice(n - 1, n)
        ok[tuple(sl)] = False
    # face k along the axis joins cells k and k+1 (mod n); NaN where there is no face
    face = np.where(ok, 0.5 * ((nxt - u) / h) ** 2, np.nan)
    ahead = face  # the face after the cell
    behind = np.roll(face, 1, axis=axis)  # the face before it
    if not (per and n > 1):
        sl = [slice(None), slice(None)]
        sl[axis] = slice(0, 1)
        behind[tuple(sl)] = np.nan
    count = np.isfinite(ahead).astype(float) + np.isfinite(behind)
    total = np.nan_to_num(ahead, nan=0.0) + np.nan_to_num(behind, nan=0.0)
    return np.where(count > 0, total / np.maximum(count, 1.0), 0.0)


def psi_2d(
    u: np.ndarray, mask: np.ndarray, dx: float, dy: float, periodic: Periodic = (False, False)
) -> np.ndarray:
    """ψ = ½|∇v|² = ½ T̃:T̃ at cell centres [s⁻²] (THEORY.md §2.3; paper (Psi)).

    Built from face differences: on each interior face ψ_f = ½(Δu/h)², and a cell's ψ is the
    sum over x and y of the mean of its two face values in that direction (a missing wall
    face is replaced by the other face of the pair; both missing → 0).  So ψ is exactly 0,
    bitwise, in every cell whose four faces join equal values (inside a polished plug; plug
    cells on the plug's edge carry half the edge face), exact for a linear field away from
    walls, and ½|∇v|² + (h²/8)(∂²v)² per direction for a quadratic one.

    Parameters
    ----------
    u : ndarray, shape (ny, nx)
        Cell velocities [m s⁻¹].
    mask : ndarray of bool, shape (ny, nx)
        Cells inside the section.
    dx, dy : float
        Cell sizes [m].
    periodic : (bool, bool)
        Periodic in x (axis 1), y (axis 0): the wrap faces are interior faces.

    Returns
    -------
    ndarray, shape (ny, nx)
        ψ [s⁻²], NaN outside the mask.
    """
    u, mask = _check_shapes(u, mask)
    psi = _psi_direction(u, mask, dx, 1, periodic[0]) + _psi_direction(u, mask, dy, 0, periodic[1])
    return np.where(mask, psi, np.nan)


def _distance_from(seed: np.ndarray, dx: float, dy: float, periodic: Periodic) -> np.ndarray:
    """Euclidean distance [m] from each cell centre to the nearest ``seed`` cell centre.

    Periodic directions are handled by tiling the grid three times along them.
    """
    px, py = periodic
    reps = (3 if py else 1, 3 if px else 1)
    tiled = np.tile(~seed, reps)
    dist = ndimage.distance_transform_edt(tiled, sampling=(dy, dx))
    ny, nx = seed.shape
    j0 = ny if py else 0
    i0 = nx if px else 0
    return dist[j0 : j0 + ny, i0 : i0 + nx]


def psi_area_rate(
    psi_before: np.ndarray,
    psi_after: np.ndarray,
    labels_before: np.ndarray,
    labels_after: np.ndarray,
    plug: int,
    span: float,
    dx: float,
    dy: float,
    *,
    u_before: np.ndarray,
    u_after: np.ndarray,
    mask: np.ndarray | None = None,
    periodic: Periodic = (False, False),
    width: float = 3.0,
    fit_width: float = 5.0,
    degree: int = 2,
) -> float:
    r"""dA/dt of one plug predicted by (PsiNormal), integrated over its boundary [m² s⁻¹].

    (PsiNormal) gives the boundary's normal velocity V = −∂ₜψ ∇ψ/|∇ψ|²; its boundary
    integral ∮ Vₙ ds is the plug's area rate.  As in the channel
    (:func:`davinci_fluids.analysis.plugs.psi_front_speed`), ψ jumps at the plug edge from 0
    to its outer value ψ_o, so ∂ₜψ and ∇ψ both carry a δ on ∂Ω and only a weak form is
    well defined.  Write ψ = ψ_o(x, t)·1[x ∉ Ω(t)], with ψ_o the smooth outer field
    continued a little into the plug, and n the outward normal of Ω.  Then

    .. math::

        \partial_t\psi = (\partial_t\psi_o)\,1_{\notin\Omega}
            - \psi_o V_n\,\delta_{\partial\Omega},
        \qquad \nabla\psi = \psi_o\, n\, \delta_{\partial\Omega} + \dots

    (the δ weights reproduce V·n = Vₙ in (PsiNormal): "the δ-functions cancel").  Integrating
    ∂ₜψ over a fixed band N that contains the boundary at both times,

    .. math::

        \oint_{\partial\Omega} \psi_o V_n\, ds
            = -\frac{d}{dt}\int_N \psi\, dA + \int_{N\setminus\Omega} \partial_t\psi_o\, dA .

    The second term is the change of ψ in the outer flow itself.  In the channel it is 0
    (v_out = v₀ + gt keeps its shape); in the duct it is not, because the friction
    (γp/ρ) div(∇v/|∇v|) ≠ 0 on curved level sets (THEORY.md §3).  For the paraboloid it is
    about −2w/R times the first term for a band of width w, so it must be kept.  Dividing by
    the boundary mean ψ̄_o of ψ_o gives dA/dt = ∮Vₙ ds, exactly when ψ_o or Vₙ is constant
    along the boundary (a round plug); otherwise it is the perimeter times the ψ_o-weighted
    mean of Vₙ.

    On the grid, between the snapshots ``before`` and ``after`` a time ``span`` apart:

    - s = distance from the nearest cell centre of the plug at either time; N = cells with
      s ≤ ``width``·h (their ψ feels the edge face), the fit zone F = cells with
      ``width``·h < s ≤ (``width`` + ``fit_width``)·h (pure outer flow; cells of other
      plugs and their ``width``-neighbourhood left out);
    - the first term is −Σ_N (ψ_after − ψ_before) dA/span;
    - the outer field is parametrised by the mid-time velocity gap Δu = |ū − V̄| (ū, V̄ the
      means of the two snapshots' cell and plug values): the plug edge is *where* the outer
      flow meets the plug velocity ((PlugVelocity) matching), so Δu = 0 is the mid-time
      boundary with no geometric offset to estimate.  ∂ₜψ_o and ψ_o are polynomials of
      degree ``degree`` in Δu fitted over F (cell rates (ψ_after − ψ_before)/span and mid
      values) and extrapolated into N.  ψ_o is close to quadratic in the distance over a
      few cells (relative change ≈ 25 % per cell at R = 15h for the paraboloid), which is
      why the default degree is 2: a linear fit is off by 10–25 %;
    - the second term sums the fitted rate over N with weight 1 for cells outside the plug at
      both times, ½ for cells in it at one time, 0 for plug cells at both; ψ̄_o is the fitted
      ψ_o at Δu = 0.

    The edge face's ψ grows like the square of its outer cell's distance to the true edge,
    so one cell's contribution is not linear in time; summed over a plug's boundary these
    phases are spread over a cell, which is what makes the 2D weak form much smoother than
    the tracked area (whose cell count jumps by whole rings).  The remaining error is
    O(h/R); tests/test_plugs2d.py measures it on the exact axisymmetric solution.

    Parameters
    ----------
    psi_before, psi_after : ndarray, shape (ny, nx)
        ψ from :func:`psi_2d` at the two snapshots [s⁻²] (NaN outside the section).
    labels_before, labels_after : ndarray of int, shape (ny, nx)
        Persistent id maps (:class:`PlugTracker2D`) at the two snapshots.
    plug : int
        The plug's id.
    span : float
        Time between the snapshots [s].
    dx, dy : float
        Cell sizes [m].
    u_before, u_after : ndarray, shape (ny, nx)
        Cell velocities at the two snapshots [m s⁻¹].
    mask : ndarray of bool, optional
        Cells inside the section; default: where both ψ are finite.
    periodic : (bool, bool)
        Periodic in x, y.
    width, fit_width : float
        Band and fit-zone widths in cells (h = max(dx, dy)).
    degree : int
        Degree of the outer-flow fits in Δu.

    Returns
    -------
    float
        dA/dt [m² s⁻¹]; NaN when the plug is missing at either time, another plug lies in the
        band N, the fit zone has too few distinct points, or ψ̄_o ≤ 0.
    """
    psi_b = np.asarray(psi_before, dtype=float)
    psi_a = np.asarray(psi_after, dtype=float)
    lab_b = np.asarray(labels_before)
    lab_a = np.asarray(labels_after)
    inside = np.isfinite(psi_b) & np.isfinite(psi_a) if mask is None else np.asarray(mask, bool)
    in_b = (lab_b == plug) & inside
    in_a = (lab_a == plug) & inside
    if not in_b.any() or not in_a.any() or not span > 0:
        return float("nan")
    union = in_b | in_a
    h = max(dx, dy)
    dist = _distance_from(union, dx, dy, periodic)
    near = inside & (dist <= width * h * (1 + 1e-9))
    fit = inside & ~near & (dist <= (width + fit_width) * h * (1 + 1e-9))
    other = (((lab_b >= 0) & (lab_b != plug)) | ((lab_a >= 0) & (lab_a != plug))) & inside
    if (other & near).any():
        return float("nan")  # another plug's jump in the band: the weak form can't split them
    if other.any():  # keep the fit zone in the outer flow of this plug only
        fit &= _distance_from(other, dx, dy, periodic) > width * h
    ub = np.asarray(u_before, dtype=float)
    ua = np.asarray(u_after, dtype=float)
    v_mid = 0.5 * (float(np.mean(ub[in_b])) + float(np.mean(ua[in_a])))
    gap = np.abs(0.5 * (ub + ua) - v_mid)
    if np.unique(gap[fit]).size < degree + 2:
        return float("nan")
    rate = (psi_a - psi_b) / span
    rate_poly = np.polynomial.Polynomial.fit(gap[fit], rate[fit], degree)
    mid_poly = np.polynomial.Polynomial.fit(gap[fit], 0.5 * (psi_a + psi_b)[fit], degree)
    cell_area = dx * dy
    # change of ∫_N ψ, and the outer flow's own change over N \ Ω (time-averaged plug)
    first = -float(np.sum(rate[near])) * cell_area
    weight = 1.0 - 0.5 * (in_b.astype(float) + in_a)
    second = float(np.sum(weight[near] * rate_poly(gap[near]))) * cell_area
    psi_edge = float(mid_poly(0.0))
    if not psi_edge > 0:
        return float("nan")
    return (first + second) / psi_edge


def add_area_rates_2d(
    rows: list[dict],
    times: np.ndarray,
    id_maps: np.ndarray,
    psi: np.ndarray,
    velocity: np.ndarray,
    dx: float,
    dy: float,
    *,
    mask: np.ndarray | None = None,
    periodic: Periodic = (False, False),
    **psi_kwargs,
) -> None:
    """Fill ``area_rate`` (tracked) and ``psi_area_rate`` ((PsiNormal)) in plug records, and
    from the sub-cell edge, where the records have it, ``subcell_area_rate`` and
    ``subcell_normal_speed`` (the rate over the perimeter: the mean outward speed of the edge).

    For a plug seen at the neighbouring snapshots j−1 and j+1 (one-sided at the ends), the
    tracked rate is the centred difference of its area and the ψ rate is
    :func:`psi_area_rate` over the same two snapshots; otherwise both are NaN.  In place.

    Parameters
    ----------
    rows : list of dict
        Records from :func:`plug_table_2d` (any order, several snapshots).
    times : ndarray, shape (nt,)
        Snapshot times [s]; each record's ``time`` must be one of them.
    id_maps : ndarray of int, shape (nt, ny, nx)
        Persistent id maps of the snapshots.
    psi : ndarray, shape (nt, ny, nx)
        ψ of the snapshots (:func:`psi_2d`) [s⁻²].
    velocity : ndarray, shape (nt, ny, nx)
        Cell velocities of the snapshots [m s⁻¹].
    dx, dy : float
        Cell sizes [m].
    mask, periodic, **psi_kwargs
        Passed to :func:`psi_area_rate`.
    """
    times = np.asarray(times, dtype=float)
    index = {float(t): j for j, t in enumerate(times)}
    area_at: list[dict[int, float]] = [dict() for _ in times]
    subcell_at: list[dict[int, float]] = [dict() for _ in times]
    for rec in rows:
        j = index[float(rec["time"])]
        area_at[j][int(rec["plug_id"])] = float(rec["area"])
        subcell_at[j][int(rec["plug_id"])] = float(rec.get("subcell_area", np.nan))
    nt = times.size
    for rec in rows:
        j, pid = index[float(rec["time"])], int(rec["plug_id"])
        rec["area_rate"] = rec["psi_area_rate"] = float("nan")
        if "subcell_area" in rec:
            rec["subcell_area_rate"] = rec["subcell_normal_speed"] = float("nan")
        lo, hi = max(j - 1, 0), min(j + 1, nt - 1)
        if lo == hi or pid not in area_at[lo] or pid not in area_at[hi]:
            continue
        span = float(times[hi] - times[lo])
        rec["area_rate"] = (area_at[hi][pid] - area_at[lo][pid]) / span
        if "subcell_area" in rec:
            rate = (subcell_at[hi][pid] - subcell_at[lo][pid]) / span
            rec["subcell_area_rate"] = rate
            if rec.get("subcell_perimeter", 0.0) > 0:
                rec["subcell_normal_speed"] = rate / rec["subcell_perimeter"]
        rec["psi_area_rate"] = psi_area_rate(
            psi[lo], psi[hi], id_maps[lo], id_maps[hi], pid, span, dx, dy,
            u_before=velocity[lo], u_after=velocity[hi], mask=mask, periodic=periodic,
            **psi_kwargs,
        )  # fmt: skip


#: sub-samples per cell side for the sub-cell plug area
SUBCELL_SAMPLES = 8
#: half-width (cells) of the window of outer cells fitted around each band cell
SUBCELL_WINDOW = 4
#: rings of cells around a plug left out of the fit (they carry the edge's defect)
SUBCELL_SKIP = 2


def subcell_plug_fraction(
    u: np.ndarray,
    plug: np.ndarray,
    mask: np.ndarray,
    dx: float,
    dy: float,
    periodic: Periodic = (False, False),
) -> np.ndarray:
    r"""The fraction of each cell inside a plug whose edge is the level set v = V of the
    outer field, to better than a cell (issue 11).

    A plug's cells are those that the solver fused; its true edge lies inside the cells
    around them.  The cells straddling the edge are the least reliable ones: in them the
    discrete solution carries a small velocity defect (measured 1e-6 at 128² in a free disc,
    far below the solver's certified per-cell error at tolerance 1e-8), which decides whether
    they are fused or not.  The outer field beyond them is accurate (1e-5 against the exact
    outer solution of that disc), so the edge is taken from it, as the channel's sub-cell
    edges are (:func:`~davinci_fluids.analysis.plugs.edge_position`): for every *band* cell
    (a plug cell next to a non-plug cell inside the section, or such a non-plug cell), a
    quadratic in (x, y) is fitted by least squares to the outer cells in a
    (2·:data:`SUBCELL_WINDOW` + 1)² window around the nearest first-ring cell, leaving out
    the plug and its first ring (the straddling cells); the fraction of the band cell is the
    share of its :data:`SUBCELL_SAMPLES`² sub-points where that quadratic is on the plug's
    side of V.  Plug cells away from the edge count 1, other cells 0; a band cell with too
    few outer cells for a fit keeps its cell value (1 in the plug, 0 outside).

    Parameters
    ----------
    u : (ny, nx) cell velocities [m s⁻¹].
    plug : (ny, nx) bool, the plug's cells (bitwise uniform).
    mask : (ny, nx) bool, cells inside the section.
    dx, dy : cell sizes [m].
    periodic : periodic in (x, y).

    Returns
    -------
    (ny, nx) array of fractions in [0, 1] (0 outside the section).
    """
    u, mask = _check_shapes(u, mask)
    plug = np.asarray(plug, dtype=bool) & mask
    frac = plug.astype(float)
    if not plug.any():
        return frac
    ny, nx = u.shape
    value = float(u[plug][0])
    near = _dilate(plug, periodic) & mask
    ring = near & ~plug
    if not ring.any():
        return frac  # the plug fills its part of the section
    edge_cells = plug & _dilate(ring, periodic)
    skipped = near
    for _ in range(SUBCELL_SKIP - 1):
        skipped = _dilate(skipped, periodic) & mask
    band = (skipped & ~plug) | edge_cells
    outer = mask & ~skipped  # fitted cells: outside the plug and its first rings
    offsets = (np.arange(SUBCELL_SAMPLES) + 0.5) / SUBCELL_SAMPLES - 0.5
    sub_y, sub_x = np.meshgrid(offsets * dy, offsets * dx, indexing="ij")
    w = SUBCELL_WINDOW
    ring_j, ring_i = np.nonzero(ring)
    fits: dict[tuple[int, int], np.ndarray | None] = {}
    for j, i in zip(*np.nonzero(band), strict=True):
        # the nearest first-ring cell (periodic distances where the section wraps)
        dj, di = ring_j - j, ring_i - i
        if periodic[1]:
            dj = (dj + ny // 2) % ny - ny // 2
        if periodic[0]:
            di = (di + nx // 2) % nx - nx // 2
        k = int(np.argmin((dj * dy) ** 2 + (di * dx) ** 2))
        anchor = (int(ring_j[k]), int(ring_i[k]))
        if anchor not in fits:
            fits[anchor] = _outer_quadratic(u, outer, anchor, w, dx, dy, periodic)
        coef = fits[anchor]
        if coef is None:
            continue
        side = np.sign(value - u[anchor])  # +1: the plug is above its surroundings (a maximum)
        if side == 0:
            continue
        ox = float(di[k] * -1) * dx  # the band cell's centre relative to the anchor
        oy = float(dj[k] * -1) * dy
        X, Y = sub_x + ox, sub_y + oy
        fitted = coef[0] + coef[1] * X + coef[2] * Y + coef[3] * X * X + coef[4] * Y * Y
        fitted = fitted + coef[5] * X * Y
        frac[j, i] = float(np.mean(side * (fitted - value) >= 0.0))
    return frac


def _dilate(cells: np.ndarray, periodic: Periodic) -> np.ndarray:
    """The cells and their 8 neighbours (wrapping along periodic axes)."""
    out = cells.copy()
    for sj in (-1, 0, 1):
        for si in (-1, 0, 1):
            if sj == si == 0:
                continue
            shifted = np.roll(np.roll(cells, sj, axis=0), si, axis=1)
            if not periodic[1]:
                if sj == 1:
                    shifted[0, :] = False
                elif sj == -1:
                    shifted[-1, :] = False
            if not periodic[0]:
                if si == 1:
                    shifted[:, 0] = False
                elif si == -1:
                    shifted[:, -1] = False
            out |= shifted
    return out


def _outer_quadratic(u, outer, anchor, w, dx, dy, periodic) -> np.ndarray | None:
    """Least-squares quadratic (1, x, y, x², y², xy) of the outer cells in the window around
    ``anchor``, in coordinates relative to it; None with fewer than 10 cells."""
    ny, nx = u.shape
    j0, i0 = anchor
    dj, di = np.mgrid[-w : w + 1, -w : w + 1]
    jj, ii = j0 + dj, i0 + di
    if periodic[1]:
        jj = jj % ny
    if periodic[0]:
        ii = ii % nx
    ok = (jj >= 0) & (jj < ny) & (ii >= 0) & (ii < nx)
    jj, ii, dj, di = jj[ok], ii[ok], dj[ok], di[ok]
    use = outer[jj, ii]
    if np.count_nonzero(use) < 10:
        return None
    X, Y = di[use] * dx, dj[use] * dy
    design = np.column_stack([np.ones(X.size), X, Y, X * X, Y * Y, X * Y])
    coef, *_ = np.linalg.lstsq(design, u[jj[use], ii[use]], rcond=None)
    return coef
