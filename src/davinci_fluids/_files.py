"""A temporary file (or directory) beside its destination, removed whatever interrupts its
writer."""

from __future__ import annotations

import os
import secrets
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def temporary_file(directory: Path, prefix: str, suffix: str, *, is_directory: bool = False
                   ) -> Iterator[Path]:  # fmt: skip
    """A new, empty file ``directory/<prefix><random>.tmp<suffix>`` (mode 0600; with
    ``is_directory``, a directory, mode 0700: a Zarr store), removed on exit unless it was
    moved away (``os.replace`` onto its destination).

    The name is chosen before the file exists, so that a Ctrl-C or SIGTERM at any instant,
    the one right after the file's creation included, leaves nothing behind: with
    :func:`tempfile.mkstemp` the interrupt could land between the creation and the return of
    the name (the fault tests strike exactly then, on a temporary appearing). ``O_EXCL``
    makes the creation as safe as mkstemp's: a file already at the name (48 random bits:
    planted, never by chance) is neither followed nor removed. The real suffix stays last,
    since writers such as matplotlib pick the format from it.
    """
    path = directory / f"{prefix}{secrets.token_hex(6)}.tmp{suffix}"
    ours = True
    try:
        try:
            if is_directory:
                os.mkdir(path, 0o700)  # exclusive, as O_EXCL
            else:
                os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
        except FileExistsError:
            ours = False
            raise
        yield path
    finally:
        if ours and path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif ours and path.exists():
            path.unlink()
