r"""One certified primal–dual driver for ``min_u ½‖u − w‖²_M + g(K u)``.

It works with any :class:`~davinci_fluids.prox.operators.LinearOperator` ``K`` and any
:class:`~davinci_fluids.prox.operators.Functional` ``g`` of that module (group norms of a
tensor field, wall terms, their separable sums), so that the scalar duct step and a
tensor-valued friction step share one solver and one certificate.  It is the readable NumPy
layer: :func:`davinci_fluids.prox.tv2d` remains the fast path for the scalar 2D problem.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from davinci_fluids.prox.operators import (
    Functional,
    LinearOperator,
    SeparableSum,
    Stacked,
    _ldexp,
)

__all__ = ["CertifiedResult", "duality_gap", "solve_certified"]

_TINY = 1e-300
_EPS = float(np.finfo(np.float64).eps)
# stagnation: the best gap not 10 % lower than at half the iterations, from this many on when
# the gap is near the round-off estimate, and from _STALL_SLOW on otherwise
_STALL_ROUNDOFF = 2000
_STALL_SLOW = 50_000
# the tolerance is declared out of reach (round-off) only after this many iterations
_MIN_ITER_FLOOR = 100
# polish candidates are tried once the gap is within this factor of tol
_POLISH_REACH = 1e3
# after a candidate that was not better, the next is tried only once the gap has fallen by
# this factor: on the plane's benchmark bump no candidate was ever taken, and trying one at
# every check (13–15 per solve) cost a sixth of a step at 256² (benchmarks/RESULTS.md, stop 22)
_POLISH_RETRY = 10.0
# the averaged primal candidate (``average_checks``) is tried once the gap is within this
# factor of its target: near the end of a solve, where the check's primal sets the gap.  Set
# by measurement on the plane's jamming steps at 128² (benchmarks/RESULTS.md, stop 26): with
# 10³ (the polish's reach) the iterations were the same within 1.3 %, the candidate
# evaluations up to 1.5× as many
_AVERAGE_REACH = 10.0


@dataclass
class CertifiedResult:
    """What :func:`solve_certified` certifies about its answer (all in the input units).

    Attributes
    ----------
    u : numpy.ndarray
        The primal iterate (``K.domain_shape``).
    dual : numpy.ndarray
        The feasible dual ``q`` (``K.range_shape``); pass it as ``dual0`` to warm-start.
    gap : float
        Relative duality gap ``(P(u) − D(q)) / max(|P(u)|, |D(q)|)`` of the returned pair.
    gap_abs : float
        ``P(u) − D(q)`` (≥ 0), or 0 when ``P(u) = 0`` exactly (then ``0 ≤ min P ≤ P(u)``
        certifies ``u`` directly).  It bounds ``P(u) − min P`` and, ``P`` being 1-strongly
        convex in the ``M`` norm, ``½‖u − u*‖²_M``.  Units of ``P`` (mass × velocity²).
    rounding : float
        Estimated round-off of the gap evaluation, relative like ``gap``; the certified claim
        is ``true relative gap ≤ gap + rounding``.
    primal, dual_value : float
        ``P(u)`` and ``D(q)``.
    iterations : int
        Dual iterations run.
    converged : bool
        ``gap + rounding ≤ tol`` (or the absolute version within ``atol``, or the exact case
        ``P(u) = 0``).  False: ``message`` says why (the caller should raise).
    message : str
        Human-readable outcome.
    restarts : int
        Momentum restarts (O'Donoghue–Candès gradient test).
    polished : bool
        Whether the returned ``u`` is a candidate of the ``polish`` hook.
    velocity_scale, mass_scale, operator_scale : float
        Powers of two ``s``, ``μ``, ``κ`` of the internal normalisation
        ``u = s ũ, M = μ M̃, K = κ K̃`` (1 with ``rescale=False``).  ``gap``, ``rounding`` and
        all decisions are computed in the normalised problem, exactly equivalent to the input
        one; ``primal``, ``dual_value`` and ``gap_abs`` are ``μ s²`` times their normalised
        values and may over- or underflow float64 (``message`` says so) while ``gap`` stays
        meaningful.
    """

    u: np.ndarray = field(repr=False)
    dual: np.ndarray = field(repr=False)
    gap: float
    gap_abs: float
    rounding: float
    primal: float
    dual_value: float
    iterations: int
    converged: bool
    message: str
    restarts: int = 0
    polished: bool = False
    velocity_scale: float = 1.0
    mass_scale: float = 1.0
    operator_scale: float = 1.0


class _Scaled(LinearOperator):
    """``K / 2^exp`` (exact power-of-two rescaling of an operator)."""

    def __init__(self, op: LinearOperator, exp: int):
        self.op = op
        self.exp = int(exp)
        self.domain_shape = tuple(op.domain_shape)
        self.range_shape = tuple(op.range_shape)

    def apply(self, u):
        return _ldexp(self.op.apply(u), -self.exp)

    def apply_abs(self, u):
        return _ldexp(self.op.apply_abs(u), -self.exp)

    def adjoint(self, q):
        return _ldexp(self.op.adjoint(q), -self.exp)

    def norm_bound(self):
        return float(_ldexp(self.op.norm_bound(), -self.exp))

    @property
    def support(self):
        return self.op.support


@dataclass
class _Eval:
    gap: float  # absolute gap of the pair (u, q)
    primal: float
    dual: float
    rounding: float  # absolute round-off estimate of `gap`

    @property
    def scale(self) -> float:
        return max(abs(self.primal), abs(self.dual))

    @property
    def finite(self) -> bool:
        return all(math.isfinite(x) for x in (self.gap, self.primal, self.dual, self.rounding))

    def rel(self, x: float) -> float:
        return x / max(self.scale, _TINY)


def _gram_bound(K: LinearOperator, mass: np.ndarray) -> float | None:
    """A tighter Lipschitz bound of the dual gradient where ``K`` is made of CSR blocks
    (``csr_matrix``; the plane's operators): Gershgorin's bound of the Gram matrix
    ``G = M^{-1/2} KᵀK M^{-1/2}``, ``λ_max(G) = ‖K M^{-1/2}‖² ≤ max_j Σ_i |G_ij|``.

    It is never above ``‖K‖₁‖K‖_∞ / min m`` (the squared Schur bound that ``norm_bound``
    gives) and is often well below it: on the plane's node groups the Schur bound is twice the
    true norm, and on the stacked operator of a 32² bump 1.31 × the Gram bound, which there
    equals the largest eigenvalue.  A larger safe step takes fewer iterations.  The sums are
    rounded up by a relative 1e-12.  None where a block has no matrix.
    """
    from davinci_fluids.prox.operators import Stacked

    operators = K.operators if isinstance(K, Stacked) else [K]
    blocks = [getattr(op, "csr_matrix", None) for op in operators]
    if any(b is None for b in blocks):
        return None
    import scipy.sparse as sp

    A = sp.vstack(blocks, format="csr")
    m = np.broadcast_to(mass, K.domain_shape).ravel()
    if A.shape[1] != m.size or not np.all(m > 0):
        return None
    A = A @ sp.diags(1.0 / np.sqrt(m))
    gram = abs((A.T @ A).tocsr())
    rows = np.asarray(gram.sum(axis=1)).ravel()
    return float(rows.max(initial=0.0)) * (1.0 + 1e-12)


class _Problem:
    """``½‖u − w‖²_M + g(K u)`` with its dual, in whatever units it is given."""

    def __init__(self, mass: np.ndarray, data: np.ndarray, K: LinearOperator, g: Functional):
        self.m = mass
        self.w = data
        self.K = K
        self.g = g
        support = K.support
        self.m_min = float(mass[support].min()) if support.any() else float(mass.min())
        nb = K.norm_bound()
        self.knorm = nb
        self.lipschitz = nb * nb / self.m_min
        gram = _gram_bound(K, mass)
        if gram is not None:
            self.lipschitz = min(self.lipschitz, gram)

    def primal_of(self, z: np.ndarray) -> np.ndarray:
        """``u(q) = w − M⁻¹ Kᵀq`` from ``z = Kᵀq``."""
        return self.w - z / self.m

    def dual_value(self, q: np.ndarray, z: np.ndarray, conjugate: float | None = None) -> float:
        """``D(q) = <w, z> − ½‖z‖²_{M⁻¹} − g*(q)`` with ``z = Kᵀq``, ``q`` feasible
        (``conjugate``: ``g*(q)`` when it is already known)."""
        g_conj = self.g.conjugate(q) if conjugate is None else conjugate
        return float(np.sum(self.w * z) - 0.5 * np.sum(z * z / self.m)) - g_conj

    def evaluate(self, u: np.ndarray, q: np.ndarray, z: np.ndarray) -> _Eval:
        r"""Gap of the pair ``(u, q)`` (``q`` feasible, ``z = Kᵀq``):
        ``½‖u − u(q)‖²_M + [g(Ku) + g*(q) − <Ku, q>]``, both parts ≥ 0."""
        m, w = self.m, self.w
        y = self.K.apply(u)
        du = u - self.primal_of(z)
        dist = 0.5 * float(np.sum(m * du * du))
        g_y, g_conj, fy, sens_y = self.g.gap_terms(y, q)
        d = u - w
        fid = 0.5 * float(np.sum(m * d * d))
        primal = fid + g_y
        dual = self.dual_value(q, z, g_conj)
        # round-off: y = fl(Ku) is off by ≲ n·eps·|K||u| (the Fenchel–Young terms move by the
        # sensitivity of g to that), their own evaluation rounds at the scale of g(|y|), and
        # u(q) is off by eps(|w| + |δz|/m) with ‖δz‖ ≲ eps‖K‖‖q‖
        sens = self.g.sensitivity(self.K.apply_abs(u)) + sens_y
        qn2 = float(np.sum(q * q))
        rounding = (
            8.0 * _EPS * sens
            + 4.0 * _EPS * (fid + dist)
            + 2.0 * _EPS**2 * (float(np.sum(m * w * w)) + 4.0 * self.knorm**2 * qn2 / self.m_min)
        )
        return _Eval(dist + fy, primal, dual, rounding)


def _validate(mass, data, K, g):
    if isinstance(K, Sequence) and not isinstance(K, LinearOperator):
        if not isinstance(g, Sequence) or len(g) != len(K):
            raise ValueError("with a list of operators, g must be a list of as many functionals")
        K = Stacked(K)
        g = SeparableSum(g, K.shapes)
    if not isinstance(K, LinearOperator):
        raise TypeError(f"K must be a LinearOperator (or a list of them), got {type(K).__name__}")
    if not isinstance(g, Functional):
        raise TypeError(f"g must be a Functional (or a list of them), got {type(g).__name__}")
    shape = tuple(K.domain_shape)
    w = np.asarray(data, dtype=np.float64)
    if w.shape != shape:
        raise ValueError(f"data must have the operator's domain shape {shape}, got {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError("data must be finite")
    try:
        m = np.array(np.broadcast_to(np.asarray(mass, dtype=np.float64), shape))
    except ValueError:
        raise ValueError(f"mass of shape {np.shape(mass)} does not broadcast to {shape}") from None
    if not (np.all(np.isfinite(m)) and np.all(m > 0)):
        raise ValueError("mass must be finite and > 0")
    try:
        g.project(np.zeros(K.range_shape))
    except ValueError as exc:
        raise ValueError(f"g does not fit the operator's range {K.range_shape}: {exc}") from None
    return m, w, K, g


def _exponent(x: float) -> int:
    """``e`` with ``x ≤ 2^e < 2x`` (0 for x = 0)."""
    return int(np.frexp(x)[1]) if x > 0 else 0


def duality_gap(
    mass: float | np.ndarray,
    data: np.ndarray,
    K: LinearOperator | Sequence[LinearOperator],
    g: Functional | Sequence[Functional],
    u: np.ndarray,
    q: np.ndarray,
) -> tuple[float, float, float]:
    r"""``(P(u) − D(q), P(u), D(q))`` for any primal ``u`` and dual ``q`` (no rescaling).

    ``P(u) = ½‖u − w‖²_M + g(Ku)``; ``D(q) = <w, Kᵀq> − ½‖Kᵀq‖²_{M⁻¹} − g*(q)``.  The gap is
    evaluated as ``½‖u − u(q)‖²_M + Σ_groups [g(Ku) + g*(q) − <Ku, q>]_group`` (a sum of
    non-negative terms); it is ``inf`` when ``q`` is infeasible.  See :func:`solve_certified`.
    """
    m, w, K, g = _validate(mass, data, K, g)
    q = np.asarray(q, dtype=np.float64)
    prob = _Problem(m, w, K, g)
    ev = prob.evaluate(np.asarray(u, dtype=np.float64), q, K.adjoint(q))
    return ev.gap, ev.primal, ev.dual


def solve_certified(
    mass: float | np.ndarray,
    data: np.ndarray,
    K: LinearOperator | Sequence[LinearOperator],
    g: Functional | Sequence[Functional],
    *,
    tol: float = 1e-8,
    max_iter: int = 100_000,
    dual0: np.ndarray | None = None,
    check_every: int = 10,
    rescale: bool = True,
    polish: Callable[[np.ndarray], np.ndarray] | None = None,
    atol: float = 0.0,
    inner_loop: Callable | None = None,
    adaptive_checks: bool = False,
    dual0_alternatives: Sequence[np.ndarray] = (),
    atol_limit: float = 0.0,
    average_checks: int = 0,
) -> CertifiedResult:
    r"""Solve ``min_u ½‖u − w‖²_M + g(K u)`` by accelerated projected gradient on its dual,
    stopped on a certified relative duality gap.

    .. math::

        P(u) = \tfrac12 \sum m\,(u - w)^2 + g(K u), \qquad
        D(q) = \langle w, K^{\mathsf T} q\rangle - \tfrac12 \|K^{\mathsf T} q\|^2_{M^{-1}}
               - g^*(q), \qquad D(q) \le \min P \le P(u).

    For the friction steps of this package ``M`` is the cell mass (``ρ |cell|``), ``w`` the
    explicit velocity update, ``K`` a difference operator (:class:`ForwardDifference`, or
    :class:`SymmetricGradient` for the plane's strain-rate closure, THEORY.md §6), stacked with
    a :class:`WallTrace` for frictional walls, and ``g`` a :class:`GroupNorm` with weights
    ``Δt × friction capacity`` (plus a :class:`WallTerm`).  Units: ``m`` mass, ``w``/``u``
    velocity, ``P``/``D`` mass × velocity².

    Parameters
    ----------
    mass : float or array_like
        Positive masses, broadcast to ``K.domain_shape`` (a cell field broadcasts over the
        leading component axis of a vector field).
    data : array_like, shape ``K.domain_shape``
        ``w`` (finite).
    K : LinearOperator or list of LinearOperator
        The linear map; a list is stacked (:class:`Stacked`) and then ``g`` must be a list of
        as many functionals (combined by :class:`SeparableSum`).
    g : Functional or list of Functional
        Convex, with a cheap ``proxdual`` (group norms, wall terms).
    tol : float
        Relative duality gap to certify (see Notes); > 0.
    atol : float
        Optional absolute gap (units of ``P``) that also counts as converged:
        ``gap_abs + rounding ≤ max(tol·max(|P|, |D|), atol)``.  Default 0 (relative only).
        A time stepper may pass ``tol · ½‖w‖²_M`` so that steps whose minimum is (nearly) 0,
        such as exactly rigid data, are certified against the data's energy instead.
    atol_limit : float
        Optional, ≥ ``atol``: where the gap's round-off estimate keeps ``atol`` out of reach,
        a gap below its own round-off (``gap_abs + rounding ≤ 2·rounding``) also counts as
        converged, provided that bound is at most ``atol_limit``.  So the absolute target is
        ``max(atol, min(2·rounding, atol_limit))``: float64's resolution of the gap, never
        looser than ``atol_limit``.  Default 0 (off).  The plane passes its target in the
        frame of the mean flow as ``atol`` and the lab frame's as ``atol_limit``
        (:func:`~davinci_fluids.solvers.plane.implicit.implicit_step`).
    max_iter : int
        Iteration cap; reaching it returns ``converged=False``.  It never declares
        convergence.
    dual0 : array_like, optional
        Warm start ``q`` (a previous ``result.dual``), projected onto the feasible set first.
    dual0_alternatives : sequence of array_like
        Further warm starts (for example an extrapolation of the previous duals): each is
        projected onto the feasible set, and the solve starts from the one with the largest
        dual objective ``D(q)``, ``dual0`` included (ties keep the earlier one).  One
        dual evaluation each (about one iteration's cost).  Ignored without ``dual0``.
    check_every : int
        Iterations between gap evaluations (each costs about one iteration).
    rescale : bool
        Solve the exactly equivalent normalised problem (see Notes).  ``False`` only for
        studies: then magnitudes near the float64 limits end in ``converged=False``.
    polish : callable, optional
        ``u ↦ candidate``: a primal candidate built from the iterate (for example the
        projection onto rigid motions of a region believed to be a plug).  Tried once the gap
        is within 10³ times its target (10³·tol relative, or 10³·atol); the candidate's gap is evaluated with the same dual and it is
        kept only if that certified gap is lower.  A wrong candidate cannot pass.
    inner_loop : callable, optional
        ``(M, w, K, g) ↦`` a compiled twin of the iterations between two gap checks, or None
        where it cannot compile that problem (then, and by default, the Python loop
        :func:`_fista_iterations` runs).  The plane passes
        :func:`davinci_fluids.solvers.plane._dual_kernel.compile_inner_loop`, which repeats
        the Python loop's operations in order: the same iterates, answer and certificate, bit
        for bit.  The gap checks and the polish stay in Python either way.
    adaptive_checks : bool
        Space the gap checks by the observed convergence rate (:func:`_next_check`): between
        ``check_every`` and ``_CHECK_SPREAD × check_every`` iterations, half the iterations
        the rate of the best gap over the last ``_RATE_WINDOW`` iterations predicts to the
        target.  The certificate is the same test at the checks that happen; the solve may run
        past its first certifiable iterate by at most the last spacing.  The plane uses it:
        there a check (with its polish attempt) costs about as much as ten iterations.
    average_checks : int
        ``k > 0``: a second primal candidate at the checks, the mean of the primal iterates
        ``u(q)`` of the last ``k`` checks, evaluated with the current dual once the gap is
        within ``_AVERAGE_REACH`` times its target (after ``k`` checks) and kept, like a
        polish candidate (which is then built from it), only if its certified gap is lower.
        Default 0 (off).  Where the dual has nearly converged but ``u(q)`` still carries the
        iteration's oscillation in a slowly yielding region, the mean is the better primal
        (see Notes, *Averaged primal*).  The plane uses ``k = 8``.

    Returns
    -------
    CertifiedResult
        ``u``, ``dual``, ``gap`` (relative), ``gap_abs``, ``rounding``, ``iterations``,
        ``converged``, ``message``.

    Notes
    -----
    *Dual.*  Writing ``g(Ku) = max_q <Ku, q> − g*(q)``, the inner minimisation over ``u`` is
    attained at ``u(q) = w − M⁻¹Kᵀq``, which gives ``D``.  ``−D`` is smooth plus ``g*``, with
    gradient ``−K u(q)`` of Lipschitz constant ``L = ‖K M^{-1/2}‖² ≤ ‖K‖²/min m`` (``‖K‖``
    from ``K.norm_bound()``; where ``K`` is made of CSR blocks, the smaller Gershgorin bound
    of ``M^{-1/2}KᵀK M^{-1/2}``, :func:`_gram_bound`).  FISTA (Beck & Teboulle 2009) with step ``1/L`` iterates
    ``q⁺ = prox_{g*/L}(y + K u(y)/L)`` from the extrapolated ``y = q + β(q − q_prev)``; the
    momentum is reset when ``<y − q⁺, q⁺ − q> > 0`` (gradient restart of O'Donoghue &
    Candès 2015).  One ``K`` and one ``Kᵀ`` per iteration.

    *Gap.*  Every ``check_every`` iterations the pair ``(u(q), q)`` (or a polish candidate
    ``u``) is certified by

    .. math::

        P(u) - D(q) = \tfrac12 \|u - u(q)\|_M^2
            + \big[g(Ku) + g^*(q) - \langle K u, q\rangle\big],

    the primal–dual gap of the saddle-point form (Chambolle & Pock 2011), evaluated as a sum
    of non-negative per-group terms (no cancellation).  Since ``P`` is 1-strongly convex in
    the ``M`` norm, ``½‖u − u*‖²_M ≤ P(u) − P* ≤ gap_abs``.  The relative gap is
    ``gap_abs / max(|P(u)|, |D(q)|)``; ``converged`` requires ``gap + rounding ≤ tol``, where
    ``rounding`` estimates the round-off of the evaluation (``8 eps`` times the sensitivity of
    ``g`` to ``|K||u|`` and ``|Ku|``, plus smaller terms).

    *Averaged primal.*  The gap of ``(u(q), q)`` is ``g(Ku) + g*(q) − <Ku, q>``, first order
    in the error of ``Ku`` wherever the minimiser is rigid (``Ku* = 0`` with ``q`` strictly
    inside its ball): there the oscillation that the momentum puts into successive iterates
    ``u(q_k)`` costs a gap proportional to its amplitude, while the dual value has converged
    (measured on the plane's jamming steps: ``D`` within 4e-12 of its best value while
    ``P(u(q))`` stays 1e-9 above it, benchmarks/RESULTS.md, "The jamming phase", stop 26).
    The gap is convex in ``u`` for a fixed ``q``, so the mean of recent iterates is certified
    at most at the mean of their gaps against that ``q``, and it cancels part of the
    oscillation (ergodic averaging of the primal sequence of a dual method; Nesterov 2005).

    *Scale-free.*  With ``rescale`` the solver works on ``ũ = u/s``, ``M̃ = M/μ``,
    ``K̃ = K/κ``, ``g̃(z) = g(κ s z)/(μ s²)``, with ``s``, ``μ``, ``κ`` powers of two near
    ``max |w|``, ``max m``, ``‖K‖``: an exact change of units, so a problem multiplied by
    ``10^±160`` gives the same iterates and the same relative gap.  Zero data (and zero wall
    values) is solved exactly by ``u = 0``, and a computed ``P(u) = 0`` of the normalised
    problem (for example uniform data, ``K w = 0`` exactly) certifies ``u`` exactly, since
    ``0 ≤ min P ≤ P(u)`` for the non-negative functionals of this package.  A minimum that is
    merely tiny (exactly rigid data that ``K`` maps to round-off) has a relative gap dominated
    by round-off: that ends in ``converged=False`` unless ``atol`` is given.
    Everything else that makes the relative gap
    meaningless ends in ``converged=False`` with a message, never in a fake 0: a non-finite
    evaluation (overflow), all of ``|P|``, ``|D|`` below 1e-300 (underflow), a tolerance
    below the round-off estimate, a stagnating gap (no 10 % decrease of the best gap between
    iterations k/2 and k, from k = 2000 near round-off and k = 50 000 otherwise), or
    ``max_iter``.

    References
    ----------
    A. Chambolle and T. Pock, "A first-order primal-dual algorithm for convex problems with
    applications to imaging", J. Math. Imaging Vision 40, 120–145 (2011).
    A. Beck and M. Teboulle, "A fast iterative shrinkage-thresholding algorithm for linear
    inverse problems", SIAM J. Imaging Sci. 2, 183–202 (2009); and "Fast gradient-based
    algorithms for constrained total variation image denoising and deblurring problems",
    IEEE Trans. Image Process. 18, 2419–2434 (2009).
    B. O'Donoghue and E. Candès, "Adaptive restart for accelerated gradient schemes",
    Found. Comput. Math. 15, 715–732 (2015).
    Yu. Nesterov, "Smooth minimization of non-smooth functions", Math. Program. 103,
    127–152 (2005) (the primal recovered as an average of the dual method's primal iterates).
    A. Chambolle, "An algorithm for total variation minimization and applications",
    J. Math. Imaging Vision 20, 89–97 (2004) (the dual of the TV prox).

    Examples
    --------
    >>> import numpy as np
    >>> from davinci_fluids.prox.operators import GroupNorm, SymmetricGradient
    >>> from davinci_fluids.prox.primal_dual import solve_certified
    >>> rng = np.random.default_rng(0)
    >>> K = SymmetricGradient(np.ones((6, 5), dtype=bool))
    >>> w = rng.normal(size=K.domain_shape)
    >>> res = solve_certified(1.0, w, K, GroupNorm(0.3, group_axes=(0, 1)), tol=1e-8)
    >>> bool(res.converged), bool(res.gap + res.rounding <= 1e-8)
    (True, True)
    """
    if not (math.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be finite and > 0, got {tol!r}")
    if not (math.isfinite(atol) and atol >= 0):
        raise ValueError(f"atol must be finite and >= 0, got {atol!r}")
    if not (math.isfinite(atol_limit) and atol_limit >= 0):
        raise ValueError(f"atol_limit must be finite and >= 0, got {atol_limit!r}")
    if int(max_iter) < 1 or int(check_every) < 1:
        raise ValueError("max_iter and check_every must be >= 1")
    if int(average_checks) < 0:
        raise ValueError(f"average_checks must be >= 0, got {average_checks!r}")
    max_iter, check_every = int(max_iter), int(check_every)
    m, w, K, g = _validate(mass, data, K, g)

    nb = K.norm_bound()
    if not (math.isfinite(nb) and nb >= 0):
        raise ValueError(f"K.norm_bound() must be finite and >= 0, got {nb!r}")
    data_scale = max(float(np.max(np.abs(w), initial=0.0)),
                     g.offset_magnitude() / nb if nb > 0 else 0.0)  # fmt: skip
    shape_q = tuple(K.range_shape)
    if data_scale == 0.0 and g.nonnegative:
        # w = 0 and no wall offsets: P ≥ 0 = P(0) for the (non-negative, positively
        # homogeneous) functionals of this module, so u = 0, q = 0 is an exact pair
        return CertifiedResult(
            u=np.zeros_like(w), dual=np.zeros(shape_q), gap=0.0, gap_abs=0.0, rounding=0.0,
            primal=0.0, dual_value=0.0, iterations=0, converged=True,
            message="converged: zero data and zero wall values, u = 0 is the exact minimiser",
        )  # fmt: skip
    ks = _exponent(data_scale) if rescale else 0
    km = _exponent(float(m.max())) if rescale else 0
    kk = _exponent(nb) if rescale else 0
    e_energy = km + 2 * ks  # P = 2^e_energy P̃
    e_dual = km + ks - kk  # q = 2^e_dual q̃
    with np.errstate(over="ignore", under="ignore", invalid="ignore", divide="ignore"):
        prob = _Problem(_ldexp(m, -km), _ldexp(w, -ks), _Scaled(K, kk) if kk else K,
                        g.rescaled(kk + ks, e_energy) if rescale else g)  # fmt: skip
        q0 = None if dual0 is None else np.asarray(dual0, dtype=np.float64)
        if q0 is not None and q0.shape != shape_q:
            raise ValueError(f"dual0 must have shape {shape_q}, got {q0.shape}")
        if q0 is not None and not np.all(np.isfinite(q0)):
            raise ValueError("dual0 must be finite")
        alternatives = []
        for alt in dual0_alternatives if q0 is not None else ():
            alt = np.asarray(alt, dtype=np.float64)
            if alt.shape != shape_q or not np.all(np.isfinite(alt)):
                raise ValueError(f"dual0_alternatives must be finite arrays of shape {shape_q}")
            alternatives.append(_ldexp(alt, -e_dual))
        atol_n = float(_ldexp(atol, -e_energy))
        limit_n = float(_ldexp(atol_limit, -e_energy))
        inner = None if inner_loop is None else inner_loop(prob.m, prob.w, prob.K, prob.g)
        run = _iterate(prob, q0 if q0 is None else _ldexp(q0, -e_dual), tol, atol_n, max_iter,
                       check_every, polish, ks, exact_zero=rescale and g.nonnegative,
                       inner=inner, adaptive_checks=adaptive_checks,
                       alternatives=alternatives, atol_limit=limit_n,
                       average_checks=int(average_checks))  # fmt: skip
        primal, dual_value, gap_abs = (float(_ldexp(x, e_energy)) for x in
                                       (run.ev.primal, run.ev.dual, run.ev.gap))  # fmt: skip
        u = _ldexp(run.u, ks)
        q = _ldexp(run.q, e_dual)
    message = run.message
    if rescale and run.ev.finite:
        lost = [name for name, x, xn in (("P", primal, run.ev.primal),
                                          ("gap_abs", gap_abs, run.ev.gap))
                if (not math.isfinite(x)) or (x == 0.0 and xn != 0.0)
                or (0.0 < abs(x) < np.finfo(np.float64).tiny)]  # fmt: skip
        if lost:
            message += (f"; {', '.join(lost)} over/underflow float64 in the input units (the "
                        f"relative gap was computed in exactly normalised units)")  # fmt: skip
    return CertifiedResult(
        u=u, dual=q, gap=run.ev.rel(run.ev.gap), gap_abs=gap_abs,
        rounding=run.ev.rel(run.ev.rounding), primal=primal, dual_value=dual_value,
        iterations=run.it, converged=run.converged, message=message, restarts=run.restarts,
        polished=run.polished, velocity_scale=float(_ldexp(1.0, ks)),
        mass_scale=float(_ldexp(1.0, km)), operator_scale=float(_ldexp(1.0, kk)),
    )  # fmt: skip


@dataclass
class _Run:
    u: np.ndarray
    q: np.ndarray
    ev: _Eval
    it: int
    converged: bool
    message: str
    restarts: int
    polished: bool


def _fista_iterations(prob: _Problem, count: int, t: float, tau: float, q: np.ndarray,
                      q_old: np.ndarray, z: np.ndarray, z_old: np.ndarray) -> tuple:  # fmt: skip
    """``count`` FISTA iterations with gradient restart on the dual of ``prob`` from the state
    ``(q, q_old, z = Kᵀq, z_old, t)``; returns the new state and the number of restarts.

    One iteration: ``y = q + β(q − q_old)`` (``Kᵀy`` by linearity from z), the projected
    gradient step ``q⁺ = prox_{τg*}(y + τ K u(y))``, ``z⁺ = Kᵀq⁺``, and the momentum reset when
    ``<y − q⁺, q⁺ − q> > 0``.  The readable twin of
    :func:`davinci_fluids.solvers.plane._dual_kernel.fista_iterations`.
    """
    g, K = prob.g, prob.K
    restarts = 0
    for _ in range(count):
        t_new = 0.5 * (1.0 + math.sqrt(1.0 + 4.0 * t * t))
        beta = (t - 1.0) / t_new
        zy = z + beta * (z - z_old)  # = Kᵀy, by linearity
        y = q + beta * (q - q_old)
        q_new = g.proxdual(y + tau * K.apply(prob.primal_of(zy)), tau)
        z_new = K.adjoint(q_new)
        restart = float(np.sum((y - q_new) * (q_new - q))) > 0.0
        q_old, z_old, q, z = q, z, q_new, z_new
        if restart:
            t = 1.0
            restarts += 1
        else:
            t = t_new
    return q, q_old, z, z_old, t, restarts


#: adaptive checks: the largest spacing, in units of ``check_every``
_CHECK_SPREAD = 8
#: adaptive checks: the iterations over which the convergence rate is measured
_RATE_WINDOW = 50


def _next_check(hist_it: list[int], hist_best: list[float], target: float, base: int) -> int:
    """Iterations to the next gap check: half of what the convergence rate of the best relative
    gap over the last ``_RATE_WINDOW`` iterations predicts to reach ``target``, within
    ``[base, _CHECK_SPREAD × base]``; ``base`` when there is no such history yet or no
    progress over it (the checks then watch for stagnation as before).

    With a steady rate the spacing halves as the target nears, so the overshoot past the first
    certifiable iterate stays below about half the last spacing; a sudden speed-up (a polish
    accepted, a restart) is caught at the next check at the latest.
    """
    now, best = hist_it[-1], hist_best[-1]
    earlier = int(np.searchsorted(hist_it, now - _RATE_WINDOW, side="right")) - 1
    if earlier < 0 or not (0.0 < target < best):
        return base
    drop = math.log(hist_best[earlier] / best)
    if drop <= 0.0:
        return base
    remaining = math.log(best / target) * (now - hist_it[earlier]) / drop
    return int(min(max(0.5 * remaining, base), _CHECK_SPREAD * base))


def _target(tol: float, ev: _Eval, atol: float, atol_limit: float) -> float:
    """The absolute gap target of an evaluation: ``max(tol·scale, atol)``, raised to twice the
    evaluation's round-off estimate, up to ``atol_limit``, where that estimate keeps it out of
    reach (:func:`solve_certified`'s ``atol_limit``)."""
    return max(tol * ev.scale, atol, min(2.0 * ev.rounding, atol_limit))


def _iterate(prob: _Problem, q0: np.ndarray | None, tol: float, atol: float, max_iter: int,
             check_every: int, polish, ks: int, exact_zero: bool = False,
             inner=None, adaptive_checks: bool = False,
             alternatives: Sequence[np.ndarray] = (), atol_limit: float = 0.0,
             average_checks: int = 0) -> _Run:  # fmt: skip
    """FISTA with gradient restart on the dual of ``prob``, stopped on the certified gap.

    ``exact_zero``: ``g ≥ 0`` and the problem is normalised (data of order 1), so a computed
    ``P(u) = 0`` certifies ``u`` exactly (``0 ≤ min P ≤ P(u)``) rather than an underflow.
    ``inner``: the compiled twin of the iterations between two checks
    (:class:`~davinci_fluids.solvers.plane._dual_kernel.CompiledInnerLoop`), or None for the
    Python loop.  ``adaptive_checks``: the spacing of :func:`_next_check` instead of a fixed
    ``check_every``.  ``alternatives``: further warm starts; the one (``q0`` included) of the
    largest finite dual objective, once projected, is the start.  ``average_checks``: the
    averaged primal candidate (:func:`solve_certified`).
    """
    g, K = prob.g, prob.K
    q = np.zeros(K.range_shape) if q0 is None else g.project(q0)
    z = K.adjoint(q)
    if alternatives:
        # the start is the candidate of the largest dual objective: FISTA's error bound on the
        # dual grows with D(q*) − D(q₀).  (The gap of the pair (u(q₀), q₀) was tried first: it
        # kept the plain warm start on flows where the extrapolated one takes 1.4× fewer
        # iterations, because P(u(q₀)) is dominated by the friction of a primal that is not
        # rigid yet.)
        def start_value(q_c, z_c):  # D(q), −inf where it is not finite
            value = prob.dual_value(q_c, z_c)
            return value if math.isfinite(value) else -math.inf

        best = start_value(q, z)
        for alt in alternatives:
            q_alt = g.project(alt)
            z_alt = K.adjoint(q_alt)
            value = start_value(q_alt, z_alt)
            if value > best:
                q, z, best = q_alt, z_alt, value
    q_old, z_old = q, z
    tau = 1.0 / prob.lipschitz if prob.lipschitz > 0 else 1.0
    t = 1.0
    it = restarts = 0
    best = math.inf
    polish_failed_at = math.inf  # the gap at the last candidate that was not better
    hist_it: list[int] = []
    hist_best: list[float] = []
    recent: list[np.ndarray] = []  # the primal iterates of the last average_checks checks
    spacing = check_every
    while True:
        u = prob.primal_of(z)
        ev = prob.evaluate(u, q, z)
        polished = averaged = False
        outside = g.barrier and math.isinf(ev.primal) and math.isfinite(ev.dual)
        if outside and it < max_iter:
            # the primal iterate is outside the barrier's domain (+inf): not yet a candidate
            ev = None
        elif not ev.finite:
            return _Run(u, q, ev, it, False, (
                f"not converged: the gap evaluation is not finite after {it} iterations "
                "(magnitudes outside the float64 range; with rescale=False, rescale the "
                "problem)"), restarts, False)  # fmt: skip
        if ev is not None:
            if exact_zero and ev.primal == 0.0:
                ev = _Eval(0.0, 0.0, ev.dual, 0.0)
                return _Run(u, q, ev, it, True, (
                    f"converged: P(u) = 0 after {it} iterations and P >= 0, so u is an exact "
                    "minimiser (u = w, K u = 0)"), restarts, False)  # fmt: skip
            # with an absolute target, that target decides
            if ev.scale < _TINY and max(atol, atol_limit) <= 0.0:
                return _Run(u, q, ev, it, False, (
                    f"not converged: |P| and |D| are below {_TINY:.0e} (P = {ev.primal:.3e}), so "
                    "the relative gap is meaningless (underflow); rescale the problem"), restarts,
                    False)  # fmt: skip
            rel, rnd = ev.rel(ev.gap), ev.rel(ev.rounding)
            target = _target(tol, ev, atol, atol_limit)
            reach = _POLISH_REACH * target  # the same as rel <= 1e3 tol without atol
            if average_checks:
                recent.append(u)
                del recent[:-average_checks]
                if (len(recent) == average_checks and ev.gap + ev.rounding > target
                        and ev.gap <= _AVERAGE_REACH * target):  # fmt: skip
                    mean = np.mean(recent, axis=0)
                    ev_m = prob.evaluate(mean, q, z)
                    if ev_m.finite and ev_m.gap < ev.gap:
                        u, ev = mean, ev_m
                        rel, rnd = ev.rel(ev.gap), ev.rel(ev.rounding)
                        target = _target(tol, ev, atol, atol_limit)
                        averaged = True
            if (polish is not None and ev.gap + ev.rounding > target and ev.gap <= reach
                    and ev.gap * _POLISH_RETRY <= polish_failed_at):  # fmt: skip
                cand = _ldexp(np.asarray(polish(_ldexp(u, ks)), dtype=np.float64), -ks)
                if cand.shape != u.shape:
                    raise ValueError(f"polish returned shape {cand.shape}, expected {u.shape}")
                ev_c = prob.evaluate(cand, q, z)
                if ev_c.finite and ev_c.rel(ev_c.gap) < rel:
                    u, ev, polished = cand, ev_c, True
                    rel, rnd = ev.rel(ev.gap), ev.rel(ev.rounding)
                    target = _target(tol, ev, atol, atol_limit)
                else:
                    polish_failed_at = ev.gap
            best = min(best, rel)
            hist_it.append(it)
            hist_best.append(best)
            if ev.gap + ev.rounding <= target:
                which = " (polished primal)" if polished else (
                    " (averaged primal)" if averaged else "")  # fmt: skip
                how = f" after {it} iterations{which}"
                relative = f"converged: relative gap {rel:.3e} (+ round-off estimate {rnd:.1e})"
                if rel + rnd <= tol:
                    message = f"{relative} <= tol {tol:.1e}{how}"
                elif ev.gap + ev.rounding <= max(tol * ev.scale, atol):
                    message = (f"{relative} within atol (absolute gap "
                               f"{ev.gap + ev.rounding:.3e}, normalised){how}")  # fmt: skip
                else:
                    # the relative numbers mean little here (|P| and |D| may vanish): the
                    # absolute ones say it
                    message = (f"converged at the round-off floor: absolute gap {ev.gap:.3e} at "
                               f"most its round-off estimate {ev.rounding:.3e} and within "
                               f"atol_limit (normalised units){how}")  # fmt: skip
                return _Run(u, q, ev, it, True, message, restarts, polished)
            if ev.rounding > target and it >= _MIN_ITER_FLOOR:
                return _Run(u, q, ev, it, False, (
                    f"not converged: tol {tol:.1e} is below the round-off estimate {rnd:.1e} of the "
                    f"gap evaluation (relative gap {rel:.3e} after {it} iterations); float64 cannot "
                    "certify this tolerance for this problem"), restarts, polished)  # fmt: skip
            if it >= max_iter:
                return _Run(u, q, ev, it, False, (
                    f"not converged: max_iter={max_iter} reached with relative gap {rel:.3e} > tol "
                    f"{tol:.1e}"), restarts, polished)  # fmt: skip
            if it >= _STALL_ROUNDOFF:
                half = hist_best[int(np.searchsorted(hist_it, it // 2))]
                near_floor = best <= 100.0 * rnd
                if best > 0.9 * half and (near_floor or it >= _STALL_SLOW):
                    why = ("it is at the round-off floor of this problem" if near_floor
                           else "raise max_iter or tol")  # fmt: skip
                    return _Run(u, q, ev, it, False, (
                        f"not converged: the relative gap stagnates at {best:.3e} (no 10% decrease "
                        f"between iterations {it // 2} and {it}) above tol {tol:.1e}; {why}"),
                        restarts, polished)  # fmt: skip
            if adaptive_checks:
                spacing = _next_check(hist_it, hist_best, target / max(ev.scale, _TINY),
                                      check_every)  # fmt: skip
        count = min(spacing, max_iter - it)
        if inner is None:
            q, q_old, z, z_old, t, new_restarts = _fista_iterations(prob, count, t, tau, q,
                                                                    q_old, z, z_old)  # fmt: skip
        else:
            q, q_old, z, z_old, t, new_restarts = inner(count, t, tau, q, q_old, z, z_old)
        restarts += new_restarts
        it += count
