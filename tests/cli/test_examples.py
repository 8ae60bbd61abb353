"""Every example config validates and runs; the built-in default is the shipped example."""

from pathlib import Path

import pytest

from davinci_fluids.analysis.plug_table import plug_table
from davinci_fluids.api import run
from davinci_fluids.io.config import load_config
from davinci_fluids.runs import default_config_text

pytestmark = pytest.mark.exact

EXAMPLES = sorted((Path(__file__).parents[2] / "examples").glob("*.toml"))


def test_builtin_default_is_the_shipped_example():
    shipped = (Path(__file__).parents[2] / "examples" / "paper_parabola.toml").read_text()
    assert default_config_text() == shipped


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_runs(path, tmp_path):
    config = load_config(path)
    ds = run(config, out_dir=tmp_path)
    assert ds.attrs["status"] == "complete"
    assert (tmp_path / "result.nc").exists() and (tmp_path / "summary.json").exists()
    assert len(plug_table(ds)["time"]) > 0  # every example forms plugs
