"""Study 4: strain_rate vs paper on BUMP, periodic 32^2, friction 0.3, LOG_P1, tol 1e-6,
t_end 0.05, dt 0.0075 (one CFL substep per loop step at max|u|+max|w| = 1.5)."""

import time

import numpy as np
from common import BUMP, plane_solver, run_plane

n, T, dt = 32, 0.05, 0.9 * 0.4 / 32 / 1.5
R = {}
for c in ("strain_rate", "paper"):
    t0 = time.perf_counter()
    R[c] = run_plane(
        plane_solver((n, n), friction=0.3, tolerance=1e-6, closure=c),
        BUMP,
        t_end=T,
        dt=dt,
        snapshots=2,
    )
    print(
        c,
        "wall",
        time.perf_counter() - t0,
        "substeps",
        int(R[c].step_substeps.sum()),
        "iterations",
        int(R[c].step_iterations.sum()),
        flush=True,
    )
a, b = R["strain_rate"], R["paper"]
h = 1.0 / n
xc = (np.arange(n) + 0.5) * h
r = np.hypot(*np.meshgrid(xc - 0.5, xc - 0.5, indexing="ij"))
near, far = r < 0.15, r > 0.3
for k in ("density", "velocity_x", "velocity_y"):
    d = b[k].values[-1] - a[k].values[-1]
    i = np.unravel_index(np.abs(d).argmax(), d.shape)
    print(
        f"{k}: max {np.abs(d).max():.3e} at (x,y)=({xc[i[0]]:.3f},{xc[i[1]]:.3f}) r={r[i]:.3f}; L2 {np.sqrt((d**2).sum() * h * h):.3e}; "
        f"max near r<0.15 {np.abs(d[near]).max():.3e}; max far r>0.3 {np.abs(d[far]).max():.3e}; field max {np.abs(a[k].values[-1]).max():.3g}"
    )
for c, ds in R.items():
    pt = ds.plug_time.values
    for tt in np.unique(pt):
        sel = pt == tt
        ar = ds.plug_area.values[sel]
        print(c, f"t={tt:.4f} plugs {sel.sum()} total area {ar.sum():.4f} largest {ar.max():.4f}")
    print(
        c,
        "outer failures",
        int(ds.step_outer_failures.sum()),
        "of substeps",
        int(ds.step_substeps.sum()),
        "max residual",
        np.nanmax(ds.step_residual.values)
        if np.any(np.isfinite(ds.step_residual.values))
        else "nan",
        "residuals",
        ds.step_residual.values,
        "it/substep",
        ds.step_iterations.values / ds.step_substeps.values,
    )
