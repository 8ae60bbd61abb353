"""Figures a reader can trust (issue 12): one colour scale across a map figure's panels, cells
at rest marked, no empty growth figure (and the summary says why), tick labels on short log
axes, the x–t plug diagram of a channel and a duct's flow rate."""

import json

import matplotlib.image
import numpy as np
import pytest
import xarray as xr
from cli_helpers import SMALL, write
from matplotlib.figure import Figure

from davinci_fluids import cli
from davinci_fluids.analysis.plug_table import plug_table
from davinci_fluids.plotting import (
    plot_flow_rate,
    plot_plug_diagram,
    plot_velocity_maps,
    readable_log_axes,
)

pytestmark = pytest.mark.exact

DUCT = """
[material]
friction = 0.5
[forcing]
gravity = 9.81
[geometry]
kind = "duct"
shape = "rectangle"
cells = [16, 16]
[walls]
type = "frictional"
friction = 0.5
[initial]
velocity = 0.0
[run]
t_end = 0.004
dt = 1e-3
snapshots = 3
"""


def _run(tmp_path, text, name):
    out = tmp_path / name
    assert cli.main(["run", str(write(tmp_path, text, f"{name}.toml")), "--out", str(out),
                     "--quiet"]) == 0  # fmt: skip
    return out


def test_a_channel_writes_its_plug_diagram_and_a_run_without_growth_says_so(tmp_path):
    out = _run(tmp_path, SMALL, "grows")
    assert {"profiles.png", "plug_growth.png", "plug_diagram.png"} <= {
        p.name for p in out.iterdir()
    }
    assert "figures_skipped" not in json.loads((out / "summary.json").read_text())
    # a uniform flow: one plug over the whole channel from the start, nothing grows
    still = _run(tmp_path, SMALL.replace('velocity = "1 - 0.5*(x/0.5)**2"', "velocity = 1.0"),
                 "uniform")  # fmt: skip
    summary = json.loads((still / "summary.json").read_text())
    assert summary["plugs"] == [] and not (still / "plug_growth.png").exists()
    assert summary["figures_skipped"] == {
        "plug_growth.png": "no plug grew from an extremum (no growth fit to draw)"
    }
    with xr.open_dataset(out / "result.nc") as ds:
        fig = plot_plug_diagram(ds)
    # one filled band per plug record and snapshot span, coloured by plug id
    assert len(fig.axes[0].collections) >= len(plug_table(ds)["time"])


def test_the_maps_share_one_colour_scale_and_mark_the_cells_at_rest(tmp_path):
    out = _run(tmp_path, DUCT, "duct")
    assert {"velocity_maps.png", "flow_rate.png"} <= {p.name for p in out.iterdir()}
    with xr.open_dataset(out / "result.nc") as ds:
        fig = plot_velocity_maps(ds)
        images = [im for ax in fig.axes for im in ax.get_images()]
        assert len(images) == 3 and len({im.get_clim() for im in images}) == 1
        mask = ds.mask.values.astype(bool)
        assert images[0].get_clim() == (float(np.nanmin(ds.velocity.values[:, mask])),
                                        float(np.nanmax(ds.velocity.values[:, mask])))  # fmt: skip
        texts = [t.get_text() for t in fig.axes[0].texts]
        assert texts == ["at rest"]  # v0 = 0 everywhere at t = 0
        q = plot_flow_rate(ds).axes[0].lines[0].get_ydata()
        h = float(ds.x[1] - ds.x[0]) * float(ds.y[1] - ds.y[0])
        np.testing.assert_allclose(q, [np.sum(v[mask]) * h for v in ds.velocity.values])
    assert matplotlib.image.imread(out / "velocity_maps.png").shape[2] in (3, 4)


@pytest.mark.parametrize("span, labelled", [((0.01, 0.05), True), ((1e-4, 1.0), False)])
def test_short_log_axes_label_more_than_the_powers_of_ten(span, labelled):
    ax = Figure().add_subplot()
    ax.loglog([span[0], span[1]], [1.0, 2.0])
    ax.set_xlim(*span)
    readable_log_axes(ax)
    ax.get_figure().canvas.draw()
    minor = [t.get_text() for t in ax.xaxis.get_minorticklabels() if t.get_text()]
    assert bool(minor) is labelled, minor
    if labelled:
        assert {"0.02", "0.05"} <= set(minor)


def test_a_plug_that_fills_a_periodic_channel_is_drawn_across_it():
    """A periodic channel that has become one plug (its edges coincide, its width is the
    domain's): the x–t diagram's band and the profile figure's plug line span the whole
    domain, face to face (before, a zero-width span drew nothing), and a plug across the seam
    is drawn as two pieces that reach the domain's ends."""
    import davinci_fluids as dv
    from davinci_fluids.plotting import plot_velocity
    from davinci_fluids.plotting.profiles import plug_spans

    x = np.linspace(-0.99, 0.99, 100)  # cells of 0.02 on [-1, 1]
    assert plug_spans(-1.0, -1.0, 2.0, x) == [(-1.0, 1.0)]
    assert plug_spans(0.9, -0.9, 0.2, x) == [(0.9, 1.0), (-1.0, -0.9)]
    ds = dv.run({"geometry": {"cells": 100}, "walls": {"type": "periodic"},
                 "initial": {"velocity": "0.05*cos(pi*x)"}, "material": {"friction": 2.0},
                 "run": {"t_end": 0.1, "dt": 1e-3, "snapshots": 5}})  # fmt: skip
    table = plug_table(ds)
    last = table["time"] == ds.time.values[-1]
    assert table["width"][last].tolist() == [2.0]  # one plug over the whole channel
    band = plot_plug_diagram(ds).axes[0].collections[-1].get_paths()[0].vertices[:, 0]
    assert (band.min(), band.max()) == pytest.approx((-1.0, 1.0))
    line = plot_velocity(ds).axes[0].collections[-1].get_segments()[0][:, 0]
    assert (line.min(), line.max()) == pytest.approx((-1.0, 1.0))
