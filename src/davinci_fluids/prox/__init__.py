"""Weighted total-variation proximal solvers.

These know nothing about granular physics: they solve weighted TV (fused-lasso) problems
exactly.  :func:`tv1d` is the channel solver's implicit step and a first-class tool on its own;
:func:`tv2d` is the duct's implicit step (2D, stopped on a certified duality gap).
"""

from davinci_fluids.prox.tv1d import tv1d
from davinci_fluids.prox.tv2d import TV2DInfo, tv2d

__all__ = ["TV2DInfo", "tv1d", "tv2d"]
