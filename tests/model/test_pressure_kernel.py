"""The compiled scalar twins of the closed-form equations of state against the NumPy laws."""

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from davinci_fluids.model import _pressure_kernel as PK
from davinci_fluids.model.pressure import make_equation_of_state

pytestmark = pytest.mark.exact  # twins (docs/developer.md, "Tests")

LAWS = [
    {"law": "log", "scale": 1.0 / np.log(2.0), "max_density": 2.0},
    {"law": "power", "scale": 3.0, "max_density": 1.5, "exponent": 2.0},
    {"law": "power", "scale": 0.5, "max_density": 1.0, "exponent": 1.0},
    {"law": "power", "scale": 0.5, "max_density": 1.0, "exponent": 0.5},
    {"law": "power", "scale": 100.0, "max_density": 2.0, "exponent": 3.0},
]


@numba.njit(cache=True)
def _solve_all(z, k, law):
    out = np.empty(z.size)
    for i in range(z.size):
        out[i] = PK.solve_shifted(z[i], k[i], law)
    return out


def _inputs(seed: int, n: int = 4000):
    rng = np.random.default_rng(seed)
    # right sides and shifts over many decades, both signs, with k = 0, +inf and NaN mixed in
    z = rng.normal(size=n) * 10.0 ** rng.uniform(-3, 4, size=n)
    k = np.abs(rng.normal(size=n)) * 10.0 ** rng.uniform(-4, 4, size=n)
    k[::7] = 0.0
    z[::401] = np.inf
    z[5::401] = np.nan
    return z, k


@pytest.mark.parametrize("params", LAWS, ids=lambda p: f"{p['law']}-{p.get('exponent', '')}")
@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_compiled_shifted_solve_equals_the_numpy_law(params, seed):
    """h(ρ) + kρ = z solved per element equals EquationOfState.solve_shifted to 4 ulps (the
    same Newton steps; only exp/log of two libraries may differ in their last bit), and keeps
    the conventions: 0 below h(0+), the last float below ρ_c at +inf, NaN at NaN."""
    eos = make_equation_of_state(**params)
    law = PK.law_parameters(eos)
    z, k = _inputs(seed)
    expected = eos.solve_shifted(z, k)
    got = _solve_all(z, k, law)
    assert np.array_equal(np.isnan(got), np.isnan(expected))
    ok = ~np.isnan(expected)
    np.testing.assert_array_max_ulp(got[ok], expected[ok], maxulp=4)
    assert np.all(got[ok] >= 0.0) and np.all(got[ok] < eos.max_density)


@numba.njit(cache=True)
def _solve_all_from(z, k, start, law):
    rho, t = np.empty(z.size), np.empty(z.size)
    for i in range(z.size):
        rho[i], t[i] = PK.solve_shifted_from(z[i], k[i], start[i], law)
    return rho, t


@pytest.mark.parametrize("params", LAWS, ids=lambda p: f"{p['law']}-{p.get('exponent', '')}")
@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_warm_started_solve_equals_its_twin_and_the_cold_solve(params, seed):
    """solve_shifted_from, compiled and NumPy, from starts near the root, far from it, at the
    ends of the range and NaN (cold): the two twins agree to 4 ulps, and both agree with the
    cold solve_shifted to the Newton iteration's stopping test (a few ulps of t, so a relative
    error of the density of at most 64 eps max(1, |t|))."""
    eos = make_equation_of_state(**params)
    law = PK.law_parameters(eos)
    z, k = _inputs(seed)
    rng = np.random.default_rng(seed + 1)
    cold = eos.solve_shifted(z, k)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_cold = np.log(cold / (eos.max_density - cold))
    start = np.where(np.isfinite(t_cold), t_cold, 0.0) + rng.normal(size=z.size) * 10.0 ** (
        rng.uniform(-12, 1, size=z.size)
    )
    start[::5] = np.nan
    start[1::11] = -1e6
    start[2::13] = 1e6
    rho_np, t_np = eos.solve_shifted_from(z, k, start)
    rho_nb, t_nb = _solve_all_from(z, k, start, law)
    assert np.array_equal(np.isnan(rho_nb), np.isnan(rho_np))
    ok = ~np.isnan(rho_np)
    np.testing.assert_array_max_ulp(rho_nb[ok], rho_np[ok], maxulp=4)
    assert np.array_equal(np.isnan(cold), np.isnan(rho_np))
    t_size = np.abs(np.where(np.isfinite(t_np), t_np, 0.0))  # ρ = 0 (t = −∞) compares exactly
    scale = 64 * np.finfo(float).eps * np.maximum(1.0, t_size)
    assert np.all(np.abs(rho_np[ok] - cold[ok]) <= scale[ok] * cold[ok])


def test_a_law_without_closed_form_has_no_compiled_twin():
    eos = make_equation_of_state(law="expression", expression="rho**2/(2 - rho)", max_density=2.0)
    assert PK.law_parameters(eos) is None


@pytest.mark.parametrize("params", [*LAWS, {"law": "power", "scale": 1.5, "max_density": 1.0,
                                            "exponent": 5.0}],
                         ids=lambda p: f"{p['law']}-{p.get('exponent', '')}")  # fmt: skip
def test_the_warm_solve_s_curvature_bound_holds(params):
    """The early stop of the warm Newton iteration rests on ``|F''| ≤ C F'`` for
    ``F(t) = h(t) + k ρ_c s(t) − z`` (``EquationOfState._curvature``, and its compiled twin):
    checked with a central difference of F' over the range of t and of k."""
    eos = make_equation_of_state(**params)
    law = PK.law_parameters(eos)
    C = eos._curvature()
    assert PK.curvature_bound(law) == C
    t = np.linspace(max(eos._t_low, -30.0), min(eos._t_high, 30.0), 2001)
    for k in (0.0, 1e-3, 1.0, 1e3):

        def slope(tt, k=k):
            _, dh = eos._enthalpy_t(tt)
            s = 1.0 / (1.0 + np.exp(-tt))
            return dh + k * eos.max_density * s * (1.0 - s)

        d = 1e-5
        curvature = (slope(t + d) - slope(t - d)) / (2 * d)
        assert np.all(np.abs(curvature) <= C * slope(t) * (1 + 1e-6))
