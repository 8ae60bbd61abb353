"""Arrest (issue 12's thresholds): a channel under gravity between frictional walls jams
exactly where the walls' Coulomb capacity holds its weight, and a sliding channel stops at the
time its constant deceleration gives; the summary that ``dv.run`` returns says so."""

import json
import tomllib

import numpy as np
import pytest
from cli_helpers import UNIT_CHANNEL

import davinci_fluids as dv

pytestmark = pytest.mark.exact

#: γ = 0.5 inside, γ_w = 0.4 on both walls, σ = ρ = L = 1: the weaker walls set the threshold
JAM = """
[material]
density = 1.0
friction = 0.5
normal_stress = 1.0
[forcing]
gravity = {g}
""" + UNIT_CHANNEL.replace('type = "free"', 'type = "frictional"\nfriction = 0.4').replace(
    'velocity = "4*x*(1-x)"', 'velocity = "{v0}"'
)


def _run(g, v0=0.0, **run):
    """The channel of JAM under gravity g from v₀ (a number), with ``[run]`` keys changed."""
    config = tomllib.loads(JAM.format(g=g, v0=v0))
    config["run"].update(run)
    return dv.run(config)


@pytest.mark.parametrize("side, state", [(-1, "at_rest"), (+1, "rigid")])
def test_a_channel_jams_exactly_at_the_static_coulomb_threshold(side, state):
    """From rest, a slab of weight ρgL between walls of capacity γ_w σ each stays at rest iff
    ρgL ≤ 2γ_w σ (every sub-interval inside has capacity 2γσ > 2γ_w σ): g* = 0.8 here. Just
    above, the whole slab slides as one plug."""
    g = 0.8 * (1 + side * 1e-3)
    ds = _run(g)
    arrest = ds.davinci.summary["arrest"]
    assert arrest["state"] == state
    assert arrest["rigid_since"] == 0.0
    assert arrest["at_rest_since"] == (0.0 if side < 0 else None)
    if side > 0:  # sliding at the exact net acceleration g − 2γ_w σ/(ρL)
        np.testing.assert_allclose(ds.velocity.values[-1], (g - 0.8) * 0.03, rtol=1e-9)


def test_a_sliding_channel_stops_when_its_deceleration_says():
    """v₀ = 0.1 uniform, g = 0.5 against walls of capacity 2·0.4 = 0.8: v = 0.1 − 0.3 t, at
    rest from t = 1/3 on (implicit Euler is exact for a constant deceleration); the snapshots
    every 0.1 s first see it at rest at t = 0.4."""
    ds = _run(0.5, v0=0.1, t_end=0.5, snapshots=6)
    arrest = ds.davinci.summary["arrest"]
    assert (arrest["state"], arrest["rigid_since"]) == ("at_rest", 0.0)
    assert arrest["at_rest_since"] == pytest.approx(0.4)
    np.testing.assert_allclose(ds.velocity.values[3], 0.1 - 0.3 * 0.3, rtol=1e-9)  # t = 0.3


def test_a_growing_plug_is_flowing_and_the_summary_travels_with_the_dataset(tmp_path):
    config = tomllib.loads("[material]\nfriction = 0.5\n" + UNIT_CHANNEL)
    ds = dv.run(config, out_dir=tmp_path / "o")
    summary = ds.davinci.summary
    assert summary["arrest"]["state"] == "flowing"
    assert summary["arrest"]["rigid_since"] is None
    assert summary == json.loads((tmp_path / "o" / "summary.json").read_text())
    import xarray as xr

    with xr.open_dataset(tmp_path / "o" / "result.nc") as stored:
        assert stored.davinci.summary == summary  # result.nc carries summary.json too
        del stored.attrs["summary"]  # an older file: recomputed from its config
        assert stored.davinci.summary["arrest"] == summary["arrest"]
