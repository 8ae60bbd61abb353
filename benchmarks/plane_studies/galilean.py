"""Study 2: Galilean invariance. Periodic [0,1]^2, BUMP, friction 0.3, strain_rate, LOG_P1,
tol 1e-6 (--tolerance), transport order 2 (--order); run A: BUMP; run B: BUMP + (V, 0),
V = 0.5; t_end = 0.125 -> shift N/16 cells. Loop dt = t_end / (N/2) (the solver substeps by
the advective CFL 0.4). Usage: galilean.py 16 32 64 [--tolerance 1e-8] [--order 1]."""

import argparse
import time

import numpy as np
from common import galilean_pair

V, T = 0.5, 0.125
parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("cells", type=int, nargs="*", default=[16, 32])
parser.add_argument("--tolerance", type=float, default=1e-6)
parser.add_argument("--order", type=int, default=2, choices=(1, 2))
args = parser.parse_args()
print(f"tolerance {args.tolerance:g}, order {args.order}")
out = []
for n in args.cells:
    dt = T / (n // 2)
    t0 = time.perf_counter()
    a, b, s = galilean_pair(n, V, T, args.tolerance, args.order)
    assert abs(float(a.time[-1]) - T) < 1e-12 and abs(float(b.time[-1]) - T) < 1e-12
    res = dict(
        n=n,
        shift=s,
        dt=dt,
        subA=int(a.step_substeps.sum()),
        subB=int(b.step_substeps.sum()),
        wall=time.perf_counter() - t0,
    )
    h2 = 1.0 / n**2
    for name, off in (("density", 0.0), ("velocity_x", V), ("velocity_y", 0.0)):
        fa = np.roll(a[name].values[-1], s, axis=0)
        fb = b[name].values[-1] - off
        d = fb - fa
        res[name] = (np.abs(d).max(), np.abs(d).sum() * h2, np.abs(fa - a[name].values[0]).max())
    out.append(res)
    print(res, flush=True)
print(
    "| N | shift [cells] | substeps A/B | density max | density L1 | v_x max | v_x L1 | v_y max | v_y L1 |"
)
for r in out:
    print(
        f"| {r['n']} | {r['shift']} | {r['subA']}/{r['subB']} | "
        + " | ".join(
            f"{r[k][0]:.3e} | {r[k][1]:.3e}" for k in ("density", "velocity_x", "velocity_y")
        )
        + " |"
    )
for i in range(1, len(out)):
    print(
        "order",
        out[i]["n"],
        {
            k: (np.log2(out[i - 1][k][0] / out[i][k][0]), np.log2(out[i - 1][k][1] / out[i][k][1]))
            for k in ("density", "velocity_x", "velocity_y")
        },
    )
for r in out:
    print(
        "change of the field itself over the run (max):",
        r["n"],
        {k: r[k][2] for k in ("density", "velocity_x", "velocity_y")},
    )
