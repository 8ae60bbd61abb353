"""A Dataset made from Python objects carries the same provenance as one made from a config,
and its rebuilt config reproduces the run."""

import tomllib

import numpy as np
import pytest

import davinci_fluids as dv
from davinci_fluids.io.config import parse_config

pytestmark = pytest.mark.exact

PROVENANCE = {"config", "parameters", "davinci_fluids_version", "version", "solver", "method",
              "status", "dt", "t_end", "steps_done", "events", "package"}  # fmt: skip


def test_channel_from_python_has_the_config_path_provenance():
    material = dv.DaVinciMaterial(density=1.0, normal_stress="1 + 0.5*x", friction=0.5)
    channel = dv.Channel(-1.0, 1.0, cells=120,
                         right=dv.Wall("frictional", friction=0.3, velocity="0.1*t", side="right"))  # fmt: skip
    solver = dv.ChannelGridSolver(material, dv.Forcing(gravity=2.0), channel)
    ds = dv.Simulation(solver, "1 - x**2", t_end=0.02, dt=1e-3, snapshots=3).run()
    config = parse_config(tomllib.loads(ds.attrs["config"]))
    again = dv.run(config)
    # dv.run adds the summary; a Simulation's Dataset gets the same one from its config
    assert PROVENANCE <= set(ds.attrs) and set(ds.attrs) | {"summary"} == set(again.attrs)
    assert ds.davinci.summary == again.davinci.summary
    np.testing.assert_array_equal(ds.velocity.values, again.velocity.values)
    assert ds.attrs["parameters"] == again.attrs["parameters"]
    assert ds.attrs["solver"] == again.attrs["solver"] and ds.attrs["cells"] == 120


def test_duct_from_python_has_the_config_path_provenance():
    material = dv.DaVinciMaterial(1.0, 1.0, 0.3, coordinates=("x", "y"))
    duct = dv.Duct.disk(0.5, (16, 16), wall=dv.Wall("frictional", 0.2, side="duct"))
    solver = dv.DuctSolver(material, dv.Forcing(1.0, coordinates=("x", "y")), duct,
                           tolerance=1e-7)  # fmt: skip
    ds = dv.Simulation(solver, "1 - 4*(x**2 + y**2)", t_end=0.01, dt=5e-3, snapshots=2).run()
    again = dv.run(parse_config(tomllib.loads(ds.attrs["config"])))
    assert PROVENANCE <= set(ds.attrs) and set(ds.attrs) | {"summary"} == set(again.attrs)
    assert ds.davinci.summary == again.davinci.summary
    assert ds.attrs["tolerance"] == 1e-7 and ds.attrs["shape"] == "disk"
    np.testing.assert_array_equal(ds.velocity.values, again.velocity.values)


def test_a_callable_profile_is_named_not_lost():
    solver = dv.ChannelGridSolver(dv.DaVinciMaterial(), dv.Forcing(), dv.Channel(cells=20))
    ds = dv.Simulation(solver, lambda x: 1 - x**2, t_end=0.01, dt=0.01, snapshots=2).run()
    assert "given from Python" in ds.attrs["config"]
