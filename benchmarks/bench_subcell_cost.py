"""Duct run cost with and without the sub-cell plug edges and shape moments, side by side (same
process)."""

import time
import tomllib
from pathlib import Path

import numpy as np

import davinci_fluids as dv
import davinci_fluids.analysis.plugs2d as P

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "duct_paraboloid.toml"
real = P.subcell_plug_fraction
real_shape = P.subcell_shape


def cheap(u, plug, mask, dx, dy, periodic=(False, False)):
    """The fused cells only (the table as before the sub-cell edges)."""
    return np.asarray(plug, float)


def no_shape(*args, **kwargs):
    """No shape moments (the table as before them)."""
    return float("nan"), float("nan")


cfg = tomllib.loads(EXAMPLE.read_text())
cfg["output"] = {"figures": False}
for cells in (64, 128):
    cfg["geometry"]["cells"] = [cells, cells]
    res = {}
    for name, fn, shape in (
        ("cells only", cheap, no_shape),
        ("sub-cell", real, real_shape),
        ("cells only ", cheap, no_shape),
        ("sub-cell ", real, real_shape),
    ):
        P.subcell_plug_fraction = fn
        P.subcell_shape = shape
        t0 = time.perf_counter()
        ds = dv.run(cfg)
        res.setdefault(name.strip(), []).append(time.perf_counter() - t0)
    a, b = min(res["cells only"]), min(res["sub-cell"])
    print(
        f"{cells}²: {int(ds.sizes['step'])} steps, {int(ds.sizes['time'])} snapshots; run without sub-cell {a:.2f} s, with {b:.2f} s, ratio {b / a:.3f}; per step {a / int(ds.sizes['step']) * 1e3:.1f} / {b / int(ds.sizes['step']) * 1e3:.1f} ms"
    )


# the channel's rigid polish, side by side on the merging example (1600 cells, 300 steps)
import davinci_fluids.solvers.channel_grid as G  # noqa: E402

polish = G.fuse_rounding_plugs
merging = tomllib.loads((EXAMPLE.parent / "merging_plugs.toml").read_text())
merging["output"] = {"figures": False}
times = {}
for name, fn in (("without", lambda u, m, tol, periodic=False: u), ("with", polish)) * 2:
    G.fuse_rounding_plugs = fn
    t0 = time.perf_counter()
    dv.run(merging)
    times.setdefault(name, []).append(time.perf_counter() - t0)
G.fuse_rounding_plugs = polish
a, b = min(times["without"]), min(times["with"])
print(f"channel, merging example: without the polish {a:.2f} s, with {b:.2f} s, ratio {b / a:.3f}")
