"""``[geometry] kind = "pipe"``: the round pipe's exact radial solver from a config file."""

import csv
import json
import tomllib

import numpy as np
import pytest
import xarray as xr
from cli_helpers import davinci, write

import davinci_fluids as dv
from davinci_fluids import analytic
from davinci_fluids.api import build_simulation, summarize
from davinci_fluids.errors import ConfigError
from davinci_fluids.io.config import parse_config

pytestmark = pytest.mark.exact

PIPE = """
[material]
density = 1.0
friction = 0.5
normal_stress = 1.0
[forcing]
gravity = 9.81
[geometry]
kind = "pipe"
radius = 1.0
cells = 500
[initial]
velocity = "1 - 0.5*r**2/0.25"
[run]
t_end = 0.05
dt = 2.5e-4
snapshots = 11
"""


def test_pipe_run_end_to_end_and_the_axisymmetric_law(tmp_path):
    """The CLI run writes every output; the axis plug's fit in summary.json is the derived
    law R³ = 2γp x₀² t/(ρα), not the channel's (4/3 smaller in R³)."""
    cfg = write(tmp_path, PIPE + '[walls]\ntype = "frictional"\nfriction = 0.5\n')
    out = tmp_path / "out"
    res = davinci("run", str(cfg), "--out", str(out))
    assert res.returncode == 0, res.stderr
    for name in ("result.nc", "plugs.csv", "summary.json", "profiles.png", "plug_growth.png"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["geometry"] == "pipe"
    axis = [p for p in summary["plugs"] if p["kind"] == "axis"]
    assert len(axis) == 1
    fit = axis[0]
    kw = dict(friction=0.5, normal_stress=1.0, density=1.0, alpha=0.5, x0=0.5)
    exact = analytic.paraboloid_plug_radius(1.0, **kw)  # the prefactor (t = 1)
    assert fit["analytic_prefactor"] == pytest.approx(exact, rel=1e-6)
    assert fit["fit_exponent"] == pytest.approx(1 / 3, abs=1e-3)  # 0.33328 seen
    assert fit["fit_prefactor"] == pytest.approx(exact, rel=1e-3)  # 1.4e-4 seen
    with xr.open_dataset(out / "result.nc", engine="h5netcdf") as ds:
        assert ds.attrs["geometry"].startswith("pipe")
        assert ds.plug_mass.attrs["units"] == "kg m-1"
        # the axis plug is not a wall plug; the layer dragged at the wall is not a plug at all
        on_axis = ds.plug_left.values <= 1e-12
        assert np.all(ds.plug_at_wall.values[on_axis] == 0)
        dp = ds.momentum - ds.momentum[0] - ds.impulse_forcing - ds.impulse_walls
        assert float(np.max(np.abs(dp))) < 1e-10 * float(np.max(np.abs(ds.momentum)))
    rows = list(csv.DictReader((out / "plugs.csv").open()))
    assert rows and {"left", "right", "velocity", "at_wall"} <= set(rows[0])
    res = davinci("validate", str(cfg))
    assert res.returncode == 0 and "pipe of radius 1, 500 radial cells" in res.stdout


def test_pipe_config_equals_the_python_radial_solver():
    """The config path builds exactly the Python API's ``geometry="axisymmetric"`` solver."""
    config = parse_config(_toml(PIPE))
    ds = build_simulation(config, progress=False).run()
    material = dv.DaVinciMaterial(1.0, 1.0, 0.5)
    channel = dv.Channel(0.0, 1.0, 500)
    solver = dv.ChannelGridSolver(material, dv.Forcing(9.81), channel, geometry="axisymmetric")
    ref = dv.Simulation(solver, "1 - 0.5*x**2/0.25", t_end=0.05, dt=2.5e-4, snapshots=11,
                        progress=False).run()  # fmt: skip
    np.testing.assert_array_equal(ds.velocity.values, ref.velocity.values)
    assert summarize(ds, config)["plugs"][0]["kind"] == "axis"


def _toml(text):
    return tomllib.loads(text)


@pytest.mark.parametrize(
    ("edit", "key", "message"),
    [
        (("radius = 1.0\n", ""), "geometry.radius", "required for kind = 'pipe'"),
        (("cells = 500", "cells = [10, 10]"), "geometry.cells", "one integer >= 3"),
        (("radius = 1.0", 'radius = 1.0\nshape = "disk"'), "geometry.shape", "not used by"),
        (("radius = 1.0", "radius = 1.0\nx = [0.0, 1.0]"), "geometry.x", "not used by"),
        (("[run]", "[run]\ntolerance = 1e-8"), "run.tolerance", "only for geometry.kind"),
        (("[run]", '[run]\nmethod = "fronts"'), "run.method", "method = 'grid' only"),
        (("[run]", "[walls.left]\n[run]"), "walls", "one wall, at r = radius"),
        (("density = 1.0", 'density = "1 + x"'), "material.density", "allowed variables: r"),
    ],
)
def test_bad_pipe_configs_are_refused(edit, key, message):
    text = PIPE.replace(*edit)
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")) as err:
        build_simulation(parse_config(_toml(text)), progress=False)
    assert message in str(err.value)


def test_pipe_initial_velocity_may_use_x_for_r():
    """The radial coordinate is r; x names the same coordinate in the initial velocity (the
    Python API's radial solver has always read x)."""
    a = build_simulation(parse_config(_toml(PIPE)), progress=False)
    b = build_simulation(parse_config(_toml(PIPE.replace("0.5*r**2", "0.5*x**2"))),
                         progress=False)  # fmt: skip
    np.testing.assert_array_equal(a.solver.initial_velocity("1 - 2*r**2"),
                                  b.solver.initial_velocity("1 - 2*x**2"))  # fmt: skip


def test_bad_pipe_config_exit_code_and_one_line(tmp_path):
    cfg = write(tmp_path, PIPE.replace("radius = 1.0\n", ""))
    res = davinci("run", str(cfg), "--out", str(tmp_path / "out"))
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and "geometry.radius" in res.stderr
    assert "Traceback" not in res.stderr
