"""`davinci info DIR` (issue 12): what a run was, read from its own files."""

import pytest
from cli_helpers import SMALL, davinci, write

pytestmark = pytest.mark.exact

CASE = SMALL + "[output]\nfigures = false\n"


def test_info_reports_status_integrity_fits_and_config(tmp_path):
    out = tmp_path / "out"
    assert davinci("run", str(write(tmp_path, CASE)), "--out", str(out), "--quiet").returncode == 0
    res = davinci("info", str(out))
    assert res.returncode == 0, res.stderr
    text = res.stdout
    assert text.splitlines()[0] == f"{out}: complete (every output matches its manifest hash)"
    assert "method grid, t_end 0.05 s, 6 snapshots, 50 steps" in text
    assert "plug 0 (interior): half_width" in text and "agrees" in text  # the fit and verdict
    assert "    friction = 0.5" in text  # the stored config
    # a changed output is reported, not hidden
    (out / "plugs.csv").write_text("time,plug_id\n")
    res = davinci("info", str(out))
    assert res.returncode == 0 and "manifest problems" in res.stdout.splitlines()[0]


def test_info_on_a_directory_without_a_run_is_one_line(tmp_path):
    res = davinci("info", str(tmp_path))
    assert res.returncode == 2
    assert res.stderr.strip() == (
        f"davinci: error: DIR: {tmp_path} holds no run (no result.nc); give the --out of a run"
    )
