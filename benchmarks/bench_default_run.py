"""Time the default `davinci run` (the paper's example) and the default duct run, cold and warm.

Cold: an empty numba cache (NUMBA_CACHE_DIR set to a fresh folder), so every kernel is
compiled; this is what a user pays on the very first run.  Warm: the same cache, second and
later runs.  Each run is a separate process, timed from start to exit.  Writes the sections
"## Default run" and "## Default duct run" of benchmarks/RESULTS.md.

    python benchmarks/bench_default_run.py [--repeats 3] [--no-write] [--only channel|duct]
        [--against PYTHON [--against-label TEXT]]

``--against`` times another installation of the package side by side (for example a virtual
environment with an earlier commit), alternating the two run by run, and reports the ratios
ours/theirs: what a restructuring must show (no more than 10 % slower, cold and warm).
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

from _common import write_section

ROOT = Path(__file__).resolve().parents[1]
#: name -> (section title, config argument (None: the built-in default), what it is, goal [s])
CASES = {
    "channel": (
        "## Default run (`davinci run`)",
        None,
        "The built-in paper example (2000 cells, 200 implicit steps, 41 snapshots, NetCDF, CSV,"
        " JSON and two figures)",
        30.0,
    ),
    "duct": (
        "## Default duct run (`davinci run examples/duct_paraboloid.toml`)",
        str(ROOT / "examples" / "duct_paraboloid.toml"),
        "The duct example (round duct, 64² grid, 3 228 cells inside, 100 certified implicit"
        " steps at relative gap 1e-8, 11 snapshots, NetCDF, CSV, JSON and two figures)",
        120.0,
    ),
}


def timed_run(
    env: dict[str, str], out: Path, config: str | None = None, python: str = sys.executable
) -> float:
    start = time.perf_counter()
    cmd = [python, "-m", "davinci_fluids", "run", *([config] if config else [])]
    subprocess.run([*cmd, "--out", str(out), "--quiet"], check=True, env=env, capture_output=True)
    return time.perf_counter() - start


def timed_import(env: dict[str, str], python: str = sys.executable) -> float:
    start = time.perf_counter()
    subprocess.run([python, "-c", "import davinci_fluids.api"], check=True, env=env)
    return time.perf_counter() - start


def cpu_model() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor()


def measure(case: str, repeats: int) -> str:
    """The RESULTS.md section of one case."""
    _, config, what, goal = CASES[case]
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "numba-cache")}
        cold = timed_run(env, Path(tmp) / "cold", config)
        warm = sorted(timed_run(env, Path(tmp) / f"warm{i}", config) for i in range(repeats))
        imports = sorted(timed_import(env) for _ in range(repeats))
    load = os.getloadavg()[0]
    lines = [
        f"{what}, one process per run, wall time from start to exit"
        f" (`benchmarks/bench_default_run.py`). Goal: under {goal:.0f} s including compilation.",
        "",
        f"- date: {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC; CPU: {cpu_model()}; cores: {os.cpu_count()}",
        f"- Python {platform.python_version()}; load average at the end: {load:.2f}",
        "",
        "| run | wall time [s] |",
        "|---|---:|",
        f"| cold (empty numba cache: compiles every kernel) | {cold:.1f} |",
        f"| warm (median of {repeats}) | {warm[len(warm) // 2]:.1f} |",
        f"| of which `import davinci_fluids.api` (median) | {imports[len(imports) // 2]:.1f} |",
        "",
        f"Goal (< {goal:.0f} s cold): {'PASS' if cold < goal else 'FAIL'}.",
        "",
    ]
    return "\n".join(lines)


def compare(case: str, repeats: int, other: str, label: str) -> str:
    """The RESULTS.md section of one case against another installation, alternating runs."""
    _, config, what, _ = CASES[case]
    ours: dict[str, list[float]] = {"cold": [], "warm": []}
    theirs: dict[str, list[float]] = {"cold": [], "warm": []}
    with tempfile.TemporaryDirectory() as tmp:
        for side, python, store in (("ours", sys.executable, ours), ("theirs", other, theirs)):
            env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / f"cache-{side}")}
            store["cold"].append(timed_run(env, Path(tmp) / f"{side}-cold", config, python))
        for i in range(repeats):  # alternate, so that drifts of the machine hit both sides
            for side, python, store in (("ours", sys.executable, ours), ("theirs", other, theirs)):
                env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / f"cache-{side}")}
                store["warm"].append(timed_run(env, Path(tmp) / f"{side}-{i}", config, python))
    med = {k: sorted(v)[len(v) // 2] for k, v in ours.items()}
    ref = {k: sorted(v)[len(v) // 2] for k, v in theirs.items()}
    load = os.getloadavg()[0]
    rows = [
        f"{what}: this tree against {label}, alternating one process each"
        f" (`benchmarks/bench_default_run.py --against`).",
        "",
        f"- date: {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC; CPU: {cpu_model()}; cores:"
        f" {os.cpu_count()}; load average at the end: {load:.2f}",
        "",
        f"| run | this tree [s] | {label} [s] | ratio (this / that) |",
        "|---|---:|---:|---:|",
        f"| cold (empty numba cache) | {med['cold']:.1f} | {ref['cold']:.1f} |"
        f" {med['cold'] / ref['cold']:.3f} |",
        f"| warm (median of {repeats}) | {med['warm']:.1f} | {ref['warm']:.1f} |"
        f" {med['warm'] / ref['warm']:.3f} |",
        "",
        f"All warm times, this tree: {', '.join(f'{t:.2f}' for t in ours['warm'])};"
        f" {label}: {', '.join(f'{t:.2f}' for t in theirs['warm'])}.",
        "",
    ]
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-write", action="store_true")
    parser.add_argument("--only", choices=sorted(CASES))
    parser.add_argument("--against", metavar="PYTHON", help="another installation's python")
    parser.add_argument("--against-label", default="the other installation")
    args = parser.parse_args()
    if args.against:
        for case in [args.only] if args.only else list(CASES):
            title = CASES[case][0].replace("## ", "## Against an earlier tree: ")
            text = compare(case, args.repeats, args.against, args.against_label)
            print(title + "\n\n" + text)
            if not args.no_write:
                write_section(title, text, Path(__file__).with_name("RESULTS.md"))
        return
    for case in [args.only] if args.only else list(CASES):
        text = measure(case, args.repeats)
        print(CASES[case][0] + "\n\n" + text)
        if not args.no_write:
            write_section(CASES[case][0], text, Path(__file__).with_name("RESULTS.md"))


if __name__ == "__main__":
    main()
