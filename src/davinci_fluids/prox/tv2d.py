"""Weighted 2D total-variation proximal operator (weighted ROF) with a certified duality gap."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from davinci_fluids.prox import _tv2d_kernel as K
from davinci_fluids.prox._tv2d_reference import (
    NORM2,
    Problem,
    _valid_entries,
    project_all,
    wall_faces,
)

SCHEMES = ("upwind", "sym4", "iso")
_TINY = 1e-300
_PARALLEL_CELLS = 300_000
_EMPTY3 = np.zeros((4, 1, 1))
_EMPTY2 = np.zeros((1, 1))


@dataclass
class TV2DInfo:
    """What :func:`tv2d` certifies about its answer.

    Attributes
    ----------
    gap : float
        Achieved relative duality gap ``(P(u) − D(q)) / max(|P(u)|, tiny)`` of the returned pair.
    gap_abs : float
        The absolute gap ``P(u) − D(q)``; it bounds ``P(u) − min P`` and
        ``½‖u − u*‖²_M`` (the primal is 1-strongly convex in the mass norm).
    primal : float
        ``P(u)``.
    iterations : int
        Dual iterations run.
    converged : bool
        ``gap ≤ tol``.  False: ``message`` says why (the caller should raise).
    message : str
        Human-readable outcome.
    dual : numpy.ndarray
        Final dual field, shape ``(ncomp [+ 4], n0, n1)``; pass it as ``dual0`` to warm-start
        a nearby problem (same shape, scheme and wall setting).
    polished : bool
        Whether the plug polish (uniform plugs) was kept.
    plug_labels : numpy.ndarray or None
        Connected regions merged by the polish (int, ``-1`` outside the mask); ``None`` when
        not polished.
    n_plugs : int
        Number of merged regions with at least two cells.
    scheme : str
        TV discretisation used.
    seconds : float
        Wall time of the solve.
    """

    gap: float
    gap_abs: float
    primal: float
    iterations: int
    converged: bool
    message: str
    dual: np.ndarray = field(repr=False)
    polished: bool = False
    plug_labels: np.ndarray | None = field(default=None, repr=False)
    n_plugs: int = 0
    scheme: str = "upwind"
    seconds: float = 0.0


def _field(name, value, shape, *, positive=False, signed=False):
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(shape, float(arr))
    if arr.shape != shape:
        raise ValueError(f"{name} must be a number or an array of shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    if positive and np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0")
    if not (positive or signed) and np.any(arr < 0):
        raise ValueError(f"{name} must be >= 0")
    return np.ascontiguousarray(arr)


class _Setup:
    """Validated arrays in the kernels' layout."""

    def __init__(self, w, lam, mass, mask, wall_weight, wall_value, scheme):
        w = np.asarray(w, dtype=np.float64)
        if w.ndim != 2 or w.size == 0:
            raise ValueError(f"w must be a non-empty 2D array, got shape {w.shape}")
        if not np.all(np.isfinite(w)):
            raise ValueError("w must be finite")
        if scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
        shape = w.shape
        self.shape = shape
        self.scheme = scheme
        self.code = K.SCHEME_CODE[scheme]
        self.ncomp = K.NCOMP[self.code]
        if mask is None:
            inside = np.ones(shape, dtype=bool)
        else:
            inside = np.asarray(mask)
            if inside.shape != shape or inside.dtype != bool:
                raise ValueError(f"mask must be a boolean array of shape {shape}")
            if not inside.any():
                raise ValueError("mask has no cells")
        self.inside_bool = inside
        self.inside = np.ascontiguousarray(inside, dtype=np.uint8)
        fx = np.zeros(shape, dtype=np.uint8)
        fy = np.zeros(shape, dtype=np.uint8)
        fx[:-1] = inside[:-1] & inside[1:]
        fy[:, :-1] = inside[:, :-1] & inside[:, 1:]
        self.fx, self.fy = fx, fy
        lam_f = _field("lam", lam, shape)
        self.lam = lam_f
        self.radius = lam_f / 4.0 if scheme == "sym4" else lam_f
        self.mass = np.ones(shape) if mass is None else _field("mass", mass, shape, positive=True)
        self.w = np.ascontiguousarray(np.where(inside, w, 0.0))
        self.walls = wall_weight is not None
        if self.walls:
            ww = _field("wall_weight", wall_weight, shape)
            self.cw = np.ascontiguousarray(wall_faces(inside) * ww[None])
            self.vw = _field("wall_value", 0.0 if wall_value is None else wall_value, shape,
                             signed=True)  # fmt: skip
        else:
            self.cw, self.vw = _EMPTY3, _EMPTY2
        m_min = self.mass[inside].min()
        self.lipschitz = (NORM2[scheme] + (4.0 if self.walls else 0.0)) / m_min
        self.ndual = self.ncomp + (4 if self.walls else 0)

        # threads pay off only on large grids (docs/tv2d.md)
        self.k = K.PARALLEL if inside.sum() >= _PARALLEL_CELLS else K.SERIAL
        self.ax = np.zeros(shape)
        self.ay = np.zeros(shape)

    def gap(self, u, q):
        """(absolute local gap, P(u)) at primal u and feasible dual q."""
        self.k.face_differences(u, self.fx, self.fy, self.ax, self.ay)
        local, tv, fid = self.k.gap_terms(self.code, self.ax, self.ay, u, self.w, self.mass,
                                          self.inside, self.radius, q, self.walls, self.cw,
                                          self.vw)  # fmt: skip
        return local, tv + fid

    def sanitize_dual(self, dual0):
        q = np.array(dual0, dtype=np.float64, copy=True)
        if q.shape != (self.ndual, *self.shape):
            raise ValueError(
                f"dual0 must have shape {(self.ndual, *self.shape)} (scheme {self.scheme!r}, "
                f"walls {'on' if self.walls else 'off'}), got {q.shape}"
            )
        if not np.all(np.isfinite(q)):
            raise ValueError("dual0 must be finite")
        # zero the entries on non-interior faces, then project onto the feasible set
        prob = _reference_problem(self)
        return np.ascontiguousarray(project_all(prob, q * _entry_mask(prob)))


def _reference_problem(s: _Setup) -> Problem:
    return Problem(s.w, s.lam, s.mass, s.inside_bool, s.scheme,
                   s.cw if s.walls else None, s.vw if s.walls else None)  # fmt: skip


def _entry_mask(prob: Problem) -> np.ndarray:
    valid = _valid_entries(prob)
    if prob.cw is None:
        return valid
    return np.concatenate([valid, prob.cw > 0])


def tv2d(
    w: np.ndarray,
    lam: float | np.ndarray,
    *,
    mass: float | np.ndarray | None = None,
    mask: np.ndarray | None = None,
    wall_weight: float | np.ndarray | None = None,
    wall_value: float | np.ndarray | None = None,
    tol: float = 1e-8,
    max_iter: int = 200_000,
    dual0: np.ndarray | None = None,
    scheme: str = "upwind",
    polish: bool = True,
    check_every: int = 10,
) -> tuple[np.ndarray, TV2DInfo]:
    r"""Weighted 2D ROF / TV proximal step on a cell grid, stopped on a certified duality gap.

    .. math::

        \hat u = \operatorname*{argmin}_u\; P(u), \qquad
        P(u) = \tfrac12 \sum_c m_c (u_c - w_c)^2 + \mathrm{TV}_\lambda(u)
             + \sum_{f \in \text{walls}} c_f\, |u_{c(f)} - V_{c(f)}|

    In this package it is one implicit Euler step of the duct flow (THEORY.md §3): on a grid of
    spacing ``h``, ``m = ρh²`` (mass per unit duct length), ``w = vⁿ + Δt(g + f/ρ)``,
    ``λ = Δt γ p h`` and ``wall_weight = Δt γ_w p h`` (differences are *not* divided by h;
    the extra ``h`` of each weight is the face length).  Units: ``m`` in mass, ``λ`` and
    ``c_f`` in momentum, ``w``/``u`` in velocity.

    The default discretisation ``"upwind"`` of the weighted TV is Chambolle–Levine–Lucier's
    upwind TV,

    .. math::

        \mathrm{TV}_\lambda(u) = \sum_c \lambda_c
            \Big(\sum_{d \in \{E, W, N, S\}} \big((u_c - u_d)^+\big)^2\Big)^{1/2},

    over the inside neighbours ``d`` of cell ``c`` (a difference to a cell outside the mask,
    or beyond the array, is left out: free wall).  The friction weight is the cell value
    ``λ_c`` of the cell a group belongs to.  ``"sym4"`` (the average of the four one-sided
    isotropic TVs, weight λ_c/4 each, so each face sees the average of its two cells' λ) and
    ``"iso"`` (forward differences) are the other measured candidates.  ``docs/tv2d.md`` has
    the measurements against exact TV flows that chose ``"upwind"``; note that it is not
    symmetric under ``u → −u`` (it differs from the TV of ``−u`` by O(h)).

    Parameters
    ----------
    w : array_like, shape (n0, n1)
        Data (float64, finite).
    lam : float or array_like, shape (n0, n1)
        Friction weights ≥ 0, cell-centred.
    mass : float or array_like, shape (n0, n1), optional
        Positive cell masses (default 1).
    mask : bool array, shape (n0, n1), optional
        Cells that are unknowns (default all).  Faces to cells outside (and the array border)
        are walls: free (no term) unless ``wall_weight`` is given.
    wall_weight : float or array_like, shape (n0, n1), optional
        Capacity ``c_f`` of every wall face of an inside cell, from that cell's value
        (frictional walls ``Δt γ_w p h``).  ``None``: free walls.
    wall_value : float or array_like, shape (n0, n1), optional
        Wall velocity ``V`` seen by each inside cell (default 0).
    tol : float
        Relative duality gap to reach, ``(P(u) − D(q)) / max(|P(u)|, 1e-300)``.
    max_iter : int
        Iteration cap.  Reaching it (or stagnation of the gap) returns ``converged=False``.
    dual0 : ndarray, optional
        Warm start: a previous ``info.dual`` (projected onto the feasible set first).
    scheme : {"upwind", "sym4", "iso"}
        TV discretisation (see above); the others are offered for comparison studies.
    polish : bool
        Make plugs exactly uniform where the certificate allows (see Notes).
    check_every : int
        Iterations between gap evaluations (each costs about one iteration).

    Returns
    -------
    u : numpy.ndarray, shape (n0, n1)
        The certified approximate minimiser (float64); cells outside the mask are returned as
        ``w`` (they carry no term).
    info : TV2DInfo
        Achieved gap, iterations, convergence flag and message, final dual field.

    Notes
    -----
    *Dual problem.*  Writing the TV and wall terms as ``max_{q∈Q} <Ku − b, q>`` (``Q`` a
    product of balls of radius λ_c (λ_c/4 for sym4; the non-negative part of the 4-ball for
    upwind) and of intervals ``[−c_f, c_f]``), the dual is
    ``D(q) = min_u ½‖u−w‖²_M + <Ku − b, q>``, attained at ``u(q) = w − M⁻¹Kᵀq``.  It is
    maximised by FISTA (Beck & Teboulle 2009) with step ``1/L``,
    ``L = ‖K‖²/min m`` (``‖K‖² ≤`` 16 upwind, 32 sym4, 8 iso; +4 with walls), and O'Donoghue & Candès'
    gradient restart.  Every ``check_every`` iterations the gap of the pair ``(u(q), q)`` is
    evaluated as ``Σ_groups (r‖(Ku−b)_g‖ − <(Ku−b)_g, q_g>)``, a sum of non-negative terms
    (no cancellation).  For any other primal ``u`` the gap is that sum at ``u`` plus
    ``½‖u − u(q)‖²_M``.

    *Stopping.*  Only on the certified gap: ``converged`` means ``gap ≤ tol``.  If the best gap
    has not fallen by 10 % between iteration k/2 and k (k ≥ 2000; round-off floor or a stalled
    method), or ``max_iter`` is reached, the solve stops with ``converged=False``.

    *Plug polish.*  Since ``½‖u − u*‖²_M ≤ gap_abs``, every cell is within
    ``ε_c = √(2 gap_abs/m_c)`` of the exact minimiser.  Interior faces with
    ``|u_i − u_j| ≤ δ`` join cells into regions; each region of ≥ 2 cells is replaced by its
    mass-weighted mean (for ``u = u(q)`` this is exactly the region's momentum balance with the
    boundary fluxes of ``q``), so plugs become exactly uniform.  ``δ = 2 max ε`` is tried
    first, then smaller (factors of 10^-1.5, down to about 10^-6 δ); the polished field is kept only if its gap, re-evaluated with the
    same dual, is still ≤ tol.  A region held by frictional walls of a single velocity V
    and within δ of V is set to V exactly (a stagnant zone at rest relative to the wall).

    References
    ----------
    L. Rudin, S. Osher, E. Fatemi, Physica D 60, 259–268 (1992).
    A. Chambolle, "An algorithm for total variation minimization and applications",
    J. Math. Imaging Vision 20, 89–97 (2004) (the dual problem).
    A. Beck and M. Teboulle, "Fast gradient-based algorithms for constrained total variation
    image denoising and deblurring problems", IEEE Trans. Image Process. 18, 2419–2434 (2009).
    B. O'Donoghue and E. Candès, "Adaptive restart for accelerated gradient schemes",
    Found. Comput. Math. 15, 715–732 (2015).
    A. Chambolle, S. Levine, B. Lucier, "An upwind finite-difference method for total
    variation-based image smoothing", SIAM J. Imaging Sci. 4, 277–299 (2011).
    L. Condat, "Discrete total variation: new definition and minimization", SIAM J. Imaging
    Sci. 10, 1258–1290 (2017).
    F. Alter, V. Caselles, A. Chambolle, "A characterization of convex calibrable sets in R^N",
    Math. Ann. 332, 329–366 (2005) (the exact solutions used in the tests).

    Examples
    --------
    >>> import numpy as np
    >>> from davinci_fluids.prox.tv2d import tv2d
    >>> w = np.zeros((8, 8)); w[2:6, 2:6] = 1.0
    >>> u, info = tv2d(w, 0.5, tol=1e-10)
    >>> bool(info.converged), bool(abs(u.sum() - w.sum()) < 1e-9)  # free walls keep momentum
    (True, True)
    """
    start = time.perf_counter()
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be finite and > 0, got {tol!r}")
    if int(max_iter) < 1 or int(check_every) < 1:
        raise ValueError("max_iter and check_every must be >= 1")
    s = _Setup(w, lam, mass, mask, wall_weight, wall_value, scheme)
    q = np.zeros((s.ndual, *s.shape)) if dual0 is None else s.sanitize_dual(dual0)
    z = np.empty(s.shape)
    s.k.adjoint(s.code, q, s.inside, s.fx, s.fy, s.walls, z)
    q_old, z_old = q.copy(), z.copy()
    u = np.empty(s.shape)
    tau = 1.0 / s.lipschitz
    t = 1.0
    it = 0
    history: list[tuple[int, float]] = []
    best = np.inf
    message = ""
    converged = False
    while True:
        s.k.primal_from_dual(s.w, s.mass, s.inside, z, z, 0.0, u)
        local, primal = s.gap(u, q)
        rel = local / max(abs(primal), _TINY)
        best = min(best, rel)
        history.append((it, best))
        if rel <= tol:
            converged = True
            message = f"converged: relative gap {rel:.3e} <= tol {tol:.1e} in {it} iterations"
            break
        if it >= max_iter:
            message = (
                f"not converged: max_iter={max_iter} reached with relative gap {rel:.3e} "
                f"> tol {tol:.1e}"
            )
            break
        if it >= 2000:
            half = next(b for k, b in history if k >= it // 2)
            if best > 0.9 * half:
                message = (
                    f"not converged: the duality gap stagnates at {best:.3e} (no 10% decrease "
                    f"between iterations {it // 2} and {it}) above tol {tol:.1e}; the tolerance "
                    "is probably below what float64 round-off allows for this problem"
                )
                break
        n = min(check_every, max_iter - it)
        t, q, q_old, z, z_old = s.k.fista(s.code, s.w, s.mass, s.inside, s.fx, s.fy, s.radius,
                                          s.walls, s.cw, s.vw, q, q_old, z, z_old, u, s.ax, s.ay,
                                          tau, t, n)  # fmt: skip
        it += n

    info = TV2DInfo(
        gap=rel, gap_abs=local, primal=primal, iterations=it, converged=converged,
        message=message, dual=q, scheme=scheme,
    )  # fmt: skip
    if converged and polish:
        _polish(s, u, q, tol, info)
    out = np.where(s.inside_bool, u, np.asarray(w, dtype=np.float64))
    info.seconds = time.perf_counter() - start
    return out, info


def _components(s: _Setup, u: np.ndarray, delta: float) -> tuple[int, np.ndarray]:
    n0, n1 = s.shape
    idx = np.arange(n0 * n1).reshape(s.shape)
    jx = s.fx[:-1].astype(bool) & (np.abs(u[1:] - u[:-1]) <= delta)
    jy = s.fy[:, :-1].astype(bool) & (np.abs(u[:, 1:] - u[:, :-1]) <= delta)
    rows = np.concatenate([idx[:-1][jx], idx[:, :-1][jy]])
    cols = np.concatenate([idx[1:][jx], idx[:, 1:][jy]])
    graph = coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n0 * n1, n0 * n1))
    return connected_components(graph, directed=False)


def _polish(s: _Setup, u: np.ndarray, q: np.ndarray, tol: float, info: TV2DInfo) -> None:
    """Replace near-uniform connected regions by their mass-weighted mean if the gap allows."""
    inside = s.inside_bool
    eps = np.sqrt(2.0 * max(info.gap_abs, 0.0) / s.mass[inside].min())
    for delta in 2.0 * eps * 10.0 ** -np.arange(0, 8, 1.5):
        if delta == 0.0:
            break
        _, labels = _components(s, u, delta)
        labels = labels.reshape(s.shape)
        lab = labels[inside]
        counts = np.bincount(lab)
        mw = np.bincount(lab, weights=s.mass[inside] * u[inside])
        mm = np.bincount(lab, weights=s.mass[inside])
        mm[mm == 0] = 1.0  # labels of outside cells
        multi = counts[lab] >= 2
        if not multi.any():
            return
        value = mw / mm
        if s.walls:
            # a region held by frictional walls that all move at one velocity V, and within δ
            # of it, is a stagnant zone: it sits at V exactly (kept only if the gap allows)
            on_wall = (s.cw.max(axis=0) > 0)[inside]
            v_in = s.vw[inside]
            big = np.full(counts.size, np.inf)
            v_lo = big.copy()
            v_hi = -big
            np.minimum.at(v_lo, lab[on_wall], v_in[on_wall])
            np.maximum.at(v_hi, lab[on_wall], v_in[on_wall])
            snap = (v_lo == v_hi) & (np.abs(value - v_lo) <= delta)
            value = np.where(snap, v_lo, value)
        cand = u.copy()
        vals = cand[inside]
        vals[multi] = value[lab[multi]]
        cand[inside] = vals
        local, primal = s.gap(cand, q)
        d = cand - u
        gap_abs = local + 0.5 * float(np.sum(s.mass[inside] * d[inside] ** 2))
        rel = gap_abs / max(abs(primal), _TINY)
        if rel <= tol:
            u[...] = cand
            # region ids 0..k-1 (singleton cells are regions of their own), -1 outside
            full = np.full(s.shape, -1, dtype=np.int64)
            _, dense = np.unique(lab, return_inverse=True)
            full[inside] = dense
            info.plug_labels = full
            info.n_plugs = int(np.count_nonzero(counts >= 2))
            info.polished = True
            info.gap, info.gap_abs, info.primal = rel, gap_abs, primal
            info.message += f"; plugs polished (δ = {delta:.2e}, relative gap {rel:.3e})"
            return
    info.message += "; polish rejected by the gap certificate (kept the unpolished field)"
