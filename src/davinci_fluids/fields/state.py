"""Named fields and the loop's state (no grid arithmetic here: see :mod:`davinci_fluids.prox`
for the difference operators a stepper applies)."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FieldSpec:
    """What one field of a state is, for outputs and checks.

    Parameters
    ----------
    name
        Variable name in the Dataset (``"velocity"``, ``"density"``).
    units
        UDUNITS string (``"m s-1"``).
    long_name
        Human-readable description written as the variable's ``long_name``.
    location
        ``"cells"`` (cell averages; the only location the loop stores today) or ``"faces"``.
    components
        Names of the components of a vector or tensor field, stored on a leading axis of the
        array (empty for a scalar field).
    """

    name: str
    units: str
    long_name: str
    location: str = "cells"
    components: tuple[str, ...] = ()


class State(Mapping[str, np.ndarray]):
    """An immutable mapping of field names to arrays: the state of a model with several
    fields.  Steppers return a new :class:`State` every step; the loop only copies, checks
    and stores it."""

    def __init__(self, fields: Mapping[str, np.ndarray]) -> None:
        self._fields = {name: np.asarray(values) for name, values in fields.items()}

    def __getitem__(self, name: str) -> np.ndarray:
        return self._fields[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._fields)

    def __len__(self) -> int:
        return len(self._fields)

    def copy(self) -> State:
        """A deep copy (snapshots must not alias the next step's arrays)."""
        return State({name: values.copy() for name, values in self._fields.items()})

    def __repr__(self) -> str:
        shapes = ", ".join(f"{k}: {v.shape}" for k, v in self._fields.items())
        return f"State({shapes})"


def copy_state(state: np.ndarray | State) -> np.ndarray | State:
    """A copy of a bare array or a :class:`State`."""
    return state.copy()


def all_finite(state: np.ndarray | State) -> bool:
    """True when every value of every field is finite."""
    if isinstance(state, State):
        return all(bool(np.all(np.isfinite(v))) for v in state.values())
    return bool(np.all(np.isfinite(state)))


def field_arrays(state: np.ndarray | State, specs: tuple[FieldSpec, ...]) -> dict[str, np.ndarray]:
    """The state's arrays by field name (a bare array is the one field of ``specs``)."""
    if isinstance(state, State):
        return {spec.name: state[spec.name] for spec in specs}
    if len(specs) != 1:
        raise ValueError(f"a bare array is one field; the stepper declares {len(specs)}")
    return {specs[0].name: state}
