"""Study 3: shear cell. x periodic, nx = 4 square cells, y in [0, 1], frictional walls gamma_w 0.5,
V = -1 bottom / +1 top, density 1, v0 = 0, gamma 0.5, LOG_P1, strain_rate, tol 1e-6."""

import os
import sys
import time

import numpy as np
from common import plane_solver, run_plane, walls_of

from davinci_fluids.model.boundary import Wall

GW = float(os.environ.get("GW", "0.5"))
T = float(sys.argv[1]) if len(sys.argv) > 1 else 1.0
rows = []
for ny in [int(a) for a in sys.argv[2:]] or [16, 32, 64]:
    h = 1.0 / ny
    walls = walls_of(
        "shear",
        bottom=Wall(type="frictional", friction=GW, velocity=-1.0, side="bottom"),
        top=Wall(type="frictional", friction=GW, velocity=1.0, side="top"),
    )
    s = plane_solver((4, ny), x=(0.0, 4 * h), walls=walls, friction=0.5, tolerance=1e-6)
    dt = 0.9 * 0.4 * h
    t0 = time.perf_counter()
    ds = run_plane(s, ["0", "0"], t_end=T, dt=dt, snapshots=11)
    wall = time.perf_counter() - t0
    t = ds.time.values
    vx = ds.velocity_x.values.mean(axis=1)  # (time, ny)
    yc = (np.arange(ny) + 0.5) * h
    prof = vx[-1]
    g = np.abs(np.diff(prof)) / h
    band = (g > 0.1 * g.max()).sum() * h if g.max() > 0 else 0.0
    band50 = (g > 0.5 * g.max()).sum() * h if g.max() > 0 else 0.0
    Lx = 4 * h
    ww = ds.work_walls.values
    fd = ds.friction_dissipation.values
    rate_w = (ww[-1] - ww[-2]) / (t[-1] - t[-2])
    rate_f = (fd[-1] - fd[-2]) / (t[-1] - t[-2])
    tau = rate_w / (2.0 * Lx)
    ke = ds.kinetic_energy.values
    flux = prof.sum() * h
    absflux = np.abs(prof).sum() * h
    dprof = np.abs(vx[-1] - vx[-2]).max()
    r = dict(
        ny=ny,
        dt=dt,
        steps=int(ds.sizes["step"]),
        sub=int(ds.step_substeps.sum()),
        wall=wall,
        band10=band,
        band50=band50,
        gmax=g.max(),
        tau=tau,
        rate_f=rate_f / (2 * Lx),
        flux=flux,
        absflux=absflux,
        slip_top=1 - prof[-1],
        slip_bot=prof[0] + 1,
        change_last=dprof,
        ke=ke[-1],
        ke_prev=ke[-2],
        iters=float(ds.step_iterations.sum() / ds.step_substeps.sum()),
    )
    rows.append(r)
    print(r, flush=True)
    print("profile", ny, np.array2string(prof, precision=3, max_line_width=200))
print(
    "| ny | steps | band >10% [y] | band >50% [y] | max dvx/dy | wall stress (work_walls rate / 2Lx) | friction dissipation rate / 2Lx | ∫vx dy | ∫|vx| dy | slip top | max change of v_x over last 0.1 | FISTA it/substep |"
)
for r in rows:
    print(
        f"| {r['ny']} | {r['steps']} | {r['band10']:.4f} | {r['band50']:.4f} | {r['gmax']:.3g} | {r['tau']:.4f} | {r['rate_f']:.4f} | {r['flux']:.2e} | {r['absflux']:.4f} | {r['slip_top']:.4f} | {r['change_last']:.2e} | {r['iters']:.0f} |"
    )
