"""Compiled taut-string kernel (numba, ``cache=True``).

Same problem, same algorithm and same tie-breaking as the readable twin
:func:`davinci_fluids.prox._taut_string_reference.taut_string_reference`; read that module
first.  Differences are only of representation: the funnel's two chains are index arrays used
as deques (head/tail counters), the string's vertices are written to preallocated arrays, and
every loop is a plain counted ``while`` with a single exit condition (numba has been seen to
mis-compile tangled ``break``/``continue`` flow; tests compare this kernel with its twin).

Cost: O(N) in the worst case.  Every vertex enters each chain once and leaves it at most
once, either from the back (no longer binding) or from the front (it becomes a bend).
"""

from __future__ import annotations

import numpy as np
from numba import njit

FIXED = 0
RAY = 1


@njit(cache=True, inline="always")
def _below(xa, ya, xb, yb, xc, yc):
    # slope(A→C) < slope(A→B)
    return (yc - ya) * (xb - xa) < (yb - ya) * (xc - xa)


@njit(cache=True, inline="always")
def _above(xa, ya, xb, yb, xc, yc):
    # slope(A→C) > slope(A→B)
    return (yc - ya) * (xb - xa) > (yb - ya) * (xc - xa)


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True, inline="always")
def _half_width(k, n, face, lam, h_left, h_right):
    # tube half-width at vertex k: walls at 0 and n, faces in between
    if k == 0:
        return h_left
    if k == n:
        return h_right
    if face.size == 0:
        return lam
    return face[k - 1]


@njit(cache=True, inline="always")
def _bend_offset(kind, k, n, face, lam, h_left, h_right):
    # dual offset s_k of a bend: −h on the lower boundary (kind 1), +h on the upper (kind 2)
    hk = _half_width(k, n, face, lam, h_left, h_right)
    return -hk if kind == 1 else hk


@njit(cache=True)
def _write_pieces(m, w, unit_mass, path_k, path_off, npath, u):
    """Write the string's straight pieces into ``u``, one value per piece.

    Local sums: a piece's momentum plus the dual offsets (string − cumulative momentum) at
    its two ends, over its mass.  Summing locally keeps the value accurate to the rounding of
    the piece itself, not of the whole cumulative sum.  The offsets are combined first: they
    are O(λ) and partly cancel, and adding them one at a time to the O(w) momentum would round
    w to the precision of λ.
    """
    for s in range(npath - 1):
        ka = path_k[s]
        kb = path_k[s + 1]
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
        value = (seg_mom + (path_off[s + 1] - path_off[s])) / seg_mass
        for i in range(ka, kb):
            u[i] = value


@njit(cache=True)
def _funnel(m, w, unit_mass, face, lam, h_left, h_right, p, off_p, q, off_q, X0, R0, u):
    """Shortest path from vertex p (offset off_p) to vertex q (offset off_q), streamed.

    Vertices are visited once, left to right, with cumulative mass and momentum carried along
    (X0, R0 at p).  Each chain element stores its point and the slope of the chain edge that
    arrives at it (from the previous element, or from the apex for the first one).  Stored
    slopes make the common case one division and one comparison per point, and they stay
    valid when the apex advances along a chain.  A new point can cross the opposite chain only
    if it has emptied its own chain (otherwise it lies above the first edge of its own chain,
    which lies above the first edge of the other), so the crossing test reuses the slope just
    computed.  The string's vertices are recorded in order and written out at the end.
    """
    n = w.size
    size = q - p + 2
    ux = np.empty(size)
    uy = np.empty(size)
    us = np.empty(size)
    uk = np.empty(size, dtype=np.int64)
    uo = np.empty(size)
    lx = np.empty(size)
    ly = np.empty(size)
    ls = np.empty(size)
    lk = np.empty(size, dtype=np.int64)
    lo_ = np.empty(size)
    path_k = np.empty(size, dtype=np.int64)
    path_off = np.empty(size)
    npath = 1
    path_k[0] = p
    path_off[0] = off_p
    uh = 0
    ut = 0
    lh = 0
    lt = 0
    ax = X0
    ay = R0 + off_p
    X = X0
    R = R0
    for k in range(p + 1, q + 1):
        if unit_mass:
            X += 1.0
            R += w[k - 1]
        else:
            X += m[k - 1]
            R += m[k - 1] * w[k - 1]
        if k == q:
            off_hi = off_q
            off_lo = off_q
        else:
            hk = _half_width(k, n, face, lam, h_left, h_right)
            off_hi = hk
            off_lo = -hk
        y = R + off_hi
        # --- the upper point: drop chain points that no longer bind (convexity) ...
        slope = 0.0
        searching = True
        while searching:
            if ut > uh:
                slope = (y - uy[ut - 1]) / (X - ux[ut - 1])
                if slope > us[ut - 1]:
                    searching = False
                else:
                    ut -= 1
            else:
                slope = (y - ay) / (X - ax)
                searching = False
        # ... and if it is alone, it may pass below the lower chain: the apex moves on
        if ut == uh:
            while lt > lh and slope < ls[lh]:
                ax = lx[lh]
                ay = ly[lh]
                path_k[npath] = lk[lh]
                path_off[npath] = lo_[lh]
                npath += 1
                lh += 1
                slope = (y - ay) / (X - ax)
        ux[ut] = X
        uy[ut] = y
        us[ut] = slope
        uk[ut] = k
        uo[ut] = off_hi
        ut += 1
        # --- the lower point, symmetrically (concavity; may pass above the upper chain)
        y = R + off_lo
        searching = True
        while searching:
            if lt > lh:
                slope = (y - ly[lt - 1]) / (X - lx[lt - 1])
                if slope < ls[lt - 1]:
                    searching = False
                else:
                    lt -= 1
            else:
                slope = (y - ay) / (X - ax)
                searching = False
        if lt == lh:
            while ut > uh and slope > us[uh]:
                ax = ux[uh]
                ay = uy[uh]
                path_k[npath] = uk[uh]
                path_off[npath] = uo[uh]
                npath += 1
                uh += 1
                slope = (y - ay) / (X - ax)
        lx[lt] = X
        ly[lt] = y
        ls[lt] = slope
        lk[lt] = k
        lo_[lt] = off_lo
        lt += 1
    # the rest of the string follows the chain that still bends (the other is the end point)
    if ut - uh >= lt - lh:
        for i in range(uh, ut):
            if uk[i] != path_k[npath - 1]:
                path_k[npath] = uk[i]
                path_off[npath] = uo[i]
                npath += 1
    else:
        for i in range(lh, lt):
            if lk[i] != path_k[npath - 1]:
                path_k[npath] = lk[i]
                path_off[npath] = lo_[i]
                npath += 1
    if path_k[npath - 1] != q:
        path_k[npath] = q
        path_off[npath] = off_q
        npath += 1
    _write_pieces(m, w, unit_mass, path_k, path_off, npath, u)


@njit(cache=True)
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
    """
    n = w.size
    unit_mass = m.size == 0
    p = 0
    q = n
    off_p = left_value
    off_q = right_value
    X_p = 0.0
    R_p = 0.0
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
                return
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
        X_p = X[p]
        R_p = R[p]
        for i in range(p):
            u[i] = left_value
        for i in range(q, n):
            u[i] = right_value
    if q > p:
        _funnel(m, w, unit_mass, face, lam, h_left, h_right, p, off_p, q, off_q, X_p, R_p, u)
