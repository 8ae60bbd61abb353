"""The run lifecycle against the reproducers of issue 9: nothing lost, nothing wrong, nothing
run from a file in the run directory (docs/reliability.md)."""

import json
import os
import pickle
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr
from cli_helpers import davinci, write

from davinci_fluids.api import build_simulation
from davinci_fluids.io.config import config_to_toml, load_config
from davinci_fluids.io.rundir import RunLock, read_manifest

pytestmark = pytest.mark.exact

SMALL = """
[material]
friction = 0.5
[forcing]
gravity = 1.0
[geometry]
cells = 120
[initial]
velocity = "1 - 0.5*(x/0.5)**2"
[run]
t_end = 0.03
dt = 1e-3
snapshots = 4
[output]
figures = false
"""


def _velocity(out):
    with xr.open_dataset(out / "result.nc", engine="h5netcdf") as ds:
        return ds.velocity.values.copy(), ds.attrs["status"]


def test_a_complete_run_has_a_manifest_that_verifies(tmp_path):
    out = tmp_path / "out"
    assert davinci("run", str(write(tmp_path, SMALL)), "--out", str(out)).returncode == 0
    manifest = read_manifest(out)
    assert manifest.status == "complete" and manifest.verify(out) == []
    assert {"result.nc", "plugs.csv", "summary.json"} <= set(manifest.files)
    assert not (out / "checkpoint.npz").exists()
    res = davinci("run", "--resume", str(out))
    assert res.returncode == 0 and "already complete" in res.stderr
    # an output lost after the run: resume says what is missing instead of "complete"
    (out / "result.nc").unlink()
    res = davinci("run", "--resume", str(out))
    assert res.returncode == 2 and "result.nc is missing" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_a_finished_loop_without_outputs_is_completed_by_resume(tmp_path):
    """The state of a run killed while writing its outputs: the loop's checkpoint says it
    finished, and no result.nc exists yet.  Resume rebuilds the outputs, bitwise."""
    cfg = write(tmp_path, SMALL)
    reference = tmp_path / "ref"
    assert davinci("run", str(cfg), "--out", str(reference)).returncode == 0
    out = tmp_path / "out"
    config = load_config(cfg)
    sim = build_simulation(config, checkpoint_dir=out)
    sim.run()  # the checkpoint now holds the finished loop; nothing else is written
    (out / "config.toml").write_text(config_to_toml(config))
    assert not (out / "result.nc").exists()
    res = davinci("run", "--resume", str(out), "--quiet")
    assert res.returncode == 0, res.stderr
    np.testing.assert_array_equal(_velocity(out)[0], _velocity(reference)[0])
    assert read_manifest(out).verify(out) == []


def test_resume_refuses_an_edited_config_and_names_the_change(tmp_path):
    cfg = write(tmp_path, SMALL)
    out = tmp_path / "out"
    config = load_config(cfg)
    build_simulation(config, checkpoint_dir=out).run()
    stored = config_to_toml(config)
    (out / "config.toml").write_text(stored.replace("friction = 0.5", "friction = 0.6"))
    res = davinci("run", "--resume", str(out))
    assert res.returncode == 2
    assert "material.friction: 0.5 -> 0.6" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_resume_refuses_a_swapped_mask(tmp_path):
    np.save(tmp_path / "section.npy", np.pad(np.ones((10, 10), bool), 3))
    text = (
        '[geometry]\nkind = "duct"\nshape = "mask"\nmask = "section.npy"\n'
        '[initial]\nvelocity = "1 - x"\n[run]\nt_end = 0.01\ndt = 0.005\nsnapshots = 2\n'
        "[output]\nfigures = false\n"
    )
    cfg = write(tmp_path, text)
    out = tmp_path / "out"
    config = load_config(cfg)
    build_simulation(config, checkpoint_dir=out).run()
    (out / "config.toml").write_text(config_to_toml(config))
    np.save(tmp_path / "section.npy", np.pad(np.ones((11, 9), bool), 3))  # same name, new mask
    res = davinci("run", "--resume", str(out))
    assert res.returncode == 2 and "geometry.mask" in res.stderr and "changed" in res.stderr


class _Payload:
    def __init__(self, target):
        self.target = target

    def __reduce__(self):
        return (open, (self.target, "w"))


@pytest.mark.parametrize("content", ["pickle", "empty", "truncated", "random"])
def test_a_crafted_or_broken_checkpoint_is_refused_and_never_run(tmp_path, content):
    cfg = write(tmp_path, SMALL)
    out = tmp_path / "out"
    config = load_config(cfg)
    sim = build_simulation(config, checkpoint_dir=out)
    sim.run()
    (out / "config.toml").write_text(config_to_toml(config))
    good = (out / "checkpoint.npz").read_bytes()
    target = tmp_path / "pwned"
    data = {
        "pickle": pickle.dumps(_Payload(str(target))),
        "empty": b"",
        "truncated": good[: len(good) // 2],
        "random": np.random.default_rng(0).bytes(4096),
    }[content]
    (out / "checkpoint.npz").write_bytes(data)
    res = davinci("run", "--resume", str(out))
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not target.exists()


def test_a_fresh_run_refuses_a_directory_holding_another_run(tmp_path):
    cfg = write(tmp_path, SMALL)
    out = tmp_path / "out"
    assert davinci("run", str(cfg), "--out", str(out)).returncode == 0

    def files():  # the run's files (the lock records who holds it: not part of the run)
        return {p.name: p.read_bytes() for p in out.iterdir() if p.name != ".davinci.lock"}

    before = files()
    res = davinci("run", str(cfg), "--out", str(out))
    assert res.returncode == 2 and "holds another run" in res.stderr
    assert files() == before
    res = davinci("run", str(cfg), "--out", str(out), "--overwrite")
    assert res.returncode == 0 and read_manifest(out).verify(out) == []


def test_the_users_own_config_in_the_run_directory_is_never_rewritten(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    cfg = out / "config.toml"
    cfg.write_text("# my notes\n" + SMALL)
    res = davinci("run", str(cfg), "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert cfg.read_text().startswith("# my notes\n")


def test_a_locked_directory_is_refused(tmp_path):
    cfg = write(tmp_path, SMALL)
    out = tmp_path / "out"
    out.mkdir()
    with RunLock(out):
        res = davinci("run", str(cfg), "--out", str(out))
    assert res.returncode == 2 and "being written by another davinci run" in res.stderr
    assert not (out / "result.nc").exists()


def test_a_symlink_at_the_lock_is_not_followed(tmp_path):
    cfg = write(tmp_path, SMALL)
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    os.symlink(victim, out / ".davinci.lock")
    res = davinci("run", str(cfg), "--out", str(out))
    assert res.returncode == 2 and "lock" in res.stderr
    assert victim.read_text() == "keep me"


@pytest.mark.parametrize(
    "out_kind, message",
    [("file", "is a file"), ("under a file", "is under"), ("read-only", "not writable")],
)
def test_bad_output_directories_are_one_line(tmp_path, out_kind, message):
    if out_kind == "read-only" and os.geteuid() == 0:
        pytest.skip("root writes into read-only directories")
    cfg = write(tmp_path, SMALL)
    blocker = tmp_path / "blocker"
    blocker.write_text("x")
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o555)
    out = {"file": blocker, "under a file": blocker / "out", "read-only": ro}[out_kind]
    res = davinci("run", str(cfg), "--out", str(out))
    assert res.returncode == 2 and message in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_an_overflowing_state_is_a_failed_run_with_its_last_snapshot(tmp_path):
    text = "[forcing]\ngravity = 1e307\n[geometry]\ncells = 50\n[run]\ndt = 1\nt_end = 3\n"
    out = tmp_path / "out"
    res = davinci("run", str(write(tmp_path, text)), "--out", str(out))
    assert res.returncode == 1 and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "last good snapshot" in res.stderr
    velocity, status = _velocity(out)
    assert status.startswith("failed") and np.all(np.isfinite(velocity))
    assert read_manifest(out).status == "failed"


def test_the_pipe_analysis_stays_in_its_domain(tmp_path):
    """v₀ = 1 − √r: the fits used to evaluate v₀ at r < 0 and lose the whole run."""
    text = (
        '[geometry]\nkind = "pipe"\nradius = 1.0\ncells = 200\n[initial]\n'
        'velocity = "1 - sqrt(r)"\n[run]\nt_end = 0.02\ndt = 0.002\n[output]\nfigures = false\n'
    )
    out = tmp_path / "out"
    res = davinci("run", str(write(tmp_path, text)), "--out", str(out), "--quiet")
    assert res.returncode == 0, res.stderr
    assert json.loads((out / "summary.json").read_text())["status"] == "complete"


@pytest.mark.parametrize(
    "text, key",
    [
        ("[material]\nfriction = true\n", "material.friction"),
        ("[initial]\nvelocity = true\n", "initial.velocity"),
        ("[geometry]\nx = [-1e308, 1e308]\n", "geometry.x"),
        ("[geometry]\ncells = 99999999999999999999\n", "geometry.cells"),
        ("[run]\nsnapshots = 10000000\n", "run.snapshots"),
        ("[run]\ndt = 1e-300\n", "run.dt"),
        ('[geometry]\nkind = "duct"\nshape = "disk"\nradius = 1.0\ncenter = [nan, 0.0]\n',
         "geometry.center"),
    ],
)  # fmt: skip
def test_hostile_numbers_are_refused_with_the_key(tmp_path, text, key):
    res = davinci("validate", str(write(tmp_path, text)))
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().splitlines() == [res.stderr.strip()] and key in res.stderr


@pytest.mark.parametrize("mask", ["float", "nan", "object", "text_png", "directory"])
def test_bad_mask_files_are_refused(tmp_path, mask):
    name = "m.png" if mask == "text_png" else "m.npy"
    path = tmp_path / name
    if mask == "float":
        np.save(path, np.full((8, 8), 0.3))
    elif mask == "nan":
        np.save(path, np.full((8, 8), np.nan))
    elif mask == "object":
        np.save(path, np.array([[None] * 8] * 8, dtype=object), allow_pickle=True)
    elif mask == "text_png":
        path.write_text("not an image")
    else:
        path.mkdir()
    text = f'[geometry]\nkind = "duct"\nshape = "mask"\nmask = "{name}"\n'
    res = davinci("validate", str(write(tmp_path, text)))
    assert res.returncode == 2 and "geometry.mask" in res.stderr, res.stderr
    assert "Traceback" not in res.stderr


def test_hostile_config_files_are_one_line(tmp_path):
    for data in (b"\xff\xfe[x]", ("a = " + "[" * 5000 + "]" * 5000).encode()):
        cfg = tmp_path / "c.toml"
        cfg.write_bytes(data)
        res = davinci("validate", str(cfg))
        assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1
    res = davinci("validate", "/dev/zero", timeout=30)
    assert res.returncode == 2 and "not a regular file" in res.stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_before_the_loop_is_one_line(tmp_path, sig):
    """Ctrl-C or SIGTERM while NumPy, numba and xarray are still loading (the first second
    of any run): one line and exit code 130, not a traceback."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "davinci_fluids", "run", "--quiet", "--out", str(tmp_path / "o")],
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    time.sleep(0.3)  # past the instant import of the command line, inside its boundary
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    # 130 and one line when the interrupt lands in our code; a library loading at that moment
    # (numba's cache) has been seen to absorb a SIGINT, and the run then finishes (0, silent)
    assert proc.returncode in (0, 130), err
    assert "Traceback" not in err and len(err.strip().splitlines()) <= 1


def test_resume_removes_what_a_killed_writer_left(tmp_path):
    cfg = write(tmp_path, SMALL)
    out = tmp_path / "out"
    config = load_config(cfg)
    build_simulation(config, checkpoint_dir=out).run()
    (out / "config.toml").write_text(config_to_toml(config))
    for name in (".result.abc123.tmp.nc", ".checkpoint.x1y2.tmp", ".summary.q.tmp.json"):
        (out / name).write_bytes(b"partial")
    (out / ".mine.tmp").write_text("not a davinci temporary")
    assert davinci("run", "--resume", str(out), "--quiet").returncode == 0
    assert sorted(p.name for p in out.glob(".*tmp*")) == [".mine.tmp"]


def test_an_interrupt_lost_in_an_unraisable_callback_prints_no_traceback():
    """The race of the test above made deterministic: a KeyboardInterrupt raised in a weakref
    callback (as in importlib's module locks) is "ignored" by Python, which prints it with a
    traceback; under the command line's hook nothing is printed, and other unraisable
    exceptions still reach the previous hook."""
    code = (
        "import sys, types, weakref\n"
        "from davinci_fluids.cli import _quiet_lost_interrupts\n"
        "seen = []\n"
        "sys.unraisablehook = _quiet_lost_interrupts(lambda u: seen.append(u.exc_type))\n"
        "class Thing: pass\n"
        "def interrupt(_ref): raise KeyboardInterrupt\n"
        "def fail(_ref): raise ValueError('other')\n"
        "a, b = Thing(), Thing()\n"
        "ra, rb = weakref.ref(a, interrupt), weakref.ref(b, fail)\n"
        "del a, b\n"
        "print(seen == [ValueError])\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)  # fmt: skip
    assert proc.returncode == 0 and proc.stdout.strip() == "True", proc.stderr
    assert proc.stderr == ""  # the lost interrupt printed nothing


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_while_the_arguments_are_parsed_is_one_line(monkeypatch, capsys, sig):
    """The signal handlers hold before argparse builds its parsers (which on a loaded
    machine took long enough for the test above to land a SIGINT there, in CI): Ctrl-C or
    SIGTERM while parsing is one line and 130, and the previous SIGTERM handler is back."""
    from davinci_fluids import cli

    def parser_hit_by_a_signal():
        os.kill(os.getpid(), sig)  # delivered here, before the parser exists
        time.sleep(1.0)  # (the handler raises at once)
        raise AssertionError("the signal was not delivered")

    before = signal.getsignal(signal.SIGTERM)
    monkeypatch.setattr(cli, "_parser", parser_hit_by_a_signal)
    assert cli.main(["--version"]) == 130
    assert capsys.readouterr().err == "davinci: interrupted\n"
    assert signal.getsignal(signal.SIGTERM) is before


def test_an_interrupt_inside_exec_code_keeps_exit_code_130(tmp_path):
    """CPython 3.11 flags a KeyboardInterrupt that escapes exec() of a string as unhandled
    even once caught, and `python -m` then ends by SIGINT (−2): dataclasses and pydantic run
    such code while the package loads, where a Ctrl-C often lands. Started with -m, an
    interrupt raised there is one line and exit code 130."""
    (tmp_path / "interrupted_in_exec.py").write_text(
        "import sys\n"
        "from davinci_fluids import cli\n"
        "def parser():\n"
        "    exec('raise KeyboardInterrupt')  # as a class being made when Ctrl-C lands\n"
        "cli._parser = parser\n"
        "sys.exit(cli.main(['--version']))\n"
    )
    proc = subprocess.run([sys.executable, "-m", "interrupted_in_exec"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert (proc.returncode, proc.stderr) == (130, "davinci: interrupted\n")


def test_an_interrupt_wrapped_by_the_class_machinery_is_an_interrupt(tmp_path, monkeypatch,
                                                                     capsys):  # fmt: skip
    """A Ctrl-C inside a __set_name__ hook (pydantic's, while its models are made) reaches
    the boundary as a RuntimeError caused by it: reported as an interrupt, not an error."""
    from davinci_fluids import cli

    class Hook:
        def __set_name__(self, owner, name):
            raise KeyboardInterrupt

    def make_a_class(args):
        type("Model", (), {"field": Hook()})

    monkeypatch.setattr(cli, "_validate", make_a_class)
    assert cli.main(["validate", str(write(tmp_path, SMALL))]) == 130
    assert capsys.readouterr().err == "davinci: interrupted\n"
