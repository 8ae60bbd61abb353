"""davinci-fluids: exact plug-flow simulation of da Vinci fluids.

The public API (stable names):

- grids: :class:`CartesianGrid`, :class:`RadialGrid` (one :class:`Grid` notion for any
  dimension);
- model: :class:`DaVinciMaterial`, :class:`Forcing`, :class:`Profile`, :class:`Wall`;
- domains: :class:`Channel`, :class:`Duct` (a grid with its walls);
- steppers: :class:`ChannelGridSolver` (exact implicit steps, channel and pipe),
  :class:`DuctSolver` (certified 2D steps), :class:`SplitStepper`, and the
  :class:`Stepper` protocol a new model implements; :class:`FrontTrackingSimulation` (the
  paper's front tracking);
- time loop: :class:`Simulation` with :class:`Tracker` diagnostics and schedules;
- from a config: :func:`build_simulation`, :func:`run`; new config kinds through
  :func:`register_kind` (docs/developer.md);
- :mod:`davinci_fluids.prox` (:func:`~davinci_fluids.prox.tv1d`,
  :func:`~davinci_fluids.prox.tv2d`), :mod:`davinci_fluids.analytic` (closed forms) and
  :mod:`davinci_fluids.plotting` (figures from a Dataset).
"""

from davinci_fluids import analytic, plotting, prox
from davinci_fluids._version import __version__
from davinci_fluids.api import build_simulation, run
from davinci_fluids.domains import Channel, Duct
from davinci_fluids.errors import ConfigError, DavinciError, SimulationError
from davinci_fluids.fields import FieldSpec, State
from davinci_fluids.grids import CartesianGrid, Grid, RadialGrid
from davinci_fluids.io.registry import Built, Kind, register_kind
from davinci_fluids.model import DaVinciMaterial, Forcing, Profile, Wall
from davinci_fluids.simulation import (
    FrontTrackingSimulation,
    IterationInterval,
    Simulation,
    TimeInterval,
    Tracker,
    register_diagnostic,
)
from davinci_fluids.solvers import (
    Certificate,
    ChannelGridSolver,
    DuctSolver,
    SplitStepper,
    Stepper,
    Term,
)

__all__ = [
    "Built",
    "CartesianGrid",
    "Certificate",
    "Channel",
    "ChannelGridSolver",
    "ConfigError",
    "DaVinciMaterial",
    "DavinciError",
    "Duct",
    "DuctSolver",
    "FieldSpec",
    "Forcing",
    "FrontTrackingSimulation",
    "Grid",
    "IterationInterval",
    "Kind",
    "Profile",
    "RadialGrid",
    "Simulation",
    "SimulationError",
    "SplitStepper",
    "State",
    "Stepper",
    "Term",
    "TimeInterval",
    "Tracker",
    "Wall",
    "__version__",
    "analytic",
    "build_simulation",
    "plotting",
    "prox",
    "register_diagnostic",
    "register_kind",
    "run",
]
