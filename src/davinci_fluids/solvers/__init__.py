"""Steppers: the :class:`Stepper` protocol, splitting, and the concrete solvers (the channel
and pipe's exact implicit TV steps, the duct's certified 2D steps, front tracking)."""

from davinci_fluids.solvers.base import (
    Certificate,
    SplitReport,
    SplitStepper,
    Stepper,
    StepReport,
    Term,
)
from davinci_fluids.solvers.channel_grid import ChannelGridSolver, StepResult
from davinci_fluids.solvers.duct import DuctSolver, DuctStepResult

__all__ = [
    "Certificate",
    "ChannelGridSolver",
    "DuctSolver",
    "DuctStepResult",
    "SplitReport",
    "SplitStepper",
    "StepReport",
    "StepResult",
    "Stepper",
    "Term",
]
