"""Time the default `davinci run` (the paper's example), cold and warm.

Cold: an empty numba cache (NUMBA_CACHE_DIR set to a fresh folder), so every kernel is
compiled; this is what a user pays on the very first run.  Warm: the same cache, second and
later runs.  Each run is a separate process, timed from start to exit.  Writes the section
"## Default run" of benchmarks/RESULTS.md.

    python benchmarks/bench_default_run.py [--repeats 3] [--no-write]
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SECTION = "## Default run (`davinci run`)"


def timed_run(env: dict[str, str], out: Path) -> float:
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "davinci_fluids", "run", "--out", str(out), "--quiet"],
        check=True, env=env, capture_output=True,
    )  # fmt: skip
    return time.perf_counter() - start


def timed_import(env: dict[str, str]) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import davinci_fluids.api"], check=True, env=env)
    return time.perf_counter() - start


def cpu_model() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "numba-cache")}
        cold = timed_run(env, Path(tmp) / "cold")
        warm = sorted(timed_run(env, Path(tmp) / f"warm{i}") for i in range(args.repeats))
        imports = sorted(timed_import(env) for _ in range(args.repeats))
    load = os.getloadavg()[0]
    lines = [
        SECTION,
        "",
        "The built-in paper example (2000 cells, 200 implicit steps, 41 snapshots, NetCDF, CSV,"
        " JSON and two figures), one process per run, wall time from start to exit"
        " (`benchmarks/bench_default_run.py`). Goal: under 30 s including compilation.",
        "",
        f"- date: {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC; CPU: {cpu_model()}; cores: {os.cpu_count()}",
        f"- Python {platform.python_version()}; load average at the end: {load:.2f}",
        "",
        "| run | wall time [s] |",
        "|---|---:|",
        f"| cold (empty numba cache: compiles every kernel) | {cold:.1f} |",
        f"| warm (median of {args.repeats}) | {warm[len(warm) // 2]:.1f} |",
        f"| of which `import davinci_fluids.api` (median) | {imports[len(imports) // 2]:.1f} |",
        "",
        f"Goal (< 30 s cold): {'PASS' if cold < 30 else 'FAIL'}.",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        path = Path(__file__).with_name("RESULTS.md")
        current = path.read_text() if path.exists() else "# Benchmark results\n\n"
        if SECTION in current:
            head, rest = current.split(SECTION, 1)
            nxt = rest.find("\n## ")
            current = head + text + (rest[nxt + 1 :] if nxt >= 0 else "")
        else:
            current = current.rstrip() + "\n\n" + text
        path.write_text(current)


if __name__ == "__main__":
    main()
