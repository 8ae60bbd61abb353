r"""Rigid links and plug polish on the MAC grid.

A *rigid link* joins two neighbouring cells that move as one rigid body: both cells' D_xx and
D_yy and the shear at the two nodes of their common face vanish (for the ``paper`` closure,
whose plugs are ∇v = 0, the vorticity at those nodes too).  Plugs are the connected sets of
cells joined by rigid links.

The *polish* (the duct's idea, :mod:`davinci_fluids.prox.tv2d`): a dual solver's iterate is
rigid in a plug only to its precision, ε ~ √(2 gap/m), which is far coarser than the round-off.
:func:`rigid_polish` builds a candidate in which every near-rigid region is replaced by its
least-squares rigid motion (translation and rotation for ``strain_rate``, translation for
``paper``), on every face of its cells; the certified solver keeps the candidate only if its
duality gap, with the same dual, is lower (``prox.primal_dual.solve_certified``'s ``polish``):
a wrong candidate cannot pass.  A polished step's plugs are rigid to round-off.
"""

from __future__ import annotations

import numpy as np

from davinci_fluids.analysis.plugs_plane import link_components
from davinci_fluids.solvers.plane.mac import MacLayout


def certified_strain_error(gap_abs: float, min_mass: float, h: float) -> float:
    """The strain rate [s⁻¹] a certified solve can be wrong by: 4ε/h with ε = √(2 gap_abs / m)
    the velocity error the gap bounds (½‖v − v*‖²_M ≤ gap_abs), m the smallest face mass and
    h the smallest cell width."""
    eps = np.sqrt(2.0 * max(gap_abs, 0.0) / min_mass)
    return 4.0 * eps / h


def rigid_links(layout: MacLayout, u: np.ndarray, w: np.ndarray, tol: float,
                vorticity: bool = False) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Boolean ``(nx, ny)`` arrays: the link from cell (i, j) to (i+1, j) (x) and to
    (i, j+1) (y) is rigid within the strain rate ``tol`` [s⁻¹] (module docstring); with
    ``vorticity`` (the ``paper`` closure, whose plugs are ∇v = 0) the node vorticity must
    vanish too."""
    lay = layout
    v = lay.join(u, w)
    shear = np.abs(lay.node_strain(v)[..., 0])
    if vorticity:
        shear = np.hypot(shear, lay.node_vorticity(v))
    i = np.arange(lay.nx)
    j = np.arange(lay.ny)
    dxx = (u[lay.right_face(i)] - u[i]) / lay.hx
    dyy = (w[:, lay.top_face(j)] - w[:, j]) / lay.hy
    cell_ok = (np.abs(dxx) <= tol) & (np.abs(dyy) <= tol)
    kx = lay.right_face(i)
    jy = lay.top_face(j)
    link_x = cell_ok & np.roll(cell_ok, -1, axis=0)
    link_x &= (shear[kx[:, None], j[None, :]] <= tol) & (shear[kx[:, None], jy[None, :]] <= tol)
    if not lay.periodic[0]:
        link_x[-1] = False
    link_y = cell_ok & np.roll(cell_ok, -1, axis=1)
    link_y &= (shear[i[:, None], jy[None, :]] <= tol) & (shear[kx[:, None], jy[None, :]] <= tol)
    if not lay.periodic[1]:
        link_y[:, -1] = False
    return link_x, link_y


def _faces_of(layout: MacLayout, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boolean masks of the free x- and y-faces of a set of cells."""
    lay = layout
    fu = np.zeros((lay.nfx, lay.ny), dtype=bool)
    fw = np.zeros((lay.nx, lay.nfy), dtype=bool)
    I, J = np.nonzero(cells)
    fu[I, J] = True
    fu[lay.right_face(I), J] = True
    fw[I, J] = True
    fw[I, lay.top_face(J)] = True
    return fu & lay.free_u, fw & lay.free_w


def rigid_polish(layout: MacLayout, mass: np.ndarray, rotation: bool, tol: float,
                 frame: tuple[bool, bool] = (False, False), speed_floor: float = 0.0):  # fmt: skip
    """The polish hook of the implicit step (module docstring): ``v ↦ candidate``.

    Parameters
    ----------
    layout
        The grid.
    mass
        Face masses of the unknown vector (the weights of the least-squares fit).
    rotation
        Fit rotations too (``strain_rate``: its plugs are rigid motions); without them
        (``paper``: its plugs are ∇v = 0) the links must also have no vorticity.
    tol
        Strain rate [s⁻¹] per unit of velocity below which a link is taken as rigid for the
        candidate: the threshold is ``tol`` times the flow's velocity scale
        (:meth:`~davinci_fluids.solvers.plane.mac.MacLayout.velocity_scale`: along the axes of
        ``frame``, the range of the velocity), at least ``speed_floor``.
    frame
        The velocity components whose mean flow is a symmetry of the step
        (:func:`~davinci_fluids.solvers.plane.implicit.galilean_components`).
    speed_floor
        A floor of the velocity scale [m s⁻¹]: the speed the step's held pressure force gives
        in one step (:func:`~davinci_fluids.solvers.plane.implicit.pressure_force_speed`), so
        that a jammed flow, whose relative motion is only the solver's error, still has a
        threshold above that error.
    """
    lay = layout
    yu = (np.arange(lay.ny) + 0.5) * lay.hy  # positions relative to the box corner
    xw = (np.arange(lay.nx) + 0.5) * lay.hx
    mu, mw = lay.split(mass)

    def polish(v: np.ndarray) -> np.ndarray:
        u, w = lay.split(v)
        vmax = max(lay.velocity_scale(v, frame), speed_floor)
        links = rigid_links(lay, u, w, tol * max(vmax, 1e-300), vorticity=not rotation)
        labels = link_components(*links)
        uc, wc = u.copy(), w.copy()
        taken_u = np.zeros_like(uc, dtype=bool)
        taken_w = np.zeros_like(wc, dtype=bool)
        for label in range(1, int(labels.max(initial=0)) + 1):
            cells = labels == label
            fu, fw = _faces_of(lay, cells)
            fu &= ~taken_u
            fw &= ~taken_w
            taken_u |= fu
            taken_w |= fw
            m_u, m_w = mu[fu], mw[fw]
            if m_u.sum() <= 0 and m_w.sum() <= 0:
                continue
            U = float(np.sum(m_u * u[fu]) / m_u.sum()) if m_u.size else 0.0
            W = float(np.sum(m_w * w[fw]) / m_w.sum()) if m_w.size else 0.0
            I, J = np.nonzero(cells)
            wraps = (lay.periodic[0] and (I.min() == 0 and I.max() == lay.nx - 1)) or (
                lay.periodic[1] and (J.min() == 0 and J.max() == lay.ny - 1)
            )
            omega = 0.0
            X = Y = 0.0
            if rotation and not wraps and m_u.size and m_w.size:
                Yu = np.broadcast_to(yu[None, :], u.shape)[fu]
                Xw = np.broadcast_to(xw[:, None], w.shape)[fw]
                Y = float(np.sum(m_u * Yu) / m_u.sum())
                X = float(np.sum(m_w * Xw) / m_w.sum())
                # least squares of u = U − ω(y − Y), w = W + ω(x − X)
                num = np.sum(m_w * (Xw - X) * (w[fw] - W)) - np.sum(m_u * (Yu - Y) * (u[fu] - U))
                den = np.sum(m_w * (Xw - X) ** 2) + np.sum(m_u * (Yu - Y) ** 2)
                omega = float(num / den) if den > 0 else 0.0
            if omega != 0.0:
                uc[fu] = U - omega * (np.broadcast_to(yu[None, :], u.shape)[fu] - Y)
                wc[fw] = W + omega * (np.broadcast_to(xw[:, None], w.shape)[fw] - X)
            else:
                uc[fu] = U
                wc[fw] = W
        return lay.join(uc, wc)

    return polish


__all__ = ["certified_strain_error", "rigid_links", "rigid_polish"]
