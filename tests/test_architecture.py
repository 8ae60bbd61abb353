"""The layering promises of docs/developer.md, checked on the source itself."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import import_graph  # noqa: E402

pytestmark = pytest.mark.exact

GRAPH = import_graph.module_imports(ROOT / "src")


def test_no_import_cycles():
    assert import_graph.cycles(GRAPH) == []


def test_the_time_loop_imports_no_concrete_solver_or_diagnostic():
    loop = {"davinci_fluids.simulation.simulation", "davinci_fluids.simulation.trackers",
            "davinci_fluids.simulation.dataset", "davinci_fluids.simulation.schedules",
            "davinci_fluids.simulation.checkpoint"}  # fmt: skip
    for module in loop:
        concrete = {d for d in GRAPH[module] if d.startswith("davinci_fluids.solvers.")
                    and d != "davinci_fluids.solvers.base"}  # fmt: skip
        assert not concrete, (module, concrete)
        assert "davinci_fluids.simulation.plug_trackers" not in GRAPH[module]
        assert not {d for d in GRAPH[module] if d.startswith("davinci_fluids.io")}


@pytest.mark.parametrize(
    "lower, upper",
    [
        ("grids", ("solvers", "simulation", "io", "api", "prox", "analysis", "plotting")),
        ("model", ("solvers", "simulation", "io", "api", "prox", "plotting")),
        ("prox", ("model", "solvers", "simulation", "io", "analysis", "domains")),
        ("analysis", ("solvers", "simulation", "io", "prox")),
        ("solvers", ("simulation", "io", "api", "cli")),
        ("simulation", ("io", "api", "cli", "plotting")),
        ("plotting", ("solvers", "simulation", "io", "prox")),
    ],
)
def test_layers_import_only_downwards(lower, upper):
    """Physics, discretisation, loop and I/O kept apart (STYLE.md lesson 1)."""
    for module, deps in GRAPH.items():
        if import_graph.layer(module) != lower:
            continue
        bad = {d for d in deps if import_graph.layer(d) in upper}
        assert not bad, (module, bad)


def test_importing_and_running_leaves_the_matplotlib_backend_alone(tmp_path):
    code = (
        "import matplotlib; matplotlib.use('svg');"
        "import davinci_fluids as dv;"
        f"dv.run({{'geometry': {{'cells': 50}}, 'run': {{'t_end': 0.01}}}}, out_dir={str(tmp_path)!r});"
        "import matplotlib as m; print(m.get_backend())"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "svg"
    assert (tmp_path / "profiles.png").stat().st_size > 0  # figures drawn without pyplot


#: modules a validation must not execute: about a second of start-up together (benchmarks/RESULTS.md)
OUTPUT_STACK = ("xarray", "pandas", "matplotlib")
SCIPY_ANALYSIS = ("scipy.ndimage", "scipy.sparse", "scipy.optimize")


@pytest.mark.parametrize(
    "kind, heavy",
    [
        ("channel", OUTPUT_STACK + SCIPY_ANALYSIS),
        ("duct", OUTPUT_STACK + SCIPY_ANALYSIS),
        ("pipe", OUTPUT_STACK + SCIPY_ANALYSIS),
        # the plane's build tabulates its equation of state with SciPy's splines
        ("plane", OUTPUT_STACK),
    ],
)
def test_davinci_validate_loads_no_analysis_or_output_stack(tmp_path, kind, heavy):
    """`davinci validate` builds every object of the run but imports none of xarray, pandas
    or matplotlib, nor (but for the plane) SciPy's ndimage, sparse or optimize
    (davinci_fluids._lazy: a lazy module is in sys.modules only once it is imported)."""
    from davinci_fluids.cli import main

    assert main(["init", kind, "--out", str(tmp_path / "c.toml")]) == 0
    code = (
        "import sys; from davinci_fluids.cli import main;"
        f"rc = main(['validate', {str(tmp_path / 'c.toml')!r}]);"
        f"print(rc, [m for m in {heavy!r} if m in sys.modules])"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.split("\n")[-2] == "0 []", res.stdout + res.stderr


def test_a_lazy_module_runs_on_first_use_and_a_missing_one_fails_at_once():
    code = (
        "import sys; from davinci_fluids._lazy import lazy_module;"
        "m = lazy_module('fractions'); before = 'fractions' in sys.modules;"
        "value = m.Fraction(1, 3) + m.Fraction(1, 6);"
        "print(before, 'fractions' in sys.modules, value, lazy_module('fractions') is sys.modules['fractions'])"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.split() == ["False", "True", "1/2", "True"]
    from davinci_fluids._lazy import lazy_module

    with pytest.raises(ModuleNotFoundError):
        lazy_module("davinci_fluids_no_such_module")


def test_a_lazy_module_first_used_by_many_threads_at_once_is_imported_once(tmp_path):
    """Python 3.11's LazyLoader hands a second thread an empty module while the first runs
    its code (davinci_fluids._lazy); this one makes every thread wait for the one import."""
    (tmp_path / "slow_module.py").write_text(
        "import time\nCOUNT = globals().get('COUNT', 0) + 1\ntime.sleep(0.3)\nVALUE = 42\n"
    )
    code = (
        "import sys, threading; sys.path.insert(0, sys.argv[1]);"
        "from davinci_fluids._lazy import lazy_module;"
        "m = lazy_module('slow_module'); out = [];"
        "ts = [threading.Thread(target=lambda: out.append(m.VALUE)) for _ in range(8)];"
        "[t.start() for t in ts]; [t.join() for t in ts];"
        "print(out, sys.modules['slow_module'].COUNT)"
    )
    res = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True,
                         text=True, check=True)  # fmt: skip
    assert res.stdout.split("]")[0] + "]" == str([42] * 8), res.stdout + res.stderr
    assert res.stdout.split()[-1] == "1"  # executed once
