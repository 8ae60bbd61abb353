"""Exact weighted 1D total-variation proximal operator (weighted fused lasso)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from davinci_fluids.prox._taut_string_kernel import FIXED, RAY, taut_string_kernel

WallTerm = tuple[float, float]
_EMPTY = np.zeros(0)
Chain = Callable[..., None]


def _as_array(name: str, value, n: int, *, positive: bool = False) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(
            f"{name} must be a number or an array of length {n}, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    if positive and np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0")
    if not positive and np.any(arr < 0):
        raise ValueError(f"{name} must be >= 0")
    return np.ascontiguousarray(arr)


def _wall(name: str, wall: WallTerm | None) -> tuple[float, float] | None:
    if wall is None:
        return None
    capacity, velocity = (float(v) for v in wall)
    if not (np.isfinite(capacity) and capacity >= 0 and np.isfinite(velocity)):
        raise ValueError(f"{name} must be (capacity >= 0, finite velocity), got {wall!r}")
    return capacity, velocity


def tv1d(
    w: np.ndarray,
    lam: float | np.ndarray,
    mass: np.ndarray | None = None,
    *,
    left_wall: WallTerm | None = None,
    right_wall: WallTerm | None = None,
    periodic: float | None = None,
    kernel: Chain | None = None,
) -> np.ndarray:
    r"""Exact minimiser of the weighted 1D total-variation problem.

    .. math::

        \hat u = \operatorname*{argmin}_u\; \tfrac12 \sum_i m_i (u_i - w_i)^2
            + \sum_{f} \lambda_f |u_{f+1} - u_f|
            + c_L |u_0 - V_L| + c_R |u_{N-1} - V_R|
            \;[+\; \lambda_p |u_0 - u_{N-1}|]

    This is the weighted fused lasso (a weighted ROF / TV denoising problem).  In this package
    it is one implicit Euler step of the channel flow (THEORY.md §3): ``m`` the cell masses,
    ``w`` the explicit velocity update, ``λ_f = Δt γσ_xx`` on faces and ``c = Δt γ_w σ_xx`` on
    frictional walls.  The solution is piecewise constant and its flat runs (plugs) come out
    exactly uniform: each is one straight piece of a taut string.

    Parameters
    ----------
    w : array_like, shape (N,)
        Data (float64).
    lam : float or array_like, shape (N-1,)
        Non-negative weights of the N−1 differences ``u[f+1] − u[f]``.
    mass : array_like, shape (N,), optional
        Positive weights of the data term (default 1).
    left_wall, right_wall : (capacity, velocity), optional
        Extra terms ``c |u_0 − V|`` / ``c |u_{N−1} − V|`` (frictional walls, or an ℓ¹ pull of
        an end value towards V).  Omitted: free ends.
    periodic : float, optional
        Weight of an extra difference ``|u_0 − u_{N−1}|`` joining the ends (a cycle).  Cannot
        be combined with walls.
    kernel : callable, optional
        Chain solver to use; default the compiled kernel.  Tests pass the readable twin
        :func:`davinci_fluids.prox._taut_string_reference.taut_string_reference` (wrapped).

    Returns
    -------
    numpy.ndarray, shape (N,)
        The exact minimiser (up to floating-point rounding), float64.

    Notes
    -----
    Algorithm: taut string in mass coordinates.  With cumulative mass :math:`X_k` and
    cumulative momentum :math:`R_k = \sum_{j<k} m_j w_j`, the solution is the slope of the
    shortest path through the tube :math:`|y - R_k| \le \lambda_k` (Davies & Kovac; Grasmair).
    The compiled kernel builds the shortest path with a linearised taut-string scan (fast on
    noisy data) that hands over to the classical funnel where the scan would rescan too much,
    with a global cap on rescanned work: worst-case O(N).  The readable twin is the plain funnel;
    tests hold the two equal.  A frictional wall is
    a ghost cell of infinite mass moving at V: the path enters along a ray of slope V, whose
    first bend a min/max scan finds.  A periodic face is handled by its dual value
    :math:`s \in [-\lambda_p, \lambda_p]`: for fixed s the cycle is a chain with both ends of
    the string shifted by s, and :math:`u_0(s) - u_{N-1}(s)` is monotone in s, so s is
    found by Brent's method to round-off; a plug spanning the seam is then made exactly
    uniform from its own momentum balance.

    References
    ----------
    P. L. Davies and A. Kovac, "Local extremes, runs, strings and multiresolution",
    Ann. Statist. 29, 1–65 (2001).
    M. Grasmair, "The equivalence of the taut string algorithm and BV-regularization",
    J. Math. Imaging Vision 27, 59–66 (2007).
    L. Condat, "A direct algorithm for 1-D total variation denoising", IEEE Signal Process.
    Lett. 20, 1054–1057 (2013).
    D. T. Lee and F. P. Preparata, "Euclidean shortest paths in the presence of rectilinear
    barriers", Networks 14, 393–410 (1984) (the funnel).

    Examples
    --------
    >>> import numpy as np
    >>> from davinci_fluids.prox import tv1d
    >>> tv1d(np.array([0.0, 3.0, 1.0]), 0.5)
    array([0.5, 2. , 1.5])
    """
    w = np.ascontiguousarray(np.asarray(w, dtype=np.float64))
    if w.ndim != 1 or w.size == 0:
        raise ValueError(f"w must be a non-empty 1D array, got shape {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError("w must be finite")
    n = w.size
    # Unit masses and a scalar face weight are passed as empty arrays: the kernel then needs
    # no O(N) weight arrays at all (they would cost as much as the solve itself at N = 1e6).
    lam_scalar = 0.0
    if np.ndim(lam) == 0:
        lam_scalar = float(lam)
        if not (np.isfinite(lam_scalar) and lam_scalar >= 0):
            raise ValueError(f"lam must be finite and >= 0, got {lam!r}")
        face = _EMPTY
    else:
        face = _as_array("lam", lam, n - 1)
    m = _EMPTY if mass is None else _as_array("mass", mass, n, positive=True)
    left = _wall("left_wall", left_wall)
    right = _wall("right_wall", right_wall)
    chain = taut_string_kernel if kernel is None else kernel
    h_left = left[0] if left else 0.0
    h_right = right[0] if right else 0.0
    out = np.empty(n)
    if periodic is None:
        chain(
            m, w, face, lam_scalar, h_left, h_right,
            RAY if h_left > 0 else FIXED, left[1] if h_left > 0 else 0.0,
            RAY if h_right > 0 else FIXED, right[1] if h_right > 0 else 0.0,
            out,
        )  # fmt: skip
        return out
    if left or right:
        raise ValueError("periodic cannot be combined with left_wall/right_wall")
    lam_p = float(periodic)
    if not (np.isfinite(lam_p) and lam_p >= 0):
        raise ValueError(f"periodic must be a finite weight >= 0, got {periodic!r}")
    return _periodic(m, w, face, lam_scalar, lam_p, chain)


def _periodic(
    m: np.ndarray, w: np.ndarray, face: np.ndarray, lam: float, lam_p: float, chain: Chain
) -> np.ndarray:
    """Cycle: solve for the dual value s of the seam face (see :func:`tv1d`, Notes)."""
    n = w.size
    out = np.empty(n)

    def solve(s: float) -> np.ndarray:
        chain(m, w, face, lam, 0.0, 0.0, FIXED, s, FIXED, s, out)
        return out

    def seam_jump(s: float) -> float:
        u = solve(s)
        return u[0] - u[-1]  # non-increasing in s

    if n == 1 or lam_p == 0.0:
        return solve(0.0).copy()
    if seam_jump(lam_p) >= 0.0:
        return solve(lam_p).copy()
    if seam_jump(-lam_p) <= 0.0:
        return solve(-lam_p).copy()
    from scipy.optimize import brentq  # periodic channels only: SciPy is not loaded otherwise

    s_star = brentq(
        seam_jump,
        -lam_p,
        lam_p,
        xtol=1e-15 * max(lam_p, 1.0),
        rtol=4 * np.finfo(float).eps,
        maxiter=200,
    )
    u = solve(s_star).copy()
    # A seam in the interior of its dual interval means one plug spans the seam: make it
    # exactly uniform from its momentum balance (its boundary duals do not depend on s).
    full_m = np.ones(n) if m.size == 0 else m
    h = np.empty(n + 1)
    h[1:n] = lam if face.size == 0 else face
    _merge_seam_plug(u, full_m, w, h)
    return u


def _merge_seam_plug(u: np.ndarray, m: np.ndarray, w: np.ndarray, h: np.ndarray) -> None:
    n = u.size
    scale = np.max(np.abs(u)) + 1.0
    tol = 64 * np.finfo(float).eps * scale
    first_end = 1
    while first_end < n and abs(u[first_end] - u[0]) <= tol:
        first_end += 1
    last_start = n - 1
    while last_start > first_end and abs(u[last_start - 1] - u[-1]) <= tol:
        last_start -= 1
    if first_end >= last_start:  # the whole cycle is one plug: its value is the mean
        u[:] = np.sum(m * w) / np.sum(m)
        return
    cells = np.r_[0:first_end, last_start:n]
    # boundary duals: the jump sign at the plug's two inner faces sets s = ±h there
    s_right = h[first_end] * np.sign(u[first_end] - u[first_end - 1])
    s_left = h[last_start] * np.sign(u[last_start] - u[last_start - 1])
    value = (np.sum(m[cells] * w[cells]) + s_right - s_left) / np.sum(m[cells])
    u[cells] = value


def fuse_rounding_plugs(
    u: np.ndarray, mass: np.ndarray, tol: float, *, periodic: bool = False
) -> np.ndarray:
    r"""Make each plug of a computed TV step exactly uniform: runs of cells whose neighbours
    differ by at most ``tol`` take their mass-weighted mean.

    Why: a plug that is at its Coulomb capacity on every face (a plug sliding against a wall
    that drags it, or one about to stop) is a degenerate minimiser: the friction budget is
    used up on every face, so the next step cannot flatten the rounding that the taut string's
    sums left in it (``O(N ε |u|)`` per step).  That rounding is carried into the next step's
    data and adds up, step after step, until it outgrows any fixed rounding bound and one plug
    is read as many (issue 11: a channel of 800 cells left 37 "plugs" in one rigid region).
    In exact arithmetic every face of such a run is a plug face, so replacing the run by its
    mean restores the exact solution to rounding; the mean keeps the run's momentum
    ``Σ m u``, and the change of each value is at most the run's spread, ``≤ tol`` times its
    length.  A run whose total spread exceeds ``tol`` (a profile so flat that it drifts by
    less than ``tol`` per face yet by more than ``tol`` overall) is not a plug and is left
    alone.

    Parameters
    ----------
    u : (N,) velocities of the step [m s⁻¹].
    mass : (N,) cell masses (any consistent unit).
    tol : the rounding bound of the step [m s⁻¹] (the channel step uses
        ``2 N ε max(|u|, |w|, |V_wall|)``).
    periodic : whether the seam (between cells N−1 and 0) is a face.

    Returns
    -------
    (N,) array: ``u`` with each rounding-level run replaced by its mean.
    """
    u = np.asarray(u, dtype=np.float64)
    n = u.size
    out = u.copy()
    if n < 2:
        return out
    fused = np.abs(np.diff(u)) <= tol  # face k+1 between cells k and k+1
    # run labels: a new run starts after every face that is not fused
    labels = np.concatenate(([0], np.cumsum(~fused)))
    if periodic and abs(u[0] - u[-1]) <= tol and labels[-1] > 0:
        labels[labels == labels[-1]] = 0  # the run across the seam is one run
    count = np.bincount(labels)
    momentum = np.bincount(labels, weights=mass * u)
    total = np.bincount(labels, weights=mass)
    lo = np.full(count.size, np.inf)
    hi = np.full(count.size, -np.inf)
    np.minimum.at(lo, labels, u)
    np.maximum.at(hi, labels, u)
    plug = (count >= 2) & (hi - lo <= tol)
    mean = momentum / np.where(total > 0, total, 1.0)
    where = plug[labels]
    out[where] = mean[labels[where]]
    return out
