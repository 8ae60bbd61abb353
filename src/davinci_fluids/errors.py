"""Exceptions raised for bad input and failed runs.

Every user-facing error names the offending key and what is allowed, so that the command
line can print it as one line and exit with status 2 (see :mod:`davinci_fluids.cli`).
"""

from __future__ import annotations


class DavinciError(Exception):
    """Base class of all errors the package raises on purpose."""


class ConfigError(DavinciError, ValueError):
    """Invalid input: a config key, a parameter or a profile.

    Parameters
    ----------
    key
        Dotted name of the offending key, for example ``"material.density"``.
    message
        What is wrong and what is allowed.
    """

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        self.message = message
        super().__init__(f"{key}: {message}" if key else message)


class SimulationError(DavinciError, RuntimeError):
    """A run that cannot continue (non-finite state, solver failure)."""
