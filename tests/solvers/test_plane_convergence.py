"""The plane under refinement: the parabolic plug law at ~400 cells (the channel reduction)
and Galilean invariance with its order (slow tier; docs/plane.md, benchmarks/RESULTS.md)."""

import numpy as np
import pytest
from plane_helpers import plane_solver, run_plane

import davinci_fluids.solvers.plane.solver as plane_solver_module
from davinci_fluids.analysis.plug_table import plug_table
from davinci_fluids.solvers.plane.transport import Transported

pytestmark = [pytest.mark.convergence, pytest.mark.slow]


@pytest.mark.parametrize("closure", ["strain_rate", "paper"])
def test_plane_reduction_plug_law(closure):
    """v₀ = U − α(x/x₀)², periodic in y: the centre plug's width 2l with l³ = 3γσx₀²t/(2ρα)
    (THEORY.md §4.2, σ = P(1) = 1) within 1% at 400 cells across."""
    cells = 400
    solver = plane_solver((cells, 3), x=(-1.0, 1.0), y=(0.0, 3 * 2.0 / cells), walls="channel",
                          closure=closure, tolerance=1e-9)  # fmt: skip
    t_end = 0.1
    ds = run_plane(solver, ["0", "1 - 0.5*(x/0.5)**2"], t_end=t_end, dt=5e-3, snapshots=3)
    last = plug_table(ds)["time"] == t_end
    centre = last & (np.abs(plug_table(ds)["centroid_x"]) < 0.05)
    assert centre.sum() == 1
    width = float(plug_table(ds)["area"][centre][0]) / (3 * 2.0 / cells)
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
    expected: the density's defect dominates, from implicit Euler with Δt ∝ h and the
    minmod-limited mass flux; the second-order momentum transport leaves the velocities'
    defect 3.6–14× smaller at 16²–64², docs/plane.md)."""
    e16, e32 = _shifted_error(16), _shifted_error(32)
    assert e32 < e16
    order = np.log2(e16 / e32)
    assert order > 0.5, (e16, e32, order)


def _velocity_defects(cells, V=0.5, t_end=0.125, tolerance=1e-6):
    """L1/area defects of v_x and v_y of the bump carried by (V, 0) (benchmarks/plane_studies
    galilean.py: loop dt = t_end/(cells/2), each run substepped by its own CFL)."""
    flow = ["0.5*exp(-20*((x-0.5)**2+(y-0.5)**2))", "exp(-20*((x-0.5)**2+(y-0.5)**2))"]
    kw = dict(t_end=t_end, dt=t_end / (cells // 2), snapshots=2)
    runs = [run_plane(plane_solver((cells, cells), friction=0.3, tolerance=tolerance), f, **kw)
            for f in (flow, [f"{V} + {flow[0]}", flow[1]])]  # fmt: skip
    shift = round(V * t_end * cells)
    return [float(np.abs(runs[1][k].values[-1] - off
                         - np.roll(runs[0][k].values[-1], shift, axis=0)).mean())
            for k, off in (("velocity_x", V), ("velocity_y", 0.0))]  # fmt: skip


def test_the_velocities_defect_converges_at_the_default_tolerance():
    """The velocities' own defect (below the density's) falls from 32² to 64² at the default
    tolerance 1e-6: measured orders 1.01 (v_x) and 0.77 (v_y).  With the solver's scales taken
    in the lab frame (before stop 22) it did not: v_x 1.59e-4 → 1.65e-4, the carried run being
    solved less precisely in proportion to V (benchmarks/RESULTS.md 2b, 2c)."""
    coarse, fine = _velocity_defects(32), _velocity_defects(64)
    for c, f in zip(coarse, fine, strict=True):
        assert np.log2(c / f) > 0.5, (coarse, fine)


def _plateau_plug_accelerations(tolerance):
    """A disc of radius 0.2 at rest inside a flow v = (0, φ), φ = −min(1, 10(r − 0.2)) outside
    it (not unidirectional: φ varies along x and y, and the flank compresses material against
    the disc, which makes v_x).  At this
    tolerance the disc's rigid core (12 cells) stays one plug of fixed cells while the flank
    drags it, and it barely moves (|V| < 0.1, a fiftieth of a cell per step), so no cell joins
    or leaves it and little momentum is carried through its edge.  Returns the measured
    accelerations, (Accel) of the same steps and (Accel) of the steps before, over the steps
    whose membership did not change (y; x vanishes by symmetry)."""
    r = "sqrt((x-0.5)**2+(y-0.5)**2)"
    phi = f"-where({r} < 0.2, 0.0, where({r} > 0.3, 1.0, 10*({r}-0.2)))"
    solver = plane_solver((20, 20), friction=0.4, tolerance=tolerance)
    dt = 0.005
    ds = run_plane(solver, ["0", phi], t_end=3 * dt, dt=dt, snapshots=4)
    t, ids = plug_table(ds)["time"], plug_table(ds)["plug_id"]
    centre = (
        np.hypot(plug_table(ds)["centroid_x"] - 0.5, plug_table(ds)["centroid_y"] - 0.5) < 0.05
    )
    rows = np.flatnonzero(centre)
    assert np.unique(ids[rows]).size == 1 and rows.size == 3  # one plug, at every step
    cells = [ds.plug_id.values[int(np.argmin(np.abs(ds.time.values - t[k])))] == ids[k]
             for k in rows]  # fmt: skip
    measured, predicted, lagged = [], [], []
    for a, b, ca, cb in zip(rows[:-1], rows[1:], cells[:-1], cells[1:], strict=True):
        assert np.array_equal(ca, cb) and ca.sum() >= 4  # the same cells: fixed membership
        assert abs(plug_table(ds)["acceleration_x"][b]) < 1e-9
        v = plug_table(ds)["velocity_y"]
        measured.append((v[b] - v[a]) / (t[b] - t[a]))
        predicted.append(plug_table(ds)["acceleration_y"][b])  # the forces of the step a → b
        lagged.append(plug_table(ds)["acceleration_y"][a])  # those of the step before
    return np.array(measured), np.array(predicted), np.array(lagged)


def test_plug_acceleration_equals_its_forces(monkeypatch):
    """(Accel) from the boundary forces against dV/dt of a plug of fixed membership, at
    tolerance 1e-8.  With the momentum transport switched off, (Accel) is the implicit step's
    change of the plug's velocity: they agree to 1.5e-5 relative (before stop 22, whose forces
    summed the faces inside the plug only, 3.1e-4).  With the transport they agree to 2e-4:
    the rest is the momentum the transport carries through the plug's edge, which is not a
    force.  The forces of the step before miss by 9–12 % (so the comparison can fail).  An
    earlier version also required the mismatch to fall tenfold at tolerance 1e-9; it did only
    because there the plug was a different, central 4-cell core: the flank compresses the
    disc, whose rigid core shrinks as the tolerance tightens, and at 1e-9 (with the scales of
    stop 22) it changes its cells between steps (docs/plane.md, "Plug forces").  With a
    growing plug the two differ by the momentum of the cells that join it (test_plane.py)."""
    measured, predicted, lagged = _plateau_plug_accelerations(1e-8)
    assert np.all(np.abs(predicted) > 1.0)  # a real acceleration
    err = float(np.max(np.abs(measured / predicted - 1)))
    assert err < 1e-3, err
    assert float(np.min(np.abs(measured / lagged - 1))) > 30 * err
    # the implicit step alone: the transport leaves the face velocities as they are
    monkeypatch.setattr(plane_solver_module, "advect_momentum",
                        lambda layout, u, w, *a, **k: Transported(u.copy(), w.copy(),
                                                                  np.zeros(2), 1.0))  # fmt: skip
    measured, predicted, _ = _plateau_plug_accelerations(1e-8)
    assert float(np.max(np.abs(measured / predicted - 1))) < 5e-5
