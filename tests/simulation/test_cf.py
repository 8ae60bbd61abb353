"""Data that explains itself (issue 12): CF conventions on every variable of result.nc, the
physical parameters as scalar attributes, and the same Dataset from Python as from the CLI."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from cf_helpers import undescribed
from cli_helpers import SMALL, write

import davinci_fluids as dv
from davinci_fluids.cli import main
from davinci_fluids.io.config import load_config

pytestmark = pytest.mark.exact

PLANE = """
[geometry]
kind = "plane"
x = [0.0, 1.0]
y = [0.0, 1.0]
cells = [8, 8]
[material]
density = 1.0
friction = 0.3
max_density = 2.0
[walls]
type = "free_slip"
[initial]
velocity = ["0.1*sin(pi*y)", "0"]
[run]
t_end = 0.004
dt = 1e-3
snapshots = 2
[output]
figures = false
"""


def test_a_plane_result_is_self_describing(tmp_path):
    assert main(["run", str(write(tmp_path, PLANE)), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    assert undescribed(tmp_path / "o" / "result.nc") == []


def test_a_front_tracking_result_is_self_describing(tmp_path):
    text = SMALL.replace("[run]", '[run]\nmethod = "fronts"') + "[output]\nfigures = false\n"
    assert main(["run", str(write(tmp_path, text)), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    assert undescribed(tmp_path / "o" / "result.nc") == []


def test_the_python_dataset_carries_what_the_cli_writes(tmp_path):
    config = write(tmp_path, SMALL + "[output]\nfigures = false\n")
    ds = dv.run(load_config(config))
    assert main(["run", str(config), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    with xr.open_dataset(tmp_path / "o" / "result.nc") as cli:
        assert set(cli.attrs) == set(ds.attrs)
        for key, value in ds.attrs.items():
            np.testing.assert_array_equal(np.asarray(cli.attrs[key]), np.asarray(value), key)
        assert set(cli.variables) == set(ds.variables)
        for name in ds.variables:
            assert cli[name].attrs.keys() >= ds[name].attrs.keys() - {"units"}, name
    # the physical parameters, one scalar attribute each
    assert ds.attrs["material_friction"] == 0.5 and ds.attrs["forcing_gravity"] == 1.0
    assert ds.attrs["walls_type"] == "free" and ds.attrs["run_dt"] == 1e-3
    np.testing.assert_allclose(np.diff(ds.x_bounds.values, axis=1), 0.01, rtol=1e-12)
    assert (ds.x_bounds.values[:, 0] < ds.x.values).all() and (
        ds.x.values < ds.x_bounds.values[:, 1]
    ).all()
    assert ds.plug_id.attrs["flag_meanings"] == "not_in_a_plug"


def test_large_variables_are_written_compressed_and_read_back_bitwise(tmp_path):
    import h5py

    from davinci_fluids.io.output import COMPRESS_FROM, write_netcdf

    rng = np.random.default_rng(1)
    big = np.cumsum(rng.standard_normal((COMPRESS_FROM // 64 + 1, 64)), axis=0)
    ds = xr.Dataset({"field": (("time", "x"), big, {"units": "m s-1", "long_name": "a field"}),
                     "small": ("x", big[0], {"units": "1", "long_name": "a row"})})  # fmt: skip
    write_netcdf(ds, tmp_path / "r.nc")
    with h5py.File(tmp_path / "r.nc") as f:
        assert f["field"].compression == "gzip" and f["field"].shuffle
        assert f["small"].compression is None  # small variables are stored as they are
    xr.testing.assert_identical(xr.load_dataset(tmp_path / "r.nc", engine="h5netcdf"), ds)
