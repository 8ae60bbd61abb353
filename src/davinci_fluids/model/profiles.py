"""Spatial and temporal profiles given as numbers or as safe text expressions.

A profile is either a number or a text expression in the coordinates (``x``, and ``t`` where
time is allowed), for example ``"1 - 0.5*(x/0.1)**2"``.  Expressions are parsed with
:mod:`ast`, checked against a whitelist of names and operators, and evaluated by
:mod:`numexpr`; nothing is passed to :func:`eval`.
"""

from __future__ import annotations

import ast
from collections.abc import Callable
from dataclasses import dataclass

import numexpr
import numpy as np

from davinci_fluids.errors import ConfigError

#: Functions numexpr evaluates that a profile may use.
ALLOWED_FUNCTIONS = frozenset(
    {
        "sin", "cos", "tan", "arcsin", "arccos", "arctan", "arctan2", "sinh", "cosh", "tanh",
        "arcsinh", "arccosh", "arctanh", "exp", "expm1", "log", "log10", "log1p", "sqrt",
        "abs", "where", "minimum", "maximum",
    }
)  # fmt: skip
#: Named constants available in expressions.
CONSTANTS = {"pi": np.pi, "e": np.e}

_ALLOWED_NODES = (
    ast.Expression, ast.BinOp, ast.UnaryOp, ast.Compare, ast.BoolOp, ast.Call, ast.Name,
    ast.Load, ast.Constant, ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.Mod, ast.USub,
    ast.UAdd, ast.Lt, ast.LtE, ast.Gt, ast.GtE, ast.Eq, ast.NotEq, ast.And, ast.Or,
    ast.BitAnd, ast.BitOr, ast.Invert, ast.Not,
)  # fmt: skip


def _numexpr_functions(tree: ast.AST) -> ast.AST:
    """Rewrite ``minimum``/``maximum`` (not numexpr built-ins) as ``where`` calls."""

    class _Rewrite(ast.NodeTransformer):
        def visit_Call(self, node: ast.Call) -> ast.AST:
            self.generic_visit(node)
            name = node.func.id  # type: ignore[attr-defined]
            if name in ("minimum", "maximum") and len(node.args) == 2:
                a, b = node.args
                op = ast.Lt() if name == "minimum" else ast.Gt()
                cmp = ast.Compare(left=a, ops=[op], comparators=[b])
                return ast.Call(func=ast.Name("where", ast.Load()), args=[cmp, a, b], keywords=[])
            return node

    return ast.fix_missing_locations(_Rewrite().visit(tree))


@dataclass(frozen=True)
class Expression:
    """A safe arithmetic expression in a fixed set of variables.

    Parameters
    ----------
    text
        The expression, e.g. ``"1 - (x/0.2)**2"``; Python operator syntax, ``**`` for powers.
    variables
        Names the expression may use (for example ``("x",)`` or ``("x", "t")``).
    key
        Config key reported in error messages.

    Raises
    ------
    ConfigError
        If the text does not parse, uses a name or construct that is not allowed.
    """

    text: str
    variables: tuple[str, ...] = ("x",)
    key: str = "expression"

    def __post_init__(self) -> None:
        try:
            tree = ast.parse(self.text.strip(), mode="eval")
        except SyntaxError as exc:
            raise ConfigError(
                self.key, f"cannot parse expression {self.text!r} ({exc.msg})"
            ) from None
        allowed_names = set(self.variables) | set(CONSTANTS) | ALLOWED_FUNCTIONS
        for node in ast.walk(tree):
            if not isinstance(node, _ALLOWED_NODES):
                raise ConfigError(
                    self.key,
                    f"expression {self.text!r} uses {type(node).__name__}, which is not "
                    "allowed; use arithmetic, comparisons and the functions "
                    f"{', '.join(sorted(ALLOWED_FUNCTIONS))}",
                )
            if isinstance(node, ast.Name) and node.id not in allowed_names:
                raise ConfigError(
                    self.key,
                    f"unknown name {node.id!r} in {self.text!r}; allowed variables: "
                    f"{', '.join(self.variables)}; constants: pi, e",
                )
            if isinstance(node, ast.Call):
                if not isinstance(node.func, ast.Name) or node.func.id not in ALLOWED_FUNCTIONS:
                    raise ConfigError(self.key, f"function call not allowed in {self.text!r}")
                if node.keywords:
                    raise ConfigError(self.key, f"keyword arguments not allowed in {self.text!r}")
            if isinstance(node, ast.Constant) and not isinstance(node.value, int | float):
                raise ConfigError(self.key, f"only numeric constants allowed in {self.text!r}")
        object.__setattr__(self, "_compiled", ast.unparse(_numexpr_functions(tree)))

    def __call__(self, **values: np.ndarray | float) -> np.ndarray:
        """Evaluate on arrays (broadcast together); returns float64."""
        local = {name: np.asarray(values[name], dtype=np.float64) for name in self.variables}
        result = numexpr.evaluate(
            self._compiled,  # type: ignore[attr-defined]
            local_dict={**local, **CONSTANTS},
            global_dict={},
        )
        shape = np.broadcast_shapes(*(np.shape(v) for v in local.values()))
        return np.broadcast_to(np.asarray(result, dtype=np.float64), shape).copy()


ProfileSpec = float | int | str | Callable[..., np.ndarray]


@dataclass(frozen=True)
class Profile:
    """A field in ``x`` (and optionally ``t``): a constant, an expression or a callable.

    Parameters
    ----------
    spec
        A number, a text expression in the allowed variables, or a Python callable taking the
        variables as keyword arguments and returning an array (Python API only).
    variables
        ``("x",)`` for a spatial profile, ``("x", "t")`` for a space-time one, ``("t",)`` for a
        function of time only (wall velocities).
    key
        Config key used in error messages.
    """

    spec: ProfileSpec
    variables: tuple[str, ...] = ("x",)
    key: str = "profile"

    def __post_init__(self) -> None:
        spec = self.spec
        if isinstance(spec, bool):
            raise ConfigError(self.key, "must be a number or an expression, not a boolean")
        if isinstance(spec, int | float):
            if not np.isfinite(spec):
                raise ConfigError(self.key, f"must be finite, got {spec!r}")
            object.__setattr__(self, "_evaluate", None)
        elif isinstance(spec, str):
            object.__setattr__(self, "_evaluate", Expression(spec, self.variables, self.key))
        elif callable(spec):
            object.__setattr__(self, "_evaluate", spec)
        else:
            raise ConfigError(
                self.key, f"must be a number or an expression string, got {type(spec).__name__}"
            )

    @property
    def is_constant(self) -> bool:
        """True when the profile is a plain number."""
        return self._evaluate is None  # type: ignore[attr-defined]

    def __call__(self, **values: np.ndarray | float) -> np.ndarray:
        """Evaluate, broadcasting the variables; always finite float64 or ConfigError."""
        shape = np.broadcast_shapes(*(np.shape(values[v]) for v in self.variables))
        if self.is_constant:
            return np.full(shape, float(self.spec))
        out = np.asarray(self._evaluate(**{v: values[v] for v in self.variables}), np.float64)  # type: ignore[attr-defined]
        out = np.broadcast_to(out, shape).copy()
        if not np.all(np.isfinite(out)):
            bad = int(np.flatnonzero(~np.isfinite(out.ravel()))[0])
            where = ", ".join(
                f"{v}={np.broadcast_to(values[v], shape).ravel()[bad]:.6g}" for v in self.variables
            )
            raise ConfigError(self.key, f"{self.spec!r} is not finite at {where}")
        return out

    def to_config(self) -> float | str:
        """The value as it would appear in a config file."""
        if isinstance(self.spec, int | float | str):
            return self.spec
        return f"<python callable {getattr(self.spec, '__name__', 'profile')}>"


def as_profile(value: ProfileSpec | Profile, variables: tuple[str, ...], key: str) -> Profile:
    """Coerce a number, expression or callable to a :class:`Profile`."""
    if isinstance(value, Profile):
        return value
    return Profile(value, variables, key)
