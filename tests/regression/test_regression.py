"""Behaviour kept: small configs, run with the current code, must reproduce stored outputs.

Each ``configs/<stem>.toml`` is run through the Python API and compared with
``data/<stem>/`` (``result.nc``, ``plugs.csv``, ``summary.json``, generated at commit a370988
with its CLI) by ``tools/compare_outputs.py``: everything stored must still be there, exact
solvers must agree to 1e-12 of each variable's scale, ducts to 1e-6 with equal plug maps.

``pytest tests/regression --regen-regression`` rewrites ``data/`` from the current code
instead (do that only for an intended change of behaviour, and say so in the commit).
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from cf_helpers import undescribed

# The package is being restructured: its entry points are imported here only, so that a move
# is a one-place edit.
from davinci_fluids.api import run
from davinci_fluids.io.config import load_config

pytestmark = pytest.mark.regression

HERE = Path(__file__).resolve().parent
CONFIG_DIR = HERE / "configs"
DATA_DIR = HERE / "data"
COMPARE_PATH = HERE.parents[1] / "tools" / "compare_outputs.py"
#: the run products that are stored and compared (figures and config.toml are not)
STORED = ("result.nc", "plugs.csv", "summary.json")
CONFIGS = sorted(CONFIG_DIR.glob("*.toml"))


def _load_compare():
    """tools/compare_outputs.py, loaded by path (tools/ is not a package)."""
    spec = importlib.util.spec_from_file_location("compare_outputs", COMPARE_PATH)
    module = importlib.util.module_from_spec(spec)
    # dataclasses resolve their module through sys.modules while the class is built
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


compare = _load_compare()


def _store(out: Path, ref: Path) -> None:
    """Replace the stored outputs ``ref`` by the products of the run in ``out``."""
    shutil.rmtree(ref, ignore_errors=True)
    ref.mkdir(parents=True)
    for name in STORED:
        shutil.copy2(out / name, ref / name)


@pytest.mark.regression
@pytest.mark.parametrize("config_path", CONFIGS, ids=lambda p: p.stem)
def test_config_reproduces_stored_outputs(config_path, tmp_path, request):
    out = tmp_path / "out"
    run(load_config(config_path), out_dir=out)
    # every variable and coordinate says what it is (CF conventions, issue 12)
    assert undescribed(out / "result.nc") == [], config_path.name
    ref = DATA_DIR / config_path.stem
    if request.config.getoption("--regen-regression", default=False):
        _store(out, ref)
        pytest.skip(f"regenerated {ref.relative_to(HERE.parents[1])}")
    if not ref.is_dir():
        pytest.fail(
            f"no stored outputs in {ref}; create them with "
            "`python -m pytest tests/regression --regen-regression`"
        )
    result = compare.compare_dirs(ref, out)
    report = compare.format_report(result)
    print(f"{config_path.stem}:\n{report}")  # the largest deviations, shown with -s or -rA
    assert not result.differences, f"{config_path.name}: behaviour changed\n{report}"


@pytest.mark.regression
def test_every_config_has_stored_outputs():
    stems = {p.stem for p in CONFIGS}
    stored = {p.name for p in DATA_DIR.iterdir() if p.is_dir()}
    assert stems == stored, (
        f"configs without stored outputs: {sorted(stems - stored)}; "
        f"stored outputs without a config: {sorted(stored - stems)}"
    )
    for stem in stored:
        missing = [n for n in STORED if not (DATA_DIR / stem / n).is_file()]
        assert not missing, f"data/{stem} lacks {missing}"


# --- the comparison itself: it must notice what it promises to notice ---------------------


def _copy(stem: str, dest: Path) -> Path:
    shutil.copytree(DATA_DIR / stem, dest)
    return dest


def _rewrite_nc(directory: Path, change) -> None:
    """Rewrite ``directory/result.nc`` through xarray after ``change(ds)``."""
    ds = compare._open(directory / "result.nc")
    ds = change(ds) or ds
    ds.to_netcdf(directory / "result.nc", engine="h5netcdf")


def _nudge(ds, name: str, fraction: float, index=0) -> None:
    """Move one finite value of ``ds[name]`` by ``fraction`` of the variable's scale."""
    values = ds[name].values
    flat = np.flatnonzero(np.isfinite(values))[index]
    values.flat[flat] += fraction * compare._scale(values)


@pytest.mark.regression
def test_compare_accepts_a_rewritten_copy(tmp_path):
    new = _copy("channel_profiles", tmp_path / "new")
    _rewrite_nc(new, lambda ds: None)
    assert compare.compare_outputs(DATA_DIR / "channel_profiles", new) == []


@pytest.mark.regression
@pytest.mark.parametrize(
    ("stem", "fraction", "flagged"),
    [
        ("channel_profiles", 1e-14, False),
        ("channel_profiles", 1e-10, True),
        ("duct_disk", 1e-8, False),
        ("duct_disk", 1e-5, True),
    ],
)
def test_compare_tolerance_on_floats(tmp_path, stem, fraction, flagged):
    new = _copy(stem, tmp_path / "new")
    _rewrite_nc(new, lambda ds: _nudge(ds, "velocity", fraction, index=-1))
    result = compare.compare_dirs(DATA_DIR / stem, new)
    assert bool(result.differences) == flagged, result.differences
    assert result.largest(1)[0].where == "result.nc variable 'velocity'"


@pytest.mark.regression
@pytest.mark.parametrize(
    "change",
    [
        pytest.param(lambda ds: ds.drop_vars("kinetic_energy"), id="variable-missing"),
        pytest.param(lambda ds: ds.assign_attrs(status="failed"), id="attribute-changed"),
        pytest.param(
            lambda ds: ds.assign_attrs(config=ds.attrs["config"].replace("0.5", "0.25")),
            id="config-changed",
        ),
        pytest.param(
            lambda ds: ds.assign(plug_id=ds.plug_id.where(ds.plug_id != 1, 2)), id="plug-map"
        ),
        pytest.param(lambda ds: ds.assign(velocity=ds.velocity.fillna(0.0)), id="nan-places"),
    ],
)
def test_compare_flags_changes_in_result_nc(tmp_path, change):
    new = _copy("duct_mask", tmp_path / "new")
    _rewrite_nc(new, change)
    assert compare.compare_outputs(DATA_DIR / "duct_mask", new)


@pytest.mark.regression
def test_compare_allows_additions_and_versions(tmp_path):
    new = _copy("channel_fronts", tmp_path / "new")
    _rewrite_nc(
        new,
        lambda ds: ds.assign(extra=ds.velocity * 2).assign_attrs(
            version="9.9", davinci_fluids_version="9.9", config=ds.attrs["config"] + "\n"
        ),
    )
    summary = json.loads((new / "summary.json").read_text())
    summary.update(version="9.9", extra_key=1)
    (new / "summary.json").write_text(json.dumps(summary))
    assert compare.compare_outputs(DATA_DIR / "channel_fronts", new) == []


@pytest.mark.regression
def test_compare_flags_changes_in_csv_and_summary(tmp_path):
    ref = DATA_DIR / "pipe_frictional"
    new = _copy("pipe_frictional", tmp_path / "new")
    lines = (new / "plugs.csv").read_text().splitlines()
    (new / "plugs.csv").write_text("\n".join(lines[:-1]) + "\n")  # a plug record lost
    summary = json.loads((new / "summary.json").read_text())
    del summary["events"]
    (new / "summary.json").write_text(json.dumps(summary))
    differences = compare.compare_outputs(ref, new)
    assert any(d.startswith("plugs.csv") for d in differences), differences
    assert any(d.startswith("summary.json.events") for d in differences), differences


@pytest.mark.regression
def test_compare_duct_diagnostics_are_notes_within_the_certificate(tmp_path):
    # another iteration count or gap below the tolerance is the same certified answer
    new = _copy("duct_disk", tmp_path / "new")
    _rewrite_nc(
        new,
        lambda ds: ds.assign(step_iterations=ds.step_iterations + 7, step_gap=ds.step_gap / 2),
    )
    result = compare.compare_dirs(DATA_DIR / "duct_disk", new)
    assert result.differences == []
    assert any(n.startswith("step_iterations") for n in result.notes), result.notes


@pytest.mark.regression
def test_compare_flags_a_duct_gap_above_the_tolerance(tmp_path):
    new = _copy("duct_disk", tmp_path / "new")
    _rewrite_nc(new, lambda ds: ds.assign(step_gap=ds.step_gap * 0 + 2e-8))
    differences = compare.compare_outputs(DATA_DIR / "duct_disk", new)
    assert any("certificate does not hold" in d for d in differences), differences
