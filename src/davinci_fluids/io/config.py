"""The TOML config: schema (pydantic), loading, and construction of the model objects.

Unknown keys are errors (typos must not pass silently).  Every error becomes one
:class:`ConfigError` that names the dotted key and what is allowed.  The reference for users
is ``docs/config.md``.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from davinci_fluids.errors import ConfigError

Number = float
ProfileValue = float | str


class _KeyedError(ValueError):
    """A cross-section validation error that names its own key."""

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        super().__init__(message)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=False, frozen=True)


class MaterialConfig(_Strict):
    density: ProfileValue = Field(1.0, description="ρ [kg m-3]: number or expression in x")
    friction: float = Field(1.0, ge=0, allow_inf_nan=False, description="γ >= 0")
    normal_stress: ProfileValue = Field(1.0, description="σ_xx [Pa]: number or expression in x")


class ForcingConfig(_Strict):
    gravity: float = Field(0.0, allow_inf_nan=False, description="g along z [m s-2]")
    body_force: ProfileValue = Field(0.0, description="f(x, t) [N m-3]: number or expression")


#: keys of [geometry] that only a duct takes
DUCT_KEYS = ("shape", "y", "radius", "inner_radius", "center", "mask", "periodic")


#: keys of [geometry] that a round pipe takes
PIPE_KEYS = ("radius", "cells")


class GeometryConfig(_Strict):
    """``kind = "channel"`` (x, cells), ``kind = "duct"`` (shape and its sizes, cells) or
    ``kind = "pipe"`` (radius, cells: the exact radial reduction of a round duct)."""

    kind: Literal["channel", "duct", "pipe"] = "channel"
    x: tuple[float, float] | None = None
    cells: int | tuple[int, int] | None = None
    shape: Literal["rectangle", "disk", "annulus", "mask"] | None = None
    y: tuple[float, float] | None = None
    radius: float | None = Field(None, gt=0, allow_inf_nan=False)
    inner_radius: float | None = Field(None, gt=0, allow_inf_nan=False)
    center: tuple[float, float] | None = None
    mask: str | None = None
    periodic: tuple[bool, bool] | None = None

    @model_validator(mode="after")
    def _per_kind(self) -> GeometryConfig:
        if self.kind == "channel":
            extra = [k for k in DUCT_KEYS if getattr(self, k) is not None]
            if extra:
                raise _KeyedError(f"geometry.{extra[0]}", "only for kind = 'duct'")
            if self.cells is not None and not isinstance(self.cells, int):
                raise _KeyedError("geometry.cells", "a channel takes one integer >= 3")
            if isinstance(self.cells, int) and self.cells < 3:
                raise _KeyedError("geometry.cells", f"must be >= 3, got {self.cells}")
            return self
        if self.kind == "pipe":
            extra = [k for k in ("x", *DUCT_KEYS) if k not in PIPE_KEYS and getattr(self, k)
                     is not None]  # fmt: skip
            if extra:
                raise _KeyedError(f"geometry.{extra[0]}", "not used by kind = 'pipe' (its keys: "
                                  "radius, cells)")  # fmt: skip
            if self.radius is None:
                raise _KeyedError("geometry.radius", "required for kind = 'pipe'")
            if self.cells is not None and (not isinstance(self.cells, int) or self.cells < 3):
                raise _KeyedError("geometry.cells", f"a pipe takes one integer >= 3 (radial "
                                  f"cells), got {self.cells}")  # fmt: skip
            return self
        shape = self.shape or "rectangle"
        if self.cells is not None and isinstance(self.cells, int):
            raise _KeyedError("geometry.cells", f"a duct takes [nx, ny], got {self.cells}")
        needs = {"rectangle": (), "disk": ("radius",), "annulus": ("radius", "inner_radius"),
                 "mask": ("mask",)}[shape]  # fmt: skip
        missing = [k for k in needs if getattr(self, k) is None]
        if missing:
            raise _KeyedError(f"geometry.{missing[0]}", f"required for shape = {shape!r}")
        allowed = {"rectangle": ("x", "y", "periodic"), "disk": ("radius", "center"),
                   "annulus": ("radius", "inner_radius", "center"),
                   "mask": ("mask", "x", "y")}[shape]  # fmt: skip
        wrong = [k for k in ("x", *DUCT_KEYS) if k != "shape" and getattr(self, k) is not None
                 and k not in allowed]  # fmt: skip
        if wrong:
            raise _KeyedError(
                f"geometry.{wrong[0]}",
                f"not used by shape = {shape!r} (its keys: {', '.join(allowed)}, cells)",
            )
        return self


class WallConfig(_Strict):
    type: Literal["free", "frictional", "periodic"] = "free"
    friction: float = Field(0.0, ge=0, allow_inf_nan=False)
    velocity: ProfileValue = 0.0


class WallsConfig(_Strict):
    """Either ``type``/``friction``/``velocity`` for both walls, or ``left``/``right`` tables."""

    type: Literal["free", "frictional", "periodic"] | None = None
    friction: float | None = Field(None, ge=0, allow_inf_nan=False)
    velocity: ProfileValue | None = None
    left: WallConfig | None = None
    right: WallConfig | None = None

    @model_validator(mode="after")
    def _one_style(self) -> WallsConfig:
        shared = any(v is not None for v in (self.type, self.friction, self.velocity))
        if shared and (self.left is not None or self.right is not None):
            raise ValueError(
                "give either type/friction/velocity for both walls or [walls.left]/[walls.right], not both"
            )
        return self

    def resolved(self) -> tuple[WallConfig, WallConfig]:
        if self.left is not None or self.right is not None:
            return self.left or WallConfig(), self.right or WallConfig()
        both = WallConfig(
            type=self.type or "free",
            friction=self.friction if self.friction is not None else 0.0,
            velocity=self.velocity if self.velocity is not None else 0.0,
        )
        return both, both


class InitialConfig(_Strict):
    velocity: ProfileValue | None = Field(
        None,
        description="v(x, 0), v(x, y, 0) or (pipe) v(r, 0) [m s-1]; default 1 - x**2 "
        "(duct: 1 - x**2 - y**2, pipe: 1 - r**2)",
    )

    def resolved(self, kind: str) -> ProfileValue:
        if self.velocity is not None:
            return self.velocity
        return {"channel": "1 - x**2", "duct": "1 - x**2 - y**2", "pipe": "1 - r**2"}[kind]


class RunConfig(_Strict):
    t_end: float = Field(0.1, gt=0, allow_inf_nan=False)
    dt: float = Field(1e-3, gt=0, allow_inf_nan=False)
    method: Literal["grid", "fronts"] = "grid"
    snapshots: int | list[float] = 11
    checkpoint_every: int = Field(500, ge=1)
    tolerance: float | None = Field(
        None, gt=0, lt=1, allow_inf_nan=False,
        description="duct only: certified relative duality gap of every step (default 1e-8)",
    )  # fmt: skip
    max_iter: int | None = Field(None, ge=1, description="duct only: iteration cap per step")

    @field_validator("snapshots")
    @classmethod
    def _snapshots(cls, value):
        if isinstance(value, int) and value < 2:
            raise ValueError("must be an integer >= 2 or a list of times")
        return value


class OutputConfig(_Strict):
    dir: str = "davinci-out"
    figures: bool = True


class Config(_Strict):
    """The whole config file."""

    material: MaterialConfig = MaterialConfig()
    forcing: ForcingConfig = ForcingConfig()
    geometry: GeometryConfig = GeometryConfig()
    walls: WallsConfig = WallsConfig()
    initial: InitialConfig = InitialConfig()
    run: RunConfig = RunConfig()
    output: OutputConfig = OutputConfig()

    @model_validator(mode="after")
    def _duct_only(self) -> Config:
        duct = self.geometry.kind == "duct"
        if not duct and (self.run.tolerance is not None or self.run.max_iter is not None):
            key = "tolerance" if self.run.tolerance is not None else "max_iter"
            raise _KeyedError(
                f"run.{key}", "only for geometry.kind = 'duct' (the channel's steps are exact)"
            )
        if duct and self.run.method != "grid":
            raise _KeyedError("run.method", "a duct is solved with method = 'grid' only")
        if duct and self.walls.type == "periodic":
            raise _KeyedError(
                "walls.type",
                "a duct wall is 'free' or 'frictional'; periodic rectangle edges are "
                "geometry.periodic = [in_x, in_y]",
            )
        if duct and (self.walls.left is not None or self.walls.right is not None):
            raise _KeyedError("walls", "a duct has one wall: give type/friction/velocity")
        if self.geometry.kind == "pipe":
            if self.run.method != "grid":
                raise _KeyedError("run.method", "a pipe is solved with method = 'grid' only")
            if self.walls.type == "periodic":
                raise _KeyedError("walls.type", "a pipe wall is 'free' or 'frictional'")
            if self.walls.left is not None or self.walls.right is not None:
                raise _KeyedError(
                    "walls", "a pipe has one wall, at r = radius: give type/friction/velocity"
                )
        return self


def _allowed_keys(model: type[BaseModel], loc: tuple) -> list[str]:
    """Field names allowed at a location of the schema (for 'unknown key' messages)."""
    current: Any = model
    for part in loc[:-1]:
        if isinstance(part, int) or current is None:
            return []
        field = current.model_fields.get(part) if hasattr(current, "model_fields") else None
        if field is None:
            return []
        annotation = field.annotation
        candidates = [
            a for a in getattr(annotation, "__args__", (annotation,)) if isinstance(a, type)
        ]
        current = next((a for a in candidates if issubclass(a, BaseModel)), None)
    return sorted(current.model_fields) if current is not None else []


def _config_error(exc: ValidationError) -> ConfigError:
    err = exc.errors()[0]
    loc = tuple(
        p
        for p in err["loc"]
        if not (isinstance(p, str) and p.startswith(("function-", "literal")))
    )
    key = ".".join(str(p) for p in loc)
    kind = err["type"]
    if kind == "extra_forbidden":
        allowed = _allowed_keys(Config, loc)
        return ConfigError(key, f"unknown key; allowed keys here: {', '.join(allowed)}")
    if kind == "literal_error":
        expected = err.get("ctx", {}).get("expected", "")
        return ConfigError(key, f"must be one of {expected}, got {err.get('input')!r}")
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    return ConfigError(key, f"{msg} (got {err.get('input')!r})")


def parse_config(data: dict[str, Any]) -> Config:
    """Validate a config dict (as read from TOML); raises :class:`ConfigError`."""
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        ctx = exc.errors()[0].get("ctx", {})
        keyed = ctx.get("error")
        if isinstance(keyed, _KeyedError):
            raise ConfigError(keyed.key, str(keyed)) from None
        raise _config_error(exc) from None


def load_config(path: str | Path) -> Config:
    """Read and validate a TOML config file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("CONFIG", f"file not found: {path}") from None
    except OSError as exc:
        raise ConfigError("CONFIG", f"cannot read {path}: {exc.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("CONFIG", f"{path} is not valid TOML: {exc}") from None
    geometry = data.get("geometry")
    if isinstance(geometry, dict) and isinstance(geometry.get("mask"), str):
        # a mask file is found next to the config that names it, not in the working directory
        mask = Path(geometry["mask"]).expanduser()
        if not mask.is_absolute():
            geometry["mask"] = str((path.parent / mask).resolve())
    return parse_config(data)


def config_to_toml(config: Config) -> str:
    """Serialise a config as TOML (stored in outputs for provenance and resuming)."""
    lines: list[str] = []

    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, list | tuple):
            return "[" + ", ".join(value(i) for i in v) + "]"
        return repr(v)

    def table(name: str, model: BaseModel) -> None:
        scalars = {k: v for k, v in model if not isinstance(v, BaseModel) and v is not None}
        lines.append(f"[{name}]")
        lines.extend(f"{k} = {value(v)}" for k, v in scalars.items())
        lines.append("")
        for k, v in model:
            if isinstance(v, BaseModel):
                table(f"{name}.{k}", v)

    for section, model in config:
        table(section, model)
    return "\n".join(lines)
