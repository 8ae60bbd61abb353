"""The time loop: steps a solver, schedules snapshots and checkpoints, shows progress.

The loop knows neither the physics nor the discretisation.  It asks a stepper for
``step(velocity, t, dt)`` and keeps what the analysis needs at snapshot times; plug detection,
ψ and fits are computed afterwards from the snapshots (:mod:`davinci_fluids.simulation.results`),
so a resumed run reproduces an uninterrupted one exactly.
"""

from __future__ import annotations

import math
import os
import pickle
import signal
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from davinci_fluids.analysis.budgets import Budget
from davinci_fluids.errors import ConfigError, SimulationError
from davinci_fluids.model.profiles import Profile, ProfileSpec
from davinci_fluids.solvers.channel_grid import ChannelGridSolver
from davinci_fluids.solvers.duct import DuctSolver

CHECKPOINT_NAME = "checkpoint.pkl"


def snapshot_times(t_end: float, snapshots: int | Sequence[float]) -> np.ndarray:
    """Output times: ``snapshots`` evenly spaced values from 0 to t_end, or the given list.

    A list is sorted, must lie in (0, t_end], and always gets t = 0 and t_end added.
    """
    if not (np.isfinite(t_end) and t_end > 0):
        raise ConfigError("run.t_end", f"must be a finite number > 0, got {t_end}")
    if isinstance(snapshots, int | np.integer):
        if snapshots < 2:
            raise ConfigError("run.snapshots", f"must be >= 2 (t = 0 and t_end), got {snapshots}")
        return np.linspace(0.0, t_end, int(snapshots))
    times = np.asarray(list(snapshots), dtype=float)
    if (
        times.size == 0
        or not np.all(np.isfinite(times))
        or np.any(times < 0)
        or np.any(times > t_end)
    ):
        raise ConfigError("run.snapshots", f"times must be finite and within [0, t_end = {t_end}]")
    return np.unique(np.concatenate(([0.0], times, [t_end])))


def step_plan(times: np.ndarray, dt: float) -> list[tuple[int, float]]:
    """For each snapshot interval, (number of steps, step size): equal steps of at most dt.

    Landing exactly on every snapshot time keeps output times exact and makes the sequence of
    steps a pure function of the configuration (needed for bitwise-equal resumed runs).
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ConfigError("run.dt", f"must be a finite number > 0, got {dt}")
    plan = []
    for t0, t1 in zip(times[:-1], times[1:], strict=True):
        steps = max(1, math.ceil((t1 - t0) / dt * (1 - 1e-12)))
        plan.append((steps, (t1 - t0) / steps))
    return plan


@dataclass
class Snapshots:
    """What the loop keeps at each output time."""

    time: list[float] = field(default_factory=list)
    velocity: list[np.ndarray] = field(default_factory=list)
    #: friction impulse per area on faces during the last step, and that step's size
    flux: list[np.ndarray] = field(default_factory=list)
    step_dt: list[float] = field(default_factory=list)
    forcing_impulse: list[np.ndarray] = field(default_factory=list)
    budget: list[dict[str, float]] = field(default_factory=list)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(time, velocity, flux, step_dt, forcing_impulse) stacked over the snapshots."""
        return (np.array(self.time), np.array(self.velocity), np.array(self.flux),
                np.array(self.step_dt), np.array(self.forcing_impulse))  # fmt: skip

    def append(self, t, velocity, flux, step_dt, impulse, budget: Budget) -> None:
        self.time.append(float(t))
        self.velocity.append(velocity.copy())
        self.flux.append(flux.copy())
        self.step_dt.append(float(step_dt))
        self.forcing_impulse.append(impulse.copy())
        self.budget.append(budget.as_dict())


@dataclass
class LoopState:
    """Everything needed to continue a run: written to checkpoints."""

    interval: int
    step_in_interval: int
    t: float
    velocity: np.ndarray
    budget: Budget
    initial_budget: Budget
    snapshots: Snapshots
    steps_done: int = 0
    status: str = "running"
    #: (t, relative gap, iterations, absolute gap, polished) of every certified step (duct
    #: solver; empty otherwise)
    step_log: list[tuple[float, float, int, float, int]] = field(default_factory=list)
    #: the stepper's own state between steps (the duct's warm-start dual), for resuming
    solver_state: Any = None


def _atomic_pickle(obj: Any, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        pickle.dump(obj, fh, protocol=pickle.HIGHEST_PROTOCOL)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def load_checkpoint(directory: str | os.PathLike) -> LoopState:
    """Read the checkpoint a run left in ``directory``."""
    path = Path(directory) / CHECKPOINT_NAME
    if not path.exists():
        raise ConfigError("--resume", f"no checkpoint ({CHECKPOINT_NAME}) in {directory}")
    with open(path, "rb") as fh:
        return pickle.load(fh)


class Simulation:
    """Time integration of a channel or duct flow, returning an :class:`xarray.Dataset`.

    Parameters
    ----------
    solver
        A stepper: :class:`ChannelGridSolver` or
        :class:`~davinci_fluids.solvers.duct.DuctSolver`.
    initial_velocity
        v(x, 0) (duct: v(x, y, 0)) [m s⁻¹]: a number, an expression, a callable or an array
        of cell values.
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
        Extra attributes (config, version) written into the Dataset.
    """

    def __init__(
        self,
        solver: ChannelGridSolver | DuctSolver,
        initial_velocity: ProfileSpec | Profile | np.ndarray,
        *,
        t_end: float,
        dt: float,
        snapshots: int | Sequence[float] = 11,
        checkpoint_dir: str | os.PathLike | None = None,
        checkpoint_every: int = 500,
        progress: bool | None = None,
        provenance: dict[str, Any] | None = None,
    ) -> None:
        self.solver = solver
        self.times = snapshot_times(t_end, snapshots)
        self.plan = step_plan(self.times, dt)
        self.dt = float(dt)
        self.t_end = float(t_end)
        v0 = solver.initial_velocity(initial_velocity)
        self.initial = v0
        self.checkpoint_dir = Path(checkpoint_dir) if checkpoint_dir is not None else None
        if int(checkpoint_every) < 1:
            raise ConfigError("run.checkpoint_every", f"must be >= 1, got {checkpoint_every}")
        self.checkpoint_every = int(checkpoint_every)
        self.progress = progress
        self.provenance = dict(provenance or {})
        self.state: LoopState | None = None

    # --- the loop -------------------------------------------------------------------------
    def _fresh_state(self) -> LoopState:
        mass = self.solver.mass
        budget = Budget.initial(self.initial, mass)
        snaps = Snapshots()
        snaps.append(0.0, self.initial, self.solver.blank_flux(), np.nan,
                     np.zeros_like(self.initial), budget)  # fmt: skip
        return LoopState(0, 0, 0.0, self.initial.copy(), budget, Budget(**budget.as_dict()), snaps)

    def _checkpoint(self, state: LoopState) -> None:
        if self.checkpoint_dir is not None:
            state.solver_state = self.solver.get_state()
            self.checkpoint_dir.mkdir(parents=True, exist_ok=True)
            _atomic_pickle(state, self.checkpoint_dir / CHECKPOINT_NAME)

    def run(self, resume: LoopState | None = None) -> Any:
        """Integrate to t_end (or until interrupted) and return the results Dataset.

        Ctrl-C stops the loop cleanly: the Dataset then holds the snapshots so far, its
        ``status`` attribute says ``"interrupted"``, and a checkpoint allows resuming.  A
        non-finite state stops with :class:`SimulationError` after the last good snapshot has
        been kept in ``self.state`` (the CLI writes it out).
        """
        from davinci_fluids.simulation.results import build_dataset

        state = resume if resume is not None else self._fresh_state()
        if resume is not None:
            self.solver.set_state(resume.solver_state)
        self.state = state
        total = sum(steps for steps, _ in self.plan)
        solver = self.solver
        bar = tqdm(
            total=total, initial=state.steps_done, unit="step", disable=self._bar_disabled(),
            delay=1.5, desc="davinci", leave=False, file=sys.stderr,
        )  # fmt: skip
        stop = _StopRequest()
        try:
            while state.interval < len(self.plan) and not stop.requested:
                steps, dt = self.plan[state.interval]
                interval = state.interval
                while state.interval == interval and not stop.requested:
                    before = state.velocity
                    try:
                        result = solver.step(before, state.t, dt)
                    except ConfigError as exc:  # e.g. a forcing expression that blows up
                        state.status = f"failed at t = {state.t:.6g}: {exc}"
                        raise SimulationError(
                            f"{exc} (in the step from t = {state.t:.6g}); the last good snapshot is kept"
                        ) from None
                    except SimulationError as exc:  # e.g. a gap that cannot be certified
                        state.status = f"failed at t = {state.t:.6g}: {exc}"
                        raise SimulationError(f"{exc}; the last good snapshot is kept") from None
                    if not np.all(np.isfinite(result.velocity)):
                        state.status = f"failed at t = {state.t:.6g}: non-finite velocity"
                        raise SimulationError(
                            f"non-finite velocity after the step from t = {state.t:.6g} "
                            f"(dt = {dt:.3g}); the last good snapshot is kept"
                        )
                    solver.update_budget(state.budget, before, result, state.t + dt)
                    state.velocity = result.velocity
                    state.step_in_interval += 1
                    state.steps_done += 1
                    # t from the plan, not by accumulation, so snapshot times are exact
                    state.t = float(self.times[state.interval]) + state.step_in_interval * dt
                    bar.update(1)
                    if state.step_in_interval == steps:
                        state.t = float(self.times[state.interval + 1])
                    if hasattr(result, "gap"):  # a certified (iterative) step: keep its gap
                        state.step_log.append(
                            (state.t, result.gap, result.iterations, result.gap_abs,
                             int(result.polished))
                        )  # fmt: skip
                    if state.step_in_interval == steps:
                        state.snapshots.append(
                            state.t, state.velocity, result.flux, dt, result.forcing_impulse,
                            state.budget,
                        )  # fmt: skip
                        state.interval += 1
                        state.step_in_interval = 0
                        self._checkpoint(state)
                    elif state.steps_done % self.checkpoint_every == 0:
                        self._checkpoint(state)
            state.status = "interrupted" if stop.requested else "complete"
            self._checkpoint(state)
        finally:
            bar.close()
            stop.restore()
        return build_dataset(self, state)

    def _bar_disabled(self) -> bool | None:
        if self.progress is None:
            return None  # tqdm: disabled when stderr is not a terminal
        return not self.progress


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
