"""Modules loaded on first use, so that building and validating a run does not pay for them.

``davinci validate`` and the build of a simulation need NumPy, pydantic and the kernels, but
not xarray (with pandas) or SciPy's ndimage and optimize, which together cost about a second
to import; the modules of the time loop and of the analysis name them with :func:`lazy_module`
instead of ``import``. The mechanism is the standard library's
:class:`importlib.util.LazyLoader`: the module object exists at once and is executed on the
first attribute access (SPEC 1 of the Scientific Python project describes the same pattern).
"""

from __future__ import annotations

import importlib.util
import sys
from types import ModuleType


def lazy_module(name: str) -> ModuleType:
    """The module ``name``, executed on its first attribute access (at once if already loaded).

    Parameters
    ----------
    name : str
        Absolute module name, for example ``"xarray"`` or ``"scipy.ndimage"``.

    Raises
    ------
    ModuleNotFoundError
        When the module is not installed (checked now, not at first use).
    """
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.find_spec(name)
    if spec is None or spec.loader is None:
        raise ModuleNotFoundError(f"No module named {name!r}", name=name)
    loader = importlib.util.LazyLoader(spec.loader)
    spec.loader = loader
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    loader.exec_module(module)
    return module
