"""The run directory: its lock, its manifest, and what may be written into it.

The lifecycle of a run into DIR (docs/reliability.md):

1. DIR is checked (a directory, or a path that can be one; not a file, not under a file) and
   **locked** (``DIR/.davinci.lock``, an exclusive ``flock``: the kernel drops it when the
   process dies, even by SIGKILL, so there is no stale lock to clean up).
2. A fresh run refuses a DIR that holds another run (a checkpoint, a manifest or a result)
   unless ``--overwrite``; with it, the old manifest and checkpoint go first, so that nothing
   left half-replaced can pass for complete.
3. The loop writes checkpoints (data only, :mod:`davinci_fluids.simulation.checkpoint`).
4. The outputs are written, each under a unique temporary name and renamed into place, and
   fsynced; then the **manifest** ``DIR/manifest.json`` (the status and the SHA-256 of every
   output), written last; only then is the checkpoint removed.  "Complete" is the manifest,
   and a manifest is written only after everything it lists is on disk.
5. ``--resume DIR`` continues from the checkpoint if there is one (a loop that had finished
   only rebuilds its outputs from it), else verifies the manifest against the files.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from davinci_fluids._version import __version__
from davinci_fluids.errors import ConfigError
from davinci_fluids.simulation.checkpoint import CHECKPOINT_NAME, fsync_directory, sha256_file

LOCK_NAME = ".davinci.lock"
MANIFEST_NAME = "manifest.json"
#: files a run writes; a directory holding any of them holds a run
RUN_FILES = ("result.nc", MANIFEST_NAME, CHECKPOINT_NAME)


def prepare_directory(out: Path) -> Path:
    """Make ``out`` a writable directory, or refuse with one line naming ``--out``."""
    for parent in [out, *out.parents]:
        if parent.exists() and not parent.is_dir():
            what = "is" if parent == out else f"is under {parent}, which is"
            raise ConfigError("--out", f"{out} {what} a file, not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError("--out", f"cannot create {out}: {exc.strerror}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise ConfigError("--out", f"{out} is not writable")
    return out


class RunLock:
    """An exclusive lock on a run directory, held while a run writes it."""

    def __init__(self, out: Path) -> None:
        self.path = out / LOCK_NAME
        self._fd: int | None = None

    def __enter__(self) -> RunLock:
        try:
            # O_NOFOLLOW: a symlink planted at the lock's name is refused, never followed
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        except OSError as exc:
            raise ConfigError("--out", f"cannot lock {self.path}: {exc.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise ConfigError(
                    "--out", f"{self.path.parent} is being written by another davinci run"
                ) from None
            raise ConfigError("--out", f"cannot lock {self.path}: {exc.strerror}") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


def holds_run(out: Path) -> list[str]:
    """The run files present in ``out``."""
    return [name for name in RUN_FILES if (out / name).exists()]


@dataclass(frozen=True)
class Manifest:
    """What a finished run wrote: its status and the hash of every output."""

    status: str
    files: dict[str, str]
    version: str

    def verify(self, out: Path) -> list[str]:
        """The listed outputs that are missing or differ from their hash."""
        bad = []
        for name, digest in self.files.items():
            path = out / name
            if not path.is_file():
                bad.append(f"{name} is missing")
            elif sha256_file(path) != digest:
                bad.append(f"{name} differs from the run's")
        return bad


def write_manifest(out: Path, status: str, files: list[Path], write_text: Any) -> None:
    """Write ``manifest.json`` last, after every listed output is on disk and fsynced."""
    fsync_directory(out)
    manifest = {
        "status": status,
        "files": {p.name: sha256_file(p) for p in files},
        "version": __version__,
    }
    write_text(out / MANIFEST_NAME, json.dumps(manifest, indent=2) + "\n")
    fsync_directory(out)


def read_manifest(out: Path) -> Manifest | None:
    """The manifest of ``out``, or None where there is none or it is unreadable."""
    path = out / MANIFEST_NAME
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return Manifest(str(data["status"]), dict(data["files"]), str(data.get("version")))
    except (OSError, ValueError, KeyError, TypeError):
        return None


#: the names of the writers' temporary files: ``.<stem>.<random>.tmp<suffix>`` (outputs) and
#: ``.checkpoint.<random>.tmp`` (checkpoints)
_TEMPORARY_STEMS = ("result", "plugs", "summary", "config", "manifest", "profiles",
                    "velocity_maps", "plug_growth", "checkpoint")  # fmt: skip


def remove_stale_temporaries(out: Path) -> list[str]:
    """Remove what a killed writer left (its temporary files), under the lock: no other
    davinci process is writing DIR then.  Returns the names removed."""
    removed = []
    for path in out.iterdir():
        name = path.name
        stem = name[1:].split(".", 1)[0]
        if (name.startswith(".") and stem in _TEMPORARY_STEMS and ".tmp" in name
                and path.is_file() and not path.is_symlink()):  # fmt: skip
            path.unlink()
            removed.append(name)
    return removed


def clear_previous_run(out: Path) -> None:
    """Before ``--overwrite``: remove the marks of the previous run (its manifest first, so
    that a crash in between never leaves a manifest over replaced files)."""
    for name in (MANIFEST_NAME, CHECKPOINT_NAME):
        (out / name).unlink(missing_ok=True)
    fsync_directory(out)


__all__ = [
    "LOCK_NAME",
    "MANIFEST_NAME",
    "Manifest",
    "RunLock",
    "clear_previous_run",
    "holds_run",
    "prepare_directory",
    "read_manifest",
    "remove_stale_temporaries",
    "write_manifest",
]
