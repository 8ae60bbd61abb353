"""The registry from a config's ``[geometry] kind`` to what builds and reports its run.

A :class:`Kind` bundles, for one kind of problem:

- ``geometry``: the pydantic schema of its ``[geometry]`` table (the discriminated union's
  member for this ``kind``);
- ``build``: config → :class:`Built` (the model objects, the domain and the stepper),
  validated on construction;
- ``check``: cross-table rules (which ``[run]`` and ``[walls]`` keys the kind accepts);
- ``summarize``: Dataset → the ``summary.json`` dict (growth-law fits);
- ``default_initial``: the initial velocity when ``[initial]`` gives none;
- ``config_schema`` (optional): the pydantic schema of the whole config, a subclass of
  :class:`~davinci_fluids.io.config.Config`, for a kind whose other tables differ from the
  unidirectional flows' (the plane's vector gravity, its equation of state, its four walls).

:func:`register_kind` adds one: the built-in channel, pipe and duct are registered by
:mod:`davinci_fluids.io.kinds` exactly as an extension would be (docs/developer.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from davinci_fluids.errors import ConfigError
from davinci_fluids.io.config import (
    CHECKS,
    CONFIG_SCHEMAS,
    DEFAULT_INITIAL,
    GEOMETRIES,
    Config,
    GeometryBase,
)


@dataclass
class Built:
    """What a kind's builder makes from a config.

    Attributes
    ----------
    stepper
        The :class:`~davinci_fluids.solvers.base.Stepper` the time loop drives (None for a
        kind whose runs are not time-stepped).
    domain
        The domain (a :class:`~davinci_fluids.domains.Channel` or
        :class:`~davinci_fluids.domains.Duct`, or the kind's own).
    model
        The model objects by name (``material``, ``forcing``, …).
    description
        One phrase for ``davinci validate`` (``"channel, 400 cells"``).
    """

    stepper: Any
    domain: Any
    model: dict[str, Any] = field(default_factory=dict)
    description: str = ""


@dataclass(frozen=True)
class Kind:
    """One registered kind of problem (see module docstring)."""

    name: str
    geometry: type[GeometryBase]
    build: Callable[[Config], Built]
    default_initial: str | float | list[str | float]
    check: Callable[[Config], None] | None = None
    summarize: Callable[[Any, Config], dict[str, Any]] | None = None
    #: builds the run itself when ``run.method`` is not the time loop's (front tracking)
    driver: Callable[..., Any] | None = None
    #: the schema of the whole config (a subclass of Config); None: :class:`Config`
    config_schema: type[Config] | None = None


KINDS: dict[str, Kind] = {}


def register_kind(kind: Kind, *, replace: bool = False) -> None:
    """Make ``[geometry] kind = "<kind.name>"`` a valid config, built by ``kind``."""
    if kind.name in KINDS and not replace:
        raise ValueError(f"kind {kind.name!r} is registered already (pass replace=True)")
    if kind.geometry.model_fields["kind"].default != kind.name:
        raise ValueError(f"the geometry schema's kind must default to {kind.name!r}")
    schema = kind.config_schema
    if schema is not None and not (isinstance(schema, type) and issubclass(schema, Config)):
        # api and the CLI take any Config: a kind's own schema is one
        raise ValueError("a kind's config_schema must be a subclass of io.config.Config")
    KINDS[kind.name] = kind
    GEOMETRIES[kind.name] = kind.geometry
    DEFAULT_INITIAL[kind.name] = kind.default_initial
    if kind.check is not None:
        CHECKS[kind.name] = kind.check
    else:
        CHECKS.pop(kind.name, None)
    if kind.config_schema is not None:
        CONFIG_SCHEMAS[kind.name] = kind.config_schema
    else:
        CONFIG_SCHEMAS.pop(kind.name, None)


def unregister_kind(name: str) -> None:
    """Remove a registered kind (tests use it to clean up)."""
    KINDS.pop(name, None)
    GEOMETRIES.pop(name, None)
    DEFAULT_INITIAL.pop(name, None)
    CHECKS.pop(name, None)
    CONFIG_SCHEMAS.pop(name, None)


def kind_of(config: Config) -> Kind:
    """The registered kind of a validated config."""
    try:
        return KINDS[config.geometry.kind]
    except KeyError:
        raise ConfigError(
            "geometry.kind",
            f"must be one of {', '.join(map(repr, KINDS))}, got {config.geometry.kind!r}",
        ) from None


__all__ = ["KINDS", "Built", "Kind", "kind_of", "register_kind", "unregister_kind"]
