"""Profiles against hostile expressions (issue 9): a ConfigError naming the key, or the value.

Each reproducer of the issue has a test; a Hypothesis fuzz over a grammar of numbers, names,
operators, calls, parentheses, deep nesting, huge exponents and junk checks that building and
evaluating a profile on a 1000-point grid gives a finite float64 array or a ConfigError, never
another exception, within 2 s and 200 MB per example.  Valid expressions keep the text numexpr
evaluated before the issue (ast.unparse after the minimum/maximum rewrite, copied below as the
reference) and so their values, bit for bit.
"""

import ast
import resource
import sys
import time
import tracemalloc
import warnings

import numexpr
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from davinci_fluids.errors import ConfigError
from davinci_fluids.model import profiles
from davinci_fluids.model.profiles import ALLOWED_FUNCTIONS, MAX_DEPTH, Expression, Profile

pytestmark = pytest.mark.exact

KEY = "initial.velocity"
X = np.linspace(-1.0, 1.0, 1000)
SUM_400 = "+".join(["x"] * 400)


def evaluate(text, variables=("x",), **values):
    """Build and evaluate a profile on X (and the given values), turning warnings into errors."""
    values = {"x": X, **values}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return Profile(text, variables, KEY)(**{v: values[v] for v in variables})


def refused(text, *fragments, variables=("x",), **values):
    """Assert the profile is refused with a one-line ConfigError naming KEY and the fragments."""
    with pytest.raises(ConfigError) as info:
        evaluate(text, variables, **values)
    message = str(info.value)
    assert info.value.key == KEY and message.startswith(f"{KEY}: ")
    assert message.splitlines() == [message]  # one line, as the command line prints it
    for fragment in fragments:
        assert fragment in message, message
    return message


def reference_text(text):
    """The text numexpr evaluated before issue 9: ast.unparse after the min/max rewrite."""

    class Rewrite(ast.NodeTransformer):
        def visit_Call(self, node):
            self.generic_visit(node)
            if node.func.id in ("minimum", "maximum") and len(node.args) == 2:
                a, b = node.args
                op = ast.Lt() if node.func.id == "minimum" else ast.Gt()
                cmp = ast.Compare(left=a, ops=[op], comparators=[b])
                return ast.Call(func=ast.Name("where", ast.Load()), args=[cmp, a, b], keywords=[])
            return node

    tree = Rewrite().visit(ast.parse(text.strip(), mode="eval"))
    return ast.unparse(ast.fix_missing_locations(tree))


def reference_values(text, **values):
    """What the profile evaluated to before issue 9 (complex results kept, not cast)."""
    local = {k: np.asarray(v, dtype=np.float64) for k, v in values.items()}
    with np.errstate(all="ignore"):
        result = numexpr.evaluate(
            reference_text(text), local_dict={**local, **profiles.CONSTANTS}, global_dict={}
        )
    shape = np.broadcast_shapes(*(np.shape(v) for v in local.values()))
    return np.broadcast_to(np.asarray(result), shape)


# --- the reproducers of the issue ---------------------------------------------------------------


def test_constant_division_by_zero():
    assert refused("1/0", "division by zero") == f"{KEY}: cannot evaluate '1/0' (division by zero)"
    refused("x + 1 % 0", "'1 % 0'", "division by zero")
    refused("x / 0.0", "division by zero")  # numexpr inverts a float constant divisor


def test_and_or_not_on_conditions_translate_exactly():
    np.testing.assert_array_equal(evaluate("x > 0 and x < 1"), evaluate("(x > 0) & (x < 1)"))
    np.testing.assert_array_equal(
        evaluate("x < -0.5 or x > 0.5"), evaluate("(x < -0.5) | (x > 0.5)")
    )
    np.testing.assert_array_equal(evaluate("not x > 0"), evaluate("~(x > 0)"))
    np.testing.assert_array_equal(evaluate("-0.5 < x < 0.5"), ((X > -0.5) & (X < 0.5)) * 1.0)
    # constants short-circuit as in Python, which numexpr's parser runs
    np.testing.assert_array_equal(evaluate("1 and x"), X)
    np.testing.assert_array_equal(evaluate("0 or x > 0"), (X > 0) * 1.0)
    np.testing.assert_array_equal(evaluate("0 and 9**9**9 + x"), np.zeros_like(X))


@pytest.mark.parametrize("text", ["x and 1", "not x", "x > 0 and x", "sin(x) or x < 0"])
def test_and_or_not_on_numbers_are_refused_with_the_bitwise_spelling(text):
    refused(text, "only combine conditions", "(x > 0) & (x < 1)")


@pytest.mark.parametrize(
    "text, expected",
    [
        ("sin(x, x, x)", "sin() takes 1 argument, got 3"),
        ("sin()", "sin() takes 1 argument, got 0"),
        ("where(x > 0, 1)", "where() takes 3 arguments (condition, value where true"),
        ("arctan2(x)", "arctan2() takes 2 arguments (y, x), got 1"),
        ("minimum(x, 1, 2)", "minimum() takes 2 arguments (a, b), got 3"),
        ("sin + 1", "'sin' in 'sin + 1' is a function; call it, as in sin(x)"),
    ],
)
def test_function_arity(text, expected):
    refused(text, expected)


def test_constant_overflow():
    refused("10**400", "'10**400'", "10 ** 400 would exceed 1.8e+308")
    refused("x * 1" + "0" * 400, "the number exceeds 1.8e+308")
    refused("2.0**2000", "exceeds the float range")


def test_ten_thousand_unary_minus_signs():
    refused("-" * 10**4 + "x", "too long (10001 characters; at most 2000)")
    refused("-" * (MAX_DEPTH + 100) + "x", f"too deep ({MAX_DEPTH + 101} levels", "at most 500")


def test_a_400_term_flat_sum_is_valid():
    expected = X.copy()
    for _ in range(399):  # numexpr adds left to right, as written
        expected = expected + X
    np.testing.assert_array_equal(evaluate(SUM_400), expected)
    assert Expression(SUM_400)._compiled == " + ".join(["x"] * 400)


def test_a_400_term_sum_also_evaluates_deep_in_a_call_stack():
    """numexpr's compiler recurses twice per level; the limit is raised for it, then restored."""
    limit = sys.getrecursionlimit()
    text = SUM_400 + " + 0.5"  # a text numexpr has not cached

    def nested(n):
        return nested(n - 1) if n else evaluate(text)

    np.testing.assert_array_equal(nested(limit - 200), evaluate(SUM_400) + 0.5)
    assert sys.getrecursionlimit() == limit


def test_nested_minimum_cannot_blow_up_the_text():
    """minimum(a, b) becomes where(a < b, a, b): nesting doubles the text each level."""
    text = "minimum(" * 12 + "x" + ", 0.5)" * 12
    refused(text, "too large", "counting minimum/maximum expanded into where")


@pytest.mark.parametrize(
    "text, part", [("9**9**9", "'9**9**9'"), ("x + 2**2**40", "'2**2**40' in 'x + 2**2**40'")]
)
def test_huge_constant_powers_are_refused_at_once(text, part):
    tracemalloc.start()
    start = time.perf_counter()
    try:
        refused(text, part, "would exceed 1.8e+308 in magnitude")
        elapsed = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert elapsed < 0.5 and peak < 10e6, (elapsed, peak)


def test_negative_base_to_a_fractional_power():
    message = refused("(-8)**(1/3)", "'(-8)**(1/3)'", "complex", "non-integer power")
    assert "ComplexWarning" not in message
    refused("abs((-8)**0.5) + x", "complex")
    # on the grid numexpr gives NaN: refused as not finite, where it happens, without a warning
    refused("(x - 2)**(1/3)", "'(x - 2)**(1/3)' is not finite at x=-1")


def test_boolean_profile_values_are_refused():
    for value in (True, False):
        with pytest.raises(ConfigError, match="not a boolean"):
            Profile(value, ("x",), KEY)


@pytest.mark.parametrize(
    "value",
    [10**400, -(10**5000), float("nan"), float("inf")],
    ids=["10**400", "-10**5000", "nan", "inf"],
)
def test_number_profile_values_must_be_finite(value):
    with pytest.raises(ConfigError, match=f"^{KEY}: must be finite, got "):
        Profile(value, ("x",), KEY)


def test_integer_profile_values_beyond_64_bits_are_floats():
    np.testing.assert_array_equal(Profile(2**64, ("x",), KEY)(x=X), np.full(X.shape, 2.0**64))


@pytest.mark.parametrize(
    "text, reason",
    [
        ("x & 1", "NotImplementedError: couldn't find matching opcode"),
        ("~x", "NotImplementedError"),
        ("x + " + "+".join(str(i) for i in range(1, 300)), "too many distinct numbers"),
    ],
)
def test_numexpr_failures_are_config_errors(text, reason):
    refused(text, "cannot evaluate", reason)


@pytest.mark.parametrize("exc", [MemoryError(), KeyError("x"), TypeError("t"), OverflowError()])
def test_any_numexpr_exception_is_a_config_error(monkeypatch, exc):
    def fail(*args, **kwargs):
        raise exc

    monkeypatch.setattr(profiles.numexpr, "evaluate", fail)
    refused("x + 1", "cannot evaluate 'x + 1' (")


def test_a_complex_result_is_refused_without_a_warning(monkeypatch):
    """Constant parts cannot make one (refused first); should numexpr, it is not cast."""
    monkeypatch.setattr(profiles.numexpr, "evaluate", lambda *a, **k: np.array(1 + 1j))
    refused("x + 1", "'x + 1' has complex values")


def _balanced_sum(n):
    terms = ["x"] * n
    while len(terms) > 1:
        terms = [f"({a}+{b})" for a, b in zip(terms[::2], terms[1::2], strict=True)]
    return terms[0]


def test_the_worst_case_at_the_limits_is_bounded():
    """numexpr's compile time grows as nodes times depth: a 488-deep spine over a 511-node
    sum is about the worst within MAX_NODES and MAX_DEPTH (about 1.5 s on a slow 2-core box,
    paid once: numexpr keeps what it compiled)."""
    text = "-" * 488 + _balanced_sum(256)
    assert profiles._measure(ast.parse(text, mode="eval").body) == (999, 497)
    start = time.perf_counter()
    np.testing.assert_array_equal(evaluate(text), X * 256 * (-1) ** 488)
    assert time.perf_counter() - start < 5.0


def test_non_finite_values_keep_their_message():
    assert refused("log(x - 2)") == f"{KEY}: 'log(x - 2)' is not finite at x=-1"
    refused("x + 1e999", "'x + 1e999' is not finite at x=-1")


def test_existing_messages():
    refused("1 - (x", "cannot parse")
    refused("y + 1", "unknown name 'y'")
    refused("__import__('os').getcwd()", "function call not allowed")
    refused("x.real", "uses Attribute, which is not allowed")
    refused("\x00", "cannot parse")


# --- valid expressions: unchanged text, bitwise the same values -------------------------------

CONFIG_EXPRESSIONS = [
    "1 - 0.5*(x**2 + y**2)/0.25",
    "sin(3*pi*x) + 0.3*sin(7*pi*x + 0.4)",
    "1 - 0.5*(x/0.5)**2",
    "1 - 0.5*r**2/0.25",
    "0.3*sin(2*pi*x)*cos(4*t)",
    "0.5*(1 - exp(-t/0.2))",
    "1 + 0.2*x",
    "2*sin(2*pi*x)*cos(10*t) + x*t",
    "0.5*sin(pi*x)",
    "1 + 0.2*x**2",
    "sin(2*pi*x) + 0.3*sin(4*pi*x + 0.4)",
    "0.5*(1 - exp(-t/0.05)) + 0.1*sin(20*t)",
    "1 + 0.3*x**2 + 0.1*x",
    "1 + 0.5*cos(pi*x/2)",
    "1 - 8*(sqrt((x - 0.5)**2 + (y + 0.5)**2) - 0.7)**2",
    "1 - 3*((x - 0.2)**2 + (y - 0.2)**2)",
    "30*sin(2*pi*x)*cos(pi*y)*cos(20*t)",
    "3*(1 - exp(-t/0.005))",
    "sin(2*pi*x)*(1 - 0.5*(y - 0.375)**2)",
    "1 - 4*((x - 0.45)**2 + (y - 0.4)**2)",
    "0.8 - 2*x**2",
    "minimum(x, 0.5) + maximum(sin(x), -x)",
    "minimum(minimum(x, 0.3), maximum(y, 0.1))",
    "where(x > 0.5, x**2, -x)",
    "(x > 0.2) & (x < 0.6) | ~(y > 0.3)",
    "(x + 1)**-1 + 2**-x - (x + 1)**0.5**2",
    "abs(x - 0.3) % 0.1 + arctan2(x, 1 - y) + log1p(x**2) - expm1(-t)",
    "x * 2**70 + sin(1) * 10**300 / 10**299",
    "True + -(-x) + +y + 1e-5",
]
GRID = {
    "x": np.linspace(-0.3, 1.3, 41),
    "y": np.linspace(1.0, 0.0, 41),
    "r": np.linspace(0.0, 1.0, 41),
    "t": np.float64(0.7),
}


@pytest.mark.parametrize("text", CONFIG_EXPRESSIONS)
def test_valid_expressions_keep_their_text_and_values(text):
    names = ("x", "y", "r", "t")
    assert Expression(text, names)._compiled == reference_text(text)
    new = evaluate(text, names, **GRID)
    np.testing.assert_array_equal(new, reference_values(text, **GRID).astype(np.float64))
    assert new.tobytes() == reference_values(text, **GRID).astype(np.float64).tobytes()


# --- property-based -----------------------------------------------------------------------------

# A grammar of valid-looking expressions, numbers kept small so that the reference evaluation
# (the unguarded code before the issue) stays fast.
_VALID_LEAF = st.one_of(
    st.sampled_from(["x", "t", "pi", "e", "True", "0", "1", "2", "3", "0.5", "1e-3", "1e999"]),
    st.floats(-10, 10, allow_nan=False).map(repr),
)
_VALID_FUNCTIONS = sorted(ALLOWED_FUNCTIONS)


def _valid_extend(inner):
    binary = st.sampled_from(["+", "-", "*", "/", "%", "<", ">=", "==", "&", "|", "and", "or"])
    return st.one_of(
        st.tuples(st.sampled_from(["-", "+", "~", "not "]), inner).map("".join),
        st.tuples(inner, binary, inner).map(lambda p: f"{p[0]} {p[1]} {p[2]}"),
        st.tuples(inner, st.sampled_from(["2", "3", "0.5", "-1", "(-1)"])).map("**".join),
        inner.map("({})".format),
        st.sampled_from(_VALID_FUNCTIONS).flatmap(
            lambda f: st.lists(
                inner, min_size=profiles.FUNCTION_ARITY[f], max_size=profiles.FUNCTION_ARITY[f]
            ).map(lambda args: f"{f}({', '.join(args)})")
        ),
    )


def _translated(text):
    """Whether the text has and/or/not or a comparison chain, which numexpr gets translated."""
    return any(
        isinstance(n, ast.BoolOp | ast.Not) or (isinstance(n, ast.Compare) and len(n.ops) > 1)
        for n in ast.walk(ast.parse(text, mode="eval"))
    )


@settings(max_examples=200, deadline=None, database=None)
@given(st.recursive(_VALID_LEAF, _valid_extend, max_leaves=12))
def test_valid_expressions_evaluate_as_before(text):
    """Whatever evaluated to finite real values before the issue gives the same bits now, from
    the same text unless translated; the only new refusals are the documented constant limits
    (complex values, numbers beyond the float range)."""
    values = {"x": X[:50], "t": np.float64(0.25)}
    try:
        before = reference_values(text, **values)
    except Exception:  # noqa: BLE001 - invalid before (a traceback then), nothing to keep
        event("invalid before")
        return
    if np.iscomplexobj(before):  # cast to float with a ComplexWarning before
        event("complex before, refused now")
        with pytest.raises(ConfigError, match="complex"):
            Profile(text, ("x", "t"), KEY)(**values)
        return
    if not np.all(np.isfinite(before)):
        event("not finite before")
        return
    try:
        now = Profile(text, ("x", "t"), KEY)(**values)
    except ConfigError as exc:
        event("refused now: beyond the float range")
        assert "magnitude" in str(exc), (text, str(exc))
        return
    assert now.tobytes() == before.astype(np.float64).tobytes(), text
    event("same bits")
    if not _translated(text):
        assert Expression(text, ("x", "t"))._compiled == reference_text(text)


# The hostile grammar: numbers (huge, tiny, hex, complex, strings), known and unknown names,
# every Python operator, functions known and unknown with any number of arguments, parentheses,
# deep nesting, long chains, huge exponents and junk characters.
_NUMBERS = st.one_of(
    st.integers(-10, 10).map(str),
    st.integers(0, 10**40).map(str),
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.sampled_from(
        ["1e308", "1e999", "1e-320", "0.0", "0x7fffffffffffffff", "1_000", "1j", "'a'", "...",
         "9**9**9", "2**2**40", "10**400", "(-8)**(1/3)", "(-1)**0.5", "0**-1", "2**-1075"]
    ),
)  # fmt: skip
_NAMES = st.sampled_from(
    ["x", "t", "pi", "e", "y", "z", "foo", "sin", "where", "True", "None", "__import__"]
)
_UNARY = st.sampled_from(["-", "+", "~", "not "])
_BINARY = st.sampled_from(
    ["+", "-", "*", "/", "%", "**", "&", "|", " and ", " or ", "<", "<=", ">", ">=", "==", "!=",
     "//", "<<", "^", "@", ",", " if ", " is ", " in "]
)  # fmt: skip
_FUNCTIONS = st.sampled_from([*sorted(ALLOWED_FUNCTIONS), "exp2", "eval", "x", "pi", "sum"])


# repetition counts around the limits (MAX_DEPTH 500, MAX_NODES 1000, Python's 200 brackets)
_COUNTS = st.one_of(
    st.integers(0, 700), st.sampled_from([199, 200, 201, 399, 400, 498, 499, 500, 501, 650])
)


def _deep(inner):
    """Deep nesting, up to past the limits."""
    prefixes = st.sampled_from(["-", "~", "not ", "(", "sin(", "-(", "minimum(x, "])
    return st.tuples(prefixes, _COUNTS, inner).map(
        lambda p: p[0] * p[1] + p[2] + (")" * p[1] if "(" in p[0] else "")
    )


def _chain(inner):
    """Long chains: flat sums and products, right-nested powers, chained comparisons."""
    links = st.sampled_from(["+x", "*x", "**x", "+1", "-0.5", "<x", " and x>0", "+t*x"])
    return st.tuples(inner, links, _COUNTS).map(lambda p: p[0] + p[1] * p[2])


def _hostile_extend(inner):
    return st.one_of(
        st.tuples(_UNARY, inner).map("".join),
        st.tuples(inner, _BINARY, inner).map("".join),
        inner.map("({})".format),
        st.tuples(_FUNCTIONS, st.lists(inner, max_size=4)).map(
            lambda p: f"{p[0]}({', '.join(p[1])})"
        ),
        _deep(inner),
        _chain(inner),
    )


def _with_junk(pair):
    text, junk, where = pair
    where %= len(text) + 1
    return text[:where] + junk + text[where:]


_HOSTILE = st.recursive(st.one_of(_NUMBERS, _NAMES), _hostile_extend, max_leaves=20)
_EXPRESSIONS = st.one_of(
    _HOSTILE,
    _deep(_HOSTILE),
    _chain(_HOSTILE),
    st.tuples(_HOSTILE, st.text(max_size=4), st.integers(0, 10**6)).map(_with_junk),
    st.text(max_size=40),
)


# the kinds of refusal, for --hypothesis-show-statistics
_KINDS = ("cannot parse", "unknown name", "not allowed", "is a function", "takes", "too long",
          "too deep", "too large", "magnitude", "complex", "division by zero", "not finite",
          "only combine conditions", "cannot evaluate")  # fmt: skip


@settings(
    max_examples=300,
    deadline=None,  # timed below, with the time and memory the promise names
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(_EXPRESSIONS)
def test_fuzz_a_finite_array_or_a_config_error(text):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    start = time.perf_counter()
    try:
        out = evaluate(text, ("x", "t"), t=np.float64(0.5))
    except ConfigError as exc:
        assert exc.key == KEY and str(exc).splitlines() == [str(exc)], repr(str(exc))
        event(next((k for k in _KINDS if k in str(exc)), "refused, other"))
    else:
        assert out.dtype == np.float64 and out.shape == X.shape
        assert np.all(np.isfinite(out))
        event("valid")
    elapsed = time.perf_counter() - start
    grown = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) * 1024
    assert elapsed < 2.0, (text[:80], elapsed)
    assert grown < 200e6, (text[:80], grown)
