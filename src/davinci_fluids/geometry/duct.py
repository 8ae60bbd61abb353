"""Former location of :mod:`davinci_fluids.domains.duct` (kept for existing imports)."""

from davinci_fluids.domains.duct import SHAPES, Duct, load_mask

__all__ = ["SHAPES", "Duct", "load_mask"]
