"""Study 6: the cost of a plane step after the first, the benchmark's flow run for longer.

The flow and settings of ``benchmarks/bench_plane.py`` (periodic box, log law LOG_P1,
strain_rate, friction 0.3, tolerance 1e-6, the bump BUMP, dt = 0.9·0.4·h/1.5: one CFL
substep per loop step), compiled dual loop, ``steps`` loop steps at ``n``²; prints the
iterations and the seconds of every loop step.  The two-step benchmark is dominated by the
cold first step; the later ones start from the previous step's dual.

Usage (from the repository root, dev venv)::

    python benchmarks/plane_studies/long_run.py 256 6
"""

import sys
import time

from common import BUMP, plane_solver, run_plane

import davinci_fluids.solvers.plane.solver as plane_solver_mod

n, steps = int(sys.argv[1]), int(sys.argv[2])
progress = False
times: list[float] = []
step = plane_solver_mod.PlaneSolver.step


def timed(self, *args, **kwargs):
    t0 = time.perf_counter()
    report = None
    try:
        report = step(self, *args, **kwargs)
        return report
    finally:
        times.append(time.perf_counter() - t0)
        if progress and report is not None:  # a long run says how far it got, step by step
            cert, terms = report.certificate, report.terms
            print(f"step {len(times)}: {times[-1]:.2f} s, {cert.iterations} iterations, "
                  f"{float(terms['substeps'].values):.0f} substeps, gap {cert.gap:.2e}", flush=True)  # fmt: skip


plane_solver_mod.PlaneSolver.step = timed
warm = plane_solver((8, 8), friction=0.3, tolerance=1e-6)  # imports and numba's cache
run_plane(warm, BUMP, t_end=0.01, dt=0.01)
times.clear()
progress = steps > 20
solver = plane_solver((n, n), friction=0.3, tolerance=1e-6)
dt = 0.9 * 0.4 / n / 1.5
t0 = time.perf_counter()
ds = run_plane(solver, BUMP, t_end=steps * dt, dt=dt, snapshots=2)
print(f"{n}², {steps} steps: wall {time.perf_counter() - t0:.1f} s")
print("iterations per step", ds.step_iterations.values.tolist())
print("s per step", [round(x, 2) for x in times])
