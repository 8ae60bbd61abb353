"""The data of front tracking: seeds, monotone pieces, plugs, plug states and the solution.

* :class:`_Seed` — where a plug nucleates at t = 0 (an extremum, a plateau or a free end);
* :class:`_Piece` — a monotone stretch of the outer profile between two seeds, sampled;
* :class:`_Plug` — a plug as the run of seeds it has swallowed, with its deficit rate;
* :class:`_State` — the exact states of all plugs at one time;
* :class:`FrontSolution` — the public result of :func:`solve_fronts`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class FrontSolution:
    """Result of :func:`solve_fronts`.

    Attributes
    ----------
    times
        (nt,) the requested output times [s].
    x
        (nx,) cell centres of the channel [m].
    velocity
        (nt, nx) front-tracking velocity at the cell centres [m s⁻¹]: the plug velocity
        inside plugs, ``v₀ + a t`` outside.
    plugs
        One dict per plug per output time, keys ``time`` [s], ``plug_id``, ``left``,
        ``right`` [m] (in [a, b); ``left > right`` for a plug wrapped across a periodic
        seam), ``width`` [m], ``velocity`` [m s⁻¹], ``mass`` (∫ρ dx, kg m⁻²),
        ``friction_force`` (``F(r+) − F(l−)``, N m⁻²), ``acceleration`` [m s⁻²],
        ``boundary_speed_left``, ``boundary_speed_right`` [m s⁻¹].  At t = 0 a plug of zero
        width has infinite deceleration and boundary speeds (reported as ±inf).
    events
        Dicts with ``time`` [s], ``kind`` (``"nucleation"``, ``"merge"`` or ``"wall"``)
        and ``plug_ids`` (the surviving, smallest id first).
    plug_id
        (nt, nx) int: the id of the plug containing each cell centre, −1 outside plugs.
    """

    times: np.ndarray
    x: np.ndarray
    velocity: np.ndarray
    plugs: list[dict]
    events: list[dict]
    plug_id: np.ndarray


@dataclass
class _Seed:
    """Where a plug nucleates at t = 0: an extremum, a plateau or a free end.

    ``p ≤ m ≤ q`` in extended coordinates (``p`` in [a, b)); ``[p, q]`` is flat at t = 0
    (``p = q = m`` for a point extremum).  ``m`` is where sgn ∂ₓv jumps from ``s_left`` to
    ``s_right`` (0 stands for a free end, where the flux vanishes).
    """

    p: float
    q: float
    m: float
    s_left: int
    s_right: int
    kind: str  # "max", "min", "step" or "end"
    c_m: float = 0.0

    @property
    def rate(self) -> float:
        """dD/dt contributed by this seed [Pa]: (s_L − s_R) c(m)."""
        return (self.s_left - self.s_right) * self.c_m


@dataclass
class _Piece:
    """A monotone stretch of the outer profile between two seeds, sampled at nodes."""

    x: np.ndarray
    v0: np.ndarray
    dv0: np.ndarray
    kappa: np.ndarray
    dkappa: np.ndarray
    s: int


@dataclass
class _Plug:
    """A plug: the consecutive seeds ``first..last`` (cyclic when periodic)."""

    id: int
    first: int
    last: int
    rate: float  # dD/dt [Pa]: the momentum deficit is Q(t) = rate·t [kg m⁻¹ s⁻¹]
    inner: float  # Σ s (c(m_{j+1}) − c(m_j)) over the swallowed seeds [Pa]
    whole: bool = False
    contact: float = math.nan
    guess_t: float = math.nan
    guess_v: float = math.nan
    guess_dv: float = math.nan


@dataclass
class _State:
    """Exact plug states at one time (arrays over ``plugs``)."""

    t: float
    plugs: list
    V: np.ndarray
    l: np.ndarray
    r: np.ndarray
    M: np.ndarray
    FL: np.ndarray
    FR: np.ndarray
    Vdot: np.ndarray
    clamped: np.ndarray
