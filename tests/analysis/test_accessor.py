"""``ds.davinci`` (issue 12): the plug table keyed by (time, plug_id), the growth fits, the
figures and the config, from a run's Dataset; a stacked sweep asks for one member."""

import json

import numpy as np
import pytest
import xarray as xr
from cli_helpers import SMALL, write
from matplotlib.figure import Figure

from davinci_fluids import cli
from davinci_fluids.analysis.plug_table import plug_table

pytestmark = pytest.mark.exact


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("accessor")
    out = tmp / "o"
    assert cli.main(["run", str(write(tmp, SMALL)), "--out", str(out), "--quiet"]) == 0
    return out


def test_plugs_is_the_plug_table_keyed_by_time_and_plug_id(run_dir):
    import pandas as pd

    with xr.open_dataset(run_dir / "result.nc") as ds:
        table = ds.davinci.plugs()
    csv = pd.read_csv(run_dir / "plugs.csv").set_index(["time", "plug_id"]).sort_index()
    assert list(table.index.names) == ["time", "plug_id"]
    assert set(csv.columns) <= set(table.columns)
    for column in csv.columns:
        np.testing.assert_allclose(table[column].to_numpy(float), csv[column].to_numpy(float),
                                   rtol=1e-12, equal_nan=True)  # fmt: skip


def test_growth_and_config_are_those_of_the_run(run_dir):
    with xr.open_dataset(run_dir / "result.nc") as ds:
        fits = ds.davinci.growth()
        assert ds.davinci.config["material"]["friction"] == 0.5
        fig = ds.davinci.plot("growth")
        import matplotlib

        ax = Figure().add_subplot()
        assert ds.davinci.plot("velocity", ax=ax) is ax.get_figure()
        with pytest.raises(ValueError, match="which must be one of velocity, growth"):
            ds.davinci.plot("maps")
    stored = json.loads((run_dir / "summary.json").read_text())["plugs"]
    assert json.loads(json.dumps(fits)) == stored
    assert isinstance(fig, Figure) and matplotlib.get_backend()


def test_a_stacked_dataset_asks_for_one_member(run_dir):
    with xr.open_dataset(run_dir / "result.nc") as ds:
        stacked = xr.concat([ds.load(), ds], dim="friction").assign_coords(friction=[0.4, 0.5])
    with pytest.raises(ValueError, match="select one member first"):
        stacked.davinci.plugs()
    assert len(stacked.sel(friction=0.5).davinci.plugs()) == len(plug_table(ds)["time"])


def test_the_plug_table_is_keyed_by_time_and_plug_in_result_nc(run_dir):
    """plug_<column>(time, plug) with the coordinate plug holding every id: a record is
    reached by its key, a plug absent at a time is NaN there, and the rows equal plugs.csv's;
    a file with the older flattened table (plug_record) reads the same."""
    import pandas as pd

    csv = pd.read_csv(run_dir / "plugs.csv")
    with xr.open_dataset(run_dir / "result.nc") as ds:
        assert "plug_record" not in ds.dims and "plug_plug_id" not in ds
        assert ds.plug_width.dims == ("time", "plug")
        assert ds.plug.attrs["long_name"].startswith("persistent plug id")
        for row in csv.itertuples():
            width = ds.plug_width.sel(time=row.time, plug=row.plug_id).item()
            assert width == pytest.approx(row.width, rel=1e-15)
        present = {(r.time, r.plug_id) for r in csv.itertuples()}
        absent = [(t, p) for t in ds.time.values for p in ds.plug.values
                  if (float(t), int(p)) not in present]  # fmt: skip
        assert absent and all(np.isnan(ds.plug_width.sel(time=t, plug=p)) for t, p in absent)
        table = plug_table(ds)
        old = xr.Dataset({f"plug_{c}": ("plug_record", v) for c, v in table.items()})
        for column, values in plug_table(old).items():
            np.testing.assert_array_equal(values, table[column])
