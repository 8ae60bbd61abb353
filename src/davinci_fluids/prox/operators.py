r"""Operator objects for proximal problems on cell grids (the readable, NumPy-only layer).

The implicit friction steps of this package all have the form

.. math::

    \hat u = \operatorname*{argmin}_u\; \tfrac12 \|u - w\|_M^2 + g(K u),

with ``K`` a linear map (differences, a symmetric gradient, wall traces) and ``g`` a weighted
sum of Euclidean norms of small groups of ``K u`` (friction on each cell, friction on each wall
face).  This module provides the two halves as small objects, in the style of PyProximal:

*Linear operators* (:class:`LinearOperator`): ``apply(u)``, its exact ``adjoint(q)``,
``norm_bound()`` (an upper bound of the operator 2-norm, for step sizes) and ``apply_abs(u)``
(the entrywise-absolute matrix applied to ``|u|``, for round-off bounds), with
``domain_shape`` / ``range_shape``:

- :class:`ForwardDifference` -- face differences on a uniform n-D Cartesian grid with a mask
  and per-axis periodicity, of a scalar or (componentwise) of a vector field;
- :class:`SymmetricGradient` -- the cell-centred strain rate ``D = sym ∇u`` of a vector field;
- :class:`WallTrace` -- the value of ``u`` seen by every wall face;
- :class:`Stacked` -- several operators on the same domain, ranges concatenated (flat);
- :class:`MatrixOperator` -- a dense matrix (tests, small studies).

*Functionals* (:class:`Functional`): ``__call__``, ``prox(y, tau)`` (of ``τ f``),
``proxdual(y, tau)`` (of ``τ f*``), ``conjugate(q)`` and ``fenchel_young(y, q)`` (the
non-negative gap ``f(y) + f*(q) − <y, q>`` summed group by group):

- :class:`GroupNorm` -- ``Σ_c w_c ‖y_c‖₂`` (friction), with ``project`` onto the dual balls;
- :class:`WallTerm` -- ``Σ_f c_f ‖y_f − V_f‖₂`` (frictional walls moving at ``V``);
- :class:`WeightedSquare` -- ``½‖u − w‖²_M`` (the inertia / mass term);
- :class:`SeparableSum` -- a sum of functionals acting on the blocks of a :class:`Stacked`
  range.

:func:`davinci_fluids.prox.primal_dual.solve_certified` solves the problem above with any
operator and any of these functionals, stopping on a certified duality gap.

Grid conventions
----------------
Cells are the entries of an n-D array of shape ``shape`` (axis ``a`` has spacing ``h_a``).
``mask`` marks the cells that are unknowns.  Along axis ``a`` the face ``(c, a)`` joins cell
``c`` to ``c + e_a``; it is *interior* when both cells are inside and, unless axis ``a`` is
periodic, ``c_a < n_a − 1`` (along a periodic axis the index wraps around, so the face
``(n_a − 1, a)`` joins the last layer to the first).  Every other face of an inside cell
(to a cell outside the mask, or across a non-periodic array edge) is a *wall face*.  These are
the conventions of :mod:`davinci_fluids.prox._tv2d_reference`, in any dimension.

Vector fields have their component axis first: ``u[k, *cell]``.  Values of ``u`` outside the
mask never enter ``K u``, and ``Kᵀ q`` vanishes there.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from davinci_fluids.grids.base import interior_faces as grid_interior_faces
from davinci_fluids.grids.base import wall_faces as grid_wall_faces

__all__ = [
    "ForwardDifference",
    "Functional",
    "GroupNorm",
    "LinearOperator",
    "MatrixOperator",
    "SeparableSum",
    "Stacked",
    "SymmetricGradient",
    "WallTerm",
    "WallTrace",
    "WeightedSquare",
    "interior_faces",
    "rigid_motion_basis",
    "wall_faces",
]

_TINY = 1e-300
# a dual point is accepted as feasible when its group norms exceed the radius by at most this
# relative amount (the projection itself rounds by a few ulps)
_FEASIBLE_SLACK = 1e-12


# --------------------------------------------------------------------------- helpers
def _per_axis(name: str, value, ndim: int, kind: type) -> tuple:
    """``value`` (one value or one per axis) as a tuple of ``ndim`` values of type ``kind``."""
    if np.ndim(value) == 0:
        return (kind(value),) * ndim
    vals = tuple(kind(v) for v in value)
    if len(vals) != ndim:
        raise ValueError(
            f"{name} must be one value or {ndim} values (one per axis), got {value!r}"
        )
    return vals


def _as_mask(mask) -> np.ndarray:
    m = np.asarray(mask)
    if m.dtype != bool or m.ndim < 1 or m.size == 0:
        raise ValueError(f"mask must be a non-empty boolean array, got {m.dtype} {m.shape}")
    return m


def _check_shape(name: str, arr: np.ndarray, shape: tuple) -> np.ndarray:
    arr = np.asarray(arr, dtype=np.float64)
    if arr.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {arr.shape}")
    return arr


def _ldexp(x, exp: int) -> np.ndarray:
    """``x · 2^exp``, exact unless it over- or underflows (then ±inf or a rounded subnormal)."""
    with np.errstate(over="ignore", under="ignore"):
        return np.ldexp(np.asarray(x, dtype=np.float64), int(exp))


def interior_faces(mask: np.ndarray, periodic: bool | Sequence[bool] = False) -> np.ndarray:
    """Booleans ``(ndim, *shape)``: entry ``[a, *c]`` says the face ``(c, a)`` is interior.

    The face ``(c, a)`` joins ``c`` to ``c + e_a``; it is interior when both cells are inside
    and, unless axis ``a`` is periodic, it does not cross the array edge (the grid's faces:
    :func:`davinci_fluids.grids.base.interior_faces`).
    """
    mask = _as_mask(mask)
    per = _per_axis("periodic", periodic, mask.ndim, bool)
    return np.stack(grid_interior_faces(mask, per))


def wall_faces(mask: np.ndarray, periodic: bool | Sequence[bool] = False) -> np.ndarray:
    """Booleans ``(2·ndim, *shape)``: the ``+`` / ``−`` face of inside cell ``c`` along axis
    ``a`` (entries ``2a`` / ``2a + 1``) is a wall face.

    In 2D the order is E, W, N, S, as in :func:`davinci_fluids.prox._tv2d_reference.wall_faces`
    (the grid's wall faces, :func:`davinci_fluids.grids.base.wall_faces`).
    """
    mask = _as_mask(mask)
    return grid_wall_faces(mask, _per_axis("periodic", periodic, mask.ndim, bool))


def rigid_motion_basis(
    shape: Sequence[int],
    *,
    spacing: float | Sequence[float] = 1.0,
    periodic: bool | Sequence[bool] = False,
) -> np.ndarray:
    r"""The discrete rigid motions ``u = a + Ω x`` (``Ω`` antisymmetric) on a cell grid.

    Returns an array ``(nbasis, ndim, *shape)``: the ``ndim`` unit translations, then, for
    every pair of axes ``a < b`` that are both non-periodic, the rotation field
    ``u_a = −x_b, u_b = x_a`` with cell-centre coordinates ``x_a = (i_a − (n_a − 1)/2) h_a``.
    (A rotation about an axis pair that includes a periodic axis is not a periodic field.)
    :class:`SymmetricGradient` maps every one of them to zero (to round-off; exactly for unit
    spacing), on any mask.
    """
    shape = tuple(int(n) for n in shape)
    ndim = len(shape)
    h = _per_axis("spacing", spacing, ndim, float)
    per = _per_axis("periodic", periodic, ndim, bool)
    x = np.meshgrid(*[(np.arange(n) - (n - 1) / 2.0) * h[a] for a, n in enumerate(shape)],
                    indexing="ij")  # fmt: skip
    basis = []
    for k in range(ndim):
        t = np.zeros((ndim, *shape))
        t[k] = 1.0
        basis.append(t)
    for a in range(ndim):
        for b in range(a + 1, ndim):
            if per[a] or per[b]:
                continue
            r = np.zeros((ndim, *shape))
            r[a] = -x[b]
            r[b] = x[a]
            basis.append(r)
    return np.stack(basis)


# --------------------------------------------------------------------------- linear operators
class LinearOperator:
    """A linear map ``K`` between real arrays, with its exact adjoint.

    Subclasses set ``domain_shape`` and ``range_shape`` and implement :meth:`apply`,
    :meth:`adjoint` and :meth:`norm_bound`; :meth:`apply_abs` and :attr:`support` have
    conservative defaults.  The inner products are the plain Euclidean ones of the arrays:
    ``<K u, q> = <u, Kᵀ q>`` to round-off.
    """

    domain_shape: tuple[int, ...]
    range_shape: tuple[int, ...]

    def apply(self, u: np.ndarray) -> np.ndarray:
        """``K u``, an array of shape ``range_shape``."""
        raise NotImplementedError

    def adjoint(self, q: np.ndarray) -> np.ndarray:
        """``Kᵀ q``, an array of shape ``domain_shape``."""
        raise NotImplementedError

    def norm_bound(self) -> float:
        """An upper bound of the operator 2-norm ``‖K‖`` (used for step sizes)."""
        raise NotImplementedError

    def apply_abs(self, u: np.ndarray) -> np.ndarray:
        """``|K| |u|`` (entrywise absolute matrix); bounds the round-off of ``apply`` by
        ``|fl(K u) − K u| ≤ n·eps·|K||u|``.  Default: the norm bound times ``max |u|``."""
        return np.full(self.range_shape, self.norm_bound() * float(np.max(np.abs(u), initial=0)))

    @property
    def support(self) -> np.ndarray:
        """Booleans of ``domain_shape``: the entries of ``u`` that ``K`` sees (``Kᵀq`` is 0
        elsewhere).  Default: all."""
        return np.ones(self.domain_shape, dtype=bool)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.domain_shape} -> {self.range_shape})"


class MatrixOperator(LinearOperator):
    """A dense matrix ``A`` acting on ``u.ravel()``.

    Parameters
    ----------
    matrix : array_like, shape (m, n)
    domain_shape, range_shape : tuple of int, optional
        Shapes of ``u`` and ``A u`` (default ``(n,)`` and ``(m,)``).
    """

    def __init__(self, matrix, domain_shape=None, range_shape=None):
        self.matrix = np.asarray(matrix, dtype=np.float64)
        if self.matrix.ndim != 2 or not np.all(np.isfinite(self.matrix)):
            raise ValueError("matrix must be a finite 2D array")
        m, n = self.matrix.shape
        self.domain_shape = (n,) if domain_shape is None else tuple(domain_shape)
        self.range_shape = (m,) if range_shape is None else tuple(range_shape)
        if int(np.prod(self.domain_shape)) != n or int(np.prod(self.range_shape)) != m:
            raise ValueError(
                f"shapes {self.domain_shape} -> {self.range_shape} do not fit {m}x{n}"
            )
        # SVD norm, with a margin for its own round-off
        self._norm = float(np.linalg.norm(self.matrix, 2)) * (1.0 + 1e-10) if m and n else 0.0

    def apply(self, u):
        return (self.matrix @ np.ravel(u)).reshape(self.range_shape)

    def adjoint(self, q):
        return (self.matrix.T @ np.ravel(q)).reshape(self.domain_shape)

    def norm_bound(self):
        return self._norm

    def apply_abs(self, u):
        return (np.abs(self.matrix) @ np.abs(np.ravel(u))).reshape(self.range_shape)


class ForwardDifference(LinearOperator):
    r"""Face differences on a uniform n-D Cartesian grid, cell-centred: one value per cell and
    axis.

    .. math::

        (G u)_{k,a,c} = \frac{u_{k,\,c+e_a} - u_{k,\,c}}{h_a}
            \quad\text{if the face } (c, a) \text{ is interior, else } 0.

    With ``one_sided=True``, a cell whose forward face along ``a`` is not interior uses its
    backward face instead (when that one is interior):
    ``(G u)_{k,a,c} = (u_{k,c} − u_{k,c−e_a})/h_a``.  Then every cell with any interior face
    along ``a`` carries a consistent one-sided derivative; :class:`SymmetricGradient` needs
    this so that rotations are annihilated at walls.

    Parameters
    ----------
    mask : bool array, shape (n_0, ..., n_{d−1})
        Cells that are unknowns.
    periodic : bool or sequence of bool
        Per axis: the faces across that array edge are interior (wrap-around).
    spacing : float or sequence of float
        Cell sizes ``h_a`` > 0 (the differences are divided by them: ``G`` is in 1/length).
        ``spacing=1`` gives the plain differences of :func:`davinci_fluids.prox.tv2d`.
    ncomp : int, optional
        ``None``: ``u`` is a scalar field of shape ``mask.shape`` and ``G u`` has shape
        ``(ndim, *shape)``.  An int: ``u`` is a vector field ``(ncomp, *shape)``, differenced
        componentwise, and ``G u`` has shape ``(ncomp, ndim, *shape)`` (``[k, a]`` is
        ``∂_a u_k``).
    one_sided : bool
        Fall back to the backward face where the forward one is not interior (see above).

    Notes
    -----
    *Adjoint.*  With ``d`` the face differences (``d_{k,a,f} = (u_{k,f+e_a} − u_{k,f})/h_a``
    on interior faces ``f``), ``G = S d`` where ``S`` copies face ``f`` to cell ``f`` (forward)
    and, with ``one_sided``, also to cell ``f + e_a`` when that cell has no interior forward
    face (backward).  Then ``Sᵀ`` gathers, on face ``f``, ``p_f`` plus ``p_{f+e_a}`` if cell
    ``f + e_a`` uses it, and ``(dᵀ F)_c = (F_{c−e_a} − F_c)/h_a`` (a negative divergence).

    *Norm.*  ``‖G u‖² = Σ_a Σ_f C_{a,f} d_{a,f}²`` with ``C_{a,f}`` ∈ {1, 2} the number of
    cells that copy face ``f``, so ``‖G‖²`` is the largest eigenvalue of the weighted graph
    Laplacian ``Σ_a d_aᵀ C_a d_a``.  :meth:`norm_bound` returns the smaller of its Gershgorin
    bound ``max_c Σ_{faces f of c} 2 C_f/h_f²`` and ``Σ_a (max C_a) 4/h_a²`` (in 2D with unit
    spacing and no fallback: 8, the bound of ``scheme="iso"``; a box with the fallback: 12).
    """

    def __init__(
        self,
        mask: np.ndarray,
        *,
        periodic: bool | Sequence[bool] = False,
        spacing: float | Sequence[float] = 1.0,
        ncomp: int | None = None,
        one_sided: bool = False,
    ):
        self.mask = _as_mask(mask)
        self.ndim = self.mask.ndim
        self.shape = self.mask.shape
        self.periodic = _per_axis("periodic", periodic, self.ndim, bool)
        self.spacing = _per_axis("spacing", spacing, self.ndim, float)
        if not all(np.isfinite(h) and h > 0 for h in self.spacing):
            raise ValueError(f"spacing must be finite and > 0, got {spacing!r}")
        if ncomp is not None and int(ncomp) < 1:
            raise ValueError(f"ncomp must be None or >= 1, got {ncomp!r}")
        self.ncomp = None if ncomp is None else int(ncomp)
        self.one_sided = bool(one_sided)
        self.forward = interior_faces(self.mask, self.periodic)
        if self.one_sided:
            self.backward = np.stack([
                np.roll(self.forward[a], 1, axis=a) & ~self.forward[a] & self.mask
                for a in range(self.ndim)
            ])  # fmt: skip
        else:
            self.backward = np.zeros_like(self.forward)
        # cell c + e_a takes its derivative from face (c, a) backwards
        self._backward_from = np.stack([np.roll(self.backward[a], -1, axis=a)
                                        for a in range(self.ndim)])  # fmt: skip
        # which cells carry a derivative along each axis
        self.available = self.forward | self.backward
        nc = 1 if self.ncomp is None else self.ncomp
        self._nc = nc
        self.domain_shape = self.shape if self.ncomp is None else (nc, *self.shape)
        self.range_shape = ((self.ndim, *self.shape) if self.ncomp is None
                            else (nc, self.ndim, *self.shape))  # fmt: skip
        # ‖G‖² = λ_max(Σ_a d_aᵀ C_a d_a), C_a = how many cells copy each face (1 or 2): bounded
        # by its Gershgorin row sums (2 Σ_{faces f of c} C_f / h²) and by Σ_a max C_a · 4/h_a²
        crude = 0.0
        rows = np.zeros(self.shape)
        for a, h in enumerate(self.spacing):
            c_face = self.forward[a] * (1.0 + self._backward_from[a])
            crude += 4.0 * float(c_face.max(initial=0.0)) / h**2
            rows += 2.0 * (c_face + np.roll(c_face, 1, axis=a)) / h**2
        self._norm = float(np.sqrt(min(crude, float(rows.max(initial=0.0)))))

    # internal layout: components first, then cell axes (axis a of the grid is array axis 1+a)
    def _vec(self, u, shape, name):
        u = _check_shape(name, u, shape)
        return u[None] if self.ncomp is None else u

    def _out(self, g):
        return g[0] if self.ncomp is None else g

    def _diffs(self, u, a, absolute):
        hi = np.roll(u, -1, axis=1 + a)
        d = (np.abs(hi) + np.abs(u)) if absolute else (hi - u)
        return np.where(self.forward[a], d / self.spacing[a], 0.0)

    def _gather(self, u, absolute):
        out = np.empty((self._nc, self.ndim, *self.shape))
        for a in range(self.ndim):
            d = self._diffs(u, a, absolute)
            if self.one_sided:
                d = d + np.where(self.backward[a], np.roll(d, 1, axis=1 + a), 0.0)
            out[:, a] = d
        return out

    def apply(self, u):
        return self._out(self._gather(self._vec(u, self.domain_shape, "u"), False))

    def apply_abs(self, u):
        return self._out(self._gather(self._vec(u, self.domain_shape, "u"), True))

    def adjoint(self, q):
        q = _check_shape("q", q, self.range_shape)
        q = q[None] if self.ncomp is None else q
        z = np.zeros((self._nc, *self.shape))
        for a in range(self.ndim):
            p = q[:, a]
            flux = np.where(self.forward[a], p, 0.0)
            if self.one_sided:
                flux = flux + np.where(self._backward_from[a], np.roll(p, -1, axis=1 + a), 0.0)
            z += (np.roll(flux, 1, axis=1 + a) - flux) / self.spacing[a]
        return self._out(z)

    def norm_bound(self):
        return self._norm

    @property
    def support(self):
        return np.broadcast_to(self.mask, self.domain_shape).copy()


class SymmetricGradient(LinearOperator):
    r"""Cell-centred strain rate ``D = sym ∇u`` of a vector field (``ncomp = ndim``).

    .. math::

        D_{ab,c} = \tfrac12\big(G_{a,b,c} + G_{b,a,c}\big)\;\chi_{a,c}\,\chi_{b,c},
        \qquad G_{k,a,c} \approx \partial_a u_k \text{ at cell } c,

    where ``G`` is :class:`ForwardDifference` with ``one_sided=True``: the forward face along
    ``a`` when it is interior, else the backward face; ``χ_{a,c}`` says cell ``c`` has either.
    An entry that needs a derivative along an axis with no interior face at ``c`` (a cell one
    cell wide along that axis) is left out (0), so the diagonal ``D_aa`` needs axis ``a`` and
    the shear ``D_ab`` needs both.  ``D u`` has shape ``(ndim, ndim, *shape)`` (the full
    symmetric matrix per cell), so the Frobenius norm of a cell's group is the plain
    Euclidean norm over the first two axes: ``GroupNorm(weights, group_axes=(0, 1))``.

    Kernel
    ------
    Every discrete rigid motion ``u_k(c) = a_k + Σ_b Ω_kb x_b(c)`` (``Ω`` antisymmetric,
    ``x_b(c) = i_b h_b`` plus any offset; :func:`rigid_motion_basis`) has face differences
    ``Ω_ka`` along every axis ``a``, so each ``G_{·,·,c}`` that exists is ``Ω`` and ``D = 0``
    at every cell, whatever the mask (to round-off; exactly for unit spacing).  The one-sided
    fallback is what makes this hold at walls: with plain forward differences (missing faces
    read as 0), a cell on the top row of a box would carry ``D_01 = ½ Ω_10 ≠ 0``.  On a full
    box of ≥ 2 cells per axis the kernel is exactly the rigid motions
    (``ndim + ndim(ndim−1)/2`` of them); a rotation in a plane that contains a periodic axis
    is not periodic, so with periodic axes the kernel shrinks accordingly (fully periodic:
    the translations only).  On a masked grid each connected piece moves rigidly on its own.

    Notes
    -----
    *Adjoint.*  ``D = P ∘ sym ∘ G`` with ``P`` the 0/1 entry mask (self-adjoint) and ``sym``
    the orthogonal projection onto symmetric matrices (self-adjoint for the Frobenius
    product), so ``Dᵀ S = Gᵀ(sym(P ⊙ S))``; a non-symmetric ``S`` is allowed and its
    antisymmetric part is ignored.

    *Norm.*  ``‖D‖ ≤ ‖G‖`` (see :class:`ForwardDifference`).

    *Weights.*  For a unidirectional shear ``u = (0, v(x_0))``, ``‖D‖_F = |∂_0 v|/√2``: with
    group weights ``√2 Δt γ P |cell|`` (THEORY.md §6, the strain-rate closure) the friction
    term is ``Δt Σ γ P |∂_0 v| |cell|``, the scalar TV of the duct.  Near walls the one-sided
    derivative re-uses the last interior face, so the last layer of faces along an axis
    counts twice there (an O(h) effect confined to the wall layer).
    """

    def __init__(
        self,
        mask: np.ndarray,
        *,
        periodic: bool | Sequence[bool] = False,
        spacing: float | Sequence[float] = 1.0,
    ):
        mask = _as_mask(mask)
        ndim = mask.ndim
        self.grad = ForwardDifference(mask, periodic=periodic, spacing=spacing, ncomp=ndim,
                                      one_sided=True)  # fmt: skip
        self.mask = self.grad.mask
        self.ndim = ndim
        self.shape = mask.shape
        self.periodic = self.grad.periodic
        self.spacing = self.grad.spacing
        av = self.grad.available
        # entry (a, b) of cell c exists when both axes carry a derivative there
        self.entries = av[:, None] & av[None, :]
        self.domain_shape = (ndim, *self.shape)
        self.range_shape = (ndim, ndim, *self.shape)

    @staticmethod
    def _sym(x):
        return 0.5 * (x + np.swapaxes(x, 0, 1))

    def apply(self, u):
        return np.where(self.entries, self._sym(self.grad.apply(u)), 0.0)

    def apply_abs(self, u):
        return np.where(self.entries, self._sym(self.grad.apply_abs(u)), 0.0)

    def adjoint(self, q):
        q = _check_shape("q", q, self.range_shape)
        return self.grad.adjoint(self._sym(np.where(self.entries, q, 0.0)))

    def norm_bound(self):
        return self.grad.norm_bound()

    @property
    def support(self):
        return self.grad.support


class WallTrace(LinearOperator):
    r"""The value of ``u`` seen by each wall face: ``(T u)_{s,c} = u_c`` on wall face ``s`` of
    cell ``c`` (see :func:`wall_faces`; ``s = 2a`` is the ``+`` face along axis ``a``,
    ``2a + 1`` the ``−`` face), 0 on faces that are not walls.

    Shapes: a scalar field ``shape → (2·ndim, *shape)``; with ``ncomp``, a vector field
    ``(ncomp, *shape) → (2·ndim, ncomp, *shape)`` (group axis 1 for a vector slip).
    ``Tᵀ q`` sums the wall entries of each cell; ``‖T‖² = max_c (number of wall faces of c)``.
    """

    def __init__(self, mask: np.ndarray, *, periodic: bool | Sequence[bool] = False,
                 ncomp: int | None = None):  # fmt: skip
        self.mask = _as_mask(mask)
        self.ndim = self.mask.ndim
        self.shape = self.mask.shape
        self.periodic = _per_axis("periodic", periodic, self.ndim, bool)
        self.walls = wall_faces(self.mask, self.periodic)
        if ncomp is not None and int(ncomp) < 1:
            raise ValueError(f"ncomp must be None or >= 1, got {ncomp!r}")
        self.ncomp = None if ncomp is None else int(ncomp)
        nw = 2 * self.ndim
        if self.ncomp is None:
            self.domain_shape = self.shape
            self.range_shape = (nw, *self.shape)
            self._w = self.walls
        else:
            self.domain_shape = (self.ncomp, *self.shape)
            self.range_shape = (nw, self.ncomp, *self.shape)
            self._w = self.walls[:, None]
        self._norm = float(np.sqrt(self.walls.sum(axis=0).max()))

    def apply(self, u):
        u = _check_shape("u", u, self.domain_shape)
        return np.where(self._w, u[None], 0.0)

    def apply_abs(self, u):
        return self.apply(np.abs(u))

    def adjoint(self, q):
        q = _check_shape("q", q, self.range_shape)
        return np.sum(np.where(self._w, q, 0.0), axis=0)

    def norm_bound(self):
        return self._norm

    @property
    def support(self):
        return np.broadcast_to(self.mask, self.domain_shape).copy()


class Stacked(LinearOperator):
    """Operators on the same domain, stacked: ``K u = [K_1 u; K_2 u; ...]`` (flattened and
    concatenated, ``range_shape = (Σ size_i,)``).

    :meth:`split` cuts a range vector back into the blocks (shapes ``shapes``);
    ``Kᵀ q = Σ K_iᵀ q_i``; ``‖K‖² ≤ Σ ‖K_i‖²``.  Pair it with :class:`SeparableSum`.
    """

    def __init__(self, operators: Sequence[LinearOperator]):
        self.operators = list(operators)
        if not self.operators:
            raise ValueError("Stacked needs at least one operator")
        self.domain_shape = tuple(self.operators[0].domain_shape)
        for op in self.operators:
            if tuple(op.domain_shape) != self.domain_shape:
                raise ValueError(f"all operators need the domain {self.domain_shape}, "
                                 f"got {op.domain_shape} for {op!r}")  # fmt: skip
        self.shapes = [tuple(op.range_shape) for op in self.operators]
        self.sizes = [int(np.prod(s)) for s in self.shapes]
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)
        self.range_shape = (int(self.offsets[-1]),)

    def split(self, y: np.ndarray) -> list[np.ndarray]:
        """The blocks of a range vector, reshaped (views)."""
        y = np.asarray(y)
        return [y[self.offsets[i] : self.offsets[i + 1]].reshape(s)
                for i, s in enumerate(self.shapes)]  # fmt: skip

    def apply(self, u):
        return np.concatenate([np.ravel(op.apply(u)) for op in self.operators])

    def apply_abs(self, u):
        return np.concatenate([np.ravel(op.apply_abs(u)) for op in self.operators])

    def adjoint(self, q):
        q = _check_shape("q", q, self.range_shape)
        parts = self.split(q)
        out = self.operators[0].adjoint(parts[0])
        for op, p in zip(self.operators[1:], parts[1:], strict=True):
            out = out + op.adjoint(p)
        return out

    def norm_bound(self):
        return float(np.sqrt(sum(op.norm_bound() ** 2 for op in self.operators)))

    @property
    def support(self):
        out = np.zeros(self.domain_shape, dtype=bool)
        for op in self.operators:
            out |= op.support
        return out


# --------------------------------------------------------------------------- functionals
class Functional:
    """A proper convex functional ``f`` with cheap proximal maps (PyProximal style).

    ``prox(y, tau)`` is ``argmin_x f(x) + ‖x − y‖²/(2τ)``; ``proxdual(y, tau)`` the same for
    ``τ f*`` (Fenchel conjugate).  The Moreau identity
    ``prox_{τf}(y) + τ prox_{f*/τ}(y/τ) = y`` ties them; the default :meth:`proxdual` uses it.

    The certified driver also uses :meth:`conjugate`, :meth:`fenchel_young` (the gap
    ``f(y) + f*(q) − <y, q> ≥ 0``, evaluated as a sum of non-negative terms),
    :meth:`sensitivity` (for round-off bounds), :meth:`offset_magnitude` and :meth:`rescaled`.
    ``nonnegative`` says ``f ≥ 0`` everywhere (then ``P(u) ≥ min P ≥ 0`` in the driver).
    """

    nonnegative: bool = False
    #: ``f`` is +inf outside a domain (a barrier such as the plane's stored energy, infinite at
    #: ρ ≥ ρ_c): an infinite primal value of an early iterate is then not a failure, the
    #: driver iterates on until the primal iterate is inside the domain
    barrier: bool = False

    def __call__(self, y: np.ndarray) -> float:
        raise NotImplementedError

    def prox(self, y: np.ndarray, tau: float) -> np.ndarray:
        raise NotImplementedError

    def proxdual(self, y: np.ndarray, tau: float) -> np.ndarray:
        y = np.asarray(y, dtype=np.float64)
        return y - tau * self.prox(y / tau, 1.0 / tau)

    def conjugate(self, q: np.ndarray) -> float:
        """``f*(q)`` (``inf`` outside its domain)."""
        raise NotImplementedError

    def fenchel_young(self, y: np.ndarray, q: np.ndarray) -> float:
        """``f(y) + f*(q) − <y, q>`` (≥ 0; 0 iff ``q ∈ ∂f(y)``)."""
        return self(y) + self.conjugate(q) - float(np.sum(np.asarray(y) * q))

    def project(self, q: np.ndarray) -> np.ndarray:
        """Projection onto the domain of ``f*`` (the dual feasible set)."""
        raise NotImplementedError

    def gap_terms(self, y: np.ndarray, q: np.ndarray) -> tuple[float, float, float, float]:
        """``(f(y), f*(q), f(y) + f*(q) − <y, q>, sensitivity(|y|))`` in one call: what one gap
        evaluation of the certified driver needs of ``f`` at the pair ``(y, q)``.

        The default calls the four methods; a functional whose methods share work (the group
        norms of ``y``, the feasibility of ``q``, an equation of state's energy) overrides it
        with the same operations done once, so that the four numbers are bit for bit those of
        the separate calls (``tests/solvers/test_plane_dual_kernel.py``)."""
        return (self(y), self.conjugate(q), self.fenchel_young(y, q),
                self.sensitivity(np.abs(y)))  # fmt: skip

    def sensitivity(self, z: np.ndarray) -> float:
        """A bound of ``|f(y + δ) − f(y)|`` over ``|δ| ≤ z`` (entrywise), plus the round-off
        scale of the evaluation itself."""
        raise NotImplementedError

    def offset_magnitude(self) -> float:
        """The largest ``|V|`` of a shift ``f(y) = h(y − V)`` (0: none)."""
        return 0.0

    def rescaled(self, scale_exp: int, alpha_exp: int) -> Functional:
        """The functional ``y ↦ f(2^scale_exp · y) / 2^alpha_exp``.

        Powers of two keep the rescaling exact (no rounding unless a parameter over- or
        underflows); the exponents, not the factors, are passed so that factors outside the
        float64 range (``2^1060``) are allowed.
        """
        raise NotImplementedError


class GroupNorm(Functional):
    r"""Weighted sum of Euclidean group norms, ``f(y) = Σ_c w_c ‖y_c‖₂``.

    A *group* is the set of entries of ``y`` that share every index outside ``group_axes``;
    ``weights`` (≥ 0) broadcasts against the shape of ``y`` without those axes.  With
    ``group_axes=()`` it is the weighted ℓ¹ norm ``Σ w |y|``.  Examples: the isotropic TV of
    :class:`ForwardDifference` output ``(ndim, *shape)`` is ``group_axes=(0,)``; the Frobenius
    norm of :class:`SymmetricGradient` output ``(ndim, ndim, *shape)`` is ``(0, 1)``.

    Notes
    -----
    ``prox_{τf}(y)_c = max(0, 1 − τ w_c/‖y_c‖) y_c`` (block soft thresholding).
    ``f*`` is the indicator of ``Q = {q : ‖q_c‖ ≤ w_c}``, so ``proxdual`` is the projection
    onto ``Q`` (for every ``τ``) and ``f(y) + f*(q) − <y, q> = Σ_c (w_c‖y_c‖ − <y_c, q_c>)``,
    each term ≥ 0 for ``q ∈ Q`` (terms that round below 0 are counted as 0).
    Norms are ``sqrt(Σ y²)``: entries beyond about 1e154 overflow (the certified driver works
    in normalised units, where they are of order 1).
    Units: ``w`` carries the units of ``f`` per unit of ``‖y‖``.
    """

    nonnegative = True

    def __init__(self, weights, group_axes: Sequence[int] = (0,)):
        self.weights = np.asarray(weights, dtype=np.float64)
        if not np.all(np.isfinite(self.weights)) or np.any(self.weights < 0):
            raise ValueError("weights must be finite and >= 0")
        self.group_axes = tuple(int(a) for a in group_axes)

    def _axes(self, y: np.ndarray) -> tuple[int, ...]:
        axes = tuple(sorted(a % y.ndim for a in self.group_axes))
        if len(set(axes)) != len(axes):
            raise ValueError(f"group_axes {self.group_axes} repeat an axis of {y.shape}")
        return axes

    def _norms(self, y: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
        axes = self._axes(y)
        n = np.sqrt(np.sum(y * y, axis=axes)) if axes else np.abs(y)
        return n, axes

    def _expand(self, x: np.ndarray, axes: tuple[int, ...]) -> np.ndarray:
        return np.expand_dims(x, axes) if axes else x

    def _w(self, nshape):
        try:
            return np.broadcast_to(self.weights, nshape)
        except ValueError:
            raise ValueError(f"weights of shape {self.weights.shape} do not broadcast to the "
                             f"group shape {nshape}") from None  # fmt: skip

    def __call__(self, y):
        n, _ = self._norms(np.asarray(y, dtype=np.float64))
        return float(np.sum(self._w(n.shape) * n))

    def prox(self, y, tau):
        y = np.asarray(y, dtype=np.float64)
        n, axes = self._norms(y)
        tw = tau * self._w(n.shape)
        scale = np.where(n > tw, 1.0 - tw / np.where(n > 0, n, 1.0), 0.0)
        return y * self._expand(scale, axes)

    def project(self, q):
        q = np.asarray(q, dtype=np.float64)
        n, axes = self._norms(q)
        w = self._w(n.shape)
        scale = np.where(n > w, w / np.where(n > 0, n, 1.0), 1.0)
        return q * self._expand(scale, axes)

    def proxdual(self, y, tau):
        return self.project(y)

    def compiled_block(self, shape: tuple[int, ...]) -> tuple | None:
        """This functional on a block of ``shape`` as the compiled dual loop takes it
        (:mod:`davinci_fluids.solvers.plane._dual_kernel`): ``("ball", group size, weights per
        group)``, or None unless the groups are contiguous trailing axes."""
        ndim = len(shape)
        axes = tuple(sorted(a % ndim for a in self.group_axes)) if ndim else ()
        if axes != tuple(range(ndim - len(axes), ndim)):
            return None
        outer = tuple(shape[: ndim - len(axes)])
        size = int(np.prod([shape[a] for a in axes], dtype=np.int64)) if axes else 1
        try:
            weights = np.broadcast_to(self.weights, outer)
        except ValueError:
            return None
        return "ball", size, np.ascontiguousarray(weights, dtype=np.float64).ravel()

    def _feasible(self, q) -> bool:
        n, _ = self._norms(np.asarray(q, dtype=np.float64))
        return bool(np.all(n <= self._w(n.shape) * (1.0 + _FEASIBLE_SLACK) + _TINY))

    def conjugate(self, q):
        return 0.0 if self._feasible(q) else np.inf

    def fenchel_young(self, y, q):
        y = np.asarray(y, dtype=np.float64)
        if not self._feasible(q):
            return np.inf
        return self._fenchel_young(y, q, *self._norms(y))

    def _fenchel_young(self, y, q, n, axes) -> float:
        """The Fenchel–Young sum for a feasible ``q``, from the group norms ``n`` of ``y``."""
        inner = np.sum(y * q, axis=axes) if axes else y * q
        return float(np.sum(np.maximum(self._w(n.shape) * n - inner, 0.0)))

    def gap_terms(self, y, q):
        # one set of norms of y (‖|y|‖ = ‖y‖ exactly, so sensitivity(|y|) = f(y)) and one
        # feasibility test of q, for what the separate calls computed three and two times
        y = np.asarray(y, dtype=np.float64)
        n, axes = self._norms(y)
        value = float(np.sum(self._w(n.shape) * n))
        if not self._feasible(q):
            return value, np.inf, np.inf, value
        return value, 0.0, self._fenchel_young(y, q, n, axes), value

    def sensitivity(self, z):
        return self(np.abs(z))

    def rescaled(self, scale_exp, alpha_exp):
        return GroupNorm(_ldexp(self.weights, scale_exp - alpha_exp), self.group_axes)

    def __repr__(self):
        return f"GroupNorm(weights {self.weights.shape}, group_axes={self.group_axes})"


class WallTerm(GroupNorm):
    r"""Wall friction ``f(y) = Σ_f c_f ‖y_f − V_f‖₂``: a :class:`GroupNorm` shifted by ``V``.

    ``y`` is typically :class:`WallTrace` output.  ``group_axes=()`` (default) gives one
    ``|y − V|`` per wall face of a scalar field (the duct's ``Σ c_f |u_c − V_w|``); for a vector
    field use ``WallTrace(..., ncomp=k)`` and ``group_axes=(1,)``, so each face carries the
    Euclidean norm of the slip ``u_c − V_f`` (``V`` a vector per face, broadcast to ``y``).

    Notes
    -----
    ``prox_{τf}(y) = V + prox_{τ‖·‖_c}(y − V)``; ``f*(q) = <q, V> + ι_Q(q)`` with
    ``Q = {‖q_f‖ ≤ c_f}``, so ``prox_{τf*}(y) = Π_Q(y − τV)`` and
    ``f(y) + f*(q) − <y, q> = Σ_f (c_f‖y_f − V_f‖ − <y_f − V_f, q_f>)``.
    Units: ``c`` in momentum (per unit slip velocity), ``V`` a velocity.
    """

    def __init__(self, weights, value=0.0, group_axes: Sequence[int] = ()):
        super().__init__(weights, group_axes)
        self.value = np.asarray(value, dtype=np.float64)
        if not np.all(np.isfinite(self.value)):
            raise ValueError("value must be finite")

    def __call__(self, y):
        return super().__call__(np.asarray(y, dtype=np.float64) - self.value)

    def prox(self, y, tau):
        return self.value + super().prox(np.asarray(y, dtype=np.float64) - self.value, tau)

    def proxdual(self, y, tau):
        return self.project(np.asarray(y, dtype=np.float64) - tau * self.value)

    def compiled_block(self, shape: tuple[int, ...]) -> tuple | None:
        """``("wall", weights, values)`` per entry for the compiled dual loop
        (:mod:`davinci_fluids.solvers.plane._dual_kernel`); None for vector groups."""
        if self.group_axes:
            return None
        try:
            weights = np.broadcast_to(self.weights, shape)
            value = np.broadcast_to(self.value, shape)
        except ValueError:
            return None
        return ("wall", np.ascontiguousarray(weights, dtype=np.float64).ravel(),
                np.ascontiguousarray(value, dtype=np.float64).ravel())  # fmt: skip

    def conjugate(self, q):
        if not self._feasible(q):
            return np.inf
        return float(np.sum(np.asarray(q) * self.value))

    def fenchel_young(self, y, q):
        return super().fenchel_young(np.asarray(y, dtype=np.float64) - self.value, q)

    gap_terms = Functional.gap_terms  # the shifted methods above, one by one

    def sensitivity(self, z):
        # the shift y − V rounds at the scale of |V| too
        shape = np.broadcast_shapes(np.shape(z), self.value.shape)
        return super().sensitivity(np.abs(z) + np.broadcast_to(np.abs(self.value), shape))

    def offset_magnitude(self):
        return float(np.max(np.abs(self.value), initial=0.0))

    def rescaled(self, scale_exp, alpha_exp):
        # c ‖s y − V‖ / α = (c s/α) ‖y − V/s‖
        return WallTerm(_ldexp(self.weights, scale_exp - alpha_exp),
                        _ldexp(self.value, -scale_exp), self.group_axes)  # fmt: skip

    def __repr__(self):
        return (f"WallTerm(weights {self.weights.shape}, value {self.value.shape}, "
                f"group_axes={self.group_axes})")  # fmt: skip


class WeightedSquare(Functional):
    r"""``f(u) = ½ Σ m (u − w)²`` (the mass / inertia term ``½‖u − w‖²_M``).

    Notes
    -----
    ``prox_{τf}(y) = (y + τ m w)/(1 + τ m)``; ``f*(z) = <z, w> + ½ Σ z²/m``;
    ``prox_{τf*}(y) = m (y − τ w)/(m + τ)``.  Units: ``m`` a mass, ``w`` a velocity.
    """

    nonnegative = True

    def __init__(self, mass, data):
        self.data = np.asarray(data, dtype=np.float64)
        self.mass = np.broadcast_to(np.asarray(mass, dtype=np.float64), self.data.shape)
        if not (np.all(np.isfinite(self.mass)) and np.all(self.mass > 0)):
            raise ValueError("mass must be finite and > 0")
        if not np.all(np.isfinite(self.data)):
            raise ValueError("data must be finite")

    def __call__(self, u):
        d = np.asarray(u, dtype=np.float64) - self.data
        return 0.5 * float(np.sum(self.mass * d * d))

    def prox(self, y, tau):
        return (np.asarray(y, dtype=np.float64) + tau * self.mass * self.data) / (
            1.0 + tau * self.mass
        )

    def proxdual(self, y, tau):
        return self.mass * (np.asarray(y, dtype=np.float64) - tau * self.data) / (self.mass + tau)

    def conjugate(self, z):
        z = np.asarray(z, dtype=np.float64)
        return float(np.sum(z * self.data) + 0.5 * np.sum(z * z / self.mass))

    def fenchel_young(self, y, q):
        # f(y) + f*(q) − <y, q> = ½ Σ m (y − w − q/m)²
        d = np.asarray(y, dtype=np.float64) - self.data - np.asarray(q) / self.mass
        return 0.5 * float(np.sum(self.mass * d * d))

    def sensitivity(self, z):
        return float(np.sum(self.mass * np.abs(z) * (np.abs(z) + np.abs(self.data))))

    def offset_magnitude(self):
        return float(np.max(np.abs(self.data), initial=0.0))

    def rescaled(self, scale_exp, alpha_exp):
        # f(s y)/α = ½ Σ (m s²/α) (y − w/s)²
        return WeightedSquare(_ldexp(self.mass, 2 * scale_exp - alpha_exp),
                              _ldexp(self.data, -scale_exp))  # fmt: skip


class SeparableSum(Functional):
    """``f(y) = Σ_i f_i(y_i)`` over the blocks ``y_i`` of a flat vector (the range of a
    :class:`Stacked` operator: pass its ``shapes``).  Every map acts block by block."""

    def __init__(self, functionals: Sequence[Functional], shapes: Sequence[Sequence[int]]):
        self.functionals = list(functionals)
        self.shapes = [tuple(int(n) for n in s) for s in shapes]
        if len(self.functionals) != len(self.shapes):
            raise ValueError(f"{len(self.functionals)} functionals for {len(self.shapes)} blocks")
        sizes = [int(np.prod(s)) for s in self.shapes]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self.nonnegative = all(f.nonnegative for f in self.functionals)
        self.barrier = any(f.barrier for f in self.functionals)

    def _split(self, y) -> list[np.ndarray]:
        y = np.asarray(y, dtype=np.float64)
        if y.shape != (int(self.offsets[-1]),):
            raise ValueError(f"expected a flat vector of length {self.offsets[-1]}, got {y.shape}")
        return [y[self.offsets[i] : self.offsets[i + 1]].reshape(s)
                for i, s in enumerate(self.shapes)]  # fmt: skip

    def _join(self, parts) -> np.ndarray:
        return np.concatenate([np.ravel(p) for p in parts])

    def __call__(self, y):
        return float(sum(f(p) for f, p in zip(self.functionals, self._split(y), strict=True)))

    def prox(self, y, tau):
        return self._join(f.prox(p, tau) for f, p in zip(self.functionals, self._split(y),
                                                         strict=True))  # fmt: skip

    def proxdual(self, y, tau):
        return self._join(f.proxdual(p, tau) for f, p in zip(self.functionals, self._split(y),
                                                             strict=True))  # fmt: skip

    def project(self, q):
        return self._join(f.project(p) for f, p in zip(self.functionals, self._split(q),
                                                       strict=True))  # fmt: skip

    def conjugate(self, q):
        return float(sum(f.conjugate(p) for f, p in zip(self.functionals, self._split(q),
                                                        strict=True)))  # fmt: skip

    def fenchel_young(self, y, q):
        return float(sum(f.fenchel_young(a, b) for f, a, b in
                         zip(self.functionals, self._split(y), self._split(q), strict=True)))  # fmt: skip

    def sensitivity(self, z):
        return float(sum(f.sensitivity(p) for f, p in zip(self.functionals, self._split(z),
                                                          strict=True)))  # fmt: skip

    def gap_terms(self, y, q):
        terms = [f.gap_terms(a, b) for f, a, b in
                 zip(self.functionals, self._split(y), self._split(q), strict=True)]  # fmt: skip
        # each total summed as the separate methods sum it (Python's sum, block order)
        return tuple(float(sum(t[k] for t in terms)) for k in range(4))

    def offset_magnitude(self):
        return max((f.offset_magnitude() for f in self.functionals), default=0.0)

    def rescaled(self, scale_exp, alpha_exp):
        return SeparableSum([f.rescaled(scale_exp, alpha_exp) for f in self.functionals],
                            self.shapes)  # fmt: skip
