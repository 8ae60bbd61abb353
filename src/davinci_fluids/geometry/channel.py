"""Former location of :mod:`davinci_fluids.domains.channel` (kept for existing imports)."""

from davinci_fluids.domains.channel import MIN_CELLS, WALL_TYPES, Channel, Wall, WallType

__all__ = ["MIN_CELLS", "WALL_TYPES", "Channel", "Wall", "WallType"]
