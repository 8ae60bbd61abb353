"""``[parameters]`` (issue 12): named numbers the expressions use, stored with the run."""

import numpy as np
import pytest
import xarray as xr
from cli_helpers import UNIT_CHANNEL, write

from davinci_fluids.cli import main
from davinci_fluids.errors import ConfigError
from davinci_fluids.io.config import _inlined, inline_parameters, load_config
from davinci_fluids.model.profiles import Profile

pytestmark = pytest.mark.exact

NAMED = (
    """
[parameters]
P0 = 1.0
rho0 = 1.5
g = 10.0
H = 1.0
[material]
density = "rho0"
friction = 0.5
normal_stress = "P0 + rho0*g*(H - x)"
"""
    + UNIT_CHANNEL
)
NUMBERS = (
    """
[material]
density = 1.5
friction = 0.5
normal_stress = "1.0 + 1.5*10.0*(1.0 - x)"
"""
    + UNIT_CHANNEL
)


def test_a_run_with_parameters_equals_the_run_with_their_numbers_and_stores_them(tmp_path):
    for name, text in (("named", NAMED), ("numbers", NUMBERS)):
        path = write(tmp_path, text, f"{name}.toml")
        assert main(["run", str(path), "--out", str(tmp_path / name), "--quiet"]) == 0
    with (xr.open_dataset(tmp_path / "named/result.nc") as a,
          xr.open_dataset(tmp_path / "numbers/result.nc") as b):  # fmt: skip
        np.testing.assert_array_equal(a.velocity.values, b.velocity.values)
        assert {k: a.attrs[k] for k in a.attrs if k.startswith("parameters_")} == {
            "parameters_P0": 1.0,
            "parameters_rho0": 1.5,
            "parameters_g": 10.0,
            "parameters_H": 1.0,
        }
        assert 'normal_stress = "P0 + rho0*g*(H - x)"' in a.attrs["config"]  # as written
    stored = load_config(tmp_path / "named" / "config.toml")
    assert stored.parameters == {"P0": 1.0, "rho0": 1.5, "g": 10.0, "H": 1.0}


def test_set_changes_a_parameter_as_editing_the_file_would(tmp_path):
    edited = NAMED.replace("rho0 = 1.5", "rho0 = 2.5")
    assert main(["run", str(write(tmp_path, NAMED)), "--set", "parameters.rho0=2.5", "--out",
                 str(tmp_path / "set"), "--quiet"]) == 0  # fmt: skip
    assert main(["run", str(write(tmp_path, edited, "edited.toml")), "--out",
                 str(tmp_path / "edited"), "--quiet"]) == 0  # fmt: skip
    with (xr.open_dataset(tmp_path / "set/result.nc") as a,
          xr.open_dataset(tmp_path / "edited/result.nc") as b):  # fmt: skip
        xr.testing.assert_identical(a.load(), b.load())
        assert a.attrs["parameters_rho0"] == 2.5


def test_inlining_keeps_precedence_and_leaves_other_names_and_text_alone():
    x = np.linspace(0.1, 2.0, 7)
    for text, params in [("x**a", {"a": -1.5}), ("-a**2 + x", {"a": 3.0}),
                         ("a*x - b/x", {"a": 2.0, "b": -0.5}), ("where(x < c, 1, 0)", {"c": 1.0})]:  # fmt: skip
        inlined = _inlined(text, params)
        assert not any(name in inlined for name in params)
        expected = eval(text, {"where": np.where}, {"x": x, **params})  # noqa: S307 - a test's literal
        np.testing.assert_allclose(Profile(inlined)(x=x), expected, rtol=1e-15)
    assert _inlined("1 - x**2", {"a": 1.0}) == "1 - x**2"  # untouched when no name is used
    assert _inlined("not an (expression", {"a": 1.0}) == "not an (expression"


def test_only_profile_fields_are_inlined(tmp_path):
    config = load_config(write(tmp_path, NAMED.replace("[output]\n", '[output]\ndir = "g"\n')))
    resolved = inline_parameters(config)
    assert resolved.output.dir == "g"  # a name, not an expression
    assert resolved.material.normal_stress == "1.0 + 1.5 * 10.0 * (1.0 - x)"
    assert resolved.material.density == "1.5"


@pytest.mark.parametrize(
    "item, message",
    [("parameters.x=1", "parameters.x: 'x' is a coordinate, a constant or a function"),
     ("parameters.sqrt=1", "parameters.sqrt: 'sqrt' is a coordinate"),
     ("parameters.g=true", "parameters.g: must be a finite number, got True"),
     ("parameters.g=nan", "parameters.g: must be a finite number"),
     ("parameters.lambda=1", "parameters.lambda: a parameter name is a plain name")],
)  # fmt: skip
def test_a_bad_parameter_is_one_error_naming_it(tmp_path, item, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
        load_config(write(tmp_path, NAMED), [item])


def test_an_unknown_name_is_still_named_with_its_key(tmp_path, capsys):
    assert main(["validate", str(write(tmp_path, NAMED.replace("rho0*g", "rho0*gg")))]) == 2
    err = capsys.readouterr().err
    assert err.startswith("davinci: error: material.normal_stress: unknown name 'gg'")
