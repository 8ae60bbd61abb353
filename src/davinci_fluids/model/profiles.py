"""Spatial and temporal profiles given as numbers or as safe text expressions.

A profile is either a number or a text expression in the coordinates (``x``, and ``t`` where
time is allowed), for example ``"1 - 0.5*(x/0.1)**2"``.  Expressions are parsed with
:mod:`ast`, checked against a whitelist of names and operators, and evaluated by
:mod:`numexpr`; nothing is passed to :func:`eval`.

Every problem with an expression is a :class:`~davinci_fluids.errors.ConfigError` naming the
config key and what is allowed, whatever the text.  So that checking one costs little time and
memory, an expression may have at most

- :data:`MAX_LENGTH` = 2000 characters, checked before parsing (Python's parser recurses);
- :data:`MAX_NODES` = 1000 numbers, names, operations and calls;
- :data:`MAX_DEPTH` = 500 levels of nesting, a sum of *n* terms counting *n* levels, as numexpr
  compiles it as a chain: its compiler recurses (the recursion limit is raised for it while it
  runs) and takes time growing as nodes times depth, about 0.5 s for a 400-term sum and up to
  about 1.5 s at both limits, once per expression (numexpr keeps what it compiled);

the last two are counted again once ``minimum``/``maximum`` are expanded into ``where``, which
repeats their arguments.  Functions must get the number of arguments in
:data:`FUNCTION_ARITY`.  ``and``, ``or``, ``not`` and chained comparisons (``0 < x < 1``)
between conditions become numexpr's ``&``, ``|`` and ``~``, which is exact for conditions; with
other operands (``x and 1``) they are refused.

Parts made of numbers only, such as ``2**2**40``, are computed by Python inside numexpr, where
they could run for minutes or fill the memory.  They are computed here first, as Python would
(short-circuiting ``and``/``or`` included), with guards: a power whose result would exceed
:data:`MAX_MAGNITUDE` (about 1.8e308, the float range) is refused before it is computed, as is
any integer beyond that; so are a negative number to a non-integer power (its value is complex)
and a division by zero.  These values are only checked: numexpr gets the text as
:func:`ast.unparse` prints the expression, changed only by the translations above (and by
dropping what ``and``/``or`` skip, ``1 and x`` being ``x``).  Only then is the expression
evaluated on the grid, where a failure of numexpr, a complex or a non-finite result is a
:class:`ConfigError` as well.
"""

from __future__ import annotations

import ast
import math
import operator
import sys
import threading
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numexpr
import numpy as np

from davinci_fluids.errors import ConfigError

#: Longest expression accepted, in characters (leading and trailing blanks not counted).
MAX_LENGTH = 2000
#: Most numbers, names, operations and calls in an expression.
MAX_NODES = 1000
#: Deepest nesting of an expression; a sum of n terms is n levels deep.
MAX_DEPTH = 500
#: Largest magnitude of a part made of numbers only: beyond the float range numexpr cannot
#: use an integer, and no profile needs one.
MAX_MAGNITUDE = sys.float_info.max

#: Number of arguments of each function a profile may call.
FUNCTION_ARITY = {
    **dict.fromkeys(
        (
            "sin", "cos", "tan", "arcsin", "arccos", "arctan", "sinh", "cosh", "tanh",
            "arcsinh", "arccosh", "arctanh", "exp", "expm1", "log", "log10", "log1p", "sqrt",
            "abs",
        ),
        1,
    ),
    "arctan2": 2,
    "minimum": 2,
    "maximum": 2,
    "where": 3,
}  # fmt: skip
#: Functions numexpr evaluates that a profile may use.
ALLOWED_FUNCTIONS = frozenset(FUNCTION_ARITY)
#: Named constants available in expressions.
CONSTANTS = {"pi": np.pi, "e": np.e}

# what the arguments are, for the message about a wrong number of them
_ARGUMENT_NAMES = {
    "arctan2": "y, x",
    "minimum": "a, b",
    "maximum": "a, b",
    "where": "condition, value where true, value where false",
}

_ALLOWED_NODES = (
    ast.Expression, ast.BinOp, ast.UnaryOp, ast.Compare, ast.BoolOp, ast.Call, ast.Name,
    ast.Load, ast.Constant, ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.Mod, ast.USub,
    ast.UAdd, ast.Lt, ast.LtE, ast.Gt, ast.GtE, ast.Eq, ast.NotEq, ast.And, ast.Or,
    ast.BitAnd, ast.BitOr, ast.Invert, ast.Not,
)  # fmt: skip

# Python's own operations on numbers, as numexpr's parser applies them to parts made of
# numbers only.
_BINARY_OPS: dict[type, Callable] = {
    ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
    ast.Div: operator.truediv, ast.Pow: operator.pow, ast.Mod: operator.mod,
    ast.BitAnd: operator.and_, ast.BitOr: operator.or_,
}  # fmt: skip
_UNARY_OPS: dict[type, Callable] = {
    ast.USub: operator.neg, ast.UAdd: operator.pos, ast.Invert: operator.invert,
    ast.Not: operator.not_,
}  # fmt: skip
_COMPARE_OPS: dict[type, Callable] = {
    ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge,
    ast.Eq: operator.eq, ast.NotEq: operator.ne,
}  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Walking and printing expression trees without recursion: a 400-term sum is a chain 400 levels
# deep, which recursive visitors (ast.NodeTransformer, ast.unparse) cannot hold.


def _children(node: ast.expr) -> list[ast.expr]:
    """The sub-expressions of a whitelisted node, in Python's evaluation order."""
    if isinstance(node, ast.BinOp):
        return [node.left, node.right]
    if isinstance(node, ast.UnaryOp):
        return [node.operand]
    if isinstance(node, ast.Compare):
        return [node.left, *node.comparators]
    if isinstance(node, ast.BoolOp):
        return list(node.values)
    if isinstance(node, ast.Call):
        return [node.func, *node.args]
    return []


def _postorder(root: ast.expr, visit: Callable[[ast.expr, list], object]) -> object:
    """``visit(node, results of its children)`` bottom-up, with an explicit stack.

    A sub-expression shared by two parents (``minimum(a, b)`` becomes ``where(a < b, a, b)``)
    is visited once and its result reused, so sizes are those of the expanded text.
    """
    done: dict[int, object] = {}
    todo: list[tuple[ast.expr, bool]] = [(root, False)]
    while todo:
        node, children_done = todo.pop()
        if id(node) in done:
            continue
        if children_done:
            done[id(node)] = visit(node, [done[id(c)] for c in _children(node)])
        else:
            todo.append((node, True))
            todo.extend((c, False) for c in reversed(_children(node)) if id(c) not in done)
    return done[id(root)]


def _measure(root: ast.expr) -> tuple[int, int]:
    """Number of nodes and depth of the expression as written out (shared parts repeated)."""

    def visit(node: ast.expr, kids: list) -> tuple[int, int]:
        return 1 + sum(k[0] for k in kids), 1 + max((k[1] for k in kids), default=0)

    return _postorder(root, visit)  # type: ignore[return-value]


# Precedences of CPython's ast.unparse (ast._Precedence), so that the text numexpr receives
# is the one ast.unparse gave before expressions were checked without recursion.
_TEST, _OR, _AND, _NOT, _CMP, _EXPR = 4, 5, 6, 7, 8, 9
_BAND, _ARITH, _TERM, _FACTOR, _POWER, _ATOM = 11, 13, 14, 15, 16, 18
_BINARY_TEXT = {
    ast.Add: ("+", _ARITH), ast.Sub: ("-", _ARITH), ast.Mult: ("*", _TERM),
    ast.Div: ("/", _TERM), ast.Mod: ("%", _TERM), ast.Pow: ("**", _POWER),
    ast.BitAnd: ("&", _BAND), ast.BitOr: ("|", _EXPR),
}  # fmt: skip
_UNARY_TEXT = {
    ast.USub: ("-", _FACTOR), ast.UAdd: ("+", _FACTOR), ast.Invert: ("~", _FACTOR),
    ast.Not: ("not ", _NOT),
}  # fmt: skip
_COMPARE_TEXT = {
    ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!=",
}  # fmt: skip
_BOOL_TEXT = {ast.And: (" and ", _AND), ast.Or: (" or ", _OR)}
_INFINITY_TEXT = "1e" + repr(sys.float_info.max_10_exp + 1)


def _constant_text(value: object) -> str:
    """A number as ast.unparse writes it (an infinite float as an overflowing literal)."""
    if isinstance(value, float):
        return (
            repr(value)
            .replace("inf", _INFINITY_TEXT)
            .replace("nan", f"({_INFINITY_TEXT}-{_INFINITY_TEXT})")
        )
    return repr(value)


def _unparse(root: ast.expr) -> str:
    """The text of an expression tree, identical to :func:`ast.unparse`, without recursion.

    This replays ast.unparse's steps from an explicit stack: ``("p", node, precedence)`` sets
    the precedence a node is printed at (parenthesised if its own is lower), ``("v", node)``
    prints a node, ``("w", text)`` writes text.  The order of the steps is ast.unparse's, which
    matters where a node is shared.
    """
    out: list[str] = []
    precedence: dict[int, int] = {}
    todo: list[tuple] = [("v", root, None)]
    while todo:
        step, node, arg = todo.pop()
        if step == "w":
            out.append(node)
            continue
        if step == "p":
            precedence[id(node)] = arg
            continue
        outer = precedence.get(id(node), _TEST)
        own = _ATOM
        if isinstance(node, ast.Constant):
            steps = [("w", _constant_text(node.value), None)]
        elif isinstance(node, ast.Name):
            steps = [("w", node.id, None)]
        elif isinstance(node, ast.BinOp):
            symbol, own = _BINARY_TEXT[type(node.op)]
            # ** groups to the right, the others to the left
            left, right = (own + 1, own) if isinstance(node.op, ast.Pow) else (own, own + 1)
            steps = [
                ("p", node.left, min(left, _ATOM)),
                ("v", node.left, None),
                ("w", f" {symbol} ", None),
                ("p", node.right, min(right, _ATOM)),
                ("v", node.right, None),
            ]
        elif isinstance(node, ast.UnaryOp):
            symbol, own = _UNARY_TEXT[type(node.op)]
            steps = [("w", symbol, None), ("p", node.operand, own), ("v", node.operand, None)]
        elif isinstance(node, ast.Compare):
            own = _CMP
            steps = [("p", n, _EXPR) for n in (node.left, *node.comparators)]
            steps.append(("v", node.left, None))
            for op, right in zip(node.ops, node.comparators, strict=True):
                steps += [("w", f" {_COMPARE_TEXT[type(op)]} ", None), ("v", right, None)]
        elif isinstance(node, ast.BoolOp):
            separator, own = _BOOL_TEXT[type(node.op)]
            steps, level = [], own
            for i, value in enumerate(node.values):
                level = min(level + 1, _ATOM)  # ast.unparse raises it for every operand
                steps += [("w", separator, None)] if i else []
                steps += [("p", value, level), ("v", value, None)]
        elif isinstance(node, ast.Call):
            steps = [("p", node.func, _ATOM), ("v", node.func, None), ("w", "(", None)]
            for i, arg_node in enumerate(node.args):
                steps += [("w", ", ", None)] if i else []
                steps.append(("v", arg_node, None))
            steps.append(("w", ")", None))
        else:  # pragma: no cover - the whitelist admits nothing else
            raise TypeError(f"cannot print {type(node).__name__}")
        if outer > own:
            steps = [("w", "(", None), *steps, ("w", ")", None)]
        todo.extend(reversed(steps))
    return "".join(out)


# ---------------------------------------------------------------------------------------------
# Checking constant parts and translating and/or/not, bottom-up.

#: The value of a sub-expression that depends on the variables (or on numexpr's functions).
_VARYING = object()


@dataclass(frozen=True)
class _Failed:
    """A part that would fail when Python computes it: a constant part Python cannot compute,
    one the limits refuse, or ``and``/``or``/``not`` on numbers.

    It is kept as the part's value, not raised, until Python would compute the part:
    ``0 and 1/0`` never does.  ``message`` replaces the usual "cannot evaluate" text.
    """

    node: ast.AST
    reason: str
    message: str | None = None


def _abridged(text: str, width: int = 60) -> str:
    """The start of a long text, for a message."""
    return text if len(text) <= width else text[: width - 3] + "..."


def _number_text(value: object) -> str:
    """A short text for a number in a message."""
    text = repr(value)
    return text if len(text) <= 24 else f"{value:.6g}"


def _reason(exc: BaseException) -> str:
    """What went wrong, in one line, for an error message."""
    if isinstance(exc, ZeroDivisionError):
        return "division by zero"
    if isinstance(exc, OverflowError):
        return "a value exceeds the float range"
    if isinstance(exc, RecursionError):
        return "too deeply nested for numexpr"
    if isinstance(exc, MemoryError):
        return "out of memory"
    text = " ".join(str(exc).split())
    if isinstance(exc, ValueError) and "range(0, 256)" in text:
        # numexpr numbers its registers (inputs, distinct numbers, intermediates) in one byte
        return "too many distinct numbers and intermediate results for numexpr (about 250)"
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _power_too_large(base: object, exponent: object) -> str | None:
    """Why ``base ** exponent`` must not be computed, or None.

    Only integer powers can be slow (Python computes them exactly); |base| >= 2 gives at least
    ``(bit_length(base) - 1) * exponent`` bits, so the bound is known before computing, and
    below it the result has fewer than twice as many bits (cheap).
    """
    if (
        isinstance(base, int)
        and isinstance(exponent, int)
        and exponent > 0
        and abs(base) > 1
        and (abs(base).bit_length() - 1) * exponent >= sys.float_info.max_exp
    ):
        return (
            f"{_number_text(base)} ** {_number_text(exponent)} would exceed "
            f"{MAX_MAGNITUDE:.3g} in magnitude"
        )
    return None


def _first_failure(values: Sequence[object]) -> _Failed | None:
    """The failure Python meets first, computing the values left to right."""
    return next((v for v in values if isinstance(v, _Failed)), None)


def _fold(node: ast.AST, function: Callable, operands: Sequence[object]) -> object:
    """Python's ``function(*operands)`` on numbers, guarded; a :class:`_Failed` if refused."""
    if failed := _first_failure(operands):
        return failed
    if function is operator.pow and (reason := _power_too_large(*operands)):
        return _Failed(node, reason)
    try:
        value = function(*operands)
    except (ArithmeticError, TypeError, ValueError) as exc:
        return _Failed(node, _reason(exc))
    if isinstance(value, complex):  # only ** gives one: a negative base, a fractional power
        base, exponent = operands
        return _Failed(
            node,
            f"({_number_text(base)}) ** {_number_text(exponent)} is complex: a negative number "
            "to a non-integer power has no real value",
        )
    if isinstance(value, int) and abs(value) > MAX_MAGNITUDE:
        return _Failed(node, f"the result exceeds {MAX_MAGNITUDE:.3g} in magnitude")
    return value


def _is_value(value: object) -> bool:
    """Whether ``value`` is a number (or a failure), not :data:`_VARYING`."""
    return value is not _VARYING


class _Translator:
    """Check an expression's constant parts and translate ``and``/``or``/``not`` to numexpr.

    :meth:`visit` maps a node and its children's results to ``(node, value, is_condition)``:
    the node to print (rebuilt only where it changes); the Python value of a part made of
    numbers only, :data:`_VARYING` for one that depends on the variables, or a
    :class:`_Failed` for one that fails when computed; and whether the node is a condition
    (boolean), on which ``&``, ``|`` and ``~`` mean ``and``, ``or`` and ``not``.

    The values follow Python, which computes the parts made of numbers inside numexpr's
    parser: ``and``/``or`` and chained comparisons short-circuit on such parts (``1 and x`` is
    ``x``, ``0 and 1/0`` is 0), and a failure is an error only if Python would get to it.
    """

    def __init__(self, text: str, key: str, variables: tuple[str, ...]) -> None:
        self.text = text
        self.key = key
        self.variable = variables[0] if variables else "x"

    def failure(self, failed: _Failed) -> ConfigError:
        """The error for a part that fails."""
        if failed.message is not None:
            return ConfigError(self.key, failed.message)
        part = ast.get_source_segment(self.text, failed.node) or _unparse(failed.node)
        where = "" if part == self.text else f" in {_abridged(self.text, 200)!r}"
        message = f"cannot evaluate {_abridged(part)!r}{where} ({failed.reason})"
        return ConfigError(self.key, message)

    def not_conditions(self, node: ast.AST) -> _Failed:
        """The failure of ``and``/``or``/``not`` on something other than conditions."""
        v = self.variable
        message = (
            f"in {self.text!r}, 'and', 'or' and 'not' may only combine conditions such as "
            f"{v} > 0; write ({v} > 0) & ({v} < 1), ({v} < 0) | ({v} > 1) or ~({v} > 0)"
        )
        return _Failed(node, "not conditions", message)

    def visit(self, node: ast.expr, kids: list[tuple]) -> tuple:
        """Result for ``node`` from its children's (see the class)."""
        if isinstance(node, ast.Constant):
            value = node.value
            if isinstance(value, int) and abs(value) > MAX_MAGNITUDE:
                value = _Failed(node, f"the number exceeds {MAX_MAGNITUDE:.3g} in magnitude")
            return node, value, isinstance(value, bool)
        if isinstance(node, ast.Name):
            return node, _VARYING, False
        if isinstance(node, ast.UnaryOp):
            return self.unary(node, kids[0])
        if isinstance(node, ast.BinOp):
            return self.binary(node, kids[0], kids[1])
        if isinstance(node, ast.Compare):
            return self.compare(node, kids)
        if isinstance(node, ast.BoolOp):
            return self.logic(node, node.op, kids)
        return self.call(node, kids[1:])  # ast.Call; kids[0] is the function's name

    def unary(self, node: ast.UnaryOp, kid: tuple) -> tuple:
        """``-a``, ``+a``, ``~a``, ``not a``; ``not`` on a condition becomes ``~``."""
        operand, value, is_condition = kid
        same = node if operand is node.operand else ast.UnaryOp(node.op, operand)
        if _is_value(value):
            value = _fold(node, _UNARY_OPS[type(node.op)], (value,))
            return same, value, isinstance(value, bool)
        if isinstance(node.op, ast.Not):
            if not is_condition:
                return same, self.not_conditions(node), False
            return ast.UnaryOp(ast.Invert(), operand), _VARYING, True
        return same, _VARYING, isinstance(node.op, ast.Invert) and is_condition

    def binary(self, node: ast.BinOp, left: tuple, right: tuple) -> tuple:
        """``a op b``: computed (guarded) if both are numbers only."""
        same = (
            node
            if left[0] is node.left and right[0] is node.right
            else ast.BinOp(left[0], node.op, right[0])
        )
        if _is_value(left[1]) and _is_value(right[1]):
            value = _fold(node, _BINARY_OPS[type(node.op)], (left[1], right[1]))
            return same, value, isinstance(value, bool)
        if failed := _first_failure((left[1], right[1])):
            return same, failed, False
        logical = isinstance(node.op, ast.BitAnd | ast.BitOr) and left[2] and right[2]
        return same, _VARYING, logical

    def compare(self, node: ast.Compare, kids: list[tuple]) -> tuple:
        """A comparison; a chain ``a < b < c`` on variables becomes ``(a < b) & (b < c)``."""
        operands = [k[0] for k in kids]
        originals = [node.left, *node.comparators]
        same = (
            node
            if all(n is o for n, o in zip(operands, originals, strict=True))
            else ast.Compare(operands[0], node.ops, operands[1:])
        )
        if all(_is_value(k[1]) for k in kids):
            left, value = kids[0][1], True
            for op, (_, right, _) in zip(node.ops, kids[1:], strict=True):
                value = _fold(node, _COMPARE_OPS[type(op)], (left, right))
                if isinstance(value, _Failed) or not value:
                    break  # Python's chain stops at the first false comparison
                left = right
            return same, value, isinstance(value, bool)
        if len(node.ops) == 1:
            failed = _first_failure([k[1] for k in kids])
            return same, failed or _VARYING, failed is None
        pairs = []
        for op, a, b in zip(node.ops, kids, kids[1:], strict=False):
            pair = ast.Compare(a[0], [op], [b[0]])
            if _is_value(a[1]) and _is_value(b[1]):
                value = _fold(pair, _COMPARE_OPS[type(op)], (a[1], b[1]))
            else:
                value = _first_failure((a[1], b[1])) or _VARYING
            pairs.append((pair, value, value is _VARYING or isinstance(value, bool)))
        return self.logic(node, ast.And(), pairs)

    def logic(self, node: ast.AST, op: ast.boolop, kids: list[tuple]) -> tuple:
        """``a and b ...`` or ``a or b ...`` (a comparison chain is an ``and`` of pairs).

        Python computes the operands made of numbers only and short-circuits on them; from the
        first operand on the variables on, numexpr needs ``&``/``|`` between conditions.
        """
        is_and = isinstance(op, ast.And)
        if all(_is_value(k[1]) for k in kids):  # numbers only: only a BoolOp gets here
            value = kids[-1][1]
            for _, kid_value, _ in kids:
                if isinstance(kid_value, _Failed) or (not kid_value if is_and else kid_value):
                    value = kid_value
                    break
            values = node.values  # type: ignore[attr-defined]
            same = (
                node
                if all(k[0] is v for k, v in zip(kids, values, strict=True))
                else ast.BoolOp(op, [k[0] for k in kids])
            )
            return same, value, isinstance(value, bool)
        kept: list[ast.expr] = []
        for i, (kid, value, is_condition) in enumerate(kids):
            if isinstance(value, _Failed):
                return kid, value, False  # Python gets to it (or to bool() of a variable)
            if value is _VARYING:
                if is_condition:
                    kept.append(kid)
                elif not kept and i == len(kids) - 1:
                    return kid, _VARYING, False  # `1 and x` is x, as in Python
                else:
                    return kid, self.not_conditions(node), False
            elif kept:
                if not isinstance(value, bool):
                    return kid, self.not_conditions(node), False
                kept.append(kid)  # `x > 0 and True`
            elif not value if is_and else value:
                return kid, value, isinstance(value, bool)  # `0 and x` is 0, as in Python
            # otherwise Python goes on to the next operand, as here
        combined = kept[0]
        bitwise = ast.BitAnd() if is_and else ast.BitOr()
        for kid in kept[1:]:
            combined = ast.BinOp(combined, bitwise, kid)
        return combined, _VARYING, True

    def call(self, node: ast.Call, kids: list[tuple]) -> tuple:
        """A function call; ``minimum``/``maximum`` (not numexpr built-ins) become ``where``."""
        if failed := _first_failure([k[1] for k in kids]):
            return node, failed, False
        args = [k[0] for k in kids]
        name = node.func.id  # type: ignore[attr-defined]
        if name in ("minimum", "maximum"):
            a, b = args
            op = ast.Lt() if name == "minimum" else ast.Gt()
            cmp = ast.Compare(left=a, ops=[op], comparators=[b])
            where = ast.Call(func=ast.Name("where", ast.Load()), args=[cmp, a, b], keywords=[])
            return where, _VARYING, False
        if all(n is o for n, o in zip(args, node.args, strict=True)):
            return node, _VARYING, False
        return ast.Call(func=node.func, args=args, keywords=[]), _VARYING, False


# ---------------------------------------------------------------------------------------------
# Evaluation.

# numexpr's compiler recurses about twice per level of the expression; Python's default limit
# (1000 frames) would stop a valid 400-term sum, so it is raised for deep expressions (bounded
# by MAX_DEPTH), one evaluation at a time, and restored afterwards.
_RECURSION_LOCK = threading.Lock()
_SHALLOW = 50  # levels that fit in the default limit from any ordinary caller


def _stack_depth() -> int:
    """Number of Python frames on the current stack."""
    frame, depth = sys._getframe(), 0
    while frame is not None:
        frame, depth = frame.f_back, depth + 1
    return depth


def _numexpr_evaluate(text: str, local_dict: dict, depth: int) -> np.ndarray:
    """``numexpr.evaluate`` with room on the stack for an expression ``depth`` levels deep."""
    if depth > _SHALLOW:
        needed = _stack_depth() + 3 * depth + 100
        if needed > sys.getrecursionlimit():
            with _RECURSION_LOCK:
                old = sys.getrecursionlimit()
                sys.setrecursionlimit(max(old, needed))
                try:
                    return numexpr.evaluate(text, local_dict=local_dict, global_dict={})
                finally:
                    sys.setrecursionlimit(old)
    return numexpr.evaluate(text, local_dict=local_dict, global_dict={})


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
        If the text does not parse, uses a name or construct that is not allowed, calls a
        function with the wrong number of arguments, exceeds the limits of the module
        docstring, or has a part made of numbers only that cannot be computed.
    """

    text: str
    variables: tuple[str, ...] = ("x",)
    key: str = "expression"

    def __post_init__(self) -> None:
        if not isinstance(self.text, str):
            raise ConfigError(self.key, f"expression must be text, got {type(self.text).__name__}")
        text = self.text.strip()
        if len(text) > MAX_LENGTH:
            raise ConfigError(
                self.key,
                f"expression {_abridged(text)!r} is too long ({len(text)} characters; at most "
                f"{MAX_LENGTH})",
            )
        try:
            with warnings.catch_warnings():
                # "1(2)" or "x is 1" warn while parsing; the whitelist refuses them below
                warnings.simplefilter("ignore", SyntaxWarning)
                warnings.simplefilter("ignore", DeprecationWarning)
                tree = ast.parse(text, mode="eval")
        except SyntaxError as exc:
            raise ConfigError(
                self.key, f"cannot parse expression {self.text!r} ({exc.msg})"
            ) from None
        except (ValueError, MemoryError, RecursionError) as exc:
            # ValueError: a NUL character; the others: more nesting than the parser holds
            raise ConfigError(
                self.key, f"cannot parse expression {_abridged(text)!r} ({_reason(exc)})"
            ) from None
        self._check_whitelist(tree)
        self._check_size(tree.body, text, "")
        translator = _Translator(text, self.key, self.variables)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # ~True on Python >= 3.12
            rewritten, value, _ = _postorder(tree.body, translator.visit)  # type: ignore[misc]
        if isinstance(value, _Failed):
            raise translator.failure(value)
        depth = self._check_size(rewritten, text, ", counting minimum/maximum expanded into where")
        object.__setattr__(self, "_compiled", _unparse(rewritten))
        object.__setattr__(self, "_depth", depth)

    def _check_whitelist(self, tree: ast.Expression) -> None:
        """Refuse nodes, names, calls and constants outside the whitelist."""
        values = set(self.variables) | set(CONSTANTS)
        called: set[int] = set()  # the Name nodes that are called (breadth-first: seen first)
        example = self.variables[0] if self.variables else "x"
        for node in ast.walk(tree):
            if not isinstance(node, _ALLOWED_NODES):
                raise ConfigError(
                    self.key,
                    f"expression {self.text!r} uses {type(node).__name__}, which is not "
                    "allowed; use arithmetic, comparisons and the functions "
                    f"{', '.join(sorted(ALLOWED_FUNCTIONS))}",
                )
            if isinstance(node, ast.Name) and node.id not in values:
                if node.id not in ALLOWED_FUNCTIONS:
                    raise ConfigError(
                        self.key,
                        f"unknown name {node.id!r} in {self.text!r}; allowed variables: "
                        f"{', '.join(self.variables)}; constants: pi, e",
                    )
                if id(node) not in called:
                    raise ConfigError(
                        self.key,
                        f"{node.id!r} in {self.text!r} is a function; call it, as in "
                        f"{node.id}({', '.join([example] * FUNCTION_ARITY[node.id])})",
                    )
            if isinstance(node, ast.Call):
                if not isinstance(node.func, ast.Name) or node.func.id not in ALLOWED_FUNCTIONS:
                    raise ConfigError(self.key, f"function call not allowed in {self.text!r}")
                if node.keywords:
                    raise ConfigError(self.key, f"keyword arguments not allowed in {self.text!r}")
                called.add(id(node.func))
                name, arity = node.func.id, FUNCTION_ARITY[node.func.id]
                if len(node.args) != arity:
                    plural = "argument" if arity == 1 else "arguments"
                    names = f" ({_ARGUMENT_NAMES[name]})" if name in _ARGUMENT_NAMES else ""
                    raise ConfigError(
                        self.key,
                        f"{name}() takes {arity} {plural}{names}, got {len(node.args)} in "
                        f"{self.text!r}",
                    )
            if isinstance(node, ast.Constant) and not isinstance(node.value, int | float):
                raise ConfigError(self.key, f"only numeric constants allowed in {self.text!r}")

    def _check_size(self, root: ast.expr, text: str, counting: str) -> int:
        """Refuse more than MAX_NODES nodes or MAX_DEPTH levels; return the depth."""
        nodes, depth = _measure(root)
        if nodes > MAX_NODES:
            raise ConfigError(
                self.key,
                f"expression {_abridged(text)!r} is too large ({nodes} numbers, names and "
                f"operations{counting}; at most {MAX_NODES})",
            )
        if depth > MAX_DEPTH:
            raise ConfigError(
                self.key,
                f"expression {_abridged(text)!r} is too deep ({depth} levels of nested "
                f"operations{counting}; at most {MAX_DEPTH}, a sum of n terms counting n)",
            )
        return depth

    def __call__(self, **values: np.ndarray | float) -> np.ndarray:
        """Evaluate on arrays (broadcast together); returns float64.

        Raises
        ------
        ConfigError
            If numexpr cannot evaluate the expression or its value is complex.
        """
        local = {name: np.asarray(values[name], dtype=np.float64) for name in self.variables}
        try:
            # numexpr computes functions of numbers only with NumPy, which warns where they
            # overflow; Profile checks the values instead
            with np.errstate(all="ignore"):
                result = _numexpr_evaluate(
                    self._compiled,  # type: ignore[attr-defined]
                    {**local, **CONSTANTS},
                    self._depth,  # type: ignore[attr-defined]
                )
        except Exception as exc:  # noqa: BLE001 - numexpr's failures are the input's
            text = _abridged(self.text.strip(), 200)
            raise ConfigError(self.key, f"cannot evaluate {text!r} ({_reason(exc)})") from exc
        result = np.asarray(result)
        if np.iscomplexobj(result):  # cast to float it would warn and drop the imaginary part
            raise ConfigError(
                self.key,
                f"{self.text!r} has complex values (a negative number to a non-integer power?)",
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
            if isinstance(spec, int) and abs(spec) > MAX_MAGNITUDE:  # no float holds it
                raise ConfigError(
                    self.key,
                    f"must be finite, got an integer beyond the float range ({MAX_MAGNITUDE:.3g})",
                )
            if not math.isfinite(spec):  # np.isfinite fails on integers beyond 64 bits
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
