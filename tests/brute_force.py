"""Brute-force references for the weighted 1D TV problem, independent of the taut string.

The objective is piecewise quadratic: fixing, for every face and wall, whether it is fused
(equal values) or carries a jump of a given sign makes it a quadratic with equality
constraints, solved in closed form block by block.  The true minimiser is the candidate of its
own pattern, so the minimum of the *true* objective over all candidates is the global minimum.
Exponential in N: only for small problems (N ≤ 7).
"""

from __future__ import annotations

import itertools

import numpy as np


def objective(u, w, m, face, left=None, right=None, periodic=None):
    """½Σm(u−w)² + Σ face|Δu| + wall terms (+ periodic face)."""
    val = 0.5 * np.sum(m * (u - w) ** 2) + np.sum(face * np.abs(np.diff(u)))
    if left is not None:
        val += left[0] * abs(u[0] - left[1])
    if right is not None:
        val += right[0] * abs(u[-1] - right[1])
    if periodic is not None:
        val += periodic * abs(u[0] - u[-1])
    return val


def brute_force_tv1d(w, m, face, left=None, right=None, periodic=None):
    """Global minimiser by enumeration of fused/jump patterns.

    ``left``/``right`` are ``(capacity, velocity)`` wall terms; ``periodic`` a face weight
    joining the last cell to the first.
    """
    w = np.asarray(w, float)
    m = np.asarray(m, float)
    n = w.size
    # edges: (i, j, weight) meaning weight*|u_j - u_i|; node -1/-2 are the walls
    edges = [(k - 1, k, face[k - 1]) for k in range(1, n)]
    if periodic is not None:
        edges.append((n - 1, 0, periodic))
    if left is not None:
        edges.append((-1, 0, left[0]))
    if right is not None:
        edges.append((n - 1, -2, right[0]))
    fixed = {-1: left[1] if left else None, -2: right[1] if right else None}
    best_u, best_val = None, np.inf
    for pattern in itertools.product((0, 1, -1), repeat=len(edges)):
        parent = list(range(n + 2))  # union-find; index n -> wall -1, n+1 -> wall -2

        def node(i):
            return i if i >= 0 else n + (-i - 1)

        def find(a, parent=parent):
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            return a

        for (i, j, _), state in zip(edges, pattern, strict=True):
            if state == 0:
                parent[find(node(i))] = find(node(j))
        # linear coefficient on each cell from signed jumps: weight*state*(u_j - u_i)
        lin = np.zeros(n)
        for (i, j, wt), state in zip(edges, pattern, strict=True):
            if state != 0:
                if j >= 0:
                    lin[j] += wt * state
                if i >= 0:
                    lin[i] -= wt * state
        roots = {}
        for c in range(n):
            roots.setdefault(find(c), []).append(c)
        u = np.empty(n)
        ok = True
        for r, cells in roots.items():
            wall_vals = [
                fixed[-1 - k] for k in range(2) if find(n + k) == r and fixed[-1 - k] is not None
            ]
            if wall_vals:
                if len(wall_vals) == 2 and wall_vals[0] != wall_vals[1]:
                    ok = False
                    break
                u[cells] = wall_vals[0]
            else:
                u[cells] = (np.sum(m[cells] * w[cells]) - np.sum(lin[cells])) / np.sum(m[cells])
        if not ok:
            continue
        val = objective(u, w, m, face, left, right, periodic)
        if val < best_val - 1e-15:
            best_val, best_u = val, u
    return best_u
