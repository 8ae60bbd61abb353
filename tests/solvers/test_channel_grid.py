"""Grid solver against exact solutions, conservation laws and convergence orders."""

import numpy as np
import pytest

from davinci_fluids import analytic
from davinci_fluids.analysis.budgets import BUDGET_VARIABLES
from davinci_fluids.analysis.plug_table import plug_table
from davinci_fluids.api import run
from davinci_fluids.geometry import Channel, Wall
from davinci_fluids.model import DaVinciMaterial, Forcing
from davinci_fluids.simulation import Simulation
from davinci_fluids.solvers import ChannelGridSolver

pytestmark = pytest.mark.exact


def config(**sections):
    base = {
        "material": {"density": 1.0, "friction": 0.5, "normal_stress": 1.0},
        "forcing": {"gravity": 9.81},
        "geometry": {"kind": "channel", "x": [-1.0, 1.0], "cells": 2000},
        "walls": {"type": "free"},
        "initial": {"velocity": "1 - 0.5*(x/0.5)**2"},
        "run": {"t_end": 0.05, "dt": 2.5e-4, "snapshots": 11},
        "output": {"figures": False},
    }
    for key, value in sections.items():
        # walls are given whole (either style); other tables are merged key by key
        base[key] = value if key == "walls" else {**base.get(key, {}), **value}
    return base


def plug_series(ds, pid):
    sel = (plug_table(ds)["plug_id"] == pid) & (plug_table(ds)["time"] > 0)
    return {
        c: plug_table(ds)[c][sel]
        for c in ("time", "left", "right", "width", "velocity", "acceleration", "at_wall")
    }


def central_plug(ds):
    inner = plug_table(ds)["plug_id"][
        (plug_table(ds)["at_wall"] == 0) & (plug_table(ds)["time"] > 0)
    ]
    assert np.unique(inner).size == 1
    return plug_series(ds, int(inner[0]))


def test_parabolic_plug_position_velocity_and_acceleration():
    """(PlugPosition), (ParaProfileT) and (PlugAccel) at 2000 cells: within 0.5 %."""
    ds = run(config())
    p = central_plug(ds)
    kw = dict(friction=0.5, normal_stress=1.0, density=1.0, alpha=0.5, x0=0.5)
    l_exact = analytic.parabolic_half_width(p["time"], **kw)
    v_exact = analytic.parabolic_plug_velocity(p["time"], U=1.0, gravity=9.81, **kw)
    a_exact = analytic.parabolic_plug_acceleration(p["time"], gravity=9.81, **kw)
    half = p["width"] / 2
    assert np.max(np.abs(half / l_exact - 1)) < 5e-3
    assert np.max(np.abs(p["velocity"] / v_exact - 1)) < 5e-3
    assert np.max(np.abs(p["acceleration"] / a_exact - 1)) < 5e-3
    # and the profile outside the plug is untouched: v0 + g t (ParaProfileT)
    x = ds.x.values
    t = ds.time.values[-1]
    outer = (np.abs(x) > half[-1] + 0.01) & (np.abs(x) < 0.8)
    expected = analytic.parabolic_profile(x[outer], t, U=1.0, gravity=9.81, **kw)
    np.testing.assert_allclose(ds.velocity.values[-1][outer], expected, atol=1e-12)


def test_power_law_maximum():
    """v0 = U − c|x|^4: l^5 = 5γσt/(4ρc) (THEORY §4.3)."""
    ds = run(
        config(initial={"velocity": "1 - 8*x**4"}, forcing={"gravity": 0.0}, run={"t_end": 0.02})
    )
    p = central_plug(ds)
    l_exact = analytic.power_law_half_width(
        p["time"], exponent=4, coefficient=8.0, friction=0.5, normal_stress=1.0, density=1.0
    )
    resolved = p["width"] > 40 * 1e-3
    assert np.max(np.abs(p["width"][resolved] / 2 / l_exact[resolved] - 1)) < 5e-3


def test_monotone_profile_keeps_its_shape():
    """THEORY §4.1: v = v0 + g t wherever the end plugs have not arrived."""
    ds = run(config(initial={"velocity": "x + 0.3*sin(x)"}, run={"t_end": 0.02}))
    x = ds.x.values
    inner = np.abs(x) < 0.7
    for j, t in enumerate(ds.time.values):
        np.testing.assert_allclose(
            ds.velocity.values[j][inner], (x + 0.3 * np.sin(x))[inner] + 9.81 * t, atol=1e-12
        )


def test_free_end_plug_grows_as_square_root():
    """A linear profile at a free end: w² = 2γσt/(ρ|s|), exact for a linear profile."""
    ds = run(
        config(
            initial={"velocity": "2*x"},
            geometry={"x": [0.0, 1.0], "cells": 2000},
            run={"t_end": 0.02},
        )
    )
    left = plug_series(ds, 0)
    assert np.all(left["at_wall"] == 1) and np.allclose(left["left"], 0.0)
    w_exact = analytic.free_end_plug_width(
        left["time"], slope=2.0, friction=0.5, normal_stress=1.0, density=1.0
    )
    assert np.max(np.abs(left["width"] / w_exact - 1)) < 5e-3


def test_one_step_equals_many_steps_without_forcing():
    """ROF with λ = t is the exact 1D TV flow (THEORY §3): the step size does not matter."""
    material = DaVinciMaterial(1.0, 1.0, 0.7)
    channel = Channel(-1.0, 1.0, 800)
    solver = ChannelGridSolver(material, Forcing(0.0), channel)
    profile = "sin(3*pi*x) + 0.4*cos(7*x)"
    one = Simulation(solver, profile, t_end=0.05, dt=0.05, snapshots=2).run()
    many = Simulation(solver, profile, t_end=0.05, dt=0.05 / 64, snapshots=2).run()
    np.testing.assert_allclose(one.velocity.values[-1], many.velocity.values[-1], atol=1e-12)
    assert np.count_nonzero(np.diff(one.velocity.values[-1]) == 0) > 100  # it did form plugs


def test_frictional_channel_jams_below_threshold_and_slides_above():
    """A rigid column between two walls: it stays exactly at rest iff ρgL ≤ 2γ_w σ."""
    sigma, gamma_w, rho, length = 2.0, 0.4, 1.5, 1.0
    threshold = 2 * gamma_w * sigma / (rho * length)  # critical g
    walls = {"type": "frictional", "friction": gamma_w, "velocity": 0.0}
    base = dict(
        material={"density": rho, "normal_stress": sigma, "friction": 0.5},
        walls=walls, geometry={"x": [0.0, length], "cells": 200},
        initial={"velocity": 0.0}, run={"t_end": 0.5, "dt": 0.01},
    )  # fmt: skip
    jammed = run(config(forcing={"gravity": 0.999 * threshold}, **base))
    assert np.all(jammed.velocity.values == 0.0)
    sliding = run(config(forcing={"gravity": 1.5 * threshold}, **base))
    v = sliding.velocity.values
    assert np.all(v == v[:, :1])  # one rigid plug
    np.testing.assert_allclose(v[:, 0], 0.5 * threshold * sliding.time.values, rtol=1e-12)


@pytest.mark.parametrize("internal_friction", [2.0, 0.5])
def test_moving_wall_drags_the_fluid(internal_friction):
    """Left wall at V = 0.3 with capacity γ_w σ = 1, fluid at rest, no gravity.

    γ > γ_w: the column is one rigid plug dragged at γ_w σ/(ρL) until it sticks to the wall.
    γ < γ_w: the first cell sticks to the wall and the rest slides past it as a plug,
    dragged at γσ/(ρ(L − h)): a one-cell shear band at the wall.
    """
    cells = 100
    cfg = config(
        material={"friction": internal_friction}, forcing={"gravity": 0.0},
        geometry={"x": [0.0, 1.0], "cells": cells},
        walls={"left": {"type": "frictional", "friction": 1.0, "velocity": 0.3}, "right": {"type": "free"}},
        initial={"velocity": 0.0}, run={"t_end": 0.6, "dt": 0.01, "snapshots": 13},
    )  # fmt: skip
    ds = run(cfg)
    t = ds.time.values
    v = ds.velocity.values
    if internal_friction > 1.0:
        expected = np.minimum(0.3, t)
        np.testing.assert_allclose(v, np.repeat(expected[:, None], cells, axis=1), atol=1e-13)
    else:
        np.testing.assert_allclose(v[1:, 0], 0.3, atol=1e-15)
        bulk = np.minimum(0.3, 0.5 * t / (1.0 - 1.0 / cells))
        np.testing.assert_allclose(
            v[:, 1:], np.repeat(bulk[:, None], cells - 1, axis=1), atol=1e-13
        )


BUDGET_CASES = {
    "moving_walls": dict(
        walls={"left": {"type": "frictional", "friction": 0.8, "velocity": "0.5*sin(20*t)"},
               "right": {"type": "frictional", "friction": 0.3, "velocity": -0.2}},
        forcing={"gravity": 1.0, "body_force": "2*sin(3*x)*cos(30*t)"},
        material={"density": "1 + 0.5*x**2", "normal_stress": "1 + 0.2*x", "friction": 0.5},
    ),
    "periodic": dict(
        walls={"type": "periodic"}, initial={"velocity": "sin(pi*x) + 0.5*sin(3*pi*x)"},
        forcing={"gravity": 2.0, "body_force": "cos(pi*x)*sin(10*t)"},
    ),
    "free": dict(material={"density": "1 + 0.5*sin(x)", "friction": 0.5, "normal_stress": 1.0}),
}  # fmt: skip


@pytest.mark.parametrize("case", BUDGET_CASES)
def test_momentum_and_energy_budgets_close_to_round_off(case):
    ds = run(
        config(
            geometry={"cells": 500},
            run={"t_end": 0.2, "dt": 1e-3, "snapshots": 21},
            **BUDGET_CASES[case],
        )
    )
    b = {k: ds[k].values for k in BUDGET_VARIABLES}
    scale_p = np.max(np.abs(b["momentum"])) + np.max(np.abs(b["impulse_forcing"])) + 1.0
    dp = b["momentum"] - b["momentum"][0] - b["impulse_forcing"] - b["impulse_walls"]
    assert np.max(np.abs(dp)) < 1e-12 * scale_p
    scale_e = (
        np.max(b["kinetic_energy"])
        + np.max(np.abs(b["work_forcing"]))
        + np.max(b["dissipation_friction"])
    )
    de = (
        b["kinetic_energy"] - b["kinetic_energy"][0] - b["work_forcing"] - b["work_walls"]
        + b["dissipation_friction"] + b["dissipation_numerical"]
    )  # fmt: skip
    assert np.max(np.abs(de)) < 1e-12 * scale_e
    # dissipation never negative, and strictly positive once the fluid shears
    assert np.all(np.diff(b["dissipation_friction"]) >= -1e-15 * scale_e)
    assert np.all(np.diff(b["dissipation_numerical"]) >= 0)
    assert b["dissipation_friction"][-1] > 0
    if case == "periodic":
        np.testing.assert_allclose(b["impulse_walls"], 0.0, atol=0)


def test_dissipation_equals_capacity_times_jumps():
    """The recovered flux obeys the Coulomb law: Σ s Δu = Σ Δt γσ |Δu| over a step."""
    material = DaVinciMaterial(1.0, "1 + x**2", 0.8)
    channel = Channel(-1, 1, 300, Wall("frictional", 0.5, 0.3, "left"), Wall("free", side="right"))
    solver = ChannelGridSolver(material, Forcing(1.0), channel)
    v = np.sin(4 * channel.centers)
    dt = 0.01
    res = solver.step(v, 0.0, dt)
    jumps = np.diff(res.velocity)
    by_flux = np.sum(res.flux[1:-1] * jumps) + res.flux[0] * (res.velocity[0] - 0.3)
    by_law = dt * (
        np.sum(solver.capacity[1:-1] * np.abs(jumps))
        + solver.capacity[0] * abs(res.velocity[0] - 0.3)
    )
    np.testing.assert_allclose(by_flux, by_law, rtol=1e-12)
    assert np.all(np.abs(res.flux[1:-1]) <= dt * solver.capacity[1:-1] * (1 + 1e-12) + 1e-15)


def test_boundary_speed_tracked_and_from_psi_normal():
    """Edge speed vs (PlugVelocity) γσx₀²/(2ρα l²): tracked edges and (PsiNormal) on ψ."""
    ds = run(config(run={"snapshots": 51}))
    sel = (plug_table(ds)["at_wall"] == 0) & (plug_table(ds)["time"] >= 0.005)
    sel &= plug_table(ds)["time"] < ds.time.values[-1]  # centred differences only
    half = plug_table(ds)["width"][sel] / 2
    exact = 0.5 * 1.0 * 0.5**2 / (2 * 1.0 * 0.5 * half**2)
    for side, sign in (("right", 1.0), ("left", -1.0)):
        tracked = sign * plug_table(ds)[f"boundary_speed_{side}"][sel]
        from_psi = sign * plug_table(ds)[f"psi_speed_{side}"][sel]
        assert np.max(np.abs(tracked / exact - 1)) < 0.01
        # ψ on the grid moves in steps of cells; the weak form still agrees to a few per cent
        assert np.max(np.abs(from_psi / exact - 1)) < 0.05
