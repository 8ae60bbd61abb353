r"""Compiled scalar twins of the closed-form equations of state (:mod:`.pressure`).

The plane's implicit step (docs/plane.md, "The implicit step") solves, in every cell and at
every iteration of its dual solver, the shifted equation ``h(ρ) + k ρ = z`` of
:meth:`EquationOfState.solve_shifted <davinci_fluids.model.pressure.EquationOfState.solve_shifted>`.
Vectorised in NumPy that solve was more than half of the step's time (benchmarks/RESULTS.md,
"The plane"), so this module gives the same computation, element by element, for the laws
with closed forms, ``"power"`` and ``"log"``, to be called from compiled loops
(:mod:`davinci_fluids.solvers.plane._dual_kernel`).  An ``"expression"`` law (tabulated splines) has
no compiled twin: its callers use the NumPy path.

The readable twins are :meth:`EquationOfState.solve_shifted` and
:meth:`EquationOfState.solve_shifted_from` (the warm-started solve the plane's loop calls),
``_newton``, ``_invert``, ``_enthalpy_t`` and ``_density_of_t`` of :mod:`.pressure` for the
cold solve, and ``EquationOfState._warm_newton`` for the warm one (its own early stop and its
density from the last evaluation): the same formulas in the same order, with the same
safeguarded Newton iteration (Numerical Recipes' ``rtsafe`` rule) and the same stopping tests,
so the two agree to the last few ulps (``tests/model/test_pressure_kernel.py`` holds them
equal on random inputs).

A law is passed as a float64 vector :data:`LAW_PARAMETERS` long, built by
:func:`law_parameters`: ``[code, P₀, ρ_c, n, t_low, t_high, ρ_top, h(0+)]``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: law codes of :func:`law_parameters`
LOG, POWER = 1, 2
#: length of a law's parameter vector
LAW_PARAMETERS = 8
_EPS = float(np.finfo(np.float64).eps)


def law_parameters(eos) -> np.ndarray | None:
    """The parameter vector of a closed-form law, or None for a law with no compiled twin.

    ``[code, P₀ [Pa], ρ_c [kg m⁻³], n, t_low, t_high, ρ_top, h(0+)]``: ``t_low``/``t_high``
    the range of ``t = ln(ρ/(ρ_c − ρ))`` that float64 densities reach, ``ρ_top`` the last
    float below ρ_c, ``h(0+)`` the enthalpy's limit at 0 (0 or −∞).
    """
    law = getattr(eos, "law", None)
    if law == "log":
        code, exponent = LOG, 0.0
    elif law == "power":
        code, exponent = POWER, float(eos.exponent)
    else:
        return None
    return np.array([code, float(eos.scale), float(eos.max_density), exponent, eos._t_low,
                     eos._t_high, eos._rho_top, eos._h0], dtype=np.float64)  # fmt: skip


_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


@numba.njit(**_JIT)
def expit(x: float) -> float:
    """The logistic function ``1/(1 + e^(−x))``, as SciPy's ``expit`` evaluates it."""
    return 1.0 / (1.0 + math.exp(-x))


@numba.njit(**_JIT)
def _clip(t: float, law: np.ndarray) -> float:
    return min(max(t, law[4]), law[5])


@numba.njit(**_JIT)
def enthalpy_t(t: float, law: np.ndarray) -> tuple[float, float]:
    """``h`` and ``dh/dt`` at ``t = ln(ρ/(ρ_c − ρ))`` (``_enthalpy_t`` of the law)."""
    p0 = law[1] / law[2]
    if law[0] == LOG:
        return p0 * t, p0
    n = law[3]
    R = math.exp(t)
    if n == 1.0:
        return p0 * (t + 1 + R), p0 * (1 + R)
    E = math.exp((n - 1) * t)
    return p0 * E * (n / (n - 1) + R), p0 * n * E * (1 + R)


#: how ``_residual`` evaluates the logistic term: none (k = 0) or ``expit`` of ±t (the cold
#: solve); the warm-started solve has its own, ``_warm_residual``
_PLAIN, _TWO_EXP = 0, 1


@numba.njit(**_JIT)
def _residual(t: float, z: float, k: float, law: np.ndarray, mode: int) -> tuple[float, float]:
    """``F = h(t) + k ρ_c s(t) − z`` and ``dF/dt``, the logistic term as ``mode`` says (the
    NumPy twins' ``equation`` and ``shifted_equation``)."""
    h, dh = enthalpy_t(t, law)
    if mode == _PLAIN:
        return h - z, dh
    rc = law[2]
    s, q = expit(t), expit(-t)
    return h + k * rc * s - z, dh + k * rc * s * q


@numba.njit(**_JIT)
def _warm_residual(t: float, z: float, k: float, law: np.ndarray) -> tuple:
    """``(F, dF/dt, s, 1 − s)`` with the logistic term and its complement from one
    exponential, ``E = e^(−t)``, ``s = 1/(1 + E)``, ``1 − s = E s`` (the warm solve)."""
    h, dh = enthalpy_t(t, law)
    rc = law[2]
    e = math.exp(-t)
    s = 1.0 / (1.0 + e)
    q = 1.0 if math.isinf(e) else e * s
    return h + k * rc * s - z, dh + k * rc * s * q, s, q


@numba.njit(**_JIT)
def _safeguarded_step(t: float, F: float, dF: float, lo: float, hi: float,
                      last: float) -> tuple:  # fmt: skip
    """One step of Numerical Recipes' ``rtsafe`` rule from ``t`` (``pressure._step``):
    ``(new, lo, hi, bisect)``, the bracket narrowed by the sign of ``F``, and Newton's step
    unless it leaves the bracket, is not finite or would not halve the step before last."""
    a = t if F < 0 else lo
    b = t if F > 0 else hi
    newton = t - F / dF
    bisect = (not math.isfinite(newton)) or newton <= a or newton >= b or (
        abs(2.0 * F) > abs(last * dF))  # fmt: skip
    if F == 0:
        new = t
    elif bisect:
        new = 0.5 * (a + b)
    else:
        new = newton
    return new, a, b, bisect


@numba.njit(**_JIT)
def _newton(z: float, k: float, start: float, lower: float, upper: float, law: np.ndarray,
            mode: int) -> float:  # fmt: skip
    """Root in t of ``_residual``, bracketed by ``[lower, upper]``: ``pressure._newton`` for
    one element (Numerical Recipes' ``rtsafe`` rule, the same stopping test)."""
    t, lo, hi = start, lower, upper
    last = hi - lo
    for _ in range(200):
        F, dF = _residual(t, z, k, law, mode)
        new, lo, hi, _ = _safeguarded_step(t, F, dF, lo, hi, last)
        step = abs(new - t)
        last = step
        t = new
        tol = 4.0 * _EPS * max(1.0, abs(new))
        if step <= tol or hi - lo <= tol or F == 0:
            break
    return t


@numba.njit(**_JIT)
def invert(z: float, law: np.ndarray) -> float:
    """The t with ``h(t) = z``, for finite ``z > h(0+)`` (the law's ``_invert``)."""
    if law[0] == LOG:
        return _clip(z * law[2] / law[1], law)
    n = law[3]
    u = z * law[2] / law[1]
    if n == 1.0:
        if u <= 2:  # t <= 0 there, and t < u - 1
            upper = u - 1
            lower = u - 1 - math.exp(u - 1)
        else:
            upper = min(u - 1, math.log(u))
            gap = max(u - 1 - upper, 0.0)
            lower = max(math.log(gap) if gap > 0 else -math.inf, 0.0)
    elif n > 1:
        A = n / (n - 1)
        upper = min(math.log(u) / n, math.log(u / A) / (n - 1))
        lower = min(math.log(u / 2) / n, math.log(u / (2 * A)) / (n - 1))
    else:
        B = n / (1 - n)  # u = e^((n-1)t) (e^t - B), zero at t = ln B
        if u >= 0:
            log_2u = math.log(2 * u) if u > 0 else -math.inf
            log_u = math.log(u) if u > 0 else -math.inf
            upper = max(math.log(2 * B), log_2u / n)
            lower = max(math.log(B), log_u / n)
        else:
            upper = min(math.log(B), math.log(-u / B) / (n - 1))
            lower = min(math.log(B / 2), math.log(-2 * u / B) / (n - 1))
    upper = _clip(upper, law)
    lower = min(_clip(lower, law), upper)
    return _newton(z, 0.0, upper, lower, upper, law, _PLAIN)


@numba.njit(**_JIT)
def density_of_t(t: float, law: np.ndarray) -> float:
    """``ρ = ρ_c/(1 + e^(−t))``, kept below ρ_c (``_density_of_t``)."""
    rc = law[2]
    rho = rc - rc * expit(-t) if t > 0 else rc * expit(t)
    return min(rho, law[6])


@numba.njit(**_JIT)
def solve_shifted(z: float, k: float, law: np.ndarray) -> float:
    """The density ρ ∈ [0, ρ_c) with ``h(ρ) + k ρ = z`` (k ≥ 0), 0 where ``z <= h(0+)``,
    the last float below ρ_c at ``z = +∞``, NaN at NaN: ``EquationOfState.solve_shifted``
    for one element."""
    if math.isnan(z):
        return math.nan
    if z <= law[7]:
        return 0.0
    if z == math.inf:
        return law[6]
    t = invert(z, law)  # the solution for k = 0, an upper bound in general
    if k > 0:
        lower = law[4]
        zl = z - k * law[2]
        if zl > law[7]:
            lower = invert(zl, law)
        t = _newton(z, k, t, lower, t, law, _TWO_EXP)
    return density_of_t(t, law)


@numba.njit(**_JIT)
def curvature_bound(law: np.ndarray) -> float:
    """``C ≥ |F''|/F'`` for the warm equation ``F(t) = h(t) + k ρ_c s(t) − z``
    of the law (``EquationOfState._curvature``): 1 for ``log`` (h linear in t,
    ``|s''| ≤ s(1 − s)``), ``max(n, 1)`` for ``power`` (``h''/h' = n − 1 + R/(1 + R)``),
    so the error ``≈ |F''|/(2F') δ²`` left after a Newton step δ is at most ``C δ²/2``: the
    stopping test ``C δ² ≤ tol`` keeps a factor 2 for the change of F' over the step."""
    if law[0] == LOG:
        return 1.0
    return max(law[3], 1.0)


@numba.njit(**_JIT)
def _warm_newton(z: float, k: float, start: float, law: np.ndarray) -> tuple[float, float]:
    """``EquationOfState._warm_newton`` for one element: ``(ρ, t)`` (see there)."""
    rc = law[2]
    curvature = curvature_bound(law)
    t, lo, hi = _clip(start, law), law[4], law[5]
    last = hi - lo
    s = q = 0.0
    delta = 0.0
    t_eval = t
    exact = True  # the iteration cap (not reached in practice): the density from t itself
    for _ in range(200):
        t_eval = t
        F, dF, s, q = _warm_residual(t, z, k, law)
        new, lo, hi, bisect = _safeguarded_step(t, F, dF, lo, hi, last)
        step = abs(new - t)
        last = step
        delta = new - t
        t = new
        tol = 4.0 * _EPS * max(1.0, abs(new))
        if step <= tol or hi - lo <= tol or F == 0:
            exact = bisect and F != 0
            break
        # quadratic convergence: the error after a Newton step is at most about C step²
        if (not bisect) and curvature * (step * step) <= tol:
            exact = False
            break
    if exact:
        rho = density_of_t(t, law)
    elif t_eval > 0:
        # the logistic terms of the last evaluation, moved by its step: ρ_c − ρ = ρ_c (1 − s)
        # with d(1 − s)/dt = −s(1 − s); the neglected term is below δ²(1 − s) ~ ulps
        rho = rc - rc * (q - s * q * delta)
    else:
        rho = rc * (s + s * q * delta)
    return min(rho, law[6]), t


@numba.njit(**_JIT)
def solve_shifted_from(z: float, k: float, start: float, law: np.ndarray) -> tuple[float, float]:
    """``EquationOfState.solve_shifted_from`` for one element: ``(ρ, t)``, warm-started
    from the previous ``t`` unless ``start`` is NaN (or k is not positive)."""
    # the cold solve also takes the ends it already handles (z <= h(0+), +∞, NaN)
    if math.isnan(start) or not k > 0 or not (z > law[7] and z < math.inf):
        rho = solve_shifted(z, k, law)
        rc = law[2]
        t = math.log(rho / (rc - rho)) if rho > 0 else (-math.inf if rho == 0 else math.nan)
        return rho, t
    return _warm_newton(z, k, start, law)


__all__ = ["LAW_PARAMETERS", "LOG", "POWER", "density_of_t", "enthalpy_t", "expit", "invert",
           "law_parameters", "solve_shifted", "solve_shifted_from"]  # fmt: skip
