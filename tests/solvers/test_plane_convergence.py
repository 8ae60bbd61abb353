"""The plane under refinement: the parabolic plug law at ~400 cells (the channel reduction)
and Galilean invariance with its order (slow tier; docs/plane.md, benchmarks/RESULTS.md)."""

import numpy as np
import pytest
from plane_helpers import plane_solver, run_plane

pytestmark = [pytest.mark.convergence, pytest.mark.slow]


PAPER_CAPACITY = pytest.mark.xfail(
    strict=True,
    reason="the printed closure's capacity at grad v = 0 is sqrt(2) gamma p, above the sheared "
    "plane's gamma p, so each edge cell is held in the plug: 136 cells against 134 (1.6 %) at "
    "400 cells (issue 10 note; docs/plane.md)",
)


@pytest.mark.parametrize("closure", ["strain_rate", pytest.param("paper", marks=PAPER_CAPACITY)])
def test_plane_reduction_plug_law(closure):
    """v₀ = U − α(x/x₀)², periodic in y: the centre plug's width 2l with l³ = 3γσx₀²t/(2ρα)
    (THEORY.md §4.2, σ = P(1) = 1) within 1% at 400 cells across."""
    cells = 400
    solver = plane_solver((cells, 3), x=(-1.0, 1.0), y=(0.0, 3 * 2.0 / cells), walls="channel",
                          closure=closure, tolerance=1e-9)  # fmt: skip
    t_end = 0.1
    ds = run_plane(solver, ["0", "1 - 0.5*(x/0.5)**2"], t_end=t_end, dt=5e-3, snapshots=3)
    last = ds.plug_time.values == t_end
    centre = last & (np.abs(ds.plug_centroid_x.values) < 0.05)
    assert centre.sum() == 1
    width = float(ds.plug_area.values[centre][0]) / (3 * 2.0 / cells)
    exact = 2 * (3 * 0.5 * 1.0 * 0.25 * t_end / (2 * 1.0 * 0.5)) ** (1 / 3)
    assert abs(width / exact - 1) < 0.01


def _shifted_error(cells):
    """Mean absolute error (L1 / area) between a flow carried by (V, 0) and the same flow at
    rest, shifted (the max error sits at the plug edges, kinks of v, and converges more
    slowly: docs/plane.md)."""
    t_end, V = 0.125, 1.0  # a shift of cells/8 cells exactly
    flow = ["0.5*exp(-20*((x-0.5)**2+(y-0.5)**2))", "exp(-20*((x-0.5)**2+(y-0.5)**2))"]
    moving = [f"{V} + {flow[0]}", flow[1]]
    # the same steps for both, refined with the grid (dt ∝ h, advective Courant number 0.4)
    kw = dict(t_end=t_end, dt=t_end * 8 / (5 * cells), snapshots=2)
    a = run_plane(plane_solver((cells, cells), friction=0.3, cfl=0.5), flow, **kw)
    b = run_plane(plane_solver((cells, cells), friction=0.3, cfl=0.5), moving, **kw)
    shift = cells // 8
    err = 0.0
    for name, offset in (("density", 0.0), ("velocity_x", V), ("velocity_y", 0.0)):
        ref = np.roll(a[name].values[-1], shift, axis=0) + offset
        err = max(err, float(np.abs(b[name].values[-1] - ref).mean()))
    return err


def test_galilean_invariance_to_grid_accuracy():
    """The error of the carried flow shrinks under refinement at 16² and 32² (first order is
    expected: upwind momentum transport and implicit Euler with Δt ∝ h)."""
    e16, e32 = _shifted_error(16), _shifted_error(32)
    assert e32 < e16
    order = np.log2(e16 / e32)
    assert order > 0.5, (e16, e32, order)
