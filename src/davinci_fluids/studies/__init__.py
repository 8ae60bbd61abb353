"""Studies: many runs of one config (:func:`~davinci_fluids.studies.sweeps.sweep`)."""

from davinci_fluids.studies.sweeps import SweepSpec, parse_vary, sweep

__all__ = ["SweepSpec", "parse_vary", "sweep"]
