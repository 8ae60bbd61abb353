"""Physics of the da Vinci fluid, with no knowledge of grids or time stepping: material
parameters, forcing, boundary conditions and profiles (numbers or safe expressions)."""

from davinci_fluids.model.boundary import WALL_TYPES, Wall
from davinci_fluids.model.material import DaVinciMaterial, Forcing
from davinci_fluids.model.profiles import Expression, Profile

__all__ = ["WALL_TYPES", "DaVinciMaterial", "Expression", "Forcing", "Profile", "Wall"]
