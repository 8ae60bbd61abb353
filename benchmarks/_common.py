"""What every benchmark script shares: the machine-load estimate and RESULTS.md sections."""

from __future__ import annotations

import importlib
import os
import re
import sys
import time
from pathlib import Path


def optional_import(module: str, attr: str | None = None):
    """A peer's module (or one of its attributes), or None where it is not installed."""
    try:
        found = importlib.import_module(module)
        return getattr(found, attr) if attr else found
    except Exception:  # noqa: BLE001 - any failure to import means "peer not available"
        return None


def cpu_snapshot() -> tuple[float, float, float]:
    """(machine busy CPU seconds, this process's CPU seconds, wall) for a load estimate."""
    busy = float("nan")
    try:
        f = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
        v = [int(x) for x in f]
        # user nice system idle iowait irq softirq steal
        busy = (v[0] + v[1] + v[2] + v[5] + v[6]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        pass
    t = os.times()
    return busy, t.user + t.system, time.perf_counter()


def other_load(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    """Average number of cores that OTHER processes kept busy between two snapshots."""
    wall = b[2] - a[2]
    return max(0.0, ((b[0] - a[0]) - (b[1] - a[1])) / wall) if wall > 0 else float("nan")


def write_section(section: str, text: str, path: Path) -> None:
    """Replace (or append) the ``section`` heading and its body in a results file."""
    body = f"{section}\n\n{text.strip()}\n"
    if path.exists():
        old = path.read_text()
        pat = re.compile(rf"^{re.escape(section)}\s*$.*?(?=^## |\Z)", re.M | re.S)
        if pat.search(old):
            new = pat.sub(lambda _m: body + "\n", old, count=1)
        else:
            new = old.rstrip() + "\n\n" + body
    else:
        new = "# Benchmark results\n\n" + body
    path.write_text(new.rstrip() + "\n")


def finish(text: str, *, section: str, path: Path, wall: float, others: float, write: bool,
           log=print) -> None:  # fmt: skip
    """The end of a benchmark run: wall time and load, a warning if loaded, the section."""
    log(f"\nwall time {wall:.0f} s; other processes' load {others:.2f} cores")
    if others > 0.2:
        print("WARNING: other jobs were using the CPU during the run; timings are suspect",
              file=sys.stderr)  # fmt: skip
    if write:
        write_section(section, text, path)
        log(f"wrote section '{section}' of {path}")
