"""Time loop, schedules, checkpoints and result assembly."""

from davinci_fluids.simulation.front_tracking import FrontTrackingSimulation
from davinci_fluids.simulation.simulation import Simulation

__all__ = ["FrontTrackingSimulation", "Simulation"]
