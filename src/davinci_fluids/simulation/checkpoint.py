"""The loop's state, written to checkpoints so that a run can resume bitwise.

A checkpoint holds everything the loop and its trackers need to continue: the position in the
step plan, the state, every tracker's record and the stepper's own state between steps (a
warm-start dual).

Format (data only, versioned)
-----------------------------
One ``.npz`` archive (NumPy's zip of ``.npy`` arrays, read with ``allow_pickle=False``): every
array of the state is an entry ``a0``, ``a1``, …, and the entry ``header`` is UTF-8 JSON bytes:

- ``format`` (``"davinci-checkpoint"``) and ``version`` (:data:`FORMAT_VERSION`);
- ``package_version``; ``config`` (the effective config as TOML) and its ``config_sha256``;
  ``inputs``: the SHA-256 of every input file (a mask), by config key;
- ``state``: the :class:`LoopState` as a JSON tree, in which arrays are references to entries,
  tuples, dicts with non-string keys, :class:`~davinci_fluids.fields.State` and registered
  record classes are tagged objects.

Nothing in a checkpoint is code: only the classes registered with
:func:`register_record_type` can be rebuilt, and only from their fields; an unknown tag is an
error.  Unlike a pickle, a crafted checkpoint cannot run anything.

Writing is atomic: a new file under a unique temporary name in the same directory (created
exclusively, so a planted symlink is never followed), fsynced, moved into place with
:func:`os.replace`, then the directory fsynced.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from davinci_fluids._files import temporary_file
from davinci_fluids._version import __version__
from davinci_fluids.errors import ConfigError
from davinci_fluids.fields import State

CHECKPOINT_NAME = "checkpoint.npz"
FORMAT = "davinci-checkpoint"
FORMAT_VERSION = 1


@dataclass
class LoopState:
    """Everything needed to continue a run: written to checkpoints.

    Attributes
    ----------
    interval, step_in_interval
        Position in the step plan (snapshot interval, step within it).
    t
        Time reached [s] (from the plan, not accumulated, so snapshot times are exact).
    velocity
        The state (a bare array for one-field steppers, else a :class:`State`).
    records
        Each tracker's record, by tracker name.
    steps_done, status
        Steps taken so far; ``"running"``, ``"complete"``, ``"interrupted"`` or
        ``"failed at t = …: …"``.
    solver_state
        The stepper's :meth:`~davinci_fluids.solvers.base.Stepper.get_state`.
    """

    interval: int
    step_in_interval: int
    t: float
    velocity: np.ndarray | State
    records: dict[str, Any] = field(default_factory=dict)
    steps_done: int = 0
    status: str = "running"
    solver_state: Any = None


#: classes a checkpoint may rebuild, by name (see :func:`register_record_type`)
RECORD_TYPES: dict[str, type] = {}


def register_record_type(cls: type) -> type:
    """Allow instances of the dataclass ``cls`` in checkpoints (trackers' records).

    Usable as a class decorator.  The class is rebuilt from its fields only.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls.__name__} must be a dataclass to be stored in checkpoints")
    RECORD_TYPES[cls.__name__] = cls
    return cls


register_record_type(LoopState)


class _Encoder:
    """The JSON tree of a value, with its arrays set aside."""

    def __init__(self) -> None:
        self.arrays: dict[str, np.ndarray] = {}

    def __call__(self, value: Any) -> Any:
        if value is None or isinstance(value, bool | int | float | str):
            return value
        if isinstance(value, np.generic):
            return value.item()
        if isinstance(value, np.ndarray):
            if value.dtype.hasobject:
                raise TypeError("object arrays cannot be stored in a checkpoint")
            key = f"a{len(self.arrays)}"
            self.arrays[key] = value
            return {"__array__": key}
        if isinstance(value, State):
            return {"__state__": {k: self(v) for k, v in value.items()}}
        if isinstance(value, tuple):
            return {"__tuple__": [self(v) for v in value]}
        if isinstance(value, list):
            return [self(v) for v in value]
        if isinstance(value, dict):
            return {"__dict__": [[self(k), self(v)] for k, v in value.items()]}
        name = type(value).__name__
        if dataclasses.is_dataclass(value) and RECORD_TYPES.get(name) is type(value):
            fields = {f.name: self(getattr(value, f.name)) for f in dataclasses.fields(value)}
            return {"__record__": name, "fields": fields}
        raise TypeError(
            f"a {name} cannot be stored in a checkpoint: tracker records hold numbers, strings, "
            "arrays, lists, tuples, dicts and dataclasses registered with register_record_type"
        )


def _decode(tree: Any, arrays: Any) -> Any:
    if tree is None or isinstance(tree, bool | int | float | str):
        return tree
    if isinstance(tree, list):
        return [_decode(v, arrays) for v in tree]
    if not isinstance(tree, dict) or len(tree) not in (1, 2):
        raise ValueError("unexpected entry in the state tree")
    if "__array__" in tree:
        return np.array(arrays[tree["__array__"]])
    if "__state__" in tree:
        return State({k: _decode(v, arrays) for k, v in tree["__state__"].items()})
    if "__tuple__" in tree:
        return tuple(_decode(v, arrays) for v in tree["__tuple__"])
    if "__dict__" in tree:
        return {_decode(k, arrays): _decode(v, arrays) for k, v in tree["__dict__"]}
    if "__record__" in tree:
        cls = RECORD_TYPES.get(tree["__record__"])
        if cls is None:
            raise ValueError(f"unknown record type {tree['__record__']!r}")
        return cls(**{k: _decode(v, arrays) for k, v in tree["fields"].items()})
    raise ValueError(f"unexpected tag {sorted(tree)}")


def sha256_file(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes (input files are hashed into checkpoints and outputs)."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def fsync_directory(directory: Path) -> None:
    """Make a rename in ``directory`` durable (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_checkpoint(
    state: LoopState,
    directory: Path,
    *,
    config: str = "",
    inputs: dict[str, str] | None = None,
) -> None:
    """Write ``state`` to ``directory/checkpoint.npz`` atomically (see module docstring)."""
    encode = _Encoder()
    header = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "package_version": __version__,
        "config": config,
        "config_sha256": hashlib.sha256(config.encode()).hexdigest(),
        "inputs": dict(inputs or {}),
        "state": encode(state),
    }
    payload = {"header": np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)}
    payload.update(encode.arrays)
    buffer = io.BytesIO()
    np.savez(buffer, **payload)
    directory.mkdir(parents=True, exist_ok=True)
    with temporary_file(directory, ".checkpoint.", "") as tmp:
        with open(tmp, "wb") as fh:
            fh.write(buffer.getbuffer())
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, directory / CHECKPOINT_NAME)
    fsync_directory(directory)


@dataclass(frozen=True)
class Checkpoint:
    """A checkpoint read back: the state and what it was made from."""

    state: LoopState
    config: str
    config_sha256: str
    inputs: dict[str, str]
    package_version: str


def read_checkpoint(directory: str | os.PathLike) -> Checkpoint:
    """Read and check the checkpoint a run left in ``directory``.

    Raises :class:`ConfigError` (key ``--resume``) for a missing, truncated, foreign or
    corrupted file, naming what is wrong; nothing in it is executed.
    """
    path = Path(directory) / CHECKPOINT_NAME
    if not path.is_file():
        raise ConfigError("--resume", f"no checkpoint ({CHECKPOINT_NAME}) in {directory}")
    try:
        _check_entry_sizes(path)
        with np.load(path, allow_pickle=False) as archive:
            header = json.loads(bytes(archive["header"]).decode())
            if not isinstance(header, dict):
                raise ValueError("its header is not a table")
            if header.get("format") != FORMAT:
                raise ValueError("not a davinci checkpoint")
            if header.get("version") != FORMAT_VERSION:
                raise ValueError(
                    f"format version {header.get('version')!r}, this davinci-fluids reads "
                    f"version {FORMAT_VERSION}"
                )
            state = _decode(header["state"], archive)
            config = str(header["config"])
            if hashlib.sha256(config.encode()).hexdigest() != header["config_sha256"]:
                raise ValueError("its config does not match its own hash")
    except (OSError, ValueError, KeyError, TypeError, AttributeError, zipfile.BadZipFile,
            EOFError, UnicodeDecodeError, RecursionError, MemoryError) as exc:  # fmt: skip
        raise ConfigError(
            "--resume", f"{path} is not a readable checkpoint ({type(exc).__name__}: {exc})"
        ) from None
    if not isinstance(state, LoopState):
        raise ConfigError("--resume", f"{path} holds no loop state")
    return Checkpoint(state, config, header["config_sha256"], dict(header.get("inputs", {})),
                      str(header.get("package_version", "")))  # fmt: skip


def _check_entry_sizes(path: Path) -> None:
    """Refuse an archive whose arrays claim more bytes than their entries hold, before any
    is allocated (a forged header must not make us allocate 90 GB)."""
    with zipfile.ZipFile(path) as archive:
        for info in archive.infolist():
            if not info.filename.endswith(".npy"):
                raise ValueError(f"unexpected entry {info.filename!r}")
            with archive.open(info) as fh:
                version = np.lib.format.read_magic(fh)
                read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                        else np.lib.format.read_array_header_2_0)  # fmt: skip
                shape, _, dtype = read(fh)
            if dtype.hasobject:
                raise ValueError(f"entry {info.filename!r} holds Python objects")
            claimed = int(np.prod(shape, dtype=object)) * dtype.itemsize
            if claimed > info.file_size:
                raise ValueError(
                    f"entry {info.filename!r} claims {claimed} bytes in {info.file_size}"
                )


def load_checkpoint(directory: str | os.PathLike) -> LoopState:
    """The loop state of the checkpoint in ``directory`` (:func:`read_checkpoint`)."""
    return read_checkpoint(directory).state


__all__ = [
    "CHECKPOINT_NAME",
    "Checkpoint",
    "LoopState",
    "fsync_directory",
    "load_checkpoint",
    "read_checkpoint",
    "register_record_type",
    "sha256_file",
    "write_checkpoint",
]
