"""Shared helpers of the command-line tests."""

import subprocess
import sys


def davinci(*args, cwd=None, timeout=120):
    """Run ``python -m davinci_fluids ARGS`` as a real process."""
    return subprocess.run(
        [sys.executable, "-m", "davinci_fluids", *args],
        capture_output=True, text=True, cwd=cwd, timeout=timeout,
    )  # fmt: skip


def write(tmp_path, text, name="case.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path
