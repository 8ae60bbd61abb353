r"""The stored and potential energy of the new density, as a convex functional of the mass
moved by the implicit step.

The implicit step of the plane (docs/plane.md) minimises, over the new face velocities v,

    ½‖v − w‖²_M + G(Δt·D v) + Δt·F(v) + Δt·(walls),

where ``ρ^{n+1} = ρ^n − Δt·D v`` is (Continuity) in conservative form and

    G(y) = Σ_c A [W(ρ_c − y_c) − W(ρ_c) + (−y_c) φ_c],   φ = −g·x,

with ``W(ρ) = ρ e(ρ)`` the stored energy per volume of the equation of state (convex, +∞ at
ρ ≥ ρ_c and at ρ < 0) and φ the gravitational potential per mass.  ``G`` is the change of the
stored plus potential energy the step causes; its constant part is subtracted so that the
relative duality gap does not depend on where the origin of φ or of e lies.  Because ``G`` is
+∞ outside ``0 ≤ ρ^{n+1} < ρ_c``, the minimiser never reaches the maximal density: that is how
the congestion constraint of Maury's models holds here, with a stiff law instead of a hard
projection.

This module gives ``G`` the interface of a
:class:`~davinci_fluids.prox.operators.Functional`: its conjugate, the proximal map of the
conjugate and the Fenchel–Young gap, all per cell and in closed form given the equation of
state's ``solve_shifted`` (the one scalar monotone equation h(r) + k r = z).
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from davinci_fluids.prox.operators import Functional


class StoredEnergy(Functional):
    r"""``g(y) = G(y/α)`` with ``G`` as in the module docstring (``α`` balances the block).

    Parameters
    ----------
    eos
        The equation of state (:mod:`davinci_fluids.model.pressure`).
    density
        ρ^n per cell [kg m⁻³], flat.
    potential
        φ = −g·x per cell [J kg⁻¹], flat.
    area
        Cell area A [m²].
    scale
        α > 0: the operator block is ``α Δt D`` (so that its norm matches the other blocks).

    Notes
    -----
    With ``r = ρ − y`` (the new density) and ``p = −Q/A − φ`` for a dual ``Q``:

    - ``G*(Q) = ⟨Q + Aφ, ρ⟩ + Σ A [W(ρ) + W*(p)]``, finite for every Q (W is finite only on
      [0, ρ_c]);
    - ``prox_{σG*}(Y) = Y − σ(ρ − r)``, with ``r`` the root of ``h(r) + (σ/A) r =
      (σρ − Y)/A − φ`` (monotone; ``r ∈ [0, ρ_c)``), solved per cell by Newton's method from
      the cell's previous root (``EquationOfState.solve_shifted_from``);
    - Fenchel–Young: ``G(y) + G*(Q) − ⟨y, Q⟩ = Σ A [W(r) + W*(p) − r p] ≥ 0``, a sum of
      non-negative terms (0 where p = h(r), i.e. where Q is the pressure dual of y).
    """

    nonnegative = False
    barrier = True

    def __init__(self, eos, density, potential, area: float, scale: float = 1.0):
        self.eos = eos
        self.rho = np.asarray(density, dtype=np.float64).ravel()
        self.phi = np.asarray(potential, dtype=np.float64).ravel()
        self.area = float(area)
        self.scale = float(scale)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.w0 = eos.energy_density(self.rho)
        # the new density's t = ln(r/(ρ_c − r)) of the last proximal step per cell: the next
        # one starts its Newton iteration there (NaN: not yet, a cold start)
        self.t_state = np.full(self.rho.size, np.nan)

    # y is the scaled argument α·Δt·D v; Y = α Q'
    # the three values from the energy W(r) and the conjugate W*(p) of the pair, shared by
    # the separate methods and gap_terms (infinite energies outside [0, ρ_c) are values here,
    # not errors)
    def _value_from(self, w: np.ndarray, yy: np.ndarray) -> float:
        with np.errstate(over="ignore", invalid="ignore"):
            return float(np.sum(self.area * (w - self.w0 - yy * self.phi)))

    def _conjugate_from(self, Q: np.ndarray, w_conj: np.ndarray) -> float:
        with np.errstate(over="ignore", invalid="ignore"):
            return float(np.sum((Q + self.area * self.phi) * self.rho)
                         + self.area * np.sum(w_conj + self.w0))  # fmt: skip

    def _fenchel_young_from(self, w, w_conj, r, p) -> float:
        with np.errstate(over="ignore", invalid="ignore"):
            terms = w + w_conj - r * p
        if not np.all(np.isfinite(terms)):
            return np.inf
        return float(self.area * np.sum(np.maximum(terms, 0.0)))

    def _energy(self, r: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return self.eos.energy_density(r)

    def _energy_conjugate(self, p: np.ndarray) -> np.ndarray:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return self.eos.conjugate(p)

    def __call__(self, y):
        yy = np.asarray(y, dtype=np.float64).ravel() / self.scale
        return self._value_from(self._energy(self.rho - yy), yy)

    def new_density(self, y: np.ndarray) -> np.ndarray:
        """ρ^{n+1} = ρ^n − y for the scaled argument ``y`` (α Δt D v)."""
        return self.rho - np.asarray(y, dtype=np.float64).ravel() / self.scale

    def _p(self, Q: np.ndarray) -> np.ndarray:
        return -Q / self.area - self.phi

    def conjugate(self, q):
        Q = np.asarray(q, dtype=np.float64).ravel() * self.scale
        return self._conjugate_from(Q, self._energy_conjugate(self._p(Q)))

    def proxdual(self, y, tau):
        # prox of τ g*(q) with g*(q) = G*(α q): Q = prox_{τα² G*}(α y), q = Q/α
        a = self.scale
        Y = np.asarray(y, dtype=np.float64).ravel() * a
        sigma = tau * a * a
        z = (sigma * self.rho - Y) / self.area - self.phi
        # consecutive dual iterates are close: each cell starts from its previous answer
        r, t = self.eos.solve_shifted_from(z, sigma / self.area, self.t_state)
        self.t_state[:] = t
        Q = Y - sigma * (self.rho - r)
        return (Q / a).reshape(np.shape(y))

    def compiled_block(self, shape: tuple[int, ...]) -> tuple | None:
        """``("stored", law, ρ, φ, A, α, t_state)`` for the compiled dual loop
        (:mod:`davinci_fluids.solvers.plane._dual_kernel`); None for a law with no compiled
        twin (an ``expression`` law).  ``t_state`` is this object's own warm-start array: the
        compiled loop reads and updates it as :meth:`proxdual` does."""
        from davinci_fluids.model._pressure_kernel import law_parameters

        law = law_parameters(self.eos)
        if law is None or int(np.prod(shape)) != self.rho.size:
            return None
        return "stored", law, self.rho, self.phi, self.area, self.scale, self.t_state

    def _pair(self, y, q) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(y/α, α q, ρ − y/α, p(α q))``: the unscaled argument, dual, new density and
        enthalpy of the pair."""
        a = self.scale
        yy = np.asarray(y, dtype=np.float64).ravel() / a
        Q = np.asarray(q, dtype=np.float64).ravel() * a
        return yy, Q, self.rho - yy, self._p(Q)

    def fenchel_young(self, y, q):
        _, _, r, p = self._pair(y, q)
        return self._fenchel_young_from(self._energy(r), self._energy_conjugate(p), r, p)

    def gap_terms(self, y, q):
        """:meth:`__call__`, :meth:`conjugate`, :meth:`fenchel_young` and the sensitivity to
        ``|y|`` with the energy ``W(ρ − y)`` and the conjugate ``W*(p)`` evaluated once each
        (the separate calls evaluate each twice): the same operations, the same numbers."""
        yy, Q, r, p = self._pair(y, q)
        w, w_conj = self._energy(r), self._energy_conjugate(p)
        return (self._value_from(w, yy), self._conjugate_from(Q, w_conj),
                self._fenchel_young_from(w, w_conj, r, p),
                self.sensitivity(np.abs(np.asarray(y, dtype=np.float64))))  # fmt: skip

    def project(self, q):
        return np.asarray(q, dtype=np.float64)  # G* is finite everywhere

    @cached_property
    def _sensitivity_weights(self) -> tuple[np.ndarray, np.ndarray]:
        # |h(ρ)| + |φ| and |W(ρ)| per cell: fixed for the step, so computed once
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            h = np.abs(self.eos.enthalpy(np.clip(self.rho, 1e-300, None)))
        h = np.where(np.isfinite(h), h, 0.0)
        w = np.where(np.isfinite(self.w0), np.abs(self.w0), 0.0)
        return h + np.abs(self.phi), w

    def sensitivity(self, z):
        # |ΔG| ≤ Σ A (|h(ρ)| + |φ|) |δy| to first order, plus the round-off of W itself
        zz = np.asarray(z, dtype=np.float64).ravel() / self.scale
        slope, w = self._sensitivity_weights
        return float(self.area * np.sum(slope * zz + w))

    def rescaled(self, scale_exp, alpha_exp):  # pragma: no cover - the plane uses rescale=False
        raise NotImplementedError("the plane's implicit step is solved without rescaling")

    def __repr__(self):
        return f"StoredEnergy({self.eos!r}, {self.rho.size} cells)"


__all__ = ["StoredEnergy"]
