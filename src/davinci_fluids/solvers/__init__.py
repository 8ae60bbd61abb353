"""Solvers: the channel grid solver (exact implicit TV steps) and front tracking."""

from davinci_fluids.solvers.channel_grid import ChannelGridSolver, StepResult

__all__ = ["ChannelGridSolver", "StepResult"]
