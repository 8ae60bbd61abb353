"""The loop's state, written to checkpoints so that a run can resume bitwise.

A checkpoint holds everything the loop and its trackers need to continue: the position in the
step plan, the state, every tracker's record and the stepper's own state between steps (a
warm-start dual).  It is written atomically: under a temporary name, fsynced, then moved.
"""

from __future__ import annotations

import os
import pickle
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from davinci_fluids.errors import ConfigError
from davinci_fluids.fields import State

CHECKPOINT_NAME = "checkpoint.pkl"


@dataclass
class LoopState:
    """Everything needed to continue a run: written to checkpoints.

    Attributes
    ----------
    interval, step_in_interval
        Position in the step plan (snapshot interval, step within it).
    t
        Time reached [s] (from the plan, not accumulated, so snapshot times are exact).
    velocity
        The state (a bare array for one-field steppers, else a :class:`State`).
    records
        Each tracker's record, by tracker name.
    steps_done, status
        Steps taken so far; ``"running"``, ``"complete"``, ``"interrupted"`` or
        ``"failed at t = …: …"``.
    solver_state
        The stepper's :meth:`~davinci_fluids.solvers.base.Stepper.get_state`.
    """

    interval: int
    step_in_interval: int
    t: float
    velocity: np.ndarray | State
    records: dict[str, Any] = field(default_factory=dict)
    steps_done: int = 0
    status: str = "running"
    solver_state: Any = None


def write_checkpoint(state: LoopState, directory: Path) -> None:
    """Write ``state`` to ``directory/checkpoint.pkl`` atomically."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / CHECKPOINT_NAME
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        pickle.dump(state, fh, protocol=pickle.HIGHEST_PROTOCOL)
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


__all__ = ["CHECKPOINT_NAME", "LoopState", "load_checkpoint", "write_checkpoint"]
