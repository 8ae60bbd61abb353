"""Start-up against an earlier tree (issue 12: halve ``import davinci_fluids`` and the CLI's
start-up): the same commands as fresh processes, the current tree and the earlier one
alternating, median of 7 each.

The earlier tree is a source directory put first on ``PYTHONPATH`` (for example
``git worktree add /tmp/before <commit>`` and ``--baseline /tmp/before/src``), in the same
virtual environment, so only the package's own code differs.

Usage: ``python benchmarks/bench_startup.py --baseline SRC [--label TEXT] [--no-write]``;
about 1 min; updates section "Start-up against an earlier tree" of RESULTS.md.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import cpu_snapshot, finish, other_load

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from cli_helpers import SMALL  # noqa: E402  (the tests' small channel)

RESULTS = Path(__file__).resolve().parent / "RESULTS.md"


def _time(argv: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, env=env, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True, help="the earlier tree's src directory")
    ap.add_argument("--label", default="the earlier tree", help="what the baseline is")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    py = sys.executable
    start = cpu_snapshot()
    with tempfile.TemporaryDirectory() as tmp:
        channel = Path(tmp) / "channel.toml"
        channel.write_text(SMALL)
        duct = Path(tmp) / "duct.toml"
        subprocess.run([py, "-m", "davinci_fluids", "init", "duct", "--out", str(duct)],
                       check=True, capture_output=True)  # fmt: skip
        cases = {
            "import davinci_fluids": ["-c", "import davinci_fluids"],
            "import davinci_fluids.api": ["-c", "import davinci_fluids.api"],
            "davinci --version": ["-m", "davinci_fluids", "--version"],
            "davinci validate (a 200-cell channel)": ["-m", "davinci_fluids", "validate",
                                                      str(channel)],
            "davinci validate (the duct starter, 64² disk)": ["-m", "davinci_fluids",
                                                              "validate", str(duct)],
        }  # fmt: skip
        now_env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        before_env = dict(now_env, PYTHONPATH=str(Path(args.baseline).resolve()))
        rows = []
        for name, argv in cases.items():
            before, now = [], []
            for _ in range(args.repeats):
                before.append(_time([py, *argv], before_env))
                now.append(_time([py, *argv], now_env))
            b, n = statistics.median(before), statistics.median(now)
            rows.append(f"| {name} | {b:.3f} | {n:.3f} | {b / n:.2f} |")
    end = cpu_snapshot()
    lines = [
        f"- date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; baseline: {args.label}",
        f"- median of {args.repeats} fresh processes each, the two trees alternating, one "
        "virtual environment; the load estimate counts the measured processes as other "
        "processes, so its warning does not apply here",
        "",
        "| command | before [s] | now [s] | before / now |",
        "|---|---:|---:|---:|",
        *rows,
    ]
    text = "\n".join(lines)
    print(text)
    finish(text, section="## Start-up against an earlier tree", path=RESULTS,
           wall=end[2] - start[2], others=other_load(start, end), write=not args.no_write)  # fmt: skip


if __name__ == "__main__":
    main()
