"""The fields of the model: v₀, ρ, the traction capacity c = γσ and κ = c'/ρ, at any point.

Point evaluation with the periodic wrap (or the clamp to [a, b] at free ends), and the
5-point derivatives of the smooth material fields that the outer flow needs:
``a = g + s κ`` with ``κ = c'/ρ`` (THEORY §3).
"""

from __future__ import annotations

import numpy as np

from davinci_fluids.domains.channel import Channel
from davinci_fluids.model.material import DaVinciMaterial, Forcing
from davinci_fluids.model.profiles import Profile

from .numerics import _FD, _OFFSETS


class _Fields:
    """Point evaluation of the initial velocity and the material fields."""

    def __init__(
        self, material: DaVinciMaterial, forcing: Forcing, channel: Channel, initial: Profile
    ) -> None:
        self.material = material
        self.initial = initial
        self.a = float(channel.a)
        self.b = float(channel.b)
        self.length = self.b - self.a
        self.periodic = bool(channel.periodic)
        self.gamma = float(material.friction)
        self.g = float(forcing.gravity)
        self.rho_uniform = bool(material.density.is_constant)  # type: ignore[union-attr]
        # c' = 0 when σ is uniform or there is no friction: then a(x) = g exactly.
        self.sigma_uniform = bool(material.normal_stress.is_constant) or self.gamma == 0  # type: ignore[union-attr]
        # σ and ρ are smooth: a wide 5-point step balances truncation and round-off.
        self.h_smooth = 1e-3 * self.length

    def wrap(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self.periodic:
            return self.a + np.mod(x - self.a, self.length)
        return np.clip(x, self.a, self.b)

    def v0(self, x) -> np.ndarray:
        return self.initial(x=self.wrap(x))

    def rho(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self.rho_uniform:
            return np.full(x.shape, float(self.material.density.spec))  # type: ignore[union-attr]
        return self.material.density_at(self.wrap(x))

    def traction(self, x) -> np.ndarray:
        """Coulomb traction capacity c = γσ_xx [Pa]."""
        x = np.asarray(x, dtype=float)
        if self.material.normal_stress.is_constant:  # type: ignore[union-attr]
            sigma = float(self.material.normal_stress.spec)  # type: ignore[union-attr]
            return np.full(x.shape, self.gamma * sigma)
        return self.gamma * self.material.normal_stress_at(self.wrap(x))

    def _shifts(self, x: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Stencil shifts that keep all five points inside [a, b] (free ends)."""
        if self.periodic:
            return np.zeros(x.shape, dtype=int)
        room_lo = np.floor((x - self.a) / h + 1e-9)
        room_hi = np.floor((self.b - x) / h + 1e-9)
        shift = np.where(room_lo < 2, 2 - room_lo, 0.0)
        shift = np.where(room_hi < 2, -(2 - room_hi), shift)
        return np.clip(shift, -2, 2).astype(int)

    def stencil(self, fun, x, h, shift=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value, first and second derivative of ``fun`` by 5-point (4th/3rd order) stencils."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        h = np.broadcast_to(np.asarray(h, dtype=float), x.shape)
        if shift is None:
            shift = self._shifts(x, h)
        shift = np.broadcast_to(np.asarray(shift, dtype=int), x.shape)
        pts = x[:, None] + h[:, None] * (_OFFSETS[None, :] + shift[:, None])
        vals = np.asarray(fun(pts.ravel()), dtype=float).reshape(pts.shape)
        w = _FD[shift + 2]  # (n, 3, 5)
        f0 = vals[np.arange(x.size), 2 - shift]
        f1 = np.einsum("nk,nk->n", w[:, 1], vals) / h
        f2 = np.einsum("nk,nk->n", w[:, 2], vals) / h**2
        return f0, f1, f2

    def kappa(self, x, derivative: bool = False):
        """κ = c'/ρ = γσ'/ρ [m s⁻²] (and κ' if asked), so that a = g + s κ."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        if self.sigma_uniform:
            zero = np.zeros(x.shape)
            return (zero, zero.copy()) if derivative else zero
        _, s1, s2 = self.stencil(self.traction, x, self.h_smooth)
        if derivative:
            if self.rho_uniform:
                r0, r1 = self.rho(x), np.zeros(x.shape)
            else:
                r0, r1, _ = self.stencil(self.rho, x, self.h_smooth)
            return s1 / r0, s2 / r0 - s1 * r1 / r0**2
        return s1 / self.rho(x)
