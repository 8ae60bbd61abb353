"""The lithostatic load of a channel (issue 12): σ_xx = P₀ + g_n ∫ρ dx' from x to the free
surface, exact for polynomial densities, equal in a run to the same load written out."""

import re

import numpy as np
import pytest
import xarray as xr
from cli_helpers import UNIT_CHANNEL, write

from davinci_fluids.cli import main
from davinci_fluids.errors import ConfigError
from davinci_fluids.io.config import parse_config
from davinci_fluids.model.material import lithostatic_stress
from davinci_fluids.model.profiles import Profile

pytestmark = pytest.mark.exact


@pytest.mark.parametrize(
    "density, weight_to_right, weight_to_left",
    [("1.5", lambda x: 1.5 * (1 - x), lambda x: 1.5 * x),
     ("1 + x", lambda x: (1 - x) + (1 - x**2) / 2, lambda x: x + x**2 / 2),
     ("2 - x**5", lambda x: 2 * (1 - x) - (1 - x**6) / 6, lambda x: 2 * x - x**6 / 6)],
)  # fmt: skip
def test_the_load_is_the_weight_above_plus_the_surcharge(density, weight_to_right, weight_to_left):
    x = np.sort(np.random.default_rng(3).uniform(0.0, 1.0, 40))
    for surface, weight in ((1.0, weight_to_right), (0.0, weight_to_left)):
        sigma = lithostatic_stress(Profile(density), surface=surface, gravity=9.81, surcharge=2.0)
        np.testing.assert_allclose(sigma(x=x), 2.0 + 9.81 * weight(x), rtol=1e-14, atol=1e-14)


CHANNEL = (
    """
[material]
density = 1.5
friction = 0.5
{load}
"""
    + UNIT_CHANNEL
)


def test_a_lithostatic_run_equals_the_run_with_the_load_written_out(tmp_path):
    loads = {"lithostatic": "[material.lithostatic]\ngravity = 10.0\nsurcharge = 1.0",
             "written": 'normal_stress = "1 + 1.5*10*(1 - x)"'}  # fmt: skip
    for name, load in loads.items():
        config = write(tmp_path, CHANNEL.format(load=load), f"{name}.toml")
        assert main(["run", str(config), "--out", str(tmp_path / name), "--quiet"]) == 0
    with (xr.open_dataset(tmp_path / "lithostatic/result.nc") as a,
          xr.open_dataset(tmp_path / "written/result.nc") as b):  # fmt: skip
        np.testing.assert_allclose(a.velocity.values, b.velocity.values, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(a.plug_id.values, b.plug_id.values)
        assert a.attrs["material_lithostatic_gravity"] == 10.0


@pytest.mark.parametrize(
    "change, key, message",
    [({"normal_stress": 2.0}, "material.normal_stress", "not with [material.lithostatic]"),
     ({"lithostatic": {"gravity": 0.0}}, "material.lithostatic.gravity", "greater than 0"),
     ({"lithostatic": {"gravity": 1.0, "surface": "top"}}, "material.lithostatic.surface",
      "must be one of")],
)  # fmt: skip
def test_a_bad_load_names_its_key(change, key, message):
    material = {"lithostatic": {"gravity": 9.81}, **change}
    with pytest.raises(ConfigError, match=re.escape(message)) as err:
        parse_config({"material": material})
    assert err.value.key == key


@pytest.mark.parametrize("geometry", [{"kind": "pipe", "radius": 1.0},
                                      {"kind": "duct", "shape": "disk", "radius": 1.0}])  # fmt: skip
def test_the_load_is_a_channels_only(geometry):
    with pytest.raises(ConfigError, match="a load across a channel's layer") as err:
        parse_config({"material": {"lithostatic": {"gravity": 9.81}}, "geometry": geometry,
                      "walls": {"type": "frictional", "friction": 0.5}})  # fmt: skip
    assert err.value.key == "material.lithostatic"
