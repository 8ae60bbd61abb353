"""The time loop: steps a stepper, drives trackers on their schedules, writes checkpoints.

The loop knows neither the physics nor the discretisation: it is typed on the
:class:`~davinci_fluids.solvers.base.Stepper` protocol and imports no concrete solver.  It asks
the stepper for ``step(state, t, dt)``, hands each step to the trackers, and at the end asks
the one Dataset assembler (:func:`davinci_fluids.simulation.dataset.assemble_dataset`) for the
result.  Diagnostics that need the whole history (plugs, ψ, fits) are computed from the
snapshots afterwards, so a resumed run reproduces an uninterrupted one exactly.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from davinci_fluids._lazy import lazy_module
from davinci_fluids._progress import progress_bar
from davinci_fluids.errors import ConfigError, SimulationError
from davinci_fluids.fields import State, all_finite, copy_state
from davinci_fluids.simulation.checkpoint import (
    CHECKPOINT_NAME,
    LoopState,
    load_checkpoint,
    write_checkpoint,
)
from davinci_fluids.simulation.dataset import assemble_dataset
from davinci_fluids.simulation.schedules import (
    IterationInterval,
    snapshot_times,
    step_plan,
)
from davinci_fluids.simulation.trackers import StepContext, Tracker, default_trackers
from davinci_fluids.solvers.base import Stepper

xr = lazy_module("xarray")  # loaded on first use: a validation does not need it

#: diagnostics trackers by name that a stepper may ask for (``stepper.diagnostics``); filled
#: by :mod:`davinci_fluids.analysis.trackers` and by extensions (see docs/developer.md)
DIAGNOSTICS: dict[str, Any] = {}


def register_diagnostic(name: str, factory: Any) -> None:
    """Make ``factory(stepper) -> Tracker | None`` available to steppers that list ``name``
    in their ``diagnostics``."""
    DIAGNOSTICS[name] = factory


class Simulation:
    """Time integration of a stepper, returning an :class:`xarray.Dataset`.

    Parameters
    ----------
    solver
        Any :class:`~davinci_fluids.solvers.base.Stepper` (the channel, pipe and duct solvers,
        a :class:`~davinci_fluids.solvers.base.SplitStepper`, or one of your own).
    initial_velocity
        The state at t = 0, as the stepper's ``initial_velocity`` takes it: for the flows
        here v(x, 0) (duct: v(x, y, 0)) [m s⁻¹], a number, an expression, a callable or an
        array of cell values.
    t_end
        Final time [s], > 0.
    dt
        Largest time step [s], > 0; steps are shortened to land on snapshot times.
    snapshots
        Number of evenly spaced output times (including 0 and t_end), or a list of times.
    checkpoint_dir
        If given, a checkpoint is written there every ``checkpoint_every`` steps and at every
        snapshot, so that :meth:`run` can ``resume``.
    checkpoint_every
        Steps between checkpoints (besides snapshots).
    progress
        Show a progress bar: None = only on a terminal and only after 1.5 s.
    provenance
        Extra attributes (config, version) written into the Dataset.  Without a ``config``,
        the config is rebuilt from the objects (:meth:`parameters`), so a Dataset made from
        Python carries the same provenance as one made from a config file.
    trackers
        Extra trackers, run after the default ones and the stepper's diagnostics.
    input_hashes
        SHA-256 of the run's input files (masks) by config key, stored in checkpoints.
    """

    def __init__(
        self,
        solver: Stepper,
        initial_velocity: Any,
        *,
        t_end: float,
        dt: float,
        snapshots: int | Sequence[float] = 11,
        checkpoint_dir: str | os.PathLike | None = None,
        checkpoint_every: int = 500,
        progress: bool | None = None,
        provenance: dict[str, Any] | None = None,
        trackers: Sequence[Tracker] = (),
        input_hashes: dict[str, str] | None = None,
    ) -> None:
        self.solver = solver
        self.times = snapshot_times(t_end, snapshots)
        self.plan = step_plan(self.times, dt)
        self.dt = float(dt)
        self.t_end = float(t_end)
        self.snapshots = snapshots
        self.initial_spec = initial_velocity
        self.initial = solver.initial_velocity(initial_velocity)
        self.checkpoint_dir = Path(checkpoint_dir) if checkpoint_dir is not None else None
        if int(checkpoint_every) < 1:
            raise ConfigError("run.checkpoint_every", f"must be >= 1, got {checkpoint_every}")
        self.checkpoint_every = int(checkpoint_every)
        self.checkpoint_schedule = IterationInterval(self.checkpoint_every)
        self.progress = progress
        self.provenance = dict(provenance or {})
        #: SHA-256 of each input file by config key (checked when a checkpoint is resumed)
        self.input_hashes: dict[str, str] = dict(input_hashes or {})
        self.trackers: list[Tracker] = default_trackers()
        if getattr(solver, "own_budgets", False):
            # a stepper with several fields (the plane) keeps its own budget tracker
            self.trackers = [t for t in self.trackers if t.name != "budgets"]
        for name in getattr(solver, "diagnostics", ()):
            if name not in DIAGNOSTICS:
                raise ValueError(f"unknown diagnostic {name!r}; registered: {sorted(DIAGNOSTICS)}")
            tracker = DIAGNOSTICS[name](solver)
            if tracker is not None:
                self.trackers.append(tracker)
        self.trackers += list(trackers)
        names = [t.name for t in self.trackers]
        if len(set(names)) != len(names):
            raise ValueError(f"tracker names must be unique, got {names}")
        self.state: LoopState | None = None

    # --- provenance ----------------------------------------------------------------------
    def parameters(self) -> dict[str, Any]:
        """The run as config tables, from the objects (stepper's ``describe`` and the run
        settings): what ``parameters`` and, without a given config, ``config`` hold."""
        describe = getattr(self.solver, "describe", None)
        tables: dict[str, Any] = dict(describe()) if describe is not None else {}
        spec = self.initial_spec
        if isinstance(spec, int | float | str) and not isinstance(spec, bool):
            tables["initial"] = {"velocity": spec}
        else:
            tables["initial"] = {"velocity": f"<{type(spec).__name__} given from Python>"}
        run = {"t_end": self.t_end, "dt": self.dt, "checkpoint_every": self.checkpoint_every}
        snaps = self.snapshots
        run["snapshots"] = (
            int(snaps) if isinstance(snaps, int | np.integer) else [float(t) for t in snaps]
        )
        tables.setdefault("run", {}).update(run)
        return tables

    # --- the loop -------------------------------------------------------------------------
    def _fresh_state(self) -> LoopState:
        state = LoopState(0, 0, 0.0, copy_state(self.initial))
        for tracker in self.trackers:
            state.records[tracker.name] = tracker.initialize(self, state)
        return state

    def _checkpoint(self, state: LoopState) -> None:
        if self.checkpoint_dir is not None:
            state.solver_state = self.solver.get_state()
            write_checkpoint(
                state, self.checkpoint_dir, config=self.provenance.get("config", ""),
                inputs=self.input_hashes,
            )  # fmt: skip

    def check_resumable(self, state: LoopState) -> None:
        """Refuse (ConfigError, key ``--resume``) a loop state that does not fit this run: a
        checkpoint is data from a file, so it is checked as input before the loop trusts it."""

        def refuse(what: str) -> None:
            raise ConfigError("--resume", f"the checkpoint does not fit this run: {what}")

        if not isinstance(state, LoopState):
            refuse("no loop state")
        for name in ("interval", "step_in_interval", "steps_done"):
            value = getattr(state, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                refuse(f"{name} is {value!r}")
        if state.interval > len(self.plan):
            refuse(f"interval {state.interval} beyond the plan's {len(self.plan)}")
        if (
            state.interval < len(self.plan)
            and state.step_in_interval >= self.plan[state.interval][0]
        ):
            refuse(f"step {state.step_in_interval} beyond its interval")
        if not isinstance(state.t, float) or not np.isfinite(state.t):
            refuse(f"t is {state.t!r}")
        if not isinstance(state.status, str):
            refuse("its status is not text")
        expected = self.initial
        got = state.velocity
        if isinstance(expected, State):
            same = isinstance(got, State) and set(got) == set(expected) and all(
                np.shape(got[k]) == np.shape(expected[k]) for k in expected
            )  # fmt: skip
        else:
            same = (isinstance(got, np.ndarray) and got.shape == expected.shape
                    and got.dtype.kind == "f")  # fmt: skip
        if not same:
            refuse("its state has the wrong fields, shape or type")
        if not isinstance(state.records, dict) or set(state.records) != {
            t.name for t in self.trackers
        }:
            refuse("its tracker records are not this run's trackers")
        snaps = state.records.get("snapshots")
        if snaps is not None:
            count = getattr(snaps, "time", None)
            if not isinstance(count, list) or len(count) != state.interval + 1:
                refuse("its snapshots do not match its position in the plan")
            if any(np.shape(v) != np.shape(expected) for v in snaps.velocity):
                refuse("a snapshot has the wrong shape")

    def run(self, resume: LoopState | None = None) -> xr.Dataset:
        """Integrate to t_end (or until interrupted) and return the results Dataset.

        Ctrl-C stops the loop cleanly: the Dataset then holds the snapshots so far, its
        ``status`` attribute says ``"interrupted"``, and a checkpoint allows resuming.  A
        non-finite state stops with :class:`SimulationError` after the last good snapshot has
        been kept in ``self.state`` (:meth:`dataset` then assembles it).
        """
        state = resume if resume is not None else self._fresh_state()
        if resume is not None:
            self.check_resumable(resume)
            self.solver.set_state(resume.solver_state)
        self.state = state
        total = sum(steps for steps, _ in self.plan)
        bar = progress_bar(
            show=self.progress, total=total, initial=state.steps_done, unit="step", delay=1.5,
            desc="davinci", leave=False, file=sys.stderr,
        )  # fmt: skip
        stop = _StopRequest()
        try:
            while state.interval < len(self.plan) and not stop.requested:
                self._step(state, bar)
            state.status = "interrupted" if stop.requested else "complete"
            self._checkpoint(state)
        finally:
            bar.close()
            stop.restore()
        return self.dataset()

    def _step(self, state: LoopState, bar) -> None:
        """Take the next step of the plan and hand it to the trackers."""
        steps, dt = self.plan[state.interval]
        before = state.velocity
        try:
            report = self.solver.step(before, state.t, dt)
        except ConfigError as exc:  # e.g. a forcing expression that blows up
            state.status = f"failed at t = {state.t:.6g}: {exc}"
            raise SimulationError(
                f"{exc} (in the step from t = {state.t:.6g}); the last good snapshot is kept"
            ) from None
        except SimulationError as exc:  # e.g. a gap that cannot be certified
            state.status = f"failed at t = {state.t:.6g}: {exc}"
            raise SimulationError(f"{exc}; the last good snapshot is kept") from None
        except (ArithmeticError, ValueError, MemoryError) as exc:
            # a state the step cannot take (e.g. data that overflowed to inf): the run failed
            # here, and what it had reached so far is still a result
            state.status = f"failed at t = {state.t:.6g}: {type(exc).__name__}: {exc}"
            raise SimulationError(
                f"the step from t = {state.t:.6g} (dt = {dt:.3g}) failed: {exc}; the last "
                "good snapshot is kept"
            ) from None
        if not all_finite(report.velocity):
            state.status = f"failed at t = {state.t:.6g}: non-finite velocity"
            raise SimulationError(
                f"non-finite velocity after the step from t = {state.t:.6g} "
                f"(dt = {dt:.3g}); the last good snapshot is kept"
            )
        state.step_in_interval += 1
        state.steps_done += 1
        at_snapshot = state.step_in_interval == steps
        # t from the plan, not by accumulation, so snapshot times are exact
        if at_snapshot:
            t_new = float(self.times[state.interval + 1])
        else:
            t_new = float(self.times[state.interval]) + state.step_in_interval * dt
        context = StepContext(before, report, t_new, dt, state.t, state.steps_done, at_snapshot)
        for tracker in self.trackers:
            fire = tracker.schedule(
                steps_done=state.steps_done, t=t_new, dt=dt, at_snapshot=at_snapshot
            )
            if fire:
                try:
                    tracker.handle(self, state, context, state.records[tracker.name])
                except SimulationError as exc:  # a diagnostic that cannot go on (overflow)
                    state.status = f"failed at t = {state.t:.6g}: {exc}"
                    raise SimulationError(f"{exc}; the last good snapshot is kept") from None
        state.velocity = report.velocity
        state.t = t_new
        bar.update(1)
        if at_snapshot:
            state.interval += 1
            state.step_in_interval = 0
            self._checkpoint(state)
        elif self.checkpoint_schedule(
            steps_done=state.steps_done, t=t_new, dt=dt, at_snapshot=False
        ):
            self._checkpoint(state)

    def dataset(self) -> xr.Dataset:
        """The Dataset of the run so far (the snapshots kept up to now)."""
        if self.state is None:
            raise RuntimeError("the simulation has not run")
        return assemble_dataset(self, self.state)


class _StopRequest:
    """Ctrl-C / SIGTERM handler that asks the loop to stop after the current step.

    Stopping between steps keeps the state consistent, so the checkpoint written on the way
    out resumes exactly.  A second Ctrl-C interrupts at once.
    """

    def __init__(self) -> None:
        self.requested = False
        self._previous: dict[int, Any] = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self._previous[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread: leave signals alone
                pass

    def _handle(self, signum, frame) -> None:  # pragma: no cover - exercised via subprocess
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


__all__ = [
    "CHECKPOINT_NAME",
    "DIAGNOSTICS",
    "LoopState",
    "Simulation",
    "State",
    "load_checkpoint",
    "register_diagnostic",
    "snapshot_times",
    "step_plan",
]
