"""Sweep throughput (issue 12): 16 small channel runs as a Dask sweep, against a plain loop and
against ``concurrent.futures`` on the same machine, in one run; and the start-up costs.

Every path runs the same member function (:func:`davinci_fluids.studies.sweeps.run_member`,
which is ``davinci run BASE --set KEY=VALUE --out DIR`` without a new process) and then makes
the same products (members.csv, fits.csv, thresholds.csv, sweep.nc, sweep_fits.png: the
sweep's own ``_write_products``), so the ratios measure the scheduling, not different work:

- plain loop: the 16 members one after the other in this process (warm: numba's kernels are
  loaded once), then the products;
- ``concurrent.futures.ProcessPoolExecutor`` with as many processes as cores (forked from this
  warm process), then the products;
- ``davinci_fluids.sweep`` on a local Dask cluster (as many single-threaded worker processes
  as cores) that it starts and stops itself, as ``davinci sweep`` does;
- the same on a local cluster started before the clock (``scheduler=`` its address: a
  notebook's or a cluster's long-lived scheduler), which separates the cluster's start;
- and the sweep with a single worker (its own cluster), whose time over the plain loop's, per
  member, is the Dask path's overhead per member.

Then the start-up: ``import davinci_fluids`` and ``import davinci_fluids.api`` in a fresh
interpreter, and ``davinci --version`` / ``davinci validate`` as processes (median of 5).

Usage: ``python benchmarks/bench_sweep.py [--members 16] [--no-write]``; about 6 min on 2
cores; updates section "Sweeps and start-up" of RESULTS.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from _common import cpu_snapshot, finish, other_load

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from cli_helpers import SMALL  # noqa: E402  (the tests' small channel)

import davinci_fluids as dv
from davinci_fluids.io.config import apply_overrides, config_to_toml, parse_config
from davinci_fluids.studies import sweeps
from davinci_fluids.studies.sweeps import SweepSpec, run_member

RESULTS = Path(__file__).resolve().parent / "RESULTS.md"
BASE = SMALL + "[output]\nfigures = false\n"


#: member sizes: (label, overrides of the base config)
SIZES = {
    "small (200 cells, 50 steps)": [],
    "medium (2000 cells, 400 steps)": ["geometry.cells=2000", "run.dt=1.25e-4"],
}


def _members(n: int) -> tuple[SweepSpec, list]:
    spec = SweepSpec(BASE, {"material.friction": [round(0.2 + 0.05 * i, 4) for i in range(n)]})
    return spec, spec.members()


def _products(spec: SweepSpec, records: list[dict], out: Path) -> None:
    """The sweep's products from the members' records, as ``dv.sweep`` makes them."""
    members = spec.members()
    for m, record in zip(members, records, strict=True):
        assert record["status"] == "complete", record
        m.take(record)
    # the members' directories are where the sweep keeps them: out/members/NAME
    sweeps._write_products(spec, members, out, "auto")


def _loop(base: Path, spec: SweepSpec, out: Path) -> float:
    t0 = time.perf_counter()
    records = [run_member(str(base), m.overrides(), str(out / sweeps.MEMBERS_DIR / m.name))
               for m in spec.members()]  # fmt: skip
    _products(spec, records, out)
    return time.perf_counter() - t0


def _futures(base: Path, spec: SweepSpec, out: Path, workers: int) -> float:
    members = spec.members()
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as pool:
        records = list(pool.map(run_member, [str(base)] * len(members),
                                [m.overrides() for m in members],
                                [str(out / sweeps.MEMBERS_DIR / m.name) for m in members]))  # fmt: skip
    _products(spec, records, out)
    return time.perf_counter() - t0


def _dask(base: Path, spec: SweepSpec, out: Path, workers: int, scheduler=None) -> float:
    t0 = time.perf_counter()
    dv.sweep(base, spec.vary, out, workers=workers, progress=False, scheduler=scheduler)
    return time.perf_counter() - t0


def _dask_warm(base: Path, spec: SweepSpec, out: Path, workers: int) -> float:
    """The sweep on a local cluster (the one ``dv.sweep`` would start) started beforehand."""
    client = sweeps._client(None, workers, len(spec.members()))
    try:
        client.wait_for_workers(workers)
        return _dask(base, spec, out, workers, scheduler=client.cluster.scheduler_address)
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()


def _median_process(argv: list[str], n: int = 5) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        subprocess.run(argv, check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=16)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    cores = len(os.sched_getaffinity(0))
    start = cpu_snapshot()
    tmp = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    results = {}
    try:
        for label, size in SIZES.items():
            base = tmp / f"base-{len(results)}.toml"
            base.write_text(
                config_to_toml(parse_config(apply_overrides(tomllib.loads(BASE), size)))
            )
            spec, members = _members(args.members)
            # numba's kernels loaded in this process before the plain loop is timed
            run_member(str(base), members[0].overrides(), str(tmp / f"warm{len(results)}"))
            out = tmp / f"size{len(results)}"
            results[label] = {
                "plain loop (this process)": _loop(base, spec, out / "loop"),
                f"concurrent.futures, {cores} processes": _futures(base, spec, out / "fut",
                                                                   cores),
                f"davinci_fluids.sweep, its own Dask local cluster, {cores} workers": _dask(
                    base, spec, out / "dask", cores),
                f"davinci_fluids.sweep, a running Dask local cluster, {cores} workers":
                    _dask_warm(base, spec, out / "daskwarm", cores),
                "davinci_fluids.sweep, its own Dask local cluster, 1 worker": _dask(
                    base, spec, out / "dask1", 1),
            }  # fmt: skip
        py = sys.executable
        davinci = [py, "-m", "davinci_fluids"]
        startup = {
            "import davinci_fluids": _median_process([py, "-c", "import davinci_fluids"]),
            "import davinci_fluids.api (NumPy, pydantic, numba; xarray and SciPy's analysis "
            "on first use)": _median_process([py, "-c", "import davinci_fluids.api"]),
            "python -c pass (the interpreter alone)": _median_process([py, "-c", "pass"]),
            "davinci --version": _median_process([*davinci, "--version"]),
            "davinci validate (a 200-cell channel)": _median_process(
                [*davinci, "validate", str(tmp / "base-0.toml")]),
        }  # fmt: skip
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    end = cpu_snapshot()
    n = args.members
    lines = [
        f"- date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}",
        f"- CPU: {platform.processor() or platform.machine()}; cores: {cores}",
        f"- Python {platform.python_version()}, davinci-fluids {dv.__version__}",
        f"- {n} members of the channel of `tests/cli_helpers.SMALL` (6 snapshots, no figures) "
        f"at two sizes, friction 0.2 to {0.2 + 0.05 * (n - 1):.2f}; every path calls "
        "`run_member` (the CLI's run path) and makes the sweep's products (members.csv, "
        "fits.csv, thresholds.csv, sweep.nc, sweep_fits.png). The load estimate counts the "
        "workers of the futures and Dask paths as other processes, so its warning does not "
        "apply here.",
    ]
    for label, times in results.items():
        loop = times["plain loop (this process)"]
        one = times["davinci_fluids.sweep, its own Dask local cluster, 1 worker"]
        lines += ["", f"**{label}**", "",
                  "| path | wall s | members / s | × plain loop throughput |",
                  "|---|---:|---:|---:|"]  # fmt: skip
        lines += [
            f"| {name} | {t:.2f} | {n / t:.2f} | {loop / t:.2f} |" for name, t in times.items()
        ]
        lines += ["", f"Dask path overhead per member (1-worker sweep minus plain loop, over {n}):"
                  f" {(one - loop) / n * 1e3:.0f} ms, cluster start and worker start-up included;"
                  f" a member takes {loop / n * 1e3:.0f} ms in the warm loop, products included."]  # fmt: skip
    lines += ["", "Reading: the futures path forks its processes from this warm process, so it pays no "
              "start-up; a Dask sweep that starts its own cluster pays the cluster's start (the "
              "fork server, a fresh interpreter that imports the package, xarray, SciPy and the "
              "channel's kernel once for all workers, then the scheduler and one nanny per "
              "worker: the difference between its two rows), which a long-lived cluster "
              "(`--scheduler` / `DAVINCI_SCHEDULER`, or a notebook's) pays once. Forking the "
              "workers from the sweep's own process, as the futures path does, is not done: that "
              "process runs Dask's event-loop threads, and a fork of a threaded process can "
              "deadlock."]  # fmt: skip
    lines += ["", "| start-up (median of 5 processes) | s |", "|---|---:|"]
    lines += [f"| {name} | {t:.3f} |" for name, t in startup.items()]
    text = "\n".join(lines)
    print(text)
    finish(text, section="## Sweeps and start-up", path=RESULTS, wall=end[2] - start[2],
           others=other_load(start, end), write=not args.no_write)  # fmt: skip


if __name__ == "__main__":
    main()
