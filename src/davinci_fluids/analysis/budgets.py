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


def _series(per: str, integral: str, momentum: str, energy: str) -> dict[str, tuple[str, str]]:
    """The eight budget series with the units of one measure (impulses share the momentum's
    units, works and dissipations the energy's)."""
    return {
        "momentum": (f"total momentum{per} ∫ρv {integral}", momentum),
        "kinetic_energy": (f"kinetic energy{per} ∫½ρv² {integral}", energy),
        "impulse_forcing": ("cumulative impulse of gravity and body force", momentum),
        "impulse_walls": ("cumulative impulse of wall friction", momentum),
        "work_forcing": ("cumulative work of gravity and body force", energy),
        "work_walls": ("cumulative work of moving walls", energy),
        "dissipation_friction": ("cumulative Coulomb friction dissipation", energy),
        "dissipation_numerical": ("cumulative numerical dissipation of implicit Euler", energy),
    }


#: name -> (long name, units) for the budget time series of a channel (per unit area)
BUDGET_VARIABLES = _series(" per unit area", "dx", "kg m-1 s-1", "J m-2")
#: the same series for a duct or pipe, per unit length (integrals over the cross-section)
BUDGET_VARIABLES_2D = _series(" per unit length", "dA", "kg s-1", "J m-1")
#: the same series for a 3D body (integrals over the volume)
BUDGET_VARIABLES_3D = _series("", "dV", "kg m s-1", "J")

_BY_MEASURE = {
    "area": BUDGET_VARIABLES,
    "length": BUDGET_VARIABLES_2D,
    "volume": BUDGET_VARIABLES_3D,
}


def budget_variables(grid) -> dict[str, tuple[str, str]]:
    """Names, long names and units of the budget series for a grid: per unit area of a
    channel's cross-section, per unit length of a duct or pipe, or totals of a 3D body
    (the grid's :attr:`~davinci_fluids.grids.Grid.measure_per`)."""
    return _BY_MEASURE[grid.measure_per]


@dataclass(frozen=True)
class BudgetIncrement:
    """What one step adds to the cumulative budget terms (computed by the stepper, which
    alone knows where its impulses act; see :meth:`Budget.add`)."""

    impulse_forcing: float = 0.0
    work_forcing: float = 0.0
    impulse_walls: float = 0.0
    work_walls: float = 0.0
    dissipation_friction: float = 0.0
    dissipation_numerical: float = 0.0

    def __add__(self, other: BudgetIncrement) -> BudgetIncrement:
        return BudgetIncrement(
            *(getattr(self, f.name) + getattr(other, f.name) for f in fields(self))
        )


def channel_increment(
    before: np.ndarray,
    after: np.ndarray,
    mass: np.ndarray,
    impulse: np.ndarray,
    flux: np.ndarray,
    wall_velocity: tuple[float, float],
    periodic: bool,
) -> BudgetIncrement:
    """One implicit channel step's budget terms from its face impulses (module docstring).

    Dissipation is the Coulomb law s·jump on every face; by complementarity this is
    Δt·capacity·|jump|, a sum of non-negative terms.
    """
    jumps = np.diff(after)
    dissipation = float(np.sum(flux[1:-1] * jumps))
    impulse_walls = work_walls = 0.0
    if periodic:
        dissipation += float(flux[0] * (after[0] - after[-1]))
    else:
        v_left, v_right = wall_velocity
        dissipation += float(flux[0] * (after[0] - v_left) + flux[-1] * (v_right - after[-1]))
        impulse_walls = float(flux[-1] - flux[0])
        work_walls = float(v_right * flux[-1] - v_left * flux[0])
    return BudgetIncrement(
        impulse_forcing=float(np.sum(impulse)),
        work_forcing=float(np.sum(after * impulse)),
        impulse_walls=impulse_walls,
        work_walls=work_walls,
        dissipation_friction=dissipation,
        dissipation_numerical=float(0.5 * np.sum(mass * (after - before) ** 2)),
    )


@dataclass
class Budget:
    """Cumulative budget terms since t = 0 (per unit measure of the grid's missing axes:
    per unit area of a channel's cross-section, per unit length of a duct or pipe)."""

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

    def add(self, after: np.ndarray, mass: np.ndarray, increment: BudgetIncrement) -> None:
        """Accumulate one step: the state terms from ``after``, the rest from ``increment``."""
        self.momentum = float(np.sum(mass * after))
        self.kinetic_energy = float(0.5 * np.sum(mass * after**2))
        for f in fields(increment):
            setattr(self, f.name, getattr(self, f.name) + float(getattr(increment, f.name)))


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
