"""Plug detection, tracking and forces on a 1D grid; ψ and the (PsiNormal) boundary speed.

A plug (plug region, PR) is a region where ∇v = 0 (paper, "Plug regions").  On the grid it is
a maximal run of at least two cells with equal velocity.  "Equal" means equal within the
rounding of the exact solver: the taut-string kernel writes one value per straight piece of the
string, computed from local sums, so values that should be equal agree to
``2 N ε max(|u|, |w|)`` (the worst-case error of a length-N summation), while genuinely
distinct neighbours near a plug edge differ by O(|∂²ₓv| Δx²), many orders of magnitude more.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def plug_tolerance(velocity: np.ndarray, scale: float | None = None) -> float:
    """Velocity difference below which two cells count as one plug [m s⁻¹].

    ``2 N ε max|u|`` — the rounding bound of the kernel's local sums (see module docstring).
    ``scale`` may raise the magnitude used (e.g. max |w| of the step).
    """
    n = velocity.size
    magnitude = max(float(np.max(np.abs(velocity))), scale or 0.0, np.finfo(float).tiny)
    return 2.0 * n * np.finfo(float).eps * magnitude


@dataclass(frozen=True)
class PlugRun:
    """Cells [start, stop) form one plug (stop may wrap past N for a periodic channel)."""

    start: int
    stop: int


def find_plugs(
    velocity: np.ndarray, *, periodic: bool = False, tol: float | None = None
) -> list[PlugRun]:
    """Maximal runs of ≥ 2 cells whose neighbouring velocities differ by at most ``tol``.

    For a periodic channel a run may cross the seam; it is then reported with ``stop > N``
    (cells ``start..N-1`` and ``0..stop-N-1``).  A channel that is entirely one plug gives one
    run ``[0, N)``.
    """
    n = velocity.size
    tol = plug_tolerance(velocity) if tol is None else tol
    same = np.abs(np.diff(velocity)) <= tol  # face k+1 between cells k and k+1 is "fused"
    if periodic:
        seam_fused = abs(velocity[0] - velocity[-1]) <= tol
        if np.all(same) and seam_fused:
            return [PlugRun(0, n)]
    runs = []
    k = 0
    while k < n - 1:
        if same[k]:
            j = k
            while j < n - 1 and same[j]:
                j += 1
            runs.append(PlugRun(k, j + 1))
            k = j + 1
        else:
            k += 1
    if periodic and n > 1 and abs(velocity[0] - velocity[-1]) <= tol:
        first = runs[0] if runs and runs[0].start == 0 else PlugRun(0, 1)
        last = runs[-1] if runs and runs[-1].stop == n else PlugRun(n - 1, n)
        if first is not last:
            runs = [r for r in runs if r is not first and r is not last]
            runs.append(PlugRun(last.start, n + first.stop))
        runs = [r for r in runs if r.stop - r.start >= 2]
    return runs


def cells_of(run: PlugRun, n: int) -> np.ndarray:
    """Indices of the cells of a run (wrapping for periodic runs)."""
    return np.arange(run.start, run.stop) % n


@dataclass
class PlugTracker:
    """Keeps plug ids over time: a plug keeps its id while it overlaps its predecessor.

    When plugs merge, the merged plug keeps the oldest (smallest) id of those it contains;
    a plug that overlaps no earlier plug gets a new id.  If a plug splits, the part with the
    largest overlap keeps the id.
    """

    n: int
    next_id: int = 0
    previous: dict[int, np.ndarray] = field(default_factory=dict)
    #: merge and birth events as (time, kind, ids)
    events: list[tuple[float, str, tuple[int, ...]]] = field(default_factory=list)

    def assign(self, runs: list[PlugRun], time: float) -> list[int]:
        """Ids for this snapshot's runs, in order."""
        ids: list[int] = []
        claimed: dict[int, int] = {}
        cell_sets = [cells_of(r, self.n) for r in runs]
        for cells in cell_sets:
            overlaps = {
                pid: np.intersect1d(cells, prev, assume_unique=True).size
                for pid, prev in self.previous.items()
            }
            overlaps = {pid: o for pid, o in overlaps.items() if o > 0}
            if not overlaps:
                pid = self.next_id
                self.next_id += 1
                self.events.append((time, "nucleation", (pid,)))
            else:
                pid = min(overlaps)
                if len(overlaps) > 1:
                    self.events.append((time, "merge", tuple(sorted(overlaps))))
                if pid in claimed:  # a split: the bigger overlap keeps the id
                    pid = self.next_id
                    self.next_id += 1
                    self.events.append((time, "split", (min(overlaps), pid)))
            claimed[pid] = 1
            ids.append(pid)
        self.previous = dict(zip(ids, cell_sets, strict=True))
        return ids


def psi_faces(velocity: np.ndarray, dx: float, *, periodic: bool = False) -> np.ndarray:
    """ψ = ½ (∂ₓv)² on the interior faces (THEORY.md §2.3: ψ = ½ T̃:T̃) [s⁻²]."""
    grad = np.diff(velocity) / dx
    if periodic:
        grad = np.append(grad, (velocity[0] - velocity[-1]) / dx)
    return 0.5 * grad**2


def psi_cells(velocity: np.ndarray, dx: float, *, periodic: bool = False) -> np.ndarray:
    """ψ at cell centres: the mean of its two face values (exactly 0 inside plugs) [s⁻²].

    (Psi) in the paper reads ½Tr(T̃²), which vanishes for every unidirectional shear; the
    project reads it as ½ T̃:T̃ (THEORY.md §2.3), finite only outside plugs as the paper says.
    A free or frictional wall face carries no gradient in this average.
    """
    faces = psi_faces(velocity, dx, periodic=periodic)
    n = velocity.size
    left = np.empty(n)
    right = np.empty(n)
    right[: n - 1] = faces[: n - 1]
    left[1:] = faces[: n - 1]
    if periodic:
        left[0] = right[n - 1] = faces[n - 1]
    else:
        left[0] = right[0]
        right[n - 1] = left[n - 1]
    return 0.5 * (left + right)


def psi_front_speed(
    psi_before: np.ndarray,
    psi_after: np.ndarray,
    dt: float,
    dx: float,
    lo: int,
    hi: int,
    jump: float,
) -> float:
    """Speed of a ψ = 0 front inside the window of faces lo..hi−1, (PsiNormal) in weak form [m s⁻¹].

    (PsiNormal), V = −∂ₜψ ∂ₓψ/|∂ₓψ|² in 1D, is a ratio of two distributions that both carry a
    δ at the plug edge, where ψ jumps from 0 to its outer value ("the δ-functions cancel").
    Integrating the numerator over a window that contains the edge at both times, and taking
    the δ weight of the denominator, gives the well-behaved ratio

        V ≈ −(d/dt ∫_window ψ dx) / [ψ]

    where [ψ] = ψ(outside) − ψ(inside) is the jump across the edge in the +x direction
    (``jump``: +ψ_out at a right edge, −ψ_out at a left edge).  A positive value moves the
    edge to +x.
    """
    if jump == 0.0 or not np.isfinite(jump):
        return float("nan")
    rate = (np.sum(psi_after[lo:hi]) - np.sum(psi_before[lo:hi])) * dx / dt
    return float(-rate / jump)


def edge_position(
    velocity: np.ndarray, x: np.ndarray, dx: float, inner: int, outer: int, n: int, periodic: bool
) -> float:
    """Sub-cell position of a plug edge between plug cell ``inner`` and outer cell ``outer``.

    The cells outside a plug are untouched samples of the outer profile (THEORY.md §3: a
    monotone region keeps its shape), and the true edge is where that profile meets the plug
    velocity.  Extrapolating the outer profile linearly from its first two cells to the plug
    velocity locates the edge to O(Δx²) instead of the O(Δx) of the cell face.  Falls back to
    the face between the two cells where the extrapolation is not monotone.
    """
    step = 1 if outer > inner else -1
    x_inner = x[0] + inner * dx  # unwrapped: indices may leave [0, N) on a periodic channel
    face = x_inner + 0.5 * dx * step
    beyond = outer + step
    if not periodic and not (0 <= beyond < n):
        return float(face)
    outer_i, beyond_i = outer % n, beyond % n
    v_plug = velocity[inner % n]
    slope = velocity[beyond_i] - velocity[outer_i]  # per cell, moving away from the plug
    gap = v_plug - velocity[outer_i]
    if slope == 0.0 or np.sign(gap) != np.sign(-slope) and gap != 0.0:
        return float(face)
    # outer profile: u(outer + s*step) = u_outer + s*slope; solve u = v_plug for s in [-1, 0]
    s = gap / slope
    s = min(max(s, -1.0), 0.0)
    x_outer = x_inner + step * dx  # centre of the outer cell
    return float(x_outer + s * step * dx)
