r"""Compiled inner loop of :func:`~davinci_fluids.prox.primal_dual.solve_certified` for the
plane's implicit step (``solve_certified(..., inner_loop=compile_inner_loop)``).

The certified dual solver spends its time in the FISTA iterations between two gap checks:
one product with ``K``, one with ``Kᵀ``, one proximal map of ``g*`` and a few vector
updates.  For the plane's implicit step (docs/plane.md) the Python loop paid about thirty
NumPy calls per iteration on arrays of up to 9 × the number of nodes, and the pressure's
per-cell Newton solve in NumPy; this module runs the same iterations in one compiled call.

It lives with the plane, not in :mod:`davinci_fluids.prox`, because its stored-energy block
calls the equation of state's compiled twin (:mod:`davinci_fluids.model._pressure_kernel`),
and the prox layer sits below the physics.

What it supports (:func:`compile_inner_loop` returns None otherwise, and the solver keeps its
Python loop): ``K`` a :class:`~davinci_fluids.prox.operators.Stacked` stack (or a single one)
of operators that expose a CSR matrix and the transpose their ``adjoint`` uses
(``csr_matrix``, ``csr_transpose``), and ``g`` a
:class:`~davinci_fluids.prox.operators.SeparableSum` (or a single functional) whose blocks
describe themselves by ``compiled_block``:

- ``BALL``: a :class:`~davinci_fluids.prox.operators.GroupNorm` over contiguous trailing
  axes: ``prox_{τg*}`` is the projection of each group onto the ball of its weight;
- ``WALL``: a :class:`~davinci_fluids.prox.operators.WallTerm` with scalar groups:
  the projection of ``y − τV`` onto ``[−c, c]``;
- ``STORED``: the plane's stored energy (:class:`~davinci_fluids.solvers.plane.energy.StoredEnergy`)
  with a closed-form law: the per-cell shifted equation of
  :func:`davinci_fluids.model._pressure_kernel.solve_shifted_from`, warm-started from the
  functional's own ``t_state``, which the loop reads and updates as the twin does.

The readable twin is the Python loop of ``primal_dual._fista_iterations`` with the blocks'
own ``proxdual`` methods.  The compiled loop does the same floating-point operations in the
same order: each block's ``Kᵀ`` product is summed row by row and the blocks added in stack
order, as :class:`Stacked` does, and the sums that NumPy reduces pairwise (a group's squared
norm, the restart test's inner product) are reduced by NumPy's pairwise rule
(:func:`pairwise_sum`), so the iterates are equal to the twin's bit for bit
(``tests/solvers/test_plane_dual_kernel.py``, on random problems of every block kind).

One block kind is multiplied differently: ``STRAIN``, the plane's strain-rate node groups
(a :class:`~davinci_fluids.solvers.plane.mac.StrainOperator`, which carries its grid's
:class:`~davinci_fluids.solvers.plane.mac.StrainStencil`).  Each of its nine components per
node repeats a cell's D_xx or D_yy (or is the node's shear), so the loop computes those once
per cell and node (:func:`_strain_rates`) and assembles the groups from them, and ``Bᵀq``
from per-cell sums over the four nodes (:func:`_strain_adjoint`), instead of 1.3 M CSR
entries at 256² each way.  Its twin is the operator's own CSR product; the sums are ordered
differently, so the two agree to round-off (4e-15 of the products both ways; 1e-11 of the
iterates after 50 iterations), not bit for bit.  At 256² an iteration went
from 11.5 to 8.0 ms (medians) with it, the fused dual step and the cheaper warm shifted solve
(benchmarks/RESULTS.md, stop 23).  A stencil operator under any other functional than one
ball per node group of nine is multiplied as an ordinary CSR block.

The loop is compiled with ``parallel=True``: the products, the proximal maps and the vector
updates run over numba's threads (``numba.prange``), each entry computed by one thread with
the same operations as in a serial loop, so the iterates do not depend on the number of
threads (tested with 1 and 2).  Only the restart test's inner product stays serial: its
pairwise order is the twin's.  The threads are numba's: all cores unless
``NUMBA_NUM_THREADS`` or ``numba.set_num_threads`` says otherwise (a parameter sweep's
workers use one each, :mod:`davinci_fluids.studies.sweeps`).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import scipy.sparse as sp

from davinci_fluids.model import _pressure_kernel as PK
from davinci_fluids.solvers.plane.mac import NODE_COMPONENTS

#: block kinds of a dual vector, by the names ``compiled_block`` gives them
STORED, BALL, WALL = 1, 2, 3
#: a ball block whose rows are the plane's strain-rate node groups, multiplied matrix-free from
#: the grid's stencil (:class:`~davinci_fluids.solvers.plane.mac.StrainStencil`)
STRAIN = 4
_KINDS = {"stored": STORED, "ball": BALL, "wall": WALL}
_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}
#: the loops whose entries are independent run over numba's threads (module docstring)
_PJIT = {**_JIT, "parallel": True}
#: NumPy's pairwise summation block (``PW_BLOCKSIZE`` of its ``loops_utils.h``)
_PW_BLOCK = 128


@numba.njit(**_JIT)
def _entry(a: np.ndarray, i: int, square: bool) -> float:
    x = a[i]
    return x * x if square else x


@numba.njit(**_JIT)
def _pairwise_leaf(a: np.ndarray, lo: int, n: int, square: bool = False) -> float:
    """NumPy's sum of one block of at most 128 entries (8 partial sums); with ``square``, of
    their squares, each squared as it is read (a group's squared norm, not stored)."""
    if n < 8:
        s = 0.0  # NumPy starts from -0.0; the two only differ for a sum of -0.0 entries
        if n > 0:
            s = _entry(a, lo, square)
            for i in range(1, n):
                s += _entry(a, lo + i, square)
        return s
    r0, r1 = _entry(a, lo, square), _entry(a, lo + 1, square)
    r2, r3 = _entry(a, lo + 2, square), _entry(a, lo + 3, square)
    r4, r5 = _entry(a, lo + 4, square), _entry(a, lo + 5, square)
    r6, r7 = _entry(a, lo + 6, square), _entry(a, lo + 7, square)
    i = 8
    while i < n - (n % 8):
        r0 += _entry(a, lo + i, square)
        r1 += _entry(a, lo + i + 1, square)
        r2 += _entry(a, lo + i + 2, square)
        r3 += _entry(a, lo + i + 3, square)
        r4 += _entry(a, lo + i + 4, square)
        r5 += _entry(a, lo + i + 5, square)
        r6 += _entry(a, lo + i + 6, square)
        r7 += _entry(a, lo + i + 7, square)
        i += 8
    s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        s += _entry(a, lo + i, square)
        i += 1
    return s


@numba.njit(**_JIT)
def pairwise_sum(a: np.ndarray, lo: int, n: int) -> float:
    """``np.sum(a[lo:lo + n])`` for a contiguous float64 vector, by NumPy's own pairwise rule
    (blocks of at most 128 entries summed with 8 partial sums, longer ranges halved at a
    multiple of 8 and the two halves added), so that the compiled loop rounds its reductions
    exactly as the NumPy twin does.  The halving runs on an explicit stack: numba's cache
    cannot reload a recursive function."""
    if n <= _PW_BLOCK:
        return _pairwise_leaf(a, lo, n)
    depth = 80
    s_lo = np.empty(depth, dtype=np.int64)
    s_n = np.empty(depth, dtype=np.int64)
    s_state = np.empty(depth, dtype=np.int64)
    values = np.empty(depth)
    top, nvalues = 0, 0
    s_lo[0], s_n[0], s_state[0] = lo, n, 0
    while top >= 0:
        m = s_n[top]
        if m <= _PW_BLOCK:
            values[nvalues] = _pairwise_leaf(a, s_lo[top], m)
            nvalues += 1
            top -= 1
            continue
        half = m // 2
        half -= half % 8
        if s_state[top] == 0:  # the first half
            s_state[top] = 1
            s_lo[top + 1], s_n[top + 1], s_state[top + 1] = s_lo[top], half, 0
            top += 1
        elif s_state[top] == 1:  # the second half
            s_state[top] = 2
            s_lo[top + 1], s_n[top + 1], s_state[top + 1] = s_lo[top] + half, m - half, 0
            top += 1
        else:  # both halves done: their sum, first + second
            nvalues -= 1
            values[nvalues - 1] = values[nvalues - 1] + values[nvalues]
            top -= 1
    return values[0]


@numba.njit(**_PJIT)
def _stacked_adjoint(t_ptr, t_idx, t_val, t_base, block_lo, q, out):
    """``out = Σ_b K_bᵀ q_b``: each block's transpose product row by row, the blocks added in
    stack order (``Stacked.adjoint``).  ``t_ptr[b]`` is block b's transposed CSR row pointer
    into ``t_idx``/``t_val`` from ``t_base[b]``; its column indices are local to the block."""
    n = out.size
    for j in numba.prange(n):
        acc = 0.0
        for b in range(t_ptr.shape[0]):
            s = 0.0
            base = t_base[b]
            lo = block_lo[b]
            for jj in range(t_ptr[b, j], t_ptr[b, j + 1]):
                s += t_val[base + jj] * q[lo + t_idx[base + jj]]
            acc = s if b == 0 else acc + s
        out[j] = acc


@numba.njit(**_JIT)
def _row_dot(k_ptr, k_idx, k_val, x, i):
    """Row ``i`` of the CSR matrix times ``x``, summed as SciPy's ``csr_matvec`` does."""
    s = 0.0
    for jj in range(k_ptr[i], k_ptr[i + 1]):
        s += k_val[jj] * x[k_idx[jj]]
    return s


@numba.njit(**_PJIT)
def _strain_rates(u, cell_faces, inv_h, shear_faces, shear_coef, dxx, dyy, shear):
    """The strain rates of ``u`` that the node groups repeat: ``D_xx``, ``D_yy`` once per cell
    and ``√2 D_xy`` once per node (:class:`~davinci_fluids.solvers.plane.mac.StrainStencil`;
    a wall face, index −1, has velocity 0)."""
    for c in numba.prange(dxx.size):
        f = cell_faces[c]
        hi = u[f[0]] if f[0] >= 0 else 0.0
        lo = u[f[1]] if f[1] >= 0 else 0.0
        dxx[c] = (hi - lo) * inv_h[0]
        hi = u[f[2]] if f[2] >= 0 else 0.0
        lo = u[f[3]] if f[3] >= 0 else 0.0
        dyy[c] = (hi - lo) * inv_h[1]
    for n in numba.prange(shear.size):
        s = 0.0
        for t in range(4):
            f = shear_faces[n, t]
            if f >= 0:
                s += shear_coef[n, t] * u[f]
        shear[n] = s


@numba.njit(**_PJIT)
def _strain_adjoint(q, lo, factor, cell_slot, cell_weight, face_cells, face_sign, face_nodes,
                    face_node_coef, inv_h, n_u, axx, ayy, ash, z):  # fmt: skip
    """``z += (factor × B)ᵀ q_B`` for the node groups ``q_B = q[lo:]``: each cell's weighted
    sum of its D_xx and D_yy components over its four nodes, each node's shear component,
    then per unknown its two cells (signed, over h) and its two shear nodes."""
    for c in numba.prange(axx.size):
        sxx = 0.0
        syy = 0.0
        for r in range(4):
            slot = cell_slot[c, r]
            if slot >= 0:
                sxx += cell_weight[c, r] * q[lo + slot]
                syy += cell_weight[c, r] * q[lo + slot + 4]
        axx[c] = factor * sxx
        ayy[c] = factor * syy
    for n in numba.prange(ash.size):
        ash[n] = factor * q[lo + n * 9]
    for j in numba.prange(z.size):
        along_x = j < n_u
        diag = axx if along_x else ayy
        s = 0.0
        for k in range(2):
            c = face_cells[j, k]
            if c >= 0:
                s += face_sign[j, k] * diag[c]
        s *= inv_h[0] if along_x else inv_h[1]
        for k in range(2):
            n = face_nodes[j, k]
            if n >= 0:
                s += face_node_coef[j, k] * ash[n]
        z[j] += s


@numba.njit(**_JIT)
def _extrapolated(q: np.ndarray, q_old: np.ndarray, beta: float, i: int) -> float:
    """FISTA's extrapolated dual ``y_i = q_i + β (q_i − q_old_i)``: recomputed where it is
    needed rather than stored (the same value each time)."""
    return q[i] + beta * (q[i] - q_old[i])


@numba.njit(**_JIT)
def _project_group(q, q_old, q_new, prod, beta, w, c, g):
    """Project the group ``q_new[c:c + g]`` onto the ball of radius ``w`` (its squared norm
    summed by NumPy's pairwise rule) and store the restart test's terms in ``prod``."""
    if g <= _PW_BLOCK:
        n = math.sqrt(_pairwise_leaf(q_new, c, g, True))
    else:  # a long group: its squares in prod (overwritten below), summed pairwise
        for k in range(g):
            prod[c + k] = q_new[c + k] * q_new[c + k]
        n = math.sqrt(pairwise_sum(prod, c, g))
    scale = w / (n if n > 0 else 1.0) if n > w else 1.0
    for k in range(g):
        i = c + k
        out = q_new[i] * scale
        q_new[i] = out
        y = _extrapolated(q, q_old, beta, i)
        prod[i] = (y - out) * (out - q[i])


@numba.njit(**_PJIT)
def _dual_step(beta, tau, u, k_ptr, k_idx, k_val, kinds, block_lo, block_hi, group, radius,
               value, rho, phi, stored, law, t_state, q, q_old, q_new, prod, factor, dxx, dyy,
               shear, node_cells, node_weight):  # fmt: skip
    """The dual half of one iteration, fused group by group: for every entry ``i``, the
    extrapolation ``y_i = q_i + β(q_i − q_old_i)``, the gradient step
    ``v_i = y_i + τ (K u)_i`` (its CSR row), then each block's ``prox_{τg*}`` on its group
    into ``q_new``, and the restart test's terms ``prod_i = (y_i − q_new_i)(q_new_i − q_i)``.

    The operations and their order are the twin's (``_fista_iterations`` with the blocks'
    ``proxdual``); only the intermediate vectors are not stored (``y_i`` is recomputed, bit
    for bit the same).  ``radius``/``value`` are indexed like the dual (a ball's radius at
    the first entry of its group); ``rho``/``phi`` per entry of the stored block;
    ``stored = [area, α]``; ``t_state`` the stored block's warm starts, read and updated
    (``StoredEnergy.t_state``).
    """
    for b in range(kinds.size):
        lo, hi = block_lo[b], block_hi[b]
        kind = kinds[b]
        if kind == STORED:
            area, a = stored[0], stored[1]
            sigma = tau * a * a
            for i in numba.prange(lo, hi):
                y = _extrapolated(q, q_old, beta, i)
                v = y + tau * _row_dot(k_ptr, k_idx, k_val, u, i)
                Y = v * a
                z = (sigma * rho[i] - Y) / area - phi[i]
                r, t = PK.solve_shifted_from(z, sigma / area, t_state[i - lo], law)
                t_state[i - lo] = t
                Q = Y - sigma * (rho[i] - r)
                out = Q / a
                q_new[i] = out
                prod[i] = (y - out) * (out - q[i])
        elif kind == STRAIN:
            f = factor[b]
            for n in numba.prange((hi - lo) // 9):
                c = lo + n * 9
                y = _extrapolated(q, q_old, beta, c)
                q_new[c] = y + tau * (f * shear[n])
                wn = node_weight[n]
                for p in range(4):
                    cell = node_cells[n, p]
                    kxx = f * (wn * dxx[cell]) if cell >= 0 else 0.0
                    kyy = f * (wn * dyy[cell]) if cell >= 0 else 0.0
                    i = c + 1 + p
                    y = _extrapolated(q, q_old, beta, i)
                    q_new[i] = y + tau * kxx
                    i = c + 5 + p
                    y = _extrapolated(q, q_old, beta, i)
                    q_new[i] = y + tau * kyy
                _project_group(q, q_old, q_new, prod, beta, radius[c], c, 9)
        elif kind == BALL:
            g = group[b]
            for cg in numba.prange((hi - lo) // g):
                c = lo + cg * g
                for k in range(g):
                    i = c + k
                    y = _extrapolated(q, q_old, beta, i)
                    q_new[i] = y + tau * _row_dot(k_ptr, k_idx, k_val, u, i)
                _project_group(q, q_old, q_new, prod, beta, radius[c], c, g)
        else:  # WALL: project y − τV onto [−c, c]
            for i in range(lo, hi):
                yq = _extrapolated(q, q_old, beta, i)
                v = yq + tau * _row_dot(k_ptr, k_idx, k_val, u, i)
                y = v - tau * value[i]
                n = abs(y)
                w = radius[i]
                scale = w / (n if n > 0 else 1.0) if n > w else 1.0
                out = y * scale
                q_new[i] = out
                prod[i] = (yq - out) * (out - q[i])


@numba.njit(**_PJIT)
def fista_iterations(count, t, tau, m, w, k_ptr, k_idx, k_val, t_ptr, t_idx, t_val, t_base,
                     kinds, block_lo, block_hi, group, radius, value, rho, phi, stored, law,
                     t_state, q, q_old, z, z_old, factor, strain_block, cell_faces, inv_h,
                     shear_faces, shear_coef, node_cells, node_weight, cell_slot, cell_weight,
                     face_cells, face_sign, face_nodes, face_node_coef, n_u):  # fmt: skip
    """``count`` FISTA iterations with gradient restart on the dual (``_fista_iterations``),
    updating ``q, q_old, z = Kᵀq, z_old`` in place; returns ``(t, restarts)``.

    Per iteration: the primal ``u(y) = w − (Kᵀy)/m`` (one pass over the faces), the fused dual
    step (:func:`_dual_step`), ``Kᵀq⁺`` and the restart test.  The iterates rotate through
    three buffers instead of being copied (``q_old ← q ← q⁺``).  ``strain_block`` (−1: none)
    is the block whose products come from the stencil tables that follow it
    (:class:`~davinci_fluids.solvers.plane.mac.StrainStencil`), ``factor`` its scale."""
    nq = q.size
    nu = z.size
    u = np.empty(nu)
    prod = np.empty(nq)
    ncell = cell_faces.shape[0]
    dxx, dyy = np.empty(ncell), np.empty(ncell)
    axx, ayy = np.empty(ncell), np.empty(ncell)
    shear, ash = np.empty(node_cells.shape[0]), np.empty(node_cells.shape[0])
    strain_lo = block_lo[strain_block] if strain_block >= 0 else 0
    strain_factor = factor[strain_block] if strain_block >= 0 else 0.0
    # the current, previous and next iterates (dual and primal images) rotate through these
    qa, qb, qc = q.copy(), q_old.copy(), np.empty(nq)
    za, zb, zc = z.copy(), z_old.copy(), np.empty(nu)
    restarts = 0
    for _ in range(count):
        t_new = 0.5 * (1.0 + math.sqrt(1.0 + 4.0 * t * t))
        beta = (t - 1.0) / t_new
        for j in numba.prange(nu):
            zy = za[j] + beta * (za[j] - zb[j])
            u[j] = w[j] - zy / m[j]
        if strain_block >= 0:
            _strain_rates(u, cell_faces, inv_h, shear_faces, shear_coef, dxx, dyy, shear)
        _dual_step(beta, tau, u, k_ptr, k_idx, k_val, kinds, block_lo, block_hi, group,
                   radius, value, rho, phi, stored, law, t_state, qa, qb, qc, prod, factor,
                   dxx, dyy, shear, node_cells, node_weight)  # fmt: skip
        _stacked_adjoint(t_ptr, t_idx, t_val, t_base, block_lo, qc, zc)
        if strain_block >= 0:
            _strain_adjoint(qc, strain_lo, strain_factor, cell_slot, cell_weight, face_cells,
                            face_sign, face_nodes, face_node_coef, inv_h, n_u, axx, ayy, ash,
                            zc)  # fmt: skip
        restart = pairwise_sum(prod, 0, nq) > 0.0
        qa, qb, qc = qc, qa, qb
        za, zb, zc = zc, za, zb
        if restart:
            t = 1.0
            restarts += 1
        else:
            t = t_new
    q[:] = qa
    q_old[:] = qb
    z[:] = za
    z_old[:] = zb
    return t, restarts


class CompiledInnerLoop:
    """The packed arrays of one problem and a call that runs ``count`` iterations of its
    compiled FISTA loop (:func:`fista_iterations`); built by :func:`compile_inner_loop`."""

    def __init__(self, mass, data, blocks, transposes, functionals, shapes, operators):
        nu = int(np.asarray(data).size)
        self.m = np.ascontiguousarray(
            np.broadcast_to(mass, np.shape(data)), dtype=np.float64
        ).ravel()
        self.w = np.ascontiguousarray(data, dtype=np.float64).ravel()
        sizes = [int(np.prod(s)) for s in shapes]
        lo = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        nq = int(lo[-1])
        # a block with a stencil is multiplied matrix-free: its rows in the packed CSR stay
        # empty
        stencils = [getattr(op, "stencil", None) for op in operators]
        self.strain_block = -1
        for b, st in enumerate(stencils):
            # only the plane's own use: one ball per node group of nine (else a CSR ball)
            if (st is not None and self.strain_block < 0 and functionals[b][0] == "ball"
                    and functionals[b][1] == NODE_COMPONENTS
                    and tuple(shapes[b]) == (st.node_cells.shape[0], NODE_COMPONENTS)
                    and int(st.face_cells.shape[0]) == nu):  # fmt: skip
                self.strain_block = b
        if self.strain_block >= 0:
            b = self.strain_block
            blocks = list(blocks)
            transposes = list(transposes)
            blocks[b] = sp.csr_matrix(blocks[b].shape)
            transposes[b] = sp.csr_matrix(transposes[b].shape)
        k = sp.vstack(blocks, format="csr")
        # 32-bit indices where SciPy has them: the products are bound by memory traffic
        index = np.int32 if max(k.shape) < 2**31 - 1 and k.nnz < 2**31 - 1 else np.int64
        self.k_ptr = k.indptr.astype(index)
        self.k_idx = k.indices.astype(index)
        self.k_val = k.data.astype(np.float64)
        self.t_ptr = np.stack([tb.indptr.astype(index) for tb in transposes])
        self.t_base = np.concatenate([[0], np.cumsum([tb.nnz for tb in transposes])[:-1]]).astype(
            np.int64
        )
        self.t_idx = np.concatenate([tb.indices for tb in transposes]).astype(index)
        self.t_val = np.concatenate([tb.data for tb in transposes]).astype(np.float64)
        self.kinds = np.zeros(len(blocks), dtype=np.int64)
        self.block_lo = lo[:-1].copy()
        self.block_hi = lo[1:].copy()
        self.group = np.ones(len(blocks), dtype=np.int64)
        self.radius = np.zeros(nq)
        self.value = np.zeros(nq)
        self.rho = np.zeros(nq)
        self.phi = np.zeros(nq)
        self.stored = np.zeros(2)
        self.law = np.zeros(PK.LAW_PARAMETERS)
        self.t_state = np.zeros(1)  # the stored block's warm starts (its functional's own array)
        for b, (desc, a, c) in enumerate(zip(functionals, lo[:-1], lo[1:], strict=True)):
            kind = _KINDS[desc[0]]
            self.kinds[b] = kind
            if kind == BALL:
                g, weights = desc[1], desc[2]
                self.group[b] = g
                self.radius[a:c:g] = weights
            elif kind == WALL:
                self.radius[a:c] = desc[1]
                self.value[a:c] = desc[2]
            else:
                law, rho, phi, area, alpha, t_state = desc[1:]
                self.t_state = t_state
                self.law[:] = law
                self.rho[a:c] = rho
                self.phi[a:c] = phi
                self.stored[:] = (area, alpha)
        self.factor = np.zeros(len(blocks))
        st = stencils[self.strain_block] if self.strain_block >= 0 else None
        if st is not None:
            self.kinds[self.strain_block] = STRAIN
            self.factor[self.strain_block] = operators[self.strain_block].factor
        empty_i = np.zeros((0, 4), dtype=np.int64)
        self.stencil_arrays = (
            (st.cell_faces, st.inv_h, st.shear_faces, st.shear_coef, st.node_cells,
             st.node_weight, st.cell_slot, st.cell_weight, st.face_cells, st.face_sign,
             st.face_nodes, st.face_node_coef, int(st.n_u))
            if st is not None else
            (empty_i, np.ones(2), empty_i, np.zeros((0, 4)), empty_i, np.zeros(0), empty_i,
             np.zeros((0, 4)), np.zeros((0, 2), dtype=np.int64), np.zeros((0, 2)),
             np.zeros((0, 2), dtype=np.int64), np.zeros((0, 2)), 0)
        )  # fmt: skip
        self.shape_u = np.shape(data)
        self.nu = nu

    def __call__(self, count, t, tau, q, q_old, z, z_old):
        """Run ``count`` iterations from the state ``(q, q_old, z, z_old, t)``; returns the new
        state as fresh arrays and the number of restarts."""
        shape_q = np.shape(q)
        q, q_old = (np.array(x, dtype=np.float64).ravel() for x in (q, q_old))
        z, z_old = (np.array(x, dtype=np.float64).ravel() for x in (z, z_old))
        t, restarts = fista_iterations(
            int(count), float(t), float(tau), self.m, self.w, self.k_ptr, self.k_idx,
            self.k_val, self.t_ptr, self.t_idx, self.t_val, self.t_base, self.kinds,
            self.block_lo, self.block_hi, self.group, self.radius, self.value, self.rho,
            self.phi, self.stored, self.law, self.t_state, q, q_old, z, z_old, self.factor,
            self.strain_block, *self.stencil_arrays,
        )  # fmt: skip
        return (
            q.reshape(shape_q),
            q_old.reshape(shape_q),
            z.reshape(self.shape_u),
            z_old.reshape(self.shape_u),
            t,
            int(restarts),
        )


def compile_inner_loop(mass, data, K, g) -> CompiledInnerLoop | None:
    """The compiled inner loop of ``min ½‖u − w‖²_M + g(K u)``, or None when ``K`` or ``g``
    has a part this module does not compile (see the module docstring)."""
    from davinci_fluids.prox.operators import SeparableSum, Stacked

    operators = K.operators if isinstance(K, Stacked) else [K]
    functionals = g.functionals if isinstance(g, SeparableSum) else [g]
    if len(operators) != len(functionals):
        return None
    blocks, transposes, descs, shapes = [], [], [], []
    for op, fn in zip(operators, functionals, strict=True):
        matrix = getattr(op, "csr_matrix", None)
        # the transpose the operator's own adjoint uses: the same row sums as the twin's
        transpose = getattr(op, "csr_transpose", None)
        describe = getattr(fn, "compiled_block", None)
        if matrix is None or transpose is None or describe is None:
            return None
        desc = describe(tuple(op.range_shape))
        if desc is None:
            return None
        blocks.append(matrix)
        transposes.append(transpose)
        descs.append(desc)
        shapes.append(tuple(op.range_shape))
    if int(np.asarray(data).size) != blocks[0].shape[1]:
        return None
    return CompiledInnerLoop(mass, data, blocks, transposes, descs, shapes, operators)


__all__ = ["BALL", "STORED", "STRAIN", "WALL", "CompiledInnerLoop", "compile_inner_loop",
           "fista_iterations", "pairwise_sum"]  # fmt: skip
