"""The stepper protocol: what the time loop may ask of any solver, and what a step reports.

The loop (:class:`davinci_fluids.simulation.Simulation`) is typed on :class:`Stepper` alone and
imports no concrete solver.  A step returns a :class:`StepReport`: the new state, the terms the
step applied (each with its location and units, so that trackers and outputs need no knowledge
of the solver), and, for an iterative step, its :class:`Certificate`.

Splitting (PyClaw's source-term hook): :class:`SplitStepper` composes steppers that act on the
same state, in Godunov (A then B) or Strang (A/2, B, A/2) order.  The plane's transport,
pressure and friction steps are meant to be composed this way.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from davinci_fluids.analysis.budgets import BudgetIncrement
from davinci_fluids.fields import FieldSpec, State
from davinci_fluids.grids import Grid

#: where a step term lives: per cell, per face of an axis, per wall face, or one number
LOCATIONS = ("cells", "faces", "walls", "total")


@dataclass(frozen=True)
class Term:
    """One term a step applied, with what it takes to write it out.

    Parameters
    ----------
    values
        The impulse (or work) of the step: an array on ``location`` or a number.
    location
        One of :data:`LOCATIONS`; ``"faces"`` arrays have one more entry along their axis.
    units
        UDUNITS string of ``values`` (an impulse of the step, not a rate).
    long_name
        Description for outputs.
    """

    values: np.ndarray | float
    location: str
    units: str
    long_name: str

    def __post_init__(self) -> None:
        if self.location not in LOCATIONS:
            raise ValueError(f"location must be one of {LOCATIONS}, got {self.location!r}")


@dataclass(frozen=True)
class Certificate:
    """What an iterative step proves about its answer.

    Attributes
    ----------
    gap
        Certified relative duality gap (P − D)/|P| of the step's convex problem.
    gap_abs
        Absolute gap [J per unit of the grid's measure]; bounds ½‖u − u*‖²_M.
    iterations
        Iterations of the solve.
    polished
        Whether plugs were made exactly uniform (and re-certified).
    residual
        Outer fixed-point residual, for steps that iterate convex problems (NaN otherwise).
    """

    gap: float
    gap_abs: float
    iterations: int
    polished: bool = True
    residual: float = float("nan")

    def as_row(self, t: float) -> tuple[float, float, int, float, int]:
        """(t, gap, iterations, gap_abs, polished): one row of the loop's step log."""
        return (float(t), float(self.gap), int(self.iterations), float(self.gap_abs),
                int(self.polished))  # fmt: skip


@runtime_checkable
class StepReport(Protocol):
    """What one step returns.  ``velocity`` is the new state (a bare array for one-field
    steppers, else a :class:`~davinci_fluids.fields.State`)."""

    @property
    def velocity(self) -> np.ndarray | State: ...

    @property
    def terms(self) -> Mapping[str, Term]: ...

    @property
    def certificate(self) -> Certificate | None: ...


@runtime_checkable
class Stepper(Protocol):
    """A solver the time loop can drive.

    Attributes
    ----------
    name
        Registry name (``"grid"``, ``"duct"``); written as the Dataset's ``method``.
    grid
        The :class:`~davinci_fluids.grids.Grid` the state lives on.
    fields
        The state's fields, in order.
    mass
        Mass of each cell (for budgets), array of ``grid.shape``.
    """

    name: str
    grid: Grid
    fields: tuple[FieldSpec, ...]
    mass: np.ndarray

    def initial_velocity(self, spec: Any) -> np.ndarray | State:
        """The state at t = 0 from a number, an expression, a callable or an array."""
        ...

    def step(self, velocity: np.ndarray | State, t: float, dt: float) -> StepReport:
        """Advance from t to t + dt."""
        ...

    def blank_terms(self) -> dict[str, np.ndarray]:
        """The snapshot record of t = 0 for every array term (NaN: no step has acted)."""
        ...

    def budget_increment(
        self, before: np.ndarray | State, report: StepReport, t_new: float
    ) -> BudgetIncrement:
        """The step's contributions to the cumulative momentum and energy budgets."""
        ...

    def get_state(self) -> Any:
        """What a checkpoint must keep between steps (e.g. a warm-start dual), or None."""
        ...

    def set_state(self, state: Any) -> None:
        """Restore :meth:`get_state`'s value on resume."""
        ...

    def settings(self) -> dict[str, Any]:
        """Solver settings for provenance (plain, JSON-serialisable values)."""
        ...


@dataclass(frozen=True)
class SplitReport:
    """The report of a split step: the last substep's state, the terms of every substep
    (summed where two substeps report the same term), and the worst certificate."""

    velocity: np.ndarray | State
    terms: Mapping[str, Term] = field(default_factory=dict)
    certificate: Certificate | None = None
    substeps: tuple[StepReport, ...] = ()


def _worst(certs: Sequence[Certificate | None]) -> Certificate | None:
    real = [c for c in certs if c is not None]
    if not real:
        return None
    return Certificate(
        gap=max(c.gap for c in real),
        gap_abs=sum(c.gap_abs for c in real),
        iterations=sum(c.iterations for c in real),
        polished=all(c.polished for c in real),
        residual=max((c.residual for c in real), default=float("nan")),
    )


class SplitStepper:
    """Operator splitting of steppers that share one state (Godunov or Strang).

    Parameters
    ----------
    parts
        The steppers, applied in order (their ``grid`` and ``fields`` must agree; the first
        one's ``mass``, ``initial_velocity`` and budget conventions are used).
    scheme
        ``"godunov"``: each part once with the full Δt (first order);
        ``"strang"``: two parts as A(Δt/2) B(Δt) A(Δt/2) (second order for smooth parts).

    Notes
    -----
    Budget increments are the sum of the substeps' increments, each computed from the state
    that substep started from, so the budget identities of every part hold for the whole step.
    """

    name = "split"

    def __init__(self, parts: Sequence[Stepper], scheme: str = "godunov") -> None:
        if scheme not in ("godunov", "strang"):
            raise ValueError(f"scheme must be 'godunov' or 'strang', got {scheme!r}")
        if len(parts) < 2 or (scheme == "strang" and len(parts) != 2):
            raise ValueError("godunov splits two or more parts; strang splits exactly two")
        first = parts[0]
        for p in parts[1:]:
            if p.grid.shape != first.grid.shape or p.fields != first.fields:
                raise ValueError("split parts must share one grid shape and one set of fields")
        self.parts = tuple(parts)
        self.scheme = scheme
        self.grid = first.grid
        self.fields = first.fields
        self.mass = first.mass
        self._last: list[tuple[Stepper, np.ndarray | State, StepReport, float]] = []

    def _plan(self, t: float, dt: float) -> list[tuple[Stepper, float, float]]:
        if self.scheme == "godunov":
            return [(p, t, dt) for p in self.parts]
        a, b = self.parts
        return [(a, t, 0.5 * dt), (b, t, dt), (a, t + 0.5 * dt, 0.5 * dt)]

    def initial_velocity(self, spec: Any) -> np.ndarray | State:
        return self.parts[0].initial_velocity(spec)

    def step(self, velocity: np.ndarray | State, t: float, dt: float) -> SplitReport:
        reports = []
        self._last = []
        current = velocity
        for part, t0, h in self._plan(t, dt):
            report = part.step(current, t0, h)
            self._last.append((part, current, report, t0 + h))
            reports.append(report)
            current = report.velocity
        terms: dict[str, Term] = {}
        for report in reports:
            for name, term in report.terms.items():
                if name in terms:
                    old = terms[name]
                    terms[name] = Term(
                        old.values + term.values, old.location, old.units, old.long_name
                    )
                else:
                    terms[name] = term
        return SplitReport(
            current, terms, _worst([r.certificate for r in reports]), tuple(reports)
        )

    def blank_terms(self) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for part in self.parts:
            out.update(part.blank_terms())
        return out

    def budget_increment(
        self, before: np.ndarray | State, report: StepReport, t_new: float
    ) -> BudgetIncrement:
        del before, t_new  # each substep's own start state and end time are kept
        sub = getattr(report, "substeps", ())
        if len(sub) != len(self._last):
            raise RuntimeError("budget_increment must follow the step it accounts for")
        total = BudgetIncrement()
        for part, start, rep, t_end in self._last:
            total = total + part.budget_increment(start, rep, t_end)
        return total

    def get_state(self) -> list[Any]:
        return [p.get_state() for p in self.parts]

    def set_state(self, state: Any) -> None:
        for part, s in zip(self.parts, state or [None] * len(self.parts), strict=True):
            part.set_state(s)

    def settings(self) -> dict[str, Any]:
        return {
            "scheme": self.scheme,
            "parts": [{"name": p.name, **p.settings()} for p in self.parts],
        }


__all__ = [
    "LOCATIONS",
    "Certificate",
    "SplitReport",
    "SplitStepper",
    "StepReport",
    "Stepper",
    "Term",
]
