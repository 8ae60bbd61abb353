"""`davinci run/validate --set KEY=VALUE` (issue 12): one key changed without editing the file,
and the effective config is what the run stores."""

import numpy as np
import pytest
import xarray as xr
from cli_helpers import SMALL, davinci, write

from davinci_fluids.errors import ConfigError
from davinci_fluids.io.config import apply_overrides, load_config

pytestmark = pytest.mark.exact

CASE = SMALL + "[output]\nfigures = false\n"


def test_values_are_read_as_toml_or_else_as_text():
    data = {"material": {"friction": 0.5}}
    apply_overrides(data, ["material.friction=0.3", "geometry.cells=[64, 64]",
                           "output.figures=false", "initial.velocity=1 - x**2",
                           'walls.left.type="free"'])  # fmt: skip
    assert data["material"]["friction"] == 0.3
    assert data["geometry"]["cells"] == [64, 64]
    assert data["output"]["figures"] is False
    assert data["initial"]["velocity"] == "1 - x**2"  # not TOML: taken as text
    assert data["walls"]["left"]["type"] == "free"  # nested tables are created


@pytest.mark.parametrize(
    "item, message",
    [("bogus", "expected KEY=VALUE"), ("material..friction=1", "expected KEY=VALUE"),
     ("material.friction.x=1", "material.friction is a value, not a table")],
)  # fmt: skip
def test_a_malformed_override_names_the_flag(item, message):
    with pytest.raises(ConfigError) as err:
        apply_overrides({"material": {"friction": 0.5}}, [item])
    assert err.value.key == "--set" and message in str(err.value)


def test_a_run_with_set_equals_a_run_of_the_edited_file_and_stores_it(tmp_path):
    base = write(tmp_path, CASE)
    edited = write(tmp_path, CASE.replace("friction = 0.5", "friction = 0.3"), "edited.toml")
    a = davinci("run", str(base), "--out", str(tmp_path / "a"), "--quiet",
                "--set", "material.friction=0.3")  # fmt: skip
    b = davinci("run", str(edited), "--out", str(tmp_path / "b"), "--quiet")
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    with xr.open_dataset(tmp_path / "a" / "result.nc", engine="h5netcdf") as da, \
         xr.open_dataset(tmp_path / "b" / "result.nc", engine="h5netcdf") as db:  # fmt: skip
        np.testing.assert_array_equal(da.velocity.values, db.velocity.values)
    stored = load_config(tmp_path / "a" / "config.toml")
    assert stored == load_config(edited)  # the effective config, not the file as written
    assert "friction = 0.5" in base.read_text()  # and the user's file is untouched


def test_a_bad_override_is_one_line_exit_2_and_writes_nothing(tmp_path):
    cfg = write(tmp_path, CASE)
    out = tmp_path / "out"
    res = davinci("run", str(cfg), "--out", str(out), "--set", "material.fricton=0.3")
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and "material.fricton: unknown key" in res.stderr
    assert not out.exists()
    res = davinci("validate", str(cfg), "--set", "run.t_end=-1")
    assert res.returncode == 2 and res.stderr.startswith("davinci: error: run.t_end")
    res = davinci("run", "--resume", str(out), "--set", "material.friction=0.3")
    assert res.returncode == 2 and "--resume" in res.stderr
