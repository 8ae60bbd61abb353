"""Physics of the da Vinci fluid, with no knowledge of grids or time stepping."""

from davinci_fluids.model.material import DaVinciMaterial, Forcing
from davinci_fluids.model.profiles import Expression, Profile

__all__ = ["DaVinciMaterial", "Expression", "Forcing", "Profile"]
