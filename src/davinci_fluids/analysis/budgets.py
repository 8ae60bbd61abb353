"""Discrete momentum and energy budgets of the implicit channel step.

For one step from v to u with data w = v + impulse/m and friction impulses s (faces 0..N):

Momentum (friction between cells is internal, so only walls and forcing change it)::

    Σ m u − Σ m v = Σ impulse + (s_N − s_0)

Energy (exact identity of implicit Euler; THEORY.md §3 "Energy balance")::

    ½Σ m u² − ½Σ m v² = Σ u·impulse + (V_R s_N − V_L s_0)
                        − [Σ_f c_f|Δu| + c_L|u_0 − V_L| + c_R|u_{N−1} − V_R|]
                        − ½ Σ m (u − v)²

The bracket is the Coulomb dissipation (never negative); the last term is the numerical
dissipation of implicit Euler (never negative, O(Δt) per unit time).  Tests hold both identities
to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

#: name -> (long name, units) for the budget time series written to result.nc
BUDGET_VARIABLES = {
    "momentum": ("total momentum per unit area ∫ρv dx", "kg m-1 s-1"),
    "kinetic_energy": ("kinetic energy per unit area ∫½ρv² dx", "J m-2"),
    "impulse_forcing": ("cumulative impulse of gravity and body force", "kg m-1 s-1"),
    "impulse_walls": ("cumulative impulse of wall friction", "kg m-1 s-1"),
    "work_forcing": ("cumulative work of gravity and body force", "J m-2"),
    "work_walls": ("cumulative work of moving walls", "J m-2"),
    "dissipation_friction": ("cumulative Coulomb friction dissipation", "J m-2"),
    "dissipation_numerical": ("cumulative numerical dissipation of implicit Euler", "J m-2"),
}

#: the same series for a duct, per unit length of duct (integrals over the cross-section)
BUDGET_VARIABLES_2D = {
    "momentum": ("total momentum per unit length ∫ρv dA", "kg s-1"),
    "kinetic_energy": ("kinetic energy per unit length ∫½ρv² dA", "J m-1"),
    "impulse_forcing": ("cumulative impulse of gravity and body force", "kg s-1"),
    "impulse_walls": ("cumulative impulse of wall friction", "kg s-1"),
    "work_forcing": ("cumulative work of gravity and body force", "J m-1"),
    "work_walls": ("cumulative work of moving walls", "J m-1"),
    "dissipation_friction": ("cumulative Coulomb friction dissipation", "J m-1"),
    "dissipation_numerical": ("cumulative numerical dissipation of implicit Euler", "J m-1"),
}


@dataclass
class Budget:
    """Cumulative budget terms since t = 0 (per unit area of the channel's cross-section)."""

    momentum: float = 0.0
    kinetic_energy: float = 0.0
    impulse_forcing: float = 0.0
    impulse_walls: float = 0.0
    work_forcing: float = 0.0
    work_walls: float = 0.0
    dissipation_friction: float = 0.0
    dissipation_numerical: float = 0.0

    @classmethod
    def initial(cls, velocity: np.ndarray, mass: np.ndarray) -> Budget:
        """Budget at t = 0: only the state terms."""
        return cls(
            momentum=float(np.sum(mass * velocity)),
            kinetic_energy=float(0.5 * np.sum(mass * velocity**2)),
        )

    def as_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def add_step(
        self,
        before: np.ndarray,
        after: np.ndarray,
        mass: np.ndarray,
        impulse: np.ndarray,
        flux: np.ndarray,
        wall_velocity: tuple[float, float],
        periodic: bool,
    ) -> None:
        """Accumulate one implicit step (see module docstring for the identities)."""
        self.momentum = float(np.sum(mass * after))
        self.kinetic_energy = float(0.5 * np.sum(mass * after**2))
        self.impulse_forcing += float(np.sum(impulse))
        self.work_forcing += float(np.sum(after * impulse))
        # Dissipation from the Coulomb law s·jump on every face; by complementarity this is
        # Δt·capacity·|jump|, a sum of non-negative terms.
        jumps = np.diff(after)
        dissipation = float(np.sum(flux[1:-1] * jumps))
        if periodic:
            dissipation += float(flux[0] * (after[0] - after[-1]))
        else:
            v_left, v_right = wall_velocity
            dissipation += float(flux[0] * (after[0] - v_left) + flux[-1] * (v_right - after[-1]))
            self.impulse_walls += float(flux[-1] - flux[0])
            self.work_walls += float(v_right * flux[-1] - v_left * flux[0])
        self.dissipation_friction += dissipation
        self.dissipation_numerical += float(0.5 * np.sum(mass * (after - before) ** 2))

    def add_step_terms(
        self,
        after: np.ndarray,
        mass: np.ndarray,
        impulse: np.ndarray,
        *,
        wall_impulse: float,
        wall_work: float,
        dissipation: float,
        numerical: float,
    ) -> None:
        """Accumulate one step whose wall and friction terms the solver computed (the duct).

        Same identities as :meth:`add_step`; the duct solver evaluates the wall impulse
        Σ(−q_wall), the wall work V_w·(wall impulse) and the Coulomb dissipation
        ⟨K u − b, q⟩ from the dual of its step (:mod:`davinci_fluids.solvers.duct`).
        """
        self.momentum = float(np.sum(mass * after))
        self.kinetic_energy = float(0.5 * np.sum(mass * after**2))
        self.impulse_forcing += float(np.sum(impulse))
        self.work_forcing += float(np.sum(after * impulse))
        self.impulse_walls += float(wall_impulse)
        self.work_walls += float(wall_work)
        self.dissipation_friction += float(dissipation)
        self.dissipation_numerical += float(numerical)


def momentum_residual(budget: Budget, initial: Budget) -> float:
    """(P − P₀) − (impulse of forcing + walls); zero up to round-off."""
    return budget.momentum - initial.momentum - budget.impulse_forcing - budget.impulse_walls


def energy_residual(budget: Budget, initial: Budget) -> float:
    """(E − E₀) − (work − Coulomb dissipation − numerical dissipation); zero up to round-off."""
    return (
        budget.kinetic_energy
        - initial.kinetic_energy
        - budget.work_forcing
        - budget.work_walls
        + budget.dissipation_friction
        + budget.dissipation_numerical
    )
