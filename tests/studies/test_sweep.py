"""Parameter sweeps on Dask (issue 12): a sweep's members equal the same runs made one by one,
on a local cluster and on a scheduler started here; a failed member is recorded while the
others finish; a resumed sweep runs only what is missing or failed."""

import json
import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr
from cli_helpers import SMALL, UNIT_CHANNEL, davinci, write

from davinci_fluids import cli
from davinci_fluids.analysis.plug_table import plug_table
from davinci_fluids.errors import ConfigError
from davinci_fluids.studies import SweepSpec, parse_vary, sweep

pytestmark = pytest.mark.exact

BASE = SMALL.replace("cells = 200", "cells = 100") + "[output]\nfigures = false\n"
VARY = {"material.friction": [0.3, 0.6], "initial.velocity": ["1 - 0.5*(x/0.5)**2", "1 - x**2"]}


def _alone(tmp_path, base, values, name):
    """The member made by hand: davinci run BASE --set KEY=VALUE ... (in this process)."""
    out = tmp_path / "alone" / name
    argv = ["run", str(base), "--out", str(out), "--quiet"]
    for key, value in values.items():
        argv += ["--set", f"{key}={json.dumps(value)}"]
    assert cli.main(argv) == 0
    return out


def _same_run(a, b):
    with xr.open_dataset(a / "result.nc") as x, xr.open_dataset(b / "result.nc") as y:
        xr.testing.assert_identical(x.load(), y.load())  # values, coordinates and attributes
    for name in ("summary.json", "plugs.csv", "config.toml"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sweep")
    base = write(tmp, BASE)
    ds = sweep(base, VARY, tmp / "s", workers=2, progress=False)
    return tmp, base, ds


def test_a_local_sweep_equals_its_members_run_one_by_one(local_sweep):
    tmp, base, ds = local_sweep
    members = json.loads(ds.attrs["members"])
    assert [m["status"] for m in members] == ["complete"] * 4
    assert ds.friction.attrs["key"] == "material.friction"
    assert ds.initial_velocity.attrs["key"] == "initial.velocity"  # "velocity" is the field
    assert ds.velocity.dims == ("friction", "initial_velocity", "time", "x")
    for m in members:
        values = {k: m[k] for k in VARY}
        alone = _alone(tmp, base, values, m["name"])
        _same_run(tmp / "s" / "members" / m["name"], alone)
        with xr.open_dataset(alone / "result.nc") as one:
            point = ds.sel(friction=values["material.friction"],
                           initial_velocity=values["initial.velocity"])  # fmt: skip
            np.testing.assert_array_equal(point.velocity.values, one.velocity.values)
            # the stacked plug table on the union of the members' plug ids: this member's
            # plugs as in its own file, NaN for the ids only others have
            mine = point.plug_velocity.sel(plug=one.plug.values)
            np.testing.assert_array_equal(mine.values, one.plug_velocity.values)
            others = point.plug_velocity.drop_sel(plug=one.plug.values)
            assert np.isnan(others.values).all()
            for column, values in plug_table(one).items():
                np.testing.assert_array_equal(plug_table(point)[column], values)
            assert point.member_config.item() == one.attrs["config"]
    rows = (tmp / "s" / "fits.csv").read_text().splitlines()
    assert rows[0].startswith("name,material.friction,initial.velocity,plug_id")
    assert len(rows) - 1 == sum(
        len(json.loads((tmp / "s/members" / m["name"] / "summary.json").read_text())["plugs"])
        for m in members
    )


def test_a_resumed_sweep_runs_only_the_missing_and_failed_members(local_sweep):
    tmp, base, _ = local_sweep
    copy = tmp / "resumed"
    shutil.copytree(tmp / "s", copy)
    shutil.rmtree(copy / "members" / "m0001")  # missing
    manifest = copy / "members" / "m0002" / "manifest.json"
    manifest.write_text(manifest.read_text().replace('"complete"', '"failed at t = 0: test"'))
    kept = {n: (copy / "members" / n / "result.nc").stat().st_mtime_ns for n in ("m0000", "m0003")}
    time.sleep(0.01)
    ds = sweep(out_dir=copy, resume=True, workers=2, progress=False)
    assert [m["status"] for m in json.loads(ds.attrs["members"])] == ["complete"] * 4
    for name, mtime in kept.items():  # untouched
        assert (copy / "members" / name / "result.nc").stat().st_mtime_ns == mtime
    for name in ("m0001", "m0002"):  # rerun, and equal to the original
        _same_run(tmp / "s" / "members" / name, copy / "members" / name)
    xr.testing.assert_identical(ds, xr.load_dataset(tmp / "s" / "sweep.nc"))


def test_a_failed_member_is_recorded_and_the_others_finish(tmp_path):
    base = write(tmp_path, BASE)
    proc = davinci("sweep", str(base), "--vary", "material.friction=0.4,-0.2", "--zip",
                   "--out", str(tmp_path / "s"), "--workers", "2", timeout=300)  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    assert "member m0001 failed: bad value: material.friction: Input should be greater" in (
        proc.stderr
    )
    assert "Traceback" not in proc.stderr
    table = (tmp_path / "s" / "members.csv").read_text().splitlines()
    assert table[1].startswith("m0000,0.4,complete,")
    assert table[2].startswith("m0001,-0.2,failed,bad value: material.friction")
    with xr.open_dataset(tmp_path / "s" / "sweep.nc") as ds:  # zip mode: along member
        assert ds.velocity.dims[0] == "member"
        assert np.isfinite(ds.velocity.sel(member=0)).all()
        assert np.isnan(ds.velocity.sel(member=1)).all()
        assert str(ds.member_status.values[1]).startswith("failed: bad value")


def test_a_sweep_on_a_scheduler_started_here_gives_the_same(local_sweep, tmp_path):
    tmp, base, ds = local_sweep
    scheduler_file = tmp_path / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    procs = [subprocess.Popen([*dask, "--scheduler-file", str(scheduler_file), "--port", "0",
                               "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]  # fmt: skip
    try:
        for _ in range(300):
            if scheduler_file.exists() and scheduler_file.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
             "--nworkers", "2", "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL))  # fmt: skip
        # two of the local sweep's members, paired (zip): m0000 and m0003 there
        proc = davinci("sweep", str(base), "--vary", "material.friction=0.3,0.6", "--vary",
                       "initial.velocity=1 - 0.5*(x/0.5)**2,1 - x**2", "--zip", "--scheduler",
                       address, "--out", str(tmp_path / "s"), "--quiet", timeout=300)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs[::-1]:
            p.wait(timeout=30)
    for local, remote in (("m0000", "m0000"), ("m0003", "m0001")):
        _same_run(tmp / "s" / "members" / local, tmp_path / "s" / "members" / remote)
    with xr.open_dataset(tmp_path / "s" / "sweep.nc") as paired:
        for k, (friction, velocity) in enumerate(zip(*VARY.values(), strict=True)):
            np.testing.assert_array_equal(
                paired.velocity.isel(member=k).values,
                ds.velocity.sel(friction=friction, initial_velocity=velocity).values,
            )


def test_vary_items_are_read_as_toml_arrays_or_split_at_commas():
    assert parse_vary(["material.friction=0.3,0.5", "geometry.cells=[32,32],[64,64]",
                       "initial.velocity=1-x**2,4*x*(1-x)"]) == {
        "material.friction": [0.3, 0.5], "geometry.cells": [[32, 32], [64, 64]],
        "initial.velocity": ["1-x**2", "4*x*(1-x)"]}  # fmt: skip
    spec = SweepSpec("", {"material.friction": [0.3, 0.5], "walls.friction": [1, 2, 3]})
    assert spec.size() == 6 and [m.name for m in spec.members()][-1] == "m0005"
    assert spec.dims() == {"material.friction": "material_friction",
                           "walls.friction": "walls_friction"}  # fmt: skip
    assert spec.members()[1].values == {"material.friction": 0.3, "walls.friction": 2}


@pytest.mark.parametrize(
    "vary, mode, message",
    [({"material.friction": [0.3], "run.dt": [1e-3, 2e-3]}, "zip", "as many values"),
     ({"friction": [0.3]}, "product", "not a dotted key"),
     ({"material.friction": []}, "product", "at least one value"),
     ({"material.friction": [0.3]}, "grid", "must be one of product, zip")],
)  # fmt: skip
def test_a_bad_sweep_definition_is_one_error(vary, mode, message):
    with pytest.raises(ConfigError, match=message):
        SweepSpec("", vary, mode)


def test_a_bad_worker_count_is_refused_before_anything_is_written(tmp_path, capsys):
    base = write(tmp_path, BASE)
    argv = ["sweep", str(base), "--vary", "material.friction=0.3", "--workers", "0", "--out",
            str(tmp_path / "s")]  # fmt: skip
    assert cli.main(argv) == 2
    assert (
        capsys.readouterr().err.strip() == "davinci: error: --workers: must be at least 1, got 0"
    )
    assert not (tmp_path / "s").exists()


def test_a_misspelt_varied_key_stops_the_sweep_before_anything_runs(tmp_path):
    base = write(tmp_path, BASE)
    proc = davinci("sweep", str(base), "--vary", "material.frictoin=0.3,0.4", "--out",
                   str(tmp_path / "s"))  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip() == ("davinci: error: --vary: material.frictoin: unknown key; "
                                   "allowed keys here: density, friction, lithostatic, normal_stress")  # fmt: skip
    assert not (tmp_path / "s").exists()


def test_members_on_different_grids_stack_on_the_union_with_list_values_as_labels(tmp_path):
    from davinci_fluids.studies.sweeps import Member, stack_members

    def member(name, n):
        x = (np.arange(n) + 0.5) / n
        ds = xr.Dataset({"velocity": (("time", "x"), np.ones((2, n)) * n),
                         "mask": ("x", np.ones(n, np.int8)),
                         "plug_velocity": ("record", np.arange(n // 8, dtype=float))},
                        coords={"time": [0.0, 1.0], "x": x}, attrs={"config": name})  # fmt: skip
        return Member(name, {"geometry.cells": [n, n]}, status="complete", data=ds)

    spec = SweepSpec("", {"geometry.cells": [[16, 16], [24, 24]]})
    stacked = stack_members(spec, [member("m0000", 16), member("m0001", 24)], tmp_path)
    assert list(stacked.cells.values) == ["[16, 16]", "[24, 24]"]
    # a dimension without a coordinate (an older file's flattened plug table) is padded
    assert stacked.sizes["x"] == 40 and stacked.sizes["record"] == 3  # union, padded
    coarse = stacked.velocity.sel(cells="[16, 16]").isel(time=0)
    assert int(coarse.notnull().sum()) == 16 and float(coarse.max()) == 16.0
    assert np.isnan(stacked.plug_velocity.sel(cells="[16, 16]").values[2])
    from davinci_fluids.io.output import write_netcdf

    write_netcdf(stacked, tmp_path / "s.nc")  # a padded integer mask is written as float
    assert xr.load_dataset(tmp_path / "s.nc").mask.dtype.kind == "f"


#: tests/analysis/test_arrest.py's channel: it jams for g ≤ 2γ_w σ/(ρL) = 0.8, exactly
JAM = (
    "[material]\ndensity = 1.0\nfriction = 0.5\nnormal_stress = 1.0\n[forcing]\ngravity = 0.5\n"
    + UNIT_CHANNEL.replace('type = "free"', 'type = "frictional"\nfriction = 0.4')
    .replace('velocity = "4*x*(1-x)"', 'velocity = "0"')
    .replace("cells = 100", "cells = 40")
)


def test_a_sweep_brackets_the_jamming_threshold_it_crosses(tmp_path):
    """Gravity across g* = 0.8 (and the wall friction that sets it, γ_w = 0.4 and 0.45, where
    g* = 0.9): thresholds.csv brackets each exact threshold between the neighbouring values
    whose members end at rest and sliding; members.csv has each member's final state."""
    base = write(tmp_path, JAM)
    ds = sweep(base, {"forcing.gravity": [0.79, 0.81, 0.89, 0.91],
                      "walls.friction": [0.4, 0.45]}, tmp_path / "s", workers=2, progress=False)  # fmt: skip
    thresholds = json.loads(ds.attrs["thresholds"])
    along_g = {
        t["others"]["walls.friction"]: t for t in thresholds if t["key"] == "forcing.gravity"
    }
    for friction, exact in ((0.4, 0.8), (0.45, 0.9)):
        t = along_g[friction]
        assert t["below"] < exact < t["above"]
        assert (t["state_below"], t["state_above"]) == ("at_rest", "rigid")
        assert t["half_width"] == pytest.approx(0.01)
    along_friction = [t for t in thresholds if t["key"] == "walls.friction"]
    # γ_w = 0.4 slides and 0.45 holds exactly where 0.8 < g ≤ 0.9: at 0.81 and 0.89
    assert sorted(t["others"]["forcing.gravity"] for t in along_friction) == [0.81, 0.89]
    rows = (tmp_path / "s" / "thresholds.csv").read_text().splitlines()
    assert rows[0] == "key,others,below,above,state_below,state_above,estimate,half_width"
    assert len(rows) - 1 == len(thresholds) == 4
    table = (tmp_path / "s" / "members.csv").read_text().splitlines()
    assert table[0].endswith(",state,rigid_since,at_rest_since")
    assert table[1].endswith(",at_rest,0.0,0.0")  # g = 0.79, γ_w = 0.4
    assert (
        json.loads(ds.member_summary.sel(gravity=0.81, friction=0.4).item())["arrest"]["state"]
        == "rigid"
    )


def test_a_large_sweep_is_written_as_zarr_chunk_by_chunk_with_the_same_data(
    local_sweep, tmp_path, monkeypatch
):
    """format="auto" above ZARR_FROM bytes (lowered here to 1 byte) writes sweep.zarr from the
    members' files opened lazily; it holds the same data as the in-memory sweep.nc, and a
    resumed sweep below the threshold again writes sweep.nc and removes the store."""
    from davinci_fluids.studies import sweeps

    _, base, ds_nc = local_sweep
    out = tmp_path / "s"
    shutil.copytree(local_sweep[0] / "s", out)  # every member done: only the products redone
    (out / "sweep.nc").unlink()
    monkeypatch.setattr(sweeps, "ZARR_FROM", 1)
    ds = sweep(out_dir=out, resume=True, progress=False)
    assert (out / "sweep.zarr").is_dir() and not (out / "sweep.nc").exists()
    assert ds.velocity.chunks is not None  # opened lazily
    xr.testing.assert_equal(ds.load(), ds_nc)
    assert ds.attrs["members"] == ds_nc.attrs["members"]
    again = sweep(out_dir=out, resume=True, progress=False)  # a store replaces the store
    xr.testing.assert_equal(again.load(), ds_nc)
    assert not [p.name for p in out.iterdir() if p.name.startswith(".sweep.")]  # no temporaries
    monkeypatch.setattr(sweeps, "ZARR_FROM", 2**30)
    sweep(out_dir=out, resume=True, progress=False)
    assert (out / "sweep.nc").is_file() and not (out / "sweep.zarr").exists()
    with pytest.raises(ConfigError, match="--format: must be one of auto, netcdf, zarr"):
        sweep(out_dir=out, resume=True, format="hdf5")
