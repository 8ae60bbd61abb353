r"""Momentum transport on the MAC grid, consistent with the implicit step's mass fluxes.

The implicit step moves mass with the face fluxes ``F = ρ̂ v ℓ`` [kg s⁻¹ per unit depth]
(:mod:`davinci_fluids.solvers.plane.implicit`).  The momentum of a face lives on its *dual
cell* (half of each of the two cells it joins), of mass ``A·½(ρ_L + ρ_R)``.  Averaging the
primal fluxes onto the dual faces (Herbin, Kheriji & Latché, ESAIM:M2AN 48, 2014; the MAC
form of Harlow & Welch 1965) gives dual fluxes that satisfy the dual cells' mass balance
*exactly*:

    M_f^{n+1} − M_f^n + Δt Σ_{dual faces} Φ = 0.

Momentum is then advected by first-order upwinding of the velocity on those dual fluxes,

    M_f^{n+1} ũ_f = M_f^n u_f − Δt Σ_{dual faces} Φ u_upwind,

a convex combination of neighbouring velocities when ``Δt Σ outflow ≤ M_f^n`` (the advective
CFL): a maximum principle for each component, exact conservation of interior momentum, and a
kinetic energy that never increases (the loss is the transport's numerical dissipation,
reported in the budgets).  Faces next to a wall exchange momentum with the wall's half cell,
where the normal velocity is 0: that exchange is reported as an impulse of the walls.
"""

from __future__ import annotations

import numpy as np

from davinci_fluids.solvers.plane.mac import MacLayout, face_neighbours


def _node_cells_along(cells: int, periodic: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each face line along an axis: its two neighbouring cells (clipped into the box) and
    whether both exist (False on the walls of a walled axis)."""
    lo, hi = face_neighbours(cells, periodic)
    ok = (lo >= 0) & (hi < cells)
    return np.clip(lo, 0, cells - 1), np.clip(hi, 0, cells - 1), ok


def _advect_x_component(vel, mass_old, mass_new, flux_a, flux_b, periodic_a, periodic_b, dt,
                        free):  # fmt: skip
    """Advect a component living on the faces normal to axis a (array axis 0)."""
    nfa, nb = vel.shape
    na = flux_b.shape[0]  # cells along a
    momentum = mass_old * vel
    # dual faces at cell centres (along a): between face i and face i+1
    i = np.arange(na)
    hi = (i + 1) % nfa if periodic_a else i + 1
    phi = 0.5 * (flux_a[i] + flux_a[hi])  # (na, nb)
    up = np.where(phi > 0, vel[i], vel[hi])
    transfer = dt * phi * up
    change = np.zeros_like(vel)
    np.add.at(change, i, -transfer)
    np.add.at(change, hi, transfer)
    # dual faces at nodes (along b): between face (k, l−1) and (k, l)
    cl, ch, ok_k = _node_cells_along(na, periodic_a)
    phib = 0.5 * (flux_b[cl] + flux_b[ch])  # (nfa, nfb): at node (k, l)
    lo, lh, ok_l = _node_cells_along(nb, periodic_b)
    ok = ok_k[:, None] & ok_l[None, :]
    upb = np.where(phib > 0, vel[:, lo], vel[:, lh])
    transfer_b = np.where(ok, dt * phib * upb, 0.0)
    np.add.at(change, (slice(None), lo), -transfer_b)
    np.add.at(change, (slice(None), lh), transfer_b)
    new_momentum = momentum + change
    # wall faces keep u = 0: what the transport sent into them is the walls' impulse
    lost_to_walls = float(np.sum(np.where(free, 0.0, new_momentum)))
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(free & (mass_new > 0), new_momentum / mass_new, 0.0)
    return out, lost_to_walls


def advect_momentum(layout: MacLayout, u: np.ndarray, w: np.ndarray, rho_old: np.ndarray,
                    rho_new: np.ndarray, rhat_x: np.ndarray, rhat_y: np.ndarray, dt: float,
                    density_floor: float = 0.0):  # fmt: skip
    """Transport the face velocities ``(u, w)`` by the step's mass fluxes.

    Returns ``(u_new, w_new, wall_impulse (2,))``; ``rho_old``/``rho_new`` are the cell
    densities before and after the implicit step, ``rhat_*`` its face densities, so that the
    mass fluxes are ``ρ̂ u hy`` and ``ρ̂ w hx``.
    """
    fx_flux = rhat_x * u * layout.hy  # (nfx, ny)
    fy_flux = rhat_y * w * layout.hx  # (nx, nfy)
    mo_x, mo_y = layout.face_masses(rho_old, density_floor)
    mn_x, mn_y = layout.face_masses(rho_new, density_floor)
    un, lost_u = _advect_x_component(
        u, mo_x, mn_x, fx_flux, fy_flux, layout.periodic[0], layout.periodic[1], dt,
        layout.free_u,
    )  # fmt: skip
    wt, lost_w = _advect_x_component(
        w.T, mo_y.T, mn_y.T, fy_flux.T, fx_flux.T, layout.periodic[1], layout.periodic[0], dt,
        layout.free_w.T,
    )  # fmt: skip
    return un, wt.T, np.array([lost_u, lost_w])


def advective_rate(layout: MacLayout, u: np.ndarray, w: np.ndarray) -> float:
    """max over cells of ``(|u|_max/hx + |w|_max/hy)`` of its faces [s⁻¹]: the advective CFL
    is ``Δt × this ≤ cfl``."""
    i = np.arange(layout.nx)
    j = np.arange(layout.ny)
    au = np.maximum(np.abs(u[i]), np.abs(u[layout.right_face(i)]))
    aw = np.maximum(np.abs(w[:, j]), np.abs(w[:, layout.top_face(j)]))
    return float(np.max(au / layout.hx + aw / layout.hy))


__all__ = ["advect_momentum", "advective_rate"]
