"""Former name of :mod:`davinci_fluids.plotting.profiles` (kept for existing imports)."""

from davinci_fluids.plotting.profiles import plot_growth, plot_profiles

__all__ = ["plot_growth", "plot_profiles"]
