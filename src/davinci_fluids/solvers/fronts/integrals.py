"""Quadrature over the channel and over plugs: (PlugMass) and the momentum deficit.

Every sampling interval carries its own 5-point Gauss–Legendre integrals of ρ and of
ρ(v₀ − v_ref).  A plug ``[l, r]`` (extended coordinates, possibly wrapped) gets its mass
``M = ∫ₗʳ ρ dx`` (PlugMass) and ``∫ₗʳ ρ (v₀ − V) dx`` from the whole intervals it covers
plus a Gauss–Legendre rule on each partial interval at its ends.
"""

from __future__ import annotations

import math

import numpy as np

from .fields import _Fields
from .numerics import _GL_W, _GL_X
from .sampling import _Sampling


class _Integrals:
    """Interval integrals of ρ and ρ(v₀ − v_ref), their totals, and plug integrals.

    Attributes
    ----------
    I_rho, I_mom
        ∫ρ dx and ∫ρ(v₀ − v_ref) dx on each sampling interval.
    C_rho
        The running mass ∫ₐ^{node} ρ dx at each node.
    M_total, P_total
        ∫ₐᵇ ρ dx and ∫ₐᵇ ρ(v₀ − v_ref) dx (exactly rounded sums).
    """

    def __init__(self, f: _Fields, sampling: _Sampling) -> None:
        self.f = f
        self.nodes = sampling.nodes
        self.v_ref = sampling.v_ref
        self._build_cumulative()

    def _build_cumulative(self) -> None:
        """∫ρ dx and ∫ρ(v₀ − v_ref) dx on each sampling interval (Gauss–Legendre).

        The running mass serves the breaking check only: plug integrals are summed afresh
        over their own intervals (see :meth:`plug_integrals`), because a difference of two
        running sums carries the round-off of every term before them.
        """
        f = self.f
        x = self.nodes
        half = 0.5 * np.diff(x)
        mid = 0.5 * (x[1:] + x[:-1])
        pts = mid[:, None] + half[:, None] * _GL_X[None, :]
        v = f.v0(pts.ravel()).reshape(pts.shape)
        r = f.rho(pts.ravel()).reshape(pts.shape)
        self.I_rho = half * (r @ _GL_W)
        self.I_mom = half * ((r * (v - self.v_ref)) @ _GL_W)
        self.C_rho = np.r_[0.0, np.cumsum(self.I_rho)]
        self.M_total = math.fsum(self.I_rho)
        self.P_total = math.fsum(self.I_mom)

    def _locate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(period k, sampling interval j, base position xr) of extended positions x."""
        f = self.f
        nodes = self.nodes
        if f.periodic:
            k = np.floor((x - f.a) / f.length)
            xr = x - k * f.length
        else:
            k = np.zeros(x.shape)
            xr = np.clip(x, f.a, f.b)
        j = np.clip(np.searchsorted(nodes, xr, side="right") - 1, 0, nodes.size - 2)
        return k, j, xr

    def mass_to(self, x: np.ndarray) -> np.ndarray:
        """∫ₐˣ ρ dx at extended positions x (running sum plus a partial interval)."""
        f = self.f
        x = np.asarray(x, dtype=float)
        k, j, xr = self._locate(x)
        nodes = self.nodes
        half = 0.5 * (xr - nodes[j])
        pts = (nodes[j] + half)[:, None] + half[:, None] * _GL_X[None, :]
        r = f.rho(pts.ravel()).reshape(pts.shape)
        return k * self.M_total + self.C_rho[j] + half * (r @ _GL_W)

    def plug_integrals(self, l: np.ndarray, r: np.ndarray, V: np.ndarray):
        """(M, ∫ₗʳ ρ (v₀ − V) dx) for plugs [l, r] (extended coordinates).

        Whole sampling intervals use their stored Gauss–Legendre integrals (pairwise
        summed, with V subtracted interval by interval, so nothing large cancels); the two
        partial intervals at the ends get their own Gauss–Legendre rule.
        """
        f = self.f
        nodes = self.nodes
        nint = nodes.size - 1
        l = np.asarray(l, dtype=float)
        r = np.asarray(r, dtype=float)

        def locate(x):
            k, j, xr = self._locate(x)
            return (k * nint + j).astype(np.int64), j, xr

        Jl, jl, xl = locate(l)
        Jr, jr, xr = locate(r)
        same = Jl >= Jr
        b1 = np.where(same, r, l + (nodes[jl + 1] - xl))
        a2 = np.where(same, r, r - (xr - nodes[jr]))
        seg_a = np.concatenate([l, a2])
        seg_b = np.concatenate([b1, r])
        half = 0.5 * (seg_b - seg_a)
        pts = (seg_a + half)[:, None] + half[:, None] * _GL_X[None, :]
        v = f.v0(pts.ravel()).reshape(pts.shape)
        rho = f.rho(pts.ravel()).reshape(pts.shape)
        Vs = np.concatenate([V, V])
        part_r = half * (rho @ _GL_W)
        part_d = half * ((rho * (v - Vs[:, None])) @ _GL_W)
        n = l.size
        mass = part_r[:n] + part_r[n:]
        defi = part_d[:n] + part_d[n:]
        for i in range(n):
            if Jr[i] - Jl[i] < 2:
                continue
            js = np.arange(Jl[i] + 1, Jr[i]) % nint
            ir = self.I_rho[js]
            mass[i] += np.sum(ir)
            defi[i] += np.sum(self.I_mom[js] - (V[i] - self.v_ref) * ir)
        return mass, defi
