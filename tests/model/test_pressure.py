"""Equations of state (davinci_fluids.model.pressure): closed forms against quadrature, the
identities between P, e, W and h, the inverses and the conjugate, the tabulated expression
law against the closed forms it reproduces, and the errors for bad input."""

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import IntegrationWarning, quad
from scipy.special import expit

from davinci_fluids.errors import ConfigError
from davinci_fluids.model.pressure import (
    LAWS,
    EquationOfState,
    ExpressionLaw,
    LogLaw,
    PowerLaw,
    make_equation_of_state,
)

pytestmark = pytest.mark.exact

RC = 1600.0  # ρ_c [kg m-3]
P0 = 2.0e4  # [Pa]
SCALE = P0 / RC  # the scale of e and h [J kg-1]
EXPONENTS = (0.4, 1.0, 2.0, 3.5)


def density(t, rc=RC):
    """ρ with ln(ρ/(ρ_c − ρ)) = t, computed from the nearer end so that ρ_c − ρ keeps its digits."""
    t = np.asarray(t, dtype=float)
    return np.where(t > 0, rc - rc * expit(-t), rc * expit(t))


# densities clustered towards both ends: 1e-13 <= s, 1 - s, inside the table and beyond
T_SAMPLE = np.linspace(-30.0, 30.0, 241)
RHO = density(T_SAMPLE)
# beyond the table of an expression law (1e-12 <= s <= 1 - 1e-12), down to 1e-60 and 1 - 1e-15
RHO_TAILS = np.concatenate([RC * np.logspace(-60, -12.5, 40), density(np.linspace(28, 34.5, 20))])


def closed_laws():
    return [PowerLaw(P0, RC, n) for n in EXPONENTS] + [LogLaw(P0, RC)]


def power_text(n):
    return f"{P0}*(rho/({RC} - rho))**{n}"


# the log law, written to keep its digits at both ends (log1p near 0, RC - rho near RC)
LOG_TEXT = f"where(rho < {RC / 2}, -{P0}*log1p(-rho/{RC}), -{P0}*log(({RC} - rho)/{RC}))"


@pytest.fixture(scope="module")
def twins():
    """(closed form, the expression law given the same P)."""
    pairs = [(PowerLaw(P0, RC, n), ExpressionLaw(power_text(n), RC)) for n in EXPONENTS]
    return pairs + [(LogLaw(P0, RC), ExpressionLaw(LOG_TEXT, RC))]


@pytest.fixture(scope="module")
def all_laws(twins):
    return [law for pair in twins for law in pair]


def analytic_dpressure(law, rho):
    """P'(ρ) of the closed forms, written independently of the module (1 − s from ρ_c − ρ,
    which is exact near ρ_c)."""
    s, q = rho / RC, (RC - rho) / RC
    if isinstance(law, LogLaw):
        return P0 / (RC * q)
    n = law.exponent
    return P0 * n * s ** (n - 1) / (RC * q ** (n + 1))


def assert_close(actual, desired, rtol, atol):
    """|actual − desired| <= rtol |desired| + atol, atol an array or a number."""
    actual, desired = np.asarray(actual), np.asarray(desired)
    bad = ~(np.abs(actual - desired) <= rtol * np.abs(desired) + atol)
    assert not bad.any(), (actual[bad][:5], desired[bad][:5])


def integral(f, a, b):
    """∫ f dρ from a to b by quad in t = ln(ρ/(ρ_c − ρ)), dρ = ρ_c s (1 − s) dt, in which the
    integrands are smooth (exponentials for the power laws) and the ends are far away."""

    def integrand(t):
        weight = RC * expit(t) * expit(-t)
        return float(f(density(t))) * weight if weight > 0 else 0.0

    # from 0: the integrands vanish like e^(c t), c > 0, or t e^t; t = -300 is far enough
    ta = -300.0 if a == 0 else math.log(a / (RC - a))
    tb = math.log(b / (RC - b))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IntegrationWarning)
        return quad(integrand, ta, tb, epsabs=0.0, epsrel=1e-12, limit=200)[0]


# ---------------------------------------------------------------------------------------------
# The pressure.


def test_pressure_increases_from_zero_and_diverges(all_laws):
    top = np.nextafter(RC, 0)
    for law in all_laws:
        p = law.pressure(RHO)
        assert law.pressure(0.0) == 0.0
        assert np.all(np.diff(p) > 0) and p[0] > 0, law
        assert law.pressure(top) > 30 * P0  # the log law: ln(1e16)
        assert np.all(np.isinf(law.pressure([RC, 2 * RC, np.inf])))
        assert np.isnan(law.pressure(-1.0)) and np.isnan(law.pressure(np.nan))
        np.testing.assert_allclose(law.sound_speed(RHO) ** 2, law.dpressure(RHO), rtol=1e-14)
        assert np.all(law.dpressure(RHO) > 0)
        assert np.isinf(law.dpressure(RC)) and np.isinf(law.sound_speed(RC))


def test_dpressure_is_the_derivative_of_the_pressure(twins):
    for closed, tabulated in twins:
        rho = np.concatenate([RHO, RHO_TAILS])
        exact = analytic_dpressure(closed, rho)
        np.testing.assert_allclose(closed.dpressure(rho), exact, rtol=1e-12)
        np.testing.assert_allclose(tabulated.dpressure(rho), exact, rtol=1e-8)
    # P'(0+): 0, P0/ρ_c or +inf for n >, =, < 1; P0/ρ_c for the log law
    for closed, tabulated in twins:
        expected = {0.4: np.inf, 1.0: SCALE, 2.0: 0.0, 3.5: 0.0}.get(
            getattr(closed, "exponent", 1.0)
        )
        assert closed.dpressure(0.0) == expected
        assert tabulated.dpressure(0.0) == pytest.approx(expected, rel=1e-9)


# ---------------------------------------------------------------------------------------------
# Energies and enthalpy: closed forms against quadrature, identities, normalisation.

PAIRS = [(1e-9, 1e-3), (1e-3, 0.3), (0.3, 0.5), (0.5, 0.97), (0.97, 1 - 1e-6)]


def test_closed_forms_against_quadrature():
    for law in closed_laws():

        def dpressure(x, law=law):
            return analytic_dpressure(law, x)

        for sa, sb in PAIRS:
            a, b = RC * sa, RC * sb
            de = integral(lambda x, law=law: law.pressure(x) / x**2, a, b)
            dh = integral(lambda x, d=dpressure: d(x) / x, a, b)
            dw = integral(lambda x, law=law: law.enthalpy(x), a, b)
            ea, eb = law.internal_energy([a, b])
            ha, hb = law.enthalpy([a, b])
            wa, wb = law.energy_density([a, b])
            assert eb - ea == pytest.approx(de, rel=1e-10), (law, sa, sb)
            assert hb - ha == pytest.approx(dh, rel=1e-10), (law, sa, sb)
            assert wb - wa == pytest.approx(dw, rel=1e-9, abs=1e-12 * P0), (law, sa, sb)
        # W(0) = 0: W(b) is the integral of h from 0
        for sb in (1e-6, 0.5, 0.9):
            w = integral(lambda x, law=law: law.enthalpy(x), 0.0, RC * sb)
            assert law.energy_density(RC * sb) == pytest.approx(w, rel=1e-8, abs=1e-10 * P0)


@pytest.mark.parametrize("which", ["closed", "tabulated"])
def test_identities_between_p_e_w_h(twins, which):
    """h = e + P/ρ, W = ρ e and P = ρ h − W (W is the Legendre transform behind P)."""
    for pair in twins:
        law = pair[0] if which == "closed" else pair[1]
        rho = np.concatenate([RHO, RHO_TAILS])
        p, e = law.pressure(rho), law.internal_energy(rho)
        w, h = law.energy_density(rho), law.enthalpy(rho)
        tol = 1e-12 if which == "closed" else 1e-8
        np.testing.assert_allclose(h, e + p / rho, rtol=tol, atol=tol * SCALE)
        np.testing.assert_allclose(w, rho * e, rtol=1e-15, atol=0)
        assert_close(rho * h - w, p, rtol=tol, atol=tol * P0 * rho / RC)


def test_normalisation_of_the_closed_forms():
    """e(0+) = h(0+) = 0 for n > 1; e(ρ_c−) = 0 for n < 1 and the log law; e(ρ_c/2) = 0 for
    n = 1; h(0+) = −∞ where n <= 1."""
    near_top = density(27.6)  # 1 - s = 1e-12
    for law in closed_laws():
        n = getattr(law, "exponent", None)
        assert law.energy_density(0.0) == 0.0
        if n is not None and n > 1:
            assert law.internal_energy(0.0) == 0.0 and law.enthalpy(0.0) == 0.0
        else:
            assert law.enthalpy(0.0) == -np.inf and law.internal_energy(0.0) == -np.inf
        if n is None or n < 1:
            assert abs(law.internal_energy(near_top)) < 1e-4 * SCALE
            assert law.energy_density(near_top) == pytest.approx(0.0, abs=1e-4 * P0)
        if n == 1:
            assert law.internal_energy(RC / 2) == 0.0


def test_energy_density_is_convex_with_derivative_h(all_laws):
    rho = np.linspace(0.0, RC, 4001)[1:-1]
    for law in all_laws:
        w = law.energy_density(rho)
        second = w[2:] - 2 * w[1:-1] + w[:-2]
        assert np.all(second >= -1e-12 * np.abs(w[1:-1])), law
        # W' = h by central differences, steps relative to the distance to the nearer end (up
        # to 1 - s = 5e-5: closer to ρ_c, W is too large against its increments)
        x = density(np.linspace(-30, 10, 81))
        step = 1e-4 * np.minimum(x, RC - x)
        up, down = x + step, x - step
        dw = (law.energy_density(up) - law.energy_density(down)) / (up - down)
        np.testing.assert_allclose(dw, law.enthalpy(x), rtol=1e-7, atol=1e-7 * SCALE)
        # the extended-value conventions
        assert law.energy_density(0.0) == 0.0
        assert np.all(np.isposinf(law.energy_density([-1e-300, -1.0, RC, 1.5 * RC])))
        assert np.all(np.diff(law.enthalpy(RHO)) > 0)


# ---------------------------------------------------------------------------------------------
# Inverses.

exponents = st.one_of(
    st.sampled_from([0.5, 1.0, 2.0]),
    st.floats(0.1, 0.95),
    st.floats(1.05, 8.0),
)


@settings(max_examples=40, deadline=None)
@given(
    n=exponents,
    p0=st.floats(1e-2, 1e8),
    rc=st.floats(1e-2, 1e4),
    t=st.lists(st.floats(-40.0, 30.0), min_size=1, max_size=8),
)
def test_density_from_enthalpy_inverts_enthalpy(n, p0, rc, t):
    law = PowerLaw(p0, rc, n)
    rho = density(t, rc)
    back = law.density_from_enthalpy(law.enthalpy(rho))
    np.testing.assert_allclose(back, rho, rtol=1e-12, atol=0)


def test_density_from_enthalpy_near_both_ends(all_laws):
    s = np.array([1e-300, 1e-100, 1e-20, 1e-9, 0.5, 1 - 1e-9, 1 - 1e-12, 1 - 1e-14])
    rho = np.where(s < 0.5, RC * s, RC - RC * (1 - s))
    for law in all_laws:
        h = law.enthalpy(rho)
        normal = np.abs(h) > 1e-290  # an enthalpy that is not subnormal
        back = law.density_from_enthalpy(h)
        np.testing.assert_allclose(back[normal], rho[normal], rtol=1e-12, atol=0)
        top = np.nextafter(RC, 0)
        assert law.density_from_enthalpy(law.enthalpy(top)) == top
        assert law.density_from_enthalpy(np.inf) == top
        assert law.density_from_enthalpy(1e300) == top
        assert np.isnan(law.density_from_enthalpy(np.nan))
        h0 = law.enthalpy(0.0)
        assert law.density_from_enthalpy(-np.inf) == 0.0
        if np.isfinite(h0):
            assert law.density_from_enthalpy([h0, h0 - 1.0, -1e300]).tolist() == [0, 0, 0]


def shifted_residual(law, rho, z, k):
    """|h(ρ) + kρ − z| in units of t = ln(ρ/(ρ_c − ρ)), over what rounding ρ allows."""
    rc = law.max_density
    s, q = rho / rc, (rc - rho) / rc
    slope = law.dpressure(rho) * q + k * rc * s * q  # d(h + kρ)/dt
    t = np.log(rho / (rc - rho))
    allowed = 4 * np.finfo(float).eps / q + 1e-12 * np.maximum(1, np.abs(t))
    return np.abs(law.enthalpy(rho) + k * rho - z) / slope / allowed


@settings(max_examples=40, deadline=None)
@given(
    n=exponents,
    t=st.lists(st.floats(-40.0, 30.0), min_size=1, max_size=6),
    log_k=st.floats(-8.0, 4.0),
    log=st.booleans(),
)
def test_solve_shifted_solves_its_equation(n, t, log_k, log):
    law = LogLaw(P0, RC) if log else PowerLaw(P0, RC, n)
    k = 10.0**log_k
    target = density(t)
    z = law.enthalpy(target) + k * target
    rho = law.solve_shifted(z, k)
    assert np.all((rho >= 0) & (rho < RC))
    np.testing.assert_allclose(rho, target, rtol=1e-11)
    assert np.all(shifted_residual(law, rho, z, k) <= 1)


def test_solve_shifted_on_all_laws(all_laws):
    rng = np.random.default_rng(7)
    target = np.concatenate([RHO, RHO_TAILS])
    k = 10.0 ** rng.uniform(-8, 4, target.size)
    for law in all_laws:
        z = law.enthalpy(target) + k * target
        rho = law.solve_shifted(z, k)
        assert np.all((rho >= 0) & (rho < RC))
        ok = np.abs(law.enthalpy(target)) > 1e-290
        np.testing.assert_allclose(rho[ok], target[ok], rtol=1e-11)
        assert np.all(shifted_residual(law, rho[ok], z[ok], k[ok]) <= 1), law
        # ρ = 0 where h(0+) >= z, whatever k; k = 0 is density_from_enthalpy
        h0 = law.enthalpy(0.0)
        if np.isfinite(h0):
            assert np.all(law.solve_shifted([h0, h0 - 5.0], [0.0, 3.0]) == 0.0)
        np.testing.assert_array_equal(law.solve_shifted(z, 0.0), law.density_from_enthalpy(z))
        # monotone in z, decreasing in k
        zz = np.linspace(-50, 5000, 101) * SCALE
        assert np.all(np.diff(law.solve_shifted(zz, 0.1)) >= 0)
        assert np.all(np.diff(law.solve_shifted(300 * SCALE, [0.0, 0.1, 1.0, 10.0])) <= 0)


def test_solve_shifted_broadcasts_and_refuses_bad_k():
    law = PowerLaw(P0, RC, 2.0)
    z = np.array([[0.0], [10.0], [100.0]])
    k = np.array([0.0, 0.5, 2.0, 8.0])
    out = law.solve_shifted(z, k)
    assert out.shape == (3, 4)
    for i in range(3):
        for j in range(4):
            assert out[i, j] == law.solve_shifted(z[i, 0], k[j])
    with pytest.raises(ValueError, match="k must be finite"):
        law.solve_shifted(1.0, -1.0)
    with pytest.raises(ValueError, match="k must be finite"):
        law.solve_shifted([1.0, 2.0], [1.0, np.nan])


# ---------------------------------------------------------------------------------------------
# The conjugate.


T_FINE = np.linspace(-40, 34, 20001)
DT_FINE = T_FINE[1] - T_FINE[0]


def test_conjugate_is_the_supremum(all_laws):
    rho = density(T_FINE)
    p = np.concatenate([np.linspace(-30, 60, 46) * SCALE, [-1e6 * SCALE, 1e6 * SCALE]])
    for law in all_laws:
        w = law.energy_density(rho)
        star = law.conjugate(p)
        assert np.all(np.isfinite(star)), law
        # the supremum over the sample, refined 1000 times around its maximiser
        best = np.argmax(rho[None, :] * p[:, None] - w[None, :], axis=1)
        fine = density(T_FINE[best][:, None] + np.linspace(-2, 2, 2001)[None, :] * DT_FINE)
        sampled = np.max(fine * p[:, None] - law.energy_density(fine), axis=1)
        assert np.all(star >= sampled - 1e-11 * np.abs(sampled)), law
        assert np.all(star - sampled <= 1e-6 * P0 + 1e-9 * np.abs(star)), law
        # Fenchel–Young with equality at ρ(p)
        r = law.density_from_enthalpy(p)
        tol = 1e-12 if isinstance(law, PowerLaw | LogLaw) else 1e-8  # the table: e + P/ρ ≈ h
        np.testing.assert_allclose(law.energy_density(r) + star, r * p, rtol=tol, atol=tol * P0)
        # W*(p) = P(ρ(p)), the pressure as a function of the enthalpy, where floats resolve
        # ρ(p) well (1 - s > 1e-6; nearer ρ_c, ρ_c − ρ has few digits and W* = P + ρ(p − h))
        resolved = RC - r > 1e-6 * RC
        np.testing.assert_allclose(star[resolved], law.pressure(r[resolved]), rtol=1e-9)
        h0 = law.enthalpy(0.0)
        if np.isfinite(h0):
            assert np.all(law.conjugate([h0, h0 - 1.0, -1e300]) == 0.0)
        assert law.conjugate(np.inf) == np.inf and np.isnan(law.conjugate(np.nan))


def test_log_law_conjugate_is_the_softplus():
    law = LogLaw(P0, RC)
    p = np.concatenate([np.linspace(-800, 800, 161) * SCALE, [-1e300, 1e300]])
    tau = p / SCALE
    star = law.conjugate(p)
    np.testing.assert_allclose(star, P0 * np.logaddexp(0.0, tau), rtol=1e-14)
    generic = EquationOfState.conjugate(law, p[:-2])
    np.testing.assert_allclose(star[:-2], generic, rtol=1e-12, atol=1e-300)


# ---------------------------------------------------------------------------------------------
# The tabulated law.


def test_expression_law_reproduces_the_closed_forms(twins):
    """The table (nodes equally spaced in ln r, 1e-12 <= s <= 1 - 1e-12) and its tails match
    the closed forms to about 1e-10 (measured); 1e-7 is required."""
    rho = np.concatenate([RHO, RHO_TAILS])
    p = np.linspace(-30, 60, 91) * SCALE
    k = np.logspace(-6, 3, rho.size)
    for closed, tabulated in twins:
        assert closed.enthalpy(0.0) == tabulated.enthalpy(0.0)
        for name in ("internal_energy", "enthalpy"):
            a, b = getattr(closed, name)(rho), getattr(tabulated, name)(rho)
            np.testing.assert_allclose(b, a, rtol=1e-7, atol=1e-7 * SCALE, err_msg=name)
        assert_close(
            tabulated.energy_density(rho), closed.energy_density(rho), 1e-7, 1e-7 * P0 * rho / RC
        )
        np.testing.assert_allclose(
            tabulated.density_from_enthalpy(p), closed.density_from_enthalpy(p), rtol=1e-7
        )
        np.testing.assert_allclose(
            tabulated.conjugate(p), closed.conjugate(p), rtol=1e-7, atol=1e-7 * P0
        )
        z = closed.enthalpy(rho) + k * rho
        np.testing.assert_allclose(tabulated.solve_shifted(z, k), rho, rtol=1e-7)


# P = P0 (e^(2s) − 1)/(1 − s)^1.5: P ∝ ρ at 0 (h(0+) = −∞), ∝ (ρ_c − ρ)^−1.5 at ρ_c (e(ρ_c−)
# infinite), so e(ρ_c/2) = 0
MIXED_TEXT = f"{P0}*expm1(2*rho/{RC})/(({RC} - rho)/{RC})**1.5"


def mixed_dpressure(x):
    s, q = x / RC, (RC - x) / RC
    return P0 / RC * (2 * np.exp(2 * s) / q**1.5 + 1.5 * np.expm1(2 * s) / q**2.5)


def test_expression_law_against_quadrature():
    law = ExpressionLaw(MIXED_TEXT, RC)
    assert law.enthalpy(0.0) == -np.inf and law.internal_energy(RC / 2) == 0.0
    np.testing.assert_allclose(law.dpressure(RHO), mixed_dpressure(RHO), rtol=1e-8)
    for sa, sb in PAIRS:
        a, b = RC * sa, RC * sb
        de = integral(lambda x: law.pressure(x) / x**2, a, b)
        dh = integral(lambda x: mixed_dpressure(x) / x, a, b)
        ea, eb = law.internal_energy([a, b])
        ha, hb = law.enthalpy([a, b])
        assert eb - ea == pytest.approx(de, rel=1e-8), (sa, sb)
        assert hb - ha == pytest.approx(dh, rel=1e-8), (sa, sb)
    w = integral(law.enthalpy, 0.0, 0.9 * RC)
    assert law.energy_density(0.9 * RC) == pytest.approx(w, rel=1e-8)


@pytest.mark.parametrize(
    "text, h_zero, e_zero_at",
    [
        (f"{P0}*(rho/{RC})**2/sqrt(({RC} - rho)/{RC})", 0.0, 0.0),  # m = 2: e(0+) = h(0+) = 0
        (f"{P0}*sinh(rho/{RC})/sqrt(({RC} - rho)/{RC})", -np.inf, RC),  # m = 1, n = 1/2
    ],
)
def test_expression_law_normalisation(text, h_zero, e_zero_at):
    law = ExpressionLaw(text, RC)
    assert law.enthalpy(0.0) == h_zero
    if e_zero_at == 0.0:
        assert law.internal_energy(0.0) == 0.0
        assert law.internal_energy(1e-9 * RC) == pytest.approx(
            integral(lambda x: law.pressure(x) / x**2, 0.0, 1e-9 * RC), rel=1e-8
        )
    else:  # e(ρ_c−) = 0, e(ρ) ≈ −2 (P0/ρ_c) sinh(1) sqrt(1 − s) near ρ_c
        near = density(30.0)
        assert law.internal_energy(near) == pytest.approx(
            -2 * SCALE * math.sinh(1.0) * math.exp(-15.0), rel=1e-3
        )
        rise = integral(lambda x: law.pressure(x) / x**2, 0.9 * RC, near)
        e_far, e_near = law.internal_energy([0.9 * RC, near])
        assert e_near - e_far == pytest.approx(rise, rel=1e-8)


def test_expression_law_from_a_callable_and_as_written():
    law = ExpressionLaw(lambda rho: P0 * (rho / (RC - rho)) ** 2, RC)
    closed = PowerLaw(P0, RC, 2.0)
    np.testing.assert_allclose(law.enthalpy(RHO), closed.enthalpy(RHO), rtol=1e-7, atol=0)
    assert law.to_config()["expression"].startswith("<python callable")
    # the log law as usually written loses digits near ρ_c (1 − rho/ρ_c rounds): it is
    # accepted, its enthalpy stays within about 1e-5
    loose = ExpressionLaw(f"-{P0}*log1p(-rho/{RC})", RC)
    np.testing.assert_allclose(
        loose.enthalpy(RHO), LogLaw(P0, RC).enthalpy(RHO), rtol=1e-5, atol=1e-5 * SCALE
    )


# ---------------------------------------------------------------------------------------------
# Configuration and errors.


def test_make_and_to_config_round_trip():
    made = [
        make_equation_of_state("power", max_density=RC, scale=P0, exponent=2),
        make_equation_of_state("log", max_density=RC, scale=P0),
        make_equation_of_state("expression", max_density=RC, expression=power_text(3)),
    ]
    assert [m.law for m in made] == list(LAWS)
    assert made[0].to_config() == {"law": "power", "scale": P0, "exponent": 2.0}
    assert made[1].to_config() == {"law": "log", "scale": P0}
    assert made[2].to_config() == {"law": "expression", "expression": power_text(3)}
    for eos in made:
        again = make_equation_of_state(**eos.to_config(), max_density=eos.max_density)
        assert again == eos and type(again) is type(eos)
        np.testing.assert_array_equal(again.enthalpy(RHO), eos.enthalpy(RHO))
    assert made[0] == PowerLaw(P0, RC, 2.0) and hash(made[0]) == hash(PowerLaw(P0, RC, 2.0))


def test_scalars_and_shapes():
    law = PowerLaw(P0, RC, 2.0)
    for name in ("pressure", "dpressure", "sound_speed", "internal_energy", "energy_density",
                 "enthalpy", "density_from_enthalpy", "conjugate"):  # fmt: skip
        method = getattr(law, name)
        assert np.ndim(method(800.0)) == 0 and isinstance(float(method(800.0)), float)
        grid = np.full((2, 3), 800.0)
        assert method(grid).shape == (2, 3) and method(grid).dtype == np.float64
        assert method(np.array([])).shape == (0,)
    assert np.ndim(law.solve_shifted(1.0, 0.5)) == 0


def refused(key, fragment, **kwargs):
    with pytest.raises(ConfigError) as info:
        make_equation_of_state(**kwargs)
    assert info.value.key == key, (info.value.key, str(info.value))
    assert fragment in info.value.message, info.value.message
    assert isinstance(info.value, ValueError)
    return info.value.message


@pytest.mark.parametrize("bad", [0, -1.0, math.inf, math.nan, True, "1600", None, 10**400])
def test_bad_max_density(bad):
    refused("material.max_density", "finite number > 0", law="log", max_density=bad, scale=P0)


@pytest.mark.parametrize("bad", [0.0, -2.0, math.inf, math.nan, False, "2"])
def test_bad_scale_and_exponent(bad):
    refused("material.pressure.scale", "finite number > 0", law="log", max_density=RC, scale=bad)
    refused(
        "material.pressure.exponent", "finite number > 0",
        law="power", max_density=RC, scale=P0, exponent=bad,
    )  # fmt: skip


def test_bad_law_and_parameters():
    message = refused("material.pressure.law", "must be one of", law="cubic", max_density=RC)
    assert all(repr(name) in message for name in LAWS)
    refused("material.pressure.law", "must be one of", law=None, max_density=RC)
    refused("material.pressure.scale", "required", law="power", max_density=RC, exponent=2.0)
    refused("material.pressure.exponent", "required", law="power", max_density=RC, scale=P0)
    refused("material.pressure.scale", "required", law="log", max_density=RC)
    refused("material.pressure.expression", "required", law="expression", max_density=RC)
    refused(
        "material.pressure.exponent", "not used", law="log", max_density=RC, scale=P0, exponent=2
    )
    refused(
        "material.pressure.expression", "not used",
        law="power", max_density=RC, scale=P0, exponent=2, expression="rho",
    )  # fmt: skip
    refused(
        "material.pressure.scale", "not used",
        law="expression", max_density=RC, scale=P0, expression=power_text(2),
    )  # fmt: skip
    refused("material.pressure.expression", "must be text", law="expression", max_density=RC,
            expression=3.0)  # fmt: skip
    # another table's key
    with pytest.raises(ConfigError) as info:
        make_equation_of_state("log", max_density=-1, scale=P0, key="grains.pressure")
    assert info.value.key == "grains.max_density"


@pytest.mark.parametrize(
    "text, fragment",
    [
        (f"rho*({RC} - rho)", "must be finite and increasing"),  # decreases past ρ_c/2
        (f"1/(rho - {RC / 2})", "must be finite and increasing"),  # a pole inside
        (f"exp(1/({RC} - rho))", "must be finite and increasing"),  # overflows near ρ_c
        (f"(rho/{RC})**400", "must be finite and increasing"),  # underflows near 0
        (f"1 + rho/({RC} - rho)", "must vanish at rho = 0"),
        (f"rho/({RC} - rho) - 1", "must vanish at rho = 0"),  # negative near 0
        ("rho", "must grow without bound"),  # bounded at ρ_c
        (f"sqrt(-log1p(-rho/{RC}))", "must grow without bound"),  # slower than the log law
        ("42", "must be finite and increasing"),
        ("rho +", "cannot parse"),
        ("x/(1 - x)", "unknown name 'x'"),
    ],
)
def test_bad_expressions(text, fragment):
    message = refused(
        "material.pressure.expression", fragment,
        law="expression", max_density=RC, expression=text,
    )  # fmt: skip
    assert message.splitlines() == [message]


def test_constant_expression_law():
    with pytest.raises(ConfigError, match="must be an expression in rho") as info:
        ExpressionLaw(42.0, RC)
    assert info.value.key == "material.pressure.expression"


def test_expression_law_builds_quickly():
    import time

    start = time.perf_counter()
    ExpressionLaw(MIXED_TEXT, RC)
    assert time.perf_counter() - start < 0.5
