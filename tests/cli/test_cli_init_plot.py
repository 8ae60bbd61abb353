"""``davinci init KIND`` (a commented starter config that validates and runs) and ``davinci
plot DIR`` (every figure again from result.nc, chosen figures, times and formats)."""

import pytest
from cli_helpers import SMALL, write

from davinci_fluids import cli

pytestmark = pytest.mark.exact


@pytest.mark.parametrize("kind", cli.STARTER_KINDS)
def test_init_writes_a_starter_that_validates_and_never_overwrites(tmp_path, kind, capsys):
    path = tmp_path / f"{kind}.toml"
    assert cli.main(["init", kind, "--out", str(path)]) == 0
    text = path.read_text()
    assert f'kind = "{kind}"' in text and text.startswith("#")  # commented
    assert cli.main(["validate", str(path)]) == 0
    assert "valid" in capsys.readouterr().out
    path.write_text("mine")
    assert cli.main(["init", kind, "--out", str(path)]) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert path.read_text() == "mine"  # nothing on disk lost
    assert cli.main(["init", kind, "--out", str(path), "--force"]) == 0
    assert path.read_text() == text


def test_a_starter_runs(tmp_path):
    path = tmp_path / "channel.toml"
    assert cli.main(["init", "channel", "--out", str(path)]) == 0
    argv = ["run", str(path), "--out", str(tmp_path / "o"), "--quiet", "--set",
            "geometry.cells=100", "--set", "run.t_end=0.01", "--set", "output.figures=false"]  # fmt: skip
    assert cli.main(argv) == 0
    assert (tmp_path / "o" / "result.nc").is_file()


def test_plot_redraws_the_figures_chosen(tmp_path, capsys):
    config = write(tmp_path, SMALL + "[output]\nfigures = false\n")
    out = tmp_path / "o"
    assert cli.main(["run", str(config), "--out", str(out), "--quiet"]) == 0
    assert not list(out.glob("*.png"))
    assert cli.main(["plot", str(out)]) == 0
    assert {p.name for p in out.glob("*.png")} == {
        "profiles.png",
        "plug_growth.png",
        "plug_diagram.png",
    }
    assert cli.main(["plot", str(out), "--figure", "profiles", "--times", "0,0.05", "--format",
                     "pdf", "--format", "svg"]) == 0  # fmt: skip
    assert (out / "profiles.pdf").read_bytes().startswith(b"%PDF")
    assert b"<svg" in (out / "profiles.svg").read_bytes()[:2000]
    assert not (out / "plug_growth.pdf").exists()
    capsys.readouterr()
    assert cli.main(["plot", str(out), "--figure", "maps"]) == 2
    assert "'maps' is not a figure of this run; it has: profiles, plug_growth, plug_diagram" in (
        capsys.readouterr().err
    )
    assert cli.main(["plot", str(tmp_path / "nothing")]) == 2
