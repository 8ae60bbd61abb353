"""Shared helpers of the command-line tests."""

import subprocess
import sys


def davinci(*args, cwd=None, timeout=120):
    """Run ``python -m davinci_fluids ARGS`` as a real process."""
    return subprocess.run(
        [sys.executable, "-m", "davinci_fluids", *args],
        capture_output=True, text=True, cwd=cwd, timeout=timeout,
    )  # fmt: skip


def write(tmp_path, text, name="case.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


#: a small channel run (200 cells, 50 steps) that the command-line tests share
SMALL = """
[material]
density = 1.0
friction = 0.5
normal_stress = 1.0
[forcing]
gravity = 1.0
[geometry]
kind = "channel"
x = [-1.0, 1.0]
cells = 200
[walls]
type = "free"
[initial]
velocity = "1 - 0.5*(x/0.5)**2"
[run]
t_end = 0.05
dt = 1e-3
snapshots = 6
"""


#: the tables after [material] of a small channel on [0, 1] (100 cells, 30 steps, no figures)
#: under v0 = 4x(1 - x): the parameter and lithostatic-load tests put their material before it
UNIT_CHANNEL = """
[geometry]
kind = "channel"
x = [0.0, 1.0]
cells = 100
[walls]
type = "free"
[initial]
velocity = "4*x*(1-x)"
[run]
t_end = 0.03
dt = 1e-3
snapshots = 4
[output]
figures = false
"""
