r"""Momentum transport on the MAC grid, consistent with the implicit step's mass fluxes.

The implicit step moves mass with the face fluxes ``F = ρ̂ v ℓ`` [kg s⁻¹ per unit depth]
(:mod:`davinci_fluids.solvers.plane.implicit`).  The momentum of a face lives on its *dual
cell* (half of each of the two cells it joins), of mass ``A·½(ρ_L + ρ_R)``.  Averaging the
primal fluxes onto the dual faces (Herbin, Kheriji & Latché, ESAIM:M2AN 48, 2014; the MAC
form of Harlow & Welch 1965) gives dual fluxes that satisfy the dual cells' mass balance
*exactly*:

    M_f^{n+1} − M_f^n + Δt Σ_{dual faces} Φ = 0.

Momentum is advected on those dual fluxes in conservative form,

    M_f^{n+1} ũ_f = M_f^n u_f − Δt Σ_{dual faces σ} Φ_σ u_σ,

every dual face moving ``Δt Φ_σ u_σ`` from one face to its neighbour, so interior momentum is
conserved exactly whatever the face velocity ``u_σ``.  Faces next to a wall exchange momentum
with the wall's half cell, where the normal velocity is 0: that exchange is reported as an
impulse of the walls.

``order = 1``: ``u_σ`` is the upwind velocity.  The update is then a convex combination of
neighbouring velocities when ``Δt Σ outflow ≤ M_f^n`` (the advective CFL): a maximum principle
for each component and a kinetic energy that never increases (the loss is the transport's
numerical dissipation, reported in the budgets).  It is first order.

``order = 2`` (the default): ``u_σ`` is the piecewise-linear reconstruction on the upwind
side with Fromm's central slope (Fromm 1968; van Leer 1977), advanced by Heun's method
(SSP-RK2, Shu & Osher 1988).  With the dual fluxes fixed over the substep, Heun's two forward
Euler stages collapse into one conservative update with ``u_σ = ½(u_σ(uⁿ) + u_σ(u⁽¹⁾))``,
``u⁽¹⁾`` the first stage: second order in space and time for the transport.  That transfer
can break both properties of the upwind one, so it enters as the upwind transfer plus a
correction, limited twice:

1. *flux-corrected transport* (Boris & Book 1973; Zalesak, J. Comput. Phys. 31, 1979): each
   dual face's correction is scaled by a factor in [0, 1] so that every new velocity stays
   between the least and the largest of the old and the upwind velocities of its
   neighbourhood (a local maximum principle).  This is the only limiter of the
   reconstruction: with a slope limiter as well (minmod, van Leer, MC) the L1 order on a
   smooth translation measured 1.72–1.96 instead of 2.0, with 2.0–6.6× the error at 128²;
2. an *energy guard*: the kinetic energy after transport is a quadratic in a common factor
   θ ∈ [0, 1] of the limited corrections; θ is the largest value at which it does not exceed
   the kinetic energy before transport (θ = 0 is the upwind scheme).  So the transport's
   numerical dissipation is never negative, as with upwinding; the smallest θ of a step is
   logged (``step_transport_order_factor``) since θ < 1 lowers the order of that substep.

Both keep momentum exactly conservative (every correction is a transfer between two
neighbours).  Where the flow is smooth neither limiter acts and the transport is second
order (``tests/solvers/test_plane_transport.py`` measures the orders on an exact
translation).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from davinci_fluids.solvers.plane.mac import MacLayout, face_neighbours


def _node_cells_along(cells: int, periodic: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each face line along an axis: its two neighbouring cells (clipped into the box) and
    whether both exist (False on the walls of a walled axis)."""
    lo, hi = face_neighbours(cells, periodic)
    ok = (lo >= 0) & (hi < cells)
    return np.clip(lo, 0, cells - 1), np.clip(hi, 0, cells - 1), ok


@dataclass(frozen=True)
class _DualFaces:
    """One family of dual faces of a velocity component's control volumes, as flat indices
    into the component's array (shape ``(nfa, nb)``, faces normal to axis a).

    Each dual face joins ``source`` to ``target`` (a positive dual flux goes from source to
    target); ``before`` is the node beyond ``source`` and ``after`` the node beyond ``target``
    on the same grid line, −1 where that line ends at a wall: the far upwind node of the
    reconstruction's slope.  The dual flux of a face is the mean of the primal fluxes in the
    two rows ``rows`` of the family's primal flux array, and ``keep`` selects the dual faces
    among those means (``None``: all of them).
    """

    source: np.ndarray
    target: np.ndarray
    before: np.ndarray
    after: np.ndarray
    rows: tuple[np.ndarray, np.ndarray]
    keep: np.ndarray | None

    def fluxes(self, primal: np.ndarray) -> np.ndarray:
        """The dual fluxes [kg s⁻¹ per unit depth] from the primal fluxes of this family (the
        faces normal to a for the dual faces across cells, those normal to b across nodes)."""
        mean = (0.5 * (primal[self.rows[0]] + primal[self.rows[1]])).ravel()
        return mean if self.keep is None else mean[self.keep]


def _beyond(index: np.ndarray, step: int, size: int, periodic: bool) -> np.ndarray:
    """The neighbour ``index + step`` on a line of ``size`` nodes (wrapped when periodic, −1
    past the ends)."""
    nxt = index + step
    if periodic:
        return nxt % size
    return np.where((nxt >= 0) & (nxt < size), nxt, -1)


@lru_cache(maxsize=32)
def _dual_faces(
    nfa: int, nb: int, periodic_a: bool, periodic_b: bool
) -> tuple[_DualFaces, _DualFaces]:
    """The two families of dual faces of a component on ``(nfa, nb)`` faces: across the cells
    along a (between faces i and i + 1), and across the nodes along b (between the faces of
    the two cells on either side of a node)."""
    na = nfa if periodic_a else nfa - 1
    i = np.arange(na)
    hi = (i + 1) % nfa if periodic_a else i + 1
    j = np.arange(nb)

    def flat(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        out = a[:, None] * nb + b[None, :]
        return np.where((a[:, None] >= 0) & (b[None, :] >= 0), out, -1).ravel()

    # across cells: the two faces of cell i; across nodes: the two cells of face line k
    across_cells = _DualFaces(
        source=flat(i, j), target=flat(hi, j), before=flat(_beyond(i, -1, nfa, periodic_a), j),
        after=flat(_beyond(hi, 1, nfa, periodic_a), j), rows=(i, hi), keep=None,
    )  # fmt: skip
    k = np.arange(nfa)
    cl, ch, ok_k = _node_cells_along(na, periodic_a)
    lo, lh, ok_l = _node_cells_along(nb, periodic_b)
    keep = (ok_k[:, None] & ok_l[None, :]).ravel()
    across_nodes = _DualFaces(
        source=flat(k, lo)[keep], target=flat(k, lh)[keep],
        before=flat(k, _beyond(lo, -1, nb, periodic_b))[keep],
        after=flat(k, _beyond(lh, 1, nb, periodic_b))[keep], rows=(cl, ch), keep=keep,
    )  # fmt: skip
    return across_cells, across_nodes


def _upwind_values(vel: np.ndarray, faces: _DualFaces, phi: np.ndarray) -> np.ndarray:
    """The upwind velocity of each dual face (the target's where the flux is 0)."""
    return np.where(phi > 0, vel[faces.source], vel[faces.target])


def _reconstructed_values(vel: np.ndarray, faces: _DualFaces, phi: np.ndarray) -> np.ndarray:
    """The second-order velocity of each dual face: the upwind node's value plus half its
    central (Fromm) slope ½(u_down − u_far), unlimited (the flux correction limits the
    result); a zero slope where the far upwind node is beyond a wall."""
    forward = phi > 0
    up = np.where(forward, faces.source, faces.target)
    down = np.where(forward, faces.target, faces.source)
    far = np.where(forward, faces.before, faces.after)
    has_far = far >= 0
    slope = np.where(has_far, 0.5 * (vel[down] - vel[np.where(has_far, far, up)]), 0.0)
    return vel[up] + 0.5 * slope


def _spread(
    size: int, families: tuple[_DualFaces, ...], transfers: list[np.ndarray]
) -> np.ndarray:
    """The change of momentum of every node when each dual face moves ``transfer`` from its
    source to its target (source then target, family by family: a fixed order of sums)."""
    change = np.zeros(size)
    for faces, transfer in zip(families, transfers, strict=True):
        np.add.at(change, faces.source, -transfer)
        np.add.at(change, faces.target, transfer)
    return change


def _velocity(momentum: np.ndarray, mass: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Velocity ``momentum / mass`` on the free nodes with mass, 0 elsewhere."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(free & (mass > 0), momentum / mass, 0.0)


def _flux_corrected(corrections: list[np.ndarray], families: tuple[_DualFaces, ...],
                    vel: np.ndarray, low: np.ndarray, mass_new: np.ndarray,
                    free: np.ndarray) -> list[np.ndarray]:  # fmt: skip
    """Zalesak's limiter: each correction (a transfer from source to target) scaled so that
    ``low + (sum of corrections)/mass_new`` stays within the bounds of every free node, the
    extreme old and low-order velocities over the node and its dual-face neighbours."""
    upper = np.maximum(vel, low)
    lower = np.minimum(vel, low)
    for faces in families:
        for this, other in ((faces.source, faces.target), (faces.target, faces.source)):
            np.maximum.at(upper, this, np.maximum(vel[other], low[other]))
            np.minimum.at(lower, this, np.minimum(vel[other], low[other]))
    gain = np.zeros_like(vel)  # the corrections that raise a node, and those that lower it
    loss = np.zeros_like(vel)
    for faces, c in zip(families, corrections, strict=True):
        np.add.at(gain, faces.target, np.maximum(c, 0.0))
        np.add.at(gain, faces.source, np.maximum(-c, 0.0))
        np.add.at(loss, faces.target, np.minimum(c, 0.0))
        np.add.at(loss, faces.source, np.minimum(-c, 0.0))
    room_up = mass_new * (upper - low)
    room_down = mass_new * (lower - low)
    with np.errstate(invalid="ignore", divide="ignore"):
        raise_ok = np.where(gain > 0, np.minimum(1.0, room_up / gain), 1.0)
        lower_ok = np.where(loss < 0, np.minimum(1.0, room_down / loss), 1.0)
    # the wall faces' velocity is 0 whatever they receive: no bound there
    raise_ok = np.where(free, raise_ok, 1.0)
    lower_ok = np.where(free, lower_ok, 1.0)
    limited = []
    for faces, c in zip(families, corrections, strict=True):
        factor = np.where(
            c > 0,
            np.minimum(raise_ok[faces.target], lower_ok[faces.source]),
            np.minimum(lower_ok[faces.target], raise_ok[faces.source]),
        )
        limited.append(factor * c)
    return limited


def _energy_factor(low: np.ndarray, correction: np.ndarray, mass_new: np.ndarray,
                   free: np.ndarray, budget: float) -> float:  # fmt: skip
    """The largest θ ∈ [0, 1] with ½ Σ (low + θ correction)²/mass_new ≤ budget over the free
    nodes (``low`` and ``correction`` are momenta): a quadratic in θ, increasing past its
    minimum, so its upper root."""
    live = free & (mass_new > 0)
    m, d, mass = low[live], correction[live], mass_new[live]
    a = 0.5 * float(np.sum(d * d / mass))
    b = float(np.sum(m * d / mass))
    # the upwind energy may exceed the budget by round-off: then no more than upwind's
    room = max(budget - 0.5 * float(np.sum(m * m / mass)), 0.0)
    if a + b <= room:
        return 1.0
    root = np.sqrt(b * b + 4.0 * a * room)  # a > 0 here; the two forms avoid cancellation
    if b < 0:
        return float((root - b) / (2.0 * a))
    # b = 0 with no room (an exactly uniform velocity, whose upwind energy fills the budget)
    # leaves a θ² ≤ 0: θ = 0, where the formula would read 0/0
    return float(2.0 * room / (b + root)) if b + root > 0 else 0.0


def _advect_component(vel, mass_old, mass_new, flux_a, flux_b, periodic_a, periodic_b, dt,
                      free, order):  # fmt: skip
    """Advect a component living on the faces normal to axis a (array axis 0); returns its new
    velocity, the momentum it gave the wall faces and the energy guard's θ (1 for order 1)."""
    shape = vel.shape
    families = _dual_faces(shape[0], shape[1], bool(periodic_a), bool(periodic_b))
    phis = (families[0].fluxes(flux_a), families[1].fluxes(flux_b))
    v, m_old, m_new, free_flat = vel.ravel(), mass_old.ravel(), mass_new.ravel(), free.ravel()

    def transfers(values_of):
        return [dt * phi * values_of(f, phi) for f, phi in zip(families, phis, strict=True)]

    momentum = m_old * v
    low = transfers(lambda f, phi: _upwind_values(v, f, phi))
    new_momentum = momentum + _spread(v.size, families, low)
    theta = 1.0
    if order == 2:
        u_low = _velocity(new_momentum, m_new, free_flat)
        first = transfers(lambda f, phi: _reconstructed_values(v, f, phi))
        u_stage = _velocity(momentum + _spread(v.size, families, first), m_new, free_flat)
        second = transfers(lambda f, phi: _reconstructed_values(u_stage, f, phi))
        corrections = [0.5 * (a + b) - c for a, b, c in zip(first, second, low, strict=True)]
        limited = _flux_corrected(corrections, families, v, u_low, m_new, free_flat)
        correction = _spread(v.size, families, limited)
        budget = 0.5 * float(np.sum(momentum * v))
        theta = _energy_factor(new_momentum, correction, m_new, free_flat, budget)
        new_momentum = new_momentum + theta * correction
    # wall faces keep u = 0: what the transport sent into them is the walls' impulse
    lost_to_walls = float(np.sum(np.where(free, 0.0, new_momentum.reshape(shape))))
    return _velocity(new_momentum, m_new, free_flat).reshape(shape), lost_to_walls, theta


class Transported(NamedTuple):
    """The velocities after transport, the momentum the walls took [kg m s⁻¹ per unit depth,
    (x, y)], and the energy guard's factor θ of the second-order correction (the smaller of
    the two components'; 1 where it did not act, and for ``order = 1``)."""

    u: np.ndarray
    w: np.ndarray
    wall_impulse: np.ndarray
    order_factor: float


def advect_momentum(layout: MacLayout, u: np.ndarray, w: np.ndarray, rho_old: np.ndarray,
                    rho_new: np.ndarray, rhat_x: np.ndarray, rhat_y: np.ndarray, dt: float,
                    density_floor: float = 0.0, order: int = 2) -> Transported:  # fmt: skip
    """Transport the face velocities ``(u, w)`` by the step's mass fluxes.

    ``rho_old``/``rho_new`` are the cell densities before and after the implicit step,
    ``rhat_*`` its face densities, so that the mass fluxes are ``ρ̂ u hy`` and ``ρ̂ w hx``;
    ``order`` 1 (upwind) or 2 (Fromm–Heun with flux correction and the energy guard; module
    docstring).
    """
    fx_flux = rhat_x * u * layout.hy  # (nfx, ny)
    fy_flux = rhat_y * w * layout.hx  # (nx, nfy)
    mo_x, mo_y = layout.face_masses(rho_old, density_floor)
    mn_x, mn_y = layout.face_masses(rho_new, density_floor)
    un, lost_u, theta_u = _advect_component(
        u, mo_x, mn_x, fx_flux, fy_flux, layout.periodic[0], layout.periodic[1], dt,
        layout.free_u, order,
    )  # fmt: skip
    wt, lost_w, theta_w = _advect_component(
        w.T, mo_y.T, mn_y.T, fy_flux.T, fx_flux.T, layout.periodic[1], layout.periodic[0], dt,
        layout.free_w.T, order,
    )  # fmt: skip
    return Transported(un, wt.T, np.array([lost_u, lost_w]), min(theta_u, theta_w))


def advective_rate(layout: MacLayout, u: np.ndarray, w: np.ndarray) -> float:
    """max over cells of ``(|u|_max/hx + |w|_max/hy)`` of its faces [s⁻¹]: the advective CFL
    is ``Δt × this ≤ cfl``."""
    i = np.arange(layout.nx)
    j = np.arange(layout.ny)
    au = np.maximum(np.abs(u[i]), np.abs(u[layout.right_face(i)]))
    aw = np.maximum(np.abs(w[:, j]), np.abs(w[:, layout.top_face(j)]))
    return float(np.max(au / layout.hx + aw / layout.hy))


__all__ = ["Transported", "advect_momentum", "advective_rate"]
