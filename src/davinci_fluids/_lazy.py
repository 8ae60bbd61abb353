"""Modules loaded on first use, so that building and validating a run does not pay for them.

``davinci validate`` and the build of a simulation need NumPy, pydantic and the kernels, but
not xarray (with pandas) or SciPy's ndimage, sparse and optimize, which together cost about a
second to import; the modules of the time loop, the outputs and the analysis name them with
:func:`lazy_module` instead of ``import`` (SPEC 1 of the Scientific Python project describes
the pattern).

Why not the standard library's :class:`importlib.util.LazyLoader`: on Python 3.11 (this
package's floor) it is not thread-safe. Its module object turns into a plain, still empty
module *before* the module's code has run, and runs that code outside the import lock, so a
second thread that touches it meanwhile gets an ``AttributeError`` or a half-initialised
module (CPython gh-114763, fixed in 3.12.3; eight threads on a module whose import takes
0.3 s: seven ``AttributeError``). The proxy here imports with
:func:`importlib.import_module`, whose per-module locks make a concurrent first use wait for
the one import, and holds the real module from then on.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import threading
from types import ModuleType
from typing import Any


class LazyModule:
    """A stand-in for the module ``name`` that imports it on the first attribute access.

    Every attribute access is forwarded to the real module (one Python call more than a plain
    module attribute; the package uses these outside its inner loops). Until then the module
    is not in ``sys.modules`` at all.
    """

    __slots__ = ("_lazy_name", "_lazy_module", "_lazy_lock")

    def __init__(self, name: str) -> None:
        object.__setattr__(self, "_lazy_name", name)
        object.__setattr__(self, "_lazy_module", None)
        object.__setattr__(self, "_lazy_lock", threading.Lock())

    def _load(self) -> ModuleType:
        module = self._lazy_module
        if module is None:
            with self._lazy_lock:  # import_module's module lock does the rest
                module = self._lazy_module
                if module is None:
                    module = importlib.import_module(self._lazy_name)
                    object.__setattr__(self, "_lazy_module", module)
        return module

    def __getattr__(self, attr: str) -> Any:
        return getattr(self._load(), attr)

    def __setattr__(self, attr: str, value: Any) -> None:
        setattr(self._load(), attr, value)

    def __dir__(self) -> list[str]:
        return dir(self._load())

    def __repr__(self) -> str:
        state = "loaded" if self._lazy_module is not None else "not loaded yet"
        return f"<lazy module {self._lazy_name!r} ({state})>"


def lazy_module(name: str) -> Any:
    """The module ``name``, imported on its first attribute access (at once if already
    imported).

    Parameters
    ----------
    name : str
        Absolute module name, for example ``"xarray"`` or ``"scipy.ndimage"``.

    Raises
    ------
    ModuleNotFoundError
        When the module is not installed (checked now, not at first use; for a dotted name
        this imports its parent package, such as ``scipy``, which is cheap).
    """
    loaded = sys.modules.get(name)
    if loaded is not None:
        return loaded
    if importlib.util.find_spec(name) is None:
        raise ModuleNotFoundError(f"No module named {name!r}", name=name)
    return LazyModule(name)
