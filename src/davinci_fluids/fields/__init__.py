"""Fields on a grid: what a stepper's state holds, and how each field is described.

- :class:`FieldSpec`: a field's name, location, units, long name and components (a velocity in
  the plane has components ``("x", "y")`` and is stored as ``(ncomp, *grid.shape)``);
- :class:`State`: named arrays, the loop's state for models with several fields (the plane's
  density and momentum); a stepper with one field may use a bare array.
"""

from davinci_fluids.fields.state import FieldSpec, State, all_finite, copy_state, field_arrays

__all__ = ["FieldSpec", "State", "all_finite", "copy_state", "field_arrays"]
