r"""The staggered (MAC) discretisation of the plane: where each unknown lives, and the sparse
linear maps of the implicit step.

Layout (arrays indexed ``[i, j]`` = (x_i, y_j), axis 0 is x)
------------------------------------------------------------
- density ρ and pressure P: cell centres, shape ``(nx, ny)``;
- ``u = v_x`` on the x-faces, shape ``(nfx, ny)``: face ``k`` lies at ``x0 + k hx`` between
  cells ``k − 1`` and ``k``; ``nfx = nx + 1`` with walls at ``k = 0`` and ``k = nx`` (there
  ``u = 0``: no normal flow), or ``nfx = nx`` on a periodic x (cell ``−1`` is cell ``nx − 1``);
- ``w = v_y`` on the y-faces, shape ``(nx, nfy)``, the same way along y;
- nodes (cell corners) ``(k, l)`` at ``(x0 + k hx, y0 + l hy)``, shape ``(nnx, nny)`` with
  ``nnx = nfx``: the shear ``∂_y u + ∂_x w`` lives there, each term a compact difference.

The unknowns of the implicit step are the *free* face velocities (every face but the wall
ones), flattened as ``[u_free.ravel(), w_free.ravel()]``.

Why MAC: the pressure gradient and the divergence are compact and adjoint to each other, so a
discrete hydrostatic state is exactly static (no checkerboard mode, no Rhie–Chow
stabilisation), and a rigid motion (translation or rotation) has exactly zero discrete strain
rate: ``D_xx = D_yy = 0`` at every cell and ``D_xy = ½(∂_y u + ∂_x w) = 0`` at every node.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from davinci_fluids.prox.operators import LinearOperator

#: components of one node group of the strain-rate norm: √2·D_xy, then D_xx and D_yy of the
#: four cells around the node (see :meth:`MacLayout.strain_operator`)
NODE_COMPONENTS = 9


def face_neighbours(cells: int, periodic: bool) -> tuple[np.ndarray, np.ndarray]:
    """For each face along an axis of ``cells`` cells (``cells`` faces when periodic, else
    ``cells + 1``): the cell on its low and on its high side, −1 and ``cells`` beyond the box
    edges of a walled axis (a periodic axis wraps: face 0 joins the last cell to the first)."""
    if periodic:
        k = np.arange(cells)
        return (k - 1) % cells, k % cells
    k = np.arange(cells + 1)
    return k - 1, k


@dataclass(frozen=True)
class MacLayout:
    """Sizes and index maps of a MAC grid over ``[x0, x1] × [y0, y1]``.

    Parameters
    ----------
    nx, ny
        Cells along x and y.
    hx, hy
        Cell widths [m].
    periodic
        (x periodic, y periodic).
    """

    nx: int
    ny: int
    hx: float
    hy: float
    periodic: tuple[bool, bool]

    # --- sizes ------------------------------------------------------------------------------
    @property
    def nfx(self) -> int:
        """x-faces per row."""
        return self.nx if self.periodic[0] else self.nx + 1

    @property
    def nfy(self) -> int:
        """y-faces per column."""
        return self.ny if self.periodic[1] else self.ny + 1

    @property
    def area(self) -> float:
        """Cell area hx·hy [m²]."""
        return self.hx * self.hy

    @cached_property
    def free_u(self) -> np.ndarray:
        """Boolean ``(nfx, ny)``: x-faces whose velocity is an unknown (not a wall face)."""
        free = np.ones((self.nfx, self.ny), dtype=bool)
        if not self.periodic[0]:
            free[0] = free[-1] = False
        return free

    @cached_property
    def free_w(self) -> np.ndarray:
        """Boolean ``(nx, nfy)``: y-faces whose velocity is an unknown."""
        free = np.ones((self.nx, self.nfy), dtype=bool)
        if not self.periodic[1]:
            free[:, 0] = free[:, -1] = False
        return free

    @property
    def n_u(self) -> int:
        """Free x-face unknowns."""
        return int(self.free_u.sum())

    @property
    def n_w(self) -> int:
        """Free y-face unknowns."""
        return int(self.free_w.sum())

    @property
    def n_unknowns(self) -> int:
        """Length of the unknown vector ``[u_free, w_free]``."""
        return self.n_u + self.n_w

    # --- unknown vector <-> face arrays ----------------------------------------------------
    def split(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Full face arrays ``(u (nfx, ny), w (nx, nfy))`` from the unknown vector (walls 0)."""
        u = np.zeros((self.nfx, self.ny))
        w = np.zeros((self.nx, self.nfy))
        u[self.free_u] = v[: self.n_u]
        w[self.free_w] = v[self.n_u :]
        return u, w

    def join(self, u: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The unknown vector of full face arrays (wall entries dropped)."""
        return np.concatenate([u[self.free_u], w[self.free_w]])

    @property
    def component_slices(self) -> tuple[slice, slice]:
        """The x- and y-velocity parts of the unknown vector ``[u_free, w_free]``."""
        return slice(0, self.n_u), slice(self.n_u, None)

    def relative_to_mean(
        self, v: np.ndarray, mass: np.ndarray, components: tuple[bool, bool]
    ) -> np.ndarray:
        """The unknown vector ``v`` less the mass-weighted mean of each selected component
        (``components = (x, y)``): the velocity in the frame of the mean flow, along the axes
        where a uniform velocity is a symmetry of the problem
        (:func:`~davinci_fluids.solvers.plane.implicit.galilean_components`).  Unselected
        components are returned as they are, bit for bit."""
        out = np.array(v, dtype=np.float64)
        for part, selected in zip(self.component_slices, components, strict=True):
            m = mass[part]
            if selected and m.size and m.sum() > 0:
                out[part] -= float(np.sum(m * out[part]) / m.sum())
        return out

    def velocity_scale(self, v: np.ndarray, components: tuple[bool, bool]) -> float:
        """The flow's velocity scale [m s⁻¹] of the unknown vector ``v``: over the two
        components, the largest of max|v_a| (an unselected component, seen from the walls'
        frame) and max v_a − min v_a (a selected one: the largest speed of one material point
        relative to another, the same in every frame moving along that axis).  Both bound
        the velocity difference across a cell, which is what friction works on."""
        scale = 0.0
        for part, selected in zip(self.component_slices, components, strict=True):
            values = v[part]
            if values.size == 0:
                continue
            if selected:
                scale = max(scale, float(values.max() - values.min()))
            else:
                scale = max(scale, float(np.max(np.abs(values))))
        return scale

    @cached_property
    def _u_index(self) -> np.ndarray:
        """Index of each x-face in the unknown vector (−1 at walls)."""
        idx = -np.ones((self.nfx, self.ny), dtype=np.int64)
        idx[self.free_u] = np.arange(self.n_u)
        return idx

    @cached_property
    def _w_index(self) -> np.ndarray:
        idx = -np.ones((self.nx, self.nfy), dtype=np.int64)
        idx[self.free_w] = self.n_u + np.arange(self.n_w)
        return idx

    # --- neighbours -------------------------------------------------------------------------
    def right_face(self, i: np.ndarray) -> np.ndarray:
        """x-face index on the high side of cell column ``i``."""
        return (i + 1) % self.nfx if self.periodic[0] else i + 1

    def top_face(self, j: np.ndarray) -> np.ndarray:
        """y-face index on the high side of cell row ``j``."""
        return (j + 1) % self.nfy if self.periodic[1] else j + 1

    def face_cells_x(self) -> tuple[np.ndarray, np.ndarray]:
        """For each x-face ``(k, j)``: the cell columns on its low and high side (−1 or nx
        where the face is a wall), shape ``(nfx,)`` each."""
        return face_neighbours(self.nx, self.periodic[0])

    def face_cells_y(self) -> tuple[np.ndarray, np.ndarray]:
        """For each y-face row ``l``: the cell rows below and above it."""
        return face_neighbours(self.ny, self.periodic[1])

    # --- interpolation ------------------------------------------------------------------------
    def face_average(self, cell: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arithmetic face averages of a cell field on x- and y-faces (walls: the inside
        cell's value)."""
        lo, hi = self.face_cells_x()
        lo_c, hi_c = np.clip(lo, 0, self.nx - 1), np.clip(hi, 0, self.nx - 1)
        fx = 0.5 * (cell[lo_c] + cell[hi_c])
        lo, hi = self.face_cells_y()
        lo_c, hi_c = np.clip(lo, 0, self.ny - 1), np.clip(hi, 0, self.ny - 1)
        fy = 0.5 * (cell[:, lo_c] + cell[:, hi_c])
        return fx, fy

    def face_masses(self, rho: np.ndarray, floor: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Dual-cell masses ``max(ρ_face, floor) hx hy`` of the x- and y-faces [kg m⁻¹], with
        ρ_face the mean of the two cells (:meth:`face_average`): the inertia of the implicit
        step and of the momentum transport."""
        fx, fy = self.face_average(rho)
        return np.maximum(fx, floor) * self.area, np.maximum(fy, floor) * self.area

    def cell_velocity(self, u: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centred velocity: the mean of each cell's two faces."""
        i = np.arange(self.nx)
        j = np.arange(self.ny)
        return (0.5 * (u[i] + u[self.right_face(i)]), 0.5 * (w[:, j] + w[:, self.top_face(j)]))

    # --- linear maps ------------------------------------------------------------------------
    def divergence_matrix(self, flux_x: np.ndarray, flux_y: np.ndarray) -> sp.csr_matrix:
        r"""``(ncells × n_unknowns)``: v ↦ Σ_faces (out − in) of ``flux · v`` per cell area,

        (div F)_ij = (F_{i+1,j} − F_{i,j})/hx + (G_{i,j+1} − G_{i,j})/hy,

        with ``F = flux_x u`` and ``G = flux_y w`` (face weights, e.g. the upwinded density
        ρ̂, so that ``ρ^{n+1} = ρ^n − Δt · (D v)``, the conservative form of (Continuity)).
        """
        nx, ny = self.nx, self.ny
        rows, cols, vals = [], [], []
        cell = np.arange(nx * ny).reshape(nx, ny)
        I, J = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
        for sign, face_i in ((1.0, self.right_face(I)), (-1.0, I)):
            idx = self._u_index[face_i, J]
            ok = idx >= 0
            rows.append(cell[ok])
            cols.append(idx[ok])
            vals.append(sign * flux_x[face_i, J][ok] / self.hx)
        for sign, face_j in ((1.0, self.top_face(J)), (-1.0, J)):
            idx = self._w_index[I, face_j]
            ok = idx >= 0
            rows.append(cell[ok])
            cols.append(idx[ok])
            vals.append(sign * flux_y[I, face_j][ok] / self.hy)
        return sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(nx * ny, self.n_unknowns),
        )

    @cached_property
    def nodes(self) -> tuple[int, int]:
        """Node array shape ``(nnx, nny)``."""
        return self.nfx, self.nfy

    def node_cells(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For every node: the 4 surrounding cells as flat indices (−1 outside the box),
        shape ``(nnx, nny, 4)``, in the order (low x, low y), (high x, low y), (low x, high y),
        (high x, high y); and the count of existing ones ``(nnx, nny)``; and whether the node
        is interior (all four cells exist, so its shear is defined)."""
        return self._node_cells

    @cached_property
    def _node_cells(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # built once per grid: the implicit step uses it every substep
        nnx, nny = self.nodes
        # node k lies on the face line k: its cells are that face's neighbours
        xl, xh = self.face_cells_x()
        yl, yh = self.face_cells_y()
        out = np.empty((nnx, nny, 4), dtype=np.int64)
        for c, (cx, cy) in enumerate(((xl, yl), (xh, yl), (xl, yh), (xh, yh))):
            CX, CY = np.meshgrid(cx, cy, indexing="ij")
            ok = (CX >= 0) & (CX < self.nx) & (CY >= 0) & (CY < self.ny)
            out[..., c] = np.where(ok, CX * self.ny + CY, -1)
        count = (out >= 0).sum(axis=2)
        return out, count, count == 4

    def strain_operator(self) -> sp.csr_matrix:
        r"""``(nnx·nny·9 × n_unknowns)``: the node groups of the discrete strain-rate norm.

        At node ``(k, l)`` the group is

            ( √2 D_xy ,  D_xx(c)/√n ,  D_yy(c)/√n  for the n ≤ 4 cells c around the node ),

        with ``D_xy = ½(∂_y u + ∂_x w)`` (compact differences at the node; interior nodes only:
        at a wall node the shear is the wall's, see :meth:`wall_slip`), ``D_xx = ∂_x u``,
        ``D_yy = ∂_y w`` (compact, at cell centres).  Its squared norm is
        ``2 D_xy² + mean_c(D_xx² + D_yy²) ≈ |D|²`` (Frobenius), so the weighted sum of group
        norms, with node weights ``n/4 · hx hy``, approximates ``∫ |D| dA``.  The node shear
        uses only the two faces on each side of the node: a unidirectional shear
        ``v = (0, v_y(x))`` gives exactly the channel's face differences (THEORY.md §3).
        """
        return self._strain_operator

    @cached_property
    def _strain_operator(self) -> sp.csr_matrix:
        # built once per grid: the implicit step uses it every substep
        nnx, nny = self.nodes
        cells, count, interior = self.node_cells()
        rows, cols, vals = [], [], []

        def add(r, c, v):
            ok = c >= 0
            rows.append(r[ok])
            cols.append(c[ok])
            vals.append(np.broadcast_to(v, r.shape)[ok])

        K, L = np.meshgrid(np.arange(nnx), np.arange(nny), indexing="ij")
        base = (K * nny + L) * NODE_COMPONENTS
        # √2 D_xy = (∂_y u + ∂_x w)/√2 at interior nodes
        nodes, terms = self._node_shear_terms(w_sign=1.0)
        for c, v in terms:
            add(nodes * NODE_COMPONENTS, c, v)
        # the diagonal parts of the cells around the node
        inv = np.where(count > 0, 1.0 / np.sqrt(np.maximum(count, 1)), 0.0)
        for c in range(4):
            flat = cells[..., c]
            ok = flat >= 0
            ci, cj = np.divmod(np.where(ok, flat, 0), self.ny)
            r_xx = base + 1 + c
            r_yy = base + 5 + c
            coef = np.where(ok, inv, 0.0)
            add(np.where(ok, r_xx, 0), np.where(ok, self._u_index[self.right_face(ci), cj], -1),
                coef / self.hx)  # fmt: skip
            add(np.where(ok, r_xx, 0), np.where(ok, self._u_index[ci, cj], -1), -coef / self.hx)
            add(np.where(ok, r_yy, 0), np.where(ok, self._w_index[ci, self.top_face(cj)], -1),
                coef / self.hy)  # fmt: skip
            add(np.where(ok, r_yy, 0), np.where(ok, self._w_index[ci, cj], -1), -coef / self.hy)
        return sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(nnx * nny * NODE_COMPONENTS, self.n_unknowns),
        )

    @cached_property
    def strain_transpose_and_magnitude(self) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """``(Bᵀ, |B|)`` of :meth:`strain_operator`, as :class:`SparseOperator` builds them
        (fixed per grid)."""
        B = self.strain_operator()
        return B.T.tocsr(), abs(B)

    @cached_property
    def strain_norm_bound(self) -> float:
        """:meth:`SparseOperator.norm_bound` of :meth:`strain_operator` (fixed per grid)."""
        transpose, magnitude = self.strain_transpose_and_magnitude
        return SparseOperator(self.strain_operator(), transpose=transpose,
                              magnitude=magnitude).norm_bound()  # fmt: skip

    @cached_property
    def strain_stencil(self) -> StrainStencil:
        """The tables of :meth:`strain_operator` for the compiled dual loop's matrix-free
        products (:class:`StrainStencil`), built from the same index maps."""
        nnx, nny = self.nodes
        nodes = nnx * nny
        cells, count, _ = self.node_cells()
        ncell = self.nx * self.ny
        I, J = np.meshgrid(np.arange(self.nx), np.arange(self.ny), indexing="ij")
        # per cell: (u high, u low, w high, w low) unknowns (−1: a wall face, velocity 0)
        cell_faces = np.stack([self._u_index[self.right_face(I), J], self._u_index[I, J],
                               self._w_index[I, self.top_face(J)], self._w_index[I, J]],
                              axis=-1).reshape(ncell, 4)  # fmt: skip
        inv = np.where(count > 0, 1.0 / np.sqrt(np.maximum(count, 1)), 0.0).ravel()
        node_cells = cells.reshape(nodes, 4)
        # per interior node: the four shear terms (unknown, coefficient) of _node_shear_terms
        shear_faces = -np.ones((nodes, 4), dtype=np.int64)
        shear_coef = np.zeros((nodes, 4))
        flat, terms = self._node_shear_terms(w_sign=1.0)
        for t, (c, v) in enumerate(terms):
            shear_faces[flat, t] = c
            shear_coef[flat, t] = v
        # the inverse maps, for Bᵀ: each cell's four nodes (dual slot of its D_xx, node
        # weight), each unknown's two cells (sign) and its two shear nodes (coefficient)
        n, p = np.nonzero(node_cells >= 0)
        cell_slot, cell_weight = _invert(node_cells[n, p], ncell, 4,
                                         n * NODE_COMPONENTS + 1 + p, inv[n])  # fmt: skip
        c, k = np.nonzero(cell_faces >= 0)
        face_cells, face_sign = _invert(cell_faces[c, k], self.n_unknowns, 2, c,
                                        np.where(k % 2 == 0, 1.0, -1.0))  # fmt: skip
        n, t = np.nonzero(shear_faces >= 0)
        face_nodes, face_node_coef = _invert(shear_faces[n, t], self.n_unknowns, 2, n,
                                             shear_coef[n, t])  # fmt: skip
        return StrainStencil(
            cell_faces=cell_faces, node_cells=node_cells, node_weight=inv,
            shear_faces=shear_faces, shear_coef=shear_coef, cell_slot=cell_slot,
            cell_weight=cell_weight, face_cells=face_cells, face_sign=face_sign,
            face_nodes=face_nodes, face_node_coef=face_node_coef,
            inv_h=np.array([1.0 / self.hx, 1.0 / self.hy]), n_u=self.n_u,
        )  # fmt: skip

    def node_strain(self, v: np.ndarray) -> np.ndarray:
        """The node groups of :meth:`strain_operator` applied to ``v``, shape
        ``(nnx, nny, 9)``; their norms are the node strain rates |D| [s⁻¹]."""
        return (self.strain_operator() @ v).reshape(*self.nodes, NODE_COMPONENTS)

    def node_vorticity(self, v: np.ndarray) -> np.ndarray:
        """:meth:`vorticity_operator` applied to ``v``, shape ``(nnx, nny)`` [s⁻¹]."""
        return (self.vorticity_operator() @ v).reshape(self.nodes)

    def vorticity_operator(self) -> sp.csr_matrix:
        r"""``(nnx·nny × n_unknowns)``: ``√2 W_xy = (∂_y u − ∂_x w)/√2`` at interior nodes (0
        elsewhere), so that ``|G|² = |D|² + (√2 W_xy)²`` at a node (THEORY.md §6)."""
        return self._vorticity_operator

    @cached_property
    def _vorticity_operator(self) -> sp.csr_matrix:
        # built once per grid: the implicit step uses it every substep
        nnx, nny = self.nodes
        nodes, terms = self._node_shear_terms(w_sign=-1.0)
        rows, cols, vals = [], [], []
        for c, v in terms:
            ok = c >= 0
            rows.append(nodes[ok])
            cols.append(c[ok])
            vals.append(np.full(int(ok.sum()), v))
        return sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(nnx * nny, self.n_unknowns),
        )

    def _node_shear_terms(self, w_sign: float) -> tuple[np.ndarray, list]:
        """The interior nodes (flat index) and the four terms ``(unknown index, coefficient)``
        of ``(∂_y u + w_sign ∂_x w)/√2`` there: compact differences of the two x-faces above
        and below the node and of the two y-faces on its sides (index −1: a wall face)."""
        nnx, nny = self.nodes
        _, _, interior = self.node_cells()
        K, L = np.meshgrid(np.arange(nnx), np.arange(nny), indexing="ij")
        K, L = K[interior], L[interior]
        xl, xh = self.face_cells_x()  # node k lies on the face line k
        yl, yh = self.face_cells_y()
        s = 1.0 / np.sqrt(2.0)
        terms = [
            (self._u_index[K, yh[L]], s / self.hy),
            (self._u_index[K, yl[L]], -s / self.hy),
            (self._w_index[xh[K], L], w_sign * s / self.hx),
            (self._w_index[xl[K], L], -w_sign * s / self.hx),
        ]
        return K * nny + L, terms

    def wall_slip(self, side: str) -> tuple[sp.csr_matrix, np.ndarray]:
        """``(nwall × n_unknowns)`` selecting the tangential velocity next to a wall, and the
        cells ``(i, j)`` flat index of each selected face's two neighbours along the wall
        (for the wall's normal stress), shape ``(nwall, 2)``.

        Left/right walls (x = x0 / x1): the y-faces of the first/last cell column, each
        covering a wall length hy.  Bottom/top walls: the x-faces of the first/last row.
        """
        if side in ("left", "right"):
            i = 0 if side == "left" else self.nx - 1
            ll = np.nonzero(self.free_w[i])[0]
            idx = self._w_index[i, ll]
            lo, hi = self.face_cells_y()
            cells = np.stack(
                [i * self.ny + np.clip(lo[ll], 0, self.ny - 1),
                 i * self.ny + np.clip(hi[ll], 0, self.ny - 1)], axis=1)  # fmt: skip
        else:
            j = 0 if side == "bottom" else self.ny - 1
            k = np.nonzero(self.free_u[:, j])[0]
            idx = self._u_index[k, j]
            lo, hi = self.face_cells_x()
            cells = np.stack(
                [np.clip(lo[k], 0, self.nx - 1) * self.ny + j,
                 np.clip(hi[k], 0, self.nx - 1) * self.ny + j], axis=1)  # fmt: skip
        n = idx.size
        mat = sp.csr_matrix((np.ones(n), (np.arange(n), idx)), shape=(n, self.n_unknowns))
        return mat, cells


def _invert(keys: np.ndarray, size: int, width: int, index: np.ndarray,
            value: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Group the pairs ``(index, value)`` by ``keys`` into tables ``(size, width)`` (row
    ``key``: its pairs in their given order, −1 / 0 after them); a key with more than
    ``width`` pairs is an error."""
    order = np.argsort(keys, kind="stable")
    keys, index, value = keys[order], index[order], value[order]
    first = np.searchsorted(keys, keys, side="left")
    rank = np.arange(keys.size) - first
    if rank.size and int(rank.max()) >= width:
        raise ValueError(f"a row holds more than {width} entries")
    table = -np.ones((size, width), dtype=np.int64)
    values = np.zeros((size, width))
    table[keys, rank] = index
    values[keys, rank] = value
    return table, values


@dataclass(frozen=True)
class StrainStencil:
    r"""The node groups of :meth:`MacLayout.strain_operator` as index tables, for products
    that compute each cell's ``D_xx``, ``D_yy`` once instead of once per node that holds it
    (:mod:`davinci_fluids.solvers.plane._dual_kernel`).  Unknown indices are those of the
    unknown vector, −1 for a wall face (velocity 0) or a missing term.

    - ``cell_faces (ncells, 4)``: the cell's u high, u low, w high, w low faces, so that
      ``D_xx = (u_hi − u_lo)/hx`` and ``D_yy = (w_hi − w_lo)/hy`` (``inv_h = [1/hx, 1/hy]``);
    - ``node_cells (nodes, 4)``, ``node_weight (nodes,)``: the four cells of each node (−1
      outside the box) and ``1/√n``; the group is ``(√2 D_xy, D_xx(c)/√n …, D_yy(c)/√n …)``;
    - ``shear_faces``, ``shear_coef (nodes, 4)``: the four terms of ``√2 D_xy`` at interior
      nodes (−1 elsewhere);
    - for ``Bᵀ``: ``cell_slot (ncells, 4)``, the dual index of the cell's ``D_xx`` component in
      each of its four nodes (``+ 4`` is its ``D_yy``), with ``cell_weight`` that node's
      ``1/√n``; ``face_cells``, ``face_sign (n_unknowns, 2)``, the cells whose ``D_xx`` or
      ``D_yy`` (u faces: the first ``n_u`` unknowns; w faces: the rest) holds the face, with
      its sign; ``face_nodes``, ``face_node_coef``, the nodes whose shear holds it.
    """

    cell_faces: np.ndarray
    node_cells: np.ndarray
    node_weight: np.ndarray
    shear_faces: np.ndarray
    shear_coef: np.ndarray
    cell_slot: np.ndarray
    cell_weight: np.ndarray
    face_cells: np.ndarray
    face_sign: np.ndarray
    face_nodes: np.ndarray
    face_node_coef: np.ndarray
    inv_h: np.ndarray
    n_u: int


class SparseOperator(LinearOperator):
    """A scipy sparse matrix as a :class:`~davinci_fluids.prox.operators.LinearOperator`.

    ``norm_bound`` is ``sqrt(‖A‖₁ ‖A‖_∞)`` (Schur's bound of the spectral norm: cheap, and an
    upper bound, which is all the dual step size needs)."""

    def __init__(self, matrix, domain_shape=None, range_shape=None, transpose=None,
                 magnitude=None):  # fmt: skip
        # transpose, magnitude: Aᵀ (CSR) and |A| where the caller already has them
        self.matrix = sp.csr_matrix(matrix)
        self.matrix_t = self.matrix.T.tocsr() if transpose is None else transpose
        self.abs_matrix = abs(self.matrix) if magnitude is None else magnitude
        m, n = self.matrix.shape
        self.domain_shape = (n,) if domain_shape is None else tuple(domain_shape)
        self.range_shape = (m,) if range_shape is None else tuple(range_shape)
        a = self.abs_matrix
        n1 = float(a.sum(axis=0).max()) if a.nnz else 0.0
        ninf = float(a.sum(axis=1).max()) if a.nnz else 0.0
        self._norm = float(np.sqrt(n1 * ninf)) * (1.0 + 1e-12)

    def apply(self, u):
        return (self.matrix @ np.ravel(u)).reshape(self.range_shape)

    def adjoint(self, q):
        return (self.matrix_t @ np.ravel(q)).reshape(self.domain_shape)

    def norm_bound(self):
        return self._norm

    @property
    def csr_matrix(self) -> sp.csr_matrix:
        """The matrix, for the certified solver's compiled loop (``_dual_kernel``)."""
        return self.matrix

    @property
    def csr_transpose(self) -> sp.csr_matrix:
        """The transposed matrix that :meth:`adjoint` multiplies by, for the compiled loop:
        its ``Kᵀ`` products then sum each row in the same order as the Python loop's."""
        return self.matrix_t

    def apply_abs(self, u):
        return (self.abs_matrix @ np.abs(np.ravel(u))).reshape(self.range_shape)


class StrainOperator(SparseOperator):
    """``factor ×`` :meth:`MacLayout.strain_operator` with its node groups as the range
    ``(nodes, 9)``: a :class:`SparseOperator` (the readable products) that also carries the
    grid's :class:`StrainStencil`, for the compiled loop's matrix-free twin of its products
    (whose readable twin are this matrix's own products)."""

    def __init__(self, layout: MacLayout, factor: float):
        factor = float(factor)
        matrix = layout.strain_operator() * factor
        cached = {}
        if factor > 0:
            # the transpose and |·| of the grid's matrix, scaled: the same entries as those of
            # the scaled matrix (b·f, |b|·f = |b·f| for f > 0), without rebuilding them each step
            transpose, magnitude = layout.strain_transpose_and_magnitude
            cached = {"transpose": transpose * factor, "magnitude": magnitude * factor}
        super().__init__(matrix, range_shape=(matrix.shape[0] // NODE_COMPONENTS,
                                              NODE_COMPONENTS), **cached)  # fmt: skip
        self.stencil = layout.strain_stencil
        self.factor = factor


__all__ = ["NODE_COMPONENTS", "MacLayout", "SparseOperator", "StrainOperator", "StrainStencil"]
