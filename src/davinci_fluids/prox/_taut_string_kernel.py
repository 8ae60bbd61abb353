"""Compiled taut-string kernel (numba, ``cache=True``).

Same problem and same string as the readable twin
:func:`davinci_fluids.prox._taut_string_reference.taut_string_reference`; read that module
first.  The wall logic (ray scans that locate the first and last anchors p, q of the string)
is the twin's, line by line.  The shortest path from p to q is then built by two exact
methods that hand over to each other at vertices of the string.  That is always allowed: the
part of a shortest path after one of its vertices is the shortest path from that vertex, so
either method may (re)start at any vertex already found.

* The *linearised* taut string (:func:`_ray_run`): from the current vertex (the apex) keep
  the cone of slopes that pass every point seen so far, i.e. the running minimum of the
  slopes to the upper boundary points and the running maximum of those to the lower ones.
  When a new point closes the cone the string bends at the point that set the violated
  bound (the last one among ties, like the twin's ray scan) and the scan restarts there.  It
  needs no memory and has few data-dependent branches, so it is the fast method on noisy
  data (about twice as fast as the funnel there).  But a bend is only found when the cone
  closes, and the points scanned since the bend are scanned again: where the string bends at
  nearly every vertex while its cone closes slowly (smooth monotone stretches next to large
  plugs) that repeated work grows without bound (O(N²)).
* The *funnel* (:func:`_funnel_run`, the twin's ``_funnel``): the apex, a convex chain of
  upper points and a concave chain of lower points.  Every point enters each chain once and
  leaves it at most once, so the worst case is O(N), at the price of a few stores per point
  and less predictable branches.

:func:`_solve` starts linearised and moves to the funnel as soon as the rescanned work
outweighs the progress or one piece gets long; the funnel hands back when its bends look
like noise again (found soon after they were passed, several times running).  A global
allowance for rescanned work keeps the whole worst case O(N): once it is spent, the funnel
finishes the string.  The thresholds only move work between the two methods; the string is
the same either way (up to rounding and tie-breaking among collinear points).

Representation.  The funnel's chains are rows ``[X, y, slope, index]`` of two workspace
arrays used as deques (head/tail counters, reset to 0 whenever a chain empties, so that on
noisy data they stay in the first cache lines); a row stores the slope of the chain edge
that arrives at it, which stays valid when the apex advances along the chain.  Both methods
work in coordinates local to the vertex they start from, and every straight piece gets its
value from local sums over its own cells (the linearised slopes are such sums already; the
funnel's pieces are summed by :func:`_write_pieces`), never from differences of long
cumulative sums.  The workspace has a row for every point, so the hot loop never checks for
room, and :func:`taut_string_kernel` keeps it between calls: fresh O(N) arrays on every call
cost page faults that were as expensive as the whole solve at N = 1e6.  Unit weights (unit
masses and a scalar face weight) get their own compiled copy of the hot loops, with the
weight branches folded away at compile time; the other kinds share one copy (each copy adds
some seconds to the first, uncached compilation).  ``error_model="numpy"``: no zero-division
check before each float division (every divisor is a positive mass sum; IEEE semantics
otherwise, and no effect on the values).
"""

from __future__ import annotations

import threading

import numpy as np
from numba import njit

FIXED = 0
RAY = 1

# Hand-over between the two methods (counts of cells): they move work, not the result.
MAX_RAY = 2048  # a linearised piece this long without a bend goes to the funnel: on smooth
#                 data the cone of a long plug closes only long after the plug has ended
CREDIT_MAX = 256  # linearised credit: each bend adds 2 × its piece's length minus the cells
BEND_COST = 3  # rescanned minus BEND_COST (a bend's own overhead), capped at CREDIT_MAX; the
CREDIT_START = 64  # funnel takes over below 0.  CREDIT_START: the credit after a hand-back
STREAK = 3  # the funnel hands back after STREAK noise-like bends in a row: pieces of at
MIN_PIECE = 4  # least MIN_PIECE cells, each found at most BACK_RATIO times its length after
BACK_RATIO = 1.5  # its end (there the linearised method rescans little)
PATH_CAP = 4096  # funnel vertices buffered before their pieces are written
KEEP_ROWS = (1 << 21) + 2  # larger workspaces are not kept between calls (64 MiB per chain)


@njit(cache=True, error_model="numpy")
def _scan_forward(X, lo, hi, slope, start, stop, result):
    """Ray scan over vertices start..stop (inclusive), left to right.

    result[0] = kind (0 none, 1 lower, 2 upper), result[1] = bend index, and for 'none'
    result[1], result[2] = (lower argmax, upper argmin), last among ties.
    """
    low_best = -np.inf
    up_best = np.inf
    low_arg = -1
    up_arg = -1
    kind = 0
    bend = -1
    k = start
    while k <= stop and kind == 0:
        lo_k = lo[k] - slope * X[k]
        hi_k = hi[k] - slope * X[k]
        if hi_k < low_best:
            kind = 1
            bend = low_arg
        elif lo_k > up_best:
            kind = 2
            bend = up_arg
        else:
            if lo_k >= low_best:
                low_best = lo_k
                low_arg = k
            if hi_k <= up_best:
                up_best = hi_k
                up_arg = k
        k += 1
    result[0] = kind
    result[1] = bend if kind != 0 else low_arg
    result[2] = up_arg


@njit(cache=True, error_model="numpy")
def _scan_backward(X, lo, hi, slope, start, stop, result):
    """Mirror of :func:`_scan_forward`, from vertex ``start`` down to ``stop`` (start ≥ stop).

    Same codes; 'lower'/'upper' refer to the original (unmirrored) boundaries, ties resolved
    towards the left as in the twin.
    """
    # mirrored frame: x' = -x, y' = -y; lower' = -upper, upper' = -lower
    low_best = -np.inf
    up_best = np.inf
    low_arg = -1
    up_arg = -1
    kind = 0
    bend = -1
    k = start
    while k >= stop and kind == 0:
        lo_k = -hi[k] + slope * X[k]
        hi_k = -lo[k] + slope * X[k]
        if hi_k < low_best:
            kind = 2  # mirrored lower = original upper
            bend = low_arg
        elif lo_k > up_best:
            kind = 1
            bend = up_arg
        else:
            if lo_k >= low_best:
                low_best = lo_k
                low_arg = k
            if hi_k <= up_best:
                up_best = hi_k
                up_arg = k
        k -= 1
    result[0] = kind
    # for 'none': (original lower argmax, original upper argmin) = (mirrored upper, lower)
    result[1] = bend if kind != 0 else up_arg
    result[2] = low_arg


@njit(cache=True, inline="always", error_model="numpy")
def _half_width(k, n, face, lam, h_left, h_right):
    # tube half-width at vertex k: walls at 0 and n, faces in between
    if k == 0:
        return h_left
    if k == n:
        return h_right
    if face.size == 0:
        return lam
    return face[k - 1]


@njit(cache=True, inline="always", error_model="numpy")
def _bend_offset(kind, k, n, face, lam, h_left, h_right):
    # dual offset s_k of a bend: −h on the lower boundary (kind 1), +h on the upper (kind 2)
    hk = _half_width(k, n, face, lam, h_left, h_right)
    return -hk if kind == 1 else hk


@njit(cache=True, inline="always", error_model="numpy")
def _face_width(k, face, lam, scalar):
    # half-width at an interior vertex 0 < k < n (a face); ``scalar``: no face array
    if scalar:
        return lam
    return face[k - 1]


@njit(cache=True, error_model="numpy")
def _write_pieces(m, w, unit_mass, path_k, path_off, npath, u):
    """Write the pieces between the buffered string vertices 0..npath-1 into ``u``.

    Local sums: a piece's momentum plus the dual offsets (string − cumulative momentum) at
    its two ends, over its mass.  Summing locally keeps the value accurate to the rounding of
    the piece itself, not of the whole cumulative sum.  The offsets are combined first: they
    are O(λ) and partly cancel, and adding them one at a time to the O(w) momentum would round
    w to the precision of λ.  The last vertex stays as the first of the next batch; returns
    the new count (1).
    """
    for s in range(npath - 1):
        ka = path_k[s]
        kb = path_k[s + 1]
        offsets = path_off[s + 1] - path_off[s]
        if kb == ka + 1:
            # one cell (every cell of a monotone stretch): the same formula without the loops
            if unit_mass:
                u[ka] = w[ka] + offsets  # (w + offsets) / 1.0, exactly
            else:
                u[ka] = (m[ka] * w[ka] + offsets) / m[ka]
        else:
            seg_mom = 0.0
            if unit_mass:
                for i in range(ka, kb):
                    seg_mom += w[i]
                seg_mass = float(kb - ka)
            else:
                seg_mass = 0.0
                for i in range(ka, kb):
                    seg_mass += m[i]
                    seg_mom += m[i] * w[i]
            value = (seg_mom + offsets) / seg_mass
            for i in range(ka, kb):
                u[i] = value
    path_k[0] = path_k[npath - 1]
    path_off[0] = path_off[npath - 1]
    return 1


@njit(cache=True, inline="always", error_model="numpy")
def _ray_run(m, w, unit_mass, face, lam, scalar, a, off_a, q, off_q):
    """Linearised taut string from vertex ``a`` (string offset ``off_a``) towards ``q``.

    Slopes are taken from the apex with local sums (mass x and momentum d of the cells
    a..k-1) and the offsets combined first, so the slope to a point is exactly the value
    formula of the piece that would end there (:func:`_write_pieces`).  Returns
    ``(j, off_j, value, k)``: the next string vertex j, its offset, the value of the piece
    a..j-1 and the last vertex k scanned; ``j == a`` when ``MAX_RAY`` vertices passed
    without a bend (the caller gives the piece to the funnel).
    """
    x = 0.0
    d = 0.0
    umin = np.inf  # the cone: the slopes in [lmax, umin] pass every point scanned so far
    lmax = -np.inf
    ju = a  # the points that set the two bounds, and their offsets
    jl = a
    ou = 0.0
    ol = 0.0
    j = a
    off_j = off_a
    value = 0.0
    k = a
    while j == a and k - a < MAX_RAY:
        if unit_mass:
            x += 1.0
            d += w[k]
        else:
            x += m[k]
            d += m[k] * w[k]
        k += 1
        if k == q:
            su = (d + (off_q - off_a)) / x  # the end point: a single slope
            sl = su
            hk = 0.0
        else:
            hk = _face_width(k, face, lam, scalar)
            su = (d + (hk - off_a)) / x
            sl = (d + (-hk - off_a)) / x
        if sl > umin:  # the lower point passes above the cone: the string bends up at ju
            j = ju
            off_j = ou
            value = umin
        elif su < lmax:  # the upper point passes below it: the string bends down at jl
            j = jl
            off_j = ol
            value = lmax
        elif k == q:  # straight to the end
            j = q
            off_j = off_q
            value = su
        else:
            if su <= umin:
                umin = su
                ju = k
                ou = hk
            if sl >= lmax:
                lmax = sl
                jl = k
                ol = -hk
    return j, off_j, value, k


@njit(cache=True, inline="always", error_model="numpy")
def _noise_streak(streak, piece, lag):
    # a bend looks like noise when its piece is not tiny and it was found soon after its end
    # (there the linearised method rescans little); count such bends in a row
    if piece >= MIN_PIECE and lag <= BACK_RATIO * piece:
        return streak + 1
    return 0


@njit(cache=True, inline="always", error_model="numpy")
def _funnel_run(
    m, w, unit_mass, face, lam, scalar, a, off_a, q, off_q, may_hand_back, up, lo, pk, po, u
):
    """Funnel from vertex ``a`` (offset ``off_a``) towards ``q`` (the twin's ``_funnel``).

    Coordinates are local to a (X, R: cumulative mass and momentum since a).  A new point can
    cross the opposite chain only if it has emptied its own chain (otherwise it lies above
    the first edge of its own chain, which lies above the first edge of the other), so the
    crossing test reuses the slope just computed.  String vertices go to the path buffer
    ``pk``/``po`` and their pieces are written in batches.  With ``may_hand_back`` the run
    stops after ``STREAK`` noise-like bends in a row (:func:`_noise_streak`).  ``up``/``lo``
    need a row for every point after a.  Returns ``(vertex, offset, k)``: the string is
    written up to that vertex (q when done), k is the last point scanned.
    """
    npath = 1
    pk[0] = a
    po[0] = off_a
    uh = 0  # chain rows head..tail-1
    ut = 0
    lh = 0
    lt = 0
    ax = 0.0  # the apex
    ay = off_a
    X = 0.0
    R = 0.0
    k = a
    streak = 0
    hand_back = False
    while k < q and not hand_back:
        if unit_mass:
            X += 1.0
            R += w[k]
        else:
            X += m[k]
            R += m[k] * w[k]
        k += 1
        if k == q:
            off_hi = off_q
            off_lo = off_q
        else:
            hk = _face_width(k, face, lam, scalar)
            off_hi = hk
            off_lo = -hk
        # --- the upper point: drop chain points that no longer bind (convexity) ...
        y = R + off_hi
        slope = 0.0
        searching = True
        while searching:
            if ut > uh:
                slope = (y - up[ut - 1, 1]) / (X - up[ut - 1, 0])
                if slope > up[ut - 1, 2]:
                    searching = False
                else:
                    ut -= 1
            else:
                slope = (y - ay) / (X - ax)
                searching = False
        # ... and if it is alone, it may pass below the lower chain: the apex moves on
        if ut == uh:
            uh = 0
            ut = 0
            while lt > lh and slope < lo[lh, 2]:
                ax = lo[lh, 0]
                ay = lo[lh, 1]
                jv = int(lo[lh, 3])
                if may_hand_back:
                    streak = _noise_streak(streak, jv - pk[npath - 1], k - jv)
                    hand_back = streak >= STREAK and k < q
                if npath == pk.size:
                    npath = _write_pieces(m, w, unit_mass, pk, po, npath, u)
                pk[npath] = jv
                po[npath] = -_face_width(jv, face, lam, scalar)
                npath += 1
                lh += 1
                slope = (y - ay) / (X - ax)
        up[ut, 0] = X
        up[ut, 1] = y
        up[ut, 2] = slope
        up[ut, 3] = k
        ut += 1
        # --- the lower point, symmetrically (concavity; may pass above the upper chain)
        y = R + off_lo
        searching = True
        while searching:
            if lt > lh:
                slope = (y - lo[lt - 1, 1]) / (X - lo[lt - 1, 0])
                if slope < lo[lt - 1, 2]:
                    searching = False
                else:
                    lt -= 1
            else:
                slope = (y - ay) / (X - ax)
                searching = False
        if lt == lh:
            lh = 0
            lt = 0
            while ut > uh and slope > up[uh, 2]:
                ax = up[uh, 0]
                ay = up[uh, 1]
                jv = int(up[uh, 3])
                if may_hand_back:
                    streak = _noise_streak(streak, jv - pk[npath - 1], k - jv)
                    hand_back = streak >= STREAK and k < q
                if npath == pk.size:
                    npath = _write_pieces(m, w, unit_mass, pk, po, npath, u)
                pk[npath] = jv
                po[npath] = _face_width(jv, face, lam, scalar)
                npath += 1
                uh += 1
                slope = (y - ay) / (X - ax)
        lo[lt, 0] = X
        lo[lt, 1] = y
        lo[lt, 2] = slope
        lo[lt, 3] = k
        lt += 1
    if not hand_back:
        # the rest of the string follows the chain that still bends (the other is the end)
        if ut - uh >= lt - lh:
            for i in range(uh, ut):
                jv = int(up[i, 3])
                if jv != pk[npath - 1]:
                    if npath == pk.size:
                        npath = _write_pieces(m, w, unit_mass, pk, po, npath, u)
                    pk[npath] = jv
                    po[npath] = off_q if jv == q else _face_width(jv, face, lam, scalar)
                    npath += 1
        else:
            for i in range(lh, lt):
                jv = int(lo[i, 3])
                if jv != pk[npath - 1]:
                    if npath == pk.size:
                        npath = _write_pieces(m, w, unit_mass, pk, po, npath, u)
                    pk[npath] = jv
                    po[npath] = off_q if jv == q else -_face_width(jv, face, lam, scalar)
                    npath += 1
        if pk[npath - 1] != q:
            if npath == pk.size:
                npath = _write_pieces(m, w, unit_mass, pk, po, npath, u)
            pk[npath] = q
            po[npath] = off_q
            npath += 1
    _write_pieces(m, w, unit_mass, pk, po, npath, u)
    return pk[0], po[0], k


@njit(cache=True, inline="always", error_model="numpy")
def _solve(m, w, unit_mass, face, lam, scalar, p, off_p, q, off_q, up, lo, u):
    """The string from anchor p (offset off_p) to anchor q (off_q), written into u[p:q].

    Linearised while it pays (``credit``: twice the progress minus the rescans and a cost per
    bend, capped at ``CREDIT_MAX``; no piece over ``MAX_RAY``), the funnel otherwise.
    ``spare`` is the allowance for rescanned work, 2(q − p) + O(1): once it is spent the
    funnel finishes, so the worst case stays O(N).  Returns the chain arrays (new ones if those
    given were too small for the funnel).
    """
    cap = min(PATH_CAP, q - p + 1)  # the buffer flushes when full: any size >= 2 works
    pk = np.empty(cap, dtype=np.int64)
    po = np.empty(cap)
    spare = 2 * (q - p) + 4 * MAX_RAY
    credit = CREDIT_MAX
    use_funnel = False
    a = p
    off_a = off_p
    while a < q:
        if not use_funnel:
            j, off_j, value, k = _ray_run(m, w, unit_mass, face, lam, scalar, a, off_a, q, off_q)
            if j == a:  # a long piece: the funnel takes it from a
                spare -= k - a
                use_funnel = True
            else:
                for i in range(a, j):
                    u[i] = value
                spare -= k - j
                credit = min(credit + 2 * (j - a) - (k - j) - BEND_COST, CREDIT_MAX)
                use_funnel = credit < 0 or spare < 0
                a = j
                off_a = off_j
        else:
            if min(up.shape[0], lo.shape[0]) < q - a + 2 or up.shape[1] != 4 or lo.shape[1] != 4:
                # a row for every point, so the hot loop never checks for room
                up = np.empty((q - p + 2, 4))
                lo = np.empty((q - p + 2, 4))
            a, off_a, k = _funnel_run(
                m, w, unit_mass, face, lam, scalar, a, off_a, q, off_q,
                spare > 0, up, lo, pk, po, u,
            )  # fmt: skip
            spare -= k - a  # the linearised method starts again at a
            credit = CREDIT_START
            use_funnel = False
    return up, lo


@njit(cache=True, error_model="numpy")
def taut_string_kernel_ws(
    m, w, face, lam, h_left, h_right, left_mode, left_value, right_mode, right_value, u,
    chain_up, chain_lo,
):  # fmt: skip
    """:func:`taut_string_kernel` with an explicit workspace; callable from compiled code.

    Parameters
    ----------
    m, w, face, lam, h_left, h_right, left_mode, left_value, right_mode, right_value, u
        As for :func:`taut_string_kernel`.
    chain_up, chain_lo : float64 arrays (rows, 4)
        Workspace for the funnel's two chains (:func:`new_workspace`; any number of rows).

    Returns
    -------
    chain_up, chain_lo : float64 arrays (rows, 4)
        The workspace, or new arrays (N + 2 rows) if the funnel was needed and the given
        ones were too small; pass them to the next call to avoid allocating again.
    """
    n = w.size
    unit_mass = m.size == 0
    p = 0
    q = n
    off_p = left_value
    off_q = right_value
    if left_mode == RAY or right_mode == RAY:
        # walls: the ray scans need random access to the tube, so build it once
        X = np.empty(n + 1)
        R = np.empty(n + 1)
        X[0] = 0.0
        R[0] = 0.0
        for i in range(n):
            mi = 1.0 if unit_mass else m[i]
            X[i + 1] = X[i] + mi
            R[i + 1] = R[i] + mi * w[i]
        lo = np.empty(n + 1)
        hi = np.empty(n + 1)
        for k in range(n + 1):
            hk = _half_width(k, n, face, lam, h_left, h_right)
            lo[k] = R[k] - hk
            hi[k] = R[k] + hk
        if left_mode == FIXED:
            lo[0] = R[0] + left_value
            hi[0] = lo[0]
        if right_mode == FIXED:
            lo[n] = R[n] + right_value
            hi[n] = lo[n]
        res = np.empty(3, dtype=np.int64)
        p = -1
        q = -1
        left_none_lo = -1
        left_none_up = -1
        right_none_lo = -1
        right_none_up = -1
        if left_mode == FIXED:
            p = 0
        else:
            _scan_forward(X, lo, hi, left_value, 0, n, res)
            if res[0] != 0:
                p = res[1]
                off_p = _bend_offset(res[0], p, n, face, lam, h_left, h_right)
            else:
                left_none_lo = res[1]
                left_none_up = res[2]
        if right_mode == FIXED:
            q = n
        else:
            _scan_backward(X, lo, hi, right_value, n, 0, res)
            if res[0] != 0:
                q = res[1]
                off_q = _bend_offset(res[0], q, n, face, lam, h_left, h_right)
            else:
                right_none_lo = res[1]
                right_none_up = res[2]
        if p < 0 and q < 0:
            if left_value == right_value:
                for i in range(n):
                    u[i] = left_value
                return chain_up, chain_lo
            if left_value < right_value:  # the string bends up, at upper contacts
                p = left_none_up
                q = right_none_up
                off_p = _bend_offset(2, p, n, face, lam, h_left, h_right)
                off_q = _bend_offset(2, q, n, face, lam, h_left, h_right)
            else:
                p = left_none_lo
                q = right_none_lo
                off_p = _bend_offset(1, p, n, face, lam, h_left, h_right)
                off_q = _bend_offset(1, q, n, face, lam, h_left, h_right)
        elif p < 0:
            # from the left ray to the (now pinned) last anchor
            lo[q] = R[q] + off_q
            hi[q] = lo[q]
            _scan_forward(X, lo, hi, left_value, 0, q, res)
            if res[0] == 0:
                p = q
                off_p = off_q
            else:
                p = res[1]
                off_p = _bend_offset(res[0], p, n, face, lam, h_left, h_right)
        elif q < 0:
            lo[p] = R[p] + off_p
            hi[p] = lo[p]
            _scan_backward(X, lo, hi, right_value, n, p, res)
            if res[0] == 0:
                q = p
                off_q = off_p
            else:
                q = res[1]
                off_q = _bend_offset(res[0], q, n, face, lam, h_left, h_right)
        for i in range(p):
            u[i] = left_value
        for i in range(q, n):
            u[i] = right_value
    if q > p:
        # unit weights get their own compiled copy of the hot loops (literal flags fold away)
        if unit_mass and face.size == 0:
            chain_up, chain_lo = _solve(
                m, w, True, face, lam, True, p, off_p, q, off_q, chain_up, chain_lo, u
            )
        else:
            scalar = face.size == 0
            chain_up, chain_lo = _solve(
                m, w, unit_mass, face, lam, scalar, p, off_p, q, off_q, chain_up, chain_lo, u
            )
    return chain_up, chain_lo


def new_workspace(rows=0):
    """A funnel workspace ``(chain_up, chain_lo)`` for :func:`taut_string_kernel_ws`.

    Parameters
    ----------
    rows : int
        Rows per chain; N + 2 serve every problem of size N (0: allocated when needed).

    Returns
    -------
    tuple of two float64 arrays (rows, 4)
    """
    return np.empty((rows, 4)), np.empty((rows, 4))


_LOCAL = threading.local()


def taut_string_kernel(
    m, w, face, lam, h_left, h_right, left_mode, left_value, right_mode, right_value, u
):
    """Exact minimiser of the weighted chain TV problem, written into ``u``.

    Parameters
    ----------
    m : (N,) cell masses, or an empty array for unit masses.
    w : (N,) data.
    face : (N-1,) face half-widths, or an empty array to use the scalar ``lam`` on all faces.
    h_left, h_right : wall half-widths (used by RAY ends only).
    left_mode, right_mode : FIXED (value = string offset at the end) or RAY (value = slope).
    u : (N,) output.

    Notes
    -----
    A thin Python wrapper around the compiled :func:`taut_string_kernel_ws`: it keeps the
    funnel workspace of the calling thread between calls (up to ``KEEP_ROWS`` rows per chain),
    because allocating it afresh costs page faults comparable to the solve itself at large N.
    Compiled callers use :func:`taut_string_kernel_ws` with a workspace of their own.
    """
    ws = getattr(_LOCAL, "ws", None)
    if ws is None:
        ws = new_workspace()
    chain_up, chain_lo = taut_string_kernel_ws(
        m, w, face, lam, h_left, h_right, left_mode, left_value, right_mode, right_value, u,
        ws[0], ws[1],
    )  # fmt: skip
    if chain_up.shape[0] <= KEEP_ROWS:
        _LOCAL.ws = (chain_up, chain_lo)
