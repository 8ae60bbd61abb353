"""When things happen: output times, the step plan that lands on them, and schedules for
trackers and checkpoints (after Oceananigans' ``TimeInterval`` / ``IterationInterval``).

A schedule is called after every step with the loop's state and says whether its tracker (or
the checkpoint writer) acts now.  Schedules are pure functions of the loop's position, so a
resumed run fires them at exactly the same steps as an uninterrupted one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from davinci_fluids.errors import ConfigError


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


class Schedule(Protocol):
    """Decides, after a step, whether to act."""

    def __call__(self, *, steps_done: int, t: float, dt: float, at_snapshot: bool) -> bool: ...


@dataclass(frozen=True)
class EveryStep:
    """Acts after every step."""

    def __call__(self, *, steps_done: int, t: float, dt: float, at_snapshot: bool) -> bool:
        return True


@dataclass(frozen=True)
class AtSnapshots:
    """Acts when a step lands on an output time."""

    def __call__(self, *, steps_done: int, t: float, dt: float, at_snapshot: bool) -> bool:
        return at_snapshot


@dataclass(frozen=True)
class IterationInterval:
    """Acts every ``interval`` steps (counted over the whole run, resumes included)."""

    interval: int

    def __post_init__(self) -> None:
        if int(self.interval) < 1:
            raise ConfigError("run.checkpoint_every", f"must be >= 1, got {self.interval}")

    def __call__(self, *, steps_done: int, t: float, dt: float, at_snapshot: bool) -> bool:
        return steps_done % int(self.interval) == 0


@dataclass(frozen=True)
class TimeInterval:
    """Acts on the first step that reaches or passes each multiple of ``interval`` [s]."""

    interval: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.interval) and self.interval > 0):
            raise ValueError(f"interval must be a finite number > 0, got {self.interval}")

    def __call__(self, *, steps_done: int, t: float, dt: float, at_snapshot: bool) -> bool:
        # a relative margin, so that a step landing on a multiple up to rounding counts there
        eps = 1e-9 * self.interval
        return math.floor((t + eps) / self.interval) > math.floor((t - dt + eps) / self.interval)


__all__ = [
    "AtSnapshots",
    "EveryStep",
    "IterationInterval",
    "Schedule",
    "TimeInterval",
    "snapshot_times",
    "step_plan",
]
