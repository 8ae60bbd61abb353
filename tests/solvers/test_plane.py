"""The plane: exact properties of the discretisation and of the implicit step, reduction to
the channel, invariances, budgets, compaction and plug forces (docs/plane.md)."""

import functools

import numpy as np
import pytest
from plane_helpers import LOG_P1, plane_solver, run_plane, total_energy

import davinci_fluids as dv
from davinci_fluids.analysis.plug_table import plug_table
from davinci_fluids.errors import ConfigError
from davinci_fluids.model.boundary import Wall
from davinci_fluids.model.plane import PlaneMaterial, PlaneWalls
from davinci_fluids.model.pressure import make_equation_of_state
from davinci_fluids.solvers.plane.mac import NODE_COMPONENTS, MacLayout

pytestmark = pytest.mark.exact

EOS = make_equation_of_state(**LOG_P1)
#: a velocity maximum whose direction is fixed but which varies in x and y (compressive: it
#: has a component along its gradient), so the flow is not unidirectional
_F = "exp(-20*((x-0.5)**2+(y-0.5)**2))"
BUMP = [f"0.5*{_F}", _F]


# --- the discrete operators ---------------------------------------------------------------
def test_rigid_motions_have_zero_discrete_strain():
    """A rotation has zero shear at every interior node and zero D_xx, D_yy at every cell
    away from the walls (a rotation is not periodic and has normal flow at walls, so it is
    checked where it is admissible); a translation of a periodic box has exactly zero strain."""
    lay = MacLayout(9, 7, 0.1, 0.13, (False, False))
    B = lay.strain_operator()
    yc = (np.arange(lay.ny) + 0.5) * lay.hy
    xc = (np.arange(lay.nx) + 0.5) * lay.hx
    u = np.repeat((-0.7 * (yc - 0.4))[None, :], lay.nfx, axis=0)
    w = np.repeat((0.7 * (xc - 0.5))[:, None], lay.nfy, axis=1)
    groups = (B @ lay.join(u, w)).reshape(*lay.nodes, NODE_COMPONENTS)
    _, _, interior = lay.node_cells()
    assert np.abs(groups[interior][:, 0]).max() < 1e-14
    inner = np.zeros(lay.nodes, dtype=bool)
    inner[2:-2, 2:-2] = True  # nodes whose four cells have no wall face
    assert np.abs(groups[inner]).max() < 1e-14
    per = MacLayout(9, 7, 0.1, 0.13, (True, True))
    v = per.join(np.full((per.nfx, per.ny), 1.3), np.full((per.nx, per.nfy), -0.4))
    assert np.abs(per.strain_operator() @ v).max() == 0.0


def test_simple_shear_carries_the_coulomb_traction():
    """v = (0, s x): √2|D| = |s| at interior nodes, so the node weight √2γp·(n/4)hx hy times
    |group| is γp|s| per node area: the traction γp of THEORY.md §2.2."""
    lay = MacLayout(8, 5, 0.125, 0.2, (False, True))
    xc = (np.arange(lay.nx) + 0.5) * lay.hx
    w = np.repeat((2.5 * xc)[:, None], lay.nfy, axis=1)
    u = np.zeros((lay.nfx, lay.ny))
    groups = (lay.strain_operator() @ lay.join(u, w)).reshape(*lay.nodes, NODE_COMPONENTS)
    _, _, interior = lay.node_cells()
    norms = np.linalg.norm(groups, axis=2)[interior]
    np.testing.assert_allclose(np.sqrt(2.0) * norms, 2.5, rtol=1e-14)


def test_mass_flux_divergence_is_conservative():
    rng = np.random.default_rng(3)
    for periodic in [(True, True), (False, True), (False, False)]:
        lay = MacLayout(6, 5, 0.2, 0.3, periodic)
        D = lay.divergence_matrix(rng.random((lay.nfx, lay.ny)), rng.random((lay.nx, lay.nfy)))
        v = rng.normal(size=lay.n_unknowns)
        assert abs(np.sum(D @ v)) < 1e-13 * np.abs(D @ v).sum()


# --- invariances --------------------------------------------------------------------------
@pytest.mark.parametrize("closure", ["strain_rate", "paper"])
def test_uniform_translation_keeps_every_field(closure):
    solver = plane_solver((8, 8), closure=closure, density=1.3)
    ds = run_plane(solver, ["0.7", "-0.2"], t_end=0.05, dt=0.01)
    for name, value in (("density", 1.3), ("velocity_x", 0.7), ("velocity_y", -0.2)):
        np.testing.assert_allclose(ds[name].values, value, rtol=0, atol=1e-12)
    assert float(ds.friction_dissipation[-1]) < 1e-12


def _last(solver, state, dt=2e-3):
    """One implicit step (no transport) from ``state``."""
    res, _ = solver._substep(state["density"], state["face_velocity_x"],
                             state["face_velocity_y"], 0.0, dt)  # fmt: skip
    return res


def _vortex_core(closure):
    """A vortex whose core r < 0.25 rotates rigidly (ω = 2), decaying outside, built from a
    streamfunction at the nodes so that its discrete divergence is exactly 0 (no compression,
    so no pressure force: friction is the only force of the implicit step)."""
    solver = plane_solver((16, 16), closure=closure, friction=0.2, tolerance=1e-8)
    lay = solver.layout
    xn = np.arange(lay.nodes[0] + 1) * lay.hx  # one more node: the periodic seam
    yn = np.arange(lay.nodes[1] + 1) * lay.hy
    q = (xn[:, None] - 0.5) ** 2 + (yn[None, :] - 0.5) ** 2
    q0 = 0.25**2
    psi = -1.0 * np.where(q < q0, q, q0 + (q - q0) * np.exp(-(q - q0) / 0.01))  # ω/2 = 1
    u = (psi[:-1, 1:] - psi[:-1, :-1]) / lay.hy  # u = ∂ψ/∂y on the x-faces
    w = -(psi[1:, :-1] - psi[:-1, :-1]) / lay.hx  # w = −∂ψ/∂x on the y-faces
    rho = np.ones((lay.nx, lay.ny))
    state = solver._state(rho, u, w)
    return solver, state


# the paper closure costs ~10x (its lagged outer iteration): slow tier here, while the
# channel reduction below keeps a quick paper check in the default run
SLOW_PAPER = ["strain_rate", pytest.param("paper", marks=pytest.mark.slow)]


@pytest.mark.parametrize("closure", SLOW_PAPER)
def test_a_rigidly_rotating_core_does_no_friction_work(closure):
    """The implicit step (friction, pressure, walls) on a vortex whose core rotates rigidly:
    the friction dissipation density in the core is zero to the solver's precision while the
    outer shear dissipates (transport, which would need the centripetal pressure, is not part
    of this check)."""
    solver, state = _vortex_core(closure)
    res = _last(solver, state)
    lay = solver.layout
    v = lay.join(res.u, res.w)
    groups = np.linalg.norm(lay.node_strain(v), axis=2)
    xn = np.arange(lay.nodes[0]) * lay.hx
    yn = np.arange(lay.nodes[1]) * lay.hy
    core = ((xn[:, None] - 0.5) ** 2 + (yn[None, :] - 0.5) ** 2) < 0.13**2
    assert core.sum() >= 9
    # the solver's precision: the certified velocity error ε = √(2 gap_abs / m_min) (rigid to
    # round-off where the polish was certified)
    mx, my = solver.face_masses(res.density)
    eps = np.sqrt(2.0 * res.gap_abs / min(mx.min(), my.min()))
    precision = solver.strain_tolerance(res) + 4.0 * eps / lay.hx
    if closure == "strain_rate":  # its plugs are rigid motions: the core stays rigid
        assert groups[core].max() <= precision
    coef = res.closure_coefficient if closure == "paper" else 1.0
    assert res.friction_dissipation > 0
    # the friction work density c κ |D| in the core vanishes to that precision
    assert np.max(np.broadcast_to(coef, lay.nodes)[core] * groups[core]) <= precision


# --- reduction to the channel ---------------------------------------------------------------
def _reduction(closure, cells, t_end, dt, tol):
    """v = (0, v_y(x)) at uniform density, periodic in y: the channel with σ_xx = P(1) = 1."""
    solver = plane_solver((cells, 3), x=(-1.0, 1.0), y=(0.0, 3 * 2.0 / cells), walls="channel",
                          closure=closure, tolerance=tol)  # fmt: skip
    ds = run_plane(solver, ["0", "1 - 0.5*(x/0.5)**2"], t_end=t_end, dt=dt)
    channel = dv.Channel(-1.0, 1.0, cells)
    ref = dv.Simulation(dv.ChannelGridSolver(dv.DaVinciMaterial(1.0, 1.0, 0.5), dv.Forcing(0.0),
                                             channel), "1 - 0.5*(x/0.5)**2", t_end=t_end, dt=dt,
                        snapshots=3, progress=False).run()  # fmt: skip
    return ds, ref


@pytest.mark.parametrize("closure", ["strain_rate", "paper"])
def test_unidirectional_flow_reproduces_the_channel(closure):
    """Both closures coincide with the channel's on a unidirectional shear (THEORY.md §6), and
    the discrete problems are the same: the plane equals the channel to solver precision."""
    ds, ref = _reduction(closure, 64, 0.02, 2.5e-3, 1e-10)
    plane = ds.velocity_y.values[:, :, 1]
    np.testing.assert_allclose(plane, ref.velocity.values, rtol=0, atol=1e-6)
    assert np.allclose(ds.velocity_x.values, 0.0, atol=1e-9)
    np.testing.assert_allclose(ds.density.values, 1.0, rtol=0, atol=1e-12)


# --- budgets --------------------------------------------------------------------------------
@functools.cache
def _maximum_flow(closure="strain_rate", cells=16):
    """The bump at 16², run once per closure and shared by the tests that read it."""
    solver = plane_solver((cells, cells), closure=closure, friction=0.3)
    return run_plane(solver, BUMP,
                     t_end=0.04, dt=0.01, snapshots=5)  # fmt: skip


@pytest.mark.parametrize("closure", SLOW_PAPER)
def test_budgets_close_on_a_flow_that_is_not_unidirectional(closure):
    ds = _maximum_flow(closure)
    mass = ds.mass.values
    assert np.abs(mass - mass[0]).max() <= 1e-14 * mass[0]  # mass to round-off
    # momentum: its change is the sum of the reported impulses (periodic box: no walls)
    for c in "xy":
        imp = sum(ds[f"impulse_{n}_{c}"].values for n in ("pressure", "gravity", "friction",
                                                          "walls", "body_force"))  # fmt: skip
        change = ds[f"momentum_{c}"].values - ds[f"momentum_{c}"].values[0]
        assert np.abs(change - imp).max() < 1e-9
    # energy: E(t) + friction + numerical dissipation = E(0); both dissipations >= 0 (the
    # numerical one within the certified gaps)
    E = total_energy(ds)
    fric = ds.friction_dissipation.values
    num = ds.numerical_dissipation.values
    np.testing.assert_allclose(E + fric + num, E[0], rtol=0, atol=1e-12 * abs(E[0]) + 1e-12)
    assert np.all(np.diff(fric) >= 0)
    assert np.all(np.diff(num) >= -1e-9) and num[-1] > 0
    assert np.all(np.diff(E) < 0)


def test_the_two_closures_differ_off_unidirectional_flows():
    # 8² keeps the paper run quick in the default tier; its steps both miss and meet the
    # outer target, so the failure count is checked both ways
    a = _maximum_flow("strain_rate", cells=8)
    b = _maximum_flow("paper", cells=8)
    diff = np.abs(a.velocity_y.values[-1] - b.velocity_y.values[-1]).max()
    assert diff > 1e-4  # they are different laws where the flow is not a simple shear
    # every paper step reports its outer residual, and a step counts a failure exactly when
    # that residual (the largest over its substeps) is above 100 × tolerance
    residual = b.step_residual.values
    assert np.all(np.isfinite(residual)) and np.all(np.isnan(a.step_residual.values))
    failed = b.step_outer_failures.values > 0
    np.testing.assert_array_equal(failed, residual > 100 * 1e-6)


def test_gravity_along_a_periodic_axis_drives_the_flow():
    """Along a periodic axis gravity is a uniform body force: a frictionless uniform layer
    accelerates at g (v_y = g t), and its work is the kinetic energy it gains plus the
    numerical dissipation of implicit Euler."""
    solver = plane_solver((8, 8), walls="channel", friction=0.0, gravity=(0.0, 2.0))
    ds = run_plane(solver, ["0", "0"], t_end=0.1, dt=0.02, snapshots=3)
    np.testing.assert_allclose(ds.velocity_y.values[-1], 0.2, rtol=1e-9)
    # the work is the kinetic energy gained plus implicit Euler's ½M(gΔt)² per step
    gained = ds.kinetic_energy.values[-1] + ds.numerical_dissipation.values[-1]
    np.testing.assert_allclose(ds.work_body_force.values[-1], gained, rtol=1e-9)
    n = int(ds.attrs["steps_done"])  # equal steps (shortened to land on the snapshots)
    np.testing.assert_allclose(ds.numerical_dissipation.values[-1], n * 0.5 * (2.0 * 0.1 / n) ** 2,
                               rtol=1e-9)  # fmt: skip


def test_a_tensile_mean_stress_carries_no_friction():
    """σ⁰ with tr σ⁰ < −2P: the friction strength is clipped at 0 (no crash)."""
    solver = plane_solver((6, 6), background_stress=((-5.0, 0.0), (0.0, -5.0)))
    ds = run_plane(solver, BUMP, t_end=0.01, dt=0.01, snapshots=2)
    assert float(ds.friction_dissipation.values[-1]) == 0.0


# --- compaction ----------------------------------------------------------------------------
def test_a_closed_box_settles_and_stays_at_rest():
    """A closed free-slip box under gravity with a stiff power law (sound speed ≫ flow speed):
    mass to round-off, ρ < ρ_c, energy never increasing, denser at the bottom, and at rest
    for good once settled (no creep)."""
    eos = make_equation_of_state("power", max_density=2.0, scale=20.0, exponent=2)
    solver = plane_solver((8, 8), walls="box", eos=eos, friction=0.02, gravity=(0.0, -9.81),
                          tolerance=1e-8)  # fmt: skip
    ds = run_plane(solver, ["0", "0"], t_end=0.8, dt=0.04, snapshots=21)  # every step
    mass = ds.mass.values
    assert np.abs(mass - mass[0]).max() <= 1e-14 * mass[0]
    assert float(ds.density.max()) < 2.0
    E = total_energy(ds)
    gaps = 1e-9 * np.abs(E).max()
    assert np.all(np.diff(E) <= gaps)
    rho = ds.density.values[-1]
    assert rho[:, 0].mean() > rho[:, -1].mean()
    ke = ds.kinetic_energy.values
    assert ke.max() > 1e-4  # it did move
    settled = ds.time.values >= 0.5
    assert ke[settled].max() <= 1e-8 * ke.max()  # and stays at rest: no creep


def test_plugs_accelerate_as_their_boundary_forces_say():
    """(Accel) from the face forces against the finite difference of the plug's velocity, in
    a flow that is not unidirectional."""
    solver = plane_solver((20, 20), friction=0.4, tolerance=1e-7)
    ds = run_plane(solver, BUMP,
                   t_end=0.03, dt=0.005, snapshots=7)  # fmt: skip
    t = plug_table(ds)["time"]
    ids = plug_table(ds)["plug_id"]
    big = ids[np.argmax(plug_table(ds)["area"])]
    sel = ids == big
    tt, vy, ay = t[sel], plug_table(ds)["velocity_y"][sel], plug_table(ds)["acceleration_y"][sel]
    assert tt.size >= 5
    measured = np.diff(vy) / np.diff(tt)
    predicted = 0.5 * (ay[1:] + ay[:-1])
    error = np.abs(measured / predicted - 1)
    # the cells that join a growing plug carry velocities a cell's difference away from its
    # own, and the transport carries momentum through its edge: both move its mean velocity
    # and neither is a force, so the two agree better as the plug grows back (16 % at 34
    # cells, 11 % at 28, 5–6 % as it shrinks to 7 and regrows to 16, 4.5 % at 19 cells by
    # t = 0.03 at 20² with the second-order transport, stop 22; docs/plane.md, "Plugs")
    assert error[-1] < 0.07
    assert error[-1] < error[1]


# --- bad input -------------------------------------------------------------------------------
def test_bad_input_is_refused_with_the_key():
    with pytest.raises(ConfigError, match="material.density"):
        plane_solver((4, 4), density=2.5)
    with pytest.raises(ConfigError, match="material.density"):
        plane_solver((4, 4), density="-0.5 + x")
    with pytest.raises(ConfigError, match="material.closure"):
        PlaneMaterial(EOS, closure="coulomb")
    with pytest.raises(ConfigError, match="walls"):
        PlaneWalls({"left": Wall(type="periodic", side="left"), "right": Wall(side="right")})
    with pytest.raises(ConfigError, match="forcing.gravity"):
        plane_solver((4, 4), gravity=(0.0, 1.0, 2.0))
