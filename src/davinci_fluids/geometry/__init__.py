"""Domains: the 1D channel (and, later, 2D duct cross-sections)."""

from davinci_fluids.geometry.channel import Channel, Wall

__all__ = ["Channel", "Wall"]
