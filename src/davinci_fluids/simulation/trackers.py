"""Diagnostics as trackers (after py-pde): ``initialize`` at t = 0, ``handle`` after the steps
their schedule picks, ``finalize`` into Dataset variables.

A tracker keeps its data in a *record* that the loop stores in ``LoopState.records`` under the
tracker's name, so checkpoints carry it and a resumed run continues it bitwise.  Trackers
read the stepper only through the protocol (:mod:`davinci_fluids.solvers.base`): the state, the
terms of each step report with their locations, and the certificate.

The default trackers of every run:

- :class:`SnapshotTracker`: the state and the array terms of the step that ended at each
  output time;
- :class:`BudgetTracker`: the cumulative momentum and energy budgets (THEORY.md §3, "Energy
  balance"), sampled at output times;
- :class:`CertificateTracker`: the certificate of every iterative step.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from davinci_fluids._lazy import lazy_module
from davinci_fluids.analysis.budgets import Budget, budget_variables
from davinci_fluids.errors import SimulationError
from davinci_fluids.fields import copy_state
from davinci_fluids.simulation.checkpoint import register_record_type
from davinci_fluids.simulation.schedules import AtSnapshots, EveryStep, Schedule

xr = lazy_module("xarray")  # loaded on first use: a validation does not need it

if TYPE_CHECKING:  # pragma: no cover
    from davinci_fluids.simulation.checkpoint import LoopState
    from davinci_fluids.simulation.simulation import Simulation
    from davinci_fluids.solvers.base import StepReport


@dataclass(frozen=True)
class StepContext:
    """One step, as trackers see it after the loop has taken it."""

    before: Any  #: the state the step started from
    report: StepReport  #: what the step returned
    t: float  #: end time of the step [s], from the plan (exact at output times)
    dt: float  #: its size [s]
    t_start: float  #: start time [s]; the stepper evaluated its forcing at t_start + dt
    steps_done: int  #: steps taken so far, this one included
    at_snapshot: bool  #: whether the step landed on an output time


@dataclass
class Contribution:
    """What a tracker adds to the Dataset: variables, coordinates and attributes."""

    variables: dict[str, xr.DataArray | tuple] = field(default_factory=dict)
    coords: dict[str, tuple] = field(default_factory=dict)
    attrs: dict[str, Any] = field(default_factory=dict)


class Tracker:
    """Base class: a named diagnostic with a schedule.

    Subclasses override :meth:`initialize` (the record at t = 0), :meth:`handle` (update the
    record after a step the schedule picks) and :meth:`finalize` (the Dataset contribution).
    """

    name: str = "tracker"
    schedule: Schedule = EveryStep()

    def initialize(self, sim: Simulation, state: LoopState) -> Any:
        """The record at t = 0 (stored in ``state.records[self.name]``)."""
        return None

    def handle(self, sim: Simulation, state: LoopState, step: StepContext, record: Any) -> None:
        """Update ``record`` after a step (``state`` is already at the step's end)."""

    def finalize(self, sim: Simulation, state: LoopState) -> Contribution:
        """Variables, coordinates and attributes for the Dataset."""
        return Contribution()


@register_record_type
@dataclass
class SnapshotRecord:
    """What the loop keeps at each output time: the state, and each array term of the step
    that ended there with that step's size (NaN at t = 0)."""

    time: list[float] = field(default_factory=list)
    velocity: list[Any] = field(default_factory=list)
    step_dt: list[float] = field(default_factory=list)
    terms: dict[str, list[np.ndarray]] = field(default_factory=dict)

    def append(
        self, t: float, velocity: Any, step_dt: float, terms: dict[str, np.ndarray]
    ) -> None:
        self.time.append(float(t))
        self.velocity.append(copy_state(velocity))
        self.step_dt.append(float(step_dt))
        for name, values in terms.items():
            self.terms.setdefault(name, []).append(np.array(values, copy=True))

    def term(self, name: str) -> np.ndarray:
        """One term stacked over the snapshots."""
        return np.array(self.terms[name])


class SnapshotTracker(Tracker):
    """The state and the step's array terms at every output time."""

    name = "snapshots"
    schedule = AtSnapshots()

    def initialize(self, sim, state) -> SnapshotRecord:
        record = SnapshotRecord()
        record.append(0.0, state.velocity, np.nan, sim.solver.blank_terms())
        return record

    def handle(self, sim, state, step: StepContext, record: SnapshotRecord) -> None:
        arrays = {n: t.values for n, t in step.report.terms.items() if np.ndim(t.values) > 0}
        record.append(step.t, step.report.velocity, step.dt, arrays)


@register_record_type
@dataclass
class BudgetRecord:
    """The running budget, its value at t = 0, and its samples at output times."""

    budget: Budget
    initial: Budget
    samples: list[dict[str, float]] = field(default_factory=list)


register_record_type(Budget)


class BudgetTracker(Tracker):
    """Cumulative momentum and energy budgets, accumulated every step from the stepper's
    :meth:`~davinci_fluids.solvers.base.Stepper.budget_increment` and sampled at output times."""

    name = "budgets"

    def initialize(self, sim, state) -> BudgetRecord:
        budget = Budget.initial(state.velocity, sim.solver.mass)
        return BudgetRecord(budget, Budget(**budget.as_dict()), [budget.as_dict()])

    def handle(self, sim, state, step: StepContext, record: BudgetRecord) -> None:
        solver = sim.solver
        # the time the step itself used for its forcing and wall velocities (t_start + dt,
        # which may differ from the plan's t by rounding): the budget must see the same walls
        increment = solver.budget_increment(step.before, step.report, step.t_start + step.dt)
        record.budget.add(step.report.velocity, solver.mass, increment)
        values = record.budget.as_dict()
        if not all(np.isfinite(v) for v in values.values()):
            bad = ", ".join(k for k, v in values.items() if not np.isfinite(v))
            raise SimulationError(
                f"the budgets overflowed double precision after the step to t = {step.t:.6g} "
                f"({bad}): the state's magnitude is out of range"
            )
        if step.at_snapshot:
            record.samples.append(record.budget.as_dict())

    def finalize(self, sim, state) -> Contribution:
        record: BudgetRecord = state.records[self.name]
        meta = budget_variables(sim.solver.grid)
        out = Contribution()
        for name, (long_name, units) in meta.items():
            values = np.array([b[name] for b in record.samples])
            out.variables[name] = ("time", values, {"units": units, "long_name": long_name})
        return out


class CertificateTracker(Tracker):
    """The certificate (gap, iterations, polish) of every iterative step.

    Variables ``step_time``, ``step_gap``, ``step_iterations`` on dimension ``step``, and
    ``gap`` on ``time`` (the step that ended at each output time), for steppers whose steps
    are certified (``stepper.certified``) or that reported any certificate.
    """

    name = "certificates"

    def initialize(self, sim, state) -> list[tuple[float, float, int, float, int]]:
        return []

    def handle(self, sim, state, step: StepContext, record: list) -> None:
        cert = step.report.certificate
        if cert is not None:
            record.append(cert.as_row(step.t))

    @staticmethod
    def at_snapshots(times: np.ndarray, rows: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(gap, gap_abs, polished) of the step that ended at each time (NaN/True at none)."""
        log = np.array(rows, dtype=float).reshape(-1, 5)
        gap = np.full(times.size, np.nan)
        gap_abs = np.full(times.size, np.nan)
        polished = np.ones(times.size, dtype=bool)
        where = {float(t): k for k, t in enumerate(log[:, 0])}
        for j, t in enumerate(times[1:], start=1):
            k = where.get(float(t))
            if k is not None:
                gap[j], gap_abs[j], polished[j] = log[k, 1], log[k, 3], bool(log[k, 4])
        return gap, gap_abs, polished

    def finalize(self, sim, state) -> Contribution:
        rows = state.records[self.name]
        if not rows and not getattr(sim.solver, "certified", False):
            return Contribution()
        log = np.array(rows, dtype=float).reshape(-1, 5)
        times = np.array(state.records["snapshots"].time)
        gap, _, _ = self.at_snapshots(times, rows)
        variables = {
            "gap": ("time", gap, {"units": "1", "long_name":
                                  "certified relative duality gap of the step ending here"}),
            "step_time": ("step", log[:, 0], {"units": "s", "long_name": "end time of each step"}),
            "step_gap": ("step", log[:, 1], {"units": "1",
                                             "long_name": "certified relative duality gap"}),
            "step_iterations": ("step", log[:, 2].astype(np.int64),
                                {"units": "1", "long_name": "dual iterations of the step"}),
        }  # fmt: skip
        return Contribution(variables)


def default_trackers() -> list[Tracker]:
    """The trackers every run has, in the order they handle a step."""
    return [BudgetTracker(), SnapshotTracker(), CertificateTracker()]


def events_attribute(events: list) -> str:
    """Plug events as the JSON text of the Dataset's ``events`` attribute."""
    return json.dumps([[t, kind, [int(i) for i in ids]] for t, kind, ids in events])


__all__ = [
    "BudgetRecord",
    "BudgetTracker",
    "CertificateTracker",
    "Contribution",
    "SnapshotRecord",
    "SnapshotTracker",
    "StepContext",
    "Tracker",
    "default_trackers",
    "events_attribute",
]
