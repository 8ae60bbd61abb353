"""Former name of :mod:`davinci_fluids.domains` (kept so that existing imports work)."""

from davinci_fluids.domains import Channel, Duct, Wall

__all__ = ["Channel", "Duct", "Wall"]
