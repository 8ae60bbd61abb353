"""The prox kernels of this tree against another installation of the package, side by side.

A restructuring must leave the exact and certified kernels no slower.  Both installations run
the same problems (same seeds) in their own processes, alternating, after a warm-up call that
compiles or loads their numba caches; each reports the best of ``--repeats`` calls.  Writes the
section "## Kernels against an earlier tree" of benchmarks/RESULTS.md.

    python benchmarks/bench_kernels_against.py --against /path/to/other/python [--label TEXT]
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import subprocess
import sys
from pathlib import Path

from _common import write_section
from bench_default_run import cpu_model

#: one timing process: the problems, solved with whichever davinci_fluids it imports
PROBE = r"""
import json, sys, time
import numpy as np
from davinci_fluids.prox import tv1d, tv2d
repeats = int(sys.argv[1])
rng = np.random.default_rng(0)
cases = {}
for n in (10**5, 10**6):
    x = np.linspace(-1, 1, n)
    w = np.where(np.abs(x) < 0.5, 1.0, 0.0) + 0.1 * rng.standard_normal(n)
    lam = np.full(n - 1, 0.05 / n**0.5)
    mass = 1.0 + 0.5 * np.sin(3 * x)
    cases[f"tv1d noisy, N = {n:.0e}"] = lambda w=w, lam=lam, mass=mass: tv1d(w, lam, mass)
def duct(n):
    X, Y = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n))
    mask = X**2 + Y**2 < 1
    w = np.where(mask, 1 - X**2 - Y**2, 0.0)
    return w, mask
for n, scheme, tol in ((256, "iso", 1e-8), (128, "upwind", 1e-8)):
    w, mask = duct(n)
    cases[f"tv2d {scheme} duct {n}^2, tol {tol:g}"] = (
        lambda w=w, mask=mask, scheme=scheme, tol=tol:
        tv2d(w, 0.05 * 2 / n, mask=mask, scheme=scheme, tol=tol))
out = {}
for name, call in cases.items():
    call()  # compile or load the cache
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter(); call(); best = min(best, time.perf_counter() - t0)
    out[name] = best
print(json.dumps(out))
"""


def probe(python: str, repeats: int) -> dict[str, float]:
    res = subprocess.run([python, "-c", PROBE, str(repeats)], check=True, capture_output=True,
                         text=True)  # fmt: skip
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", required=True, metavar="PYTHON")
    parser.add_argument("--label", default="the other installation")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--rounds", type=int, default=2, help="alternations of the two sides")
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args()
    ours: dict[str, list[float]] = {}
    theirs: dict[str, list[float]] = {}
    for _ in range(args.rounds):
        for python, store in ((sys.executable, ours), (args.against, theirs)):
            for name, t in probe(python, args.repeats).items():
                store.setdefault(name, []).append(t)
    rows = [
        f"The prox kernels of this tree against {args.label}, same problems and seeds, each in"
        f" its own process after a warm-up call, best of {args.repeats} calls, {args.rounds}"
        " alternating rounds (`benchmarks/bench_kernels_against.py`).",
        "",
        f"- date: {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC; CPU: {cpu_model()}; cores:"
        f" {os.cpu_count()}; load average at the end: {os.getloadavg()[0]:.2f}",
        "",
        f"| problem | this tree [s] | {args.label} [s] | ratio (this / that) |",
        "|---|---:|---:|---:|",
    ]
    for name in ours:
        a, b = min(ours[name]), min(theirs[name])
        rows.append(f"| {name} | {a:.4f} | {b:.4f} | {a / b:.3f} |")
    rows.append("")
    text = "\n".join(rows)
    print("## Kernels against an earlier tree\n\n" + text)
    if not args.no_write:
        write_section(
            "## Kernels against an earlier tree", text, Path(__file__).with_name("RESULTS.md")
        )


if __name__ == "__main__":
    main()
