"""Compiled kernels of the 2D TV prox (numba, ``cache=True``, ``parallel=True``).

Same arithmetic as the readable twins in :mod:`davinci_fluids.prox._tv2d_reference` (read that
module first for the grid, face and group conventions); tests hold each kernel equal to its
twin on random inputs.  Every kernel loops over rows with ``prange`` and over a row's cells
serially.  Each kernel exists in two builds (bottom of the module): serial, and
multi-threaded over the cores (``parallel=True``); ``tv2d`` uses the threaded build only on
large grids, where it pays off.

Neighbours wrap around the array edges: the east neighbour of row ``n0 − 1`` is row 0 and so
on.  The face masks decide whether the wrapped face exists: ``fx[n0 − 1, :]`` (``fy[:, n1 −
1]``) is set only for a periodic axis, so the same code serves walls and periodic boundaries.

Arrays: ``inside``, ``fx``, ``fy`` are ``uint8`` ``(n0, n1)`` (mask, interior x-/y-faces);
``radius``, ``mass``, ``w``, ``u``, ``z`` are float64 ``(n0, n1)``; the dual ``q`` is float64
``(ncomp [+ 4], n0, n1)`` with the wall entries (E, W, N, S) last when ``walls`` is set;
``ax``/``ay`` the face differences of the current primal (:func:`face_differences`);
``cw`` the ``(4, n0, n1)`` wall capacities and ``vw`` the wall velocity per cell.
Schemes: 0 ``"iso"``, 1 ``"sym4"``, 2 ``"upwind"``.

Three families:

* generic kernels (every scheme): :func:`face_differences`, :func:`dual_ascent`,
  :func:`adjoint`, :func:`gap_terms`, :func:`primal_from_dual`, driven by :func:`fista`;
* fused kernels for the default ``"upwind"`` scheme, two passes per FISTA iteration:
  :func:`upwind_ascent` (face differences of the extrapolated primal, dual step, projection
  and restart test in one pass) and :func:`upwind_update` (``Kᵀq``, the primal ``u(q)`` and
  the next extrapolated primal in one pass), driven by :func:`fista_upwind`;
  :func:`upwind_gap` is the fused gap evaluation.  Entries of ``q`` on non-interior faces
  are exactly 0 (the projection keeps them there), and ``radius`` is 0 outside the mask, so
  these loops need no mask tests; ``span`` (``(n0, 2)`` int64) limits each row to the column
  range holding its inside cells;
* fused kernels for ``"iso"`` (the benchmark's problem), one pass per FISTA iteration:
  :func:`iso_step` (dual step of each row, then at once the new primal of that row; see the
  comment above :func:`_iso_cell`), driven by :func:`fista_iso`, with :func:`iso_gap` and
  :func:`iso_primal`.  Same conventions (zero entries off interior faces, row spans).

:func:`label_regions` (union–find) labels the plug regions for the polish and
:func:`region_polish` builds a polish candidate from them (neither is threaded).
"""

from __future__ import annotations

import types

import numpy as np
from numba import njit, prange, uint64

ISO, SYM4, UPWIND = 0, 1, 2
SCHEME_CODE = {"iso": ISO, "sym4": SYM4, "upwind": UPWIND}
NCOMP = (2, 8, 4)


# --------------------------------------------------------------------------- generic kernels
def _face_differences(u, fx, fy, ax, ay):
    """``ax``/``ay``: differences on interior x-/y-faces, 0 elsewhere (twin: same name)."""
    n0, n1 = u.shape
    for i in prange(n0):
        ip = i + 1 if i + 1 < n0 else 0
        for j in range(n1):
            jp = j + 1 if j + 1 < n1 else 0
            ax[i, j] = u[ip, j] - u[i, j] if fx[i, j] else 0.0
            ay[i, j] = u[i, jp] - u[i, j] if fy[i, j] else 0.0


@njit(cache=True, inline="always")
def _entries(scheme, ax, ay, i, j, g):
    """Group entries of cell (i, j) into ``g`` (twin: ``groups``)."""
    n0, n1 = ax.shape
    a_e = ax[i, j]
    a_n = ay[i, j]
    a_w = ax[i - 1 if i > 0 else n0 - 1, j]
    a_s = ay[i, j - 1 if j > 0 else n1 - 1]
    if scheme == SYM4:
        g[0] = a_e
        g[1] = a_n
        g[2] = a_e
        g[3] = a_s
        g[4] = a_w
        g[5] = a_n
        g[6] = a_w
        g[7] = a_s
    elif scheme == ISO:
        g[0] = a_e
        g[1] = a_n
    else:
        g[0] = -a_e
        g[1] = a_w
        g[2] = -a_n
        g[3] = a_s


def _primal_from_dual(w, mass, inside, z, z_old, beta, out):
    """``out = w − (z + β(z − z_old))/m`` inside, 0 outside (twin: the ``u_y`` line)."""
    n0, n1 = w.shape
    for i in prange(n0):
        for j in range(n1):
            if inside[i, j]:
                zy = z[i, j] + beta * (z[i, j] - z_old[i, j])
                out[i, j] = w[i, j] - zy / mass[i, j]
            else:
                out[i, j] = 0.0


def _dual_ascent(scheme, ax, ay, u, inside, radius, q, q_old, beta, tau, walls, cw, vw):
    """``q_old ← Π(y + τ(K u − b))`` with ``y = q + β(q − q_old)``; returns ``<y − q⁺, q⁺ − q>``.

    ``ax``/``ay`` are the face differences of ``u`` (:func:`face_differences`).  Twin: the
    projection line of ``fista_step``.  The new dual is written over ``q_old`` (each entry is
    read before it is overwritten).  Entries on non-interior faces stay 0 if they start at 0.
    """
    n0, n1 = u.shape
    nc = NCOMP[scheme]
    rows = np.zeros(n0)
    for i in prange(n0):
        g = np.zeros(8)
        v = np.zeros(8)
        yv = np.zeros(8)
        row = 0.0
        for j in range(n1):
            if not inside[i, j]:
                continue
            r = radius[i, j]
            _entries(scheme, ax, ay, i, j, g)
            for k in range(nc):
                yv[k] = q[k, i, j] + beta * (q[k, i, j] - q_old[k, i, j])
                v[k] = yv[k] + tau * g[k]
            if scheme == UPWIND:
                ss = 0.0
                for k in range(4):
                    v[k] = max(v[k], 0.0)
                    ss += v[k] * v[k]
                nrm = np.sqrt(ss)
                if nrm > r:
                    for k in range(4):
                        v[k] *= r / nrm
            else:
                for k in range(0, nc, 2):
                    nrm = np.sqrt(v[k] * v[k] + v[k + 1] * v[k + 1])
                    if nrm > r:
                        v[k] *= r / nrm
                        v[k + 1] *= r / nrm
            for k in range(nc):
                row += (yv[k] - v[k]) * (v[k] - q[k, i, j])
                q_old[k, i, j] = v[k]
            if walls:
                d = u[i, j] - vw[i, j]
                for k in range(4):
                    kk = nc + k
                    y = q[kk, i, j] + beta * (q[kk, i, j] - q_old[kk, i, j])
                    c = cw[k, i, j]
                    x = min(max(y + tau * d, -c), c)
                    row += (y - x) * (x - q[kk, i, j])
                    q_old[kk, i, j] = x
        rows[i] = row
    return rows.sum()


def _adjoint(scheme, q, inside, fx, fy, walls, out):
    """``out = Kᵀ q`` (twin: ``apply_KT``): face fluxes as ``groups_adjoint``, then ``Dᵀ``."""
    n0, n1 = inside.shape
    nc = NCOMP[scheme]
    gx = np.zeros((n0, n1))
    gy = np.zeros((n0, n1))
    for i in prange(n0):
        ip = i + 1 if i + 1 < n0 else 0
        for j in range(n1):
            jp = j + 1 if j + 1 < n1 else 0
            if fx[i, j]:
                if scheme == ISO:
                    gx[i, j] = q[0, i, j]
                elif scheme == SYM4:
                    gx[i, j] = q[0, i, j] + q[2, i, j] + q[4, ip, j] + q[6, ip, j]
                else:
                    gx[i, j] = -q[0, i, j] + q[1, ip, j]
            if fy[i, j]:
                if scheme == ISO:
                    gy[i, j] = q[1, i, j]
                elif scheme == SYM4:
                    gy[i, j] = q[1, i, j] + q[5, i, j] + q[3, i, jp] + q[7, i, jp]
                else:
                    gy[i, j] = -q[2, i, j] + q[3, i, jp]
    for i in prange(n0):
        im = i - 1 if i > 0 else n0 - 1
        for j in range(n1):
            if not inside[i, j]:
                out[i, j] = 0.0
                continue
            jm = j - 1 if j > 0 else n1 - 1
            s = -gx[i, j] - gy[i, j] + gx[im, j] + gy[i, jm]
            if walls:
                for k in range(4):
                    s += q[nc + k, i, j]
            out[i, j] = s


def _gap_terms(scheme, ax, ay, u, w, mass, inside, radius, q, walls, cw, vw):
    """``(Σ local gaps, TV(u), ½Σ m(u − w)²)`` (twin: ``gap_terms``).

    ``ax``/``ay`` are the face differences of ``u``.  Local gaps are accumulated per cell as
    ``TV_cell − <g, q>``, each ≥ 0, so the sum has no cancellation between the primal and dual
    objectives.
    """
    n0, n1 = u.shape
    nc = NCOMP[scheme]
    sums = np.zeros((n0, 3))
    for i in prange(n0):
        g = np.zeros(8)
        row_local = 0.0
        row_tv = 0.0
        row_fid = 0.0
        for j in range(n1):
            if not inside[i, j]:
                continue
            _entries(scheme, ax, ay, i, j, g)
            if scheme == UPWIND:
                ss = 0.0
                for k in range(4):
                    if g[k] > 0.0:
                        ss += g[k] * g[k]
                t = radius[i, j] * np.sqrt(ss)
            else:
                t = 0.0
                for k in range(0, nc, 2):
                    t += np.sqrt(g[k] * g[k] + g[k + 1] * g[k + 1])
                t *= radius[i, j]
            dot = 0.0
            for k in range(nc):
                dot += g[k] * q[k, i, j]
            if walls:
                d = u[i, j] - vw[i, j]
                for k in range(4):
                    t += cw[k, i, j] * abs(d)
                    dot += d * q[nc + k, i, j]
            row_local += max(t - dot, 0.0)
            row_tv += t
            e = u[i, j] - w[i, j]
            row_fid += 0.5 * mass[i, j] * e * e
        sums[i, 0] = row_local
        sums[i, 1] = row_tv
        sums[i, 2] = row_fid
    return sums[:, 0].sum(), sums[:, 1].sum(), sums[:, 2].sum()


# ``_fista`` calls the kernels of its build through these names, bound by ``_build``.
# (Each build's copy of the function sees its own serial or parallel kernels.)
def _fista(scheme, w, mass, inside, fx, fy, radius, walls, cw, vw, q, q_old, z, z_old, u,
           ax, ay, tau, t, n_iter):  # fmt: skip
    """``n_iter`` FISTA steps with gradient restart (twin: ``solve_reference``'s loop body).

    Returns ``(t, q, q_old, z, z_old)``: the momentum parameter and the four buffers, rotated
    so that ``q``/``z = Kᵀq`` are the last iterate and ``q_old``/``z_old`` the one before.
    """
    for _ in range(n_iter):
        t_new = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
        beta = (t - 1.0) / t_new
        primal_from_dual_k(w, mass, inside, z, z_old, beta, u)  # noqa: F821
        face_differences_k(u, fx, fy, ax, ay)  # noqa: F821
        restart = dual_ascent_k(  # noqa: F821
            scheme, ax, ay, u, inside, radius, q, q_old, beta, tau, walls, cw, vw
        )
        q, q_old = q_old, q  # dual_ascent wrote the new iterate over q_old
        adjoint_k(scheme, q, inside, fx, fy, walls, z_old)  # noqa: F821
        z, z_old = z_old, z
        t = 1.0 if restart > 0.0 else t_new
    return t, q, q_old, z, z_old


# --------------------------------------------------------------------------- fused upwind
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
_FAST = {"reassoc", "contract"}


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


# --------------------------------------------------------------------------- fused iso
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


# Two builds of every kernel from the same source: serial (``prange`` runs as ``range``) and
# multi-threaded.  Threads pay off only on large grids (a parallel region costs 10–30 µs, and
# far more when the other core is busy); ``tv2d`` picks the build by grid size.  Each build is
# a copy of the Python function under its own name, so numba's on-disk cache keeps them apart.
def _copy(fn, suffix, **globals_):
    g = dict(fn.__globals__)
    g.update(globals_)
    out = types.FunctionType(fn.__code__, g, fn.__name__ + suffix, fn.__defaults__, fn.__closure__)
    out.__qualname__ = fn.__qualname__ + suffix
    out.__doc__ = fn.__doc__
    return out


def _build(parallel):
    sfx = "_par" if parallel else ""
    opts = dict(cache=True, parallel=parallel, fastmath=False, error_model="numpy")
    ks = {
        name: njit(**opts)(_copy(fn, sfx))
        for name, fn in (
            ("primal_from_dual", _primal_from_dual),
            ("dual_ascent", _dual_ascent),
            ("adjoint", _adjoint),
            ("gap_terms", _gap_terms),
            ("face_differences", _face_differences),
            ("upwind_ascent", _upwind_ascent),
            ("upwind_update", _upwind_update),
            ("upwind_gap", _upwind_gap),
            ("iso_step", _iso_step),
            ("iso_primal", _iso_primal),
            ("iso_gap", _iso_gap),
        )
    }
    ks["fista"] = njit(cache=True)(
        _copy(
            _fista, sfx,
            primal_from_dual_k=ks["primal_from_dual"],
            dual_ascent_k=ks["dual_ascent"],
            adjoint_k=ks["adjoint"],
            face_differences_k=ks["face_differences"],
        )
    )  # fmt: skip
    ks["fista_upwind"] = njit(cache=True)(
        _copy(
            _fista_upwind, sfx,
            upwind_ascent_k=ks["upwind_ascent"],
            upwind_update_k=ks["upwind_update"],
        )
    )  # fmt: skip
    ks["fista_iso"] = njit(cache=True)(
        _copy(_fista_iso, sfx, iso_step_k=ks["iso_step"])
    )  # fmt: skip
    return types.SimpleNamespace(**ks)


SERIAL = _build(False)
PARALLEL = _build(True)
primal_from_dual = SERIAL.primal_from_dual
dual_ascent = SERIAL.dual_ascent
adjoint = SERIAL.adjoint
gap_terms = SERIAL.gap_terms
face_differences = SERIAL.face_differences
fista = SERIAL.fista
upwind_ascent = SERIAL.upwind_ascent
upwind_update = SERIAL.upwind_update
upwind_gap = SERIAL.upwind_gap
fista_upwind = SERIAL.fista_upwind
iso_step = SERIAL.iso_step
iso_primal = SERIAL.iso_primal
iso_gap = SERIAL.iso_gap
fista_iso = SERIAL.fista_iso


# --------------------------------------------------------------------------- plug regions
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
