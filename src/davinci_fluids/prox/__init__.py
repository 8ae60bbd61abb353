"""Weighted total-variation proximal solvers, and the operator objects of non-smooth steps.

These know nothing about granular physics: they solve weighted TV (fused-lasso) problems.
:func:`tv1d` is the channel solver's exact implicit step and a first-class tool on its own;
:func:`tv2d` is the duct's implicit step (2D, stopped on a certified duality gap).  For
problems on vector and tensor fields (the plane's friction step is a group norm of the
symmetric gradient), :mod:`davinci_fluids.prox.operators` has linear maps with their adjoints
(:class:`ForwardDifference`, :class:`SymmetricGradient`, :class:`WallTrace`) and functionals
with their proximal maps (:class:`GroupNorm`, :class:`WallTerm`, :class:`WeightedSquare`), and
:func:`solve_certified` is the certified primal–dual driver on them.
"""

from davinci_fluids.prox.operators import (
    ForwardDifference,
    Functional,
    GroupNorm,
    LinearOperator,
    MatrixOperator,
    SeparableSum,
    Stacked,
    SymmetricGradient,
    WallTerm,
    WallTrace,
    WeightedSquare,
    rigid_motion_basis,
)
from davinci_fluids.prox.primal_dual import CertifiedResult, duality_gap, solve_certified
from davinci_fluids.prox.tv1d import tv1d
from davinci_fluids.prox.tv2d import TV2DInfo, tv2d

__all__ = [
    "CertifiedResult",
    "ForwardDifference",
    "Functional",
    "GroupNorm",
    "LinearOperator",
    "MatrixOperator",
    "SeparableSum",
    "Stacked",
    "SymmetricGradient",
    "TV2DInfo",
    "WallTerm",
    "WallTrace",
    "WeightedSquare",
    "duality_gap",
    "rigid_motion_basis",
    "solve_certified",
    "tv1d",
    "tv2d",
]
