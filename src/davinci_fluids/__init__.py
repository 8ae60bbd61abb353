"""davinci-fluids: exact plug-flow simulation of da Vinci fluids.

The public API (stable names):

- model: :class:`DaVinciMaterial`, :class:`Forcing`, :class:`Profile`;
- geometry: :class:`Channel`, :class:`Wall`;
- solvers: :class:`ChannelGridSolver` (exact implicit steps) and
  :class:`FrontTrackingSimulation` (the paper's front tracking);
- time loop: :class:`Simulation`;
- from a config: :func:`build_simulation`, :func:`run`;
- :mod:`davinci_fluids.prox` (:func:`~davinci_fluids.prox.tv1d`) and
  :mod:`davinci_fluids.analytic` (closed forms).
"""

from davinci_fluids import analytic, prox
from davinci_fluids._version import __version__
from davinci_fluids.api import build_simulation, run
from davinci_fluids.errors import ConfigError, DavinciError, SimulationError
from davinci_fluids.geometry import Channel, Wall
from davinci_fluids.model import DaVinciMaterial, Forcing, Profile
from davinci_fluids.simulation import FrontTrackingSimulation, Simulation
from davinci_fluids.solvers import ChannelGridSolver

__all__ = [
    "Channel",
    "ChannelGridSolver",
    "ConfigError",
    "DaVinciMaterial",
    "DavinciError",
    "Forcing",
    "FrontTrackingSimulation",
    "Profile",
    "Simulation",
    "SimulationError",
    "Wall",
    "__version__",
    "analytic",
    "build_simulation",
    "prox",
    "run",
]
