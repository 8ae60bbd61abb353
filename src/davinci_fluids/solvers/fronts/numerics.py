"""Small numerical tools of front tracking: quadrature, finite-difference stencils, roots.

* a 5-point Gauss–Legendre rule, used on every sampling interval (exact to degree 9);
* the weights of 5-point finite-difference stencils (value, first and second derivative),
  centred or shifted towards one side so that they stay inside a free-ended channel;
* a vectorised first guess for the root of a cubic Hermite interpolant, which the outer-flow
  matching then corrects with the exact profile.
"""

from __future__ import annotations

import math

import numpy as np

_EPS = float(np.finfo(float).eps)
#: Gauss–Legendre rule used on every sampling interval (exact to degree 9).
_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)
_OFFSETS = np.arange(-2.0, 3.0)


def _fd_weights() -> np.ndarray:
    """Weights (shift, order, k) of 5-point stencils at offsets k − 2 + shift."""
    out = np.empty((5, 3, 5))
    for i, shift in enumerate(range(-2, 3)):
        vander = np.vander(_OFFSETS + shift, 5, increasing=True).T
        for order in range(3):
            rhs = np.zeros(5)
            rhs[order] = math.factorial(order)
            out[i, order] = np.linalg.solve(vander, rhs)
    return out


_FD = _fd_weights()


def _hermite_root(x0, x1, y0, y1, d0, d1, target):
    """Root of the cubic Hermite interpolant on [x0, x1] (vectorised Newton in τ ∈ [0, 1]).

    Returns the root and the interpolant's slope there; only a first guess, which the
    caller corrects with the exact profile.
    """
    dx = x1 - x0
    dy = y1 - y0
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(dy != 0, (target - y0) / np.where(dy != 0, dy, 1.0), 0.5)
    tau = np.clip(tau, 0.0, 1.0)
    slope = dy
    for _ in range(6):
        t2 = tau * tau
        t3 = t2 * tau
        h = (
            (2 * t3 - 3 * t2 + 1) * y0
            + (t3 - 2 * t2 + tau) * dx * d0
            + (-2 * t3 + 3 * t2) * y1
            + (t3 - t2) * dx * d1
        )
        slope = (
            (6 * t2 - 6 * tau) * y0
            + (3 * t2 - 4 * tau + 1) * dx * d0
            + (-6 * t2 + 6 * tau) * y1
            + (3 * t2 - 2 * tau) * dx * d1
        )
        ok = slope * dy > 0  # a slope of the wrong sign means bad data: keep the guess
        step = np.where(ok, (h - target) / np.where(ok, slope, 1.0), 0.0)
        tau = np.clip(tau - step, 0.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        deriv = np.where(slope * dy > 0, slope, dy) / np.where(dx > 0, dx, 1.0)
    return x0 + tau * dx, deriv
