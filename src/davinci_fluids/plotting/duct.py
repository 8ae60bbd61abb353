"""Former name of :mod:`davinci_fluids.plotting.maps` (kept for existing imports)."""

from davinci_fluids.plotting.maps import plot_plug_growth_2d, plot_velocity_maps

__all__ = ["plot_plug_growth_2d", "plot_velocity_maps"]
