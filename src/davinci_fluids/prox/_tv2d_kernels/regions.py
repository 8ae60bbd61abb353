"""Plug-region kernels of the 2D TV prox: region labelling and the polish candidate.

:func:`label_regions` (union–find) labels the plug regions for the polish and
:func:`region_polish` builds a polish candidate from them (neither is threaded: one build,
compiled here).  Readable twins: ``label_regions`` and ``region_polish`` in
:mod:`davinci_fluids.prox._tv2d_reference`.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _find(parent, a):
    root = a
    while parent[root] != root:
        root = parent[root]
    while parent[a] != root:  # path compression
        nxt = parent[a]
        parent[a] = root
        a = nxt
    return root


@njit(cache=True, inline="always")
def _union(parent, a, b):
    ra = _find(parent, a)
    rb = _find(parent, b)
    if ra < rb:
        parent[rb] = ra
    elif rb < ra:
        parent[ra] = rb


@njit(cache=True)
def label_regions(u, inside, fx, fy, delta, labels):
    """Connected regions of inside cells joined by interior faces with ``|Δu| ≤ δ``.

    Writes ``labels`` (int64, ``-1`` outside) numbered 0, 1, … in the order of each region's
    first cell in C order; returns the number of regions.  Union–find with path
    compression.  Twin: ``_tv2d_reference.label_regions`` (scipy's connected components).
    """
    n0, n1 = u.shape
    parent = np.arange(n0 * n1)
    for i in range(n0):
        ip = i + 1 if i + 1 < n0 else 0
        for j in range(n1):
            jp = j + 1 if j + 1 < n1 else 0
            a = i * n1 + j
            if fx[i, j] and abs(u[ip, j] - u[i, j]) <= delta:
                _union(parent, a, ip * n1 + j)
            if fy[i, j] and abs(u[i, jp] - u[i, j]) <= delta:
                _union(parent, a, i * n1 + jp)
    dense = np.full(n0 * n1, -1, dtype=np.int64)
    k = 0
    for i in range(n0):
        for j in range(n1):
            if not inside[i, j]:
                labels[i, j] = -1
                continue
            r = _find(parent, i * n1 + j)
            if dense[r] < 0:
                dense[r] = k
                k += 1
            labels[i, j] = dense[r]
    return k


@njit(cache=True)
def region_polish(u, mass, inside, labels, k, walls, cw, vw, delta, cand):
    """One plug-polish candidate from the regions ``labels`` (``k`` of them).

    Writes ``cand``: each region of at least two cells at its mass-weighted mean (or, with
    walls, at the wall velocity V when all its wall faces move at V and the mean is within
    δ of V), every other cell at ``u``.  Returns ``(number of regions of ≥ 2 cells,
    ½‖cand − u‖²_M)``.  Twin: ``_tv2d_reference.region_polish``.
    """
    n0, n1 = u.shape
    count = np.zeros(k, dtype=np.int64)
    msum = np.zeros(k)
    mom = np.zeros(k)
    v_lo = np.full(k, np.inf)
    v_hi = np.full(k, -np.inf)
    for i in range(n0):
        for j in range(n1):
            if not inside[i, j]:
                continue
            lab = labels[i, j]
            count[lab] += 1
            msum[lab] += mass[i, j]
            mom[lab] += mass[i, j] * u[i, j]
            if walls and max(cw[0, i, j], cw[1, i, j], cw[2, i, j], cw[3, i, j]) > 0.0:
                v_lo[lab] = min(v_lo[lab], vw[i, j])
                v_hi[lab] = max(v_hi[lab], vw[i, j])
    value = mom / msum
    n_plugs = 0
    for lab in range(k):
        if count[lab] >= 2:
            n_plugs += 1
        if walls and v_lo[lab] == v_hi[lab] and abs(value[lab] - v_lo[lab]) <= delta:
            value[lab] = v_lo[lab]
    dq = 0.0
    for i in range(n0):
        for j in range(n1):
            if inside[i, j] and count[labels[i, j]] >= 2:
                c = value[labels[i, j]]
                d = c - u[i, j]
                dq += mass[i, j] * d * d
                cand[i, j] = c
            else:
                cand[i, j] = u[i, j]
    return n_plugs, 0.5 * dq
