"""The TOML config: schema (pydantic), loading, and construction of the model objects.

Unknown keys are errors (typos must not pass silently).  Every error becomes one
:class:`ConfigError` that names the dotted key and what is allowed.  The reference for users
is ``docs/config.md``.
"""

from __future__ import annotations

import ast
import keyword
import math
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SerializeAsAny,
    ValidationError,
    field_validator,
    model_validator,
)

from davinci_fluids._toml import dumps as toml_dumps
from davinci_fluids.errors import ConfigError
from davinci_fluids.model.profiles import ALLOWED_FUNCTIONS, CONSTANTS

Number = float
ProfileValue = float | str


class _KeyedError(ValueError):
    """A cross-section validation error that names its own key."""

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        super().__init__(message)


def _admits_bool(annotation: Any) -> bool:
    """Whether a field's type names ``bool`` (anywhere in a union or a tuple)."""
    if annotation is bool:
        return True
    return any(_admits_bool(a) for a in getattr(annotation, "__args__", ()))


def _has_bool(value: Any) -> bool:
    return isinstance(value, bool) or (
        isinstance(value, list | tuple) and any(isinstance(v, bool) for v in value)
    )


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=False, frozen=True)

    @field_validator("*", mode="before")
    @classmethod
    def _no_bool_as_number(cls, value: Any, info: Any) -> Any:
        # pydantic's lax mode reads true as 1.0: a boolean is never a number or a profile here
        field = cls.model_fields.get(info.field_name)
        if field is not None and _has_bool(value) and not _admits_bool(field.annotation):
            raise ValueError("must be a number or a string, not a boolean")
        return value


class LithostaticConfig(_Strict):
    """The channel's normal stress as the weight of the material above plus a surcharge:
    σ_xx(x) = P₀ + g_n ∫ ρ dx' from x to the free surface (model.material.lithostatic_stress)."""

    gravity: float = Field(gt=0, allow_inf_nan=False,
                           description="g_n > 0 [m s-2], gravity across the layer, towards x")  # fmt: skip
    surcharge: float = Field(0.0, ge=0, allow_inf_nan=False, description="P₀ >= 0 [Pa]")
    surface: Literal["left", "right"] = Field(
        "right", description="the end of the channel that is the free surface (top)"
    )


class MaterialConfig(_Strict):
    density: ProfileValue = Field(1.0, description="ρ [kg m-3]: number or expression in x")
    friction: float = Field(1.0, ge=0, allow_inf_nan=False, description="γ >= 0")
    normal_stress: ProfileValue = Field(1.0, description="σ_xx [Pa]: number or expression in x")
    lithostatic: LithostaticConfig | None = None

    @model_validator(mode="after")
    def _one_load(self) -> MaterialConfig:
        if self.lithostatic is not None and "normal_stress" in self.model_fields_set:
            raise _KeyedError("material.normal_stress", "not with [material.lithostatic], "
                              "which computes the normal stress from the density; give one")  # fmt: skip
        return self


class ForcingConfig(_Strict):
    gravity: float = Field(0.0, allow_inf_nan=False, description="g along z [m s-2]")
    body_force: ProfileValue = Field(0.0, description="f(x, t) [N m-3]: number or expression")


class GeometryBase(_Strict):
    """What every ``[geometry]`` table has: its ``kind``, which picks the schema of the rest
    (a discriminated union, extensible through
    :func:`davinci_fluids.io.registry.register_kind`)."""

    kind: str = "channel"


#: most cells along one axis the schema accepts (the resource estimate then decides whether
#: the run fits this machine); it keeps cell counts far inside what a float or an index holds
MAX_CELLS_PER_AXIS = 10**9


def _cells_in_range(cells) -> None:
    values = cells if isinstance(cells, tuple | list) else (cells,)
    if any(isinstance(c, int) and c > MAX_CELLS_PER_AXIS for c in values):
        raise _KeyedError(
            "geometry.cells", f"at most {MAX_CELLS_PER_AXIS:.0e} cells along an axis"
        )


def _one_int(value, key_kind: str):
    if value is not None and (not isinstance(value, int) or isinstance(value, bool)):
        raise _KeyedError("geometry.cells", f"{key_kind} takes one integer >= 3, got {value}")
    if value is not None and value < 3:
        raise _KeyedError("geometry.cells", f"must be >= 3, got {value}")
    _cells_in_range(value)
    return value


class ChannelGeometry(GeometryBase):
    """``kind = "channel"``: the interval x ∈ [a, b] in ``cells`` cells."""

    kind: Literal["channel"] = "channel"
    x: tuple[float, float] = (-1.0, 1.0)
    cells: int | tuple[int, ...] = 400

    @model_validator(mode="after")
    def _cells(self) -> ChannelGeometry:
        _one_int(self.cells, "a channel")
        return self


class PipeGeometry(GeometryBase):
    """``kind = "pipe"``: a round pipe of ``radius`` by its exact radial reduction."""

    kind: Literal["pipe"] = "pipe"
    radius: float | None = Field(None, gt=0, allow_inf_nan=False)
    cells: int | tuple[int, ...] = 400

    @model_validator(mode="after")
    def _checks(self) -> PipeGeometry:
        if self.radius is None:
            raise _KeyedError("geometry.radius", "required for kind = 'pipe'")
        if not isinstance(self.cells, int) or self.cells < 3:
            raise _KeyedError("geometry.cells", f"a pipe takes one integer >= 3 (radial "
                              f"cells), got {self.cells}")  # fmt: skip
        _cells_in_range(self.cells)
        return self


#: keys each duct shape takes besides kind, shape and cells
DUCT_SHAPE_KEYS = {
    "rectangle": ("x", "y", "periodic"),
    "disk": ("radius", "center"),
    "annulus": ("radius", "inner_radius", "center"),
    "mask": ("mask", "x", "y"),
}
_DUCT_REQUIRED = {"rectangle": (), "disk": ("radius",), "annulus": ("radius", "inner_radius"),
                  "mask": ("mask",)}  # fmt: skip
#: default grid of a duct (a mask brings its own)
DEFAULT_DUCT_CELLS = (64, 64)


class DuctGeometry(GeometryBase):
    """``kind = "duct"``: a cross-section (rectangle, disk, annulus or mask) on a grid."""

    kind: Literal["duct"] = "duct"
    shape: Literal["rectangle", "disk", "annulus", "mask"] = "rectangle"
    cells: int | tuple[int, int] | None = None
    x: tuple[float, float] | None = None
    y: tuple[float, float] | None = None
    radius: float | None = Field(None, gt=0, allow_inf_nan=False)
    inner_radius: float | None = Field(None, gt=0, allow_inf_nan=False)
    center: tuple[float, float] | None = None
    mask: str | None = None
    periodic: tuple[bool, bool] | None = None

    @model_validator(mode="after")
    def _per_shape(self) -> DuctGeometry:
        shape = self.shape
        if self.cells is not None and isinstance(self.cells, int):
            raise _KeyedError("geometry.cells", f"a duct takes [nx, ny], got {self.cells}")
        if self.cells is not None:
            _cells_in_range(self.cells)
        missing = [k for k in _DUCT_REQUIRED[shape] if getattr(self, k) is None]
        if missing:
            raise _KeyedError(f"geometry.{missing[0]}", f"required for shape = {shape!r}")
        allowed = DUCT_SHAPE_KEYS[shape]
        wrong = [k for k in ("x", "y", "radius", "inner_radius", "center", "mask", "periodic")
                 if getattr(self, k) is not None and k not in allowed]  # fmt: skip
        if wrong:
            raise _KeyedError(
                f"geometry.{wrong[0]}",
                f"not used by shape = {shape!r} (its keys: {', '.join(allowed)}, cells)",
            )
        return self


#: the built-in geometry schemas by kind (the registry adds its own on registration)
GEOMETRIES: dict[str, type[GeometryBase]] = {
    "channel": ChannelGeometry,
    "pipe": PipeGeometry,
    "duct": DuctGeometry,
}

#: former name of the geometry schema's base, kept for imports
GeometryConfig = GeometryBase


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


#: default initial velocity by geometry kind (registered kinds add theirs)
DEFAULT_INITIAL: dict[str, ProfileValue] = {
    "channel": "1 - x**2",
    "duct": "1 - x**2 - y**2",
    "pipe": "1 - r**2",
}


class InitialConfig(_Strict):
    velocity: ProfileValue | None = Field(
        None,
        description="v(x, 0), v(x, y, 0) or (pipe) v(r, 0) [m s-1]; default 1 - x**2 "
        "(duct: 1 - x**2 - y**2, pipe: 1 - r**2)",
    )

    def resolved(self, kind: str) -> ProfileValue:
        """The initial velocity, or the kind's default profile."""
        if self.velocity is not None:
            return self.velocity
        return DEFAULT_INITIAL[kind]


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
    geometry: SerializeAsAny[GeometryBase] = ChannelGeometry()
    walls: WallsConfig = WallsConfig()
    initial: InitialConfig = InitialConfig()
    run: RunConfig = RunConfig()
    output: OutputConfig = OutputConfig()
    parameters: dict[str, float] = Field(
        default_factory=dict,
        description="named numbers the expressions may use, e.g. rho0 = 1.5 then "
        "normal_stress = 'P0 + rho0*g*(H - x)' (inline_parameters)",
    )

    @field_validator("parameters", mode="before")
    @classmethod
    def _parameter_names(cls, value: Any) -> Any:
        if not isinstance(value, dict):
            return value
        for name, number in value.items():
            if not isinstance(name, str) or not name.isidentifier() or keyword.iskeyword(name):
                raise _KeyedError(f"parameters.{name}", "a parameter name is a plain name "
                                  "such as rho0 (letters, digits, _; not a keyword)")  # fmt: skip
            if name in RESERVED_NAMES:
                raise _KeyedError(f"parameters.{name}", f"{name!r} is a coordinate, a constant "
                                  "or a function of the expressions; choose another name")  # fmt: skip
            if (
                isinstance(number, bool)
                or not isinstance(number, int | float)
                or not (math.isfinite(number))
            ):
                raise _KeyedError(f"parameters.{name}", f"must be a finite number, got {number!r}")
        return value


#: names a parameter may not take: the expressions' variables, constants and functions
RESERVED_NAMES = frozenset({"x", "y", "r", "t", "rho", *CONSTANTS, *ALLOWED_FUNCTIONS})


def _admits_text_and_number(annotation: Any) -> bool:
    """A profile field: its type admits both a number and a text (ProfileValue, alone or in a
    list or tuple), unlike a name (``kind``, ``dir``) or a number."""
    args: set[Any] = set()

    def walk(a: Any) -> None:
        args.add(a)
        for sub in getattr(a, "__args__", ()):
            walk(sub)

    walk(annotation)
    return str in args and float in args


def _inlined(value: Any, parameters: dict[str, float]) -> Any:
    """An expression with every parameter name replaced by its number (lists item by item);
    numbers, and text that is not an expression, are left as they are."""
    if isinstance(value, list | tuple):
        return type(value)(_inlined(v, parameters) for v in value)
    if not isinstance(value, str):
        return value
    try:
        tree = ast.parse(value.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        return value  # the profile reports it, with its key
    if not any(isinstance(n, ast.Name) and n.id in parameters for n in ast.walk(tree)):
        return value

    class Substitute(ast.NodeTransformer):
        def visit_Name(self, node: ast.Name) -> ast.expr:
            if node.id not in parameters:
                return node
            # parsed from its repr, so a negative number is a unary minus that unparse
            # parenthesises where precedence needs it (x**(-1.5))
            return ast.parse(repr(float(parameters[node.id])), mode="eval").body

    return ast.unparse(Substitute().visit(tree))


def inline_parameters(config: Config) -> Config:
    """The config with ``[parameters]`` substituted into every profile expression.

    The config as written (with the names) is what a run stores and resumes from; the
    model is built from this one, so the names reach no solver.  A profile field is one whose
    type admits a number and a text (:func:`_admits_text_and_number`).
    """
    if not config.parameters:
        return config

    def walk(model: BaseModel) -> dict[str, Any]:
        changes: dict[str, Any] = {}
        for name, field in type(model).model_fields.items():
            value = getattr(model, name)
            if isinstance(value, BaseModel):
                sub = walk(value)
                if sub:
                    changes[name] = value.model_copy(update=sub)
            elif _admits_text_and_number(field.annotation):
                new = _inlined(value, config.parameters)
                if new != value:
                    changes[name] = new
        return changes

    return config.model_copy(update=walk(config))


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


def _config_error(exc: ValidationError, model: type[BaseModel], prefix: tuple = ()) -> ConfigError:
    err = exc.errors()[0]
    ctx = err.get("ctx", {})
    keyed = ctx.get("error")
    if isinstance(keyed, _KeyedError):
        return ConfigError(keyed.key, str(keyed))
    loc = tuple(
        p
        for p in err["loc"]
        if not (isinstance(p, str) and p.startswith(("function-", "literal")))
    )
    key = ".".join(str(p) for p in (*prefix, *loc))
    kind = err["type"]
    if kind == "extra_forbidden":
        allowed = _allowed_keys(model, loc)
        if prefix == ("geometry",):
            owners = [k for k, schema in GEOMETRIES.items() if loc[-1] in schema.model_fields]
            if owners:
                this = model.model_fields["kind"].default
                keys = ", ".join(k for k in model.model_fields if k != "kind")
                return ConfigError(key, f"not used by kind = {this!r} (its keys: {keys}; "
                                   f"{loc[-1]!r} is a key of kind {' or '.join(map(repr, owners))})")  # fmt: skip
        return ConfigError(key, f"unknown key; allowed keys here: {', '.join(allowed)}")
    if kind == "literal_error":
        expected = ctx.get("expected", "")
        return ConfigError(key, f"must be one of {expected}, got {err.get('input')!r}")
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    return ConfigError(key, f"{msg} (got {err.get('input')!r})")


# --- cross-table rules of the built-in kinds ------------------------------------------------
def check_exact(config: Config) -> None:
    """Rules of the exact 1D kinds: no certificate settings."""
    if config.run.tolerance is not None or config.run.max_iter is not None:
        key = "tolerance" if config.run.tolerance is not None else "max_iter"
        raise _KeyedError(
            f"run.{key}", "only for geometry.kind = 'duct' (the channel's steps are exact)"
        )


def _check_one_wall(config: Config, kind: str, where: str) -> None:
    if config.run.method != "grid":
        raise _KeyedError("run.method", f"a {kind} is solved with method = 'grid' only")
    if config.walls.left is not None or config.walls.right is not None:
        raise _KeyedError("walls", f"a {kind} has one wall{where}: give type/friction/velocity")


def _no_lithostatic(config: Config, kind: str) -> None:
    if getattr(config.material, "lithostatic", None) is not None:
        raise _KeyedError("material.lithostatic", f"a load across a channel's layer; a {kind} "
                          "takes its lateral stress as material.normal_stress")  # fmt: skip


def check_pipe(config: Config) -> None:
    _no_lithostatic(config, "pipe")
    check_exact(config)
    _check_one_wall(config, "pipe", ", at r = radius")
    if config.walls.type == "periodic":
        raise _KeyedError("walls.type", "a pipe wall is 'free' or 'frictional'")


def check_duct(config: Config) -> None:
    _no_lithostatic(config, "duct")
    _check_one_wall(config, "duct", "")
    if config.walls.type == "periodic":
        raise _KeyedError(
            "walls.type",
            "a duct wall is 'free' or 'frictional'; periodic rectangle edges are "
            "geometry.periodic = [in_x, in_y]",
        )


#: cross-table checks by kind (``check(config)`` raises ``_KeyedError``); registered kinds add
#: theirs (:func:`davinci_fluids.io.registry.register_kind`)
CHECKS: dict[str, Any] = {"channel": check_exact, "pipe": check_pipe, "duct": check_duct}

#: whole-config schemas of the kinds that bring their own (a registered kind's
#: ``config_schema``, :func:`davinci_fluids.io.registry.register_kind`); every other kind is
#: validated by :class:`Config`
CONFIG_SCHEMAS: dict[str, type[Config]] = {}


def parse_config(data: dict[str, Any]) -> Config:
    """Validate a config dict (as read from TOML); raises :class:`ConfigError`.

    The ``[geometry]`` table is validated first, by the schema of its ``kind``; then the whole
    config, by the kind's own schema where it brings one (:data:`CONFIG_SCHEMAS`, else
    :class:`Config`); then the kind's cross-table checks (:data:`CHECKS`).
    """
    if not isinstance(data, dict):
        raise ConfigError("CONFIG", f"must be a table of tables, got {type(data).__name__}")
    data = dict(data)
    geometry = data.get("geometry", {})
    kind = "channel"
    if isinstance(geometry, dict):
        kind = geometry.get("kind", "channel")
        schema = GEOMETRIES.get(kind) if isinstance(kind, str) else None
        if schema is None:
            raise ConfigError(
                "geometry.kind", f"must be one of {', '.join(map(repr, GEOMETRIES))}, got {kind!r}"
            )
        try:
            data["geometry"] = schema.model_validate(geometry)
        except ValidationError as exc:
            raise _config_error(exc, schema, ("geometry",)) from None
    whole = CONFIG_SCHEMAS.get(kind, Config) if isinstance(kind, str) else Config
    try:
        config = whole.model_validate(data)
    except ValidationError as exc:
        raise _config_error(exc, whole) from None
    check = CHECKS.get(config.geometry.kind)
    if check is not None:
        try:
            check(config)
        except _KeyedError as exc:
            raise ConfigError(exc.key, str(exc)) from None
    return config


#: largest config file read [bytes]: configs are a few hundred bytes; this bounds what a device
#: file or a wrong path can make us read
MAX_CONFIG_BYTES = 1 << 20


def apply_overrides(data: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Set ``KEY=VALUE`` overrides (``davinci run --set``) in a raw config table, in place.

    ``KEY`` is a dotted path (``material.friction``, ``walls.left.velocity``); missing tables
    on the way are created, so the schema then names an unknown key as it would in the file.
    ``VALUE`` is read as a TOML value (``0.3``, ``[64, 64]``, ``true``, ``"1 - x**2"``); text
    that is not one is taken as a string, so ``--set initial.velocity=1-x**2`` needs no
    quotes.  Raises :class:`ConfigError` (key ``--set``) for an item without ``=``, an empty
    key part, or a path through a value that is not a table.
    """
    for item in overrides:
        key, sep, text = item.partition("=")
        key = key.strip()
        parts = key.split(".")
        if not sep or not all(parts):
            raise ConfigError(
                "--set", f"expected KEY=VALUE with a dotted KEY such as material.friction=0.3, "
                f"got {item!r}",
            )  # fmt: skip
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except (tomllib.TOMLDecodeError, ValueError, RecursionError):
            value = text.strip()
        table = data
        for depth, part in enumerate(parts[:-1]):
            nxt = table.setdefault(part, {})
            if not isinstance(nxt, dict):
                where = ".".join(parts[: depth + 1])
                raise ConfigError("--set", f"{key}: {where} is a value, not a table")
            table = nxt
        table[parts[-1]] = value
    return data


def load_config(path: str | Path, overrides: Sequence[str] = ()) -> Config:
    """Read and validate a TOML config file (a regular UTF-8 file of at most 1 MiB), with
    ``KEY=VALUE`` overrides applied first (:func:`apply_overrides`)."""
    return parse_config(apply_overrides(read_config_table(path), overrides))


def read_config_table(path: str | Path) -> dict[str, Any]:
    """The raw table of a TOML config file, not yet validated: the file's checks of
    :func:`load_config` (a regular UTF-8 file of at most 1 MiB, valid TOML), and a relative
    mask path made absolute (a mask is found next to the config that names it)."""
    path = Path(path)
    try:
        if not path.exists():
            raise FileNotFoundError
        if not path.is_file():
            raise ConfigError("CONFIG", f"{path} is not a regular file")
        with open(path, "rb") as fh:
            raw = fh.read(MAX_CONFIG_BYTES + 1)
    except FileNotFoundError:
        raise ConfigError("CONFIG", f"file not found: {path}") from None
    except OSError as exc:
        raise ConfigError("CONFIG", f"cannot read {path}: {exc.strerror}") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError("CONFIG", f"{path} is larger than {MAX_CONFIG_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            "CONFIG", f"{path} is not UTF-8 text ({exc.reason} at byte {exc.start})"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("CONFIG", f"{path} is not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError("CONFIG", f"{path} nests tables or arrays too deeply") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise ConfigError("CONFIG", f"{path} is not a config: {exc}") from None
    geometry = data.get("geometry")
    if isinstance(geometry, dict) and isinstance(geometry.get("mask"), str):
        # a mask file is found next to the config that names it, not in the working directory
        mask = Path(geometry["mask"]).expanduser()
        if not mask.is_absolute():
            geometry["mask"] = str((path.parent / mask).resolve())
    return data


def config_to_toml(config: Config) -> str:
    """Serialise a config as TOML (stored in outputs for provenance and resuming); an empty
    ``[parameters]`` table is left out."""
    data = config.model_dump()
    if not data.get("parameters"):
        data.pop("parameters", None)
    return toml_dumps(data)
