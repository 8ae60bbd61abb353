"""Serial and threaded builds of the generic, fused upwind and fused iso kernels of the 2D TV prox.

:data:`SERIAL` and :data:`PARALLEL` are namespaces of the compiled kernels (``fista``,
``upwind_ascent``, ``iso_step``, …) built from the plain functions of :mod:`.generic`,
:mod:`.upwind` and :mod:`.iso`.  Each copy (:func:`_copy`) gets a snapshot of the globals of
the module that defines the function, so it finds that module's ``njit`` helpers and
constants (those modules are fully imported above, so the snapshot holds all of them); the
FISTA drivers get their build's kernels bound as extra globals (``*_k``).  Readable twins:
:mod:`davinci_fluids.prox._tv2d_reference`.
"""

from __future__ import annotations

import types

from numba import njit

from davinci_fluids.prox._tv2d_kernels.generic import (
    _adjoint,
    _dual_ascent,
    _face_differences,
    _fista,
    _gap_terms,
    _primal_from_dual,
)
from davinci_fluids.prox._tv2d_kernels.iso import (
    _fista_iso,
    _iso_gap,
    _iso_primal,
    _iso_step,
)
from davinci_fluids.prox._tv2d_kernels.upwind import (
    _fista_upwind,
    _upwind_ascent,
    _upwind_gap,
    _upwind_update,
)


# Two builds of every kernel from the same source: serial (``prange`` runs as ``range``) and
# multi-threaded.  Threads pay off only on large grids (a parallel region costs 10–30 µs, and
# far more when the other core is busy); ``tv2d`` picks the build by grid size.  Each build is
# a copy of the Python function under its own name, so numba's on-disk cache keeps them apart.
def _copy(fn, suffix, **globals_):
    g = dict(fn.__globals__)
    g.update(globals_)
    out = types.FunctionType(fn.__code__, g, fn.__name__ + suffix, fn.__defaults__, fn.__closure__)
    out.__qualname__ = fn.__qualname__ + suffix
    out.__doc__ = fn.__doc__
    return out


def _build(parallel):
    sfx = "_par" if parallel else ""
    opts = dict(cache=True, parallel=parallel, fastmath=False, error_model="numpy")
    ks = {
        name: njit(**opts)(_copy(fn, sfx))
        for name, fn in (
            ("primal_from_dual", _primal_from_dual),
            ("dual_ascent", _dual_ascent),
            ("adjoint", _adjoint),
            ("gap_terms", _gap_terms),
            ("face_differences", _face_differences),
            ("upwind_ascent", _upwind_ascent),
            ("upwind_update", _upwind_update),
            ("upwind_gap", _upwind_gap),
            ("iso_step", _iso_step),
            ("iso_primal", _iso_primal),
            ("iso_gap", _iso_gap),
        )
    }
    ks["fista"] = njit(cache=True)(
        _copy(
            _fista, sfx,
            primal_from_dual_k=ks["primal_from_dual"],
            dual_ascent_k=ks["dual_ascent"],
            adjoint_k=ks["adjoint"],
            face_differences_k=ks["face_differences"],
        )
    )  # fmt: skip
    ks["fista_upwind"] = njit(cache=True)(
        _copy(
            _fista_upwind, sfx,
            upwind_ascent_k=ks["upwind_ascent"],
            upwind_update_k=ks["upwind_update"],
        )
    )  # fmt: skip
    ks["fista_iso"] = njit(cache=True)(
        _copy(_fista_iso, sfx, iso_step_k=ks["iso_step"])
    )  # fmt: skip
    return types.SimpleNamespace(**ks)


SERIAL = _build(False)
PARALLEL = _build(True)
