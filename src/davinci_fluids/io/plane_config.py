"""The schema of a whole ``[geometry] kind = "plane"`` config: the compressible 2D flow.

The plane's tables differ from the unidirectional flows' (:class:`~davinci_fluids.io.config.
Config`): gravity and the body force are vectors in the plane, the material has an equation of
state and a maximal density, the rectangle has four walls, the initial velocity has two
components and the run has the stepper's CFL and certificate settings.  The kind registers
:class:`PlaneConfig` as its ``config_schema`` (:mod:`davinci_fluids.io.plane_kind`), so that
:func:`~davinci_fluids.io.config.parse_config` validates a plane config with it.

Every table refuses unknown keys; every error is one
:class:`~davinci_fluids.errors.ConfigError` naming the dotted key and what is allowed (the
machinery of :mod:`davinci_fluids.io.config`).  Rules across tables (periodic walls in pairs,
the initial density below ``max_density`` on the grid, a pressure law that increases) are the
model objects' own and are checked when the run is built.  The defaults:

.. code-block:: toml

    [geometry]
    kind = "plane"
    x = [0.0, 1.0]                # [m]
    y = [0.0, 1.0]                # [m]
    cells = [64, 64]              # [nx, ny], integers >= 3

    [material]
    density = 1.0                 # ρ(x, y, 0) [kg m-3], number or expression in x, y
    friction = 0.5                # γ >= 0
    max_density = 2.0             # ρ_c > 0 [kg m-3], where the pressure diverges
    closure = "strain_rate"       # or "paper"
    background_stress = [[0.0, 0.0], [0.0, 0.0]]   # σ⁰ [Pa], symmetric

    [material.pressure]
    law = "power"                 # "power", "log" or "expression"
    scale = 1.0                   # P₀ > 0 [Pa] (power and log)
    exponent = 1.0                # n > 0 (power only)
    # expression = "..."          # P(rho) [Pa] (expression only, required there)

    [forcing]
    gravity = [0.0, 0.0]          # [gx, gy] [m s-2]
    # body_force = ["fx", "fy"]   # [N m-3], numbers or expressions in x, y, t

    [walls]                       # all four sides, or [walls.left] ... [walls.top]
    type = "free_slip"            # "periodic", "free_slip" or "frictional"
    friction = 0.0                # γ_w >= 0
    velocity = 0.0                # tangential wall velocity [m s-1], number or expression in t

    [initial]
    velocity = ["0", "0"]         # [vx, vy] [m s-1], numbers or expressions in x, y

    [run]
    t_end = 0.1                   # [s]
    dt = 0.01                     # the largest step [s]; substeps follow the CFL
    cfl = 0.4                     # advective Courant number, in (0, 0.5]
    tolerance = 1e-6              # certified relative duality gap of every implicit solve
    max_iter = 20000              # iterations per implicit solve
    order = 2                     # transport of mass and momentum: 2 (second order) or 1 (upwind)
    snapshots = 11
    checkpoint_every = 500
    method = "grid"               # the only one
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from davinci_fluids.io.config import (
    Config,
    GeometryBase,
    OutputConfig,
    ProfileValue,
    RunConfig,
    _cells_in_range,
    _KeyedError,
    _Strict,
)

#: the laws of :func:`davinci_fluids.model.pressure.make_equation_of_state`
PRESSURE_LAWS = ("power", "log", "expression")
#: the four sides of the rectangle (left/right: x = x0/x1; bottom/top: y = y0/y1)
PLANE_SIDES = ("left", "right", "bottom", "top")
#: the config's wall types and the :class:`~davinci_fluids.model.boundary.Wall` type of each
PLANE_WALL_TYPES = {"periodic": "periodic", "free_slip": "free", "frictional": "frictional"}
#: default grid of a plane
DEFAULT_PLANE_CELLS = (64, 64)
#: default [scale, exponent] by law (what a law takes; None: not a key of that law)
PRESSURE_DEFAULTS: dict[str, dict[str, float | None]] = {
    "power": {"scale": 1.0, "exponent": 1.0},
    "log": {"scale": 1.0, "exponent": None},
    "expression": {"scale": None, "exponent": None},
}

PlaneWallType = Literal["periodic", "free_slip", "frictional"]


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _two(value: Any, what: str) -> Any:
    """``value`` if it is a list of exactly two entries, else a ValueError saying ``what``."""
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise ValueError(f"must be {what}")
    return value


class PlaneGeometry(GeometryBase):
    """``kind = "plane"``: the rectangle [x0, x1] × [y0, y1] in ``cells = [nx, ny]`` cells."""

    kind: Literal["plane"] = "plane"
    x: tuple[float, float] = Field((0.0, 1.0), description="[x0, x1] [m]")
    y: tuple[float, float] = Field((0.0, 1.0), description="[y0, y1] [m]")
    cells: tuple[int, int] = Field(DEFAULT_PLANE_CELLS, description="[nx, ny], integers >= 3")

    @field_validator("cells", mode="before")
    @classmethod
    def _two_cell_counts(cls, value: Any) -> Any:
        if (
            not isinstance(value, list | tuple)
            or len(value) != 2
            or not all(isinstance(c, int) and not isinstance(c, bool) for c in value)
        ):
            raise ValueError("a plane takes [nx, ny], two integers >= 3")
        if min(value) < 3:
            raise ValueError("must be two integers >= 3")
        _cells_in_range(value)
        return value


class PlanePressureConfig(_Strict):
    """``[material.pressure]``: the equation of state P(ρ), diverging at ``max_density``.

    ``scale`` (P₀ > 0 [Pa]) is a key of the power and log laws (default 1.0), ``exponent``
    (n > 0) of the power law only (default 1.0), ``expression`` (P as an expression in
    ``rho`` [Pa]) of the expression law only, and required there.
    """

    law: Literal["power", "log", "expression"] = "power"
    scale: float | None = Field(None, gt=0, allow_inf_nan=False, description="P₀ [Pa]")
    exponent: float | None = Field(None, gt=0, allow_inf_nan=False, description="n")
    expression: str | None = Field(None, description="P(rho) [Pa] (law = 'expression')")

    @model_validator(mode="before")
    @classmethod
    def _law_defaults(cls, data: Any) -> Any:
        # the defaults depend on the law: fill them before validation, so that they are
        # written out (config_to_toml) and read back the same
        law = data.get("law", "power") if isinstance(data, dict) else None
        if isinstance(law, str) and law in PRESSURE_DEFAULTS:
            filled = dict(data)
            for key, value in PRESSURE_DEFAULTS[law].items():
                if value is not None:
                    filled.setdefault(key, value)
            return filled
        return data

    @model_validator(mode="after")
    def _keys_of_the_law(self) -> PlanePressureConfig:
        takes = [k for k, v in PRESSURE_DEFAULTS[self.law].items() if v is not None]
        if self.law == "expression":
            takes.append("expression")
            if self.expression is None:
                raise _KeyedError(
                    "material.pressure.expression",
                    "required for law = 'expression' (P as an expression in rho, in Pa)",
                )
        for key in ("scale", "exponent", "expression"):
            if getattr(self, key) is not None and key not in takes:
                raise _KeyedError(
                    f"material.pressure.{key}",
                    f"not used by law = {self.law!r} (its keys: {', '.join(takes)})",
                )
        return self


class PlaneMaterialConfig(_Strict):
    """``[material]`` of a plane: initial density, friction, ρ_c, closure, σ⁰, pressure."""

    density: ProfileValue = Field(
        1.0, description="ρ(x, y, 0) [kg m-3]: number or expression in x, y; 0 <= ρ < max_density"
    )
    friction: float = Field(0.5, ge=0, allow_inf_nan=False, description="γ >= 0")
    max_density: float = Field(
        2.0, gt=0, allow_inf_nan=False, description="ρ_c [kg m-3], where P(ρ) diverges"
    )
    closure: Literal["paper", "strain_rate"] = "strain_rate"
    background_stress: tuple[tuple[float, float], tuple[float, float]] = Field(
        ((0.0, 0.0), (0.0, 0.0)), description="σ⁰ [Pa], [[sxx, sxy], [sxy, syy]]"
    )
    pressure: PlanePressureConfig = PlanePressureConfig()

    @field_validator("background_stress", mode="before")
    @classmethod
    def _two_by_two(cls, value: Any) -> Any:
        what = "[[sxx, sxy], [sxy, syy]] (a symmetric 2x2 stress in Pa)"
        rows = _two(value, what)
        if not all(
            isinstance(r, list | tuple) and len(r) == 2 and all(map(_is_number, r)) for r in rows
        ):
            raise ValueError(f"must be {what}")
        if rows[0][1] != rows[1][0]:
            raise ValueError("must be symmetric (sxy = syx)")
        return value

    @field_validator("background_stress")
    @classmethod
    def _finite_stress(cls, value: Any) -> Any:
        if not all(abs(v) < float("inf") for row in value for v in row):
            raise ValueError("must be finite")
        return value


class PlaneForcingConfig(_Strict):
    """``[forcing]`` of a plane: constant gravity and an optional body force field."""

    gravity: tuple[float, float] = Field((0.0, 0.0), description="[gx, gy] [m s-2]")
    body_force: tuple[ProfileValue, ProfileValue] | None = Field(
        None, description='["fx", "fy"] [N m-3]: numbers or expressions in x, y, t'
    )

    @field_validator("gravity", mode="before")
    @classmethod
    def _gravity_vector(cls, value: Any) -> Any:
        _two(value, "a 2-vector [gx, gy] in the plane [m s-2]")
        if not all(map(_is_number, value)):
            raise ValueError("must be a 2-vector [gx, gy] of numbers [m s-2]")
        if not all(abs(v) < float("inf") for v in value):
            raise ValueError("must be finite")
        return value

    @field_validator("body_force", mode="before")
    @classmethod
    def _body_force_vector(cls, value: Any) -> Any:
        if value is None:
            return value
        what = 'a 2-vector ["fx", "fy"] of numbers or expressions in x, y, t [N m-3]'
        _two(value, what)
        if not all(_is_number(v) or isinstance(v, str) for v in value):
            raise ValueError(f"must be {what}")
        return value


class PlaneWallConfig(_Strict):
    """One side of the rectangle (``[walls.left]``, ``[walls.right]``, ``[walls.bottom]``,
    ``[walls.top]``)."""

    type: PlaneWallType = "free_slip"
    friction: float = Field(0.0, ge=0, allow_inf_nan=False, description="γ_w >= 0")
    velocity: ProfileValue = Field(
        0.0, description="tangential wall velocity [m s-1]: number or expression in t"
    )


class PlaneWallsConfig(_Strict):
    """``[walls]``: either ``type``/``friction``/``velocity`` for all four sides, or one table
    per side (a side left out is free slip)."""

    type: PlaneWallType | None = None
    friction: float | None = Field(None, ge=0, allow_inf_nan=False)
    velocity: ProfileValue | None = None
    left: PlaneWallConfig | None = None
    right: PlaneWallConfig | None = None
    bottom: PlaneWallConfig | None = None
    top: PlaneWallConfig | None = None

    @model_validator(mode="after")
    def _one_style(self) -> PlaneWallsConfig:
        if self.shared and not self.per_side:
            return self
        if self.shared:
            raise _KeyedError(
                "walls",
                "give either type/friction/velocity for all four sides or "
                "[walls.left]/[walls.right]/[walls.bottom]/[walls.top], not both",
            )
        return self

    @property
    def shared(self) -> bool:
        """Whether ``type``/``friction``/``velocity`` are given for all four sides."""
        return any(v is not None for v in (self.type, self.friction, self.velocity))

    @property
    def per_side(self) -> bool:
        """Whether any side has its own table."""
        return any(getattr(self, s) is not None for s in PLANE_SIDES)

    def resolved(self) -> dict[str, PlaneWallConfig]:
        """The four sides' walls by name (``left``, ``right``, ``bottom``, ``top``)."""
        if self.per_side:
            return {s: getattr(self, s) or PlaneWallConfig() for s in PLANE_SIDES}
        every = PlaneWallConfig(
            type=self.type or "free_slip",
            friction=self.friction if self.friction is not None else 0.0,
            velocity=self.velocity if self.velocity is not None else 0.0,
        )
        return dict.fromkeys(PLANE_SIDES, every)


class PlaneInitialConfig(_Strict):
    """``[initial]`` of a plane: the velocity; the density is ``material.density``."""

    velocity: tuple[ProfileValue, ProfileValue] = Field(
        ("0", "0"), description='["vx", "vy"] [m s-1]: numbers or expressions in x, y'
    )

    @field_validator("velocity", mode="before")
    @classmethod
    def _velocity_vector(cls, value: Any) -> Any:
        what = 'a 2-vector ["vx", "vy"] of numbers or expressions in x, y [m s-1]'
        _two(value, what)
        if not all(_is_number(v) or isinstance(v, str) for v in value):
            raise ValueError(f"must be {what}")
        return value

    def resolved(self, kind: str = "plane") -> list[ProfileValue]:
        """The initial velocity [vx, vy] (what the plane stepper's ``initial_velocity``
        takes); ``kind`` is accepted for the common signature of ``[initial]`` tables."""
        del kind
        return list(self.velocity)


class PlaneRunConfig(RunConfig):
    """``[run]`` of a plane: the time loop's keys and the stepper's ``cfl``, ``tolerance``,
    ``max_iter`` and ``order`` (with their defaults here); ``method`` is ``"grid"`` only."""

    t_end: float = Field(0.1, gt=0, allow_inf_nan=False, description="[s]")
    dt: float = Field(
        1e-2, gt=0, allow_inf_nan=False,
        description="the largest step [s]; each is cut into CFL-bounded substeps",
    )  # fmt: skip
    method: Literal["grid"] = "grid"
    cfl: float = Field(0.4, gt=0, le=0.5, allow_inf_nan=False,
                       description="advective Courant number of the substeps")  # fmt: skip
    tolerance: float = Field(
        1e-6, allow_inf_nan=False,
        description="certified relative duality gap of every implicit solve, in [1e-14, 1)",
    )  # fmt: skip
    max_iter: int = Field(20_000, ge=1, description="iterations per implicit solve")
    order: Literal[1, 2] = Field(
        2,
        description="order of the transport of mass and momentum: 2 (second order, limited) or 1 (upwind)",
    )

    @field_validator("method", mode="before")
    @classmethod
    def _grid_only(cls, value: Any) -> Any:
        if value != "grid":
            raise ValueError("a plane is solved with method = 'grid' only")
        return value

    @field_validator("tolerance")
    @classmethod
    def _tolerance_range(cls, value: float) -> float:
        if not 1e-14 <= value < 1:
            raise ValueError("must be in [1e-14, 1)")
        return value


class PlaneConfig(Config):
    """A whole ``kind = "plane"`` config (the tables of this module, and ``[output]``)."""

    material: PlaneMaterialConfig = PlaneMaterialConfig()  # type: ignore[assignment]
    forcing: PlaneForcingConfig = PlaneForcingConfig()  # type: ignore[assignment]
    geometry: PlaneGeometry = PlaneGeometry()  # type: ignore[assignment]
    walls: PlaneWallsConfig = PlaneWallsConfig()  # type: ignore[assignment]
    initial: PlaneInitialConfig = PlaneInitialConfig()  # type: ignore[assignment]
    run: PlaneRunConfig = PlaneRunConfig()  # type: ignore[assignment]
    output: OutputConfig = OutputConfig()


__all__ = [
    "DEFAULT_PLANE_CELLS",
    "PLANE_SIDES",
    "PLANE_WALL_TYPES",
    "PRESSURE_DEFAULTS",
    "PRESSURE_LAWS",
    "PlaneConfig",
    "PlaneForcingConfig",
    "PlaneGeometry",
    "PlaneInitialConfig",
    "PlaneMaterialConfig",
    "PlanePressureConfig",
    "PlaneRunConfig",
    "PlaneWallConfig",
    "PlaneWallsConfig",
]
