"""The command line on the plane (``[geometry] kind = "plane"``): the examples end to end on small
grids, bad input refused before anything is written, resume, and the config round trip."""

import csv
import json
import signal
import tomllib
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from cli_helpers import davinci, write

import davinci_fluids.api  # noqa: F401  (registers the kinds, the plane among them)
from davinci_fluids.analysis.plug_table import plug_table
from davinci_fluids.cli import main
from davinci_fluids.errors import ConfigError
from davinci_fluids.io.config import (
    CONFIG_SCHEMAS,
    Config,
    config_to_toml,
    load_config,
    parse_config,
)
from davinci_fluids.io.plane_config import PlaneConfig, PlaneGeometry
from davinci_fluids.io.registry import Kind, register_kind, unregister_kind

pytestmark = pytest.mark.regression

EXAMPLES = Path(__file__).parents[2] / "examples"
#: each example on a smaller grid and a shorter run, so that it runs in a few seconds
SMALL_EXAMPLES = {
    "plane_maximum": {"cells = [20, 20]": "cells = [12, 12]", "t_end = 0.04": "t_end = 0.02",
                      "snapshots = 5": "snapshots = 3"},
    "plane_settling": {"cells = [16, 16]": "cells = [10, 10]", "t_end = 0.05": "t_end = 0.02"},
    "plane_shear": {"cells = [8, 32]": "cells = [4, 16]", "t_end = 0.1": "t_end = 0.04",
                    "snapshots = 5": "snapshots = 3"},
}  # fmt: skip
#: the variables result.nc of a plane run holds
FIELDS = ("density", "velocity_x", "velocity_y", "pressure", "psi", "plug_id")
SERIES = ("mass", "momentum_x", "momentum_y", "kinetic_energy", "stored_energy",
          "potential_energy", "friction_dissipation", "numerical_dissipation", "work_walls",
          "work_body_force")  # fmt: skip
STEP_LOG = ("step_time", "step_gap", "step_iterations", "step_residual", "step_substeps",
            "step_smallest_substep")  # fmt: skip
#: the columns of plugs.csv, in this order
PLUG_COLUMNS = ["time", "plug_id", "cells", "area", "mass", "centroid_x", "centroid_y",
                "velocity_x", "velocity_y", "angular_velocity", "normal_force_x",
                "normal_force_y", "friction_force_x", "friction_force_y", "acceleration_x",
                "acceleration_y", "touches_wall"]  # fmt: skip


def _small(name: str) -> str:
    text = (EXAMPLES / f"{name}.toml").read_text()
    for old, new in SMALL_EXAMPLES[name].items():
        assert old in text, (name, old)
        text = text.replace(old, new)
    return text


@pytest.mark.parametrize("name", sorted(SMALL_EXAMPLES))
def test_example_validates(name):
    res = davinci("validate", str(EXAMPLES / f"{name}.toml"))
    assert res.returncode == 0, res.stderr
    assert "valid (plane " in res.stdout and "method grid" in res.stdout


# slow tier: tests/cli/test_examples.py runs every example through the CLI by default; this
# one checks every output variable and column as well (about 30 s for the three)
@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SMALL_EXAMPLES))
def test_example_runs_end_to_end_on_a_small_grid(tmp_path, name):
    cfg = write(tmp_path, _small(name))
    out = tmp_path / "out"
    res = davinci("run", str(cfg), "--out", str(out), timeout=300)
    assert res.returncode == 0, res.stderr
    assert "plane run to t =" in res.stdout and "mass drift" in res.stdout
    for product in ("result.nc", "plugs.csv", "summary.json", "plane_maps.png",
                    "plane_budgets.png", "config.toml", "manifest.json"):  # fmt: skip
        assert (out / product).stat().st_size > 0, product
    assert not (out / "checkpoint.npz").exists()
    config = load_config(cfg)
    nx, ny = config.geometry.cells
    with xr.open_dataset(out / "result.nc", engine="h5netcdf") as ds:
        assert ds.attrs["method"] == "plane" and ds.attrs["status"] == "complete"
        for var in FIELDS:
            assert ds[var].dims == ("time", "x", "y"), var
        assert ds.density.shape == (ds.sizes["time"], nx, ny)
        for var in SERIES:
            assert ds[var].dims == ("time",), var
        for var in STEP_LOG:
            assert ds[var].dims == ("step",), var
        for column in PLUG_COLUMNS:
            if column not in ("time", "plug_id"):  # the key: the coordinates time and plug
                assert ds[f"plug_{column}"].dims == ("time", "plug"), column
        for attr in ("events", "closure", "tolerance", "cfl", "config", "status"):
            assert attr in ds.attrs, attr
        assert np.all(np.isfinite(ds.density.values)) and np.all(ds.density.values >= 0)
        assert np.all(ds.density.values < config.material.max_density)
        assert np.all(ds.plug_id.values >= -1)
        mass = ds.mass.values
        drift = float(np.max(np.abs(mass - mass[0])) / mass[0])
        sizes = len(plug_table(ds)["time"])
    assert drift < 1e-12  # closed and periodic boxes keep their mass
    assert parse_config(tomllib.loads(ds.attrs["config"])) == config
    with (out / "plugs.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0][: len(PLUG_COLUMNS)] == PLUG_COLUMNS
    assert len(rows) - 1 == sizes
    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == "plane" and summary["status"] == "complete"
    assert summary["closure"] == config.material.closure
    assert summary["steps"] > 0 and summary["max_step_gap"] is not None
    assert summary["mass_drift"] == pytest.approx(drift, abs=1e-15)
    assert summary["max_numerical_dissipation_negativity"] >= 0
    for plug in summary["plugs"]:
        assert set(plug) >= {"plug_id", "first_time", "last_time", "max_area", "touched_wall"}
        assert plug["first_time"] <= plug["last_time"]


def test_the_figures_draw_into_given_axes(tmp_path):
    from matplotlib.figure import Figure

    from davinci_fluids.api import run
    from davinci_fluids.plotting import figure_files, plot_plane_budgets, plot_plane_maps

    config = parse_config(tomllib.loads(_small("plane_shear")))
    ds = run(config)
    assert set(figure_files(ds, [])) == {"plane_maps.png", "plane_budgets.png"}
    fig = Figure()
    axes = fig.subplots(2, 2)
    assert plot_plane_maps(ds, ax=axes) is fig
    fig = Figure()
    axes = fig.subplots(1, 3)
    assert plot_plane_budgets(ds, tmp_path / "b.png", ax=axes) is fig
    assert (tmp_path / "b.png").stat().st_size > 0


# --- bad input --------------------------------------------------------------------------------
BASE = """
[geometry]
kind = "plane"
cells = [8, 8]
[material]
density = 1.0
max_density = 2.0
[material.pressure]
law = "power"
scale = 1.0
exponent = 2.0
[forcing]
gravity = [0.0, -1.0]
[walls]
type = "free_slip"
[initial]
velocity = ["0", "0"]
[run]
t_end = 0.02
dt = 0.01
snapshots = 2
"""

BAD = {
    "density at max_density": (("density = 1.0", "density = 2.0"), "material.density"),
    "density above max_density": (("density = 1.0", 'density = "1.5 + x"'), "material.density"),
    "negative density": (("density = 1.0", 'density = "x - 0.5"'), "material.density"),
    "max_density zero": (("max_density = 2.0", "max_density = 0.0"), "material.max_density"),
    "max_density negative": (("max_density = 2.0", "max_density = -1"), "material.max_density"),
    "pressure not increasing": (
        ('law = "power"\nscale = 1.0\nexponent = 2.0', 'law = "expression"\nexpression = "2 - rho"'),
        "material.pressure.expression",
    ),
    "pressure bounded": (
        ('law = "power"\nscale = 1.0\nexponent = 2.0', 'law = "expression"\nexpression = "rho"'),
        "material.pressure.expression",
    ),
    "gravity a number": (("gravity = [0.0, -1.0]", "gravity = -9.81"), "forcing.gravity"),
    "gravity a 3-vector": (("gravity = [0.0, -1.0]", "gravity = [0, -1, 0]"), "forcing.gravity"),
    "gravity an expression": (("gravity = [0.0, -1.0]", 'gravity = [0, "x"]'), "forcing.gravity"),
    "body force one expression": (
        ("gravity = [0.0, -1.0]", 'gravity = [0.0, -1.0]\nbody_force = "x"'), "forcing.body_force"
    ),
    "body force a 3-vector": (
        ("gravity = [0.0, -1.0]", 'gravity = [0.0, -1.0]\nbody_force = ["x", "y", "t"]'),
        "forcing.body_force",
    ),
    "body force unknown name": (
        ("gravity = [0.0, -1.0]", 'gravity = [0.0, -1.0]\nbody_force = ["z", "0"]'),
        "forcing.body_force[0]",
    ),
    "unknown closure": (("density = 1.0", 'density = 1.0\nclosure = "mu_of_I"'), "material.closure"),
    "unknown law": (('law = "power"', 'law = "cubic"'), "material.pressure.law"),
    "law without its key": (
        ('law = "power"\nscale = 1.0\nexponent = 2.0', 'law = "log"\nscale = 1.0\nexponent = 2.0'),
        "material.pressure.exponent",
    ),
    "cells a number": (("cells = [8, 8]", "cells = 8"), "geometry.cells"),
    "cells three numbers": (("cells = [8, 8]", "cells = [8, 8, 8]"), "geometry.cells"),
    "cells too few": (("cells = [8, 8]", "cells = [8, 2]"), "geometry.cells"),
    "periodic on one side": (
        ('type = "free_slip"', '[walls.left]\ntype = "periodic"\n[walls.right]\ntype = "free_slip"'),
        "walls.right.type",
    ),
    "both wall styles": (('type = "free_slip"', 'type = "free_slip"\n[walls.top]\n'), "walls"),
    "unknown wall type": (('type = "free_slip"', 'type = "free"'), "walls.type"),
    "wall velocity blows up": (
        ('type = "free_slip"', 'type = "frictional"\nfriction = 0.5\nvelocity = "1/(t - 0.02)"'),
        "walls.velocity",
    ),
    "initial velocity one component": (('velocity = ["0", "0"]', 'velocity = "0"'), "initial.velocity"),
    "initial velocity bad name": (('velocity = ["0", "0"]', 'velocity = ["0", "r"]'), "initial.velocity[1]"),
    "fronts": (("dt = 0.01", 'dt = 0.01\nmethod = "fronts"'), "run.method"),
    "cfl above one half": (("dt = 0.01", "dt = 0.01\ncfl = 0.8"), "run.cfl"),
    "transport order three": (("dt = 0.01", "dt = 0.01\norder = 3"), "run.order"),
    "a channel key": (("density = 1.0", "density = 1.0\nnormal_stress = 1.0"), "material.normal_stress"),
    "a duct key": (("cells = [8, 8]", "cells = [8, 8]\nshape = 'disk'"), "geometry.shape"),
}  # fmt: skip


def test_the_base_of_the_bad_inputs_is_valid(tmp_path, capsys):
    assert main(["validate", str(write(tmp_path, BASE))]) == 0


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_is_refused_before_anything_is_written(tmp_path, capsys, case):
    (old, new), key = BAD[case]
    assert old in BASE, case
    cfg = write(tmp_path, BASE.replace(old, new, 1))
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"davinci: error: {key}: "), err
    assert not out.exists()
    assert main(["validate", str(cfg)]) == 2
    assert capsys.readouterr().err == err


# --- resume and round trip --------------------------------------------------------------------
def test_resume_of_an_interrupted_run_is_bitwise(tmp_path, monkeypatch, capsys):
    from davinci_fluids.simulation.simulation import Simulation

    text = _small("plane_maximum").replace("snapshots = 3", "snapshots = 3\ncheckpoint_every = 1")
    text = text.replace('dir = "davinci-out-plane-maximum"', "figures = false")
    cfg = write(tmp_path, text)
    full, part = tmp_path / "full", tmp_path / "part"
    assert main(["run", str(cfg), "--out", str(full), "--quiet"]) == 0

    step, taken = Simulation._step, []

    def step_then_interrupt(self, state, bar):
        step(self, state, bar)
        taken.append(state.steps_done)
        if len(taken) == 1:  # Ctrl-C during the run, inside the first interval
            signal.raise_signal(signal.SIGINT)

    monkeypatch.setattr(Simulation, "_step", step_then_interrupt)
    assert main(["run", str(cfg), "--out", str(part), "--quiet"]) == 130
    assert "--resume" in capsys.readouterr().err
    assert taken == [1] and (part / "checkpoint.npz").exists()
    monkeypatch.setattr(Simulation, "_step", step)
    assert main(["run", "--resume", str(part), "--quiet"]) == 0
    with (
        xr.open_dataset(full / "result.nc", engine="h5netcdf") as a,
        xr.open_dataset(part / "result.nc", engine="h5netcdf") as b,
    ):
        assert b.attrs["status"] == "complete"
        for name in a.variables:
            np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    assert (full / "plugs.csv").read_text() == (part / "plugs.csv").read_text()


@pytest.mark.parametrize("name", sorted(SMALL_EXAMPLES))
def test_an_example_round_trips_through_config_to_toml(name):
    config = load_config(EXAMPLES / f"{name}.toml")
    assert isinstance(config, PlaneConfig)
    again = parse_config(tomllib.loads(config_to_toml(config)))
    assert again == config and config_to_toml(again) == config_to_toml(config)


def test_a_full_plane_config_round_trips_and_keeps_its_defaults():
    data = tomllib.loads(BASE)
    data["walls"] = {"left": {"type": "periodic"}, "right": {"type": "periodic"},
                     "top": {"type": "frictional", "friction": 0.3, "velocity": "sin(t)"}}  # fmt: skip
    data["forcing"]["body_force"] = ["x*t", 0]
    data["material"]["background_stress"] = [[1.0, 0.5], [0.5, 2.0]]
    data["run"]["snapshots"] = [0.005, 0.01]
    config = parse_config(data)
    assert parse_config(tomllib.loads(config_to_toml(config))) == config
    assert config.walls.resolved()["bottom"].type == "free_slip"
    defaults = parse_config({"geometry": {"kind": "plane"}})
    assert defaults.geometry.cells == (64, 64) and defaults.geometry.x == (0.0, 1.0)
    assert defaults.material.max_density == 2.0 and defaults.material.friction == 0.5
    assert defaults.material.closure == "strain_rate"
    assert (defaults.material.pressure.law, defaults.material.pressure.scale,
            defaults.material.pressure.exponent) == ("power", 1.0, 1.0)  # fmt: skip
    assert defaults.forcing.gravity == (0.0, 0.0) and defaults.forcing.body_force is None
    assert defaults.initial.resolved() == ["0", "0"]
    assert (defaults.run.cfl, defaults.run.tolerance, defaults.run.method) == (0.4, 1e-6, "grid")
    assert defaults.run.order == 2
    assert parse_config(tomllib.loads(config_to_toml(defaults))) == defaults


def test_a_kinds_config_schema_is_registered_and_removed():
    assert CONFIG_SCHEMAS["plane"] is PlaneConfig
    assert type(parse_config({})) is Config  # the other kinds keep the common schema

    class OtherGeometry(PlaneGeometry):
        kind: str = "plane_copy"

    with pytest.raises(ValueError, match="subclass of io.config.Config"):
        register_kind(Kind("plane_copy", OtherGeometry, lambda c: None, ["0", "0"],
                           config_schema=dict))  # fmt: skip
    assert "plane_copy" not in CONFIG_SCHEMAS
    register_kind(Kind("plane_copy", OtherGeometry, lambda c: None, ["0", "0"],
                       config_schema=PlaneConfig))  # fmt: skip
    try:
        assert CONFIG_SCHEMAS["plane_copy"] is PlaneConfig
    finally:
        unregister_kind("plane_copy")
    assert "plane_copy" not in CONFIG_SCHEMAS
    with pytest.raises(ConfigError, match="geometry.kind"):
        parse_config({"geometry": {"kind": "plane_copy"}})
