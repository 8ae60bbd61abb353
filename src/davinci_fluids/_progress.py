"""Progress bars that work in a terminal and in a notebook, and never warn on import.

``tqdm.auto`` warns ("IProgress not found") as soon as it is imported in a Jupyter kernel
without ipywidgets, and its bars are off there (a kernel's stderr is no terminal).  So the bar
class is chosen when a bar is made: in a kernel, tqdm's widget bar where ipywidgets is
installed, else its text bar, shown by default; elsewhere the text bar, shown when stderr is a
terminal.
"""

from __future__ import annotations

import importlib.util
import sys
from typing import Any


def in_notebook() -> bool:
    """True inside a Jupyter kernel (IPython's kernel app is running)."""
    ipython = sys.modules.get("IPython")
    get = getattr(ipython, "get_ipython", None)
    shell = get() if get is not None else None
    return shell is not None and "IPKernelApp" in getattr(shell, "config", {})


def progress_bar(*, show: bool | None = None, **options: Any) -> Any:
    """A tqdm bar; ``show`` None: in a notebook, or when stderr is a terminal."""
    if in_notebook():
        if importlib.util.find_spec("ipywidgets") is not None:
            from tqdm.notebook import tqdm
        else:
            from tqdm.std import tqdm
        disable = False if show is None else not show
    else:
        from tqdm.std import tqdm

        disable = None if show is None else not show  # None: off unless stderr is a terminal
    return tqdm(disable=disable, **options)
