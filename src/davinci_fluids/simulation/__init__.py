"""Time loop, schedules, checkpoints, trackers and the one Dataset assembler.

Importing this package registers the plug diagnostics (:mod:`.plug_trackers`); the loop
itself (:mod:`.simulation`) imports no concrete solver and no concrete diagnostic.
"""

from davinci_fluids.simulation import plane_trackers as _plane_trackers  # noqa: F401 (registers)
from davinci_fluids.simulation import plug_trackers as _plug_trackers  # noqa: F401 (registers)
from davinci_fluids.simulation.front_tracking import FrontTrackingSimulation
from davinci_fluids.simulation.schedules import (
    AtSnapshots,
    EveryStep,
    IterationInterval,
    TimeInterval,
)
from davinci_fluids.simulation.simulation import Simulation, register_diagnostic
from davinci_fluids.simulation.trackers import Contribution, StepContext, Tracker

__all__ = [
    "AtSnapshots",
    "Contribution",
    "EveryStep",
    "FrontTrackingSimulation",
    "IterationInterval",
    "Simulation",
    "StepContext",
    "TimeInterval",
    "Tracker",
    "register_diagnostic",
]
