"""Fused kernels of the 2D TV prox for the default ``"upwind"`` scheme.

Two passes per FISTA iteration: :func:`_upwind_ascent` (face differences of the extrapolated
primal, dual step, projection and restart test in one pass) and :func:`_upwind_update`
(``Kᵀq``, the primal ``u(q)`` and the next extrapolated primal in one pass), driven by
:func:`_fista_upwind`; :func:`_upwind_gap` is the fused gap evaluation.  Entries of ``q`` on
non-interior faces are exactly 0 (the projection keeps them there), and ``radius`` is 0
outside the mask, so these loops need no mask tests; ``span`` (``(n0, 2)`` int64) limits each
row to the column range holding its inside cells.

Readable twin: :mod:`davinci_fluids.prox._tv2d_reference` (``fista_step``, ``gap_terms``,
``apply_KT``).  The ``_upwind_*``/``_fista_upwind`` functions are compiled by :mod:`.builds`
(``upwind_ascent`` …, ``fista_upwind``).  Conventions: :mod:`davinci_fluids.prox._tv2d_kernels`.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange, uint64

from davinci_fluids.prox._tv2d_kernels.common import _FAST


@njit(cache=True, inline="always")
def _up_entries(u, fx, fy, i, j, im, ip, jm, jp):
    """Upwind group entries ``u_c − u_d`` (d = E, W, N, S) of cell (i, j), 0 off interior faces."""
    uc = u[i, j]
    g0 = (uc - u[ip, j]) * fx[i, j]
    g1 = (uc - u[im, j]) * fx[im, j]
    g2 = (uc - u[i, jp]) * fy[i, j]
    g3 = (uc - u[i, jm]) * fy[i, jm]
    return g0, g1, g2, g3


@njit(cache=True, inline="always")
def _up_cell(uy, q, qo, radius, fx, fy, beta, tau, i, j, im, ip, jm, jp):
    """Dual step of one cell; writes q⁺ over ``qo``, returns its restart term."""
    g0, g1, g2, g3 = _up_entries(uy, fx, fy, i, j, im, ip, jm, jp)
    a0 = q[0, i, j]
    a1 = q[1, i, j]
    a2 = q[2, i, j]
    a3 = q[3, i, j]
    y0 = a0 + beta * (a0 - qo[0, i, j])
    y1 = a1 + beta * (a1 - qo[1, i, j])
    y2 = a2 + beta * (a2 - qo[2, i, j])
    y3 = a3 + beta * (a3 - qo[3, i, j])
    v0 = max(y0 + tau * g0, 0.0)
    v1 = max(y1 + tau * g1, 0.0)
    v2 = max(y2 + tau * g2, 0.0)
    v3 = max(y3 + tau * g3, 0.0)
    nrm = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2 + v3 * v3)
    r = radius[i, j]
    if nrm > r:
        sc = r / nrm
        v0 *= sc
        v1 *= sc
        v2 *= sc
        v3 *= sc
    qo[0, i, j] = v0
    qo[1, i, j] = v1
    qo[2, i, j] = v2
    qo[3, i, j] = v3
    return (
        (y0 - v0) * (v0 - a0)
        + (y1 - v1) * (v1 - a1)
        + (y2 - v2) * (v2 - a2)
        + (y3 - v3) * (v3 - a3)
    )


@njit(cache=True, inline="always")
def _wall_cell(uy, q, qo, cw, vw, beta, tau, i, j):
    d = uy[i, j] - vw[i, j]
    row = 0.0
    for k in range(4):
        a = q[4 + k, i, j]
        y = a + beta * (a - qo[4 + k, i, j])
        c = cw[k, i, j]
        x = min(max(y + tau * d, -c), c)
        row += (y - x) * (x - a)
        qo[4 + k, i, j] = x
    return row


# The hot loops run over one row's interior cells (j = 1 … n1 − 2) with unsigned indices (no
# negative-index wrap-around test), so that LLVM vectorises them (``reassoc`` lets it
# vectorise the restart sum); the two edge cells of a row, whose neighbours wrap around, go
# through the scalar cell functions.
@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _up_row(uy, q, qo, radius, fx, fy, beta, tau, i, im, ip, j0, j1):
    """:func:`_up_cell` over the cells j0 ≤ j < j1 of row ``i`` (1 ≤ j0, j1 ≤ n1 − 1)."""
    ii, iim, iip = uint64(i), uint64(im), uint64(ip)
    row = 0.0
    for jj in range(j0, j1):
        j, jm, jp = uint64(jj), uint64(jj - 1), uint64(jj + 1)
        c = uy[ii, j]
        g0 = (c - uy[iip, j]) * fx[ii, j]
        g1 = (c - uy[iim, j]) * fx[iim, j]
        g2 = (c - uy[ii, jp]) * fy[ii, j]
        g3 = (c - uy[ii, jm]) * fy[ii, jm]
        a0 = q[0, ii, j]
        a1 = q[1, ii, j]
        a2 = q[2, ii, j]
        a3 = q[3, ii, j]
        y0 = a0 + beta * (a0 - qo[0, ii, j])
        y1 = a1 + beta * (a1 - qo[1, ii, j])
        y2 = a2 + beta * (a2 - qo[2, ii, j])
        y3 = a3 + beta * (a3 - qo[3, ii, j])
        v0 = max(y0 + tau * g0, 0.0)
        v1 = max(y1 + tau * g1, 0.0)
        v2 = max(y2 + tau * g2, 0.0)
        v3 = max(y3 + tau * g3, 0.0)
        nrm = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2 + v3 * v3)
        r = radius[ii, j]
        # = 1 when nrm ≤ r, r/nrm otherwise, 0 when r = 0 (branch-free, so it vectorises)
        sc = r / max(max(nrm, r), 1e-300)
        v0 *= sc
        v1 *= sc
        v2 *= sc
        v3 *= sc
        qo[0, ii, j] = v0
        qo[1, ii, j] = v1
        qo[2, ii, j] = v2
        qo[3, ii, j] = v3
        row += (y0 - v0) * (v0 - a0) + (y1 - v1) * (v1 - a1)
        row += (y2 - v2) * (v2 - a2) + (y3 - v3) * (v3 - a3)
    return row


def _upwind_ascent(uy, q, qo, radius, fx, fy, beta, tau, walls, cw, vw, span):
    """Fused dual step of the upwind scheme (twin: the projection line of ``fista_step``).

    ``qo ← Π(y + τ(K uy − b))`` with ``y = q + β(q − qo)``, the face differences of ``uy``
    taken on the fly; returns the restart test ``<y − q⁺, q⁺ − q>``.  Only the cells
    ``span[i, 0] ≤ j < span[i, 1]`` of each row (which hold its inside cells) are visited;
    the others keep their zero entries.
    """
    n0, n1 = uy.shape
    rows = np.zeros(n0)
    for i in prange(n0):
        lo, hi = span[i, 0], span[i, 1]
        if lo >= hi:
            continue
        im = i - 1 if i > 0 else n0 - 1
        ip = i + 1 if i + 1 < n0 else 0
        row = 0.0
        if lo == 0:
            jp = 1 if n1 > 1 else 0
            row += _up_cell(uy, q, qo, radius, fx, fy, beta, tau, i, 0, im, ip, n1 - 1, jp)
        if hi == n1 and n1 > 1:
            row += _up_cell(uy, q, qo, radius, fx, fy, beta, tau, i, n1 - 1, im, ip, n1 - 2, 0)
        j0, j1 = max(lo, 1), min(hi, n1 - 1)
        if j1 > j0:
            row += _up_row(uy, q, qo, radius, fx, fy, beta, tau, i, im, ip, j0, j1)
        if walls:
            for j in range(lo, hi):
                row += _wall_cell(uy, q, qo, cw, vw, beta, tau, i, j)
        rows[i] = row
    return rows.sum()


@njit(cache=True, error_model="numpy")
def _update_row(q, w, mass, uq, uy, beta, walls, i, im, ip, j0, j1):
    """:func:`_update_cell` over the cells j0 ≤ j < j1 of row ``i`` (1 ≤ j0, j1 ≤ n1 − 1)."""
    ii, iim, iip = uint64(i), uint64(im), uint64(ip)
    if walls:
        for jj in range(j0, j1):
            j, jm, jp = uint64(jj), uint64(jj - 1), uint64(jj + 1)
            z = q[0, ii, j] + q[1, ii, j] + q[2, ii, j] + q[3, ii, j]
            z -= q[1, iip, j] + q[0, iim, j] + q[3, ii, jp] + q[2, ii, jm]
            z += q[4, ii, j] + q[5, ii, j] + q[6, ii, j] + q[7, ii, j]
            un = w[ii, j] - z / mass[ii, j]
            uy[ii, j] = un + beta * (un - uq[ii, j])
            uq[ii, j] = un
    else:
        for jj in range(j0, j1):
            j, jm, jp = uint64(jj), uint64(jj - 1), uint64(jj + 1)
            z = q[0, ii, j] + q[1, ii, j] + q[2, ii, j] + q[3, ii, j]
            z -= q[1, iip, j] + q[0, iim, j] + q[3, ii, jp] + q[2, ii, jm]
            un = w[ii, j] - z / mass[ii, j]
            uy[ii, j] = un + beta * (un - uq[ii, j])
            uq[ii, j] = un


@njit(cache=True, inline="always")
def _up_adjoint_cell(q, i, j, im, ip, jm, jp):
    """``(Kᵀq)_c`` for upwind: own entries minus the neighbours' entries pointing at c."""
    z = q[0, i, j] + q[1, i, j] + q[2, i, j] + q[3, i, j]
    z -= q[1, ip, j] + q[0, im, j] + q[3, i, jp] + q[2, i, jm]
    return z


@njit(cache=True, inline="always")
def _update_cell(q, w, mass, uq, uy, beta, walls, i, j, im, ip, jm, jp):
    z = _up_adjoint_cell(q, i, j, im, ip, jm, jp)
    if walls:
        z += q[4, i, j] + q[5, i, j] + q[6, i, j] + q[7, i, j]
    un = w[i, j] - z / mass[i, j]
    uy[i, j] = un + beta * (un - uq[i, j])
    uq[i, j] = un


def _upwind_update(q, w, mass, uq, uy, beta, walls, span):
    """``uq ← u(q) = w − Kᵀq/m`` and ``uy ← uq + β(uq − uq_before)`` (twin: ``u_y`` line).

    Entries on non-interior faces are 0 and ``w`` is 0 outside, so ``uq`` is 0 outside.  Only
    the cells ``span[i, 0] ≤ j < span[i, 1]`` are written (the others must hold 0).
    """
    n0, n1 = uq.shape
    for i in prange(n0):
        lo, hi = span[i, 0], span[i, 1]
        if lo >= hi:
            continue
        im = i - 1 if i > 0 else n0 - 1
        ip = i + 1 if i + 1 < n0 else 0
        if n1 <= 2:
            for j in range(lo, hi):
                jm = j - 1 if j > 0 else n1 - 1
                jp = j + 1 if j + 1 < n1 else 0
                _update_cell(q, w, mass, uq, uy, beta, walls, i, j, im, ip, jm, jp)
            continue
        if lo == 0:
            _update_cell(q, w, mass, uq, uy, beta, walls, i, 0, im, ip, n1 - 1, 1)
        if hi == n1:
            _update_cell(q, w, mass, uq, uy, beta, walls, i, n1 - 1, im, ip, n1 - 2, 0)
        j0, j1 = max(lo, 1), min(hi, n1 - 1)
        if j1 > j0:
            _update_row(q, w, mass, uq, uy, beta, walls, i, im, ip, j0, j1)


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _gap_row(u, w, mass, radius, fx, fy, q, i, im, ip, j0, j1):
    """Local-gap, TV and fidelity sums over the cells j0 ≤ j < j1 of row ``i`` (no walls)."""
    ii, iim, iip = uint64(i), uint64(im), uint64(ip)
    row_local = 0.0
    row_tv = 0.0
    row_fid = 0.0
    for jj in range(j0, j1):
        j, jm, jp = uint64(jj), uint64(jj - 1), uint64(jj + 1)
        c = u[ii, j]
        g0 = (c - u[iip, j]) * fx[ii, j]
        g1 = (c - u[iim, j]) * fx[iim, j]
        g2 = (c - u[ii, jp]) * fy[ii, j]
        g3 = (c - u[ii, jm]) * fy[ii, jm]
        p0 = max(g0, 0.0)
        p1 = max(g1, 0.0)
        p2 = max(g2, 0.0)
        p3 = max(g3, 0.0)
        t = radius[ii, j] * np.sqrt(p0 * p0 + p1 * p1 + p2 * p2 + p3 * p3)
        dot = g0 * q[0, ii, j] + g1 * q[1, ii, j] + g2 * q[2, ii, j] + g3 * q[3, ii, j]
        row_local += max(t - dot, 0.0)
        row_tv += t
        e = c - w[ii, j]
        row_fid += 0.5 * mass[ii, j] * e * e
    return row_local, row_tv, row_fid


@njit(cache=True, inline="always")
def _gap_cell(u, w, mass, radius, fx, fy, q, walls, cw, vw, i, j, im, ip, jm, jp):
    g0, g1, g2, g3 = _up_entries(u, fx, fy, i, j, im, ip, jm, jp)
    p0 = max(g0, 0.0)
    p1 = max(g1, 0.0)
    p2 = max(g2, 0.0)
    p3 = max(g3, 0.0)
    t = radius[i, j] * np.sqrt(p0 * p0 + p1 * p1 + p2 * p2 + p3 * p3)
    dot = g0 * q[0, i, j] + g1 * q[1, i, j] + g2 * q[2, i, j] + g3 * q[3, i, j]
    if walls:
        d = u[i, j] - vw[i, j]
        for k in range(4):
            t += cw[k, i, j] * abs(d)
            dot += d * q[4 + k, i, j]
    e = u[i, j] - w[i, j]
    return max(t - dot, 0.0), t, 0.5 * mass[i, j] * e * e


def _upwind_gap(u, w, mass, radius, fx, fy, q, walls, cw, vw, span):
    """``(Σ local gaps, TV(u), ½Σ m(u − w)²)`` for upwind, face differences on the fly.

    Twin: ``gap_terms``.  Needs ``radius = 0`` and ``u = w`` outside the mask (cells outside
    the row spans are not visited).  With walls every cell goes through the scalar path (the
    gap is evaluated every few iterations only).
    """
    n0, n1 = u.shape
    sums = np.zeros((n0, 3))
    for i in prange(n0):
        lo, hi = span[i, 0], span[i, 1]
        if lo >= hi:
            continue
        im = i - 1 if i > 0 else n0 - 1
        ip = i + 1 if i + 1 < n0 else 0
        a = 0.0
        b = 0.0
        c = 0.0
        rowwise = n1 > 2 and not walls
        j0, j1 = max(lo, 1), min(hi, n1 - 1)
        for j in range(lo, hi):
            if rowwise and j0 <= j < j1:
                continue
            jm = j - 1 if j > 0 else n1 - 1
            jp = j + 1 if j + 1 < n1 else 0
            x, y, z = _gap_cell(u, w, mass, radius, fx, fy, q, walls, cw, vw, i, j, im, ip,
                                jm, jp)  # fmt: skip
            a += x
            b += y
            c += z
        if rowwise and j1 > j0:
            x, y, z = _gap_row(u, w, mass, radius, fx, fy, q, i, im, ip, j0, j1)
            a += x
            b += y
            c += z
        sums[i, 0] = a
        sums[i, 1] = b
        sums[i, 2] = c
    return sums[:, 0].sum(), sums[:, 1].sum(), sums[:, 2].sum()


def _fista_upwind(w, mass, radius, fx, fy, walls, cw, vw, span, q, qo, uq, uy, tau, t, beta,
                  n_iter):  # fmt: skip
    """``n_iter`` FISTA steps with gradient restart, two fused passes each.

    State: ``q`` (last iterate), ``qo`` (the one before), ``uq = u(q)``, ``uy`` the primal of
    the extrapolated dual ``y = q + β(q − qo)``, ``t`` and ``β`` for the next step.  Returns
    ``(t, beta, q, qo)`` with the buffers rotated (``uq`` and ``uy`` are updated in place).
    Twin: ``solve_reference``'s loop body (``fista_step``).
    """
    for _ in range(n_iter):
        restart = upwind_ascent_k(  # noqa: F821
            uy, q, qo, radius, fx, fy, beta, tau, walls, cw, vw, span
        )
        q, qo = qo, q
        t_new = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
        t = 1.0 if restart > 0.0 else t_new
        beta = (t - 1.0) / (0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t)))
        upwind_update_k(q, w, mass, uq, uy, beta, walls, span)  # noqa: F821
    return t, beta, q, qo
