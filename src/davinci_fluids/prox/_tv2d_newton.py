"""Local primal–dual Newton refinement of the iso TV prox (the high-accuracy end of ``tv2d``).

Why it exists
-------------
On smooth data the dual FISTA iteration of :func:`davinci_fluids.prox.tv2d.tv2d` gets ``u(q)``
right to round-off level almost everywhere within a few thousand iterations, but its dual stays
misaligned on a few per cent of the cells: the plugs and the cells around their edges, where
the exact solution has tiny but non-zero differences (1e-8 … 1e-4).  There the dual gradient is
as small as those differences, so a first-order method turns ``q`` into alignment only
polynomially (docs/tv2d.md, "Newton refinement", has the measurements).  Those few cells set
the certified gap.

What it does
------------
1. *Block.*  ``W`` is the set of inside cells whose group difference ``|(Ku)_c|`` is below a
   threshold (the plugs and their edges), dilated by a margin.  The values of ``u`` outside
   ``W`` are held at ``u(q)``, and the prox is solved over ``u_W`` alone: its TV terms are those
   of every group that involves a cell of ``W`` (the groups of ``W`` and of its west and
   south neighbours), their differences affine in ``u_W``.
2. *Newton.*  That sub-problem is solved by the primal–dual Newton method of Chan, Golub and
   Mulet (1999) for the TV smoothed by ``|g|_ε = (|g|² + ε²)^{1/2}``: unknowns ``(u, q)``,
   equations ``M(u − w) + Kᵀq = 0`` and ``|Ku|_ε q − λ Ku = 0``, linearised in both; ``u``
   and ``q`` take the full Newton step, and ``q`` is projected back onto its balls.  ε runs
   down by factors of 100 (continuation), a few steps per level; each linear system is one
   sparse LU (SciPy's SuperLU) on the unknowns only.
3. *Certificate.*  Nothing here is trusted: the caller puts the block's dual entries back into
   the global dual and evaluates the gap of the whole problem with the same kernels as for the
   FISTA iterate, with ``u`` outside ``W`` left at the ``u(q)`` the block was solved against
   (so the change of the fluxes across the block's edge enters only through the quadratic
   term ``½‖u − u(q_new)‖²_M``).  The smoothing is only a device to reach a good pair; the
   gap certifies the pair, and the plug polish then makes plugs exactly uniform.

Only the iso scheme is handled (the scheme of the peers' problem in
``benchmarks/bench_prox2d.py``).  Cells with a frictional wall face are never in the block
(the sub-problem has no wall terms); their wall entries stay fixed and enter the certificate as
they are.

References
----------
T. F. Chan, G. H. Golub, P. Mulet, "A nonlinear primal-dual method for total variation-based
image restoration", SIAM J. Sci. Comput. 20, 1964–1977 (1999).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy import ndimage
from scipy.sparse.linalg import spsolve

#: a cell belongs to the block when its group difference is below this fraction of the data
#: range (the plugs and the near-degenerate cells around them; docs/tv2d.md)
BLOCK_THRESHOLD = 1e-3
#: cells added around the thresholded set, so that the block's edge lies in the smooth region
BLOCK_MARGIN = 2
#: refinement is skipped when the block would hold more than this fraction of the inside cells
#: (noisy data: plugs everywhere, and the first-order method with polish is the cheaper one:
#: on the 256² noisy benchmark image the block is the whole grid and one refinement costs
#: 20 s against 2.4 s for the whole first-order solve; a free round wall puts 39 % of a disk in
#: the block, where the refinement pays)
MAX_BLOCK_FRACTION = 0.5
#: the first smoothing level, relative to the data range; later levels divide it by 100
EPS_START = 1e-6
EPS_FACTOR = 100.0
#: Newton steps per smoothing level (the measured solves need 5–7)
STEPS_PER_LEVEL = 8


@dataclass
class Block:
    """The primal block: the unknown cells ``W`` and every TV group that involves them.

    All flat indices are into the ``(n0, n1)`` grid (C order).

    Attributes
    ----------
    cells : numpy.ndarray
        The unknowns ``W``.
    groups : numpy.ndarray
        The groups (anchor cells) whose difference involves a cell of ``W``: those of ``W``
        and of its west/south neighbours.
    east, north : numpy.ndarray
        Per group, the flat index of its east (north) neighbour (wrapping; only meaningful
        where ``has_x`` (``has_y``)).
    has_x, has_y : numpy.ndarray
        Whether the group's x (y) face is interior.
    kx, ky : scipy.sparse.csr_matrix
        ``(len(groups), len(cells))``: the part of each group's x (y) difference that is
        linear in the unknowns; the rest, from cells outside ``W``, is :meth:`offsets`.
    """

    cells: np.ndarray
    groups: np.ndarray
    east: np.ndarray
    north: np.ndarray
    has_x: np.ndarray
    has_y: np.ndarray
    kx: sp.csr_matrix
    ky: sp.csr_matrix
    unknown: np.ndarray

    def offsets(self, u_flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The fixed part of each group's differences, from the values outside ``W``."""
        fixed = np.where(self.unknown, 0.0, u_flat)
        own = fixed[self.groups]
        return (self.has_x * (fixed[self.east] - own), self.has_y * (fixed[self.north] - own))


def select_block(u: np.ndarray, inside: np.ndarray, fx: np.ndarray, fy: np.ndarray,
                 threshold: float, margin: int = BLOCK_MARGIN) -> Block | None:  # fmt: skip
    """The block of the cells with ``|(Ku)_c| < threshold``, dilated by ``margin`` cells.

    ``inside`` is the set of cells the block may use.  ``fx``/``fy`` are the interior-face masks (periodic faces included); neighbour indices wrap
    around, as in the kernels.  Returns ``None`` when no cell qualifies.
    """
    n0, n1 = u.shape
    fxb, fyb = fx.astype(bool), fy.astype(bool)
    gx = np.where(fxb, np.roll(u, -1, axis=0) - u, 0.0)
    gy = np.where(fyb, np.roll(u, -1, axis=1) - u, 0.0)
    block = inside & (np.hypot(gx, gy) < threshold)
    if not block.any():
        return None
    if margin > 0:
        block = ndimage.binary_dilation(block, iterations=margin) & inside
    # the groups that see W: W's own, and those whose east or north neighbour is in W
    from_west = fxb & np.roll(block, -1, axis=0)
    from_south = fyb & np.roll(block, -1, axis=1)
    groups = np.flatnonzero(block | from_west | from_south)
    cells = np.flatnonzero(block)
    unknown = block.ravel()
    compact = np.full(n0 * n1, -1, dtype=np.int64)
    compact[cells] = np.arange(cells.size)
    gi, gj = np.divmod(groups, n1)
    has_x = fxb.ravel()[groups]
    has_y = fyb.ravel()[groups]
    east = ((gi + 1) % n0) * n1 + gj
    north = gi * n1 + (gj + 1) % n1
    rows = np.arange(groups.size)

    def difference(has, other):
        # +1 at the neighbour, −1 at the group's own cell, where that cell is an unknown
        plus = has & unknown[other]
        minus = has & unknown[groups]
        return sp.csr_matrix(
            (np.concatenate([np.ones(plus.sum()), -np.ones(minus.sum())]),
             (np.concatenate([rows[plus], rows[minus]]),
              np.concatenate([compact[other[plus]], compact[groups[minus]]]))),
            shape=(groups.size, cells.size),
        )  # fmt: skip

    return Block(cells, groups, east, north, has_x, has_y, difference(has_x, east),
                 difference(has_y, north), unknown)  # fmt: skip


def newton_solve(block: Block, w: np.ndarray, mass: np.ndarray, lam: np.ndarray,
                 u0: np.ndarray, qx0: np.ndarray, qy0: np.ndarray, cx: np.ndarray,
                 cy: np.ndarray, eps_levels,
                 steps_per_level: int = STEPS_PER_LEVEL):  # fmt: skip
    r"""Chan–Golub–Mulet Newton iterations on the block's sub-problem, with ε continuation.

    Sub-problem over the block's cells (compact numbering; ``K = (block.kx, block.ky)`` and the
    fixed offsets ``c = (cx, cy)`` from the cells outside it):

    .. math::

        \min_u \tfrac12 \sum m (u - w)^2 + \sum_{\text{groups}} \lambda_c
        |(K u + c)_c|_\varepsilon, \qquad |g|_\varepsilon = \sqrt{|g|^2 + \varepsilon^2}.

    Each step solves, for ``g = Ku + c``, ``n = |g|_ε``, ``ĝ = g/n``, per group
    ``A = (λ I − q ĝᵀ)/n`` (the linearisation of ``n q − λ g = 0``),

    .. math::

        (M + K^T A K)\, \delta u = -\big(M(u - w) + K^T(\lambda\, g/n)\big),

    then ``u ← u + δu`` and ``q ← Π(q + δq)`` with ``δq = λ g/n − q + A K δu`` and ``Π`` the
    projection onto the balls ``|q_c| ≤ λ_c``.  A level ends when ``max |δu| ≤ 10⁻³ ε`` or
    after ``steps_per_level`` steps.  Returns ``(u, qx, qy, steps)``.
    """
    kx, ky = block.kx, block.ky
    kxt, kyt = kx.T.tocsr(), ky.T.tocsr()
    u = u0.copy()
    qx, qy = qx0.copy(), qy0.copy()
    m_diag = sp.diags(mass)
    steps = 0
    for eps in eps_levels:
        for _ in range(steps_per_level):
            gx, gy = kx @ u + cx, ky @ u + cy
            norm = np.sqrt(gx * gx + gy * gy + eps * eps)
            hx, hy = gx / norm, gy / norm
            a11 = (lam - qx * hx) / norm
            a22 = (lam - qy * hy) / norm
            a12 = -qx * hy / norm
            a21 = -qy * hx / norm
            hess = (kxt @ sp.diags(a11) @ kx + kyt @ sp.diags(a22) @ ky
                    + kxt @ sp.diags(a12) @ ky + kyt @ sp.diags(a21) @ kx + m_diag)  # fmt: skip
            residual = mass * (u - w) + kxt @ (lam * hx) + kyt @ (lam * hy)
            du = spsolve(hess.tocsc(), -residual)
            steps += 1
            dgx, dgy = kx @ du, ky @ du
            along = hx * dgx + hy * dgy
            dqx = lam * hx - qx + (lam * dgx - qx * along) / norm
            dqy = lam * hy - qy + (lam * dgy - qy * along) / norm
            u = u + du
            # q takes the full step and is projected back onto its balls: saturated groups
            # must turn along their sphere, which an interior (step-shortening) rule cannot
            # do: it stalled with step length 0 on the 256² benchmark image
            qx, qy = _project(qx + dqx, qy + dqy, lam)
            if np.max(np.abs(du)) <= 1e-3 * eps:
                break  # converged at this level: the step is far below the smoothing scale
    return u, qx, qy, steps


def _project(qx: np.ndarray, qy: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Radial projection of each group's ``(qx, qy)`` onto the ball of radius λ."""
    norm = np.hypot(qx, qy)
    scale = np.where(norm > lam, lam / np.maximum(norm, 1e-300), 1.0)
    return qx * scale, qy * scale


def smoothing_levels(data_range: float, tol: float) -> list[float]:
    """ε levels: ``EPS_START·range`` divided by 100 until below ``0.01·tol·range``.

    The smoothing leaves a gap of about ε/range (relative) on the cells where ``|Ku| ≲ ε``
    (measured, docs/tv2d.md), so the last level sits two decades below the tolerance.
    """
    levels = [EPS_START * data_range]
    while levels[-1] > 1e-2 * tol * data_range:
        levels.append(levels[-1] / EPS_FACTOR)
    return levels
