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


def test_a_law_without_closed_form_has_no_compiled_twin():
    eos = make_equation_of_state(law="expression", expression="rho**2/(2 - rho)", max_density=2.0)
    assert PK.law_parameters(eos) is None
