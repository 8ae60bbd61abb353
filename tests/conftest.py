import os
import sys
from pathlib import Path

import pytest

# brute-force references live beside the tests
sys.path.insert(0, str(Path(__file__).parent))

if os.environ.get("PYTEST_XDIST_WORKER"):
    import numba

    # the xdist workers already fill the cores: one thread each for the compiled loops that
    # run over numba's threads (solvers/plane/_dual_kernel.py), or their threads would spin
    # against each other; tests that compare thread counts set their own
    numba.set_num_threads(1)


def pytest_addoption(parser):
    # rewrite tests/regression/data from the current code instead of comparing against it
    parser.addoption(
        "--regen-regression",
        action="store_true",
        default=False,
        help="regenerate the stored regression outputs (tests/regression/data) from the "
        "current code, then skip the comparison",
    )


TIERS = ("exact", "convergence", "regression")


def pytest_collection_modifyitems(config, items):
    """Every test belongs to exactly one tier (docs/developer.md, "Tests"), which its module
    gives with ``pytestmark``; a test with none, or with two, is a collection error."""
    for item in items:
        tiers = {m.name for m in item.iter_markers() if m.name in TIERS}
        if len(tiers) != 1:
            raise pytest.UsageError(
                f"{item.nodeid}: needs exactly one tier marker of {TIERS}, has {sorted(tiers)}"
            )
