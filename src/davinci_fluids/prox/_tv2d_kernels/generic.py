"""Generic kernels of the 2D TV prox, for every scheme (``"iso"``, ``"sym4"``, ``"upwind"``).

:func:`_face_differences`, :func:`_dual_ascent`, :func:`_adjoint`, :func:`_gap_terms`,
:func:`_primal_from_dual`, driven by :func:`_fista`.  Readable twins (same names unless
noted): :mod:`davinci_fluids.prox._tv2d_reference`.  These are plain Python functions;
:mod:`.builds` compiles their serial and threaded builds (``face_differences`` …, ``fista``).
Conventions: :mod:`davinci_fluids.prox._tv2d_kernels`.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from davinci_fluids.prox._tv2d_kernels.common import ISO, NCOMP, SYM4, UPWIND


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


# ``_fista`` calls the kernels of its build through these names, bound by ``_build``
# (:mod:`.builds`).  (Each build's copy of the function sees its own serial or parallel
# kernels.)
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
