"""The two solvers agree: exact front tracking vs the grid solver under refinement."""

import json

import numpy as np
import pytest

from davinci_fluids import analytic
from davinci_fluids.analysis.plug_table import plug_table
from davinci_fluids.api import build_simulation, run
from davinci_fluids.errors import ConfigError

pytestmark = pytest.mark.convergence

MULTI = {
    "material": {"density": 1.0, "friction": 0.5, "normal_stress": 1.0},
    "forcing": {"gravity": 1.0},
    "geometry": {"kind": "channel", "x": [-1.0, 1.0], "cells": 200},
    "walls": {"type": "periodic"},
    "initial": {"velocity": "sin(3*pi*x) + 0.3*sin(7*pi*x + 0.4)"},
    "run": {"t_end": 0.3, "dt": 0.3 / 60, "snapshots": 7},
    "output": {"figures": False},
}


def with_(cfg, **changes):
    out = {k: dict(v) for k, v in cfg.items()}
    for key, value in changes.items():
        out[key] = {**out[key], **value}
    return out


def test_parabolic_case_front_tracking_matches_plug_position():
    cfg = {
        "material": {"density": 1.0, "friction": 0.5, "normal_stress": 1.0},
        "forcing": {"gravity": 9.81},
        "geometry": {"x": [-1.0, 1.0], "cells": 2000},
        "initial": {"velocity": "1 - 0.5*(x/0.5)**2"},
        "run": {"t_end": 0.05, "method": "fronts", "snapshots": 11},
        "output": {"figures": False},
    }
    ds = run(cfg)
    sel = (plug_table(ds)["at_wall"] == 0) & (plug_table(ds)["time"] > 0)
    t = plug_table(ds)["time"][sel]
    kw = dict(friction=0.5, normal_stress=1.0, density=1.0, alpha=0.5, x0=0.5)
    np.testing.assert_allclose(
        plug_table(ds)["width"][sel] / 2, analytic.parabolic_half_width(t, **kw), rtol=5e-3
    )
    np.testing.assert_allclose(
        plug_table(ds)["velocity"][sel],
        analytic.parabolic_plug_velocity(t, U=1.0, gravity=9.81, **kw),
        rtol=5e-3,
    )
    np.testing.assert_allclose(
        plug_table(ds)["acceleration"][sel],
        analytic.parabolic_plug_acceleration(t, gravity=9.81, **kw),
        rtol=5e-3,
    )


def test_several_extrema_merging_grid_converges_to_fronts():
    """Both solvers on each grid (fronts are exact at the cell centres); report the order."""
    cells = [100, 200, 400, 800]
    errors = []
    merges_fronts = None
    for n in cells:
        cfg = with_(MULTI, geometry={"cells": n})
        grid = run(cfg)
        fronts = run(with_(cfg, run={"method": "fronts"}))
        errors.append(
            float(np.max(np.mean(np.abs(grid.velocity.values - fronts.velocity.values), axis=1)))
        )
        merges_fronts = [e for e in json.loads(fronts.attrs["events"]) if e[1] == "merge"]
    errors = np.array(errors)
    order = -np.polyfit(np.log(cells), np.log(errors), 1)[0]
    assert merges_fronts, "the case must contain plug mergers"
    merges_grid = [e for e in json.loads(grid.attrs["events"]) if e[1] == "merge"]
    assert merges_grid
    assert np.all(np.diff(errors) < 0), errors
    assert order > 1.5, (errors, order)


def test_front_tracking_refuses_body_force_and_names_grid():
    cfg = with_(MULTI, run={"method": "fronts"}, forcing={"body_force": "sin(x)*t"})
    with pytest.raises(ConfigError, match='method = "grid"'):
        build_simulation(cfg)
