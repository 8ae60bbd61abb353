"""Issue 11, item 2: growth fits that never mislead.

The fit window comes from the events, the plug from a seed of v₀ matched by position, the
uncertainty from a measurement model checked here by Monte Carlo, and the verdict against the
law is stated (``law_status``, ``law_note``).
"""

from __future__ import annotations

import functools
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

import davinci_fluids as dv
from davinci_fluids.analysis.growth import (
    End,
    fit_power_law,
    prefactor_at_exponent,
    seeds_1d,
    seeds_2d,
)
from davinci_fluids.cli import growth_fit_lines

pytestmark = pytest.mark.exact

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _summary(config: dict, tmp: Path) -> dict:
    dv.run(config, out_dir=tmp)
    return json.loads((tmp / "summary.json").read_text())


def _example(name: str, **run) -> dict:
    config = tomllib.loads((EXAMPLES / name).read_text())
    config["output"] = {"figures": False}
    config["run"].update(run)
    return config


# --- the fit and its uncertainty ------------------------------------------------------------
def test_an_exact_power_law_is_fitted_exactly():
    t = np.geomspace(0.01, 0.3, 12)
    fit = fit_power_law(t, 0.7 * t ** (1 / 3), 1e-3)
    assert fit.exponent == pytest.approx(1 / 3, abs=1e-12)
    assert fit.prefactor == pytest.approx(0.7, rel=1e-12)
    assert fit.reduced_chi2 < 1e-20
    a, _ = prefactor_at_exponent(t, 0.7 * t ** (1 / 3), 1e-3, 1 / 3)
    assert a == pytest.approx(0.7, rel=1e-12)


def test_the_standard_errors_are_the_scatter_of_the_estimates():
    """Monte Carlo: sizes with Gaussian errors of the stated size; the reported standard errors
    match the spread of the fitted exponents and prefactors over 2000 trials (to 10 %), and a
    2σ interval covers the truth about 95 % of the time."""
    rng = np.random.default_rng(7)
    t = np.geomspace(0.01, 0.2, 10)
    truth = 0.5 * t**0.4
    delta = 2e-3
    fits = [
        fit_power_law(t, truth + delta * rng.standard_normal(t.size), delta) for _ in range(2000)
    ]
    beta = np.array([f.exponent for f in fits])
    pre = np.array([f.prefactor for f in fits])
    beta_err = np.median([f.exponent_error for f in fits])
    pre_err = np.median([f.prefactor_error for f in fits])
    assert np.std(beta) == pytest.approx(beta_err, rel=0.1)
    assert np.std(pre) == pytest.approx(pre_err, rel=0.1)
    covered = np.mean([abs(f.exponent - 0.4) <= 2 * f.exponent_error for f in fits])
    assert 0.93 <= covered <= 0.99


# --- seeds ------------------------------------------------------------------------------
def test_the_seeds_of_a_profile_are_its_extrema_and_its_ends():
    v0 = lambda x: np.sin(3 * np.pi * x)  # noqa: E731  extrema at ±1/6, ±1/2, ±5/6
    one = lambda x: np.ones_like(x)  # noqa: E731
    seeds = seeds_1d(initial=v0, traction=lambda x: 0.5 * one(x), density=one,
                     domain=(-1.0, 1.0), cells=200, ends=(End("free"), End("free")))  # fmt: skip
    inner = sorted(s.position for s in seeds if s.kind == "extremum")
    np.testing.assert_allclose(inner, [-5 / 6, -1 / 2, -1 / 6, 1 / 6, 1 / 2, 5 / 6], atol=1e-6)
    # c₂ = 9π²/2 at each: l = (3γσ/(2ρc₂))^(1/3)
    for s in seeds:
        if s.kind == "extremum":
            assert s.prefactor == pytest.approx(np.cbrt(3 * 0.5 / (9 * np.pi**2)), rel=1e-6)
    # the free ends have slope ±3π: w = (2γσ t/(ρ|s|))^(1/2)
    ends = [s for s in seeds if s.kind == "free_end"]
    assert [s.side for s in ends] == ["left", "right"]
    assert ends[0].prefactor == pytest.approx(np.sqrt(1 / (3 * np.pi)), rel=1e-6)


def test_a_wall_holds_its_plug_only_when_it_can():
    """v₀ = x, γσ = 5x, right wall at v = 1: w = 5t; with γ_w < γ the wall cannot hold the
    plug and no law is claimed; a wall moving at another speed seeds nothing."""
    kw = dict(initial=lambda x: x, traction=lambda x: 5 * x, density=np.ones_like,
              domain=(0.0, 1.0), cells=100)  # fmt: skip
    held = seeds_1d(**kw, ends=(End("free"), End("frictional", 5.0, 1.0)))
    wall = [s for s in held if s.kind == "wall"]
    assert len(wall) == 1 and wall[0].prefactor == pytest.approx(5.0, rel=1e-9)
    assert wall[0].exponent == 1.0
    weak = seeds_1d(**kw, ends=(End("free"), End("frictional", 4.0, 1.0)))
    wall = [s for s in weak if s.kind == "wall"]
    assert wall[0].exponent is None and "cannot hold" in wall[0].note
    other = seeds_1d(**kw, ends=(End("free"), End("frictional", 5.0, 2.0)))
    assert not [s for s in other if s.kind == "wall"]


def test_one_seed_for_an_extremum_between_cells():
    """A paraboloid centred on a grid vertex ties four cells: one seed, at the centre."""
    x = (np.arange(16) + 0.5) / 8 - 1.0
    X, Y = np.meshgrid(x, x, indexing="ij")
    mask = X**2 + Y**2 < 1.0
    seeds = seeds_2d(initial=lambda x, y: 1 - 2 * (x**2 + y**2),
                     traction=lambda x, y: 0.5 + 0 * x, density=lambda x, y: 1 + 0 * x,
                     mask=mask, X=X, Y=Y, cell_size=0.125, extent=2.0)  # fmt: skip
    assert len(seeds) == 1
    np.testing.assert_allclose(seeds[0].position, (0.0, 0.0), atol=1e-9)
    # isotropic, k = 2: R = (2γp t/(ρk))^(1/3)
    assert seeds[0].prefactor == pytest.approx(np.cbrt(0.5), rel=1e-6)


# --- the cases of the issue -------------------------------------------------------------
def _wall_case(cells: int) -> dict:
    """v₀ = x, σ = 10x, γ = γ_w = 0.5, free bottom, top wall at 1: the wall plug is w = 5t
    exactly, until it fills the channel at t = 0.2."""
    return {
        "material": {"density": 1.0, "friction": 0.5, "normal_stress": "10*x"},
        "forcing": {"gravity": 0.0},
        "geometry": {"kind": "channel", "x": [0.0, 1.0], "cells": cells},
        "walls": {"left": {"type": "free"},
                  "right": {"type": "frictional", "friction": 0.5, "velocity": 1.0}},
        "initial": {"velocity": "x"},
        "run": {"t_end": 0.3, "dt": 0.1 / cells, "snapshots": 31},
        "output": {"figures": False},
    }  # fmt: skip


@pytest.mark.parametrize("cells", [50, 100, 200, 400])
def test_the_wall_plug_is_fitted_as_5t_at_every_resolution(cells, tmp_path):
    fits = _summary(_wall_case(cells), tmp_path)["plugs"]
    assert len(fits) == 1  # the same one fit at every N: the plug held by the moving wall
    fit = fits[0]
    assert (fit["seed"], fit["size"], fit["window_end"]) == ("wall", "width", "fills")
    assert fit["fit_time_range"][1] < 0.2  # it fills the channel at t = 0.2: the window stops
    assert fit["law_status"] == "agrees"
    assert abs(fit["fit_exponent"] - 1.0) <= 2 * fit["fit_exponent_error"]
    assert abs(fit["fit_prefactor"] - 5.0) <= 2 * fit["fit_prefactor_error"]
    assert fit["analytic_prefactor"] == pytest.approx(5.0, rel=1e-9)
    # a real constraint that tightens with the grid (0.18 at N = 50, 0.024 at N = 400)
    assert fit["fit_prefactor_error"] < 12.0 / cells


@functools.cache
def _merging(**run) -> tuple[dict, list]:
    import tempfile

    out = Path(tempfile.mkdtemp()) / "out"
    summary = _summary(_example("merging_plugs.toml", **run), out)
    return summary, summary["events"]


def test_the_merging_fits_stop_before_the_merges_and_say_why_they_miss_the_law():
    summary, events = _merging()
    fits = summary["plugs"]
    assert len(fits) == 6  # one per extremum of v₀
    first_merge = {}
    for t, kind, ids in events:
        for pid in ids:
            if kind == "merge":
                first_merge.setdefault(pid, t)
    for fit in fits:
        assert fit["window_end"] == "merge or split"
        assert fit["fit_time_range"][1] < first_merge[fit["plug_id"]]
        # inside this window the plugs outgrow the parabola behind the t^(1/3) law (even the
        # law's own size at the window's end is past that range), and the summary says so
        assert fit["law_status"] == "disagrees"
        assert "small-size limit" in fit["law_note"]
        end = fit["fit_time_range"][1]
        assert fit["law_range"] < fit["analytic_prefactor"] * end ** (1 / 3)


def test_inside_the_law_range_the_merging_plugs_follow_one_third():
    """The same profile, sampled early (dt = 1e-5 to t = 6e-4, inside every plug's law range):
    all six fits agree with l = (3γσ t/(2ρc₂))^(1/3), exponent and prefactor."""
    summary, _ = _merging(t_end=6e-4, dt=1e-5, snapshots=31)
    fits = summary["plugs"]
    assert len(fits) == 6
    for fit in fits:
        assert fit["law_status"] == "agrees", fit
        assert abs(fit["fit_exponent"] - 1 / 3) <= 2 * fit["fit_exponent_error"]
        # tight enough to exclude the long window's 0.42–0.54 (errors: scatter and a common
        # half-cell edge bias, 0.022–0.026 on the exponent, 5 % on the prefactor)
        assert fit["fit_exponent_error"] < 0.03
        a, err = fit["prefactor_at_analytic_exponent"], fit["prefactor_at_analytic_exponent_error"]
        assert abs(a - fit["analytic_prefactor"]) <= 2 * err and err < 0.06 * a


def test_the_duct_paraboloid_reports_its_central_plug_against_the_axisymmetric_law(tmp_path):
    """At t_end = 0.5 the central plug covers ~240 cells at its first record: it is reported
    (matched to the maximum of v₀, not dropped as "born large"), and the stagnant patches by
    the wall, which grew from no extremum, are not fitted.  dt = 5e-3 keeps it quick.  A
    disagreement would be stated: test_the_summary_lines_carry_the_window_the_errors_and_the_verdict."""
    fits = _summary(_example("duct_paraboloid.toml", t_end=0.5, dt=5e-3), tmp_path)["plugs"]
    assert len(fits) == 1
    fit = fits[0]
    np.testing.assert_allclose(fit["origin"], (0.0, 0.0), atol=0.02)
    assert fit["analytic_law"].startswith("isotropic extremum")
    assert fit["analytic_prefactor"] == pytest.approx(np.cbrt(2 * 0.5 * 0.25 / 0.5), rel=1e-6)
    assert abs(fit["fit_exponent"] - 1 / 3) <= 2 * fit["fit_exponent_error"]
    # measured by its sub-cell edge it agrees with the law (A = 0.7885 ± 0.0050 against
    # 0.7937); by its fused cells the prefactor was 6 % low, 6.6 standard errors off
    assert fit["size"] == "subcell_equivalent_radius"
    assert fit["law_status"] == "agrees"
    a, err = fit["prefactor_at_analytic_exponent"], fit["prefactor_at_analytic_exponent_error"]
    assert abs(a - fit["analytic_prefactor"]) <= 2 * err and err < 0.02 * a


def test_the_summary_lines_carry_the_window_the_errors_and_the_verdict():
    fit = {
        "plug_id": 2, "kind": "interior", "size": "half_width", "fit_prefactor": 0.3,
        "fit_prefactor_error": 0.01, "fit_exponent": 0.45, "fit_exponent_error": 0.02,
        "fit_time_range": [0.01, 0.2], "fit_points": 20, "window_end": "merge or split",
        "analytic_prefactor": 0.2, "analytic_exponent": 1 / 3,
        "prefactor_at_analytic_exponent": 0.25, "prefactor_at_analytic_exponent_error": 0.004,
        "law_status": "disagrees", "law_note": "the law is the small-size limit",
    }  # fmt: skip
    lines = growth_fit_lines(fit)
    assert "± 0.02" in lines[0] and "[0.01, 0.2]" in lines[0] and "merge or split" in lines[0]
    assert lines[1].endswith("disagrees")
    assert lines[2].startswith("    warning:") and "small-size limit" in lines[2]
