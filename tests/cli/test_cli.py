"""The command line end to end: outputs, validation, bad input, interruption and resume."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr
from cli_helpers import SMALL, davinci, write

from davinci_fluids.cli import main

pytestmark = pytest.mark.exact


def test_run_end_to_end(tmp_path):
    cfg = write(tmp_path, SMALL)
    out = tmp_path / "out"
    res = davinci("run", str(cfg), "--out", str(out))
    assert res.returncode == 0, res.stderr
    for name in (
        "result.nc",
        "plugs.csv",
        "summary.json",
        "profiles.png",
        "plug_growth.png",
        "config.toml",
    ):
        assert (out / name).stat().st_size > 0, name
    assert not (out / "checkpoint.npz").exists()  # removed once the run is complete
    with xr.open_dataset(out / "result.nc", engine="h5netcdf") as ds:
        assert ds.velocity.dims == ("time", "x") and ds.velocity.attrs["units"] == "m s-1"
        assert {"psi", "plug_id"} <= set(ds.data_vars)
        assert ds.attrs["status"] == "complete" and "cells = 200" in ds.attrs["config"]
        assert ds.attrs["version"]
        assert (ds.plug_id.values >= -1).all()
    header = (out / "plugs.csv").read_text().splitlines()[0].split(",")
    for col in (
        "time",
        "plug_id",
        "left",
        "right",
        "width",
        "velocity",
        "mass",
        "friction_force",
        "acceleration",
    ):
        assert col in header
    summary = json.loads((out / "summary.json").read_text())
    interior = [p for p in summary["plugs"] if p["kind"] == "interior"]
    assert len(interior) == 1
    assert abs(interior[0]["fit_exponent"] - 1 / 3) < 0.01
    assert abs(interior[0]["fit_prefactor"] / interior[0]["analytic_prefactor"] - 1) < 0.02


def test_validate(tmp_path):
    res = davinci("validate", str(write(tmp_path, SMALL)))
    assert res.returncode == 0 and "valid" in res.stdout


BAD = {
    "unknown key": (
        "[material]\ndensty = 1.0\n",
        "material.densty: unknown key; allowed keys here: density, friction, lithostatic, normal_stress",
    ),
    "unknown table": ("[materials]\ndensity = 1.0\n", "materials: unknown key"),
    "negative density": ("[material]\ndensity = -1.0\n", "material.density"),
    "negative density profile": (
        '[material]\ndensity = "x"\n',
        "material.density: must be positive",
    ),
    "negative friction": ("[material]\nfriction = -0.5\n", "material.friction"),
    "negative wall friction": (
        '[walls]\ntype = "frictional"\nfriction = -1.0\n',
        "walls.friction",
    ),
    "bad wall type": ('[walls]\ntype = "sticky"\n', "walls.type: must be one of"),
    "unparsable expression": (
        '[initial]\nvelocity = "1 - (x"\n',
        "initial.velocity: cannot parse",
    ),
    "unsafe expression": (
        "[initial]\nvelocity = \"__import__('os').getcwd()\"\n",
        "initial.velocity",
    ),
    "unknown name": ('[initial]\nvelocity = "y + 1"\n', "initial.velocity: unknown name 'y'"),
    "non-finite initial": ('[initial]\nvelocity = "sqrt(x - 0.5)"\n', "initial.velocity"),
    "non-finite number": ("[forcing]\ngravity = nan\n", "forcing.gravity"),
    "non-finite body force": ('[forcing]\nbody_force = "log(x - 2)"\n', "forcing.body_force"),
    "t_end zero": ("[run]\nt_end = 0.0\n", "run.t_end"),
    "dt negative": ("[run]\ndt = -1e-3\n", "run.dt"),
    "too few cells": ("[geometry]\ncells = 2\n", "geometry.cells"),
    "reversed interval": ("[geometry]\nx = [1.0, -1.0]\n", "geometry.x"),
    "bad method": ('[run]\nmethod = "magic"\n', "run.method: must be one of"),
    "not toml": ("[material\n", "not valid TOML"),
    "fronts with body force": (
        '[run]\nmethod = "fronts"\n[forcing]\nbody_force = "sin(t)"\n',
        'method = "grid"',
    ),
}


@pytest.mark.parametrize("case", BAD)
def test_bad_input_one_line_exit_2_nothing_touched(tmp_path, capsys, case):
    text, expected = BAD[case]
    out = tmp_path / "out"
    out.mkdir()
    sentinel = out / "result.nc"
    sentinel.write_bytes(b"previous result")
    cfg = write(
        tmp_path, text + f'\n[output]\ndir = "{out}"\n' if "[output]" not in text else text
    )
    # `run` as a real process (exit code, no traceback); `validate` in-process, same code path
    res = davinci("run", str(cfg), "--out", str(out))
    assert res.returncode == 2, (case, res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert "Traceback" not in res.stderr
    assert expected in lines[0], lines[0]
    assert main(["validate", str(cfg)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expected in err[0]
    assert sentinel.read_bytes() == b"previous result"
    assert sorted(p.name for p in out.iterdir()) == ["result.nc"]


def test_missing_config_file(tmp_path):
    res = davinci("run", str(tmp_path / "nope.toml"))
    assert res.returncode == 2 and "file not found" in res.stderr


LONG = (
    SMALL.replace("cells = 200", "cells = 100")
    .replace("t_end = 0.05", "t_end = 2.0")
    .replace("dt = 1e-3", "dt = 1e-4")
    .replace("snapshots = 6", "snapshots = 21\ncheckpoint_every = 500")
)


def test_interrupt_then_resume_equals_uninterrupted(tmp_path):
    cfg = write(tmp_path, LONG)
    full = tmp_path / "full"
    assert davinci("run", str(cfg), "--out", str(full), "--quiet").returncode == 0

    part = tmp_path / "part"
    proc = subprocess.Popen(
        [sys.executable, "-m", "davinci_fluids", "run", str(cfg), "--out", str(part), "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.time() + 60
    while (
        not (part / "checkpoint.npz").exists() and time.time() < deadline and proc.poll() is None
    ):
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err
    with xr.open_dataset(part / "result.nc", engine="h5netcdf") as ds:
        assert ds.attrs["status"] == "interrupted"  # readable snapshots so far
        assert ds.sizes["time"] < 21

    res = davinci("run", "--resume", str(part), "--quiet")
    assert res.returncode == 0, res.stderr
    with (
        xr.open_dataset(full / "result.nc", engine="h5netcdf") as a,
        xr.open_dataset(part / "result.nc", engine="h5netcdf") as b,
    ):
        assert b.attrs["status"] == "complete"
        np.testing.assert_array_equal(a.velocity.values, b.velocity.values)
        np.testing.assert_array_equal(a.time.values, b.time.values)
        np.testing.assert_array_equal(a.plug_id.values, b.plug_id.values)
        for name in ("momentum", "kinetic_energy", "dissipation_friction"):
            np.testing.assert_array_equal(a[name].values, b[name].values)


def test_fresh_run_refuses_to_overwrite_an_unfinished_checkpoint(tmp_path):
    cfg = write(tmp_path, SMALL)
    out = tmp_path / "out"
    out.mkdir()
    (out / "checkpoint.npz").write_bytes(b"unfinished")
    res = davinci("run", str(cfg), "--out", str(out))
    assert res.returncode == 2 and "--resume" in res.stderr
    assert (out / "checkpoint.npz").read_bytes() == b"unfinished"


def test_default_run_is_the_papers_example(tmp_path):
    res = davinci("run", "--out", str(tmp_path / "d"), "--quiet", timeout=300)
    assert res.returncode == 0, res.stderr
    summary = json.loads((tmp_path / "d" / "summary.json").read_text())
    interior = [p for p in summary["plugs"] if p["kind"] == "interior"][0]
    assert abs(interior["fit_prefactor"] / interior["analytic_prefactor"] - 1) < 1e-3
    assert os.path.getsize(tmp_path / "d" / "profiles.png") > 10000


def test_non_finite_forcing_mid_run_stops_with_last_good_snapshot(tmp_path):
    text = SMALL.replace(
        "gravity = 1.0",
        'gravity = 1.0\nbody_force = "where((t > 0.025) & (t < 0.03), 1/(x - x), 0)"',
    )
    out = tmp_path / "out"
    res = davinci("run", str(write(tmp_path, text)), "--out", str(out))
    assert res.returncode == 1
    lines = res.stderr.strip().splitlines()
    assert (
        len(lines) == 1 and "forcing.body_force" in lines[0] and "last good snapshot" in lines[0]
    )
    with xr.open_dataset(out / "result.nc", engine="h5netcdf") as ds:
        assert ds.attrs["status"].startswith("failed")
        np.testing.assert_allclose(ds.time.values, [0.0, 0.01, 0.02])
        assert np.all(np.isfinite(ds.velocity.values))
