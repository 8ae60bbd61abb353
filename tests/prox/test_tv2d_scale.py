"""The 2D TV prox certifies at every scale (issue 9): a problem and its scalings give the same
relative answer, or ``converged=False``; the duct solver inherits it (docs/tv2d.md, "Scale")."""

import math

import numpy as np
import pytest

import davinci_fluids as dv
from davinci_fluids.errors import SimulationError
from davinci_fluids.geometry.duct import Duct
from davinci_fluids.prox._tv2d_reference import Problem, gap_terms
from davinci_fluids.prox.tv2d import tv2d
from davinci_fluids.solvers.duct import DuctSolver, upwind_adjoint

pytestmark = pytest.mark.exact

N = 24
TOL = 1e-9
#: (velocity factor S, mass factor M): λ and the wall weights scale by S·M, the dual too
POWERS_OF_TWO = [(2.0**500, 1.0), (2.0**-500, 1.0), (2.0**-500, 2.0**500), (2.0**300, 2.0**-400)]
DECIMAL = [(1e150, 1.0), (1e-150, 1.0), (1e-150, 1e150), (1e150, 1e-150), (1e-200, 1e-100)]


def base_problem(walls, masked):
    """A smooth duct-like field with max |w| and max m in [1/2, 1), so that scaling it by a
    power of two changes only the exponents of what the normalised solve sees."""
    x = (np.arange(N) + 0.5) / N * 2 - 1
    X, Y = np.meshgrid(x, x, indexing="ij")
    r2 = X**2 + Y**2
    w = 0.75 * (1 - r2) + 0.1 * X  # in [-0.85, 0.85]
    kw = dict(lam=0.02 * (1 + 0.5 * Y), mass=0.6 + 0.3 * X * Y)
    if masked:
        kw["mask"] = r2 < 1
    if walls:
        kw.update(wall_weight=0.01 + 0.005 * X, wall_value=0.3)
    return w, kw


def scaled(w, kw, S, M):
    out = dict(kw, lam=kw["lam"] * S * M, mass=kw["mass"] * M)
    if "wall_weight" in kw:
        out.update(wall_weight=kw["wall_weight"] * S * M, wall_value=kw["wall_value"] * S)
    return w * S, out


def m_norm(a, kw):
    inside = kw.get("mask", np.ones(a.shape, dtype=bool))
    return float(np.sqrt(np.sum((kw["mass"] * a * a)[inside])))


CASES = [(scheme, walls, masked) for scheme in ("upwind", "iso") for walls in (False, True)
         for masked in (False, True)]  # fmt: skip


@pytest.fixture(scope="module")
def base_solutions():
    out = {}
    for case in CASES:
        scheme, walls, masked = case
        w, kw = base_problem(walls, masked)
        u, info = tv2d(w, scheme=scheme, tol=TOL, **kw)
        assert info.converged, info.message
        assert "normalised" not in info.message  # the safe range: solved as given
        out[case] = (w, kw, u, info)
    return out


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c[0]}-walls{c[1]}-mask{c[2]}")
def test_power_of_two_scalings_are_bitwise_the_same_solve(base_solutions, case):
    """Scaling by 2^k is exact, and so is the normalisation: every output is the base one
    times its power of two (u by S, the dual by S·M), with the same gap and iterations."""
    w, kw, u1, i1 = base_solutions[case]
    for S, M in POWERS_OF_TWO:
        wS, kwS = scaled(w, kw, S, M)
        u, info = tv2d(wS, scheme=case[0], tol=TOL, **kwS)
        assert info.converged, info.message
        assert "normalised" in info.message
        assert np.array_equal(u / S, u1), (S, M)
        assert np.array_equal(info.dual / (S * M), i1.dual)
        assert (info.gap, info.iterations, info.polished) == (i1.gap, i1.iterations, i1.polished)
        # energies scale by S²·M (they may leave float64, here they do not)
        assert info.gap_abs == i1.gap_abs * (S * S * M)
        assert info.primal == i1.primal * (S * S * M)


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c[0]}-walls{c[1]}-mask{c[2]}")
def test_decimal_scalings_agree_within_the_certificates(base_solutions, case):
    """By 10^±150 (and mixed: tiny velocities with huge masses), u/S equals the base answer
    within the two certified bounds ‖u − u*‖_M ≤ √(2 gap_abs), read in the base's units."""
    w, kw, u1, i1 = base_solutions[case]
    for S, M in DECIMAL:
        wS, kwS = scaled(w, kw, S, M)
        u, info = tv2d(wS, scheme=case[0], tol=TOL, **kwS)
        assert info.converged, (S, M, info.message)
        assert info.gap <= TOL
        # gap_abs/(S²M) of the scaled solve, from its scale-free relative gap
        gap_abs = info.gap * abs(i1.primal) * (1 + 1e-6)
        bound = math.sqrt(2 * i1.gap_abs) + math.sqrt(2 * gap_abs)
        err = m_norm(u / S - u1, kw)
        # the decimal factors round w, λ, m, V: a few ulps of the data
        slack = 1e-13 * m_norm(np.ones_like(w), kw)
        assert err <= bound + slack, (S, M, err, bound)


def test_warm_start_is_scaled_with_the_problem(base_solutions):
    """dual0 is in the problem's units: the base's dual times S·M warm-starts the scaled solve
    exactly as the base's dual warm-starts the base (and a dual beyond the weights is clipped
    to feasible, not overflowed)."""
    w, kw, _, i1 = base_solutions[("upwind", True, True)]
    w2 = w + 0.01
    u_ref, i_ref = tv2d(w2, tol=TOL, dual0=i1.dual, **kw)
    for S, M in POWERS_OF_TWO:
        wS, kwS = scaled(w2, kw, S, M)
        u, info = tv2d(wS, tol=TOL, dual0=i1.dual * (S * M), **kwS)
        assert info.converged and info.iterations == i_ref.iterations
        assert np.array_equal(u / S, u_ref)
    wS, kwS = scaled(w2, kw, 2.0**-600, 2.0**-300)
    u, info = tv2d(wS, tol=TOL, dual0=np.full_like(i1.dual, 1e300), **kwS)
    assert info.converged, info.message


def test_the_issue_reproducer_is_certified_at_every_scale():
    """issue 9: tv2d(W·S, 0.1·S) for S ≤ 1e-152 returned converged=True with errors up to
    0.39 (the energy underflowed below the absolute 1e-300 guard of the relative gap)."""
    x = np.linspace(-1, 1, 32)
    X, Y = np.meshgrid(x, x, indexing="ij")
    W = 1 - (X**2 + Y**2)
    u1, i1 = tv2d(W, 0.1, tol=1e-10)
    for S in (1e-152, 1e-160, 1e-200, 1e-300, 1e300):
        u, info = tv2d(W * S, 0.1 * S, tol=1e-10)
        assert info.converged and info.iterations > 0, (S, info.message)
        bound = math.sqrt(2 * i1.gap_abs) + math.sqrt(2 * info.gap * abs(i1.primal) * 1.01)
        assert np.sqrt(np.sum((u / S - u1) ** 2)) <= bound + 1e-13, S
    # S = 1e-320 is subnormal: W·S and 0.1·S keep about three digits, so the posed problem is
    # another one; it is solved as that problem scaled up exactly by 2^1070, and the answer is
    # that one's rounded to the subnormal grid (within half its spacing, 2^-1075)
    u, info = tv2d(W * 1e-320, 0.1 * 1e-320, tol=1e-10)
    u_ref, i_ref = tv2d(np.ldexp(W * 1e-320, 1070), np.ldexp(0.1 * 1e-320, 1070), tol=1e-10)
    assert info.converged and i_ref.converged and info.iterations == i_ref.iterations
    assert np.abs(np.ldexp(u, 1070) - u_ref).max() <= 2.0**-5


def test_what_float64_cannot_certify_is_refused():
    """converged=False, never a fake True: friction beyond the float64 range relative to mass
    × velocity, an overflowing gap, and a dynamic range the gap cannot resolve."""
    w, kw = base_problem(False, True)
    # λ/(m|w|) = 2^1060: the normalised weights overflow
    kw_over = dict(kw, mass=kw["mass"] * 2.0**-60)
    u, info = tv2d(w * 2.0**-1000, 0.1, **{k: v for k, v in kw_over.items() if k != "lam"})
    assert not info.converged and "cannot certify" in info.message
    assert np.array_equal(u, w * 2.0**-1000)
    # the TV terms overflow: stopped at once, not after max_iter iterations
    u, info = tv2d(w, 1e308, mask=kw["mask"], mass=kw["mass"])
    assert not info.converged and "overflow" in info.message and info.iterations == 0
    # two components 2^-700 apart in scale (one flat): the small one's squared differences
    # underflow, its TV reads 0 and the gap 0 at iteration 0 — withdrawn
    big = np.broadcast_to(np.arange(N)[:, None] < N // 2, (N, N))
    w2 = np.where(big, 0.75, w * 2.0**-700)
    lam2 = np.where(big, 0.02, 0.02 * 2.0**-700)  # the same problem as w in the small half
    mask = np.ones((N, N), dtype=bool)
    mask[N // 2] = False  # the two halves are separate ducts
    u, info = tv2d(w2, lam2, mask=mask, tol=TOL)
    assert not info.converged and "dynamic range" in info.message
    # each half alone is certified
    for part in (big, ~big):
        u, info = tv2d(w2, lam2, mask=mask & part, tol=TOL)
        assert info.converged, info.message


def test_trivial_problems_stay_exact_at_every_scale():
    """w = 0 or a constant (free walls) is its own minimiser at every scale: P(w) = 0 is the
    minimum of a sum of non-negative terms, so q = 0 certifies it exactly, with gap 0, even
    where λ/(m|w|) (5e599 for m = w = 1e-300) is beyond float64."""
    for mass in (1e-300, 1.0, 1e300):
        for value in (0.0, 1e-300, 3.0, 1e300):
            u, info = tv2d(np.full((8, 8), value), 0.5, mass=mass)
            assert info.converged and info.gap == 0.0 and np.all(u == value), (mass, value)
    # a near-constant field at that extreme is not trivial, and is still refused honestly
    w = np.full((8, 8), 1e-300)
    w[3, 3] = 2e-300
    _, info = tv2d(w, 0.5, mass=1e-300)
    assert not info.converged and "cannot certify" in info.message


# --------------------------------------------------------------------------- the duct solver
DUCT_CELLS = 32


def duct_config(S):
    """issue 9's reproducer at scale S (S = 1e-165: normal_stress 5e-166)."""
    return {
        "geometry": {"kind": "duct", "shape": "disk", "radius": 1.0,
                     "cells": [DUCT_CELLS, DUCT_CELLS]},
        "material": {"density": 1.0, "friction": 1.0, "normal_stress": 0.5 * S},
        "initial": {"velocity": f"{S!r}*(1 - 2*(x**2 + y**2))"},
        "run": {"t_end": 0.01, "dt": 0.005},
        "output": {"figures": False},
    }  # fmt: skip


def upwind_tv(v, inside):
    """Σ_faces |Δv| over the interior faces: TV_λ(v)/λ for a uniform λ is at most this."""
    tv = 0.0
    for axis in (0, 1):
        a, b = np.moveaxis(v, axis, 0), np.moveaxis(inside, axis, 0)
        tv += float(np.sum(np.abs(a[1:] - a[:-1])[b[1:] & b[:-1]]))
    return tv


def run_error_bound(ds, inside, S):
    """Certified bound on max |v/S − v*| at the last snapshot of a free-wall run at scale S
    (no forcing, one step per snapshot), in the units of the S = 1 run.

    Each step is a prox of the previous velocity (nonexpansive in the M-norm); its answer is
    within √(2 gap_abs) of the exact one, and gap_abs ≤ gap·P ≤ gap·P(w)/(1 − gap), with
    P(w) = TV_λ(w) ≤ λ Σ|Δw| (free walls), λ = Δt γ p h (γ = 1, p = 0.5 at S = 1)."""
    h = 2.0 / DUCT_CELLS
    v = ds.velocity.values / S
    times = ds.time.values
    assert ds.step_gap.size == times.size - 1
    total = 0.0
    for k, g in enumerate(ds.step_gap.values):
        lam = (times[k + 1] - times[k]) * 1.0 * 0.5 * h
        p_w = lam * upwind_tv(np.where(inside, v[k], 0.0), inside)
        total += math.sqrt(2 * g * p_w / (1 - g))
    return total / h  # ρh² = h²: √m_min = h


def test_duct_reproducer_forms_the_same_plugs_at_every_scale():
    """issue 9: at normal_stress 5e-166 and velocity 1e-165·(1 − 2r²) the duct solver
    certified "relative gap 0" in 0 iterations and left the field unchanged, where the same
    run at scale 1 forms plugs.  Now both runs agree after dividing by the scale, within the
    certificates; at 1e165 either too (or the run stops with a clear SimulationError: its
    energy budgets, ∝ S², overflow float64)."""
    runs = {S: dv.run(duct_config(S)) for S in (1.0, 1e-165)}
    ref = runs[1.0]
    inside = ref.mask.values.astype(bool)
    v_ref = ref.velocity.values[-1][inside]
    moved = np.abs(v_ref - ref.velocity.values[0][inside]).max()
    assert moved > 0.1  # plugs form: the field changes at order one
    assert ref.plug_cells.size > 0
    bound_ref = run_error_bound(ref, inside, 1.0)
    try:
        with np.errstate(over="ignore"):  # its energies, ∝ S², are beyond float64
            runs[1e165] = dv.run(duct_config(1e165))
    except SimulationError as err:
        # not a certification failure: the step solves are scale-free
        assert "certify" not in str(err) and ("overflow" in str(err) or "range" in str(err))
    for S, ds in runs.items():
        assert ds.attrs["status"] == "complete"
        assert np.all(ds.step_gap.values <= 1e-8) and np.all(ds.step_iterations.values > 0)
        v = ds.velocity.values[-1][inside] / S
        bound = bound_ref + run_error_bound(ds, inside, S)
        assert np.abs(v - v_ref).max() <= bound + 1e-13, (S, np.abs(v - v_ref).max(), bound)


def _frictional_solver(scale):
    """A disk duct at scale ``scale``: a frictional wall moving at 0.2·scale, gravity 0.5·scale
    and normal stress 0.5·scale (density and friction coefficients 1 and 0.6)."""
    wall = dv.Wall("frictional", 0.6, f"{0.2 * scale!r}", side="duct")
    duct = Duct.disk(1.0, (DUCT_CELLS, DUCT_CELLS), wall=wall)
    material = dv.DaVinciMaterial(1.0, 0.5 * scale, 1.0, coordinates=("x", "y"))
    return DuctSolver(material, dv.Forcing(0.5 * scale, coordinates=("x", "y")), duct)


@pytest.mark.parametrize("S", [1e-300, 1e-165, 1e165])
def test_duct_steps_with_a_moving_frictional_wall_are_scale_free(S):
    """DuctSolver.step at scale S (velocities, gravity, wall velocity, normal stress × S)
    against scale 1, with a frictional moving wall (the stagnant-zone balance and its
    re-certification take momenta and gaps at the problem's scale)."""
    results = {}
    for scale in (1.0, S):
        solver = _frictional_solver(scale)
        v = solver.initial_velocity(f"{scale!r}*(1 - 2*(x**2 + y**2))")
        steps = []
        with np.errstate(over="ignore"):  # the step's energies at 1e165 are beyond float64
            for k in range(3):
                step = solver.step(v, 0.005 * k, 0.005)
                steps.append(step)
                v = step.velocity
        results[scale] = (solver, steps)
    solver, ref = results[1.0]
    _, got = results[S]
    inside = solver.mask
    m_min = float(solver.mass[inside].min())
    bound = 0.0
    w = solver.initial_velocity("1*(1 - 2*(x**2 + y**2))")
    for k, (a, b) in enumerate(zip(ref, got, strict=True)):
        assert a.gap <= 1e-8 and b.gap <= 1e-8 and b.iterations > 0
        # P ≤ P(w) of the S = 1 step: TV + walls at w, from the readable twin
        w_k = np.where(inside, w + 0.005 * 0.5, 0.0)
        cap = solver.wall_face_mask * (0.005 * solver.wall_capacity)[None]
        prob = Problem(w_k, 0.005 * solver.capacity, solver._mass_or_one, inside, "upwind",
                       cap, np.full(inside.shape, 0.2), periodic=solver.periodic)  # fmt: skip
        _, tv, fid = gap_terms(prob, w_k, np.zeros((8, *inside.shape)))
        p_w = (tv + fid) * 1.01
        bound += math.sqrt(2 * a.gap * p_w) + math.sqrt(2 * b.gap * p_w)
        err = float(np.abs(b.velocity / S - a.velocity).max())
        assert err <= bound / math.sqrt(m_min) + 1e-13, (k, err, bound)
        w = a.velocity


@pytest.mark.parametrize("S", [1e-300, 1e165])
def test_duct_stagnant_zone_balance_and_its_gap_are_scale_free(S):
    """DuctSolver._balance_stagnant_zones and _certified_gap on a step's pair times S (momenta
    and duals × S) give the scale-1 answers times S, and the same relative gap: no absolute
    1e-300 guard, no over- or underflow of the gap's energies (∝ S²).  The step's own pair,
    and the same with its largest wall region moved off balance by half of what the wall can
    hold, take the path that shifts wall duals; that region snapped to the wall velocity (far
    from its balance) takes the release path."""
    dt = 0.005
    one, big = _frictional_solver(1.0), _frictional_solver(S)
    inside = one.mask
    v = one.initial_velocity("1 - 2*(x**2 + y**2)")
    w = np.where(inside, v + one.forcing_impulse(dt, dt) / one._mass_or_one, 0.0)
    u, info = tv2d(w, dt * one.capacity, mass=one._mass_or_one, mask=inside,
                   wall_weight=dt * one.wall_capacity, wall_value=0.2, tol=1e-8)  # fmt: skip
    assert info.converged and info.plug_labels is not None
    q = info.dual
    z_tv = upwind_adjoint(q[:4])
    labels = info.plug_labels
    walled = labels[one.wall_cells & (labels >= 0)]
    region = labels == np.bincount(walled).argmax()
    cap1 = one.wall_face_mask * (dt * one.wall_capacity)[None]
    capS = big.wall_face_mask * (dt * big.wall_capacity)[None]
    # held: the region moved off its balance by half of what its wall can take up
    m_r = one.mass[region]
    u_of_q = one._primal_of_dual(w, z_tv, q[4:8])
    # (its wall duals sit at −c_f, slipping: the room is in raising them, a lower velocity)
    room = float(np.sum(((cap1 - q[4:8]) * (cap1 > 0))[:, region]))
    assert room > 0
    held = np.where(region, np.sum(m_r * u_of_q[region]) / m_r.sum() - 0.5 * room / m_r.sum(), u)
    snapped = np.where(region, 0.2, u)
    for u0, release in ((u, False), (held, False), (snapped, True)):
        qw1, u1, changed1 = one._balance_stagnant_zones(u0, w, z_tv, q[4:8], cap1, labels)
        qwS, uS, changedS = big._balance_stagnant_zones(u0 * S, w * S, z_tv * S, q[4:8] * S,
                                                        capS, labels)  # fmt: skip
        assert changedS == changed1 == release
        np.testing.assert_allclose(uS / S, u1, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(qwS / S, qw1, rtol=1e-12, atol=1e-12 * np.abs(qw1).max())
        if u0 is held:  # the wall duals carry the region's residual (half the room)
            assert np.sum(qw1 - q[4:8]) == pytest.approx(0.5 * room, rel=1e-9)
        rel1, abs1 = one._certified_gap(u1, w, dt, 0.2, q[:4], z_tv, qw1, cap1)
        with np.errstate(over="ignore"):
            relS, absS = big._certified_gap(uS, w * S, dt, 0.2 * S, q[:4] * S, z_tv * S, qwS,
                                            capS)  # fmt: skip
        assert 0 <= rel1 and abs(relS - rel1) <= 1e-15 + 1e-6 * rel1, (relS, rel1)
        if u0 is u:
            assert rel1 <= 1e-8  # the step's certificate, re-evaluated
        # the absolute gap is an energy, ∝ S²: it reads 0 or inf where S² is beyond float64
        assert absS == pytest.approx((abs1 * S) * S, rel=1e-6, abs=1e-300)
