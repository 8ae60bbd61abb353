"""Exact 2D TV-flow cases shared by the prox tests: cell averages of indicators on a square
grid over [−1, 1]², and the disc in a disc (an exact two-plug solution)."""

import numpy as np

from davinci_fluids.prox.tv2d import tv2d


def cell_average(indicator, n, half_width=1.0, sub=6):
    """Cell averages of an indicator on the square [-L, L]² cut into n×n cells."""
    h = 2.0 * half_width / n
    off = (np.arange(sub) + 0.5) / sub * h
    x = (-half_width + np.arange(n) * h)[:, None] + off[None, :]
    x = x.ravel()
    vals = indicator(x[:, None], x[None, :]).astype(float)
    return vals.reshape(n, sub, n, sub).mean(axis=(1, 3))


def centres(n, half_width=1.0):
    h = 2.0 * half_width / n
    x = -half_width + (np.arange(n) + 0.5) * h
    return np.meshgrid(x, x, indexing="ij")


def disc_in_disc(n, t=0.05, r_in=0.4, r_out=0.9, **kw):
    """Indicator of a disc inside a circular duct with free walls: an exact two-plug solution.

    Both the disc (Per/|C| = 2/R) and the annulus around it (flux 2πR t spread over its area,
    radially calibrable) stay flat: heights 1 − 2t/R and 2Rt/(R_out² − R²).
    """
    h = 2.0 / n
    chi = cell_average(lambda x, y: x * x + y * y <= r_in**2, n)
    X, Y = centres(n)
    mask = X**2 + Y**2 <= r_out**2
    w = np.where(mask, chi, 0.0)
    u, info = tv2d(w, t / h, mask=mask, **kw)
    a = 1.0 - 2.0 * t / r_in
    b = 2.0 * r_in * t / (r_out**2 - r_in**2)
    exact = np.where(mask, a * chi + b * (1 - chi), 0.0)
    l1 = np.sum(np.abs(u - exact)[mask]) * h * h / (np.pi * r_in**2)
    return u, info, l1, abs(u[n // 2, n // 2] - a)
