"""Readable NumPy twins of the 2D TV-prox kernels (and the discretisation candidates).

Read this module before :mod:`davinci_fluids.prox._tv2d_kernel`.  Everything is written with
array slices; the compiled kernel does the same arithmetic cell by cell, and the tests hold the
two equal to round-off.

Grid and faces
--------------
Cells are ``u[i, j]`` on an ``(n0, n1)`` array.  ``inside`` is the boolean mask of unknowns.
The x-face ``(i, j)`` joins cells ``(i, j)`` and ``(i+1, j)``; the y-face ``(i, j)`` joins
``(i, j)`` and ``(i, j+1)``.  A face is *interior* when both of its cells are inside; its
difference is ``ax[i, j] = u[i+1, j] − u[i, j]`` (resp. ``ay``).  Non-interior faces carry no
difference (stored as 0).  A face with exactly one inside cell, and the faces on the array
border of inside cells, are *wall faces*.  Along a *periodic* axis the array border is no wall:
the x-face ``(n0 − 1, j)`` joins ``(n0 − 1, j)`` to ``(0, j)`` (all index arithmetic wraps
around; the face masks say which faces exist).

Discretisations of the total variation
--------------------------------------
All candidates are sums of ℓ² norms of small groups of face differences, each group anchored
at a cell ``c`` and weighted by ``λ_c``:

``"iso"``     forward-difference isotropic TV: one group (E, N) per cell, weight λ_c.
``"sym4"``    the average of the four one-sided isotropic TVs: four groups (E,N), (E,S),
              (W,N), (W,S) per cell, weight λ_c/4 each.  Each interior face sits in four groups
              (two per adjacent cell), so its weight is the face average of λ.
``"upwind"``  Chambolle–Levine–Lucier (2011): one group per cell,
              ``‖((u_c−u_E)⁺, (u_c−u_W)⁺, (u_c−u_N)⁺, (u_c−u_S)⁺)‖``, weight λ_c.

The dual variable ``q`` has one component per group entry, shape ``(ncomp, n0, n1)``, with
``|q_group| ≤ radius`` (and ``q ≥ 0`` for ``"upwind"``).  Frictional walls add four more
components per cell (E, W, N, S wall faces), each in ``[−c_w, c_w]`` where ``c_w`` is the
wall capacity on that face (0 where the face is not a wall).
"""

from __future__ import annotations

import numpy as np

SCHEMES = ("iso", "sym4", "upwind")
NCOMP = {"iso": 2, "sym4": 8, "upwind": 4}
# ‖K‖² bound of each scheme's difference operator (Lipschitz constant for unit mass)
NORM2 = {"iso": 8.0, "sym4": 32.0, "upwind": 16.0}


# --------------------------------------------------------------------------- geometry
def interior_faces(inside: np.ndarray, periodic=(False, False)) -> tuple[np.ndarray, np.ndarray]:
    """Boolean ``(n0, n1)`` arrays: x-face ``(i, j)`` / y-face ``(i, j)`` is interior.

    The x-face ``(n0 − 1, j)`` joins the last row to the first one; it exists only when axis 0
    is periodic (likewise the y-face ``(i, n1 − 1)`` for axis 1).
    """
    fx = inside & np.roll(inside, -1, axis=0)
    fy = inside & np.roll(inside, -1, axis=1)
    if not periodic[0]:
        fx[-1, :] = False
    if not periodic[1]:
        fy[:, -1] = False
    return fx, fy


def wall_faces(inside: np.ndarray, periodic=(False, False)) -> np.ndarray:
    """``(4, n0, n1)`` booleans: the E, W, N, S face of inside cell ``c`` is a wall face.

    Faces across the array edge are walls unless that axis is periodic.
    """
    fx, fy = interior_faces(inside, periodic)
    out_e = ~fx
    out_w = ~np.roll(fx, 1, axis=0)
    out_n = ~fy
    out_s = ~np.roll(fy, 1, axis=1)
    return np.stack([out_e, out_w, out_n, out_s]) & inside[None]


def face_differences(u, fx, fy):
    """``ax[i, j] = u[i+1, j] − u[i, j]`` on interior x-faces, ``ay`` likewise, 0 elsewhere.

    Indices wrap around (``u[n0, j]`` is ``u[0, j]``); the masks decide which faces exist.
    """
    ax = np.roll(u, -1, axis=0) - u
    ay = np.roll(u, -1, axis=1) - u
    return np.where(fx, ax, 0.0), np.where(fy, ay, 0.0)


def divergence_adjoint(gx, gy):
    """``Dᵀ``: cell field of face fluxes, ``(Dᵀg)_c = g_W − g_E + g_S − g_N``."""
    return -gx - gy + np.roll(gx, 1, axis=0) + np.roll(gy, 1, axis=1)


def _west(a):
    """``out[i] = a[i − 1]`` (wrapping; the face masks zero what does not exist)."""
    return np.roll(a, 1, axis=0)


def _south(a):
    return np.roll(a, 1, axis=1)


def _from_west(a):
    """Adjoint of :func:`_west`: ``out[i] = a[i+1]``."""
    return np.roll(a, -1, axis=0)


def _from_south(a):
    return np.roll(a, -1, axis=1)


# --------------------------------------------------------------------------- operators
def groups(ax, ay, scheme):
    """Group entries ``K u`` (shape ``(ncomp, n0, n1)``) from the face differences."""
    if scheme == "iso":
        return np.stack([ax, ay])
    axw, ays = _west(ax), _south(ay)
    if scheme == "sym4":
        # groups (E,N), (E,S), (W,N), (W,S), each as (x, y) components
        return np.stack([ax, ay, ax, ays, axw, ay, axw, ays])
    if scheme == "upwind":
        # u_c − u_E, u_c − u_W, u_c − u_N, u_c − u_S
        return np.stack([-ax, axw, -ay, ays])
    raise ValueError(f"unknown scheme {scheme!r}")


def groups_adjoint(q, scheme):
    """Face fluxes ``(gx, gy)`` with ``<groups(ax, ay), q> = <ax, gx> + <ay, gy>``."""
    if scheme == "iso":
        return q[0].copy(), q[1].copy()
    if scheme == "sym4":
        gx = q[0] + q[2] + _from_west(q[4] + q[6])
        gy = q[1] + q[5] + _from_south(q[3] + q[7])
        return gx, gy
    if scheme == "upwind":
        return -q[0] + _from_west(q[1]), -q[2] + _from_south(q[3])
    raise ValueError(f"unknown scheme {scheme!r}")


def group_norms(g, scheme):
    """ℓ² norm of each group, shape ``(ngroups, n0, n1)``."""
    if scheme == "iso":
        return np.hypot(g[0], g[1])[None]
    if scheme == "sym4":
        return np.hypot(g[0::2], g[1::2])
    gp = np.maximum(g, 0.0)
    return np.sqrt(np.sum(gp * gp, axis=0))[None]


def project(y, radius, scheme):
    """Projection onto ``{|q_group| ≤ radius}`` (and ``q ≥ 0`` for ``"upwind"``)."""
    if scheme == "upwind":
        y = np.maximum(y, 0.0)  # then group_norms is the plain norm of the 4 entries
    norms = group_norms(y, scheme)
    scale = np.where(norms > radius, radius / np.maximum(norms, 1e-300), 1.0)
    if scheme == "sym4":
        return y * np.repeat(scale, 2, axis=0)
    return y * scale


class Problem:
    """Everything fixed during one solve: data, weights, geometry, scheme.

    ``radius`` is the per-cell ball radius of each group (λ_c, or λ_c/4 for ``"sym4"``);
    ``cw`` the ``(4, n0, n1)`` wall capacities (E, W, N, S) or ``None``; ``vw`` the wall
    velocity seen by each inside cell; ``periodic`` whether axis 0 / axis 1 wraps around.
    """

    def __init__(self, w, lam, mass, inside, scheme, cw=None, vw=None, periodic=(False, False)):
        self.w = w
        self.mass = mass
        self.inside = inside
        self.scheme = scheme
        self.periodic = tuple(bool(p) for p in periodic)
        self.fx, self.fy = interior_faces(inside, self.periodic)
        self.radius = lam / 4.0 if scheme == "sym4" else lam
        self.ncomp = NCOMP[scheme]
        self.cw = cw
        self.vw = vw
        self.lipschitz = (NORM2[scheme] + (4.0 if cw is not None else 0.0)) / mass[inside].min()

    def tv_part(self, q):
        return q[: self.ncomp]

    def wall_part(self, q):
        return q[self.ncomp :]


# --------------------------------------------------------------------------- twins
def apply_K(prob: Problem, u):
    """``K u − b``: group entries, then (with walls) ``u_c − V_w`` on each wall face."""
    ax, ay = face_differences(u, prob.fx, prob.fy)
    g = groups(ax, ay, prob.scheme)
    if prob.cw is None:
        return g
    wall = np.broadcast_to((u - prob.vw) * prob.inside, (4, *u.shape)) * (prob.cw > 0)
    return np.concatenate([g, wall])


def apply_KT(prob: Problem, q):
    """``Kᵀ q`` (cell field; 0 outside)."""
    gx, gy = groups_adjoint(prob.tv_part(q), prob.scheme)
    z = divergence_adjoint(gx * prob.fx, gy * prob.fy)
    if prob.cw is not None:
        z = z + np.sum(prob.wall_part(q), axis=0)
    return z * prob.inside


def project_all(prob: Problem, y):
    out = project(prob.tv_part(y), prob.radius, prob.scheme)
    # entries on non-interior faces stay exactly 0
    out = out * _valid_entries(prob)
    if prob.cw is None:
        return out
    return np.concatenate([out, np.clip(prob.wall_part(y), -prob.cw, prob.cw)])


def _valid_entries(prob: Problem):
    """Which group entries refer to an interior face (entries on other faces are 0)."""
    one = np.ones_like(prob.w)
    return groups(prob.fx * one, prob.fy * one, prob.scheme) != 0


def fista_step(prob: Problem, q, q_old, z, z_old, beta, tau):
    """One accelerated projected-gradient step on the dual (the kernel's iteration).

    With ``z = Kᵀq``: extrapolate ``y = q + β(q − q_old)`` (and ``Kᵀy`` from ``z``), form the
    primal ``u_y = w − M⁻¹Kᵀy``, ascend ``q⁺ = Π(y + τ(K u_y − b))``.  Returns
    ``(q⁺, Kᵀq⁺, restart)`` where ``restart = <y − q⁺, q⁺ − q>`` (> 0: momentum points uphill).
    """
    zy = z + beta * (z - z_old)
    u_y = (prob.w - zy / prob.mass) * prob.inside
    y = q + beta * (q - q_old)
    q_new = project_all(prob, y + tau * apply_K(prob, u_y))
    restart = float(np.sum((y - q_new) * (q_new - q)))
    return q_new, apply_KT(prob, q_new), restart


def tv_value(prob: Problem, u):
    """The (wall-including) TV term ``Σ_g r_g ‖(Ku)_g‖ + Σ_f c_f |u_c − V_f|``."""
    ax, ay = face_differences(u, prob.fx, prob.fy)
    g = groups(ax, ay, prob.scheme)
    n = group_norms(g, prob.scheme)
    val = float(np.sum(prob.radius[None] * n * prob.inside[None]))
    if prob.cw is not None:
        val += float(np.sum(prob.cw * np.abs(u - prob.vw)[None] * prob.inside[None]))
    return val


def gap_terms(prob: Problem, u, q):
    """``(Σ local gaps, TV(u), ½Σ m (u−w)²)`` at primal ``u`` and feasible dual ``q``.

    The duality gap of the pair is ``½‖u − u(q)‖²_M + Σ_g (r_g‖(Ku−b)_g‖ − <(Ku−b)_g, q_g>)``
    (each term ≥ 0), which :func:`davinci_fluids.prox.tv2d` assembles.
    """
    kub = apply_K(prob, u)
    local = tv_value(prob, u) - float(np.sum(kub * q))
    fid = 0.5 * float(np.sum(prob.mass * (u - prob.w) ** 2 * prob.inside))
    return local, tv_value(prob, u), fid


def solve_reference(prob: Problem, tol=1e-8, max_iter=100000, q0=None, check_every=10):
    """Plain-NumPy FISTA-with-restart dual solver (for studies and as the loop's twin).

    Returns ``(u, q, relative_gap, iterations)``.
    """
    shape = (prob.ncomp + (4 if prob.cw is not None else 0), *prob.w.shape)
    q = np.zeros(shape) if q0 is None else project_all(prob, q0)
    z = apply_KT(prob, q)
    q_old, z_old = q.copy(), z.copy()
    t = 1.0
    tau = 1.0 / prob.lipschitz
    rel = np.inf
    it = 0
    while it < max_iter:
        t_new = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
        beta = (t - 1.0) / t_new
        q_new, z_new, restart = fista_step(prob, q, q_old, z, z_old, beta, tau)
        q_old, z_old, q, z = q, z, q_new, z_new
        t = 1.0 if restart > 0 else t_new
        it += 1
        if it % check_every == 0:
            u = (prob.w - z / prob.mass) * prob.inside
            local, tv, fid = gap_terms(prob, u, q)
            rel = local / max(tv + fid, 1e-300)
            if rel <= tol:
                break
    u = (prob.w - z / prob.mass) * prob.inside
    return u, q, rel, it


def solve_chambolle_pock(prob: Problem, tol=1e-8, max_iter=100000, check_every=10):
    """Chambolle–Pock ALG2 (accelerated for the ``m_min``-strongly convex primal), for comparison.

    Returns ``(u, q, relative_gap, iterations)``; the gap is certified at ``(u(q), q)``.
    """
    shape = (prob.ncomp + (4 if prob.cw is not None else 0), *prob.w.shape)
    q = np.zeros(shape)
    u = prob.w * prob.inside
    ubar = u.copy()
    knorm = np.sqrt(prob.lipschitz * prob.mass[prob.inside].min())
    tau = sigma = 1.0 / knorm
    gamma = prob.mass[prob.inside].min()
    rel = np.inf
    it = 0
    while it < max_iter:
        q = project_all(prob, q + sigma * apply_K(prob, ubar))
        u_new = (u - tau * apply_KT(prob, q) + tau * prob.mass * prob.w) / (1.0 + tau * prob.mass)
        u_new *= prob.inside
        theta = 1.0 / np.sqrt(1.0 + 2.0 * gamma * tau)
        tau *= theta
        sigma /= theta
        ubar = u_new + theta * (u_new - u)
        u = u_new
        it += 1
        if it % check_every == 0:
            uq = (prob.w - apply_KT(prob, q) / prob.mass) * prob.inside
            local, tv, fid = gap_terms(prob, uq, q)
            rel = local / max(tv + fid, 1e-300)
            if rel <= tol:
                break
    return u, q, rel, it


def label_regions(u, inside, fx, fy, delta):
    """Twin of the kernel ``label_regions``: connected regions of inside cells joined by
    interior faces with ``|Δu| ≤ δ``, numbered in the order of their first cell, ``-1``
    outside.  Returns ``(labels, number of regions)``."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n0, n1 = u.shape
    idx = np.arange(n0 * n1).reshape(n0, n1)
    ax, ay = face_differences(u, fx, fy)
    jx = fx & (np.abs(ax) <= delta)
    jy = fy & (np.abs(ay) <= delta)
    rows = np.concatenate([idx[jx], idx[jy]])
    cols = np.concatenate([np.roll(idx, -1, axis=0)[jx], np.roll(idx, -1, axis=1)[jy]])
    graph = coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n0 * n1, n0 * n1))
    _, comp = connected_components(graph, directed=False)
    comp = comp.reshape(n0, n1)
    first = {}
    labels = np.full((n0, n1), -1, dtype=np.int64)
    for i, j in zip(*np.nonzero(inside), strict=True):
        labels[i, j] = first.setdefault(comp[i, j], len(first))
    return labels, len(first)


def region_polish(u, mass, inside, labels, k, cw, vw, delta):
    """Twin of the kernel ``region_polish``: the plug-polish candidate of the regions
    ``labels`` (``k`` of them, ``-1`` outside).  Each region of ≥ 2 cells is set to its
    mass-weighted mean; with walls (``cw`` not ``None``) a region whose wall faces all move
    at one velocity V, and whose mean is within δ of V, is set to V.  Returns ``(cand,
    number of regions of ≥ 2 cells, ½‖cand − u‖²_M)``."""
    m_in = mass[inside]
    lab = labels[inside]
    counts = np.bincount(lab, minlength=k)
    multi = counts[lab] >= 2
    value = np.bincount(lab, weights=m_in * u[inside], minlength=k) / np.bincount(
        lab, m_in, minlength=k
    )
    if cw is not None:
        on_wall = (cw.max(axis=0) > 0)[inside]
        v_in = vw[inside]
        v_lo = np.full(k, np.inf)
        v_hi = np.full(k, -np.inf)
        np.minimum.at(v_lo, lab[on_wall], v_in[on_wall])
        np.maximum.at(v_hi, lab[on_wall], v_in[on_wall])
        snap = (v_lo == v_hi) & (np.abs(value - v_lo) <= delta)
        value = np.where(snap, v_lo, value)
    cand = u.copy()
    cand[inside] = np.where(multi, value[lab], u[inside])
    d = (cand - u)[inside]
    return cand, int(np.count_nonzero(counts >= 2)), 0.5 * float(np.sum(m_in * d * d))
