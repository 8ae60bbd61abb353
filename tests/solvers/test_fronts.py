"""Front tracking in the channel: closed forms, budgets, an independent ODE, refusals.

The reference values are independent of the solver's own machinery: the paper's closed forms
(analytic/channel.py), momentum and energy integrated with :func:`scipy.integrate.quad` from
the reported plugs and the explicit outer profile, and the plug ODEs (Accel) + (PsiNormal)
integrated with :func:`scipy.integrate.solve_ivp`.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from davinci_fluids.analytic.channel import (
    free_end_plug_width,
    parabolic_half_width,
    parabolic_plug_acceleration,
    parabolic_plug_velocity,
    power_law_half_width,
)
from davinci_fluids.errors import ConfigError
from davinci_fluids.geometry.channel import Channel, Wall
from davinci_fluids.model.material import DaVinciMaterial, Forcing
from davinci_fluids.model.profiles import Profile
from davinci_fluids.solvers.fronts import (
    FrontSolution,
    FrontTrackingUnsupported,
    solve_fronts,
)

pytestmark = pytest.mark.exact

RTOL_ANALYTIC = 1e-9  # the brief asks for 1e-6; the method is exact to round-off


def periodic_channel(cells: int = 400) -> Channel:
    return Channel(-1.0, 1.0, cells, Wall("periodic", side="left"), Wall("periodic", side="right"))


def records(sol: FrontSolution, *, plug_id: int | None = None, time: float | None = None):
    return [
        d
        for d in sol.plugs
        if (plug_id is None or d["plug_id"] == plug_id) and (time is None or d["time"] == time)
    ]


def budgets(sol: FrontSolution, vout, rho, a: float, b: float, periodic: bool):
    """Momentum ∫ρv and kinetic energy ½∫ρv² per output time, by quadrature.

    Plugs contribute M V and ½ M V² from their reported mass and velocity; the gaps between
    them the exact outer profile ``vout(x, t)``.
    """
    length = b - a
    out = []
    for t in sol.times:
        plugs = records(sol, time=float(t))
        mom = sum(d["mass"] * d["velocity"] for d in plugs)
        energy = sum(0.5 * d["mass"] * d["velocity"] ** 2 for d in plugs)
        covered = []
        for d in plugs:
            lo, hi = d["left"], d["left"] + d["width"]
            if periodic and hi > b:
                covered += [(lo, b), (a, hi - length)]
            else:
                covered.append((lo, hi))
        covered.sort()
        x, gaps = a, []
        for lo, hi in covered:
            if lo > x:
                gaps.append((x, lo))
            x = max(x, hi)
        if x < b:
            gaps.append((x, b))
        for lo, hi in gaps:
            kw = dict(epsabs=1e-14, epsrel=1e-13, limit=200)
            mom += quad(lambda z, t=t: rho(z) * vout(z, t), lo, hi, **kw)[0]
            energy += quad(lambda z, t=t: 0.5 * rho(z) * vout(z, t) ** 2, lo, hi, **kw)[0]
        out.append((float(t), mom, energy))
    return np.array(out)


def profile_fn(expr: str):
    prof = Profile(expr)
    return lambda z: float(prof(x=np.array([z]))[0])


# ------------------------------------------------------------------ the paper's example


def test_parabolic_maximum_matches_plug_position_velocity_and_acceleration():
    """(ParaProfileZero) with far free walls: (PlugPosition), v_p, (PlugAccel), (PlugVelocity)."""
    U, alpha, x0, gamma, sigma, rho, g = 1.0, 0.5, 0.2, 0.4, 2.0, 1.5, 9.81
    kw = dict(friction=gamma, normal_stress=sigma, density=rho, alpha=alpha, x0=x0)
    times = np.array([0.0, 1e-4, 0.01, 0.1, 0.3, 0.5])
    channel = Channel(-1.0, 1.0, 200)
    sol = solve_fronts(
        DaVinciMaterial(rho, sigma, gamma),
        Forcing(g),
        channel,
        Profile(f"{U} - {alpha}*(x/{x0})**2"),
        times,
    )
    assert sol.velocity.shape == (times.size, channel.cells)
    np.testing.assert_array_equal(sol.x, channel.centers)
    v0 = U - alpha * (channel.centers / x0) ** 2
    np.testing.assert_allclose(sol.velocity[0], v0, rtol=0, atol=1e-13)  # numexpr vs NumPy
    centre = records(sol, plug_id=1)
    assert len(centre) == times.size  # the end plugs (ids 0 and 2) never reach it
    for d in centre[1:]:
        t = d["time"]
        lp = parabolic_half_width(t, **kw)
        assert d["width"] / 2 == pytest.approx(lp, rel=RTOL_ANALYTIC)
        assert d["left"] == pytest.approx(-d["right"], abs=1e-14)
        vp = parabolic_plug_velocity(t, U=U, gravity=g, **kw)
        assert d["velocity"] == pytest.approx(vp, rel=RTOL_ANALYTIC)
        ap = parabolic_plug_acceleration(t, gravity=g, **kw)
        assert d["acceleration"] == pytest.approx(ap, rel=RTOL_ANALYTIC)
        assert d["friction_force"] == pytest.approx(-2 * gamma * sigma, rel=1e-14)
        assert d["mass"] == pytest.approx(rho * 2 * lp, rel=RTOL_ANALYTIC)
        # (PlugVelocity), α for the paper's v₀: ∂ₜl = γσx₀²/(2ρα l²); from a stencil, 1e-8.
        speed = gamma * sigma * x0**2 / (2 * rho * alpha * lp**2)
        assert d["boundary_speed_right"] == pytest.approx(speed, rel=1e-8)
        assert d["boundary_speed_left"] == pytest.approx(-speed, rel=1e-8)
        # Outside the plug the profile is v₀ + g t exactly (THEORY §4.1) ...
        k = int(np.flatnonzero(times == t)[0])
        outer = sol.plug_id[k] == -1
        np.testing.assert_allclose(sol.velocity[k][outer], v0[outer] + g * t, atol=1e-13)
        # ... and inside it is the plug velocity.
        assert np.all(sol.velocity[k][sol.plug_id[k] == 1] == d["velocity"])
    # t = 0: zero-width plugs decelerate infinitely fast and open at infinite speed.
    d0 = centre[0]
    assert d0["width"] == 0 and d0["velocity"] == U
    assert d0["acceleration"] == -np.inf and d0["boundary_speed_right"] == np.inf


def test_power_law_maximum_half_width():
    """v₀ = U − c|x|^m: l^(m+1) = (m+1)γσt/(mρc) (THEORY §4.3), m = 4 and a kinked m = 1."""
    gamma, sigma, rho = 0.3, 1.5, 1.2
    times = [0.001, 0.01, 0.05, 0.1]
    for m, expr in ((4, "2 - 3*x**4"), (1, "2 - 3*abs(x)")):
        sol = solve_fronts(
            DaVinciMaterial(rho, sigma, gamma), Forcing(1.0), Channel(-1, 1, 200), Profile(expr),
            times,
        )  # fmt: skip
        for d in records(sol, plug_id=1):
            lw = power_law_half_width(
                d["time"], exponent=m, coefficient=3.0, friction=gamma, normal_stress=sigma,
                density=rho,
            )  # fmt: skip
            assert d["width"] / 2 == pytest.approx(lw, rel=RTOL_ANALYTIC)


def test_free_end_plug_width_grows_as_sqrt_t():
    """A free end with v₀' = s ≠ 0: w² = 2γσt/(ρ|s|), at both ends, with gravity."""
    gamma, sigma, rho, slope = 0.3, 1.5, 1.2, 2.0
    times = [0.0, 0.001, 0.01, 0.1]
    sol = solve_fronts(
        DaVinciMaterial(rho, sigma, gamma), Forcing(-2.0), Channel(0, 1, 100),
        Profile(f"0.3 + {slope}*x"), times,
    )  # fmt: skip
    for d in sol.plugs:
        w = free_end_plug_width(
            d["time"], slope=slope, friction=gamma, normal_stress=sigma, density=rho
        )
        assert d["width"] == pytest.approx(float(w), rel=RTOL_ANALYTIC, abs=1e-300)
        # The end layer is dragged by the interior: v_p = v₀(end) ± |s| w + g t.
        end_value = 0.3 if d["plug_id"] == 0 else 0.3 + slope
        side = 1 if d["plug_id"] == 0 else -1
        expected = end_value + side * slope * w - 2.0 * d["time"]
        assert d["velocity"] == pytest.approx(float(expected), rel=1e-12)


def test_plateau_is_a_plug_at_t0():
    """A flat top of width 0.4 with parabolic shoulders: 0.4δ + (4/3)δ^(3/2) = 2γσt/ρ."""
    from scipy.optimize import brentq

    expr = "where(abs(x) < 0.2, 1, 1 - (abs(x) - 0.2)**2)"
    sol = solve_fronts(
        DaVinciMaterial(1.0, 1.0, 1.0), Forcing(0.0), Channel(-1, 1, 200), Profile(expr),
        [0.0, 0.01, 0.05],
    )  # fmt: skip
    for d in records(sol, plug_id=1):
        t = d["time"]
        delta = brentq(lambda z, t=t: 0.4 * z + 4 / 3 * z**1.5 - 2 * t, 0, 10) if t else 0.0
        assert d["velocity"] == pytest.approx(1 - delta, rel=1e-12)
        assert d["width"] == pytest.approx(0.4 + 2 * np.sqrt(delta), rel=1e-12)


@pytest.mark.parametrize("channel", [Channel(-1, 1, 20), periodic_channel(20)])
def test_uniform_initial_velocity_is_one_rigid_plug(channel):
    sol = solve_fronts(DaVinciMaterial(2.0, 1.0, 1.0), Forcing(3.0), channel, Profile(0.5), [0, 1])
    assert [d["plug_id"] for d in sol.plugs] == [0, 0]
    np.testing.assert_allclose(sol.velocity, [[0.5] * 20, [3.5] * 20], rtol=1e-15)
    assert np.all(sol.plug_id == 0)
    assert sol.plugs[1]["width"] == pytest.approx(2.0) and sol.plugs[1]["mass"] == pytest.approx(4)


# ------------------------------------------------------------------ merges and budgets


def test_periodic_sine_merges_everything_at_the_extinction_time():
    """sin(3πx) on a periodic channel: all six plugs touch at once when D = ρ∫₀^{1/3} sin."""
    gamma, rho = 0.5, 1.0
    times = np.linspace(0.0, 0.5, 11)
    sol = solve_fronts(
        DaVinciMaterial(rho, 1.0, gamma), Forcing(0.0), periodic_channel(), Profile("sin(3*pi*x)"),
        times,
    )  # fmt: skip
    t_ext = rho * 2 / (3 * np.pi) / (2 * gamma)
    merges = [e for e in sol.events if e["kind"] == "merge"]
    assert len(merges) == 5
    for e in merges:
        assert e["time"] == pytest.approx(t_ext, rel=1e-9)
        assert e["plug_ids"][0] == 0
    # After extinction the channel is one plug at the mean velocity 0.
    late = times > t_ext
    assert np.all(sol.plug_id[late] == 0)
    np.testing.assert_allclose(sol.velocity[late], 0.0, atol=1e-12)


@pytest.mark.parametrize("gravity", [0.0, 2.0])
def test_periodic_merges_keep_ids_and_conserve_momentum(gravity):
    expr = "sin(3*pi*x) + 0.5*cos(pi*x) + 0.2*sin(2*pi*x)"
    times = np.linspace(0.0, 0.6, 25)
    channel = periodic_channel()
    sol = solve_fronts(
        DaVinciMaterial(1.0, 1.0, 0.5), Forcing(gravity), channel, Profile(expr), times
    )
    merges = [e for e in sol.events if e["kind"] == "merge"]
    assert len(merges) >= 4 and all(e["kind"] != "wall" for e in sol.events)
    assert [e["time"] for e in merges] == sorted(e["time"] for e in merges)
    alive = {d["plug_id"] for d in records(sol, time=0.0)}
    assert alive == set(range(6))
    for t in times[1:]:  # ids persist: each later set is a subset, smaller ids survive
        now = {d["plug_id"] for d in records(sol, time=float(t))}
        assert now <= alive
        alive = now
    for e in merges:
        assert e["plug_ids"] == sorted(e["plug_ids"])
    assert alive == {0}
    # Some plug wraps across the seam at some time: reported with left > right.
    assert any(d["left"] > d["right"] for d in sol.plugs if d["width"] < 2.0)
    v0 = profile_fn(expr)
    bud = budgets(sol, lambda x, t: v0(x) + gravity * t, lambda x: 1.0, -1.0, 1.0, True)
    np.testing.assert_allclose(bud[:, 1], bud[0, 1] + 2.0 * gravity * bud[:, 0], atol=1e-8)
    if gravity == 0:
        assert np.all(np.diff(bud[:, 2]) <= 1e-12)
        assert bud[-1, 2] < 1e-20  # extinct: everything at the mean velocity 0


@pytest.mark.parametrize("gravity", [0.0, -1.0])
def test_free_ends_merge_with_wall_events_and_conserve_momentum(gravity):
    expr = "cos(2.5*pi*x) + 0.3*x"
    times = np.linspace(0.0, 0.7, 29)
    sol = solve_fronts(
        DaVinciMaterial(1.0, 1.0, 0.5), Forcing(gravity), Channel(-1, 1, 400), Profile(expr), times
    )
    kinds = [e["kind"] for e in sol.events]
    assert kinds.count("nucleation") == 7  # two free ends and five interior extrema
    assert "wall" in kinds and "merge" in kinds
    # Merges within the tolerance of the event time: plugs present just before, not after.
    for e in sol.events[7:]:
        before = [d for d in sol.plugs if d["time"] < e["time"]]
        assert before and all(any(d["plug_id"] == i for d in before) for i in e["plug_ids"])
    assert {d["plug_id"] for d in records(sol, time=0.7)} == {0}
    v0 = profile_fn(expr)
    bud = budgets(sol, lambda x, t: v0(x) + gravity * t, lambda x: 1.0, -1.0, 1.0, False)
    np.testing.assert_allclose(bud[:, 1], bud[0, 1] + 2.0 * gravity * bud[:, 0], atol=1e-8)
    if gravity == 0:
        assert np.all(np.diff(bud[:, 2]) <= 1e-12)


def test_event_time_tolerance():
    expr = "sin(3*pi*x) + 0.5*cos(pi*x) + 0.2*sin(2*pi*x)"
    args = (DaVinciMaterial(1.0, 1.0, 0.5), Forcing(0.0), periodic_channel(100), Profile(expr))
    loose = solve_fronts(*args, [0.3], event_tolerance=1e-6)
    tight = solve_fronts(*args, [0.3], event_tolerance=1e-13)
    t_loose = np.array([e["time"] for e in loose.events])
    t_tight = np.array([e["time"] for e in tight.events])
    np.testing.assert_allclose(t_loose, t_tight, rtol=2e-6)


# ------------------------------------------------------------------ density and stress profiles


def test_density_and_stress_profiles_momentum_budget_and_plug_forces():
    """ρ = 1 + x/2 and σ with dσ/dm constant: the outer flow is v₀ + (g ± γ·0.3) t.

    σ = 2 + 0.3 (x + x²/4) has γσ' = 0.15 ρ, so κ = γσ'/ρ = 0.15 everywhere: a quadrature-free
    outer profile, merges (step plugs are then exactly marginal) and a momentum budget with
    gravity only (friction is internal at free ends).
    """
    gamma, g, kappa = 0.5, 1.5, 0.15
    rho_expr, sigma_expr = "1 + 0.5*x", "2 + 0.3*(x + 0.25*x**2)"
    expr = "cos(2.5*pi*x) + 0.3*x"
    material = DaVinciMaterial(rho_expr, sigma_expr, gamma)
    times = np.linspace(0.0, 0.5, 21)
    sol = solve_fronts(material, Forcing(g), Channel(-1, 1, 300), Profile(expr), times)
    assert any(e["kind"] == "merge" for e in sol.events)
    rho = profile_fn(rho_expr)
    sigma = profile_fn(sigma_expr)
    v0 = profile_fn(expr)
    h = 1e-6

    def vout(x, t):
        s = np.sign(v0(x + h) - v0(x - h))
        return v0(x) + (g + s * kappa) * t

    bud = budgets(sol, vout, rho, -1.0, 1.0, False)
    np.testing.assert_allclose(bud[:, 1], bud[0, 1] + 2.0 * g * bud[:, 0], atol=1e-8)
    # Every plug: M = ∫ρ, the acceleration is g + friction/M (Accel), and the friction is
    # ±γσ at each interior end (FrictionForce).
    for d in sol.plugs:
        if d["time"] == 0 or d["width"] == 2.0:
            continue
        lo, hi = d["left"], d["right"]
        assert d["mass"] == pytest.approx(quad(rho, lo, hi, epsabs=1e-14)[0], rel=1e-12)
        assert d["acceleration"] == pytest.approx(g + d["friction_force"] / d["mass"], rel=1e-12)
        ends = [gamma * sigma(z) for z in (lo, hi) if -1.0 < z < 1.0]
        assert abs(d["friction_force"]) <= sum(ends) * (1 + 1e-12)
    # The outer profile at the cell centres is exactly v₀ + (g ± κ) t.
    k = 10
    outer = np.flatnonzero(sol.plug_id[k] == -1)
    expected = [vout(x, times[k]) for x in sol.x[outer]]
    np.testing.assert_allclose(sol.velocity[k][outer], expected, atol=1e-12)


def test_plug_matches_independent_integration_of_accel_and_psinormal():
    """Integrate (Accel) + (PsiNormal) with solve_ivp for a general ρ(x), σ(x) and compare.

    The ODE uses only the paper's plug equations: M V' = F(r+) − F(l−) + M g with
    F = ∓γσ at the ends of a maximum, ends moving at (V' − a)/∂ₓv_out with
    a = g ± γσ'/ρ.  The solver never integrates these; it solves the deficit identity.
    """
    gamma, g = 0.5, 0.7
    rho_expr, sigma_expr, expr = "1 + 0.3*sin(x)", "2 + 0.5*x**2", "cos(pi*x) + 0.2*x"
    rho = profile_fn(rho_expr)
    times = np.array([0.0, 0.01, 0.02, 0.035, 0.05])
    sol = solve_fronts(
        DaVinciMaterial(rho_expr, sigma_expr, gamma), Forcing(g), Channel(-1, 1, 200),
        Profile(expr), times,
    )  # fmt: skip
    centre = {d["time"]: d for d in records(sol) if d["left"] < 0.3 and d["right"] > -0.3}
    assert set(centre) == set(times)
    pid = centre[0.0]["plug_id"]
    assert all(d["plug_id"] == pid for d in centre.values())

    def c(x):
        return gamma * (2 + 0.5 * x**2)

    def kappa(x):  # γσ'/ρ and its derivative
        r, dr = 1 + 0.3 * np.sin(x), 0.3 * np.cos(x)
        return gamma * x / r, gamma * (1 / r - x * dr / r**2)

    def dv0(x):
        return -np.pi * np.sin(np.pi * x) + 0.2

    def rhs(t, y):
        V, lo, hi = y
        mass = quad(rho, lo, hi, epsabs=1e-15, epsrel=1e-13)[0]
        vdot = g + (-c(hi) - c(lo)) / mass
        (kl, dkl), (kr, dkr) = kappa(lo), kappa(hi)
        dl = (vdot - (g + kl)) / (dv0(lo) + dkl * t)
        dr = (vdot - (g - kr)) / (dv0(hi) - dkr * t)
        return [vdot, dl, dr]

    start = centre[0.01]
    y0 = [start["velocity"], start["left"], start["right"]]
    ode = solve_ivp(
        rhs, (0.01, 0.05), y0, method="DOP853", rtol=1e-11, atol=1e-13, t_eval=times[2:]
    )
    assert ode.success
    for k, t in enumerate(times[2:]):
        d = centre[t]
        np.testing.assert_allclose(
            ode.y[:, k], [d["velocity"], d["left"], d["right"]], rtol=0, atol=1e-8
        )
        # The reported speeds and acceleration are the same right-hand side.
        np.testing.assert_allclose(
            rhs(t, [d["velocity"], d["left"], d["right"]]),
            [d["acceleration"], d["boundary_speed_left"], d["boundary_speed_right"]],
            rtol=1e-7,
        )


# ------------------------------------------------------------------ refusals and input checks


def test_refuses_body_force_and_frictional_walls():
    args = (DaVinciMaterial(), Profile("1 - x**2"), [0.0, 0.1])
    with pytest.raises(FrontTrackingUnsupported, match='method = "grid"') as err:
        solve_fronts(args[0], Forcing(0.0, body_force="x"), Channel(-1, 1, 10), *args[1:])
    assert isinstance(err.value, ConfigError) and err.value.key == "run.method"
    wall = Wall("frictional", friction=0.3, side="left")
    with pytest.raises(FrontTrackingUnsupported, match="frictional"):
        solve_fronts(args[0], Forcing(0.0), Channel(-1, 1, 10, left=wall), *args[1:])
    # A frictional wall with γ_w = 0 exerts nothing: it is a free end.
    idle = Channel(-1, 1, 10, left=Wall("frictional", friction=0.0, side="left"))
    free = solve_fronts(args[0], Forcing(0.0), Channel(-1, 1, 10), *args[1:])
    np.testing.assert_array_equal(
        solve_fronts(args[0], Forcing(0.0), idle, *args[1:]).velocity, free.velocity
    )


def test_refuses_what_it_cannot_follow():
    periodic = periodic_channel(50)
    with pytest.raises(FrontTrackingUnsupported, match="seam"):
        solve_fronts(DaVinciMaterial(), Forcing(0.0), periodic, Profile("x"), [0.1])
    with pytest.raises(FrontTrackingUnsupported, match="seam"):
        solve_fronts(
            DaVinciMaterial(1, "2 + x"), Forcing(0.0), periodic, Profile("sin(pi*x)"), [1]
        )
    # σ = 2 − x², γ = ½, ρ = 1: κ' = γσ''/ρ = −1, so s ∂ₓv_out = |v₀'| + κ't = 0.02 + 3x² − t
    # first vanishes at x = 0, t = 0.02: a new extremum forms in the outer flow, which front
    # tracking refuses rather than ignores (the end plugs are still far away then).
    material = DaVinciMaterial(1.0, "2 - x**2", 0.5)
    with pytest.raises(FrontTrackingUnsupported, match=r"new extremum .* x = 0 m, t = 0\.02"):
        solve_fronts(material, Forcing(0.0), Channel(-1, 1, 100), Profile("x**3 + 0.02*x"), [0.1])
    ok = solve_fronts(
        material, Forcing(0.0), Channel(-1, 1, 100), Profile("x**3 + 0.02*x"), [0.019]
    )
    assert ok.events[-1]["kind"] == "nucleation"


def test_rejects_bad_times_and_tolerance():
    args = (DaVinciMaterial(), Forcing(0.0), Channel(-1, 1, 10), Profile("1 - x**2"))
    with pytest.raises(ConfigError, match="run.times"):
        solve_fronts(*args, [0.2, 0.1])
    with pytest.raises(ConfigError, match="run.times"):
        solve_fronts(*args, [-1.0])
    with pytest.raises(ConfigError, match="event_tolerance"):
        solve_fronts(*args, [0.1], event_tolerance=0.0)
