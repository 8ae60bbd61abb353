"""What a run will cost, estimated from its config before anything is allocated.

A config can ask for more than a machine has: ``cells = 1e8``, ``snapshots = 1e7``,
``dt = 1e-300``, a 12000² mask image.  :func:`estimate` computes, from the config alone (a mask
file's size is read from its header, not decoded), the number of cells, steps and snapshots and
the memory the run will hold; :func:`check` refuses a run above the limits with the estimate
and the limit in one line.  The CLI's ``--max-memory`` and ``--max-steps`` raise the limits.

The memory model is deliberately simple and errs high: every snapshot keeps the state, ψ, the
plug map and the step's impulses (:data:`BYTES_PER_CELL_SNAPSHOT`), the Dataset and its NetCDF
image are built from them (a factor :data:`OUTPUT_COPIES`), and the stepper's working arrays
take :data:`WORKING_BYTES_PER_CELL` per cell (a 2D certified step keeps several dual fields).
"""

from __future__ import annotations

import math
import os
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from davinci_fluids.errors import ConfigError
from davinci_fluids.io.config import DEFAULT_DUCT_CELLS, Config

#: bytes per cell kept at each snapshot (state, ψ, plug id, friction and forcing impulses, …)
BYTES_PER_CELL_SNAPSHOT = 8 * 8
#: the snapshots are held again while the Dataset and its NetCDF image are built
OUTPUT_COPIES = 3
#: the stepper's working memory per cell, by grid dimension (a 2D step keeps 8 dual fields,
#: their previous values, the multilevel start's copies and the polish's labels)
WORKING_BYTES_PER_CELL = {1: 40 * 8, 2: 120 * 8}
#: default ceiling on the steps of one run (about a day of the channel at 10⁴ cells)
DEFAULT_MAX_STEPS = 10**8


def physical_memory() -> int:
    """Bytes of physical memory of this machine (0 where it cannot be read)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 0


def default_max_memory() -> int:
    """Half the physical memory (or 8 GiB where it cannot be read)."""
    total = physical_memory()
    return total // 2 if total else 8 << 30


def mask_shape(path: str) -> tuple[int, int]:
    """(rows, columns) of a mask file from its header alone."""
    p = Path(path)
    try:
        if p.suffix.lower() == ".npy":
            with open(p, "rb") as fh:
                version = np.lib.format.read_magic(fh)
                read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                        else np.lib.format.read_array_header_2_0)  # fmt: skip
                shape, _, _ = read(fh)
        elif p.suffix.lower() == ".png":
            with open(p, "rb") as fh:
                head = fh.read(24)
            if head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
                raise ValueError("not a PNG image")
            width, height = struct.unpack(">II", head[16:24])
            shape = (height, width)
        else:
            raise ValueError(f"must be a .npy or .png file, got {p.name}")
    except (OSError, ValueError, EOFError) as exc:
        raise ConfigError("geometry.mask", f"cannot read {path}: {exc}") from None
    if len(shape) != 2:
        raise ConfigError("geometry.mask", f"must be a 2D array, got shape {tuple(shape)}")
    return int(shape[0]), int(shape[1])


@dataclass(frozen=True)
class Estimate:
    """The size of a run."""

    cells: int
    ndim: int
    snapshots: int
    steps: float
    memory: float  #: bytes

    def describe(self) -> str:
        return (f"{self.cells:,} cells, {self.snapshots:,} snapshots, {self.steps:.3g} steps, "
                f"about {self.memory / 2**30:.3g} GiB")  # fmt: skip


def estimate(config: Config) -> Estimate:
    """The cells, snapshots, steps and memory of a config's run (nothing is allocated)."""
    g = config.geometry
    ndim = 1
    if g.kind == "duct":
        ndim = 2
        if g.shape == "mask" and g.cells is None:
            rows, cols = mask_shape(g.mask)
            cells = rows * cols
        else:
            nx, ny = g.cells if g.cells is not None else DEFAULT_DUCT_CELLS
            cells = int(nx) * int(ny)
    else:
        value = getattr(g, "cells", None)
        if isinstance(value, int | np.integer):
            cells = int(value)
        elif isinstance(value, tuple | list):
            cells, ndim = math.prod(int(c) for c in value), len(value)
        else:
            cells = 0
    run = config.run
    snapshots = run.snapshots if isinstance(run.snapshots, int) else len(run.snapshots) + 2
    steps = run.t_end / run.dt + snapshots
    working = WORKING_BYTES_PER_CELL.get(ndim, 200 * 8)
    memory = float(cells) * (snapshots * BYTES_PER_CELL_SNAPSHOT * OUTPUT_COPIES + working)
    return Estimate(cells, ndim, int(snapshots), float(steps), memory)


def check(
    config: Config, *, max_memory: float | None = None, max_steps: float | None = None
) -> Estimate:
    """Refuse a run above the limits (ConfigError naming the key to change and the flag)."""
    est = estimate(config)
    max_memory = default_max_memory() if max_memory is None else max_memory
    max_steps = DEFAULT_MAX_STEPS if max_steps is None else max_steps
    if est.memory > max_memory:
        # blame the snapshots if the same grid would fit with the default 11, else the cells
        working = WORKING_BYTES_PER_CELL.get(est.ndim, 200 * 8)
        default = est.cells * (11 * BYTES_PER_CELL_SNAPSHOT * OUTPUT_COPIES + working)
        key = "run.snapshots" if default <= max_memory else "geometry.cells"
        raise ConfigError(
            key, f"the run needs {est.describe()}, above the limit of "
            f"{max_memory / 2**30:.3g} GiB (fewer cells or snapshots, or raise --max-memory)",
        )  # fmt: skip
    if est.steps > max_steps:
        raise ConfigError(
            "run.dt", f"the run takes {est.steps:.3g} steps, above the limit of {max_steps:.3g} "
            "(a larger dt or a shorter t_end, or raise --max-steps)",
        )  # fmt: skip
    return est


__all__ = [
    "DEFAULT_MAX_STEPS",
    "Estimate",
    "check",
    "default_max_memory",
    "estimate",
    "mask_shape",
]
