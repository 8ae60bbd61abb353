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
- from a config: :func:`build_simulation`, :func:`run`; many runs of one config on Dask:
  :func:`sweep` (:mod:`davinci_fluids.studies`); new config kinds through
  :func:`register_kind` (docs/developer.md);
- :mod:`davinci_fluids.prox` (:func:`~davinci_fluids.prox.tv1d`,
  :func:`~davinci_fluids.prox.tv2d`), :mod:`davinci_fluids.analytic` (closed forms) and
  :mod:`davinci_fluids.plotting` (figures from a Dataset).

Names are imported on first use (PEP 562), so that ``import davinci_fluids.cli`` is instant:
the command line then loads NumPy, numba and xarray inside its error boundary, where a Ctrl-C
is one line and exit code 130, not a traceback.
"""

import importlib
import sys

from davinci_fluids._version import __version__

if "xarray" in sys.modules:  # xarray is loaded already: ds.davinci costs nothing more
    importlib.import_module("davinci_fluids.accessor")

#: public name -> module that defines it
_SOURCES = {
    "Built": "davinci_fluids.io.registry",
    "CartesianGrid": "davinci_fluids.grids",
    "Certificate": "davinci_fluids.solvers",
    "Channel": "davinci_fluids.domains",
    "ChannelGridSolver": "davinci_fluids.solvers",
    "ConfigError": "davinci_fluids.errors",
    "DaVinciMaterial": "davinci_fluids.model",
    "DavinciError": "davinci_fluids.errors",
    "Duct": "davinci_fluids.domains",
    "DuctSolver": "davinci_fluids.solvers",
    "FieldSpec": "davinci_fluids.fields",
    "Forcing": "davinci_fluids.model",
    "FrontTrackingSimulation": "davinci_fluids.simulation",
    "Grid": "davinci_fluids.grids",
    "IterationInterval": "davinci_fluids.simulation",
    "Kind": "davinci_fluids.io.registry",
    "PlaneForcing": "davinci_fluids.model.plane",
    "PlaneMaterial": "davinci_fluids.model.plane",
    "PlaneSolver": "davinci_fluids.solvers.plane",
    "PlaneWalls": "davinci_fluids.model.plane",
    "make_equation_of_state": "davinci_fluids.model.pressure",
    "plane_grid": "davinci_fluids.solvers.plane",
    "Profile": "davinci_fluids.model",
    "RadialGrid": "davinci_fluids.grids",
    "Simulation": "davinci_fluids.simulation",
    "SimulationError": "davinci_fluids.errors",
    "SplitStepper": "davinci_fluids.solvers",
    "State": "davinci_fluids.fields",
    "Stepper": "davinci_fluids.solvers",
    "Term": "davinci_fluids.solvers",
    "TimeInterval": "davinci_fluids.simulation",
    "Tracker": "davinci_fluids.simulation",
    "Wall": "davinci_fluids.model",
    "build_simulation": "davinci_fluids.api",
    "register_diagnostic": "davinci_fluids.simulation",
    "register_kind": "davinci_fluids.io.registry",
    "run": "davinci_fluids.api",
    "sweep": "davinci_fluids.studies",
}
_SUBMODULES = ("analytic", "plotting", "prox")
#: public names that return run Datasets: taking one registers the ``ds.davinci`` accessor
_MAKE_DATASETS = {"FrontTrackingSimulation", "Simulation", "build_simulation", "run", "sweep"}


def __getattr__(name: str):
    if name in _SUBMODULES:
        module = importlib.import_module(f"davinci_fluids.{name}")
    elif name in _SOURCES:
        # the api registers the built-in config kinds: load it with anything from the registry
        if _SOURCES[name] == "davinci_fluids.io.registry":
            importlib.import_module("davinci_fluids.api")
        if name in _MAKE_DATASETS:  # their Datasets have ds.davinci (loads xarray)
            importlib.import_module("davinci_fluids.accessor")
        module = getattr(importlib.import_module(_SOURCES[name]), name)
    else:
        raise AttributeError(f"module 'davinci_fluids' has no attribute {name!r}")
    globals()[name] = module
    return module


def __dir__() -> list[str]:
    return sorted(__all__)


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
    "PlaneForcing",
    "PlaneMaterial",
    "PlaneSolver",
    "PlaneWalls",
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
    "make_equation_of_state",
    "plane_grid",
    "plotting",
    "prox",
    "register_diagnostic",
    "register_kind",
    "run",
    "sweep",
]
