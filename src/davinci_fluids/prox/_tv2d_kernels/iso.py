"""Fused kernels of the 2D TV prox for the ``"iso"`` scheme (the benchmark's problem).

One pass per FISTA iteration: :func:`_iso_step` (dual step of each row, then at once the new
primal of that row; see the comment above :func:`_iso_cell`), driven by :func:`_fista_iso`,
with :func:`_iso_gap` and :func:`_iso_primal`.  Same conventions as :mod:`.upwind` (zero
entries off interior faces, row spans).

Readable twin: :mod:`davinci_fluids.prox._tv2d_reference` (``fista_step``, ``gap_terms``,
``apply_KT``).  The ``_iso_step``/``_iso_primal``/``_iso_gap``/``_fista_iso`` functions are
compiled by :mod:`.builds` (``iso_step`` …, ``fista_iso``).  Conventions:
:mod:`davinci_fluids.prox._tv2d_kernels`.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange, uint64

from davinci_fluids.prox._tv2d_kernels.common import _FAST


# One pass per iteration.  The iso groups use forward differences only, so the dual step of
# row i reads the primal on rows i and i + 1, and the adjoint of row i reads the dual on rows
# i − 1 and i: a pass over the rows can take the dual step of row i and then at once the new
# primal u(q⁺) of row i (its rows i − 1, i of q⁺ are done, and row i + 1 of the old primal
# is still untouched).  The extrapolated primal is never stored: with ``ua = u(q)`` and
# ``ub = u(q_old)`` (u is affine in q), ``u(y) = ua + β(ua − ub)`` is formed on the fly, and
# u(q⁺) is written over ``ub``, so β is needed only at the start of a pass, when it is known.
# The rows are cut into chunks ``chunks[c] ≤ i < chunks[c + 1]`` (one chunk for the serial
# build, several for the threaded one): the first row of each chunk is updated after all the
# dual steps, since its u is read by the previous chunk and its update needs that chunk's q⁺.
@njit(cache=True, inline="always")
def _iso_cell(ua, ub, q, qo, radius, fx, fy, beta, tau, i, j, ip, jp):
    """Dual step of one cell (iso); writes q⁺ over ``qo``, returns its restart term."""
    c = ua[i, j] + beta * (ua[i, j] - ub[i, j])
    g0 = (ua[ip, j] + beta * (ua[ip, j] - ub[ip, j]) - c) * fx[i, j]
    g1 = (ua[i, jp] + beta * (ua[i, jp] - ub[i, jp]) - c) * fy[i, j]
    a0 = q[0, i, j]
    a1 = q[1, i, j]
    y0 = a0 + beta * (a0 - qo[0, i, j])
    y1 = a1 + beta * (a1 - qo[1, i, j])
    v0 = y0 + tau * g0
    v1 = y1 + tau * g1
    nrm = np.sqrt(v0 * v0 + v1 * v1)
    r = radius[i, j]
    if nrm > r:
        v0 *= r / nrm
        v1 *= r / nrm
    qo[0, i, j] = v0
    qo[1, i, j] = v1
    return (y0 - v0) * (v0 - a0) + (y1 - v1) * (v1 - a1)


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _iso_ascent_row(ua, ub, q, qo, radius, fx, fy, beta, tau, i, ip, j0, j1):
    """:func:`_iso_cell` over the cells j0 ≤ j < j1 of row ``i`` (j1 ≤ n1 − 1)."""
    ii, iip = uint64(i), uint64(ip)
    row = 0.0
    for jj in range(j0, j1):
        j, jp = uint64(jj), uint64(jj + 1)
        c = ua[ii, j] + beta * (ua[ii, j] - ub[ii, j])
        g0 = (ua[iip, j] + beta * (ua[iip, j] - ub[iip, j]) - c) * fx[ii, j]
        g1 = (ua[ii, jp] + beta * (ua[ii, jp] - ub[ii, jp]) - c) * fy[ii, j]
        a0 = q[0, ii, j]
        a1 = q[1, ii, j]
        y0 = a0 + beta * (a0 - qo[0, ii, j])
        y1 = a1 + beta * (a1 - qo[1, ii, j])
        v0 = y0 + tau * g0
        v1 = y1 + tau * g1
        nrm = np.sqrt(v0 * v0 + v1 * v1)
        r = radius[ii, j]
        # = 1 when nrm ≤ r, r/nrm otherwise, 0 when r = 0 (branch-free, so it vectorises)
        sc = r / max(max(nrm, r), 1e-300)
        v0 *= sc
        v1 *= sc
        qo[0, ii, j] = v0
        qo[1, ii, j] = v1
        row += (y0 - v0) * (v0 - a0) + (y1 - v1) * (v1 - a1)
    return row


@njit(cache=True, inline="always")
def _iso_ascent(ua, ub, q, qo, radius, fx, fy, beta, tau, walls, cw, vw, span, i):
    """Dual step (and wall entries) of the cells ``span[i, 0] ≤ j < span[i, 1]`` of row i."""
    n0, n1 = ua.shape
    lo, hi = span[i, 0], span[i, 1]
    ip = i + 1 if i + 1 < n0 else 0
    row = 0.0
    j1 = min(hi, n1 - 1)
    if j1 > lo:
        row += _iso_ascent_row(ua, ub, q, qo, radius, fx, fy, beta, tau, i, ip, lo, j1)
    if hi == n1:  # the last column: its north neighbour wraps around
        row += _iso_cell(ua, ub, q, qo, radius, fx, fy, beta, tau, i, n1 - 1, ip, 0)
    if walls:
        for j in range(lo, hi):
            d = ua[i, j] + beta * (ua[i, j] - ub[i, j]) - vw[i, j]
            for k in range(2, 6):
                a = q[k, i, j]
                y = a + beta * (a - qo[k, i, j])
                c = cw[k - 2, i, j]
                x = min(max(y + tau * d, -c), c)
                row += (y - x) * (x - a)
                qo[k, i, j] = x
    return row


@njit(cache=True, error_model="numpy")
def _iso_update_row(q, w, mass, u, walls, i, im, j0, j1):
    """``u = w − Kᵀq/m`` over the cells j0 ≤ j < j1 of row ``i`` (j0 ≥ 1)."""
    ii, iim = uint64(i), uint64(im)
    if walls:
        for jj in range(j0, j1):
            j, jm = uint64(jj), uint64(jj - 1)
            z = q[0, iim, j] + q[1, ii, jm] - q[0, ii, j] - q[1, ii, j]
            z += q[2, ii, j] + q[3, ii, j] + q[4, ii, j] + q[5, ii, j]
            u[ii, j] = w[ii, j] - z / mass[ii, j]
    else:
        for jj in range(j0, j1):
            j, jm = uint64(jj), uint64(jj - 1)
            z = q[0, iim, j] + q[1, ii, jm] - q[0, ii, j] - q[1, ii, j]
            u[ii, j] = w[ii, j] - z / mass[ii, j]


@njit(cache=True, inline="always")
def _iso_update(q, w, mass, u, walls, span, i):
    """``u = w − Kᵀq/m`` over the cells ``span[i, 0] ≤ j < span[i, 1]`` of row ``i``."""
    n0, n1 = u.shape
    lo, hi = span[i, 0], span[i, 1]
    if lo >= hi:
        return
    im = i - 1 if i > 0 else n0 - 1
    if lo == 0:  # the first column: its south neighbour wraps around
        z = q[0, im, 0] + q[1, i, n1 - 1] - q[0, i, 0] - q[1, i, 0]
        if walls:
            z += q[2, i, 0] + q[3, i, 0] + q[4, i, 0] + q[5, i, 0]
        u[i, 0] = w[i, 0] - z / mass[i, 0]
    j0 = max(lo, 1)
    if hi > j0:
        _iso_update_row(q, w, mass, u, walls, i, im, j0, hi)


def _iso_step(ua, ub, q, qo, w, mass, radius, fx, fy, walls, cw, vw, span, chunks, beta, tau):
    """One fused FISTA iteration of the iso scheme (twin: ``fista_step``); see above.

    ``ua = u(q)``, ``ub = u(qo)``.  Writes ``q⁺ = Π(y + τ(K u(y) − b))``, ``y = q + β(q −
    qo)``, over ``qo`` and ``u(q⁺)`` over ``ub``; returns the restart test ``<y − q⁺, q⁺ −
    q>``.  Cells outside the row spans are not visited (they keep q = 0 and u = 0).
    """
    nch = chunks.shape[0] - 1
    sums = np.zeros(nch)
    for c in prange(nch):
        row = 0.0
        for i in range(chunks[c], chunks[c + 1]):
            row += _iso_ascent(ua, ub, q, qo, radius, fx, fy, beta, tau, walls, cw, vw, span, i)
            if i > chunks[c]:
                _iso_update(qo, w, mass, ub, walls, span, i)
        sums[c] = row
    for c in prange(nch):
        _iso_update(qo, w, mass, ub, walls, span, chunks[c])
    return sums.sum()


def _iso_primal(q, w, mass, walls, span, u):
    """``u = u(q) = w − Kᵀq/m`` for iso (twin: ``apply_KT``); cells outside the spans untouched."""
    for i in prange(u.shape[0]):
        _iso_update(q, w, mass, u, walls, span, i)


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _iso_gap_row(u, w, mass, radius, fx, fy, q, i, ip, j0, j1):
    """Local-gap, TV and fidelity sums over the cells j0 ≤ j < j1 ≤ n1 − 1 of row i (no walls)."""
    ii, iip = uint64(i), uint64(ip)
    row_local = 0.0
    row_tv = 0.0
    row_fid = 0.0
    for jj in range(j0, j1):
        j, jp = uint64(jj), uint64(jj + 1)
        c = u[ii, j]
        g0 = (u[iip, j] - c) * fx[ii, j]
        g1 = (u[ii, jp] - c) * fy[ii, j]
        t = radius[ii, j] * np.sqrt(g0 * g0 + g1 * g1)
        dot = g0 * q[0, ii, j] + g1 * q[1, ii, j]
        row_local += max(t - dot, 0.0)
        row_tv += t
        e = c - w[ii, j]
        row_fid += 0.5 * mass[ii, j] * e * e
    return row_local, row_tv, row_fid


@njit(cache=True, inline="always")
def _iso_gap_cell(u, w, mass, radius, fx, fy, q, walls, cw, vw, i, j, ip, jp):
    c = u[i, j]
    g0 = (u[ip, j] - c) * fx[i, j]
    g1 = (u[i, jp] - c) * fy[i, j]
    t = radius[i, j] * np.sqrt(g0 * g0 + g1 * g1)
    dot = g0 * q[0, i, j] + g1 * q[1, i, j]
    if walls:
        d = c - vw[i, j]
        for k in range(4):
            t += cw[k, i, j] * abs(d)
            dot += d * q[2 + k, i, j]
    e = c - w[i, j]
    return max(t - dot, 0.0), t, 0.5 * mass[i, j] * e * e


def _iso_gap(u, w, mass, radius, fx, fy, q, walls, cw, vw, span):
    """``(Σ local gaps, TV(u), ½Σ m(u − w)²)`` for iso, face differences on the fly.

    Twin: ``gap_terms``.  Needs ``radius = 0`` and ``u = w`` outside the mask (cells outside
    the row spans are not visited).  With walls every cell goes through the scalar path.
    """
    n0, n1 = u.shape
    sums = np.zeros((n0, 3))
    for i in prange(n0):
        lo, hi = span[i, 0], span[i, 1]
        if lo >= hi:
            continue
        ip = i + 1 if i + 1 < n0 else 0
        a = 0.0
        b = 0.0
        c = 0.0
        j1 = lo if walls else min(hi, n1 - 1)  # [lo, j1) vectorised, [j1, hi) scalar
        if j1 > lo:
            x, y, z = _iso_gap_row(u, w, mass, radius, fx, fy, q, i, ip, lo, j1)
            a += x
            b += y
            c += z
        for j in range(max(j1, lo), hi):
            jp = j + 1 if j + 1 < n1 else 0
            x, y, z = _iso_gap_cell(u, w, mass, radius, fx, fy, q, walls, cw, vw, i, j, ip, jp)
            a += x
            b += y
            c += z
        sums[i, 0] = a
        sums[i, 1] = b
        sums[i, 2] = c
    return sums[:, 0].sum(), sums[:, 1].sum(), sums[:, 2].sum()


def _fista_iso(w, mass, radius, fx, fy, walls, cw, vw, span, chunks, q, qo, ua, ub, tau, t,
               beta, n_iter):  # fmt: skip
    """``n_iter`` FISTA steps with gradient restart, one fused pass each (:func:`_iso_step`).

    State: ``q`` (last iterate), ``qo`` (the one before), ``ua = u(q)``, ``ub = u(qo)``, ``t``
    and ``β`` for the next step.  Returns ``(t, beta, q, qo, ua, ub)`` with the buffers
    rotated.  Twin: ``solve_reference``'s loop body (``fista_step``).
    """
    for _ in range(n_iter):
        restart = iso_step_k(  # noqa: F821
            ua, ub, q, qo, w, mass, radius, fx, fy, walls, cw, vw, span, chunks, beta, tau
        )
        q, qo = qo, q
        ua, ub = ub, ua
        t_new = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
        t = 1.0 if restart > 0.0 else t_new
        beta = (t - 1.0) / (0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t)))
    return t, beta, q, qo, ua, ub
