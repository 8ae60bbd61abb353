"""The command line on ducts: outputs end to end on small grids, masks from files, bad input."""

import csv
import json

import numpy as np
import pytest
import xarray as xr
from cli_helpers import davinci, write

from davinci_fluids.cli import main

pytestmark = pytest.mark.exact

DUCT = """
[material]
density = 1.0
friction = 0.5
normal_stress = 1.0
[forcing]
gravity = 9.81
[geometry]
kind = "duct"
shape = "disk"
radius = 0.7
cells = [28, 28]
[walls]
type = "frictional"
friction = 0.5
[initial]
velocity = "1 - 2*(x**2 + y**2)"
[run]
t_end = 0.02
dt = 1e-3
snapshots = 5
tolerance = 1e-8
"""


def test_duct_run_end_to_end(tmp_path):
    cfg = write(tmp_path, DUCT)
    out = tmp_path / "out"
    res = davinci("run", str(cfg), "--out", str(out))
    assert res.returncode == 0, res.stderr
    for name in ("result.nc", "plugs.csv", "summary.json", "velocity_maps.png",
                 "plug_growth.png", "config.toml"):  # fmt: skip
        assert (out / name).stat().st_size > 0, name
    assert not (out / "checkpoint.npz").exists()
    with xr.open_dataset(out / "result.nc", engine="h5netcdf") as ds:
        for var in ("velocity", "psi", "plug_id", "mask", "gap", "step_gap", "step_iterations"):
            assert var in ds, var
        assert ds.velocity.dims == ("time", "y", "x")
        assert ds.sizes["time"] == 5 and ds.sizes["step"] == 20
        assert np.all(ds.step_gap.values <= 1e-8)
        inside = ds.mask.values.astype(bool)
        assert np.all(np.isnan(ds.velocity.values[:, ~inside]))
        assert np.all(np.isfinite(ds.velocity.values[:, inside]))
    rows = list(csv.DictReader((out / "plugs.csv").open()))
    expected = ["time", "plug_id", "area", "equivalent_radius", "centroid_x", "centroid_y",
                "velocity", "mass", "friction_force", "acceleration", "touches_wall"]  # fmt: skip
    assert set(expected) <= set(rows[0])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == "duct" and summary["max_step_gap"] <= 1e-8
    centre = [p for p in summary["plugs"] if p["kind"] == "interior"]
    assert centre and centre[0]["analytic_exponent"] == pytest.approx(1 / 3)


def test_duct_mask_from_png_next_to_the_config(tmp_path):
    import matplotlib.image

    img = np.zeros((20, 30))
    img[3:17, 4:26] = 1.0  # a 22 × 14 rectangle of white pixels
    matplotlib.image.imsave(tmp_path / "section.png", img, cmap="gray")
    cfg = write(tmp_path, DUCT.replace(
        'shape = "disk"\nradius = 0.7\ncells = [28, 28]',
        'shape = "mask"\nmask = "section.png"\nx = [0.0, 3.0]\ny = [0.0, 2.0]',
    ))  # fmt: skip
    out = tmp_path / "out"
    res = davinci("run", str(cfg), "--out", str(out), cwd="/")
    assert res.returncode == 0, res.stderr
    with xr.open_dataset(out / "result.nc", engine="h5netcdf") as ds:
        assert int(ds.mask.sum()) == 22 * 14
        assert ds.sizes["x"] == 30 and ds.sizes["y"] == 20


BAD = {
    "mask with no cells": ('shape = "mask"\nmask = "empty.npy"', "geometry.mask"),
    "cells not square": (
        'shape = "rectangle"\nx = [0.0, 2.0]\ny = [0.0, 1.0]\ncells = [16, 16]',
        "geometry.cells: duct cells must be square",
    ),  # fmt: skip
    "inner radius too big": (
        'shape = "annulus"\nradius = 1.0\ninner_radius = 1.5\ncells = [16, 16]',
        "geometry.inner_radius",
    ),  # fmt: skip
    "annulus without inner radius": ('shape = "annulus"\nradius = 1.0', "geometry.inner_radius"),
    "disk without radius": ('shape = "disk"', "geometry.radius: required"),
    "too coarse": (
        'shape = "annulus"\nradius = 1.0\ninner_radius = 0.95\ncells = [3, 3]',
        "geometry.cells: too coarse",
    ),  # fmt: skip
    "channel cells for a duct": (
        'shape = "disk"\nradius = 1.0\ncells = 16',
        "geometry.cells: a duct takes [nx, ny]",
    ),  # fmt: skip
    "radius on a rectangle": ('shape = "rectangle"\nradius = 1.0', "geometry.radius: not used"),
    "bad shape": ('shape = "hexagon"', "geometry.shape: must be one of"),
}
FIELD_BAD = {
    "non-finite density": ('[material]\ndensity = "1/(x*x + y*y - 0.25)"\n', "material.density"),
    "negative pressure": ('[material]\nnormal_stress = "y"\n', "material.normal_stress"),
    "non-finite initial": ('[initial]\nvelocity = "log(x)"\n', "initial.velocity"),
    "tolerance too small": ("[run]\ntolerance = 1e-16\n", "run.tolerance"),
    "tolerance not a gap": ("[run]\ntolerance = 2.0\n", "run.tolerance"),
    "periodic wall type": ('[walls]\ntype = "periodic"\n', "walls.type"),
    "fronts on a duct": ('[run]\nmethod = "fronts"\n', "run.method"),
    "tolerance on a channel": ("[run]\ntolerance = 1e-6\n", "run.tolerance: only for"),
}


def _bad_config(tmp_path, case):
    np.save(tmp_path / "empty.npy", np.zeros((8, 8), bool))
    if case in BAD:
        geometry, expected = BAD[case]
        text = f'[geometry]\nkind = "duct"\n{geometry}\n'
    else:
        text, expected = FIELD_BAD[case]
        if case != "tolerance on a channel":
            text += '[geometry]\nkind = "duct"\nshape = "disk"\nradius = 0.5\ncells = [16, 16]\n'
    return write(tmp_path, text), expected


@pytest.mark.parametrize("case", [*BAD, *FIELD_BAD])
def test_bad_duct_input_one_line_exit_2(tmp_path, capsys, case):
    cfg, expected = _bad_config(tmp_path, case)
    assert main(["validate", str(cfg)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expected in err[0], err
    assert "Traceback" not in err[0]


def test_unreachable_gap_stops_with_a_clear_message_and_keeps_the_snapshots(tmp_path):
    cfg = write(tmp_path, DUCT.replace("tolerance = 1e-8", "tolerance = 1e-8\nmax_iter = 5"))
    out = tmp_path / "out"
    res = davinci("run", str(cfg), "--out", str(out))
    assert res.returncode == 1
    line = res.stderr.strip().splitlines()[-1]
    assert "could not certify" in line and "Traceback" not in res.stderr
    with xr.open_dataset(out / "result.nc", engine="h5netcdf") as ds:
        assert ds.sizes["time"] >= 1 and ds.attrs["status"].startswith("failed")
