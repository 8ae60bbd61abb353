"""The documentation builds (issue 12): Sphinx with numpydoc renders the API reference from the
docstrings and the guides (MyST), with every warning an error: a broken cross-reference, a
docstring that does not parse or a guide left out of the table of contents fails here."""

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("sphinx")
pytest.importorskip("numpydoc")
pytest.importorskip("myst_parser")

pytestmark = pytest.mark.exact

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_the_docs_build_without_warnings(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-E", "-W", "--keep-going", "-q", "-b", "html",
         str(DOCS), str(tmp_path / "html")],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-4000:]
    api = (tmp_path / "html" / "api.html").read_text()
    for name in ("davinci_fluids.api.run", "davinci_fluids.studies.sweeps.sweep",
                 "davinci_fluids.prox.tv1d", "davinci_fluids.solvers.DuctSolver"):  # fmt: skip
        assert f'id="{name}"' in api, name  # rendered from its docstring
    assert (tmp_path / "html" / "THEORY.html").is_file()  # the conventions the guides cite
