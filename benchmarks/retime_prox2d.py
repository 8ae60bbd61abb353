#!/usr/bin/env python
"""Re-time one row of the 2D prox benchmark: ours against one peer setting, alternately.

``bench_prox2d.py`` times our solve with a single call wherever ours and the peer's chosen
setting together cost more than its ``--retime-s`` (8 s), so a load spike during that one call
moves the ratio.  This script repeats such a row: ``--reps`` alternating calls of
``tv2d(f, lam, scheme="iso", tol=TOL)`` and of the peer at its iteration count K, on the same
image and size, and reports the medians (the gaps are those of the main run: both solvers are
deterministic at fixed settings, and ours certifies its own).  It writes (or replaces) the
section "## 2D prox: re-timed rows" of RESULTS.md, one line per call of this script's case.

Usage::

    benchmarks/.venv-peers/bin/python benchmarks/retime_prox2d.py --image noisy --n 512 \\
        --tol 1e-6 --peer pyproximal --k 2435
"""

from __future__ import annotations

import argparse
import re
import sys
import time

import numpy as np
from _common import cpu_snapshot, other_load, write_section
from bench_prox2d import IMAGES, RESULTS, machine_info, run_ours, run_pyprox, run_skimage, warmup

SECTION = "## 2D prox: re-timed rows"


INTRO = (
    "Rows of the section above whose single-call timing of ours decided the goal, re-timed "
    "with `benchmarks/retime_prox2d.py` (medians of alternating calls, same process, same "
    "arrays; the peer at the K the main run chose, whose gap it certified there)."
)


def update_section(line: str, tag: str, path) -> None:
    """Put ``line`` into the section, replacing the earlier line of the same case (``tag``)."""
    text = path.read_text() if path.exists() else ""
    m = re.search(rf"^{re.escape(SECTION)}\s*$(.*?)(?=^## |\Z)", text, re.M | re.S)
    kept = [] if m is None else [
        ln for ln in m.group(1).splitlines() if ln.startswith("- ") and not ln.startswith(tag)
    ]  # fmt: skip
    write_section(SECTION, f"{INTRO}\n\n" + "\n".join([*kept, line]), path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--image", choices=[img.key for img in IMAGES], required=True)
    ap.add_argument("--n", type=int, required=True)
    ap.add_argument("--tol", type=float, required=True)
    ap.add_argument("--peer", choices=["pyproximal", "skimage"], required=True)
    ap.add_argument("--k", type=int, required=True, help="the peer's iteration count")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    img = next(i for i in IMAGES if i.key == args.image)
    f, lam = img.make(args.n)
    log = print
    log(machine_info())
    warmup(log)
    peer_call = run_pyprox if args.peer == "pyproximal" else run_skimage
    ours_t, peer_t, loads = [], [], []
    t0 = time.perf_counter()
    for rep in range(args.reps):
        s0 = cpu_snapshot()
        r = run_ours(f, lam, scheme="iso", tol=args.tol, max_iter=200_000)
        if not r.ok:
            print(f"ours did not converge: {r.note}", file=sys.stderr)
            return 1
        ours_t.append(r.t)
        _, tp = peer_call(f, lam, args.k)
        peer_t.append(tp)
        loads.append(other_load(s0, cpu_snapshot()))
        log(f"rep {rep}: ours {r.t:.2f} s ({r.iters} it, gap {r.gap:.2e}), "
            f"{args.peer} K={args.k} {tp:.2f} s")  # fmt: skip
    wall = time.perf_counter() - t0
    mo, mp = float(np.median(ours_t)), float(np.median(peer_t))
    line = (
        f"- {args.image} {args.n}², gap {args.tol:.0e}: ours iso {mo:.2f} s (calls "
        f"{', '.join(f'{t:.2f}' for t in ours_t)} s), {args.peer} K = {args.k} {mp:.1f} s (calls "
        f"{', '.join(f'{t:.1f}' for t in peer_t)} s): {mp / mo:.1f}× "
        f"({'PASS' if mp / mo >= 10 else 'FAIL'} ≥ 10×); {args.reps} alternating calls, "
        f"{wall:.0f} s, other processes' load at most {max(loads):.2f} cores; "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}"
    )
    log(line)
    if not args.no_write:
        update_section(line, f"- {args.image} {args.n}², gap {args.tol:.0e}:", RESULTS)
        log(f"wrote section '{SECTION}' of {RESULTS}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
