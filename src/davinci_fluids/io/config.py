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


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=False, frozen=True)


class MaterialConfig(_Strict):
    density: ProfileValue = Field(1.0, description="ρ [kg m-3]: number or expression in x")
    friction: float = Field(1.0, ge=0, allow_inf_nan=False, description="γ >= 0")
    normal_stress: ProfileValue = Field(1.0, description="σ_xx [Pa]: number or expression in x")


class ForcingConfig(_Strict):
    gravity: float = Field(0.0, allow_inf_nan=False, description="g along z [m s-2]")
    body_force: ProfileValue = Field(0.0, description="f(x, t) [N m-3]: number or expression")


class GeometryConfig(_Strict):
    kind: Literal["channel"] = "channel"
    x: tuple[float, float] = (-1.0, 1.0)
    cells: int = Field(400, ge=3)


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
    velocity: ProfileValue = Field("1 - x**2", description="v(x, 0) [m s-1]: expression in x")


class RunConfig(_Strict):
    t_end: float = Field(0.1, gt=0, allow_inf_nan=False)
    dt: float = Field(1e-3, gt=0, allow_inf_nan=False)
    method: Literal["grid", "fronts"] = "grid"
    snapshots: int | list[float] = 11
    checkpoint_every: int = Field(500, ge=1)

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
