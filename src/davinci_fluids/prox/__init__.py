"""Weighted total-variation proximal solvers.

These know nothing about granular physics: they solve weighted TV (fused-lasso) problems
exactly.  :func:`tv1d` is the channel solver's implicit step and a first-class tool on its own.
"""

from davinci_fluids.prox.tv1d import tv1d

__all__ = ["tv1d"]
