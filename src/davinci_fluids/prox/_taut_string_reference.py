"""Readable reference twin of the taut-string kernel (:mod:`._taut_string_kernel`).

This module solves exactly the same problem with the same algorithm, written for a reader:
Python lists as deques, one small function per geometric question, no performance tricks.
The tests hold the compiled kernel equal to this twin on random inputs, and both to a
brute-force KKT enumeration.

The problem (a chain of N cells; THEORY.md §3)::

    min_u  ½ Σ_i m_i (u_i − w_i)²  +  Σ_{k=1}^{N-1} h_k |u_k − u_{k−1}|
           + h_0 |u_0 − V_L|  +  h_N |u_{N−1} − V_R|

Geometry.  With cumulative mass X_k = Σ_{j<k} m_j and cumulative momentum R_k = Σ_{j<k} m_j w_j
(k = 0..N), the optimality conditions m_i (u_i − w_i) = s_{i+1} − s_i with |s_k| ≤ h_k say that
the *string* G_k = R_k + s_k lies in the tube [R_k − h_k, R_k + h_k] and that u is its slope in
mass coordinates.  Sign conditions make G the shortest path through the tube (it bends
convexly only on the upper boundary, concavely only on the lower one).  A free end has h = 0
(the string is pinned at R).  A frictional wall is a ghost cell of infinite mass moving at the
wall velocity: the string enters (or leaves) the tube along a ray of slope V; the first bend is
found by a running min/max scan in the frame y − V·X, after which the string is an ordinary
shortest path between two fixed points (the classical funnel algorithm).
"""

from __future__ import annotations

import numpy as np

FIXED = 0  # an end pinned at the offset given for it (free end: offset 0)
RAY = 1  # an end that continues as a ray of given slope (frictional wall)


def _cross_is_below(xa, ya, xb, yb, xc, yc):
    """True when slope(A→C) < slope(A→B), i.e. C lies strictly below the ray A→B (x_b, x_c > x_a)."""
    return (yc - ya) * (xb - xa) < (yb - ya) * (xc - xa)


def _cross_is_above(xa, ya, xb, yb, xc, yc):
    """True when slope(A→C) > slope(A→B)."""
    return (yc - ya) * (xb - xa) > (yb - ya) * (xc - xa)


def _scan_from_ray(X, lo, hi, slope, vertices):
    """Follow a ray of the given slope through ``vertices`` until the tube forces a bend.

    In the frame y' = y − slope·X the ray is horizontal; it survives while the running maximum
    of the lower boundary stays below the running minimum of the upper boundary.  When a vertex
    crosses, the string bends at the extreme point seen so far (the last one among ties).

    Returns ``(kind, index)`` with kind ``"lower"``/``"upper"`` for the first bend, or
    ``("none", (lower_arg, upper_arg))`` when a single ray fits all vertices.
    """
    low_best, low_arg = -np.inf, -1
    up_best, up_arg = np.inf, -1
    for k in vertices:
        lo_k = lo[k] - slope * X[k]
        hi_k = hi[k] - slope * X[k]
        if hi_k < low_best:
            return "lower", low_arg
        if lo_k > up_best:
            return "upper", up_arg
        if lo_k >= low_best:
            low_best, low_arg = lo_k, k
        if hi_k <= up_best:
            up_best, up_arg = hi_k, k
    return "none", (low_arg, up_arg)


def _funnel(X, lo, hi, start, y_start, end, y_end):
    """Shortest path through the tube from (X[start], y_start) to (X[end], y_end).

    The classical funnel: an apex on the string, a convex chain of upper-boundary points and a
    concave chain of lower-boundary points.  A new upper point that passes below the lower
    chain pushes the apex forward along the lower chain (those are bends of the string), and
    symmetrically.  Returns the string's vertices as a list of ``(index, y)``.
    """
    path = [(start, y_start)]
    ax, ay = X[start], y_start
    upper = []  # indices, convex chain of (X, hi)
    lower = []  # indices, concave chain of (X, lo)
    for k in range(start + 1, end + 1):
        up_k = y_end if k == end else hi[k]
        lo_k = y_end if k == end else lo[k]
        # the upper point (X[k], up_k)
        moved = False
        while lower and _cross_is_below(ax, ay, X[lower[0]], lo[lower[0]], X[k], up_k):
            j = lower.pop(0)
            ax, ay = X[j], lo[j]
            path.append((j, lo[j]))
            moved = True
        if moved:
            upper = [k]
        else:
            while upper:
                b = upper[-1]
                xa, ya = (
                    (X[upper[-2]], _hi(upper[-2], hi, end, y_end)) if len(upper) > 1 else (ax, ay)
                )
                if not _cross_is_above(xa, ya, X[b], _hi(b, hi, end, y_end), X[k], up_k):
                    upper.pop()  # b is on or above the segment to the new point: not binding
                else:
                    break
            upper.append(k)
        # the lower point (X[k], lo_k)
        moved = False
        while upper and _cross_is_above(
            ax, ay, X[upper[0]], _hi(upper[0], hi, end, y_end), X[k], lo_k
        ):
            j = upper.pop(0)
            ax, ay = X[j], _hi(j, hi, end, y_end)
            path.append((j, ay))
            moved = True
        if moved:
            lower = [k]
        else:
            while lower:
                b = lower[-1]
                xa, ya = (
                    (X[lower[-2]], _lo(lower[-2], lo, end, y_end)) if len(lower) > 1 else (ax, ay)
                )
                if not _cross_is_below(xa, ya, X[b], _lo(b, lo, end, y_end), X[k], lo_k):
                    lower.pop()  # b is on or below the segment to the new point: not binding
                else:
                    break
            lower.append(k)
    # the rest of the string runs along whichever chain still bends on its way to the end point
    chain, values = (upper, hi) if len(upper) >= len(lower) else (lower, lo)
    for j in chain:
        if j != path[-1][0]:
            path.append((j, y_end if j == end else values[j]))
    if path[-1][0] != end:
        path.append((end, y_end))
    return path


def _hi(k, hi, end, y_end):
    return y_end if k == end else hi[k]


def _lo(k, lo, end, y_end):
    return y_end if k == end else lo[k]


def taut_string_reference(m, w, h, left_mode, left_value, right_mode, right_value):
    """Exact minimiser of the chain problem above (readable twin of the kernel).

    Parameters
    ----------
    m, w : arrays (N,)
        Cell masses (> 0) and data.
    h : array (N+1,)
        Half-widths: h[0] and h[N] at the ends (wall capacities), h[1..N-1] on faces.
    left_mode, right_mode : int
        ``FIXED`` (value = string offset s at the end, 0 for a free end) or ``RAY``
        (value = wall velocity; a frictional wall of capacity h[0] or h[N]).
    left_value, right_value : float

    Returns
    -------
    u : array (N,)
    """
    m = np.asarray(m, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    n = m.size
    X = np.concatenate(([0.0], np.cumsum(m)))
    R = np.concatenate(([0.0], np.cumsum(m * w)))
    h = np.asarray(h, dtype=np.float64).copy()
    if left_mode == FIXED:
        h[0] = 0.0
    if right_mode == FIXED:
        h[n] = 0.0
    lo = R - h
    hi = R + h
    if left_mode == FIXED:
        lo[0] = hi[0] = R[0] + left_value
    if right_mode == FIXED:
        lo[n] = hi[n] = R[n] + right_value

    # Locate the first anchor p and the last anchor q of the string on the tube.
    def anchor(kind, k):
        return k, (lo[k] if kind == "lower" else hi[k])

    u = np.empty(n)
    first = last = None
    if left_mode == FIXED:
        first = (0, lo[0])
    if right_mode == FIXED:
        last = (n, lo[n])
    if left_mode == RAY:
        kind, k = _scan_from_ray(X, lo, hi, left_value, range(0, n + 1))
        if kind != "none":
            first = anchor(kind, k)
        else:
            left_none = k
    if right_mode == RAY:
        kind, k = _scan_from_ray(-X[::-1], -hi[::-1], -lo[::-1], right_value, range(0, n + 1))
        # scanned in mirrored coordinates (x → −x, y → −y keeps slopes, swaps lower/upper)
        if kind != "none":
            last = anchor("upper" if kind == "lower" else "lower", n - k)
        else:
            right_none = (n - k[1], n - k[0])  # (lower_arg, upper_arg) in original indexing
    if first is None and last is None:
        vl, vr = left_value, right_value
        if vl == vr:
            u[:] = vl
            return u
        if vl < vr:  # the string bends up: convex, at upper contacts
            first, last = (left_none[1], hi[left_none[1]]), (right_none[1], hi[right_none[1]])
        else:
            first, last = (left_none[0], lo[left_none[0]]), (right_none[0], lo[right_none[0]])
    elif first is None:
        # rescan from the left ray up to the (fixed) last anchor
        lo2, hi2 = lo.copy(), hi.copy()
        lo2[last[0]] = hi2[last[0]] = last[1]
        kind, k = _scan_from_ray(X, lo2, hi2, left_value, range(0, last[0] + 1))
        first = last if kind == "none" else (k, lo2[k] if kind == "lower" else hi2[k])
    elif last is None:
        lo2, hi2 = lo.copy(), hi.copy()
        lo2[first[0]] = hi2[first[0]] = first[1]
        j0 = first[0]
        kind, k = _scan_from_ray(
            -X[::-1], -hi2[::-1], -lo2[::-1], right_value, range(0, n - j0 + 1)
        )
        last = first if kind == "none" else (n - k, hi2[n - k] if kind == "lower" else lo2[n - k])

    p, yp = first
    q, yq = last
    u[:p] = left_value if left_mode == RAY else np.nan
    u[q:] = right_value if right_mode == RAY else np.nan
    if q > p:
        path = _funnel(X, lo, hi, p, yp, q, yq)
        for (ka, ya), (kb, yb) in zip(path[:-1], path[1:], strict=True):
            # local sums: the segment's momentum plus the dual offsets at its two ends
            seg_mass = m[ka:kb].sum()
            seg_mom = (m[ka:kb] * w[ka:kb]).sum() + ((yb - R[kb]) - (ya - R[ka]))
            u[ka:kb] = seg_mom / seg_mass
    return u


def reference_chain(
    m, w, face, lam, h_left, h_right, left_mode, left_value, right_mode, right_value, out
):
    """The twin with the kernel's calling convention (empty ``m``/``face`` mean unit/scalar)."""
    n = w.size
    m = np.ones(n) if m.size == 0 else m
    h = np.empty(n + 1)
    h[1:n] = lam if face.size == 0 else face
    h[0], h[n] = h_left, h_right
    out[:] = taut_string_reference(m, w, h, left_mode, left_value, right_mode, right_value)
