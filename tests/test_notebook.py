"""The example notebook (issue 12) executes headless, and what it asserts holds: the paper's
t^(1/3) law at the maximum, the sweep's prefactors against (3γσx₀²/2ρα)^(1/3), matplotlib's
backend unchanged; and no cell writes to stderr (no warning on import, none from the run)
but the redraws of a run's progress bar."""

import re
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

pytestmark = pytest.mark.exact

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "study.ipynb"
#: a redraw of a run's text progress bar (tqdm's, desc "davinci")
PROGRESS = re.compile(r"^davinci: +\d+%\|.*\| \d+/\d+ \[")


def test_the_example_notebook_executes_without_errors_or_warnings(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), (
        "store the notebook without outputs: the test makes them"
    )
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()  # fmt: skip
    streams = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
               if o.output_type == "stream"]  # fmt: skip
    # the run's progress bar is drawn on stderr in a kernel once a run takes longer than its
    # delay (1.5 s, so only on a slow machine): its redraws are not warnings
    stderr = [line for o in streams if o.name == "stderr"
              for line in re.split(r"[\r\n]", o.text)
              if line.strip() and not PROGRESS.match(line)]  # fmt: skip
    assert not stderr
    text = "".join(o.text for o in streams)
    assert "law: 0.7211 t^(1/3): agrees" in text
    assert "backend unchanged: module://matplotlib_inline.backend_inline" in text
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if "image/png" in o.get("data", {})]  # fmt: skip
    assert len(images) == 4  # every figure is shown inline
