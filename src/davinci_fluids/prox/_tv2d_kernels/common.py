"""Constants shared by the 2D TV prox kernel families (:mod:`davinci_fluids.prox._tv2d_kernels`).

Scheme codes and dual component counts, as in the readable twin
:mod:`davinci_fluids.prox._tv2d_reference`, and the fastmath flags of the fused row loops
(:mod:`.upwind`, :mod:`.iso`).
"""

from __future__ import annotations

ISO, SYM4, UPWIND = 0, 1, 2
SCHEME_CODE = {"iso": ISO, "sym4": SYM4, "upwind": UPWIND}
NCOMP = (2, 8, 4)

#: fastmath flags of the vectorised row loops (``_up_row``, ``_gap_row``, ``_iso_ascent_row``,
#: ``_iso_gap_row``); see the comment above :func:`.upwind._up_row` for why
_FAST = {"reassoc", "contract"}
