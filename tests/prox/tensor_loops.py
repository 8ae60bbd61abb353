"""Cell-by-cell loop twins of the grid operators in :mod:`davinci_fluids.prox.operators`.

Written from the documented discretisation only (no slicing, no rolls), as dense matrices
whose rows follow the C order of the vectorised operator's range, so that the two can be held
equal entry by entry.
"""

from __future__ import annotations

import itertools

import numpy as np


def _neighbour(c, a, step, shape, periodic):
    """The cell ``c + step·e_a`` (wrapping on a periodic axis), or ``None`` off the array."""
    j = c[a] + step
    if not 0 <= j < shape[a]:
        if not periodic[a]:
            return None
        j %= shape[a]
    return c[:a] + (j,) + c[a + 1 :]


def _face(c, a, mask, periodic, one_sided):
    """``(lo, hi)`` cells of the face giving cell ``c`` its derivative along ``a``, or None."""
    shape = mask.shape
    if not mask[c]:
        return None
    hi = _neighbour(c, a, 1, shape, periodic)
    if hi is not None and mask[hi]:
        return c, hi
    if one_sided:
        lo = _neighbour(c, a, -1, shape, periodic)
        if lo is not None and mask[lo]:
            # the backward face counts only if it is an interior face: it is, since both
            # cells are inside and it does not cross a non-periodic edge
            return lo, c
    return None


def gradient_matrix(mask, periodic, spacing, ncomp, one_sided):
    """Dense ``G``: rows ``(k, a, *c)``, columns ``(k, *c)`` (scalar: no ``k``)."""
    shape = mask.shape
    ndim = mask.ndim
    nc = 1 if ncomp is None else ncomp
    dom = shape if ncomp is None else (nc, *shape)
    ran = (ndim, *shape) if ncomp is None else (nc, ndim, *shape)
    A = np.zeros((int(np.prod(ran)), int(np.prod(dom))))
    for k in range(nc):
        for a in range(ndim):
            for c in itertools.product(*map(range, shape)):
                f = _face(c, a, mask, periodic, one_sided)
                if f is None:
                    continue
                lo, hi = f
                row = (a, *c) if ncomp is None else (k, a, *c)
                col_lo = lo if ncomp is None else (k, *lo)
                col_hi = hi if ncomp is None else (k, *hi)
                r = np.ravel_multi_index(row, ran)
                A[r, np.ravel_multi_index(col_hi, dom)] += 1.0 / spacing[a]
                A[r, np.ravel_multi_index(col_lo, dom)] -= 1.0 / spacing[a]
    return A


def symmetric_gradient_matrix(mask, periodic, spacing):
    """Dense ``D``: rows ``(a, b, *c)``, columns ``(k, *c)``.

    ``D_ab = ½(∂_b u_a + ∂_a u_b)`` from one-sided face derivatives, kept only when cell ``c``
    has a derivative along both ``a`` and ``b``.
    """
    shape = mask.shape
    ndim = mask.ndim
    dom = (ndim, *shape)
    ran = (ndim, ndim, *shape)
    A = np.zeros((int(np.prod(ran)), int(np.prod(dom))))
    for c in itertools.product(*map(range, shape)):
        faces = [_face(c, a, mask, periodic, True) for a in range(ndim)]
        for a in range(ndim):
            for b in range(ndim):
                if faces[a] is None or faces[b] is None:
                    continue
                r = np.ravel_multi_index((a, b, *c), ran)
                # ½ ∂_b u_a  +  ½ ∂_a u_b
                for comp, axis in ((a, b), (b, a)):
                    lo, hi = faces[axis]
                    A[r, np.ravel_multi_index((comp, *hi), dom)] += 0.5 / spacing[axis]
                    A[r, np.ravel_multi_index((comp, *lo), dom)] -= 0.5 / spacing[axis]
    return A


def dense(op):
    """Dense matrix of any operator, column by column."""
    n = int(np.prod(op.domain_shape))
    cols = []
    for j in range(n):
        e = np.zeros(n)
        e[j] = 1.0
        cols.append(np.ravel(op.apply(e.reshape(op.domain_shape))))
    return np.array(cols).T if cols else np.zeros((int(np.prod(op.range_shape)), 0))


def wall_trace_matrix(mask, periodic, ncomp):
    """Dense wall trace: rows ``(s, k, *c)`` (``s = 2a`` the + face, ``2a+1`` the − face along
    ``a``), 1 where that face of inside cell ``c`` is a wall (no inside neighbour across it,
    or a non-periodic array edge)."""
    shape = mask.shape
    ndim = mask.ndim
    dom = (ncomp, *shape)
    ran = (2 * ndim, ncomp, *shape)
    A = np.zeros((int(np.prod(ran)), int(np.prod(dom))))
    for c in itertools.product(*map(range, shape)):
        if not mask[c]:
            continue
        for a in range(ndim):
            for s, step in ((2 * a, 1), (2 * a + 1, -1)):
                nb = _neighbour(c, a, step, shape, periodic)
                if nb is not None and mask[nb]:
                    continue
                for k in range(ncomp):
                    A[
                        np.ravel_multi_index((s, k, *c), ran), np.ravel_multi_index((k, *c), dom)
                    ] = 1
    return A
