"""Study 5: closed free-slip box, gravity (0,-9.81), power law rho_c 2, n 2, P0 in argv,
friction 0.02, 8^2, dt 0.04, tol 1e-8 (as the test), t_end argv."""

import sys
import time

import numpy as np
from common import plane_solver, run_plane

from davinci_fluids.model.pressure import make_equation_of_state

T = float(sys.argv[1])
n = int(sys.argv[2])
for P0 in [float(a) for a in sys.argv[3:]]:
    eos = make_equation_of_state("power", max_density=2.0, scale=P0, exponent=2)
    s = plane_solver(
        (n, n),
        walls="box",
        eos=eos,
        friction=(0.4 / P0 if __import__("os").environ.get("SCALED") else 0.02),
        gravity=(0.0, -9.81),
        tolerance=1e-8,
    )
    t0 = time.perf_counter()
    ds = run_plane(s, ["0", "0"], t_end=T, dt=0.04, snapshots=int(round(T / 0.04)) + 1)
    wall = time.perf_counter() - t0
    h = 1.0 / n
    rho0 = ds.density.values[0]
    rho = ds.density.values[-1]
    c0 = float(np.max(eos.sound_speed(rho0)))
    cb = float(np.max(eos.sound_speed(rho[:, 0])))
    it = ds.step_iterations.values
    sub = ds.step_substeps.values
    ke = ds.kinetic_energy.values
    print(
        f"P0={P0:g}: wall {wall:.1f}s steps {len(it)} substeps {int(sub.sum())} c(t=0)={c0:.3g} c_bottom(end)={cb:.3g} "
        f"C0={c0 * 0.04 / h:.3g} C_bottom={cb * 0.04 / h:.3g} mean it/substep {it.sum() / sub.sum():.0f} max {int((it / sub).max())} "
        f"first3 {list((it / sub)[:3].astype(int))} last3 {list((it / sub)[-3:].astype(int))} KE peak {ke.max():.3e} at t={float(ds.time[ke.argmax()]):.2f} "
        f"KE end {ke[-1]:.3e} ratio {ke[-1] / ke.max():.2e} rho bottom/top {rho[:, 0].mean():.4f}/{rho[:, -1].mean():.4f} max rho {rho.max():.4f} "
        f"max gap {ds.step_gap.values.max():.2e}",
        flush=True,
    )
    print("  KE:", np.array2string(ke, precision=2, max_line_width=250))
