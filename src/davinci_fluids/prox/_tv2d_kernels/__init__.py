"""Compiled kernels of the 2D TV prox (numba, ``cache=True``, ``parallel=True``), by family.

Same arithmetic as the readable twins in :mod:`davinci_fluids.prox._tv2d_reference` (read that
module first for the grid, face and group conventions); tests hold each kernel equal to its
twin on random inputs.  Every kernel loops over rows with ``prange`` and over a row's cells
serially.  Each kernel exists in two builds (:mod:`.builds`): serial, and multi-threaded over
the cores (``parallel=True``); ``tv2d`` uses the threaded build only on large grids, where it
pays off.  Callers import the kernels through the facade
:mod:`davinci_fluids.prox._tv2d_kernel`, not from these modules.

Neighbours wrap around the array edges: the east neighbour of row ``n0 − 1`` is row 0 and so
on.  The face masks decide whether the wrapped face exists: ``fx[n0 − 1, :]`` (``fy[:, n1 −
1]``) is set only for a periodic axis, so the same code serves walls and periodic boundaries.

Arrays: ``inside``, ``fx``, ``fy`` are ``uint8`` ``(n0, n1)`` (mask, interior x-/y-faces);
``radius``, ``mass``, ``w``, ``u``, ``z`` are float64 ``(n0, n1)``; the dual ``q`` is float64
``(ncomp [+ 4], n0, n1)`` with the wall entries (E, W, N, S) last when ``walls`` is set;
``ax``/``ay`` the face differences of the current primal (``face_differences``);
``cw`` the ``(4, n0, n1)`` wall capacities and ``vw`` the wall velocity per cell.
Schemes: 0 ``"iso"``, 1 ``"sym4"``, 2 ``"upwind"`` (:mod:`.common`).

Modules:

* :mod:`.common`: scheme codes, component counts and the fastmath flags of the row loops;
* :mod:`.generic`: generic kernels (every scheme), driven by ``fista``;
* :mod:`.upwind`: fused kernels for the default ``"upwind"`` scheme, two passes per FISTA
  iteration, driven by ``fista_upwind``;
* :mod:`.iso`: fused kernels for ``"iso"`` (the benchmark's problem), one pass per FISTA
  iteration, driven by ``fista_iso``;
* :mod:`.regions`: plug-region labelling (union–find) and the polish candidate (not
  threaded, one build);
* :mod:`.builds`: the serial and threaded builds of the first three families.

The first three families' kernels are plain Python functions here (``_name``); only their
builds are compiled.  The ``njit`` helpers they call are imported at module level, so numba
sees them as globals (and inlines the ``inline="always"`` ones).
"""
