"""Compiled kernels of the 2D TV prox: the names ``tv2d``, the tests and the benchmarks use.

The kernels live in the private package :mod:`davinci_fluids.prox._tv2d_kernels`, one module
per family (its docstring gives the array and boundary conventions): generic kernels for
every scheme (``generic``), fused kernels for ``"upwind"`` (``upwind``) and for ``"iso"``
(``iso``), the serial and threaded builds of those three (``builds``), and the plug-region
kernels (``regions``).  Readable twins: :mod:`davinci_fluids.prox._tv2d_reference`.

This module re-exports the scheme constants, the two builds :data:`SERIAL` and
:data:`PARALLEL`, the serial build's kernels under their plain names (``fista``,
``fista_upwind``, ``iso_step``, …) and :func:`label_regions` / :func:`region_polish`.
"""

from __future__ import annotations

from davinci_fluids.prox._tv2d_kernels.builds import PARALLEL, SERIAL
from davinci_fluids.prox._tv2d_kernels.common import ISO, NCOMP, SCHEME_CODE, SYM4, UPWIND
from davinci_fluids.prox._tv2d_kernels.regions import label_regions, region_polish

__all__ = [
    "ISO",
    "NCOMP",
    "PARALLEL",
    "SCHEME_CODE",
    "SERIAL",
    "SYM4",
    "UPWIND",
    "adjoint",
    "dual_ascent",
    "face_differences",
    "fista",
    "fista_iso",
    "fista_upwind",
    "gap_terms",
    "iso_gap",
    "iso_primal",
    "iso_step",
    "label_regions",
    "primal_from_dual",
    "region_polish",
    "upwind_ascent",
    "upwind_gap",
    "upwind_update",
]

primal_from_dual = SERIAL.primal_from_dual
dual_ascent = SERIAL.dual_ascent
adjoint = SERIAL.adjoint
gap_terms = SERIAL.gap_terms
face_differences = SERIAL.face_differences
fista = SERIAL.fista
upwind_ascent = SERIAL.upwind_ascent
upwind_update = SERIAL.upwind_update
upwind_gap = SERIAL.upwind_gap
fista_upwind = SERIAL.fista_upwind
iso_step = SERIAL.iso_step
iso_primal = SERIAL.iso_primal
iso_gap = SERIAL.iso_gap
fista_iso = SERIAL.fista_iso
