"""Arrest: when a run's whole domain moves rigidly, and when it comes to rest.

A da Vinci fluid stops in finite time where friction can hold it: a channel or a duct driven
by gravity against frictional walls jams when the walls' Coulomb capacity exceeds the weight
(THEORY.md §3: an implicit step whose data the faces' and walls' capacities Δt c can hold
returns a plug at rest, exactly). This module classifies every
saved time of a run's Dataset as

- ``"flowing"``: some cell is not in a plug, or there are several plugs;
- ``"rigid"``: one plug holds every cell of the domain (a rigid motion: a uniform
  translation, or for the plane's ``strain_rate`` closure possibly a rotation), and it moves;
- ``"at_rest"``: one plug holds every cell and every speed is zero within rounding.

"Within rounding" is ``|v| ≤ 4 N ε (U + Δt |g|)``: N cells, ε the double-precision epsilon,
U the largest speed of the run and Δt ‖g‖ the velocity that one step of gravity adds (the data
of every implicit step is a sum of such terms, so an exact zero comes out as a multiple of
their rounding; a body force is not counted). A channel posed exactly at its threshold,
ρ g L = 2 γ_w σ, gives speeds of 1.7e-18 where this bound is 2.2e-17.

:func:`arrest_summary` gives the final state and the times from which the run was rigid and
at rest (the onsets of its final regime), which :func:`davinci_fluids.studies.sweep` turns
into thresholds against the varied parameters.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: the three states of :func:`flow_states`, from the least to the most arrested
STATES = ("flowing", "rigid", "at_rest")
#: velocity variables of a run's Dataset, by kind (the plane has two components)
VELOCITY_VARIABLES = ("velocity", "velocity_x", "velocity_y")


def flow_states(ds: Any, *, acceleration: float = 0.0) -> list[str]:
    """The state (one of :data:`STATES`) of every saved time of a run's Dataset.

    Parameters
    ----------
    ds : xarray.Dataset
        One run's Dataset (result.nc): its ``plug_id`` map and velocity variables on
        ``time`` first; cells outside a duct's section are NaN and not counted.
    acceleration : float
        ‖g‖ [m s⁻²], for the rounding floor Δt ‖g‖ of a state at rest (module docstring).
    """
    speeds = np.zeros(ds["plug_id"].shape)
    for name in VELOCITY_VARIABLES:
        if name in ds:
            speeds = speeds + np.asarray(ds[name].values, dtype=float) ** 2
    speeds = np.sqrt(speeds)
    plug_map = np.asarray(ds["plug_id"].values)
    inside = np.isfinite(speeds)
    n_cells = max(int(inside[0].sum()), 1)
    scale = float(np.nanmax(speeds)) if np.any(inside) else 0.0
    dt = float(ds.attrs.get("dt", 0.0))
    floor = 4.0 * n_cells * np.finfo(float).eps * (scale + dt * abs(acceleration))
    states = []
    for speed, plugs, cells in zip(speeds, plug_map, inside, strict=True):
        ids = np.unique(plugs[cells])
        if ids.size != 1 or ids[0] < 0:
            states.append("flowing")
        elif float(np.max(speed[cells], initial=0.0)) <= floor:
            states.append("at_rest")
        else:
            states.append("rigid")
    return states


def arrest_summary(ds: Any, *, acceleration: float = 0.0) -> dict[str, Any]:
    """The final state of a run and when its final regime began (summary.json's ``arrest``).

    Returns
    -------
    dict
        ``state``: the state at the last saved time (:func:`flow_states`);
        ``rigid_since``: the first saved time from which every later one is rigid or at rest
        (``None`` if the last is flowing); ``at_rest_since``: the same for at rest;
        ``rule``: the rounding floor's formula.
    """
    states = flow_states(ds, acceleration=acceleration)
    times = [float(t) for t in np.asarray(ds["time"].values)]

    def since(allowed: tuple[str, ...]) -> float | None:
        onset = None
        for t, state in zip(times, states, strict=True):
            if state in allowed:
                onset = t if onset is None else onset
            else:
                onset = None
        return onset

    return {
        "state": states[-1] if states else None,
        "rigid_since": since(("rigid", "at_rest")),
        "at_rest_since": since(("at_rest",)),
        "rule": "one plug over every cell; at rest: |v| <= 4 N eps (max|v| + dt |g|)",
    }


__all__ = ["STATES", "arrest_summary", "flow_states"]
