"""The public names of the package at the start of the restructuring (commit a370988) keep
working, with the new ones beside them; the old module paths still import."""

import importlib

import pytest

import davinci_fluids as dv

pytestmark = pytest.mark.exact

#: ``davinci_fluids.__all__`` and ``davinci_fluids.prox.__all__`` at commit a370988
BEFORE = {
    "davinci_fluids": ["Channel", "ChannelGridSolver", "ConfigError", "DaVinciMaterial",
                       "DavinciError", "Forcing", "FrontTrackingSimulation", "Profile",
                       "Simulation", "SimulationError", "Wall", "__version__", "analytic",
                       "build_simulation", "prox", "run"],
    "davinci_fluids.prox": ["TV2DInfo", "tv1d", "tv2d"],
}  # fmt: skip
#: names the issue asked to add to the public API
ADDED = ["Duct", "DuctSolver", "Grid", "CartesianGrid", "RadialGrid", "Stepper", "Tracker"]
#: module paths that code written against a370988 imports
OLD_PATHS = {
    "davinci_fluids.geometry": ["Channel", "Wall"],
    "davinci_fluids.geometry.channel": ["Channel", "Wall"],
    "davinci_fluids.geometry.duct": ["Duct", "load_mask"],
    "davinci_fluids.solvers": ["ChannelGridSolver", "StepResult"],
    "davinci_fluids.solvers.duct": ["DuctSolver", "DuctStepResult"],
    "davinci_fluids.solvers.fronts": ["solve_fronts", "check_supported"],
    "davinci_fluids.simulation": ["Simulation", "FrontTrackingSimulation"],
    "davinci_fluids.plotting.channel": ["plot_profiles", "plot_growth"],
    "davinci_fluids.plotting.duct": ["plot_velocity_maps", "plot_plug_growth_2d"],
    "davinci_fluids.api": ["build_simulation", "build_model", "run", "summarize"],
    "davinci_fluids.io.config": ["Config", "load_config", "parse_config", "config_to_toml"],
    "davinci_fluids.analysis.budgets": ["BUDGET_VARIABLES", "Budget", "energy_residual"],
}


@pytest.mark.parametrize("module", sorted(BEFORE))
def test_every_earlier_public_name_is_still_public(module):
    mod = importlib.import_module(module)
    assert set(BEFORE[module]) <= set(mod.__all__)
    for name in mod.__all__:
        assert hasattr(mod, name), name


def test_the_new_names_are_public():
    assert set(ADDED) <= set(dv.__all__)


@pytest.mark.parametrize("module", sorted(OLD_PATHS))
def test_old_module_paths_import(module):
    mod = importlib.import_module(module)
    for name in OLD_PATHS[module]:
        assert hasattr(mod, name), (module, name)
