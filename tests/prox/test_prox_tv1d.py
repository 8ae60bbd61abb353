"""The exact 1D prox: compiled kernel = readable twin = brute force, on random weighted problems."""

import numpy as np
import pytest
from brute_force import brute_force_tv1d, objective
from seeds import stable_seed

from davinci_fluids.prox import tv1d
from davinci_fluids.prox._taut_string_reference import reference_chain

pytestmark = pytest.mark.exact

MODES = ["free", "left_wall", "right_wall", "both_walls", "equal_walls", "periodic"]


def random_problem(rng, n, mode):
    scale = rng.choice([0.1, 1.0, 3.0])
    w = rng.normal(size=n) * scale
    if rng.random() < 0.25:
        w = np.round(w)  # ties in the data exercise the tie-breaking
    m = rng.uniform(0.2, 2.0, n) if rng.random() < 0.7 else np.ones(n)
    face = rng.uniform(0, 1, n - 1) * rng.choice([0.0, 0.01, 0.3, 1.0, 5.0])
    left = right = per = None
    if mode in ("left_wall", "both_walls", "equal_walls"):
        left = (rng.uniform(0, 2), rng.normal())
    if mode in ("right_wall", "both_walls", "equal_walls"):
        right = (rng.uniform(0, 2), rng.normal())
    if mode == "equal_walls":
        right = (right[0], left[1])
    if mode == "periodic":
        per = rng.uniform(0, 2)
    return w, m, face, left, right, per


@pytest.mark.parametrize("mode", MODES)
def test_kernel_twin_and_brute_force_agree(mode):
    rng = np.random.default_rng(stable_seed(mode))
    for _ in range(150):
        n = int(rng.integers(1, 7))
        w, m, face, left, right, per = random_problem(rng, n, mode)
        kw = dict(left_wall=left, right_wall=right, periodic=per)
        u = tv1d(w, face, m, **kw)
        u_twin = tv1d(w, face, m, kernel=reference_chain, **kw)
        u_brute = brute_force_tv1d(w, m, face, left, right, per)
        # the minimiser is unique (strictly convex), so all three must coincide
        np.testing.assert_allclose(u, u_brute, atol=1e-12, rtol=0)
        np.testing.assert_allclose(u, u_twin, atol=1e-13, rtol=0)
        assert (
            objective(u, w, m, face, left, right, per)
            <= objective(u_brute, w, m, face, left, right, per) + 1e-13
        )


@pytest.mark.parametrize("mode", MODES)
def test_kernel_equals_twin_on_large_random_inputs(mode):
    rng = np.random.default_rng(7)
    for n in (50, 300, 1000):
        w, m, face, left, right, per = random_problem(rng, n, mode)
        w = np.cumsum(w) / np.sqrt(n) + w  # smooth drift plus noise: long plugs and short ones
        kw = dict(left_wall=left, right_wall=right, periodic=per)
        np.testing.assert_allclose(
            tv1d(w, face, m, **kw), tv1d(w, face, m, kernel=reference_chain, **kw), atol=1e-12
        )


def test_optimality_conditions_on_large_problem():
    """KKT: m(u−w) = s_{k+1} − s_k with |s| ≤ λ and s = λ sgn(Δu) at jumps."""
    rng = np.random.default_rng(3)
    n = 20000
    x = np.linspace(-1, 1, n)
    w = np.sin(3 * np.pi * x) + 0.3 * np.sin(11 * np.pi * x) + 0.05 * rng.normal(size=n)
    m = rng.uniform(0.5, 2.0, n)
    lam = rng.uniform(0.5, 2.0, n - 1) * 20.0
    u = tv1d(w, lam, m)
    s = np.concatenate(([0.0], np.cumsum(m * (u - w))))
    assert abs(s[-1]) < 1e-9  # free ends: momentum conserved
    inner = s[1:-1]
    assert np.all(np.abs(inner) <= lam * (1 + 1e-12) + 1e-9)
    jumps = np.diff(u)
    sharp = np.abs(jumps) > 1e-12
    np.testing.assert_allclose(inner[sharp], lam[sharp] * np.sign(jumps[sharp]), atol=1e-9)
    assert np.count_nonzero(~sharp) > n // 2  # the regime of interest: large plugs


def test_scalar_and_array_weights_and_unit_mass_agree():
    rng = np.random.default_rng(11)
    w = rng.normal(size=300)
    a = tv1d(w, 0.4)
    b = tv1d(w, np.full(299, 0.4), np.ones(300))
    np.testing.assert_array_equal(a, b)


def test_mass_scaling_invariance():
    """Scaling masses and weights together leaves the minimiser unchanged."""
    rng = np.random.default_rng(5)
    w = rng.normal(size=100)
    m = rng.uniform(0.5, 2, 100)
    lam = rng.uniform(0, 1, 99)
    np.testing.assert_allclose(tv1d(w, lam, m), tv1d(w, 8.0 * lam, 8.0 * m), atol=1e-13)


def test_rof_step_is_exact_tv_flow_for_a_step_function():
    """A single step of unit height, free ends: heights move at λ/width, exactly."""
    n = 10
    w = np.r_[np.zeros(4), np.ones(6)]
    u = tv1d(w, 0.6)
    np.testing.assert_allclose(u, np.r_[np.full(4, 0.6 / 4), np.full(6, 1 - 0.6 / 6)], atol=1e-15)
    # large λ: everything fuses at the mean
    np.testing.assert_allclose(tv1d(w, 100.0), np.full(n, w.mean()), atol=1e-14)


def test_wall_holds_a_slow_fluid():
    """A wall of large capacity pins the whole fluid at its velocity, exactly."""
    w = np.array([0.3, -0.2, 0.1, 0.05])
    u = tv1d(w, 100.0, left_wall=(100.0, 0.7))
    np.testing.assert_array_equal(u, np.full(4, 0.7))


def test_periodic_is_translation_invariant():
    rng = np.random.default_rng(2)
    w = rng.normal(size=64)
    lam = rng.uniform(0, 1, 64)  # 63 faces + the seam
    u = tv1d(w, lam[:-1], periodic=lam[-1])
    shift = 17
    w2 = np.roll(w, -shift)
    faces2 = np.roll(np.r_[lam[:-1], lam[-1]], -shift)  # face k+1 of cell k, seam last
    u2 = tv1d(w2, faces2[:-1], periodic=faces2[-1])
    np.testing.assert_allclose(np.roll(u, -shift), u2, atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(w=[np.nan, 1.0], lam=1.0), "w must be finite"),
        (dict(w=[1.0, 2.0], lam=-1.0), "lam must be finite and >= 0"),
        (dict(w=[1.0, 2.0, 3.0], lam=[1.0]), "lam must be"),
        (dict(w=[1.0, 2.0], lam=1.0, mass=[1.0, 0.0]), "mass must be > 0"),
        (dict(w=[1.0, 2.0], lam=1.0, periodic=1.0, left_wall=(1.0, 0.0)), "periodic cannot"),
        (dict(w=[1.0, 2.0], lam=1.0, left_wall=(-1.0, 0.0)), "left_wall"),
    ],
)
def test_bad_input_is_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        tv1d(**kwargs)
