"""Equations of state of the compressible da Vinci fluid: pressure, energy and enthalpy.

The granular continuum has a density ρ [kg m⁻³] in ``[0, ρ_c)``, ``ρ_c`` the
``max_density`` (random close packing), and a barotropic pressure P(ρ) [Pa] that increases
and diverges at ``ρ_c``, so that the grains cannot be packed tighter.  From P follow

.. math::

    e(\\rho) = \\int \\frac{P}{\\rho^2}\\,d\\rho \\quad [\\mathrm{J\\,kg^{-1}}], \\qquad
    W(\\rho) = \\rho\\,e(\\rho) \\quad [\\mathrm{J\\,m^{-3}}], \\qquad
    h(\\rho) = W'(\\rho) = e + \\frac{P}{\\rho} \\quad [\\mathrm{J\\,kg^{-1}}],

the specific internal energy, the energy density and the specific enthalpy, with
``h' = P'/ρ > 0`` (so W is strictly convex), ``P = ρ W' − W`` and ``∇P = ρ ∇h``.  The
constant of integration of e is a free choice: adding C to e adds Cρ to W and C to h and
changes neither P nor the flow.  The laws below fix it as their closed forms do (*normalisation*):

- ``e(0+) = 0`` when finite (then ``h(0+) = 0``),
- otherwise ``e(ρ_c−) = 0`` when finite,
- otherwise ``e(ρ_c/2) = 0``.

W always satisfies ``W(0) = 0`` (as a limit); outside ``[0, ρ_c)`` it is ``+∞`` (the convex
extended-value energy), which is what the Legendre–Fenchel conjugate

.. math::

    W^*(p) = \\sup_{0 \\le \\rho < \\rho_c} (\\rho p - W(\\rho)) = P(\\rho(p)), \\qquad
    \\rho(p) = h^{-1}(p)\\ (0 \\text{ where } p \\le h(0+)),

needs: the pressure as a function of the enthalpy, finite for every real p.

Laws (``s = ρ/ρ_c``, ``r = s/(1 − s) = ρ/(ρ_c − ρ)``, ``t = ln r``):

``"power"`` (:class:`PowerLaw`), ``P = P₀ rⁿ``, n > 0:
    n ≠ 1: ``e = P₀ r^(n−1) / (ρ_c (n − 1))``, ``W = P (1 − s)/(n − 1)``,
    ``h = (P₀/ρ_c) r^(n−1) (n/(n − 1) + r)``; n = 1: ``e = (P₀/ρ_c) ln r``,
    ``W = P₀ s ln r``, ``h = (P₀/ρ_c)(ln r + 1 + r)``.  ``h(0+) = 0`` for n > 1 and −∞ for
    n ≤ 1.
``"log"`` (:class:`LogLaw`), ``P = −P₀ ln(1 − s)``:
    ``W = P₀ [(1 − s) ln(1 − s) + s ln s]``, ``h = (P₀/ρ_c) ln r`` (so ``s`` is the logistic
    function of ``h ρ_c/P₀``), ``W*(p) = P₀ ln(1 + exp(p ρ_c/P₀))`` (a softplus); h(0+) = −∞.
    W stays finite at ρ_c (``W(ρ_c−) = 0``), as it does for the power law with n < 1: there
    only the slope h diverges, and ``W = +∞`` at ρ_c itself is the constraint ``ρ < ρ_c``.
``"expression"`` (:class:`ExpressionLaw`), P(rho) a safe text expression:
    tabulated, see :class:`ExpressionLaw`.

Inverses (:meth:`EquationOfState.density_from_enthalpy`,
:meth:`EquationOfState.solve_shifted`) are solved for ``t = ln(ρ/(ρ_c − ρ))``, in which
``ρ = ρ_c/(1 + e^(−t))`` keeps its relative digits near 0 and ``ρ_c − ρ`` its digits near
``ρ_c``, by a safeguarded Newton iteration (bracketed, with bisection whenever Newton would
leave the bracket or shrink it slower than bisection) to a few ulps of t.  Where the solution
lies beyond the last float below ρ_c (``h`` too large for float64 to tell ρ from ρ_c) the
result is that float, ``nextafter(ρ_c, 0)``; where it lies below the smallest positive float it
is 0.

All methods take arrays (or numbers), broadcast them and return float64 arrays of that shape (a
NumPy scalar for scalar input).  For ρ < 0 the energy density is +∞ and the other functions
of ρ NaN; for ρ ≥ ρ_c they are all +∞.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicHermiteSpline
from scipy.special import expit, log_expit

from davinci_fluids.errors import ConfigError
from davinci_fluids.model.profiles import Expression, Profile, ProfileSpec, as_profile

#: The equations of state, by their ``law`` name.
LAWS = ("power", "log", "expression")

#: Values returned by the methods: an array, or a NumPy scalar for scalar input.
Values = NDArray[np.float64] | np.float64

_EPS = np.finfo(np.float64).eps
# ln of the smallest positive float: below it (in ln ρ) the density underflows to 0
_LOG_TINY = math.log(np.nextafter(0.0, 1.0))


def _quiet() -> np.errstate:
    """Silence NumPy's warnings: the functions are evaluated at their end points on purpose
    (0**negative, log 0, inf − inf in masked-out branches) and return the limits."""
    return np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore")


def _phi(c: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(e^(c y) − 1)/c``, equal to y at c = 0: the integral of ``e^(c y)`` from 0 to y."""
    if c == 0.0:
        return y
    return np.expm1(c * y) / c


def _log_phi_inverse(c: float, v: NDArray[np.float64]) -> NDArray[np.float64]:
    """The y with ``_phi(c, y) = v``: ``ln(1 + c v)/c`` (v at c = 0); −∞ where ``1 + c v <= 0``."""
    if c == 0.0:
        return v
    arg = c * v
    return np.where(arg > -1.0, np.log1p(np.maximum(arg, -1.0)) / c, -np.inf)


def _newton(
    fun: Callable[[NDArray[np.float64], NDArray[np.intp]], tuple[np.ndarray, np.ndarray]],
    start: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    max_iter: int = 200,
) -> NDArray[np.float64]:
    """Root of increasing functions by a safeguarded Newton iteration, element by element.

    ``fun(t, index)`` returns ``(F, dF/dt)`` at ``t`` for the elements ``index`` of the flat
    arrays.  ``[lower, upper]`` brackets the root (``F(lower) <= 0 <= F(upper)``); where the
    root lies outside, the iteration converges to the nearer end.  Newton's step is replaced by
    bisection where it would leave the bracket, is not finite, or would not halve the step
    before last (Numerical Recipes' ``rtsafe`` rule, which keeps the iteration from crawling
    along an exponential).  It stops at a step, or a bracket, of 4 ulps of ``max(1, |t|)``.
    """
    t, lo, hi = start.copy(), lower.copy(), upper.copy()
    last = hi - lo
    index = np.arange(t.size)
    for _ in range(max_iter):
        if index.size == 0:
            break
        tt = t[index]
        F, dF = fun(tt, index)
        new, a, b, _ = _step(tt, F, dF, lo, hi, last, index)
        step = np.abs(new - tt)
        last[index] = step
        t[index] = new
        tol = 4.0 * _EPS * np.maximum(1.0, np.abs(new))
        index = index[~((step <= tol) | (b - a <= tol) | (F == 0))]
    return t


def _step(tt: np.ndarray, F: np.ndarray, dF: np.ndarray, lo: np.ndarray, hi: np.ndarray,
          last: np.ndarray, index: np.ndarray) -> tuple[np.ndarray, ...]:  # fmt: skip
    """One safeguarded Newton step of the elements ``index`` at ``tt`` (:func:`_newton`'s
    rule): narrows their brackets ``lo``/``hi`` in place by the sign of ``F`` and returns
    ``(new, a, b, bisect)``, the new iterates, their brackets and where bisection was taken."""
    a = np.where(F < 0, tt, lo[index])
    b = np.where(F > 0, tt, hi[index])
    lo[index], hi[index] = a, b
    newton = tt - F / dF
    bisect = (
        ~np.isfinite(newton)
        | (newton <= a)
        | (newton >= b)
        | (np.abs(2.0 * F) > np.abs(last[index] * dF))
    )
    new = np.where(F == 0, tt, np.where(bisect, 0.5 * (a + b), newton))
    return new, a, b, bisect


def _number(value: object, key: str, what: str) -> float:
    """A finite positive float, or ConfigError naming ``key``."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ConfigError(key, f"must be a finite number > 0 ({what}), got {value!r}")
    try:
        number = float(value)
    except OverflowError:  # an integer beyond the float range
        raise ConfigError(key, f"must be a finite number > 0 ({what}), got {value!r}") from None
    if not (math.isfinite(number) and number > 0):
        raise ConfigError(key, f"must be a finite number > 0 ({what}), got {value!r}")
    return number


def _max_density_key(key: str) -> str:
    """``material.max_density`` for ``material.pressure``: the sibling of the pressure table."""
    parent = key.rpartition(".")[0]
    return f"{parent}.max_density" if parent else "max_density"


class EquationOfState:
    """A barotropic pressure law P(ρ) on ``[0, ρ_c)`` with its energies and inverses.

    Subclasses (:class:`PowerLaw`, :class:`LogLaw`, :class:`ExpressionLaw`) provide P and
    the closed forms or tables; this class applies the conventions outside ``[0, ρ_c)`` and
    solves the inverse problems.  Build one from config values with
    :func:`make_equation_of_state`.

    Attributes
    ----------
    law
        ``"power"``, ``"log"`` or ``"expression"``.
    max_density
        ρ_c [kg m⁻³], the density at which P diverges.
    """

    law: ClassVar[str]
    max_density: float

    # h(0+) [J kg-1]: 0 or -inf for the closed forms, set by the table for an expression
    _h0: float

    # ----------------------------------------------------------------------------------------
    # What a law provides, on 1-D arrays of densities in [0, max_density) or of t = ln r.

    def _pressure(self, rho: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _gauge_pressure(self, rho: np.ndarray) -> np.ndarray:
        """The pressure that W is the energy of: P − P(0) for a table, P for a closed form."""
        return self._pressure(rho)

    def _dpressure(self, rho: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _internal_energy(self, rho: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _energy_density(self, rho: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _enthalpy(self, rho: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _enthalpy_t(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """h and dh/dt as functions of ``t = ln(ρ/(ρ_c − ρ))``."""
        raise NotImplementedError

    def _invert(self, z: np.ndarray) -> np.ndarray:
        """The t with h(t) = z, for finite z > h(0+)."""
        raise NotImplementedError

    # ----------------------------------------------------------------------------------------
    # Shared machinery.

    def _check_parameters(self, **meanings: str) -> None:
        """Check the named fields (in this order) as finite positive numbers, each refused under
        its config key with its meaning (``max_density`` is a ``[material]`` key)."""
        for name, meaning in meanings.items():
            key = _max_density_key(self.key) if name == "max_density" else f"{self.key}.{name}"
            object.__setattr__(self, name, _number(getattr(self, name), key, meaning))

    def _setup_range(self) -> None:
        """The range of t that float64 densities can reach: ``[t_low, t_high]``."""
        rc = self.max_density
        top = float(np.nextafter(rc, 0.0))
        object.__setattr__(self, "_rho_top", top)
        object.__setattr__(self, "_t_high", math.log(top / (rc - top)))
        # below t_low, ρ_c/(1 + e^-t) underflows to 0
        object.__setattr__(self, "_t_low", _LOG_TINY - math.log(rc) - 1.0)

    def _density_of_t(self, t: np.ndarray) -> np.ndarray:
        """ρ = ρ_c/(1 + e^(−t)), kept below ρ_c (the last float below it at most); for t > 0
        as ``ρ_c − ρ_c/(1 + e^t)``, whose small term keeps its digits, so that ρ is rounded
        once, to the nearest float."""
        rc = self.max_density
        rho = np.where(t > 0, rc - rc * expit(-t), rc * expit(t))
        return np.minimum(rho, self._rho_top)  # type: ignore[attr-defined]

    def _t_of_density(self, rho: np.ndarray) -> np.ndarray:
        """t = ln(ρ/(ρ_c − ρ)); ρ_c − ρ is exact for ρ >= ρ_c/2, so t keeps its digits."""
        return np.log(rho / (self.max_density - rho))

    def _clip_t(self, t: np.ndarray) -> np.ndarray:
        return np.clip(t, self._t_low, self._t_high)  # type: ignore[attr-defined]

    def _evaluate(
        self, rho: ArrayLike, inside: Callable[[np.ndarray], np.ndarray], below: float
    ) -> Values:
        """``inside`` on [0, ρ_c), ``below`` for ρ < 0, +∞ for ρ >= ρ_c, NaN for NaN."""
        rho = np.asarray(rho, dtype=np.float64)
        out = np.full(rho.shape, np.nan)
        ok = (rho >= 0) & (rho < self.max_density)
        with _quiet():
            if ok.any():
                out[ok] = inside(rho[ok])
        out[rho < 0] = below
        out[rho >= self.max_density] = np.inf
        return out[()]

    # ----------------------------------------------------------------------------------------
    # Public functions of the density.

    def pressure(self, rho: ArrayLike) -> Values:
        """Pressure P(ρ) [Pa]; +∞ for ρ >= ρ_c, NaN for ρ < 0.

        Parameters
        ----------
        rho
            Density ρ [kg m⁻³].
        """
        return self._evaluate(rho, self._pressure, np.nan)

    def dpressure(self, rho: ArrayLike) -> Values:
        """P'(ρ) = c² [m² s⁻²], the squared sound speed; +∞ for ρ >= ρ_c, NaN for ρ < 0.

        At ρ = 0 it is the limit P'(0+), which may be 0 or +∞ (power law with n > 1, n < 1).
        """
        return self._evaluate(rho, self._dpressure, np.nan)

    def sound_speed(self, rho: ArrayLike) -> Values:
        """Sound speed ``c = sqrt(P'(ρ))`` [m s⁻¹]; +∞ for ρ >= ρ_c, NaN for ρ < 0."""
        return self._evaluate(rho, lambda r: np.sqrt(self._dpressure(r)), np.nan)

    def internal_energy(self, rho: ArrayLike) -> Values:
        """Specific internal energy ``e(ρ) = ∫ P/ρ² dρ`` [J kg⁻¹], normalised as in the module
        docstring; ``e(0) = e(0+)`` may be −∞.  +∞ for ρ >= ρ_c, NaN for ρ < 0."""
        return self._evaluate(rho, self._internal_energy, np.nan)

    def energy_density(self, rho: ArrayLike) -> Values:
        """Energy density ``W(ρ) = ρ e(ρ)`` [J m⁻³], convex, with ``W(0) = 0``; +∞ outside
        ``[0, ρ_c)`` (the convex extended-value function: ρ < 0 and ρ >= ρ_c are excluded)."""
        return self._evaluate(rho, self._energy_density, np.inf)

    def enthalpy(self, rho: ArrayLike) -> Values:
        """Specific enthalpy ``h(ρ) = W'(ρ) = e + P/ρ`` [J kg⁻¹], strictly increasing, with
        ``h' = P'/ρ``; ``h(0)`` is the limit h(0+), which may be −∞.  +∞ for ρ >= ρ_c, NaN for
        ρ < 0."""
        return self._evaluate(rho, self._enthalpy, np.nan)

    # ----------------------------------------------------------------------------------------
    # Inverses and the conjugate.

    def density_from_enthalpy(self, h: ArrayLike) -> Values:
        """The density with enthalpy h, ``ρ = h⁻¹(h)`` [kg m⁻³], in ``[0, ρ_c)``.

        ``ρ = 0`` where ``h <= h(0+)`` (the subdifferential of W at 0 is ``(−∞, h(0+)]``);
        ``+∞`` gives the last float below ρ_c, NaN gives NaN.

        Parameters
        ----------
        h
            Specific enthalpy [J kg⁻¹].
        """
        return self.solve_shifted(h, 0.0)

    def solve_shifted(self, z: ArrayLike, k: ArrayLike) -> Values:
        """The density ρ ∈ [0, ρ_c) with ``h(ρ) + k ρ = z`` [kg m⁻³].

        This is the proximal step of W: ρ minimises ``W(ρ) + (k/2) ρ² − z ρ``, and solves the
        equation where ``h(0+) < z``; where ``h(0+) >= z`` it is 0.  The left side increases in
        ρ, so the solution is unique; it is bracketed between the solutions of ``h(ρ) = z`` and
        ``h(ρ) = z − k ρ_c`` and found by a safeguarded Newton iteration in
        ``t = ln(ρ/(ρ_c − ρ))`` (module docstring).

        Parameters
        ----------
        z
            Right side [J kg⁻¹]; ``+∞`` gives the last float below ρ_c, NaN gives NaN.
        k
            Coefficient k >= 0 [J kg⁻¹ per kg m⁻³ = m⁵ kg⁻¹ s⁻²], finite; broadcast with z.

        Raises
        ------
        ValueError
            If some k is negative or not finite.
        """
        z, k = np.broadcast_arrays(np.asarray(z, dtype=np.float64), np.asarray(k, np.float64))
        if not np.all(np.isfinite(k) & (k >= 0)):
            raise ValueError("solve_shifted: k must be finite and >= 0")
        out = np.full(z.shape, np.nan)
        out[z <= self._h0] = 0.0
        out[np.isposinf(z)] = self._rho_top  # type: ignore[attr-defined]
        todo = (z > self._h0) & np.isfinite(z)
        if not todo.any():
            return out[()]
        rc = self.max_density
        zt, kt = z[todo], k[todo]
        with _quiet():
            t = self._invert(zt)  # the solution for k = 0, an upper bound in general
            shifted = kt > 0
            if shifted.any():
                zs, ks = zt[shifted], kt[shifted]
                upper = t[shifted]
                # h(ρ) <= z − k ρ_c implies h(ρ) + k ρ < z: the root of h = z − k ρ_c is below
                lower = np.full(zs.shape, self._t_low)  # type: ignore[attr-defined]
                reach = zs - ks * rc > self._h0
                lower[reach] = self._invert(zs[reach] - ks[reach] * rc)

                def shifted_equation(tt: np.ndarray, index: np.ndarray) -> tuple:
                    h, dh = self._enthalpy_t(tt)
                    s, q = expit(tt), expit(-tt)
                    kk = ks[index]
                    return h + kk * rc * s - zs[index], dh + kk * rc * s * q

                t[shifted] = _newton(shifted_equation, upper, lower, upper)
            out[todo] = self._density_of_t(t)
        return out[()]

    def solve_shifted_from(self, z: ArrayLike, k: ArrayLike,
                           start: ArrayLike) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """:meth:`solve_shifted` warm-started: the density and its ``t = ln(ρ/(ρ_c − ρ))``.

        Where ``start`` (a previous ``t``, broadcast with z) is not NaN, the safeguarded Newton
        iteration starts there, clipped to ``[t_low, t_high]``, with that whole range as its
        bracket, and evaluates the logistic function and its complement from one
        exponential (``E = e^(−t)``, ``s = 1/(1 + E)``, ``1 − s = E s``): a nearby start
        needs about half the steps of the cold solve, at half the exponentials per step; it
        also stops after a Newton step small enough for the error left to be within the
        tolerance, and takes the density from its last evaluation (:meth:`_warm_newton`).
        Where ``start`` is NaN it is :meth:`solve_shifted` itself.  The two agree to the
        iteration's stopping test (a few ulps of t).  The plane's implicit step calls it once
        per dual iteration, each cell starting from its previous answer
        (:class:`~davinci_fluids.solvers.plane.energy.StoredEnergy`); its compiled twin is
        :func:`davinci_fluids.model._pressure_kernel.solve_shifted_from`.

        Returns
        -------
        rho, t
            ``rho`` as :meth:`solve_shifted` gives it [kg m⁻³]; ``t`` (−∞ where ρ = 0,
            NaN where z is NaN).
        """
        z, k, start = np.broadcast_arrays(np.asarray(z, dtype=np.float64),
                                          np.asarray(k, np.float64),
                                          np.asarray(start, np.float64))  # fmt: skip
        shape = z.shape
        z, k, start = z.ravel(), k.ravel(), start.ravel()
        rho = np.full(z.shape, np.nan)
        t = np.full(z.shape, np.nan)
        # the cold solve also takes the ends it already handles: ρ = 0 (t = −∞) where
        # z <= h(0+), the last float below ρ_c at z = +∞, NaN at NaN
        todo = ~np.isnan(start) & (k > 0) & (z > self._h0) & np.isfinite(z)
        cold = ~todo
        if cold.any():
            rho[cold] = self.solve_shifted(z[cold], k[cold])
            with _quiet():
                t[cold] = self._t_of_density(rho[cold])
        if todo.any():
            with _quiet():
                rho[todo], t[todo] = self._warm_newton(z[todo], k[todo], start[todo])
        return rho.reshape(shape), t.reshape(shape)

    def _curvature(self) -> float:
        """``C ≥ |F''|/F'`` for the warm equation ``F = h(t) + k ρ_c s(t) − z``: 1 for
        ``log`` (h linear in t, ``|s''| ≤ s(1 − s)``), ``max(n, 1)`` for ``power``
        (``h''/h' = n − 1 + R/(1 + R)`` lies in ``(n − 1, n)``).  The error ``≈ |F''|/(2F') δ²``
        left after a Newton step δ is then at most ``C δ²/2``, so the stopping test
        ``C δ² ≤ tol`` keeps a factor 2 for the change of F' over the step.  An
        ``expression`` law (splines) has no such bound: ∞, so its iteration keeps the
        confirming step."""
        if self.law == "log":
            return 1.0
        if self.law == "power":
            return max(float(self.exponent), 1.0)
        return math.inf

    def _warm_newton(self, z: np.ndarray, k: np.ndarray,
                     start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """The safeguarded Newton iteration of :func:`_newton` on the warm equation, from
        ``start`` with the whole range ``[t_low, t_high]`` as its bracket: ``(ρ, t)``.

        Two things make it cheaper than :func:`_newton` with the same stopping test.  It also
        stops after a Newton step whose size ``δ`` has ``C δ² ≤ 4 eps max(1, |t|)``
        (:meth:`_curvature`): the error left after such a step is below that, so the step that
        would confirm it is not taken (half the cells of the plane's dual loop needed it).  And
        the density comes from the last evaluation's logistic terms moved by its step,
        ``ρ_c (s + s(1 − s) δ)`` (for t > 0, ``ρ_c − ρ_c ((1 − s) − s(1 − s) δ)``), whose
        neglected term is ``O(δ²)``: no exponential of its own, unless the iteration ended on
        a bisection.  The compiled twin is
        :func:`davinci_fluids.model._pressure_kernel._warm_newton`.
        """
        rc = self.max_density
        curvature = self._curvature()
        t = self._clip_t(start)
        lo = np.full(t.shape, self._t_low)  # type: ignore[attr-defined]
        hi = np.full(t.shape, self._t_high)  # type: ignore[attr-defined]
        last = hi - lo
        rho = np.full(t.shape, np.nan)
        index = np.arange(t.size)
        for _ in range(200):
            if index.size == 0:
                break
            tt = t[index]
            h, dh = self._enthalpy_t(tt)
            e = np.exp(-tt)
            s = 1.0 / (1.0 + e)
            q = np.where(np.isinf(e), 1.0, e * s)
            kk = k[index]
            F = h + kk * rc * s - z[index]
            dF = dh + kk * rc * s * q
            new, a, b, bisect = _step(tt, F, dF, lo, hi, last, index)
            step = np.abs(new - tt)
            last[index] = step
            delta = new - tt
            t[index] = new
            tol = 4.0 * _EPS * np.maximum(1.0, np.abs(new))
            converged = (step <= tol) | (b - a <= tol) | (F == 0)
            done = converged | (~bisect & (curvature * (step * step) <= tol))
            # the density from this evaluation where the iteration ends on a Newton step (or
            # at the root); after a bisection, from t itself
            moved = done & ~(converged & bisect & (F != 0))
            rho[index[moved]] = np.where(
                tt[moved] > 0,
                rc - rc * (q[moved] - s[moved] * q[moved] * delta[moved]),
                rc * (s[moved] + s[moved] * q[moved] * delta[moved]),
            )
            exact = done & ~moved
            rho[index[exact]] = self._density_of_t(new[exact])
            index = index[~done]
        if index.size:  # the iteration cap (not reached in practice): from t itself
            rho[index] = self._density_of_t(t[index])
        return np.minimum(rho, self._rho_top), t  # type: ignore[attr-defined]

    def conjugate(self, p: ArrayLike) -> Values:
        """The Legendre–Fenchel conjugate ``W*(p) = sup_ρ (ρ p − W(ρ))`` [Pa].

        The supremum is attained at ``ρ(p) = h⁻¹(p)`` (0 where ``p <= h(0+)``), where
        ``ρ p − W = P(ρ) + ρ (p − h(ρ))``: the pressure as a function of the enthalpy, written
        so that no digits cancel (the second term vanishes but where ρ(p) is the last float
        below ρ_c).  Finite for every real p, 0 for ``p <= h(0+)``, +∞ at p = +∞.

        Parameters
        ----------
        p
            Dual variable (an enthalpy) [J kg⁻¹].
        """
        p = np.asarray(p, dtype=np.float64)
        rho = np.asarray(self.density_from_enthalpy(p))
        out = np.zeros(p.shape)
        pos = rho > 0
        with _quiet():
            r = rho[pos]
            out[pos] = self._gauge_pressure(r) + r * (p[pos] - self._enthalpy(r))
        out[np.isnan(p)] = np.nan
        return out[()]

    def to_config(self) -> dict[str, object]:
        """The pressure table of a config: ``law`` and the parameters that law uses."""
        raise NotImplementedError


def _coordinates(rho: np.ndarray, rc: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``s = ρ/ρ_c``, ``1 − s`` and ``r = ρ/(ρ_c − ρ)``; ρ_c − ρ is exact for ρ >= ρ_c/2, so
    ``1 − s`` and r keep their digits near ρ_c."""
    d = rc - rho
    return rho / rc, d / rc, rho / d


@dataclass(frozen=True)
class PowerLaw(EquationOfState):
    """``P = P₀ (ρ/(ρ_c − ρ))ⁿ`` [Pa], closed forms in the module docstring.

    Parameters
    ----------
    scale
        P₀ > 0 [Pa], the pressure at ρ = ρ_c/2.
    max_density
        ρ_c > 0 [kg m⁻³].
    exponent
        n > 0 [dimensionless]: ``P ∝ ρⁿ`` at low density and ``∝ (ρ_c − ρ)⁻ⁿ`` near ρ_c.
    key
        Config key of the pressure table, for error messages.
    """

    scale: float
    max_density: float
    exponent: float
    key: str = field(default="material.pressure", repr=False, compare=False, kw_only=True)

    law: ClassVar[str] = "power"

    def __post_init__(self) -> None:
        self._check_parameters(scale="P0 [Pa]", max_density="rho_c [kg m-3]",
                               exponent="n, dimensionless")  # fmt: skip
        self._setup_range()
        object.__setattr__(self, "_h0", 0.0 if self.exponent > 1 else -np.inf)

    def _pressure(self, rho):
        _, _, r = _coordinates(rho, self.max_density)
        return self.scale * r**self.exponent

    def _dpressure(self, rho):
        # P' = P0 n r^(n-1) dr/dρ, dr/dρ = (1 + r)²/ρ_c: finite at ρ = 0 only for n >= 1
        n = self.exponent
        _, _, r = _coordinates(rho, self.max_density)
        return self.scale * n / self.max_density * r ** (n - 1) * (1 + r) ** 2

    def _internal_energy(self, rho):
        n, rc = self.exponent, self.max_density
        _, _, r = _coordinates(rho, rc)
        if n == 1:
            return self.scale / rc * np.log(r)
        return self.scale / (rc * (n - 1)) * r ** (n - 1)

    def _energy_density(self, rho):
        n, rc = self.exponent, self.max_density
        s, q, r = _coordinates(rho, rc)
        if n == 1:
            # P0 s ln r -> 0 at s -> 0
            return np.where(s > 0, self.scale * s * np.log(np.where(s > 0, r, 1.0)), 0.0)
        # ρ e = P0 s r^(n-1)/(n-1) = P (1 - s)/(n-1): no 0·∞ at ρ = 0
        return self.scale * r**n * q / (n - 1)

    def _enthalpy(self, rho):
        n, rc = self.exponent, self.max_density
        _, _, r = _coordinates(rho, rc)
        if n == 1:
            return self.scale / rc * (np.log(r) + 1 + r)
        return self.scale / rc * r ** (n - 1) * (n / (n - 1) + r)

    def _enthalpy_t(self, t):
        n, p0 = self.exponent, self.scale / self.max_density
        R = np.exp(t)
        if n == 1:
            return p0 * (t + 1 + R), p0 * (1 + R)
        E = np.exp((n - 1) * t)
        return p0 * E * (n / (n - 1) + R), p0 * n * E * (1 + R)

    def _invert(self, z):
        # u = h ρ_c/P0 = A e^((n-1)t) + e^(nt), A = n/(n-1) (n = 1: t + 1 + e^t); the bounds
        # below bracket the root to within ln 2/|n - 1| or better, so that Newton starts close
        n = self.exponent
        u = z * self.max_density / self.scale
        if n == 1:
            small = u <= 2  # t <= 0 there, and t < u - 1
            upper = np.where(small, u - 1, np.minimum(u - 1, np.log(u)))
            lower = np.where(small, u - 1 - np.exp(u - 1), np.log(np.maximum(u - 1 - upper, 0)))
            lower = np.where(small, lower, np.maximum(lower, 0.0))
        elif n > 1:
            A = n / (n - 1)
            # every term is at most u, the larger at least u/2
            upper = np.minimum(np.log(u) / n, np.log(u / A) / (n - 1))
            lower = np.minimum(np.log(u / 2) / n, np.log(u / (2 * A)) / (n - 1))
        else:
            B = n / (1 - n)  # u = e^((n-1)t) (e^t - B), zero at t = ln B
            pos = u >= 0
            with _quiet():
                up_pos = np.maximum(math.log(2 * B), np.log(2 * u) / n)
                lo_pos = np.maximum(math.log(B), np.log(u) / n)
                up_neg = np.minimum(math.log(B), np.log(-u / B) / (n - 1))
                lo_neg = np.minimum(math.log(B / 2), np.log(-2 * u / B) / (n - 1))
            upper = np.where(pos, up_pos, up_neg)
            lower = np.where(pos, lo_pos, lo_neg)
        upper = self._clip_t(upper)
        lower = np.minimum(self._clip_t(lower), upper)

        def equation(tt, index):
            h, dh = self._enthalpy_t(tt)
            return h - z[index], dh

        return _newton(equation, upper, lower, upper)

    def to_config(self) -> dict[str, object]:
        return {"law": "power", "scale": self.scale, "exponent": self.exponent}


@dataclass(frozen=True)
class LogLaw(EquationOfState):
    """``P = −P₀ ln(1 − ρ/ρ_c)`` [Pa], closed forms in the module docstring.

    Parameters
    ----------
    scale
        P₀ > 0 [Pa]; ``P'(0) = P₀/ρ_c`` is the squared sound speed at low density.
    max_density
        ρ_c > 0 [kg m⁻³].
    key
        Config key of the pressure table, for error messages.
    """

    scale: float
    max_density: float
    key: str = field(default="material.pressure", repr=False, compare=False, kw_only=True)

    law: ClassVar[str] = "log"

    def __post_init__(self) -> None:
        self._check_parameters(scale="P0 [Pa]", max_density="rho_c [kg m-3]")
        self._setup_range()
        object.__setattr__(self, "_h0", -np.inf)

    def _logs(self, rho):
        """ln s and ln(1 − s), each from log1p on the side where it needs it."""
        s, q, _ = _coordinates(rho, self.max_density)
        low = s < 0.5
        log_s = np.where(low, np.log(s), np.log1p(-q))
        log_q = np.where(low, np.log1p(-s), np.log(q))
        return s, q, log_s, log_q

    def _pressure(self, rho):
        return -self.scale * self._logs(rho)[3]

    def _dpressure(self, rho):
        _, q, _ = _coordinates(rho, self.max_density)
        return self.scale / (self.max_density * q)

    def _energy_density(self, rho):
        s, q, log_s, log_q = self._logs(rho)
        # both terms are <= 0: no digits cancel; s ln s -> 0 at s = 0
        return self.scale * (q * log_q + np.where(s > 0, s * log_s, 0.0))

    def _internal_energy(self, rho):
        return np.where(rho > 0, self._energy_density(rho) / rho, -np.inf)

    def _enthalpy(self, rho):
        _, _, log_s, log_q = self._logs(rho)
        return self.scale / self.max_density * (log_s - log_q)

    def _enthalpy_t(self, t):
        p0 = self.scale / self.max_density
        return p0 * t, np.full_like(t, p0)

    def _invert(self, z):
        # h = (P0/ρ_c) t: the logistic inverse s = 1/(1 + exp(-h ρ_c/P0))
        return self._clip_t(z * self.max_density / self.scale)

    def conjugate(self, p: ArrayLike) -> Values:
        """``W*(p) = P₀ ln(1 + exp(p ρ_c/P₀))`` [Pa], the softplus, in a form that neither
        overflows nor loses digits (``max(τ, 0) + log1p(exp(−|τ|))``)."""
        p = np.asarray(p, dtype=np.float64)
        with _quiet():
            tau = p * self.max_density / self.scale
            soft = np.maximum(tau, 0.0) + np.log1p(np.exp(-np.abs(tau)))
            out = self.scale * np.where(np.isneginf(tau), 0.0, soft)
        return out[()]

    def to_config(self) -> dict[str, object]:
        return {"law": "log", "scale": self.scale}


# ---------------------------------------------------------------------------------------------
# The tabulated law.

#: Nodes of the table of an expression law (odd, so that ρ_c/2 is the middle node).
TABLE_NODES = 8193
#: The nodes are equally spaced in t = ln(ρ/(ρ_c − ρ)) on [−T, T], T = ln 1e12: from
#: ρ/ρ_c = 1e-12 to 1 − ρ/ρ_c = 1e-12.
TABLE_REACH = math.log(1e12)
# relative step of the five-point P' (about eps^(1/5): truncation and round-off balance)
_FD_STEP = 2.0**-10
# fitted tail exponents this close to 0 or 1 are taken as 0 or 1 (log-like or borderline
# tails), so that round-off does not decide whether h(0+) or e(ρ_c−) is finite
_EXPONENT_SNAP = 1e-3
# P(0) must vanish to this fraction of P(ρ_c/2)
_ZERO_PRESSURE = 1e-12


def _five_point_derivative(x: list[np.ndarray], f: list[np.ndarray]) -> np.ndarray:
    """f' at x[2] from five points x[0] < … < x[4]: the derivative of the quartic through
    them, with the actual (rounded) positions, whose differences are exact (Sterbenz).  The
    positions are scaled by x[3] − x[2] so that products of differences neither underflow nor
    overflow."""
    unit = x[3] - x[2]
    u = [(xi - x[2]) / unit for xi in x]  # about -2, -1, 0, 1, 2
    out = sum(f[2] / (u[2] - u[m]) for m in (0, 1, 3, 4))
    for j in (0, 1, 3, 4):
        others = [i for i in range(5) if i not in (j, 2)]
        numerator = np.prod([u[2] - u[i] for i in others], axis=0)
        denominator = np.prod([u[j] - u[i] for i in range(5) if i != j], axis=0)
        out = out + f[j] * numerator / denominator
    return out / unit


@dataclass(frozen=True, eq=False)
class _Table:
    """The tabulated e(t), h(t) of an expression law and its two tails.

    Lower tail, in ``y = ln(ρ/ρ₀) <= 0``: ``P̃ = P̃₀ e^(m y)``, m = 1 + c, so
    ``e = e₀ + (P̃₀/ρ₀) φ(c, y)`` and ``h = h₀ + m (P̃₀/ρ₀) φ(c, y)``, ``φ(c, y) =
    (e^(c y) − 1)/c``; for c > 0 the normalisation makes ``e(0+) = h(0+) = 0``, and they are
    written ``e₀ e^(c y)``, ``h₀ e^(c y)``, which keeps their digits as they vanish.  Upper
    tail, in ``τ = t − t_N >= 0``: ``h = h_N + G φ(c, τ)``, ``e = e_N + f_N φ(c − 1, τ)``,
    written ``e(ρ_c−) + (f_N/(c − 1)) e^((c − 1) τ)`` where c < 1.
    """

    t: np.ndarray
    h: np.ndarray
    e_spline: CubicHermiteSpline
    h_spline: CubicHermiteSpline
    rho0: float
    log_s0: float
    e0: float
    h0: float
    slope0: float
    c_low: float
    tN: float
    rhoN: float
    eN: float
    hN: float
    gN: float
    fN: float
    c_high: float
    e_top: float

    def low_tail(self, y: np.ndarray, which: str) -> tuple[np.ndarray, np.ndarray]:
        """e or h below the table, and its derivative in y."""
        c = self.c_low
        m_slope = self.slope0 if which == "e" else (1 + c) * self.slope0
        grow = np.exp(c * y) if c != 0 else np.ones_like(y)  # 1 at y = −∞ too
        if c > 0:
            value = (self.e0 if which == "e" else self.h0) * grow
        else:
            value = (self.e0 if which == "e" else self.h0) + m_slope * _phi(c, y)
        return value, m_slope * grow

    def low_tail_inverse(self, z: np.ndarray) -> np.ndarray:
        """The y of enthalpy z below the table (−∞ where z <= h(0+))."""
        c = self.c_low
        if c > 0:
            return np.log(z / self.h0) / c
        return _log_phi_inverse(c, (z - self.h0) / ((1 + c) * self.slope0))

    def high_tail(self, tau: np.ndarray, which: str) -> tuple[np.ndarray, np.ndarray]:
        """e or h above the table, and its derivative in t."""
        c = self.c_high
        if which == "h":
            return self.hN + self.gN * _phi(c, tau), self.gN * np.exp(c * tau)
        decay = np.exp((c - 1) * tau)
        if c < 1:
            return self.e_top + self.fN / (c - 1) * decay, self.fN * decay
        return self.eN + self.fN * _phi(c - 1, tau), self.fN * decay

    def high_tail_inverse(self, z: np.ndarray) -> np.ndarray:
        """The τ of enthalpy z above the table."""
        return _log_phi_inverse(self.c_high, (z - self.hN) / self.gN)


@dataclass(frozen=True)
class ExpressionLaw(EquationOfState):
    """P(ρ) [Pa] given as a safe text expression in ``rho``; energies from a table.

    The expression, e.g. ``"2e4*(rho/(1600 - rho))**2"``, is checked and evaluated by
    :mod:`davinci_fluids.model.profiles` (no :func:`eval`).  It is evaluated as written, so it
    should be written to keep its digits near both ends: ``log1p(-rho/1600)`` rather than
    ``log(1 - rho/1600)``, ``1600 - rho`` rather than ``1 - rho/1600``.

    Requirements, checked on the table's nodes and midpoints (16 385 densities, clustered
    towards both ends): P finite and strictly increasing on ``(0, ρ_c)``, ``P(0) = 0`` to
    within 1e-12 P(ρ_c/2) (a constant pressure does not act on the flow; leave it out), and P
    growing without bound at ρ_c at least like ``−ln(1 − ρ/ρ_c)``: the slope
    ``P'(ρ)(ρ_c − ρ) = dh/dt`` must not fall towards ρ_c.  A law so flat at 0 that
    ``P(1e-12 ρ_c)`` underflows, or so steep that ``P((1 − 1e-12) ρ_c)`` overflows (steeper
    than about ``(ρ_c − ρ)^−25``), fails the first check.

    Tabulation.  Nodes ``ρ_k`` equally spaced in ``t = ln(ρ/(ρ_c − ρ))`` (:data:`TABLE_NODES`,
    ``Δt ≈ 0.0067``) from ``ρ/ρ_c = 1e-12`` to ``1 − ρ/ρ_c = 1e-12``, in which the power laws
    are exponentials.  With ``P̃ = P − P(0)``:

    - the increments of e by Simpson's rule in t of ``de/dt = P̃ (ρ_c − ρ)/(ρ_c ρ)`` on each
      [node, midpoint, node] (with the actual float spacings), error O(Δt⁴), summed away from
      the point where the normalisation puts e = 0, so that e keeps digits relative to itself;
    - ``h_k = e_k + P̃_k/ρ_k`` (``∫ dP/ρ`` integrated by parts: no derivative of P needed);
    - the slopes ``dh/dt = P'(ρ)(ρ_c − ρ)/ρ_c``, with P' by five-point differences (step 2⁻¹⁰
      of the distance to the nearer end, at least one ulp), error about 1e-12;
    - e(t) and h(t) are cubic Hermite splines through these values and slopes (error O(Δt⁴)),
      the slopes of h limited to ``[0, 3 min(adjacent secants)]`` (Fritsch–Carlson), which
      keeps h monotone as a PCHIP would, at fourth order instead of third; ``W = ρ e``.

    Beyond the table the law is its fitted asymptotics.  Below the first node
    ``P̃ = P̃₀ (ρ/ρ₀)ᵐ``, m fitted over one unit of t, whence e, h and P' in closed form:
    ``h(0+)`` is finite iff m > 1.  Above the last node ``h = h_N + G (e^(c (t − t_N)) − 1)/c``,
    c fitted through three nodes one unit of t apart (c = n for a power law, 0 for the log
    law), ``de/dt ∝ e^((c − 1)(t − t_N))`` and ``P' = (dh/dt)/(1 − s)``: ``e(ρ_c−)`` is
    finite iff c < 1.  Fitted exponents within 1e-3 of 0 (and for c, of 1) are snapped to
    them, so that round-off does not decide which limits are finite.  The normalisation of the
    module docstring then fixes the constant of e and h as for the closed forms: an expression
    equal to a power or the log law reproduces its e, h, W, P', inverse and conjugate
    (measured, relative: 1e-10 for n <= 3 and the log law, 3e-9 at n = 5, 2e-8 at n = 8,
    growing like (n Δt)⁴, in the table and in the tails; the tests require 1e-7).  The inverse of h inverts these splines and tails
    exactly (to a few ulps of t), so ``density_from_enthalpy(enthalpy(ρ)) = ρ`` to about 1e-13.

    ``pressure`` evaluates the expression itself.  The energy belongs to ``P̃``: where P(0) is
    not exactly 0 (at most round-off, as required), ``e' = P̃/ρ²`` and ``W* = P̃(ρ(p))``.

    Parameters
    ----------
    expression
        P(rho) [Pa] as text in the variable ``rho`` [kg m⁻³] (or, from Python, a callable
        taking ``rho`` as a keyword array).
    max_density
        ρ_c > 0 [kg m⁻³].
    key
        Config key of the pressure table: errors in the expression name ``{key}.expression``.

    Raises
    ------
    ConfigError
        If the expression does not parse, cannot be evaluated or fails a requirement.
    """

    expression: ProfileSpec | Profile
    max_density: float
    key: str = field(default="material.pressure", repr=False, compare=False, kw_only=True)

    law: ClassVar[str] = "expression"

    def __post_init__(self) -> None:
        key = f"{self.key}.expression"
        self._check_parameters(max_density="rho_c [kg m-3]")
        profile = as_profile(self.expression, ("rho",), key)
        spec = profile.spec
        if profile.is_constant:
            raise ConfigError(
                key, f"must be an expression in rho, increasing on (0, max_density); got {spec!r}"
            )
        # evaluated without Profile's finiteness check: P may overflow to +inf near ρ_c
        raw = Expression(spec, ("rho",), key) if isinstance(spec, str) else spec
        object.__setattr__(self, "_raw", raw)
        object.__setattr__(self, "_text", spec if isinstance(spec, str) else None)
        self._setup_range()
        self._tabulate(key)

    # ----------------------------------------------------------------------------------------
    # Building the table.

    def _raw_pressure(self, rho: np.ndarray) -> np.ndarray:
        with _quiet():
            values = self._raw(rho=rho)  # type: ignore[attr-defined]
        return np.broadcast_to(np.asarray(values, dtype=np.float64), np.shape(rho)).copy()

    def _fd_points(self, rho: np.ndarray) -> list[np.ndarray]:
        """Five points ``ρ + iδ``, i = −2…2, for :func:`_five_point_derivative`: δ a fraction
        2⁻¹⁰ of the distance to the nearer end, at least one ulp (for ρ up to the last node,
        ``1 − ρ/ρ_c = 1e-12``, that keeps all five inside (0, ρ_c))."""
        step = np.maximum(_FD_STEP * np.minimum(rho, self.max_density - rho), np.spacing(rho))
        return [rho + i * step for i in (-2, -1, 0, 1, 2)]

    def _describe(self) -> str:
        return repr(self._text) if self._text is not None else "the callable"  # type: ignore[attr-defined]

    def _tabulate(self, key: str) -> None:
        rc = self.max_density
        n = TABLE_NODES
        what = f"P(rho) = {self._describe()}"
        # nodes and midpoints, equally spaced in t; densities computed from the nearer end
        t_even = np.linspace(-TABLE_REACH, TABLE_REACH, 2 * n - 1)
        rho_all = np.where(t_even <= 0, rc * expit(t_even), rc - rc * expit(-t_even))
        stencil = self._fd_points(rho_all[::2])
        p_all, *p_stencil, p_zero, p_half = np.split(
            self._raw_pressure(np.concatenate([rho_all, *stencil, [0.0, 0.5 * rc]])),
            np.cumsum([2 * n - 1, n, n, n, n, n, 1]),
        )
        p_zero, p_half = float(p_zero[0]), float(p_half[0])
        finite = np.isfinite(p_all)
        if not finite.all():
            bad = rho_all[~finite][0]
            raise ConfigError(
                key,
                f"{what} must be finite and increasing on (0, max_density) (max_density = "
                f"{rc:.6g}); it is {p_all[~finite][0]} at rho = {bad:.17g}",
            )
        rising = np.diff(p_all) > 0
        if not rising.all():
            i = int(np.flatnonzero(~rising)[0])
            raise ConfigError(
                key,
                f"{what} must be finite and increasing on (0, max_density) (max_density = "
                f"{rc:.6g}); it does not increase from rho = {rho_all[i]:.17g} (P = "
                f"{p_all[i]:.17g}) to rho = {rho_all[i + 1]:.17g} (P = {p_all[i + 1]:.17g})",
            )
        if not (math.isfinite(p_zero) and abs(p_zero) <= _ZERO_PRESSURE * abs(p_half)):
            raise ConfigError(
                key,
                f"{what} must vanish at rho = 0, got P(0) = {p_zero!r}; a constant pressure "
                "does not act on the flow: leave it out",
            )
        if not p_all[0] > p_zero:
            raise ConfigError(
                key,
                f"{what} must increase from P(0) = {p_zero!r}; at rho = {rho_all[0]:.17g} it "
                f"is {p_all[0]!r}",
            )
        stencil_finite = np.isfinite(np.concatenate(p_stencil))
        if not stencil_finite.all():
            bad = np.concatenate(stencil)[~stencil_finite][0]
            raise ConfigError(
                key,
                f"{what} must be finite and increasing on (0, max_density) (max_density = "
                f"{rc:.6g}); it is not finite at rho = {bad:.17g}",
            )
        object.__setattr__(self, "_p_zero", p_zero)

        # the nodes, with their actual positions: ρ_c − ρ is exact for ρ >= ρ_c/2
        rho_all_d = rc - rho_all
        t_all = np.log(rho_all / rho_all_d)
        pg_all = p_all - p_zero
        rho, d, t, pg = rho_all[::2], rho_all_d[::2], t_all[::2], pg_all[::2]
        dedt_all = pg_all * rho_all_d / (rc * rho_all)

        # e by Simpson's rule on each [node, midpoint, node], unequal halves allowed
        ta, tm, tb = t_all[:-2:2], t_all[1::2], t_all[2::2]
        fa, fm, fb = dedt_all[:-2:2], dedt_all[1::2], dedt_all[2::2]
        h0, h1 = tm - ta, tb - tm
        span = h0 + h1
        pieces = span / 6 * ((2 - h1 / h0) * fa + span**2 / (h0 * h1) * fm + (2 - h0 / h1) * fb)
        dedt = dedt_all[::2]
        p_over_rho = pg / rho

        # tails, fitted over about one unit of t (j nodes)
        j = round(1.0 / (t[1] - t[0]))
        # below the first node P̃ = P̃₀ (ρ/ρ₀)^m, m = 1 + c
        c_low = _snap(math.log(pg[j] / pg[0]) / math.log(rho[j] / rho[0]) - 1.0, (0.0,))
        # above the last: h = const + (G/c) e^(c (t - t_N)), fitted through three nodes one
        # unit of t apart (from values of h, not of P', which near ρ_c is the least accurate)
        a, b, c = n - 1 - 2 * j, n - 1 - j, n - 1
        rise_ab = pieces[a:b].sum() + p_over_rho[b] - p_over_rho[a]
        rise_bc = pieces[b:c].sum() + p_over_rho[c] - p_over_rho[b]
        c_high = _snap(_fit_rate(t[b] - t[a], t[c] - t[b], rise_bc / rise_ab), (0.0, 1.0))
        if not (c_high >= 0):
            raise ConfigError(
                key,
                f"{what} must grow without bound towards max_density, at least like "
                "-log(1 - rho/max_density): P'(rho)*(max_density - rho) must not decrease "
                "towards max_density",
            )
        # the slope at the last node: rise_bc = G (1 − e^(−c L))/c
        G = rise_bc / float(_phi(-c_high, np.float64(t[c] - t[b])))
        low_slope = pg[0] / rho[0]  # P̃₀/ρ₀

        # e from the pieces, summed away from the point where the normalisation of the module
        # docstring puts e = 0, so that its digits are relative to e itself
        if c_low > 0:  # e(0+) = e₀ − (P̃₀/ρ₀)/c = 0
            e = low_slope / c_low + np.concatenate([[0.0], np.cumsum(pieces)])
        elif c_high < 1:  # e(ρ_c−) = e_N + f_N/(1 − c) = 0
            top = dedt[-1] / (c_high - 1.0)
            e = top - np.concatenate([np.cumsum(pieces[::-1])[::-1], [0.0]])
        else:  # e(ρ_c/2) = 0
            mid = n // 2
            e = np.concatenate(
                [-np.cumsum(pieces[:mid][::-1])[::-1], [0.0], np.cumsum(pieces[mid:])]
            )
        h = e + p_over_rho
        dp = _five_point_derivative(stencil, p_stencil)
        dhdt = dp * d / rc

        if not np.all(np.diff(h) > 0):  # pragma: no cover - P increasing makes h increase
            raise ConfigError(key, f"{what}: the enthalpy table is not increasing")
        secant = np.diff(h) / np.diff(t)
        cap = 3 * np.minimum(
            np.concatenate([secant[:1], secant]), np.concatenate([secant, secant[-1:]])
        )
        dhdt_limited = np.clip(dhdt, 0.0, cap)

        e_top = (0.0 if c_low <= 0 else e[-1] + dedt[-1] / (1 - c_high)) if c_high < 1 else np.inf
        table = _Table(
            t=t,
            h=h,
            e_spline=CubicHermiteSpline(t, e, dedt),
            h_spline=CubicHermiteSpline(t, h, dhdt_limited),
            rho0=float(rho[0]),
            log_s0=math.log(rho[0] / rc),
            e0=float(e[0]),
            h0=float(h[0]),
            slope0=float(low_slope),
            c_low=c_low,
            tN=float(t[-1]),
            rhoN=float(rho[-1]),
            eN=float(e[-1]),
            hN=float(h[-1]),
            gN=float(G),
            fN=float(dedt[-1]),
            c_high=c_high,
            e_top=float(e_top),
        )
        object.__setattr__(self, "_table", table)
        object.__setattr__(self, "_h0", 0.0 if c_low > 0 else -np.inf)

    # ----------------------------------------------------------------------------------------
    # Evaluation: lower tail (ρ < ρ₀), table, upper tail (ρ > ρ_N).

    def _tabulated(self, rho: np.ndarray, which: str) -> np.ndarray:
        """e or h (``which``) at densities in [0, ρ_c)."""
        tab: _Table = self._table  # type: ignore[attr-defined]
        low, high = rho < tab.rho0, rho > tab.rhoN
        mid = ~(low | high)
        spline = tab.e_spline if which == "e" else tab.h_spline
        out = np.empty(rho.shape)
        out[low] = tab.low_tail(np.log(rho[low] / tab.rho0), which)[0]
        out[mid] = spline(self._t_of_density(rho[mid]))
        out[high] = tab.high_tail(self._t_of_density(rho[high]) - tab.tN, which)[0]
        return out

    def _pressure(self, rho):
        return self._raw_pressure(rho)

    def _gauge_pressure(self, rho):
        return self._raw_pressure(rho) - self._p_zero  # type: ignore[attr-defined]

    def _dpressure(self, rho):
        tab: _Table = self._table  # type: ignore[attr-defined]
        out = np.empty(rho.shape)
        low, high = rho < tab.rho0, rho > tab.rhoN
        # in the tails P' is that of the fitted asymptotics, as are e and h (h' = P'/ρ):
        # below the table P' = m (P̃₀/ρ₀)(ρ/ρ₀)^(m−1), finite where P itself underflows, and
        # P'(0+) = 0, m P̃₀/ρ₀ or +inf for m >, =, < 1
        out[low] = tab.low_tail(np.log(rho[low] / tab.rho0), "h")[1]
        # beyond the last node the five points would not fit below ρ_c: P' = (dh/dt)/(1 − s)
        r = rho[high]
        dhdt = tab.high_tail(self._t_of_density(r) - tab.tN, "h")[1]
        out[high] = dhdt * self.max_density / (self.max_density - r)
        inside = ~(low | high)
        stencil = self._fd_points(rho[inside])
        out[inside] = _five_point_derivative(stencil, [self._raw_pressure(x) for x in stencil])
        return out

    def _internal_energy(self, rho):
        return self._tabulated(rho, "e")

    def _energy_density(self, rho):
        return np.where(rho > 0, rho * self._tabulated(rho, "e"), 0.0)

    def _enthalpy(self, rho):
        return self._tabulated(rho, "h")

    def _enthalpy_t(self, t):
        tab: _Table = self._table  # type: ignore[attr-defined]
        low, high = t < tab.t[0], t > tab.tN
        mid = ~(low | high)
        h, dh = np.empty(t.shape), np.empty(t.shape)
        # below the table in y = ln(ρ/ρ₀) = ln s − ln s₀, dy/dt = 1 − s
        h[low], dh_dy = tab.low_tail(log_expit(t[low]) - tab.log_s0, "h")
        dh[low] = dh_dy * expit(-t[low])
        h[mid], dh[mid] = tab.h_spline(t[mid]), tab.h_spline(t[mid], 1)
        h[high], dh[high] = tab.high_tail(t[high] - tab.tN, "h")
        return h, dh

    def _invert(self, z):
        tab: _Table = self._table  # type: ignore[attr-defined]
        t = np.empty(z.shape)
        low, high = z < tab.h[0], z > tab.hN
        mid = ~(low | high)
        # the tails in closed form: exact inverses of the formulas _tabulated evaluates
        t[low] = self._t_of_density(tab.rho0 * np.exp(tab.low_tail_inverse(z[low])))
        t[high] = tab.tN + tab.high_tail_inverse(z[high])
        # inside the table: Newton on the spline, bracketed by the nodes around z
        zm = z[mid]
        i = np.clip(np.searchsorted(tab.h, zm, side="right") - 1, 0, tab.h.size - 2)
        start = np.interp(zm, tab.h, tab.t)

        def equation(tt, index):
            return tab.h_spline(tt) - zm[index], tab.h_spline(tt, 1)

        t[mid] = _newton(equation, start, tab.t[i], tab.t[i + 1])
        return self._clip_t(t)

    def to_config(self) -> dict[str, object]:
        spec = self.expression.spec if isinstance(self.expression, Profile) else self.expression
        if not isinstance(spec, str):
            spec = f"<python callable {getattr(spec, '__name__', 'pressure')}>"
        return {"law": "expression", "expression": spec}


def _snap(c: float, targets: tuple[float, ...]) -> float:
    """A fitted tail exponent, snapped to the targets within :data:`_EXPONENT_SNAP`."""
    for target in targets:
        if abs(c - target) <= _EXPONENT_SNAP:
            return target
    return c


def _fit_rate(left: float, right: float, ratio: float) -> float:
    """The c with ``(e^(c R) − 1)/(1 − e^(−c L)) = ratio`` (L, R = ``left``, ``right``): the
    rate of ``h = A + B e^(c t)`` through three points L and R apart whose rises are in that
    ratio; the left side increases from 0 to ∞ with c and is R/L at c = 0.  NaN if the ratio
    is not positive."""
    if not (ratio > 0 and math.isfinite(ratio)):
        return math.nan

    def side(c: float) -> float:
        return right / left if c == 0 else math.expm1(c * right) / -math.expm1(-c * left)

    lo, hi = -50.0, 50.0
    for _ in range(200):  # bisection to the last bit: a few hundred µs, once per table
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        try:
            above = side(mid) > ratio
        except OverflowError:
            above = True
        lo, hi = (lo, mid) if above else (mid, hi)
    return 0.5 * (lo + hi)


# ---------------------------------------------------------------------------------------------
# From config values.

_PARAMETERS = {"power": ("scale", "exponent"), "log": ("scale",), "expression": ("expression",)}


def make_equation_of_state(
    law: str,
    *,
    max_density: float,
    scale: float | None = None,
    exponent: float | None = None,
    expression: str | None = None,
    key: str = "material.pressure",
) -> EquationOfState:
    """The equation of state of a config's pressure table.

    Parameters
    ----------
    law
        ``"power"`` (takes ``scale`` and ``exponent``), ``"log"`` (``scale``) or
        ``"expression"`` (``expression``).
    max_density
        ρ_c > 0 [kg m⁻³] (config key: the ``max_density`` beside the table, e.g.
        ``material.max_density``).
    scale
        P₀ > 0 [Pa].
    exponent
        n > 0 of the power law.
    expression
        P(rho) [Pa] as text.
    key
        Config key of the pressure table, for error messages (``{key}.law``,
        ``{key}.scale``, …).

    Returns
    -------
    EquationOfState
        A :class:`PowerLaw`, :class:`LogLaw` or :class:`ExpressionLaw`;
        ``make_equation_of_state(**eos.to_config(), max_density=eos.max_density)`` rebuilds it.

    Raises
    ------
    ConfigError
        For an unknown law, a missing parameter or one the law does not take, or a value that
        is not allowed; the key and what is allowed are named.
    """
    if not isinstance(law, str) or law not in LAWS:
        raise ConfigError(
            f"{key}.law", f"must be one of {', '.join(map(repr, LAWS))}, got {law!r}"
        )
    given = {"scale": scale, "exponent": exponent, "expression": expression}
    takes = _PARAMETERS[law]
    for name, value in given.items():
        if name in takes and value is None:
            raise ConfigError(f"{key}.{name}", f"is required for law = {law!r}")
        if name not in takes and value is not None:
            raise ConfigError(
                f"{key}.{name}",
                f"is not used by law = {law!r}, which takes {' and '.join(takes)}",
            )
    if law == "power":
        return PowerLaw(scale, max_density, exponent, key=key)  # type: ignore[arg-type]
    if law == "log":
        return LogLaw(scale, max_density, key=key)  # type: ignore[arg-type]
    if not isinstance(expression, str):
        raise ConfigError(
            f"{key}.expression", f"must be text, an expression in rho, got {expression!r}"
        )
    return ExpressionLaw(expression, max_density, key=key)
