"""Fault injection on the run lifecycle: kills, planted symlinks, races, bad checkpoints, full disks.

Every scenario ends with the same question: is the run directory either a complete run (its
manifest verifies and the result equals an uninterrupted reference run bitwise) or one that
``davinci run --resume DIR`` brings there, and did nothing outside the directory change?

- Kills: ``davinci run`` is killed with SIGINT, SIGTERM and SIGKILL at pseudo-random points
  (seeded), found by polling the directory for files appearing (the k-th checkpoint, a
  checkpoint's temporary file, each output's temporary file and the output itself, the
  manifest), never by sleeping.  Then the run is resumed (once more if that resume is itself
  killed) and compared with the reference.
- Symlinks planted at the checkpoint's old fixed temporary name and at the lock never make the
  file they point to change.
- Two runs started at once on one ``--out``: one refuses (the lock), one consistent run is left.
- A truncated, empty, random, crafted or pickled ``checkpoint.npz``: ``--resume`` exits 2 with
  one line, runs nothing (a pickle's ``__reduce__`` never runs) and leaves the file alone.
- A full disk (``RLIMIT_FSIZE``, so that writes fail with EFBIG): exit 1 with one line, no
  partial file in place of a complete one, and after the limit is lifted the run completes
  (``--resume``, or ``--overwrite`` where nothing was left to resume) bitwise equal.

The default run takes a representative point of each family; ``-m slow`` runs the matrices.
"""

from __future__ import annotations

import fnmatch
import hashlib
import json
import os
import pickle
import random
import resource
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from cli_helpers import SMALL

pytestmark = pytest.mark.exact

#: the shared small channel, run longer and checkpointed every 10 steps
CHANNEL = SMALL.replace("t_end = 0.05", "t_end = 0.2") + "checkpoint_every = 10\n"
#: checkpoints the channel run writes (every 10 of its 200 steps, at every snapshot, at the end)
CHANNEL_CHECKPOINTS = 21

#: a disk duct of 24² cells, eight certified steps, a checkpoint after every step
DUCT = """
[material]
density = 1.0
friction = 0.5
normal_stress = 1.0
[forcing]
gravity = 9.81
[geometry]
kind = "duct"
shape = "disk"
radius = 0.7
cells = [24, 24]
[walls]
type = "frictional"
friction = 0.5
[initial]
velocity = "1 - 2*(x**2 + y**2)"
[run]
t_end = 0.008
dt = 1e-3
snapshots = 5
checkpoint_every = 1
tolerance = 1e-8
[output]
figures = false
"""
DUCT_CHECKPOINTS = 9

#: the channel without figures: the default tests' (figures cost ~1.5 s a process); the slow
#: ones strike the figures' writes too
FAST = "channel-nofig"
CONFIGS = {
    "channel": CHANNEL,
    FAST: CHANNEL + "[output]\nfigures = false\n",
    "duct": DUCT,
    "channel-other": CHANNEL.replace("t_end = 0.2", "t_end = 0.1"),
}
N_CHECKPOINTS = {
    "channel": CHANNEL_CHECKPOINTS,
    FAST: CHANNEL_CHECKPOINTS,
    "duct": DUCT_CHECKPOINTS,
}

CHECKPOINT = "checkpoint.npz"
MANIFEST = "manifest.json"
#: the final writes in the order write_run makes them: each output's unique temporary name,
#: then the output under its own name; the manifest last
FINAL_STAGES = (
    ".result.*.tmp.nc", "result.nc", ".plugs.*.tmp.csv", "plugs.csv",
    ".summary.*.tmp.json", "summary.json", ".profiles.*.tmp.png", "profiles.png",
    ".velocity_maps.*.tmp.png", "velocity_maps.png", ".plug_growth.*.tmp.png",
    "plug_growth.png", ".manifest.*.tmp.json", MANIFEST,
)  # fmt: skip
CHECKPOINT_TMP = ".checkpoint.*.tmp"
TEMPORARY = (CHECKPOINT_TMP, ".*.tmp.*")
SEED = 20240917


# --- processes -----------------------------------------------------------------------------
def _cmd(*args) -> list[str]:
    return [sys.executable, "-m", "davinci_fluids", *map(str, args)]


def cli(*args, cwd, timeout=180, preexec_fn=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        _cmd(*args), capture_output=True, text=True, cwd=cwd, timeout=timeout,
        preexec_fn=preexec_fn,
    )  # fmt: skip


def spawn(*args, cwd, preexec_fn=None) -> subprocess.Popen:
    return subprocess.Popen(
        _cmd(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd,
        preexec_fn=preexec_fn,
    )  # fmt: skip


def one_line(stderr: str) -> str:
    """The single line of an error report (no traceback)."""
    assert "Traceback" not in stderr, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {len(lines)}:\n{stderr}"
    return lines[0]


def file_size_limit(nbytes: int):
    """preexec_fn: writes past ``nbytes`` fail with EFBIG (SIGXFSZ ignored, so not a kill)."""

    def preexec() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))

    return preexec


# --- the directory -------------------------------------------------------------------------
def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def snapshot_outside(root: Path, inside: Path) -> dict[str, tuple]:
    """Everything under ``root`` except ``inside``: kind, size, mtime and content hash."""
    found = {}
    for dirpath, dirnames, filenames in os.walk(root):
        here = Path(dirpath)
        if here == inside:
            dirnames[:] = []
            continue
        for name in dirnames + filenames:
            path = here / name
            if path == inside:
                continue
            st = path.lstat()
            rel = str(path.relative_to(root))
            if path.is_symlink():
                found[rel] = ("link", os.readlink(path))
            elif path.is_file():
                found[rel] = ("file", st.st_size, st.st_mtime_ns, sha256(path))
            else:
                found[rel] = ("dir", st.st_mode)
    return found


def temporaries(out: Path) -> list[str]:
    return sorted(
        p.name for p in out.iterdir() if any(fnmatch.fnmatch(p.name, t) for t in TEMPORARY)
    )


def manifest_problems(out: Path) -> list[str] | None:
    """None without a manifest; else what does not verify (checked here, not by the package)."""
    path = out / MANIFEST
    if not path.exists():
        return None
    data = json.loads(path.read_text())
    bad = []
    for name, digest in data["files"].items():
        if not (out / name).is_file():
            bad.append(f"{name} missing")
        elif sha256(out / name) != digest:
            bad.append(f"{name} differs")
    if data["status"] != "complete":
        bad.append(f"status {data['status']!r}")
    return bad


def is_complete(out: Path) -> bool:
    return manifest_problems(out) == []


def _raw(path: Path) -> xr.Dataset:
    with xr.open_dataset(path, engine="h5netcdf", decode_cf=False, mask_and_scale=False) as ds:
        return ds.load()


def _plain(value):
    return np.asarray(value).tolist() if isinstance(value, np.ndarray | np.generic) else value


def assert_same_result(ref: Path, out: Path) -> None:
    """result.nc equal bitwise (every variable's bytes, every attribute), the tables equal."""
    a, b = _raw(ref / "result.nc"), _raw(out / "result.nc")
    assert sorted(a.variables) == sorted(b.variables)
    for name in a.variables:
        va, vb = a[name].values, b[name].values
        assert va.dtype == vb.dtype and va.shape == vb.shape, name
        assert va.tobytes() == vb.tobytes(), f"{name} differs from the reference"
    assert {k: _plain(v) for k, v in a.attrs.items()} == {k: _plain(v) for k, v in b.attrs.items()}
    for must in ("velocity", "plug_id", "momentum", "kinetic_energy", "time"):
        assert must in a.variables, must
    assert (ref / "plugs.csv").read_bytes() == (out / "plugs.csv").read_bytes()
    assert json.loads((ref / "summary.json").read_text()) == json.loads(
        (out / "summary.json").read_text()
    )


def assert_final(ref: Path, out: Path) -> None:
    assert is_complete(out), manifest_problems(out)
    assert not (out / CHECKPOINT).exists(), "a complete run keeps no checkpoint"
    listed = set(json.loads((out / MANIFEST).read_text())["files"])
    assert listed == set(json.loads((ref / MANIFEST).read_text())["files"])
    assert_same_result(ref, out)


# --- watching a run and killing it at a point ----------------------------------------------
@dataclass(frozen=True)
class Point:
    """Where to strike: when the ``k``-th file matching ``pattern`` appears (or a later stage
    of the final writes, if the poll missed a short-lived temporary file)."""

    pattern: str
    k: int = 1

    def __str__(self) -> str:
        return f"{self.pattern}#{self.k}" if self.k > 1 else self.pattern


def strike(proc: subprocess.Popen, out: Path, point: Point, sig: int, timeout=120) -> str:
    """Poll ``out`` until ``point``, then send ``sig`` at once; returns the file seen last
    (or ``"exited"`` if the run ended first)."""

    def entries():
        try:
            with os.scandir(out) as it:
                for e in it:
                    key = e.inode()
                    if e.name == CHECKPOINT:  # replaced in place: count versions by mtime too
                        try:
                            key = (key, e.stat(follow_symlinks=False).st_mtime_ns)
                        except FileNotFoundError:
                            continue
                    yield e.name, key
        except FileNotFoundError:
            return

    initial = set(entries())  # files already there (a resumed run's outputs) are not events
    seen: set = set()
    count = 0
    first_stage = FINAL_STAGES.index(point.pattern) if point.pattern in FINAL_STAGES else 0
    later = FINAL_STAGES[first_stage:]
    deadline = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < deadline:
        for name, key in entries():
            if (name, key) in initial or (name, key) in seen:
                continue
            seen.add((name, key))
            if fnmatch.fnmatch(name, point.pattern):
                count += 1
            if count >= point.k or any(fnmatch.fnmatch(name, s) for s in later):
                try:
                    proc.send_signal(sig)
                except ProcessLookupError:
                    return "exited"
                return name
        time.sleep(0.0005)
    return "exited"


def check_killed(proc: subprocess.Popen, sig: int) -> tuple[int, str]:
    """Wait for a process that was sent ``sig``; check how it ended."""
    _, err = proc.communicate(timeout=180)
    rc = proc.returncode
    assert "Traceback" not in err, err
    if sig == signal.SIGKILL:
        assert rc in (0, -signal.SIGKILL), (rc, err)
    else:
        # SIGINT and SIGTERM: the run stops cleanly with one line (130), or it had just
        # finished (0)
        assert rc in (0, 130), (rc, err)
        if rc == 130:
            one_line(err)
    if rc == 0:
        assert err == "", err  # --quiet
    return rc, err


@dataclass
class Case:
    """A run directory DIR under a root of its own, and what was outside DIR before."""

    root: Path
    cfg: Path
    out: Path
    ref: Path
    before: dict

    @classmethod
    def make(cls, tmp_path: Path, text: str, ref: Path) -> Case:
        root = tmp_path / "root"
        root.mkdir()
        cfg = root / "case.toml"
        cfg.write_text(text)
        (root / "neighbour").mkdir()
        (root / "neighbour" / "keep.txt").write_text("not the run's\n")
        out = root / "run"
        return cls(root, cfg, out, ref, snapshot_outside(root, out))

    def run_args(self, *extra) -> list:
        return ["run", self.cfg, "--out", self.out, "--quiet", *extra]

    def assert_outside_unchanged(self) -> None:
        assert snapshot_outside(self.root, self.out) == self.before


def recover(case: Case, *, strike_resume: tuple[Point, int] | None = None) -> list[str]:
    """Bring ``case.out`` to a complete run the way the lifecycle promises; returns the steps.

    A complete run is left alone (``--resume`` says so); a checkpoint is resumed (the resume
    itself may first be struck once more); a directory with neither a checkpoint nor a manifest
    (killed before the first checkpoint) cannot be resumed: ``--resume`` says to start again
    with ``--overwrite``, which is done.
    """
    steps: list[str] = []
    for _ in range(4):
        if is_complete(case.out) and not (case.out / CHECKPOINT).exists():
            if not steps:  # complete as the kill left it: --resume says so, touches nothing
                res = cli("run", "--resume", case.out, "--quiet", cwd=case.root)
                assert res.returncode == 0, res.stderr
                assert "run already complete" in one_line(res.stderr)
                steps.append("already complete")
            return steps
        if not (case.out / CHECKPOINT).exists():
            # a manifest that does not verify, with no checkpoint, would be a complete-looking
            # run over broken files: never allowed
            assert not (case.out / MANIFEST).exists(), manifest_problems(case.out)
            res = cli("run", "--resume", case.out, "--quiet", cwd=case.root)
            assert res.returncode == 2, (res.returncode, res.stderr)
            assert "--overwrite" in one_line(res.stderr)
            res = cli(*case.run_args("--overwrite"), cwd=case.root)
            assert res.returncode == 0, res.stderr
            assert res.stderr == ""
            steps.append("restarted with --overwrite")
            continue
        if strike_resume is not None:
            point, sig = strike_resume
            strike_resume = None
            proc = spawn("run", "--resume", case.out, "--quiet", cwd=case.root)
            seen = strike(proc, case.out, point, sig)
            rc, _ = check_killed(proc, sig)
            steps.append(f"resume struck at {seen} (exit {rc})")
            continue
        res = cli("run", "--resume", case.out, "--quiet", cwd=case.root)
        assert res.returncode == 0, (res.returncode, res.stderr)
        assert res.stderr == "", res.stderr
        steps.append("resumed")
    raise AssertionError(f"no complete run after {steps}")


# --- references ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def references(tmp_path_factory):
    """Uninterrupted reference runs, made on first use."""
    made: dict[str, Path] = {}
    base = tmp_path_factory.mktemp("references")

    def get(kind: str) -> Path:
        if kind not in made:
            cfg = base / f"{kind}.toml"
            cfg.write_text(CONFIGS[kind])
            out = base / kind
            res = cli("run", cfg, "--out", out, "--quiet", cwd=base)
            assert res.returncode == 0, res.stderr
            assert is_complete(out) and not (out / CHECKPOINT).exists()
            made[kind] = out
        return made[kind]

    return get


def kill_and_recover(tmp_path, references, kind, point, sig, strike_resume=None):
    ref = references(kind)
    case = Case.make(tmp_path, CONFIGS[kind], ref)
    proc = spawn(*case.run_args(), cwd=case.root)
    seen = strike(proc, case.out, point, sig)
    rc, _ = check_killed(proc, sig)
    steps = recover(case, strike_resume=strike_resume)
    assert_final(ref, case.out)
    case.assert_outside_unchanged()
    if sig == signal.SIGINT and (strike_resume is None or strike_resume[1] == signal.SIGINT):
        # a clean stop removes its temporary files (a SIGKILL cannot)
        assert temporaries(case.out) == []
    return seen, rc, steps


def _points(kind: str, rng: random.Random, n: int) -> list[Point]:
    """``n`` pseudo-random points: the k-th checkpoint or its temporary file, or one of the
    final writes (at least half of them)."""
    stages = [s for s in FINAL_STAGES if kind == "channel" or "png" not in s]
    points = []
    for i in range(n):
        if i % 2 == 0:
            points.append(Point(rng.choice(stages)))
        else:
            pattern = rng.choice([CHECKPOINT, CHECKPOINT_TMP])
            points.append(Point(pattern, rng.randint(1, N_CHECKPOINTS[kind])))
    return points


SIGNALS = {"SIGINT": signal.SIGINT, "SIGTERM": signal.SIGTERM, "SIGKILL": signal.SIGKILL}


def _matrix():
    rng = random.Random(SEED)
    cases = [
        pytest.param("channel", "SIGTERM", Point(".result.*.tmp.nc"), id="channel-SIGTERM-result-tmp"),
        pytest.param("channel", "SIGKILL", Point(".manifest.*.tmp.json"), id="channel-SIGKILL-manifest-tmp"),
        pytest.param("channel", "SIGINT", Point(".manifest.*.tmp.json"), id="channel-SIGINT-manifest-tmp"),
        pytest.param("channel", "SIGKILL", Point(CHECKPOINT_TMP), id="channel-SIGKILL-first-checkpoint-tmp"),
    ]  # fmt: skip
    for kind, n in (("channel", 5), ("duct", 3)):
        for sig_name in SIGNALS:
            for point in _points(kind, rng, n):
                cases.append(pytest.param(kind, sig_name, point, id=f"{kind}-{sig_name}-{point}"))
    return cases


# default: one representative point of each family
QUICK = [
    pytest.param(FAST, "SIGINT", Point(CHECKPOINT, 7), id="channel-SIGINT-checkpoint#7"),
    pytest.param(FAST, "SIGKILL", Point(MANIFEST), id="channel-SIGKILL-manifest"),
    pytest.param("duct", "SIGKILL", Point(CHECKPOINT, 4), id="duct-SIGKILL-checkpoint#4"),
]  # fmt: skip


@pytest.mark.parametrize(("kind", "sig_name", "point"), QUICK)
def test_kill_then_resume_equals_reference(tmp_path, references, kind, sig_name, point):
    kill_and_recover(tmp_path, references, kind, point, SIGNALS[sig_name])


@pytest.mark.slow
@pytest.mark.parametrize(("kind", "sig_name", "point"), _matrix())
def test_kill_matrix_then_resume_equals_reference(tmp_path, references, kind, sig_name, point):
    kill_and_recover(tmp_path, references, kind, point, SIGNALS[sig_name])


def _double_strikes():
    rng = random.Random(SEED + 1)
    cases = []
    for first, second in [("SIGINT", "SIGINT"), ("SIGINT", "SIGKILL"), ("SIGKILL", "SIGINT"),
                          ("SIGTERM", "SIGKILL"), ("SIGKILL", "SIGTERM")]:  # fmt: skip
        p1 = Point(CHECKPOINT, rng.randint(2, CHANNEL_CHECKPOINTS - 2))
        p2 = Point(rng.choice([s for s in FINAL_STAGES if "velocity_maps" not in s]))
        cases.append(pytest.param(first, p1, second, p2, id=f"{first}-{p1}-then-{second}-{p2}"))
    return cases


@pytest.mark.slow
@pytest.mark.parametrize(("first", "p1", "second", "p2"), _double_strikes())
def test_killed_resume_resumes_again(tmp_path, references, first, p1, second, p2):
    """The run is struck, and then its first resume is struck too: a second resume ends it."""
    _, _, steps = kill_and_recover(
        tmp_path, references, "channel", p1, SIGNALS[first], strike_resume=(p2, SIGNALS[second])
    )
    assert any(s.startswith("resume struck") for s in steps), steps


def test_sigterm_during_final_writes_is_an_interruption(tmp_path, references):
    """SIGTERM (a scheduler's stop, ``timeout``) during the final writes is an interruption like
    Ctrl-C: exit 130 with one line, the temporary file removed, resumable."""
    ref = references(FAST)
    case = Case.make(tmp_path, CONFIGS[FAST], ref)
    proc = spawn(*case.run_args(), cwd=case.root)
    seen = strike(proc, case.out, Point(".result.*.tmp.nc"), signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert seen != "exited"
    assert proc.returncode == 130, (seen, proc.returncode, err)
    assert "interrupted" in one_line(err)
    assert temporaries(case.out) == []
    recover(case)
    assert_final(ref, case.out)
    case.assert_outside_unchanged()


# --- an interrupt inside one write, deterministically ---------------------------------------
class _OsRaisingAfter:
    """The ``os`` module, except that ``name`` does its work and then raises KeyboardInterrupt
    (a Ctrl-C landing right after that call)."""

    def __init__(self, name: str) -> None:
        self._name = name

    def __getattr__(self, attr):
        real = getattr(os, attr)
        if attr != self._name:
            return real

        def call(*args, **kwargs):
            real(*args, **kwargs)
            raise KeyboardInterrupt

        return call


@pytest.mark.parametrize("after", ["open", "close", "fsync", "chmod", "replace"])
def test_an_interrupt_inside_an_output_write_leaves_no_temporary_file(
    tmp_path, monkeypatch, after
):
    """What the kill tests hit by chance (a SIGINT or SIGTERM just after the temporary file is
    created: with mkstemp, before its name was returned), made certain: the file is the old
    one or the new one, and no temporary file is left."""
    from davinci_fluids import _files
    from davinci_fluids.io import output

    target = tmp_path / "summary.json"
    target.write_text("old\n")
    monkeypatch.setattr(output, "os", _OsRaisingAfter(after))
    monkeypatch.setattr(_files, "os", _OsRaisingAfter(after))  # the creation: open, close
    with pytest.raises(KeyboardInterrupt):
        output.atomic_write_text(target, "new\n")
    monkeypatch.undo()
    assert target.read_text() in ("old\n", "new\n")
    assert temporaries(tmp_path) == [], "the interrupted write left its temporary file"


@pytest.mark.parametrize("after", ["open", "fsync", "replace"])
def test_an_interrupt_inside_a_checkpoint_write_keeps_the_previous_one(
    tmp_path, monkeypatch, valid_checkpoint, after
):
    from davinci_fluids import _files
    from davinci_fluids.simulation import checkpoint as ck

    (tmp_path / CHECKPOINT).write_bytes(valid_checkpoint.mid)
    state = ck.read_checkpoint(tmp_path).state
    monkeypatch.setattr(ck, "os", _OsRaisingAfter(after))
    monkeypatch.setattr(_files, "os", _OsRaisingAfter(after))  # the temporary's creation
    with pytest.raises(KeyboardInterrupt):
        ck.write_checkpoint(state, tmp_path, config=valid_checkpoint.config)
    monkeypatch.undo()
    ck.read_checkpoint(tmp_path)  # whole: the old one, or the new one
    assert temporaries(tmp_path) == []


# --- planted symlinks ----------------------------------------------------------------------
def test_symlinks_at_fixed_temporary_names_are_never_followed(tmp_path, references):
    """A symlink at the checkpoint's old fixed temporary name (and at other fixed names a
    writer might use) pointing outside DIR: the run completes, the targets never change and a
    dangling target is never created."""
    ref = references(FAST)
    case = Case.make(tmp_path, CONFIGS[FAST], ref)
    victim = case.root / "victim.txt"
    victim.write_text("precious\n")
    case.out.mkdir()
    (case.out / "checkpoint.npz.tmp").symlink_to(victim)
    for name in ("result.nc.tmp", "manifest.json.tmp", "summary.json.tmp", "config.toml.tmp"):
        (case.out / name).symlink_to(case.root / f"created-through-{name}")
    case.before = snapshot_outside(case.root, case.out)
    res = cli(*case.run_args(), cwd=case.root)
    assert res.returncode == 0, res.stderr
    assert victim.read_text() == "precious\n"
    assert_final(ref, case.out)
    case.assert_outside_unchanged()  # victim's mtime, and no created-through-* file


@pytest.mark.parametrize("target", ["existing", "dangling"])
@pytest.mark.parametrize("command", ["run", "resume"])
def test_symlink_at_the_lock_is_refused(tmp_path, references, capsys, target, command):
    """DIR/.davinci.lock a symlink to a file outside DIR: refused with exit 2 and one line; the
    file never changes (and a dangling target is never created)."""
    from davinci_fluids.cli import main

    ref = references(FAST)
    case = Case.make(tmp_path, CONFIGS[FAST], ref)
    victim = case.root / "victim.txt"
    if target == "existing":
        victim.write_text("precious\n")
    if command == "resume":  # a real interrupted run to resume: copy of a complete one + ckpt
        shutil.copytree(ref, case.out)
        (case.out / MANIFEST).unlink()
        (case.out / ".davinci.lock").unlink()
        _valid_checkpoint(case.out)
    else:
        case.out.mkdir()
    (case.out / ".davinci.lock").symlink_to(victim)
    case.before = snapshot_outside(case.root, case.out)
    listing = sorted(p.name for p in case.out.iterdir())
    args = ["run", str(case.cfg), "--out", str(case.out), "--quiet"]
    if command == "resume":
        args = ["run", "--resume", str(case.out), "--quiet"]
    assert main(args) == 2
    line = one_line(capsys.readouterr().err)
    assert "lock" in line, line
    assert sorted(p.name for p in case.out.iterdir()) == listing
    if target == "existing":
        assert victim.read_text() == "precious\n"
    else:
        assert not victim.exists() and not victim.is_symlink()
    case.assert_outside_unchanged()


# --- two runs at once ----------------------------------------------------------------------
def test_two_runs_at_once_one_refuses(tmp_path, references):
    ref = references(FAST)
    case = Case.make(tmp_path, CONFIGS[FAST], ref)
    procs = [spawn(*case.run_args(), cwd=case.root) for _ in range(2)]
    results = []
    for p in procs:
        out, err = p.communicate(timeout=180)
        results.append((p.returncode, err))
    codes = sorted(rc for rc, _ in results)
    assert codes == [0, 2], results
    refused = next(err for rc, err in results if rc == 2)
    line = one_line(refused)
    assert "another davinci run" in line or "holds another run" in line, line
    assert_final(ref, case.out)
    assert temporaries(case.out) == []
    case.assert_outside_unchanged()


LONGER = CONFIGS[FAST].replace("t_end = 0.2", "t_end = 0.6").replace("dt = 1e-3", "dt = 2e-4")


@pytest.mark.slow
@pytest.mark.parametrize("second", ["fresh", "overwrite", "resume"])
def test_a_run_started_into_a_directory_being_written_is_refused(tmp_path, references, second):
    """While a (long) run holds DIR, a second ``run``, ``run --overwrite`` or ``--resume`` on
    it is refused by the lock with one line, and changes nothing in DIR."""
    case = Case.make(tmp_path, LONGER, references(FAST))
    first = spawn(*case.run_args(), cwd=case.root)
    strike(first, case.out, Point(CHECKPOINT), 0)  # signal 0: only wait for the checkpoint
    config_before = (case.out / "config.toml").read_bytes()
    args = {"fresh": case.run_args(), "overwrite": case.run_args("--overwrite"),
            "resume": ["run", "--resume", case.out, "--quiet"]}[second]  # fmt: skip
    res = cli(*args, cwd=case.root)
    assert first.poll() is None, "the first run ended before the second tried: make it longer"
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert "another davinci run" in one_line(res.stderr)
    assert (case.out / "config.toml").read_bytes() == config_before
    first.send_signal(signal.SIGINT)
    _, err = first.communicate(timeout=180)
    assert first.returncode == 130, err
    assert (case.out / CHECKPOINT).exists() and not (case.out / MANIFEST).exists()
    case.assert_outside_unchanged()


# --- bad checkpoints -----------------------------------------------------------------------
@dataclass(frozen=True)
class Checkpoints:
    """Real checkpoints of the channel run: at its end (status complete), and one as a SIGINT
    at t = 0.08 leaves it (the loop stopped after two of its five snapshot intervals)."""

    final: bytes
    mid: bytes
    config: str


@pytest.fixture(scope="module")
def valid_checkpoint(tmp_path_factory) -> Checkpoints:
    from davinci_fluids.api import build_simulation
    from davinci_fluids.io.config import config_to_toml, load_config

    d = tmp_path_factory.mktemp("checkpoint")
    cfg = d / "case.toml"
    cfg.write_text(CONFIGS[FAST])
    config = load_config(cfg)
    build_simulation(config, checkpoint_dir=d, progress=False).run()
    final = (d / CHECKPOINT).read_bytes()
    sim = build_simulation(config, checkpoint_dir=d, progress=False)
    sim.plan = sim.plan[:2]  # the loop stops after two intervals, as if interrupted there
    sim.run()
    mid = _with_header((d / CHECKPOINT).read_bytes(), _edit_state(status="interrupted"))
    return Checkpoints(final, mid, config_to_toml(config))


def _valid_checkpoint(out: Path) -> None:
    from davinci_fluids.api import build_simulation
    from davinci_fluids.io.config import load_config

    build_simulation(load_config(out / "config.toml"), checkpoint_dir=out, progress=False).run()


class MakesAFile:
    """A pickle that, when loaded, creates the file ``path`` (it must never be loaded)."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        import builtins

        return (builtins.open, (self.path, "w"))


def _npz(header, **arrays) -> bytes:
    import io

    buf = io.BytesIO()
    payload = {}
    if header is not None:
        text = header if isinstance(header, bytes) else json.dumps(header).encode()
        payload["header"] = np.frombuffer(text, dtype=np.uint8)
    payload.update(arrays)
    np.savez(buf, **payload)
    return buf.getvalue()


def _with_header(valid: bytes, edit, **extra) -> bytes:
    """The valid checkpoint with its JSON header edited by ``edit(header)`` (and arrays added)."""
    import io

    with np.load(io.BytesIO(valid), allow_pickle=False) as archive:
        arrays = {k: archive[k] for k in archive.files if k != "header"}
        header = json.loads(bytes(archive["header"]).decode())
    header = edit(header) or header
    return _npz(header, **arrays, **extra)


def _edit_state(**changes):
    def edit(header):
        header["state"]["fields"].update(changes)

    return edit


def _fake_npy_shape(shape) -> bytes:
    """A zip whose ``header.npy`` claims ``shape`` but holds a few bytes."""
    import io

    npy = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        npy, {"descr": "|u1", "fortran_order": False, "shape": shape}
    )
    npy.write(b"{}")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("header.npy", npy.getvalue())
    return buf.getvalue()


def _pickled_npy(marker: str) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, np.array([MakesAFile(marker)], dtype=object), allow_pickle=True)
    return buf.getvalue()


def _pickled_npz(marker: str, entry: str) -> bytes:
    import io

    buf = io.BytesIO()
    evil = np.array([MakesAFile(marker)], dtype=object)
    if entry == "header":
        np.savez(buf, header=evil)
    else:  # a valid-looking header whose state points at a pickled array
        header = {"format": "davinci-checkpoint", "version": 1, "config": "", "inputs": {},
                  "config_sha256": hashlib.sha256(b"").hexdigest(),
                  "state": {"__array__": "a0"}}  # fmt: skip
        np.savez(buf, header=np.frombuffer(json.dumps(header).encode(), np.uint8), a0=evil)
    return buf.getvalue()


def _deep(n: int) -> bytes:
    return b'{"format": "davinci-checkpoint", "version": 1, "state": ' + b"[" * n + b"]" * n + b"}"


#: name -> bytes of checkpoint.npz, from (valid checkpoint bytes, marker path)
BAD_CHECKPOINTS = {
    "empty": lambda c, m: b"",
    "random bytes": lambda c, m: random.Random(SEED).randbytes(4096),
    "random bytes after zip magic": lambda c, m: b"PK\x03\x04" + random.Random(1).randbytes(4096),
    "truncated to 10 bytes": lambda c, m: c.final[:10],
    "truncated to 100 bytes": lambda c, m: c.final[:100],
    "truncated to half": lambda c, m: c.final[: len(c.final) // 2],
    "truncated by one byte": lambda c, m: c.final[:-1],
    "truncated before the central directory": lambda c, m: c.final[:-22],
    "one byte flipped in the middle": lambda c, m: (
        c.final[: len(c.final) // 2]
        + bytes([c.final[len(c.final) // 2] ^ 0xFF])
        + c.final[len(c.final) // 2 + 1 :]
    ),
    "a plain npy": lambda c, m: _npy_bytes(np.arange(5.0)),
    "an npz without header": lambda c, m: _npz(None, a0=np.arange(3.0)),
    "header not json": lambda c, m: _npz(b"\xff\xfe not json"),
    "header a json list": lambda c, m: _npz([1, 2, 3]),
    "header a json string": lambda c, m: _npz("davinci-checkpoint"),
    "header not a davinci checkpoint": lambda c, m: _npz({"format": "other", "version": 1}),
    "header of a future version": lambda c, m: _with_header(
        c.final, lambda h: h.update(version=99)
    ),
    "config hash mismatch": lambda c, m: _with_header(
        c.final, lambda h: h.update(config_sha256="0")
    ),
    "state missing": lambda c, m: _with_header(c.final, lambda h: h.pop("state")),
    "state an unknown record": lambda c, m: _with_header(
        c.final, lambda h: h.update(state={"__record__": "Popen", "fields": {"args": "touch x"}})
    ),
    "state record fields a list": lambda c, m: _with_header(
        c.final, lambda h: h.update(state={"__record__": "LoopState", "fields": [1, 2]})
    ),
    "state record with unknown field": lambda c, m: _with_header(c.final, _edit_state(evil=1)),
    "state tag __state__ not a table": lambda c, m: _with_header(
        c.final, lambda h: h["state"]["fields"].update(velocity={"__state__": 5})
    ),
    "state tag __dict__ of non-pairs": lambda c, m: _with_header(
        c.final, lambda h: h["state"]["fields"].update(records={"__dict__": [[1]]})
    ),
    "state array entry missing": lambda c, m: _with_header(
        c.final, lambda h: h["state"]["fields"].update(velocity={"__array__": "a999"})
    ),
    "state not a loop state": lambda c, m: _with_header(c.final, lambda h: h.update(state=[1, 2])),
    "deeply nested header": lambda c, m: _npz(_deep(100_000)),
    # structurally valid, semantically not this run's state: the reader must check the state
    # against the run before the loop goes on from it
    "velocity of the wrong shape": lambda c, m: _with_header(
        c.mid, _edit_state(velocity={"__array__": "bad"}), bad=np.zeros(3)
    ),
    "velocity a string": lambda c, m: _with_header(c.mid, _edit_state(velocity="fast")),
    "interval a string": lambda c, m: _with_header(c.mid, _edit_state(interval="1")),
    "negative interval": lambda c, m: _with_header(c.mid, _edit_state(interval=-3)),
    "interval ahead of its records": lambda c, m: _with_header(c.mid, _edit_state(interval=4)),
    "records missing": lambda c, m: _with_header(c.mid, _edit_state(records={"__dict__": []})),
    "header claims a huge array": lambda c, m: _fake_npy_shape((10**11,)),
    "pickle": lambda c, m: pickle.dumps(MakesAFile(m)),
    "npy of a pickled object": lambda c, m: _pickled_npy(m),
    "npz with a pickled header": lambda c, m: _pickled_npz(m, "header"),
    "npz with a pickled state array": lambda c, m: _pickled_npz(m, "a0"),
}


def _npy_bytes(array) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def _bad_checkpoint_dir(tmp_path, valid_checkpoint, name) -> tuple[Path, Path, Path]:
    root = tmp_path / "root"
    out = root / "run"
    out.mkdir(parents=True)
    marker = root / "created-by-a-pickle"
    (out / "config.toml").write_text(valid_checkpoint.config)
    (out / CHECKPOINT).write_bytes(BAD_CHECKPOINTS[name](valid_checkpoint, str(marker)))
    return root, out, marker


def _state_of(out: Path) -> dict[str, str]:
    return {p.name: sha256(p) for p in out.iterdir() if p.name != ".davinci.lock"}


@pytest.mark.parametrize("name", BAD_CHECKPOINTS)
def test_bad_checkpoint_resume_exit_2_one_line(tmp_path, capsys, valid_checkpoint, name):
    """In-process (the same error boundary as the command): exit 2, one line, nothing run,
    nothing written, the pickle never loaded."""
    from davinci_fluids.cli import main

    root, out, marker = _bad_checkpoint_dir(tmp_path, valid_checkpoint, name)
    before = _state_of(out)
    outside = snapshot_outside(root, out)
    rc = main(["run", "--resume", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert not marker.exists(), "a pickle in the checkpoint was loaded"
    assert rc == 2, (rc, err)
    line = one_line(err)
    assert "--resume" in line or "checkpoint" in line, line
    assert _state_of(out) == before, "a bad checkpoint must be left as it was, nothing written"
    assert snapshot_outside(root, out) == outside


@pytest.mark.parametrize("which", ["final", "mid"])
def test_valid_checkpoint_fixture_resumes(tmp_path, capsys, valid_checkpoint, references, which):
    """The control of the cases above: the unedited checkpoints (re-saved the way the crafted
    ones are) resume to the reference."""
    from davinci_fluids.cli import main

    out = tmp_path / "run"
    out.mkdir()
    (out / "config.toml").write_text(valid_checkpoint.config)
    valid = getattr(valid_checkpoint, which)
    (out / CHECKPOINT).write_bytes(_with_header(valid, lambda h: None))
    assert main(["run", "--resume", str(out), "--quiet"]) == 0, capsys.readouterr().err
    assert_final(references(FAST), out)


@pytest.mark.parametrize("name", ["random bytes", "pickle", "npz with a pickled header"])
def test_bad_checkpoint_resume_as_a_process(tmp_path, valid_checkpoint, name):
    root, out, marker = _bad_checkpoint_dir(tmp_path, valid_checkpoint, name)
    before = _state_of(out)
    res = cli("run", "--resume", out, "--quiet", cwd=root, timeout=60)
    assert not marker.exists(), "a pickle in the checkpoint was loaded"
    assert res.returncode == 2, (res.returncode, res.stderr)
    one_line(res.stderr)
    assert _state_of(out) == before


@pytest.mark.parametrize("what", ["directory", "fifo", "symlink to /dev/zero"])
def test_checkpoint_that_is_not_a_file(tmp_path, capsys, what):
    from davinci_fluids.cli import main
    from davinci_fluids.io.config import config_to_toml, parse_config

    out = tmp_path / "run"
    out.mkdir()
    (out / "config.toml").write_text(config_to_toml(parse_config({})))
    path = out / CHECKPOINT
    {"directory": path.mkdir, "fifo": lambda: os.mkfifo(path),
     "symlink to /dev/zero": lambda: path.symlink_to("/dev/zero")}[what]()  # fmt: skip
    assert main(["run", "--resume", str(out), "--quiet"]) == 2
    one_line(capsys.readouterr().err)


# --- a full disk ---------------------------------------------------------------------------
def _limit(phase: str, ref: Path, checkpoint_size: int) -> int:
    """A file-size limit that stops the channel run in ``phase``."""
    config = (ref / "config.toml").stat().st_size
    result = (ref / "result.nc").stat().st_size
    # the phases must be separable by one limit each (else this test needs other sizes)
    assert config < 2048 < checkpoint_size // 4 and checkpoint_size < result
    if phase == "figures":
        first_figure = (ref / "profiles.png").stat().st_size
        assert result < first_figure
        return (result + first_figure) // 2
    return {
        "config.toml": config // 2,  # the lock's pid fits, the config does not
        "first checkpoint": 2048,  # config.toml fits; no checkpoint does
        "later checkpoint": int(checkpoint_size * 0.6),  # the early (smaller) ones fit
        "result.nc": (checkpoint_size + result) // 2,
    }[phase]


def _check_phase(out: Path, phase: str, ref: Path) -> None:
    """Where the full disk stopped the run, from what it left."""
    from davinci_fluids.simulation.checkpoint import read_checkpoint

    has_checkpoint = (out / CHECKPOINT).exists()
    if phase == "config.toml":
        assert not has_checkpoint and not (out / "config.toml").exists()
    elif phase == "first checkpoint":
        assert not has_checkpoint
    else:
        state = read_checkpoint(out).state  # the checkpoint left is whole and readable
        assert (state.status == "complete") == (phase in ("result.nc", "figures")), state.status
    if phase == "figures":
        assert sha256(out / "result.nc") == sha256(ref / "result.nc")


def _assert_no_partial_file(out: Path, allowed: dict[str, set[str]]) -> None:
    """Every output in ``out`` is one of the complete versions ``allowed`` (never partial)."""
    for name, digests in allowed.items():
        if (out / name).exists():
            assert sha256(out / name) in digests, f"{name} is neither the old nor the new one"
    assert temporaries(out) == [], "a failed write left its temporary file"
    problems = manifest_problems(out)
    assert problems in (None, []), f"a manifest over files it does not describe: {problems}"


def _outputs(ref: Path) -> dict[str, str]:
    return json.loads((ref / MANIFEST).read_text())["files"]


def disk_full(tmp_path, references, valid_checkpoint, phase, previous: str):
    """Run under a file-size limit, then lift it and finish as the lifecycle promises.

    ``previous``: ``"none"`` (fresh DIR), ``"complete"`` (DIR holds a complete run of another
    config, replaced with --overwrite) or ``"interrupted"`` (DIR holds an interrupted run of
    this config, continued with --resume).
    """
    kind = "channel" if phase == "figures" else FAST
    ref = references(kind)
    case = Case.make(tmp_path, CONFIGS[kind], ref)
    allowed = {name: {digest} for name, digest in _outputs(ref).items()}
    args = case.run_args()
    old_checkpoint = None
    if previous == "complete":
        other = references("channel-other")
        shutil.copytree(other, case.out)
        for name, digest in _outputs(other).items():
            allowed.setdefault(name, set()).add(digest)
        args = case.run_args("--overwrite")
    elif previous == "interrupted":
        proc = spawn(*case.run_args(), cwd=case.root)
        strike(proc, case.out, Point(CHECKPOINT, 3), signal.SIGINT)
        assert check_killed(proc, signal.SIGINT)[0] == 130
        for p in case.out.iterdir():
            if p.name in ("result.nc", "plugs.csv", "summary.json", "profiles.png",
                          "plug_growth.png"):  # fmt: skip
                allowed.setdefault(p.name, set()).add(sha256(p))  # the interrupted run's
        old_checkpoint = (case.out / CHECKPOINT).read_bytes()
        args = ["run", "--resume", case.out, "--quiet"]
    limit = _limit(phase, ref, len(valid_checkpoint.final))
    res = cli(*args, cwd=case.root, preexec_fn=file_size_limit(limit))
    assert res.returncode == 1, (phase, limit, res.returncode, res.stderr)
    line = one_line(res.stderr).lower()
    assert "too large" in line or "space" in line or "disk" in line, line
    _assert_no_partial_file(case.out, allowed)
    if old_checkpoint is not None and phase in (
        "config.toml",
        "first checkpoint",
        "later checkpoint",
    ):
        # the checkpoint the resume started from is still there, whole, or a newer whole one
        assert (case.out / CHECKPOINT).exists()
    if previous == "none":
        _check_phase(case.out, phase, ref)
    case.assert_outside_unchanged()
    recover(case)
    assert_final(ref, case.out)
    case.assert_outside_unchanged()


@pytest.mark.parametrize("phase", ["later checkpoint", "result.nc"])
def test_disk_full_then_resume(tmp_path, references, valid_checkpoint, phase):
    disk_full(tmp_path, references, valid_checkpoint, phase, "none")


PHASES = ["config.toml", "first checkpoint", "later checkpoint", "result.nc", "figures"]


@pytest.mark.slow
@pytest.mark.parametrize("previous", ["none", "complete", "interrupted"])
@pytest.mark.parametrize("phase", PHASES)
def test_disk_full_matrix(tmp_path, references, valid_checkpoint, phase, previous):
    disk_full(tmp_path, references, valid_checkpoint, phase, previous)
