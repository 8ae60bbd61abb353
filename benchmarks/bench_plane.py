#!/usr/bin/env python
"""Benchmark of the plane solver (``davinci_fluids.solvers.plane``, issue 10).

The flow (representative of the plane's tests, ``tests/solvers/test_plane.py``): a periodic
box [0, 1]², uniform density 1, the log law of ``tests/plane_helpers.LOG_P1`` (P(1) = 1 at
ρ_c = 2), ``closure = "strain_rate"``, friction γ = 0.3, certified relative gap 1e-6, and the
velocity bump ``BUMP = (0.5 f, f)``, ``f = exp(-20 r²)`` about the centre.  The loop step is
``dt = 0.9 · cfl · h / (max|u| + max|w|)`` so that each loop step is about one CFL substep.

Timed with ``time.perf_counter`` wrappers put around (each counted once, nested calls of the
same block are not counted twice):

* ``step``: ``PlaneSolver.step`` (one loop step: its substeps);
* ``transport``: ``transport.advect_momentum``;
* ``implicit``: ``implicit.implicit_step`` (one convex problem per substep), inside it
  ``pressure`` (every method of ``StoredEnergy``: ``proxdual`` with the law's
  ``solve_shifted``, the Fenchel–Young gap terms, ...), ``friction`` (every method of
  ``GroupNorm`` and ``WallTerm``: the projections and gap terms) and ``sparse`` (the
  ``SparseOperator`` products ``apply``/``adjoint``/``apply_abs``); the rest of
  ``implicit`` is the FISTA vector algebra, gap checks and the step's setup.

Then the duct's solver on a comparable scalar problem on the same grid: one
``davinci_fluids.prox.tv2d`` solve (periodic, ``mass = ρ h²``, ``λ = Δt γ p h`` with p = 1
as the duct builds it, the bump's y component as data, tol 1e-6), best of 3 after a warm-up
call, against the mean plane implicit step of the run.

Usage::

    python benchmarks/bench_plane.py                  # ~1 min: 32² and 64², 3 steps
    python benchmarks/bench_plane.py --cells 128 256 --steps 3 --write
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))

from _common import cpu_snapshot, finish, other_load  # noqa: E402
from plane_helpers import plane_solver, run_plane  # noqa: E402

import davinci_fluids.solvers.plane.solver as plane_solver_mod  # noqa: E402
from davinci_fluids.prox import operators  # noqa: E402
from davinci_fluids.prox.tv2d import tv2d  # noqa: E402
from davinci_fluids.solvers.plane import _dual_kernel, energy, mac  # noqa: E402

_F = "exp(-20*((x-0.5)**2+(y-0.5)**2))"
BUMP = [f"0.5*{_F}", _F]  # as in tests/solvers/test_plane.py

SECTION = "## The plane (issue 10)"

TIMES: dict[str, float] = defaultdict(float)
CALLS: dict[str, int] = defaultdict(int)
_DEPTH: dict[str, int] = defaultdict(int)


def _timed(block: str, fn):
    def wrapper(*args, **kwargs):
        if _DEPTH[block]:
            return fn(*args, **kwargs)
        _DEPTH[block] += 1
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            TIMES[block] += time.perf_counter() - t0
            CALLS[block] += 1
            _DEPTH[block] -= 1

    wrapper.__wrapped__ = fn
    return wrapper


def instrument() -> None:
    """Put the timers around the blocks (module docstring)."""
    mod = plane_solver_mod
    mod.implicit_step = _timed("implicit", mod.implicit_step)
    mod.advect_momentum = _timed("transport", mod.advect_momentum)
    mod.PlaneSolver.step = _timed("step", mod.PlaneSolver.step)
    for cls, block in ((energy.StoredEnergy, "pressure"), (operators.GroupNorm, "friction"),
                       (operators.WallTerm, "friction")):  # fmt: skip
        for name in ("__call__", "prox", "proxdual", "project", "conjugate",
                     "fenchel_young", "sensitivity"):  # fmt: skip
            if name in cls.__dict__:
                setattr(cls, name, _timed(block, cls.__dict__[name]))
    for name in ("apply", "adjoint", "apply_abs"):
        setattr(mac.SparseOperator, name, _timed("sparse", mac.SparseOperator.__dict__[name]))
    call = _dual_kernel.CompiledInnerLoop.__call__
    _dual_kernel.CompiledInnerLoop.__call__ = _timed("compiled", call)


def reset() -> None:
    TIMES.clear()
    CALLS.clear()


def loop_dt(n: int, cfl: float = 0.4) -> float:
    """One CFL substep per loop step for the bump (max|u| + max|w| = 1.5)."""
    return 0.9 * cfl * (1.0 / n) / 1.5


def bench_one(n: int, steps: int, friction: float, tol: float, compiled: bool = True) -> dict:
    dt = loop_dt(n)
    solver = plane_solver((n, n), friction=friction, tolerance=tol)
    solver.compiled = compiled
    reset()
    t0 = time.perf_counter()
    ds = run_plane(solver, BUMP, t_end=steps * dt, dt=dt, snapshots=2)
    wall = time.perf_counter() - t0
    nsteps = int(ds.sizes["step"])
    sub = int(ds.step_substeps.values.sum())
    it = ds.step_iterations.values
    row = dict(n=n, dt=dt, steps=nsteps, substeps=sub, wall=wall, **dict(TIMES), loop=compiled,
               fields={k: ds[k].values.copy() for k in ("density", "velocity_x", "velocity_y")},
               calls=dict(CALLS), iters=float(it.sum()) / max(sub, 1),
               gap=float(ds.step_gap.values.max()))  # fmt: skip
    # tv2d on the comparable scalar problem (same grid, weights, data, tolerance)
    h = 1.0 / n
    xc = (np.arange(n) + 0.5) * h
    X, Y = np.meshgrid(xc, xc, indexing="ij")
    f = np.exp(-20 * ((X - 0.5) ** 2 + (Y - 0.5) ** 2))
    kw = dict(mass=h * h, tol=tol, periodic=(True, True))
    lam = dt * friction * 1.0 * h
    tv2d(f, lam, **kw)  # warm-up (numba)
    best, info = np.inf, None
    for _ in range(3):
        t = time.perf_counter()
        _, info = tv2d(f, lam, **kw)
        best = min(best, time.perf_counter() - t)
    row.update(tv2d=best, tv2d_iters=info.iterations, tv2d_gap=info.gap)
    return row


def table(rows: list[dict]) -> str:
    head = ("| cells | dual loop | dt | steps (substeps) | steps/s | s/step | transport [s/substep] | "
            "implicit [s/substep] | compiled loop | pressure | friction | sparse products | rest of implicit "
            "| FISTA it./substep | tv2d [s] (it.) | implicit / tv2d | Python / compiled |")  # fmt: skip
    out = [head, "|" + "---:|" * 17]
    python = {r["n"]: r for r in rows if not r["loop"]}
    for r in rows:
        s = max(r["substeps"], 1)
        imp = r.get("implicit", 0.0)
        parts = [r.get(k, 0.0) for k in ("compiled", "pressure", "friction", "sparse")]
        rest = imp - sum(parts)
        pc = [f"{100 * p / imp:.0f} %" if imp > 0 else "-" for p in (*parts, rest)]
        imp_s = imp / s
        ref = python.get(r["n"]) if r["loop"] else None
        ratio = f"{ref['step'] / r['step']:.2f}" if ref else "-"
        out.append(
            f"| {r['n']}² | {'compiled' if r['loop'] else 'Python'} | {r['dt']:.3g} | "
            f"{r['steps']} ({r['substeps']}) | "
            f"{r['steps'] / r['step']:.3g} | {r['step'] / r['steps']:.3g} | "
            f"{r.get('transport', 0.0) / s:.3g} | {imp_s:.3g} | {pc[0]} | {pc[1]} | {pc[2]} | "
            f"{pc[3]} | {pc[4]} | {r['iters']:.0f} | {r['tv2d']:.3g} ({r['tv2d_iters']}) | "
            f"{imp_s / r['tv2d']:.3g} | {ratio} |"
        )
    return "\n".join(out)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--cells", type=int, nargs="+", default=[32, 64])
    ap.add_argument("--steps", type=int, default=3, help="loop steps per grid")
    ap.add_argument("--friction", type=float, default=0.3)
    ap.add_argument("--tolerance", type=float, default=1e-6)
    ap.add_argument("--write", action="store_true", help="write the section of RESULTS.md")
    ap.add_argument("--results", type=Path, default=HERE / "RESULTS.md")
    args = ap.parse_args(argv)
    instrument()
    for compiled in (False, True):
        bench_one(8, 1, args.friction, args.tolerance, compiled)  # warm-up: imports, numba
    a = cpu_snapshot()
    rows = []
    for n in args.cells:
        # the Python loop (the readable twin) and the compiled loop, side by side on one grid
        for compiled in (False, True):
            rows.append(bench_one(n, args.steps, args.friction, args.tolerance, compiled))
            print(table(rows[-2:] if compiled else rows[-1:]).splitlines()[-1], flush=True)
        # the compiled loop multiplies the strain node groups matrix-free since stop 23: its
        # fields equal the twin's to round-off, not bit for bit
        diff = max(float(np.max(np.abs(rows[-1]["fields"][k] - rows[-2]["fields"][k])))
                   / max(float(np.max(np.abs(rows[-2]["fields"][k]))), 1e-300)
                   for k in rows[-1]["fields"])  # fmt: skip
        print(f"{n}²: compiled against Python fields, max relative difference {diff:.1e}",
              flush=True)  # fmt: skip
        rows[-1]["difference"] = diff
    b = cpu_snapshot()
    text = table(rows)
    date = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    notes = (
        f"- date: {date}; cores: 2; `benchmarks/bench_plane.py --cells "
        f"{' '.join(map(str, args.cells))} --steps {args.steps}`\n"
        f"- periodic box, log law LOG_P1, strain_rate closure, BUMP, friction "
        f"{args.friction}, tolerance {args.tolerance:g}, dt = 0.9·0.4·h/1.5\n"
        "- compiled loop / pressure / friction / sparse / rest: shares of the implicit solve's "
        "time (with the compiled loop, the last four are the gap checks, the polish and the setup)\n"
        "- Python / compiled: s/step of the Python loop (the readable twin) over the compiled "
        "loop's, the same grid in the same run; fields of the two, largest difference "
        "relative to the field's maximum: "
        + ", ".join(
            f"{r['n']}² {r.get('difference', float('nan')):.1e}" for r in rows if r["loop"]
        )
    )
    print()
    print(text)
    finish(notes + "\n\n" + text, section=SECTION, path=args.results, wall=b[2] - a[2],
           others=other_load(a, b), write=args.write)  # fmt: skip


if __name__ == "__main__":
    main()
