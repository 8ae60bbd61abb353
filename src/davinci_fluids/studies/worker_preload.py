"""What a sweep's local worker processes have loaded before their first member.

A local cluster's workers are forked from one server process (``forkserver``) that imports
this module first (:data:`davinci_fluids.studies.sweeps.WORKER_PRELOAD`). Importing it loads
what every member's run needs and would otherwise load on its first member, in every worker:

- the modules that the build and validation leave unloaded (xarray with pandas, h5netcdf,
  SciPy's ndimage, sparse and optimize: ``davinci_fluids._lazy``), and the run, output and
  analysis code;
- the channel's compiled kernel: numba loads a kernel's cached machine code on its first call
  (0.7 s for the taut string on this machine), so one call on three cells here saves it in
  every worker. The 2D kernels load in a tenth of that and are left to their first use.

Nothing here runs a simulation or touches a file.
"""

from __future__ import annotations

import importlib

import numpy as np

#: modules a member's run executes, loaded once in the fork server
MODULES = (
    "xarray",
    "h5netcdf",
    "scipy.ndimage",
    "scipy.sparse",
    "scipy.sparse.csgraph",
    "scipy.optimize",
    "davinci_fluids.api",
    "davinci_fluids.runs",
    "davinci_fluids.io.output",
    "davinci_fluids.analysis.growth",
    "davinci_fluids.accessor",
)


def preload() -> None:
    """Import :data:`MODULES` and call the channel's kernel once."""
    for name in MODULES:
        importlib.import_module(name)
    from davinci_fluids.prox import tv1d

    tv1d(np.array([1.0, 2.0, 3.0]), 0.1)


preload()
