"""Weighted 2D total-variation proximal operator (weighted ROF) with a certified duality gap."""

from __future__ import annotations

import math
import time
from bisect import bisect_left
from dataclasses import dataclass, field

import numba
import numpy as np

from davinci_fluids.prox import _tv2d_kernel as K
from davinci_fluids.prox._tv2d_reference import (
    NORM2,
    Problem,
    _valid_entries,
    interior_faces,
    project_all,
    tv_value,
    wall_faces,
)

SCHEMES = ("upwind", "sym4", "iso")
_TINY = 1e-300
#: stagnation rules: a flat best gap over [k/2, k] stops the solve from k = 2000 on when the
#: gap is near the round-off floor (≤ 1e-11 relative), and from k = 50 000 on otherwise
_STALL_ROUNDOFF = 2000
_STALL_SLOW = 50_000
_ROUNDOFF_GAP = 1e-11
# automatic choice of the threaded build (docs/tv2d.md, "Threads": on the shared 2-core machine
# the threaded build lost at every size measured, up to 512²)
_PARALLEL_CELLS = 4_000_000
# in-loop plug polish: tried once the gap of u(q) is within this factor of tol, and then after
# every further fraction _POLISH_EVERY of the iterations run so far
_POLISH_REACH = 1e3
_POLISH_EVERY = 0.2
_LADDER = 14
# Newton refinement (iso): tried once the gap of u(q) is within _NEWTON_REACH of tol and below
# _NEWTON_START (for looser tolerances the first-order iteration with polish is the cheaper
# one, docs/tv2d.md), and again after every further _NEWTON_EVERY of the iterations (at least
# _NEWTON_MIN_GAP iterations later)
_NEWTON_REACH = 1e2
_NEWTON_START = 1e-6
_NEWTON_EVERY = 0.25
_NEWTON_MIN_GAP = 200
_NEWTON_LADDER = 20
_EMPTY3 = np.zeros((4, 1, 1))
_EMPTY2 = np.zeros((1, 1))
# Scale (docs/tv2d.md, "Scale").  A problem whose velocity scale (max |w|, and |V| on cells
# with a frictional wall) and mass scale (max m) both lie in [2^-_SAFE_EXP, 2^_SAFE_EXP] is
# solved as given, bitwise as before.  There the energy scale s²M lies within 2^±600, so the
# absolute 1e-300 (≈ 2^-997) guards sit at most 2^-397 of it, and squares of velocity
# differences down to 2^-300·s are normal numbers.  Any other problem is first divided by
# exact powers of two (u, w, V by s; m by M; λ, c_w and the dual by s·M), solved, and
# multiplied back, so that the certificate is the same at every scale.
_SAFE_EXP = 200
# the underflow check of a certificate (_underflow_bound): a nonzero factor below _SMALL can
# make a product of up to three factors subnormal; a radius below _SMALL_RADIUS can leave the
# projected dual infeasible by more than its relative rounding (its norm's squares underflow)
_SMALL = 2.0**-340
_SMALL_RADIUS = 2.0**-480
# the most of the tolerance that underflow may hide in a certified gap
_UNDERFLOW_SHARE = 0.125


@dataclass
class TV2DInfo:
    """What :func:`tv2d` certifies about its answer.

    Attributes
    ----------
    gap : float
        Achieved relative duality gap ``(P(u) − D(q)) / max(|P(u)|, tiny)`` of the returned pair
        (scale-free: see ``tv2d``, Notes, *Scale*).
    gap_abs : float
        The absolute gap ``P(u) − D(q)``; it bounds ``P(u) − min P`` and
        ``½‖u − u*‖²_M`` (the primal is 1-strongly convex in the mass norm).  An energy, in the
        problem's units: where ``(max |w|)²·max m`` lies beyond float64 it reads ``inf`` (or
        underflows towards 0), while ``gap`` stays exact.
    primal : float
        ``P(u)`` (in the problem's units, like ``gap_abs``).
    iterations : int
        Dual iterations run.
    converged : bool
        ``gap ≤ tol``, with float64 underflow unable to hide more than ``tol/8`` of it.  False:
        ``message`` says why (the caller should raise), including problems that cannot be
        certified in float64 at all ("cannot certify").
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
    levels : int
        Coarse levels of the multilevel cold start (0: none).
    coarse_work : int
        Iterations spent on the coarse levels, in fine-grid equivalents (each weighted by its
        level's cell count over the fine one); not included in ``iterations``.
    newton_steps : int
        Newton steps of the local refinement (iso only; 0: not used), over all attempts.
    newton_cells : int
        Size of the last refinement block (its unknown cells).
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
    levels: int = 0
    coarse_work: int = 0
    newton_steps: int = 0
    newton_cells: int = 0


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

    def __init__(self, w, lam, mass, mask, wall_weight, wall_value, scheme,
                 periodic=(False, False), threads=None):  # fmt: skip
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
        if len(periodic) != 2:
            raise ValueError(f"periodic must be a pair of booleans, got {periodic!r}")
        self.periodic = (bool(periodic[0]), bool(periodic[1]))
        fx, fy = interior_faces(inside, self.periodic)
        self.fx = np.ascontiguousarray(fx, dtype=np.uint8)
        self.fy = np.ascontiguousarray(fy, dtype=np.uint8)
        lam_f = _field("lam", lam, shape)
        self.lam = lam_f
        # radius 0 outside the mask: the fused kernels then need no mask tests
        self.radius = np.ascontiguousarray(
            np.where(inside, lam_f / 4.0 if scheme == "sym4" else lam_f, 0.0)
        )
        self.mass = np.ones(shape) if mass is None else _field("mass", mass, shape, positive=True)
        self.w = np.ascontiguousarray(np.where(inside, w, 0.0))
        self.walls = wall_weight is not None
        if self.walls:
            ww = _field("wall_weight", wall_weight, shape)
            self.ww = ww
            self.cw = np.ascontiguousarray(wall_faces(inside, self.periodic) * ww[None])
            self.vw = _field("wall_value", 0.0 if wall_value is None else wall_value, shape,
                             signed=True)  # fmt: skip
        else:
            self.cw, self.vw = _EMPTY3, _EMPTY2
            self.ww = None
        m_min = self.mass[inside].min()
        self.lipschitz = (NORM2[scheme] + (4.0 if self.walls else 0.0)) / m_min
        self.ndual = self.ncomp + (4 if self.walls else 0)

        # threads pay off only on large grids (docs/tv2d.md)
        if threads is None:
            threads = inside.sum() >= _PARALLEL_CELLS
        self.threads = bool(threads)
        self.k = K.PARALLEL if self.threads else K.SERIAL
        # row chunks of the fused iso pass: one for the serial build, several (each thread
        # takes whole chunks) for the threaded one
        n_chunks = 1
        if self.threads:
            n_chunks = min(shape[0], 4 * numba.get_num_threads())
        self.chunks = np.unique(np.linspace(0, shape[0], n_chunks + 1).astype(np.int64))
        # per row, the column range [lo, hi) holding its inside cells (the fused kernels
        # visit only these; a round duct fills π/4 of its bounding square)
        any_in = inside.any(axis=1)
        lo = np.where(any_in, np.argmax(inside, axis=1), 0)
        hi = np.where(any_in, shape[1] - np.argmax(inside[:, ::-1], axis=1), 0)
        self.span = np.ascontiguousarray(np.stack([lo, hi], axis=1), dtype=np.int64)
        self.ax = np.zeros(shape)
        self.ay = np.zeros(shape)

    def gap(self, u, q):
        """(absolute local gap, P(u)) at primal u (0 outside the mask) and feasible dual q."""
        if self.code == K.UPWIND:
            local, tv, fid = self.k.upwind_gap(u, self.w, self.mass, self.radius, self.fx,
                                               self.fy, q, self.walls, self.cw, self.vw,
                                               self.span)  # fmt: skip
            return local, tv + fid
        if self.code == K.ISO:
            local, tv, fid = self.k.iso_gap(u, self.w, self.mass, self.radius, self.fx, self.fy,
                                            q, self.walls, self.cw, self.vw,
                                            self.span)  # fmt: skip
            return local, tv + fid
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
                   s.cw if s.walls else None, s.vw if s.walls else None,
                   periodic=s.periodic)  # fmt: skip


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
    periodic: tuple[bool, bool] = (False, False),
    multilevel: bool = True,
    coarse_tol: float = 1e-4,
    threads: bool | None = None,
    newton: bool | None = None,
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
        Relative duality gap to reach, ``(P(u) − D(q)) / max(|P(u)|, 1e-300)`` (the 1e-300 in
        units where the data are of order one; see Notes, *Scale*).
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
    periodic : (bool, bool)
        Periodic along axis 0 / axis 1: the faces across that array edge are interior faces
        (joining the last row/column to the first), not walls.  With a mask, a face across
        the edge is interior when both of its cells are inside.
    multilevel : bool
        Cold starts (no ``dual0``) begin from a coarse-to-fine dual: the problem restricted to
        2×2 blocks (masses summed, λ and wall weights doubled as face lengths), solved to
        ``coarse_tol`` recursively down to about 16² cells, its normalised dual ``q/λ``
        prolonged and projected.  ``info.levels`` says how many levels were used.
    coarse_tol : float
        Relative gap of the coarse solves (never below ``tol``).
    threads : bool, optional
        Use the multi-threaded kernel build.  Default: only from 4·10⁶ inside cells (on the
        shared 2-core machine the threaded build lost at every size measured).
    newton : bool, optional
        Local primal–dual Newton refinement of the plugs and their edges
        (:mod:`davinci_fluids.prox._tv2d_newton`), tried for tolerances below 1e-6 once the
        iteration is within 100·tol; the result is certified by the same gap.  Default: on for
        ``scheme="iso"``, the only scheme it supports.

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
    has not fallen by 10 % between iteration k/2 and k (k ≥ 2000 once the gap is below 1e-11,
    the round-off floor; k ≥ 50 000 otherwise, a stalled
    method), or ``max_iter`` is reached, the solve stops with ``converged=False``.

    *Plug polish.*  Since ``½‖u − u*‖²_M ≤ gap_abs``, every cell is within
    ``ε_c = √(2 gap_abs/m_c)`` of the exact minimiser.  Interior faces with
    ``|u_i − u_j| ≤ δ`` join cells into regions; each region of ≥ 2 cells is replaced by its
    mass-weighted mean (for ``u = u(q)`` this is exactly the region's momentum balance with the
    boundary fluxes of ``q``), so plugs become exactly uniform.  δ runs from ``2 max ε`` down
    by factors of √10 (14 values); the candidate with the lowest gap, re-evaluated with the
    same dual, is kept if that gap is ≤ tol.  A region held by frictional walls of a single
    velocity V and within δ of V is set to V exactly (a stagnant zone at rest relative to the
    wall).  With ``polish`` the candidates are also tried *during* the iteration (at
    geometrically spaced checks): the dual converges much faster than its primal ``u(q)``,
    and a polished primal often certifies ``tol`` several times earlier.  The reported gap is
    always that of the returned pair ``(u, info.dual)``.

    *Scale.*  The problem is invariant under ``u, w, V → ·/s``, ``λ, c_f → ·/s`` (the TV and
    wall terms are positively homogeneous) and under ``m, λ, c_f → ·/M`` (the objective
    divided by M); the dual scales as λ, energies as ``s²M``, and the relative gap not at all.
    When the velocity scale ``s = max(|w|, |V| at frictional walls)`` or the mass scale
    ``M = max m`` lies outside ``[2^-200, 2^200]``, the problem is solved divided by the powers
    of two nearest them (exact barring overflow and underflow) and the answer multiplied back
    (``info.message`` says so); inside that range it is solved as given.  Either way the
    absolute guards (the 1e-300 of the relative gap) act at most at 2^-397 of the data's energy
    scale.  A certificate that float64 underflow could have faked — data whose dynamic range
    float64 cannot resolve in one solve — is withdrawn (``converged=False``), and friction
    beyond the float64 range relative to mass × velocity is refused before solving
    (docs/tv2d.md, "Scale").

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
    if newton is None:
        newton = scheme == "iso"
    elif newton and scheme != "iso":
        raise ValueError(f"newton refinement is implemented for scheme='iso' only, not {scheme!r}")
    s = _Setup(w, lam, mass, mask, wall_weight, wall_value, scheme, periodic, threads)
    opts = dict(tol=tol, max_iter=int(max_iter), check_every=int(check_every), polish=polish,
                newton=bool(newton), multilevel=multilevel, coarse_tol=coarse_tol)  # fmt: skip
    e_s, e_m = _scale_exponents(*_scales(s))
    if dual0 is not None:
        s.sanitize_dual(dual0)  # refuse a warm start of the wrong shape whatever the data
    if _data_is_optimal(s):
        # P ≥ 0 everywhere and P(w) = 0: w is the minimiser, and q = 0 certifies it exactly.
        # (A uniform plug that nothing acts on: from any other dual, as from a warm start, both
        # P and D tend to 0 and their relative gap stays near 0/0, which no iteration certifies.)
        info = TV2DInfo(gap=0.0, gap_abs=0.0, primal=0.0, iterations=0, converged=True,
                        message="the data is its own minimiser (its TV and wall terms are 0)",
                        dual=np.zeros((s.ndual, *s.shape)), scheme=s.scheme)  # fmt: skip
        info.seconds = time.perf_counter() - start
        return np.asarray(w, dtype=np.float64).copy(), info
    if e_s == 0 and e_m == 0:
        # the safe range: the problem is solved as given (bitwise as before the rescaling)
        q0 = None if dual0 is None else s.sanitize_dual(dual0)
        u, info = _solve(s, q0, **opts)
    else:
        u, info = _solve_scaled(s, e_s, e_m, dual0, **opts)
    out = np.where(s.inside_bool, u, np.asarray(w, dtype=np.float64))
    info.seconds = time.perf_counter() - start
    return out, info


def _data_is_optimal(s: _Setup) -> bool:
    """Whether the TV and wall terms of the data itself are exactly 0 (then P(w) = 0).

    Only uniform data can have a zero TV on a connected section, so the exact evaluation runs
    only then (one min and max otherwise: no cost on the problems that need solving)."""
    values = s.w[s.inside_bool]
    if values.size == 0 or values.min() != values.max():
        return False
    return tv_value(_reference_problem(s), s.w) == 0.0


def _solve(s: _Setup, q0: np.ndarray | None, *, tol: float, max_iter: int, check_every: int,
           polish: bool, newton: bool, multilevel: bool,
           coarse_tol: float) -> tuple[np.ndarray, TV2DInfo]:  # fmt: skip
    """The certified solve of the set-up problem from the feasible dual ``q0`` (``None``: a
    cold start); returns ``(u, info)`` in the units of ``s``."""
    levels = coarse_work = 0
    if q0 is not None:
        q = q0
    elif multilevel:
        q, levels, coarse_work = _multilevel_start(s, max(tol, coarse_tol), check_every)
    else:
        q = np.zeros((s.ndual, *s.shape))
    run = _iterate(s, q, tol, max_iter, check_every, polish, newton=newton)
    info = TV2DInfo(
        gap=run.rel, gap_abs=run.local, primal=run.primal, iterations=run.it,
        converged=run.converged, message=run.message, dual=run.q, scheme=s.scheme,
        levels=levels, coarse_work=coarse_work, newton_steps=run.newton_steps,
        newton_cells=run.newton_cells,
    )  # fmt: skip
    u = run.u
    if run.polished is not None:
        _apply_polish(info, u, run.polished)
        info.gap = run.polished.rel  # the certified gap of the returned pair
    elif run.converged and polish:
        _polish(s, u, run.q, tol, info)
    if info.converged:
        _check_underflow(s, u, info, tol)
    return u, info


# --------------------------------------------------------------------------- scale
def _scales(s: _Setup) -> tuple[float, float]:
    """(velocity scale, mass scale) of a set-up problem: ``max |w|`` over the inside cells and
    ``max |V|`` over those with a frictional wall face (the minimiser lies between the
    extremes of these, so ``max |u*|`` is at most the velocity scale), and ``max m``."""
    inside = s.inside_bool
    v = float(np.abs(s.w[inside]).max())
    if s.walls:
        walled = inside & np.any(s.cw > 0, axis=0)
        if walled.any():
            v = max(v, float(np.abs(s.vw[walled]).max()))
    return v, float(s.mass[inside].max())


def _scale_exponents(velocity: float, mass: float) -> tuple[int, int]:
    """Exponents ``(e_s, e_m)`` of the powers of two that normalise a problem.

    ``(0, 0)`` when the velocity scale (0 or in ``[2^-200, 2^200]``) and the mass scale (in
    that range) are safe: the problem is solved as given.  Otherwise ``velocity / 2^e_s`` and
    ``mass / 2^e_m`` lie in ``[1/2, 1)`` (``e_s = 0`` for a zero velocity scale).
    """
    lo, hi = math.ldexp(1.0, -_SAFE_EXP), math.ldexp(1.0, _SAFE_EXP)
    if (velocity == 0.0 or lo <= velocity <= hi) and lo <= mass <= hi:
        return 0, 0
    e_s = math.frexp(velocity)[1] if velocity > 0.0 else 0
    return e_s, math.frexp(mass)[1]


def _solve_scaled(s: _Setup, e_s: int, e_m: int, dual0: np.ndarray | None,
                  **opts) -> tuple[np.ndarray, TV2DInfo]:  # fmt: skip
    """Solve ``s`` divided by exact powers of two, and return the answer in its units.

    The problem is invariant under ``u, w, V → ·/s`` with ``λ, c_w → ·/s`` (the TV and wall
    terms are positively homogeneous, P → P/s²) and under ``m, λ, c_w → ·/M`` (P → P/M).  So
    with ``s = 2^e_s`` and ``M = 2^e_m``: ``u = s·u'``, the dual ``q = s·M·q'`` (it has the
    units of λ), ``gap_abs`` and ``primal`` ``= s²·M·(·)'``, and the relative gap, the
    iterations and the plugs are those of the scaled problem.  Multiplying by powers of two is
    exact barring overflow and underflow, which the checks here and :func:`_check_underflow`
    turn into ``converged=False``.
    """
    inside = s.inside_bool
    e_q = -(e_s + e_m)  # λ, c_w and the dual
    with np.errstate(over="ignore", under="ignore"):
        # cells outside the mask carry no term: placeholders there (mass 1, no friction) keep
        # their values from overflowing or underflowing the checks
        w = np.ldexp(s.w, -e_s)
        lam = np.where(inside, np.ldexp(s.lam, e_q), 0.0)
        mass = np.where(inside, np.ldexp(s.mass, -e_m), 1.0)
        ww = vw = None
        if s.walls:
            ww = np.where(inside, np.ldexp(s.ww, e_q), 0.0)
            vw = np.ldexp(s.vw, -e_s)
    units = f"velocities × 2^{-e_s}, masses × 2^{-e_m}, friction × 2^{e_q}"
    why = None
    if not (np.all(np.isfinite(lam)) and (ww is None or np.all(np.isfinite(ww)))):
        why = ("the friction weights overflow float64 relative to mass × velocity (λ/(m|w|) "
               "exceeds 2^1024)")  # fmt: skip
    elif mass[inside].min() < np.finfo(np.float64).tiny:
        why = "the mass ratio max m / min m exceeds the float64 range (2^1022)"
    if why is not None:
        return s.w.copy(), _refused(s, f"not converged: cannot certify in float64: {why} "
                                       f"(normalised: {units})")  # fmt: skip
    t = _Setup(w, lam, mass, inside, ww, vw, s.scheme, s.periodic, s.threads)
    q0 = None
    if dual0 is not None:
        q0 = np.asarray(dual0, dtype=np.float64)
        if np.all(np.isfinite(q0)):  # else sanitize_dual refuses it as before
            # every feasible entry is within the largest weight: clipping to it first keeps
            # the scaled entries finite and changes no feasible dual
            bound = float(np.max(s.lam[inside], initial=0.0))
            if s.walls:
                bound = max(bound, float(s.cw.max()))
            with np.errstate(under="ignore"):
                q0 = np.ldexp(np.clip(q0, -bound, bound), e_q)
        q0 = t.sanitize_dual(q0)
    u, info = _solve(t, q0, **opts)
    e_p = 2 * e_s + e_m  # energies
    with np.errstate(over="ignore", under="ignore"):
        u = np.ldexp(u, e_s)
        info.dual = np.ldexp(info.dual, -e_q)
        # in the problem's units energies may lie outside float64 (read inf, or 0); the
        # relative gap is the scale-free certificate
        info.gap_abs = float(np.ldexp(info.gap_abs, e_p))
        info.primal = float(np.ldexp(info.primal, e_p))
    info.message += f"; solved normalised ({units})"
    return u, info


def _refused(s: _Setup, message: str) -> TV2DInfo:
    """The info of a problem that cannot be certified: nothing was solved."""
    return TV2DInfo(gap=np.inf, gap_abs=np.inf, primal=np.nan, iterations=0, converged=False,
                    message=message, dual=np.zeros((s.ndual, *s.shape)),
                    scheme=s.scheme)  # fmt: skip


def _underflow_bound(s: _Setup, u: np.ndarray, q: np.ndarray,
                     allowed: float) -> tuple[float, int, int]:  # fmt: skip
    """How much of the gap of ``(u, q)`` float64 underflow can hide, in the units of ``s``.

    Rounding of normal numbers is relative (and is what limits the tolerance); underflow is
    absolute, and it matters where terms are tiny next to the data, at any scale.  Per TV
    group: a norm whose squares are subnormal is off by at most √(4·2^-1075) < 2^-536, times
    the radius; a radius below 2^-480 leaves the projected dual infeasible by up to 2^-536,
    which weak duality pays with ``‖(Ku* − b)_g‖ ≤ 8 max |u*|``.  Per cell: a product (of up
    to three factors, the mass one of them) that underflows loses at most
    ``(m + 1)·2^-1021``, and 16 such products cover every scheme, walls included.  The bound
    uses 2^-530 for 2^-536 (the constants need not be sharp).

    The quick bound counts every cell.  Only when it exceeds ``allowed`` are the cells that
    can underflow counted: those where a nonzero velocity factor (a difference across an
    interior face, ``u − w``, ``u − V``) is below 2^-340 — above it every product of up to
    three factors is a normal number — or a weight (the mass, the radius, a wall weight) or a
    dual entry is, next to a nonzero velocity factor; and those whose radius is in
    (0, 2^-480) with a nonzero dual.  Returns ``(bound, small cells, small-radius cells)`` (the
    counts are -1 when the quick bound was enough).
    """
    inside = s.inside_bool
    groups = 4 if s.scheme == "sym4" else 1  # sym4 has four groups of radius λ/4 per cell
    r_max = float(s.radius.max())
    v_max = max(float(np.abs(u[inside]).max()), float(np.abs(s.w[inside]).max()))
    if s.walls:
        v_max = max(v_max, float(np.abs(s.vw[inside]).max()))
    per_norm = groups * math.ldexp(r_max, -530)
    per_radius = groups * math.ldexp(v_max, -530)
    per_cell = math.ldexp(16.0 * (float(s.mass[inside].max()) + 1.0), -1021)
    n = int(inside.sum())
    bound = n * (per_norm + per_radius + per_cell)
    if bound <= allowed:
        return bound, -1, -1

    def small(a):
        return (a != 0) & (np.abs(a) < _SMALL)

    # velocity factors: a small one underflows its own products (squares included)
    e = u - s.w
    bad = small(e)
    moving = e != 0  # a weight (m, λ, c_w) or dual entry multiplies only nonzero ones here
    for axis, faces in ((0, s.fx), (1, s.fy)):
        # the face from each cell to its successor along the axis (wrapped; faces that are
        # not interior are 0 in the face mask); both of its cells use the difference
        d = np.roll(u, -1, axis=axis) - u
        d_small = (faces > 0) & small(d)
        d_moving = (faces > 0) & (d != 0)
        bad |= d_small | np.roll(d_small, 1, axis=axis)
        moving |= d_moving | np.roll(d_moving, 1, axis=axis)
    weights = small(s.mass) | small(s.radius) | np.any(small(q), axis=0)
    if s.walls:
        slip = np.any(s.cw > 0, axis=0) & (u != s.vw)
        bad |= np.any(s.cw > 0, axis=0) & small(u - s.vw)
        moving |= slip
        weights |= np.any(small(s.cw), axis=0)
    bad |= weights & moving
    n_small = int(np.sum(bad & inside))
    # a group whose dual is 0 is feasible whatever its radius
    tiny_radius = (s.radius > 0) & (s.radius < _SMALL_RADIUS) & np.any(q[: s.ncomp] != 0, axis=0)
    n_radius = int(np.sum(tiny_radius & inside))
    return n_small * (per_norm + per_cell) + n_radius * per_radius, n_small, n_radius


def _check_underflow(s: _Setup, u: np.ndarray, info: TV2DInfo, tol: float) -> None:
    """Withdraw a certificate that float64 underflow could have faked (see
    :func:`_underflow_bound`): the part of the gap that underflow can hide must stay below an
    eighth of ``tol`` times the gap's denominator ``max(|P|, 1e-300)``."""
    denominator = max(abs(info.primal), _TINY)
    bound, n_small, n_radius = _underflow_bound(s, u, info.dual,
                                                _UNDERFLOW_SHARE * tol * denominator)  # fmt: skip
    if bound <= _UNDERFLOW_SHARE * tol * denominator:
        return
    info.converged = False
    info.message = (
        f"not converged: cannot certify in float64 ({info.message}): underflow can hide up to "
        f"{bound / denominator:.1e} of relative gap (more than {_UNDERFLOW_SHARE} × tol "
        f"{tol:.1e}), from {n_small} cells with a velocity difference, weight or dual entry "
        f"below 2^-340 and {n_radius} with friction below 2^-480, in the solve's units (the "
        f"data's scale within 2^±200 of 1): the data's dynamic range exceeds what float64 "
        f"resolves in one solve"
    )


@dataclass
class _Run:
    u: np.ndarray
    q: np.ndarray
    it: int
    rel: float
    local: float
    primal: float
    converged: bool
    message: str
    polished: _Polished | None = None
    newton_steps: int = 0
    newton_cells: int = 0


def _iterate(s: _Setup, q: np.ndarray, tol: float, max_iter: int, check_every: int,
             polish: bool = False, trace: list | None = None,
             newton: bool = False) -> _Run:  # fmt: skip
    """FISTA with restart on the dual from the feasible ``q``, stopped on the certified gap.

    With ``polish``, plug polishes of ``u(q)`` are tried along the way (at iterations growing
    geometrically, once the gap of ``u(q)`` is within ``_POLISH_REACH`` of ``tol``): the
    primal ``u(q)`` of a dual iterate is much less accurate than the dual itself, and a
    polished primal often certifies ``tol`` long before ``u(q)`` does.  ``trace``, if given,
    receives ``(iteration, relative gap)`` at every check.
    """
    tau = 1.0 / s.lipschitz
    t = 1.0
    it = 0
    hist_it: list[int] = []  # check iterations and the best gap up to each
    hist_best: list[float] = []
    best = np.inf
    message = ""
    converged = False
    upwind = s.code == K.UPWIND
    iso = s.code == K.ISO
    next_polish = 0
    next_newton = 0
    newton = newton and iso
    newton_steps = newton_cells = 0
    if upwind:
        # state: q, q_old, u = u(q) and the extrapolated primal uy (fused kernels)
        u = np.zeros(s.shape)
        uy = np.zeros(s.shape)  # cells outside the row spans are never written
        s.k.upwind_update(q, s.w, s.mass, u, uy, 0.0, s.walls, s.span)
        q_old = q.copy()
        beta = 0.0
    elif iso:
        # state: q, q_old, u = u(q) and u_old = u(q_old) (fused single-pass kernel)
        u = np.zeros(s.shape)  # cells outside the row spans are never written
        s.k.iso_primal(q, s.w, s.mass, s.walls, s.span, u)
        q_old, u_old = q.copy(), u.copy()
        beta = 0.0
    else:
        z = np.empty(s.shape)
        s.k.adjoint(s.code, q, s.inside, s.fx, s.fy, s.walls, z)
        q_old, z_old = q.copy(), z.copy()
        u = np.empty(s.shape)
    while True:
        if not (upwind or iso):
            s.k.primal_from_dual(s.w, s.mass, s.inside, z, z, 0.0, u)
        local, primal = s.gap(u, q)
        rel = local / max(abs(primal), _TINY)
        best = min(best, rel)
        hist_it.append(it)
        hist_best.append(best)
        if trace is not None:
            trace.append((it, rel))
        if not math.isfinite(rel):
            # an overflow (the weights or the dual beyond float64): no iteration recovers
            message = (
                f"not converged: cannot certify in float64: the duality gap is {rel} after "
                f"{it} iterations (an overflow of the terms)"
            )
            break
        if rel <= tol:
            converged = True
            message = f"converged: relative gap {rel:.3e} <= tol {tol:.1e} in {it} iterations"
            break
        if polish and it >= next_polish and rel <= _POLISH_REACH * tol:
            p = _polish_candidates(s, u, q, local, tol)
            next_polish = it + max(int(_POLISH_EVERY * it), 10 * check_every)
            if p is not None and p.rel <= tol:
                converged = True
                message = (
                    f"converged: relative gap {rel:.3e} of u(q) after {it} iterations, "
                    f"certified to {p.rel:.3e} <= tol {tol:.1e} by the plug polish"
                )
                return _Run(u, q, it, rel, local, primal, converged, message, p, newton_steps,
                            newton_cells)  # fmt: skip
        if newton and it >= next_newton and rel <= min(_NEWTON_REACH * tol, _NEWTON_START):
            next_newton = it + max(int(_NEWTON_EVERY * it), _NEWTON_MIN_GAP)
            r = _newton_refine(s, u, q, tol, polish)
            if r is None:
                newton = False  # no block, or one too large to pay off: it will not change
            else:
                newton_steps += r.steps
                newton_cells = r.cells
                if r.polished.rel <= tol:
                    message = (
                        f"converged: relative gap {rel:.3e} of u(q) after {it} iterations, "
                        f"certified to {r.polished.rel:.3e} <= tol {tol:.1e} by the Newton "
                        f"refinement ({r.cells} cells, {r.steps} steps)"
                    )
                    return _Run(u, r.q, it, rel, local, primal, True, message, r.polished,
                                newton_steps, newton_cells)  # fmt: skip
                if r.dual <= primal - local:
                    newton = False  # no better dual either: leave it to the iteration
                else:
                    # a better dual: the iteration goes on from it, momentum restarted (the
                    # next attempt then usually certifies, docs/tv2d.md)
                    q = r.q
                    s.k.iso_primal(q, s.w, s.mass, s.walls, s.span, u)
                    q_old, u_old = q.copy(), u.copy()
                    t, beta = 1.0, 0.0
                    continue
        if it >= max_iter:
            message = (
                f"not converged: max_iter={max_iter} reached with relative gap {rel:.3e} "
                f"> tol {tol:.1e}"
            )
            break
        if it >= _STALL_ROUNDOFF:
            half = hist_best[bisect_left(hist_it, it // 2)]
            # a flat stretch of the best gap means a round-off floor when the gap is already
            # near it, but restarted FISTA also has long plateaus well above it (seen on warm
            # duct steps at 1e-8): there, only a long stall counts
            floor = best <= _ROUNDOFF_GAP
            if best > 0.9 * half and (floor or it >= _STALL_SLOW):
                message = (
                    f"not converged: the duality gap stagnates at {best:.3e} (no 10% decrease "
                    f"between iterations {it // 2} and {it}) above tol {tol:.1e}; "
                    + ("the tolerance is probably below what float64 round-off allows for "
                       "this problem" if floor else "raise tol or max_iter")
                )  # fmt: skip
                break
        n = min(check_every, max_iter - it)
        if upwind:
            t, beta, q, q_old = s.k.fista_upwind(s.w, s.mass, s.radius, s.fx, s.fy, s.walls,
                                                 s.cw, s.vw, s.span, q, q_old, u, uy, tau, t,
                                                 beta, n)  # fmt: skip
        elif iso:
            t, beta, q, q_old, u, u_old = s.k.fista_iso(s.w, s.mass, s.radius, s.fx, s.fy,
                                                        s.walls, s.cw, s.vw, s.span, s.chunks,
                                                        q, q_old, u, u_old, tau, t, beta,
                                                        n)  # fmt: skip
        else:
            t, q, q_old, z, z_old = s.k.fista(s.code, s.w, s.mass, s.inside, s.fx, s.fy,
                                              s.radius, s.walls, s.cw, s.vw, q, q_old, z,
                                              z_old, u, s.ax, s.ay, tau, t, n)  # fmt: skip
        it += n
    return _Run(u, q, it, rel, local, primal, converged, message, None, newton_steps,
                newton_cells)  # fmt: skip


# --------------------------------------------------------------------------- multilevel start
_COARSE_MIN = 16  # coarsen while both sides are at least this (and the grid has that many cells)


def _block_sum(a: np.ndarray, shape2: tuple[int, int]) -> np.ndarray:
    """Sums over 2×2 blocks of ``a`` zero-padded to twice ``shape2``."""
    n0, n1 = a.shape
    pad = np.zeros((2 * shape2[0], 2 * shape2[1]), dtype=np.float64)
    pad[:n0, :n1] = a
    return pad.reshape(shape2[0], 2, shape2[1], 2).sum(axis=(1, 3))


def _coarsen(s: _Setup) -> _Setup | None:
    """The same problem on a grid twice as coarse (2×2 blocks), or ``None`` if too small.

    Physical scaling: masses add; ``w`` is the mass-weighted mean; friction weights are face
    lengths times stress, so a coarse cell's λ (and wall weight) is twice its children's mean.
    A coarse cell is inside if any child is (every fine cell then has a coarse parent).  A
    periodic axis of odd length is not coarsened.
    """
    n0, n1 = s.shape
    if min(n0, n1) < 2 * _COARSE_MIN:
        return None
    if any(p and n % 2 for p, n in zip(s.periodic, s.shape, strict=True)):
        return None
    c_shape = ((n0 + 1) // 2, (n1 + 1) // 2)
    ins = s.inside_bool.astype(np.float64)
    count = _block_sum(ins, c_shape)
    inside = count > 0
    safe = np.where(inside, count, 1.0)
    mass = _block_sum(s.mass * ins, c_shape)
    w = np.where(inside, _block_sum(s.mass * s.w * ins, c_shape) / np.where(inside, mass, 1.0), 0)
    lam = 2.0 * _block_sum(s.lam * ins, c_shape) / safe
    mass = np.where(inside, mass, 1.0)
    ww = vw = None
    if s.walls:
        ww = 2.0 * _block_sum(s.ww * ins, c_shape) / safe
        vw = _block_sum(s.vw * ins, c_shape) / safe
    return _Setup(w, lam, mass, inside, ww, vw, s.scheme, s.periodic, s.threads)


def _prolong(fine: _Setup, coarse: _Setup, qc: np.ndarray) -> np.ndarray:
    """Fine dual from a coarse one: each child takes its parent's normalised entries q/λ
    (the resolution-independent Cahn–Hoffman field) times its own λ, then the projection."""
    n0, n1 = fine.shape

    def up(a):
        return np.repeat(np.repeat(a, 2, axis=-2), 2, axis=-1)[..., :n0, :n1]

    nc = fine.ncomp
    rc = coarse.radius
    ratio = fine.radius / np.maximum(up(rc), _TINY) * (up(rc) > 0)
    q = np.zeros((fine.ndual, n0, n1))
    q[:nc] = up(qc[:nc]) * ratio[None]
    if fine.walls:
        wc = coarse.ww
        ratio_w = fine.ww / np.maximum(up(wc), _TINY) * (up(wc) > 0)
        q[nc:] = up(qc[nc:]) * ratio_w[None]
    return fine.sanitize_dual(q)


def _multilevel_start(s: _Setup, tol: float, check_every: int) -> tuple[np.ndarray, int, int]:
    """Cold-start dual from the coarse levels, each solved to ``tol`` (coarsest first).

    Returns ``(q, levels, coarse iterations weighted by their cell count relative to s)``.
    """
    chain = [s]
    while (c := _coarsen(chain[-1])) is not None:
        chain.append(c)
    if len(chain) == 1:
        return np.zeros((s.ndual, *s.shape)), 0, 0
    q = np.zeros((chain[-1].ndual, *chain[-1].shape))
    work = 0.0
    for lvl in range(len(chain) - 1, 0, -1):
        run = _iterate(chain[lvl], q, tol, 20_000, check_every)
        work += run.it * chain[lvl].w.size / s.w.size
        q = _prolong(chain[lvl - 1], chain[lvl], run.q)
    return q, len(chain) - 1, int(round(work))


@dataclass
class _Polished:
    u: np.ndarray
    rel: float
    gap_abs: float
    primal: float
    labels: np.ndarray | None
    n_plugs: int
    delta: float


def _polish_candidates(s: _Setup, u: np.ndarray, q: np.ndarray, gap_abs: float,
                       tol: float = 0.0, u_of_q: np.ndarray | None = None,
                       ladder: int = _LADDER) -> _Polished | None:  # fmt: skip
    """The best plug polish of ``u`` over a ladder of merge thresholds δ (lowest gap).

    Interior faces with ``|Δu| ≤ δ`` join cells into regions; each region of ≥ 2 cells is
    replaced by its mass-weighted mean (for ``u = u(q)`` that is the region's momentum balance
    with the boundary fluxes of ``q``).  The gap of each candidate is re-evaluated with the
    same dual, ``½‖cand − u(q)‖²_M`` included, so it is certified (``u_of_q``: the dual's
    primal when ``u`` is not ``u(q)`` itself, as after the Newton refinement).  δ runs down
    from ``2ε``, ``ε = √(2 gap_abs / m_min)`` (every cell is within ε of u*), by factors of √10
    over ``ladder`` values (the gap is not monotone in δ: true small steps of u* merge at large
    δ), stopping early once a candidate reaches ``tol``.
    """
    inside = s.inside_bool
    m_in = s.mass[inside]
    eps = np.sqrt(2.0 * max(gap_abs, 0.0) / m_in.min())
    labels = np.empty(s.shape, dtype=np.int64)
    cand = np.empty(s.shape)
    best: _Polished | None = None
    k_prev = -1
    for delta in 2.0 * eps * 10.0 ** (-0.5 * np.arange(ladder)):
        if delta == 0.0:
            break
        k = K.label_regions(u, s.inside, s.fx, s.fy, delta, labels)
        if k == k_prev:
            continue  # the partitions are nested in δ: same count, same partition
        k_prev = k
        n_plugs, dq = K.region_polish(u, s.mass, s.inside, labels, k, s.walls, s.cw, s.vw,
                                      delta, cand)  # fmt: skip
        if n_plugs == 0:
            break
        if u_of_q is not None:
            dq = 0.5 * float(np.sum(s.mass * (cand - u_of_q) ** 2))
        local, primal = s.gap(cand, q)
        g_abs = local + dq
        rel = g_abs / max(abs(primal), _TINY)
        if best is None or rel < best.rel:
            best = _Polished(cand.copy(), rel, g_abs, primal, labels.copy(), n_plugs, float(delta))
            if rel <= tol:
                break
    return best


@dataclass
class _Refined:
    q: np.ndarray
    dual: float
    polished: _Polished
    steps: int
    cells: int


def _newton_refine(s: _Setup, u: np.ndarray, q: np.ndarray, tol: float,
                   polish: bool = True) -> _Refined | None:  # fmt: skip
    """Local Newton refinement of the iso pair ``(u(q), q)`` (see :mod:`._tv2d_newton`).

    The block (plugs and their edges) is solved by primal–dual Newton with ``u`` outside it
    held at ``u(q)``; the dual entries of the groups it involves are put back into the global
    dual, and the whole pair is certified with the same gap as the iteration, then
    plug-polished (certified against ``u(q_new)``).
    With ``polish=False`` the refined pair is returned as it is.  Returns ``None`` when there
    is no block or it is too large to pay off.
    """
    # the sparse LU is SciPy's: loaded on the first refinement, not by every import of tv2d
    from davinci_fluids.prox import _tv2d_newton as N

    inside = s.inside_bool
    w_in = s.w[inside]
    data_range = float(w_in.max() - w_in.min())
    if data_range <= 0.0:
        return None
    # cells with a frictional wall face stay out of the block: the sub-problem has no wall
    # terms, so the block must not move their u
    eligible = inside if not s.walls else inside & ~np.any(s.cw > 0, axis=0)
    block = N.select_block(u, eligible, s.fx, s.fy, N.BLOCK_THRESHOLD * data_range)
    if block is None or block.groups.size > N.MAX_BLOCK_FRACTION * inside.sum():
        return None
    groups, cells = block.groups, block.cells
    u_flat = u.reshape(-1)
    cx, cy = block.offsets(u_flat)
    levels = N.smoothing_levels(data_range, tol)
    qx = q[0].reshape(-1)[groups] * block.has_x
    qy = q[1].reshape(-1)[groups] * block.has_y
    w_c, mass_c, lam_g = (a.reshape(-1)[i] for a, i in
                          ((s.w, cells), (s.mass, cells), (s.radius, groups)))  # fmt: skip
    u_new, qx, qy, steps = N.newton_solve(block, w_c, mass_c, lam_g, u_flat[cells], qx, qy,
                                          cx, cy, levels)  # fmt: skip
    q_new = q.copy()
    q_new[0].reshape(-1)[groups] = qx * block.has_x
    q_new[1].reshape(-1)[groups] = qy * block.has_y
    u_of_q = np.zeros(s.shape)
    s.k.iso_primal(q_new, s.w, s.mass, s.walls, s.span, u_of_q)
    # outside the block the primal stays at the u(q) the block was solved against: the change
    # of the boundary fluxes then enters the certificate only through ½‖cand − u(q_new)‖²
    cand = u.copy()
    cand.reshape(-1)[cells] = u_new
    local, primal = s.gap(cand, q_new)
    gap_abs = local + 0.5 * float(np.sum(s.mass * (cand - u_of_q) ** 2))
    local_q, primal_q = s.gap(u_of_q, q_new)
    # δ = 0: the refined primal itself, unpolished (its plugs are uniform only to about ε)
    best = _Polished(cand, gap_abs / max(abs(primal), _TINY), gap_abs, primal, None, 0, 0.0)
    p = None
    if polish:
        p = _polish_candidates(s, cand, q_new, gap_abs, tol, u_of_q=u_of_q,
                               ladder=_NEWTON_LADDER)  # fmt: skip
    # a polished candidate that certifies tol is preferred even when its gap is a little
    # higher: its plugs are exactly uniform, the smoothed Newton iterate's are not
    if p is not None and (p.rel <= tol or p.rel <= best.rel):
        best = p
    return _Refined(q_new, primal_q - local_q, best, steps, int(cells.size))


def _apply_polish(info: TV2DInfo, u: np.ndarray, p: _Polished) -> None:
    """Return the candidate ``p``; ``δ = 0`` marks the Newton-refined primal left unpolished."""
    u[...] = p.u
    info.gap, info.gap_abs, info.primal = p.rel, p.gap_abs, p.primal
    if p.delta == 0.0:
        info.message += f"; Newton-refined primal returned unpolished (relative gap {p.rel:.3e})"
        return
    info.plug_labels = p.labels
    info.n_plugs = p.n_plugs
    info.polished = True
    info.message += f"; plugs polished (δ = {p.delta:.2e}, relative gap {p.rel:.3e})"


def _polish(s: _Setup, u: np.ndarray, q: np.ndarray, tol: float, info: TV2DInfo) -> None:
    """Polish ``u`` in place if a certified candidate reaches ``tol`` (see above)."""
    p = _polish_candidates(s, u, q, info.gap_abs)
    if p is not None and p.rel <= tol:
        _apply_polish(info, u, p)
    else:
        info.message += "; polish rejected by the gap certificate (kept the unpolished field)"
