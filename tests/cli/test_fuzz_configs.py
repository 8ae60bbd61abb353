"""Property-based fuzz of configs through the command line (Hypothesis), bounded in time.

Configs are generated as dicts (schema-aware: each known key gets a plausible value or junk,
plus unknown keys and wrong types) written with a tiny TOML writer, and sometimes mutated as
text (random junk, deep nesting, huge numbers, NaN/inf, truncation, duplicated lines).  For
``davinci validate CFG`` (in-process through :func:`davinci_fluids.cli.main`, and as a real
process under an address-space limit) and for ``davinci run CFG --out DIR --quiet`` on small
sizes, whatever the input:

- the exit status is 0, or 1 or 2 with exactly one line on stderr; never a traceback, never a
  signal (a negative status: a crash, or a kill for memory), never an exception out of
  ``main``;
- every call ends within its time limit, and a process within its memory limit;
- ``validate`` writes nothing; a ``run`` that exits 2 touched nothing on disk; a ``run`` that
  exits 0 left a complete run (its manifest verifies), one that exits 1 no manifest that lies.

A stricter property is checked apart: ``validate`` of any config answers 0 or 2 (a config is
valid or it is bad input); exit 1, an "internal error", is an exception the validation did not
turn into a message naming the key.

Default example counts keep this module to well under a minute; ``-m slow`` runs many more.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import re
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, event, example, given, settings
from hypothesis import strategies as st

from davinci_fluids.cli import main

pytestmark = pytest.mark.exact

#: a subprocess's limits: wall time, and address space (a kill for memory would show as a
#: negative status or an exit without the one line)
TIMEOUT_S = 60
ADDRESS_SPACE = 3 * 2**30
#: largest sizes the in-process fuzz may generate (it shares pytest's memory); the
#: subprocess fuzz goes far beyond
IN_PROCESS_CELLS = 100_000
IN_PROCESS_DUCT_CELLS = 300


# --- a tiny TOML writer --------------------------------------------------------------------
_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else json.dumps(k)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string (a lone surrogate makes it invalid TOML)
    if isinstance(v, Raw):
        return v.text
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


class Raw:
    """A value written as given (a date, a huge literal)."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return f"Raw({self.text[:40]!r})"


def to_toml(data: dict) -> str:
    """Top-level scalars first, then one ``[table]`` per dict (nested dicts as sub-tables)."""
    lines: list[str] = []

    def table(prefix: list[str], d: dict) -> None:
        scalars = {k: v for k, v in d.items() if not isinstance(v, dict)}
        tables = {k: v for k, v in d.items() if isinstance(v, dict)}
        if prefix:
            lines.append("[" + ".".join(_key(p) for p in prefix) + "]")
        for k, v in scalars.items():
            lines.append(f"{_key(k)} = {_value(v)}")
        for k, v in tables.items():
            table([*prefix, k], v)

    table([], data)
    return "\n".join(lines) + "\n"


# --- strategies ----------------------------------------------------------------------------
NAMES = ["x", "y", "r", "t", "pi", "e", "z", "__import__", "os", "self", "np"]
FUNCTIONS = ["sin", "cos", "exp", "log", "sqrt", "abs", "where", "minimum", "maximum",
             "arctan2", "tanh", "log1p", "eval", "open", "getattr", "unknown"]  # fmt: skip
NUMBER_TEXT = ["0", "1", "2", "0.5", "1e-3", "1e308", "1e999", "10**400", "2**64", "1_000",
               "0x10", "nan", "inf", "-0.0", "5e-324", "1j", "9" * 30]  # fmt: skip
OPERATORS = ["+", "-", "*", "/", "**", "%", "//", "&", "|", "<", "<=", "==", "!=", ">", "^",
             " and ", " or ", " if x else ", "@", "<<"]  # fmt: skip


@st.composite
def expressions(draw, depth=0):
    """Expression text, mostly well-formed in the grammar of profiles, often not."""
    choice = draw(st.integers(0, 12 if depth < 4 else 3))
    if choice <= 1:
        return draw(st.sampled_from(NAMES))
    if choice <= 3:
        return draw(st.sampled_from(NUMBER_TEXT))
    if choice <= 5:
        op = draw(st.sampled_from(OPERATORS))
        return f"({draw(expressions(depth + 1))}{op}{draw(expressions(depth + 1))})"
    if choice <= 7:
        fn = draw(st.sampled_from(FUNCTIONS))
        n = draw(st.integers(0, 3))
        return f"{fn}({', '.join(draw(expressions(depth + 1)) for _ in range(n))})"
    if choice == 8:
        return draw(st.sampled_from(["-", "+", "~", "not "])) + draw(expressions(depth + 1))
    if choice == 9:  # constructs outside the whitelist
        return draw(st.sampled_from([
            "x.real", "x[0]", "(lambda: 1)()", "[i for i in x]", "'a'", "f'{x}'", "x := 1",
            "__import__('os').system('true')", "(1, 2)", "{1: 2}", "...", "x if x else x",
            "*x", "yield x", "await x", "open('/etc/passwd').read()",
        ]))  # fmt: skip
    if choice == 10:  # deep nesting
        n = draw(st.sampled_from([10, 100, 1000, 5000]))
        kind = draw(st.sampled_from(["paren", "unary", "sum", "call", "power"]))
        return {"paren": "(" * n + "x" + ")" * n, "unary": "-" * n + "x",
                "sum": "+".join(["x"] * n), "call": "sin(" * n + "x" + ")" * n,
                "power": "**".join(["x"] * min(n, 200))}[kind]  # fmt: skip
    if choice == 11:
        return draw(st.text(max_size=30))
    return draw(st.text(alphabet="x+-*/()0123456789. et", max_size=30))


def huge_literal(draw) -> Raw:
    digits = draw(st.sampled_from([20, 300, 4000, 4300, 4301, 5000, 10_000]))
    kind = draw(st.sampled_from(["int", "float", "neg", "exp"]))
    text = {"int": "1" * digits, "float": "1" * digits + ".5", "neg": "-" + "9" * digits,
            "exp": "1e" + "9" * min(digits, 400)}[kind]  # fmt: skip
    return Raw(text)


LEAF = st.one_of(
    st.booleans(),
    st.integers(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(),
    st.sampled_from([0, -1, 1, 2, 3, 0.0, -0.0, 1e308, -1e308, 5e-324, 2**63, 2**64 + 1]),
    st.text(max_size=15),
    st.sampled_from([Raw("1979-05-27"), Raw("1979-05-27T07:32:00Z"), Raw("07:32:00")]),
)
JUNK = st.recursive(
    LEAF,
    lambda children: st.one_of(
        st.lists(children, max_size=4), st.dictionaries(st.text(max_size=6), children, max_size=3)
    ),
    max_leaves=8,
)


@st.composite
def junk(draw):
    if draw(st.integers(0, 9)) == 0:
        return huge_literal(draw)
    if draw(st.integers(0, 5)) == 0:
        return draw(expressions())
    return draw(JUNK)


def _maybe(draw, good, p_junk=0.2):
    """A plausible value, or (with probability ``p_junk``) junk."""
    if draw(st.floats(0, 1)) < p_junk:
        return draw(junk())
    return draw(good)


def profile(variables: str):
    """A profile: mostly a number or a sound expression, sometimes random expression text."""
    sound = [f"1 + 0.1*{v}" for v in variables] + ["1", "2 - 0*t" if "t" in variables else "2"]
    return st.one_of(
        st.floats(0.1, 5.0),
        st.sampled_from(sound),
        st.floats(0.1, 5.0),
        st.sampled_from(sound),
        expressions(),
    )


@st.composite
def configs(draw, *, small: bool, p_junk: float = 0.2):
    """A config dict: every table optional, every key a plausible value or junk.

    Half the configs are clean (no junk at all), so that many are valid and reach the
    builders; the others put junk at each key with probability ``p_junk``.  ``small``: sizes
    of a run that takes a few seconds (and of an in-process validate); otherwise sizes may be
    huge (the subprocess fuzz, under its limits).
    """
    kind = draw(st.sampled_from(["channel", "channel", "duct", "pipe"]))
    variables = {"channel": "x", "duct": "xy", "pipe": "r"}[kind]
    if draw(st.booleans()):
        p_junk = 0.0
    cfg: dict = {}

    def maybe(good):
        return _maybe(draw, good, p_junk)

    if draw(st.booleans()):
        cfg["material"] = {k: maybe(g) for k, g in {
            "density": profile(variables), "friction": st.floats(0, 2),
            "normal_stress": profile(variables),
        }.items() if draw(st.booleans())}  # fmt: skip
    if draw(st.booleans()):
        cfg["forcing"] = {k: maybe(g) for k, g in {
            "gravity": st.floats(-10, 10), "body_force": profile(variables + "t"),
        }.items() if draw(st.booleans())}  # fmt: skip
    geometry: dict = {"kind": maybe(st.just(kind))}
    if small:
        n1 = st.integers(3, 200) if kind != "duct" else st.integers(6, 16)
    else:
        n1 = st.one_of(st.integers(3, 400), st.integers(-5, 10**12))
    if kind == "duct":
        shape = draw(st.sampled_from(["rectangle", "disk", "annulus", "mask"]))
        geometry["shape"] = maybe(st.just(shape))
        n = draw(n1)
        if shape != "mask" and (small or draw(st.booleans())):
            geometry["cells"] = maybe(st.just([n, n]))
        if shape in ("disk", "annulus"):
            radius = draw(st.floats(0.1, 2.0))
            geometry["radius"] = maybe(st.just(radius))
            if shape == "annulus":
                geometry["inner_radius"] = maybe(st.floats(0.2, 0.6).map(lambda f: f * radius))
            if draw(st.booleans()):
                geometry["center"] = maybe(st.tuples(st.floats(-1, 1), st.floats(-1, 1)))
        elif shape == "mask":
            geometry["mask"] = maybe(st.sampled_from(MASKS))
        else:
            a = draw(st.floats(-2, 1))
            w = draw(st.floats(0.1, 2))
            if draw(st.booleans()):
                geometry["x"] = maybe(st.just([a, a + w]))
                geometry["y"] = maybe(st.just([a, a + w]))
            if draw(st.booleans()):
                geometry["periodic"] = maybe(st.tuples(st.booleans(), st.booleans()))
    elif kind == "pipe":
        geometry["radius"] = maybe(st.floats(0.1, 2.0))
        if small or draw(st.booleans()):
            geometry["cells"] = maybe(n1)
    else:
        if draw(st.booleans()):
            a = draw(st.floats(-2, 1))
            geometry["x"] = maybe(st.just([a, a + draw(st.floats(0.1, 3))]))
        geometry["cells"] = maybe(n1)
    cfg["geometry"] = geometry
    if draw(st.booleans()):
        types = ["free", "frictional"] + (["periodic"] if kind == "channel" else [])
        wall = {"type": st.sampled_from(types), "friction": st.floats(0, 2),
                "velocity": profile("t")}  # fmt: skip
        if kind == "channel" and draw(st.integers(0, 3)) == 0:
            cfg["walls"] = {side: {k: maybe(g) for k, g in wall.items() if draw(st.booleans())}
                            for side in ("left", "right") if draw(st.booleans())}  # fmt: skip
        else:
            cfg["walls"] = {k: maybe(g) for k, g in wall.items() if draw(st.booleans())}
    if draw(st.booleans()):
        cfg["initial"] = {"velocity": maybe(profile(variables))}
    run: dict = {}
    if small:
        steps = draw(st.integers(1, 60 if kind != "duct" else 4))
        dt = draw(st.sampled_from([1e-3, 2e-3, 5e-3]))
        run["t_end"] = maybe(st.just(steps * dt))
        run["dt"] = maybe(st.just(dt))
        run["snapshots"] = maybe(st.one_of(st.integers(2, 6), st.just([0.0, steps * dt])))
    else:
        for k, g in {"t_end": st.floats(1e-6, 10), "dt": st.floats(1e-7, 1),
                     "snapshots": st.one_of(st.integers(-2, 10**9),
                                            st.lists(st.floats(0, 1), max_size=8))}.items():  # fmt: skip
            if draw(st.booleans()):
                run[k] = maybe(g)
    extras = {"checkpoint_every": st.integers(1, 50)}
    if kind == "channel":
        extras["method"] = st.sampled_from(["grid", "fronts"])
    if kind == "duct":
        extras["tolerance"] = st.sampled_from([1e-8, 1e-6, 1e-13, 1e-14])
        extras["max_iter"] = st.integers(1, 10**6)
    for k, g in extras.items():
        if draw(st.integers(0, 3)) == 0:
            run[k] = maybe(g)
    cfg["run"] = run
    if draw(st.booleans()) or small:
        cfg["output"] = {"figures": maybe(st.just(False) if small else st.booleans())}
    # unknown keys and tables, deep tables
    if p_junk:
        for _ in range(draw(st.integers(0, 2) if draw(st.integers(0, 3)) == 0 else st.just(0))):
            where = draw(st.sampled_from([None, *cfg]))
            target = cfg if where is None else cfg[where]
            if isinstance(target, dict):
                target[draw(st.text(min_size=1, max_size=8))] = draw(junk())
        if draw(st.integers(0, 15)) == 0:
            deep: dict = {"v": 1}
            for _ in range(draw(st.sampled_from([5, 50, 500]))):
                deep = {"d": deep}
            cfg[draw(st.sampled_from(["material", "run", "zzz"]))] = deep
    return cfg


#: mask files written next to every generated config (valid, broken, and dangerous ones)
MASKS = ["mask.npy", "mask.png", "broken.npy", "pickled.npy", "missing.npy", "", ".", "/",
         "mask.txt", "../mask.npy", "empty.npy", "allfalse.npy", "huge_header.npy"]  # fmt: skip


def write_masks(d: Path) -> None:
    m = np.zeros((12, 12), bool)
    m[2:10, 2:10] = True
    np.save(d / "mask.npy", m)
    np.save(d / "allfalse.npy", np.zeros((8, 8), bool))
    np.save(d / "empty.npy", np.zeros((0, 0), bool))
    import matplotlib.image

    matplotlib.image.imsave(d / "mask.png", m.astype(float), cmap="gray")
    (d / "broken.npy").write_bytes(b"\x93NUMPY\x01\x00garbage")
    (d / "mask.txt").write_text("1 1\n1 1\n")
    with open(d / "pickled.npy", "wb") as fh:
        np.save(fh, np.array([MakesAFile(str(d / "PWNED"))], dtype=object), allow_pickle=True)
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": "|b1", "fortran_order": False, "shape": (100_000, 100_000)}
    )
    (d / "huge_header.npy").write_bytes(buf.getvalue())


class MakesAFile:
    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        import builtins

        return (builtins.open, (self.path, "w"))


@st.composite
def config_texts(draw, *, small: bool):
    """TOML text of a generated config, sometimes mutated as text."""
    text = to_toml(draw(configs(small=small)))
    how = draw(st.integers(0, 11))
    if how == 0:  # junk inserted somewhere
        i = draw(st.integers(0, len(text)))
        text = text[:i] + draw(st.text(max_size=20)) + text[i:]
    elif how == 1:  # truncated
        text = text[: draw(st.integers(0, len(text)))]
    elif how == 2:  # a line duplicated (a duplicate key or table)
        lines = text.splitlines()
        i = draw(st.integers(0, len(lines) - 1))
        lines.insert(i, lines[i])
        text = "\n".join(lines) + "\n"
    elif how == 3:  # deep nesting in TOML itself
        n = draw(st.sampled_from([100, 1000, 100_000]))
        nest = draw(st.sampled_from(["[" * n + "]" * n, "{a = " * n + "1" + "}" * n]))
        text += f"\n[zzz]\nq = {nest}\n"
    elif how == 4:  # a value replaced by a huge literal, NaN, inf or a wrong type
        lines = text.splitlines()
        assignments = [i for i, line in enumerate(lines) if " = " in line]
        if assignments:
            i = draw(st.sampled_from(assignments))
            key = lines[i].split(" = ")[0]
            value = draw(st.sampled_from(["nan", "-inf", "inf", "true", '"1"', "[]", "{}",
                                          "1979-05-27", "1" * 5000, "1e400", '"' + "x" * 100_000 + '"',
                                          "0x7fffffffffffffff", "-0"]))  # fmt: skip
            lines[i] = f"{key} = {value}"
            text = "\n".join(lines) + "\n"
    elif how == 5:  # random bytes as text
        text = draw(st.text(max_size=200))
    return text


# --- running -------------------------------------------------------------------------------
def _limits():
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))


def davinci_process(*args, cwd) -> subprocess.CompletedProcess:
    res = subprocess.run(
        [sys.executable, "-m", "davinci_fluids", *map(str, args)], capture_output=True,
        text=True, cwd=cwd, timeout=TIMEOUT_S, preexec_fn=_limits,
    )  # fmt: skip
    return res


def check_answer(rc: int, err: str, what: str) -> None:
    """The promise of every command: 0, or 1/2 with exactly one line; never a traceback."""
    assert "Traceback" not in err, f"{what}: traceback\n{err}"
    assert rc >= 0, f"{what}: killed by signal {-rc} (a crash, or out of memory)\n{err}"
    assert rc in (0, 1, 2), f"{what}: exit {rc}\n{err}"
    if rc != 0:
        # line breaks as a terminal or a log makes them (not str.splitlines' other separators)
        lines = re.split(r"\r\n|\r|\n", err.strip())
        assert len(lines) == 1, f"{what}: exit {rc} with {len(lines)} lines on stderr\n{err}"
        assert lines[0].startswith("davinci: "), lines[0]


def listing(d: Path) -> dict[str, tuple]:
    return {
        str(p.relative_to(d)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in sorted(d.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    write_masks(d)
    return d


def _bounded(text: str) -> bool:
    """The in-process fuzz shares pytest's memory: keep its sizes small."""
    import tomllib

    if "huge_header" in text:  # a mask that claims 10^10 cells: for the processes only
        return False
    try:
        data = tomllib.loads(text)
    except Exception:  # noqa: BLE001 - not TOML: small
        return True
    geometry = data.get("geometry") if isinstance(data, dict) else None
    run = data.get("run") if isinstance(data, dict) else None
    cells = geometry.get("cells") if isinstance(geometry, dict) else None
    snaps = run.get("snapshots") if isinstance(run, dict) else None

    def small(v, limit):
        if isinstance(v, bool) or not isinstance(v, int | float):
            return True
        if isinstance(v, int):
            return abs(v) <= limit
        return not math.isfinite(v) or abs(v) <= limit

    values = cells if isinstance(cells, list) else [cells]
    return all(small(v, IN_PROCESS_DUCT_CELLS if isinstance(cells, list) else IN_PROCESS_CELLS)
               for v in values) and small(snaps, 10_000)  # fmt: skip


def validate_in_process(workdir: Path, capsys, text: str, monkeypatch) -> tuple[int, str]:
    cfg = workdir / "case.toml"
    cfg.write_text(text, encoding="utf-8", errors="surrogatepass")
    before = listing(workdir)
    monkeypatch.chdir(workdir)
    capsys.readouterr()
    try:
        rc = main(["validate", str(cfg)])
    except BaseException as exc:  # noqa: BLE001 - the property: nothing escapes main
        pytest.fail(f"{type(exc).__name__} escaped main: {exc}\n--- config:\n{text[:2000]}")
    captured = capsys.readouterr()
    after = listing(workdir)
    assert after == before, f"validate wrote files: {set(after) ^ set(before)}"
    assert not (workdir / "PWNED").exists(), "a pickled mask was loaded"
    return rc, captured.err


NO_SHRINK = [Phase.explicit, Phase.reuse, Phase.generate]
SUPPRESS = [HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
            HealthCheck.data_too_large, HealthCheck.filter_too_much]  # fmt: skip


def _in_process_property(workdir, capsys, monkeypatch, text):
    assume(_bounded(text))
    rc, err = validate_in_process(workdir, capsys, text, monkeypatch)
    event(f"exit {rc}")
    check_answer(rc, err, f"validate (in-process) of:\n{text[:2000]}")
    if rc == 0:
        assert err == "", err


@settings(max_examples=300, deadline=None, database=None, derandomize=True,
          suppress_health_check=SUPPRESS)  # fmt: skip
@given(text=config_texts(small=True))
def test_validate_in_process(workdir, capsys, monkeypatch, text):
    _in_process_property(workdir, capsys, monkeypatch, text)


@pytest.mark.slow
@settings(max_examples=4000, deadline=None, database=None, suppress_health_check=SUPPRESS)
@given(text=config_texts(small=True))
def test_validate_in_process_many(workdir, capsys, monkeypatch, text):
    _in_process_property(workdir, capsys, monkeypatch, text)


def _strict_property(workdir, capsys, monkeypatch, text):
    assume(_bounded(text))
    rc, err = validate_in_process(workdir, capsys, text, monkeypatch)
    check_answer(rc, err, "validate")
    assert rc in (0, 2), f"validate answered exit {rc}: {err.strip()}\n--- config:\n{text[:2000]}"


# no shrinking by default (it costs minutes on these texts); the slow variant shrinks
@settings(max_examples=300, deadline=None, database=None, derandomize=True,
          suppress_health_check=SUPPRESS, phases=NO_SHRINK)  # fmt: skip
@given(text=config_texts(small=True))
def test_validate_is_valid_or_bad_input(workdir, capsys, monkeypatch, text):
    """``validate`` answers 0 (valid) or 2 (bad input, naming the key); exit 1 is an internal
    error: an exception that the validation did not turn into a message."""
    _strict_property(workdir, capsys, monkeypatch, text)


@pytest.mark.slow
@settings(max_examples=3000, deadline=None, database=None, suppress_health_check=SUPPRESS)
@given(text=config_texts(small=True))
def test_validate_is_valid_or_bad_input_many(workdir, capsys, monkeypatch, text):
    _strict_property(workdir, capsys, monkeypatch, text)


#: what the fuzz found, as plain cases: each config must be refused as bad input, naming the key
FOUND = {
    "division by zero in an expression": ('[initial]\nvelocity = "1/0"\n', "initial.velocity"),
    "integer overflow in an expression": ('[initial]\nvelocity = "10**400"\n', "initial.velocity"),
    "bitwise not of a float": ('[initial]\nvelocity = "~x"\n', "initial.velocity"),
    "python boolean operator": ('[initial]\nvelocity = "x and x"\n', "initial.velocity"),
    "where with two arguments": ('[initial]\nvelocity = "where(x > 0, 1)"\n', "initial.velocity"),
    "sqrt without argument": ('[material]\ndensity = "sqrt()"\n', "material.density"),
    "arctan2 with one argument": ('[initial]\nvelocity = "arctan2(x)"\n', "initial.velocity"),
    "deeply nested unary minus": ('[initial]\nvelocity = "' + "-" * 5000 + 'x"\n', "initial.velocity"),
    "a long sum": ('[initial]\nvelocity = "' + "+".join(["x"] * 3000) + '"\n', "initial.velocity"),
    "invert in a body force": ('[forcing]\nbody_force = "~t"\n', "forcing.body_force"),
    # a literal TOML itself cannot read is the file's fault (CONFIG), one Python reads the key's
    "a 5000-digit integer": ("[geometry]\ncells = " + "1" * 5000 + "\n", "CONFIG"),
    "a 4000-digit integer": ("[geometry]\ncells = " + "1" * 4000 + "\n", "geometry.cells"),
}  # fmt: skip


@pytest.mark.parametrize("case", FOUND)
def test_found_configs_are_bad_input(tmp_path, capsys, case):
    text, key = FOUND[case]
    cfg = tmp_path / "case.toml"
    cfg.write_text(text)
    rc = main(["validate", str(cfg)])
    err = capsys.readouterr().err
    check_answer(rc, err, case)
    assert rc == 2, err
    assert key in err, err


#: keys and paths with line breaks: a message that quotes them raw is more than one line
CONTROL = {
    "newline in an unknown top-level key": '"a\\nb" = 1\n',
    "carriage return in an unknown key": '[material]\n"dens\\rity" = 1\n',
    "newline in an unknown table": '["run\\nx"]\nq = 1\n',
    "newline in a wall key": '[walls.left]\n"ty\\npe" = 1\n',
}


@pytest.mark.parametrize("case", CONTROL)
def test_control_characters_in_keys_stay_on_one_line(tmp_path, capsys, case):
    cfg = tmp_path / "case.toml"
    cfg.write_text(CONTROL[case])
    rc = main(["validate", str(cfg)])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and "\r" not in err, repr(err)


def test_a_config_path_with_a_newline_stays_on_one_line(tmp_path, capsys):
    rc = main(["validate", str(tmp_path / "no\nsuch.toml")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1, repr(err)


#: plausible small runs the fuzz found failing (exit 1): each must complete
FOUND_RUNS = {
    # the paraboloid on a small disk, free wall, no gravity: once the section is one plug the
    # step's relative gap stays at 1.0 ("stagnates"), at the default tolerance
    "small disk, four steps": """
[geometry]
kind = "duct"
shape = "disk"
radius = 0.2
cells = [16, 16]
[run]
t_end = 0.002
dt = 0.0005
snapshots = 2
[output]
figures = false
""",
}


@pytest.mark.parametrize("case", FOUND_RUNS)
def test_found_runs_complete(tmp_path, capsys, case):
    cfg = tmp_path / "case.toml"
    cfg.write_text(FOUND_RUNS[case])
    rc = main(["run", str(cfg), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    check_answer(rc, err, case)
    assert rc == 0, err


# --- as processes --------------------------------------------------------------------------
def _validate_process(workdir, text):
    d = workdir / f"p{hashlib.sha256(text.encode('utf-8', 'surrogatepass')).hexdigest()[:12]}"
    d.mkdir(exist_ok=True)
    write_masks(d)
    cfg = d / "case.toml"
    cfg.write_text(text, encoding="utf-8", errors="surrogatepass")
    before = listing(d)
    try:
        res = davinci_process("validate", cfg, cwd=d)
    except subprocess.TimeoutExpired:
        pytest.fail(f"validate took more than {TIMEOUT_S} s on:\n{text[:2000]}")
    event(f"exit {res.returncode}")
    check_answer(res.returncode, res.stderr, f"validate (process) of:\n{text[:2000]}")
    assert listing(d) == before, "validate wrote files"
    assert not (d / "PWNED").exists()


@settings(max_examples=5, deadline=None, database=None, derandomize=True,
          suppress_health_check=SUPPRESS)  # fmt: skip
@given(text=config_texts(small=False))
def test_validate_process_huge_sizes(workdir, text):
    """Sizes far beyond the machine's (cells 10¹², 10⁹ snapshots): refused in one line within
    the time and address-space limits, never a crash or a kill."""
    _validate_process(workdir, text)


@pytest.mark.slow
@settings(max_examples=80, deadline=None, database=None, suppress_health_check=SUPPRESS)
@given(text=config_texts(small=False))
def test_validate_process_huge_sizes_many(workdir, text):
    _validate_process(workdir, text)


def _manifest_verifies(out: Path) -> tuple[str, list[str]]:
    data = json.loads((out / "manifest.json").read_text())
    bad = [
        name
        for name, digest in data["files"].items()
        if not (out / name).is_file()
        or hashlib.sha256((out / name).read_bytes()).hexdigest() != digest
    ]
    return data["status"], bad


def _check_run(out: Path, rc: int, err: str, text: str) -> None:
    """What a run left, by its exit status."""
    if rc == 2:
        assert not out.exists(), f"bad input touched the disk: {sorted(os.listdir(out))}"
    elif rc == 0:
        lines = err.strip().splitlines()
        assert lines == [] or (len(lines) == 1 and "warning" in lines[0]), err
        status, bad = _manifest_verifies(out)
        assert status == "complete" and bad == [], (status, bad)
        assert not (out / "checkpoint.npz").exists()
    elif (out / "manifest.json").exists():
        status, bad = _manifest_verifies(out)
        assert status == "failed" and bad == [], (status, bad, err)


def _case_dir(workdir: Path, prefix: str, text: str) -> Path:
    d = (
        workdir
        / f"{prefix}{hashlib.sha256(text.encode('utf-8', 'surrogatepass')).hexdigest()[:12]}"
    )
    d.mkdir(exist_ok=True)
    write_masks(d)
    (d / "case.toml").write_text(text, encoding="utf-8", errors="surrogatepass")
    return d


def _run_process(workdir, cfg_dict):
    text = to_toml(cfg_dict)
    d = _case_dir(workdir, "r", text)
    out = d / "out"
    if out.exists():  # the same example drawn again (shrinking replays examples)
        import shutil

        shutil.rmtree(out)
    try:
        res = davinci_process("run", d / "case.toml", "--out", out, "--quiet", cwd=d)
    except subprocess.TimeoutExpired:
        pytest.fail(f"a small run took more than {TIMEOUT_S} s:\n{text}")
    event(f"exit {res.returncode}")
    check_answer(res.returncode, res.stderr, f"run of:\n{text}")
    _check_run(out, res.returncode, res.stderr, text)
    assert not (d / "PWNED").exists()


#: valid small configs of each kind, so that every default run of the fuzz runs some
VALID_SMALL = [
    {"geometry": {"kind": "channel", "cells": 50}, "run": {"t_end": 0.02, "dt": 1e-3},
     "output": {"figures": False}},
    {"geometry": {"kind": "duct", "shape": "disk", "radius": 0.7, "cells": [10, 10]},
     "walls": {"type": "frictional", "friction": 0.5}, "forcing": {"gravity": 9.81},
     "run": {"t_end": 0.003, "dt": 1e-3, "snapshots": 3}, "output": {"figures": False}},
    {"geometry": {"kind": "pipe", "radius": 1.0, "cells": 40}, "run": {"t_end": 0.01},
     "output": {"figures": True}},
    {"geometry": {"kind": "channel", "cells": 30}, "run": {"method": "fronts", "t_end": 0.05},
     "output": {"figures": False}},
]  # fmt: skip


def _with_examples(test):
    for cfg in VALID_SMALL:
        test = example(cfg=cfg)(test)
    return test


@settings(max_examples=3, deadline=None, database=None, derandomize=True,
          suppress_health_check=SUPPRESS)  # fmt: skip
@given(cfg=configs(small=True, p_junk=0.1))
@_with_examples
def test_run_small_configs(workdir, cfg):
    """``davinci run`` as a process on small configs (a few seconds each when valid)."""
    _run_process(workdir, cfg)


@pytest.mark.slow
@settings(max_examples=40, deadline=None, database=None, suppress_health_check=SUPPRESS)
@given(cfg=configs(small=True, p_junk=0.1))
def test_run_small_configs_many(workdir, cfg):
    _run_process(workdir, cfg)


def _run_in_process(workdir, capsys, monkeypatch, cfg_dict):
    text = to_toml(cfg_dict)
    assume(_bounded(text))
    d = _case_dir(workdir, "i", text)
    out = d / "out"
    if out.exists():  # the same example drawn again
        import shutil

        shutil.rmtree(out)
    monkeypatch.chdir(d)
    capsys.readouterr()
    try:
        rc = main(["run", str(d / "case.toml"), "--out", str(out), "--quiet"])
    except BaseException as exc:  # noqa: BLE001 - the property: nothing escapes main
        pytest.fail(f"{type(exc).__name__} escaped main: {exc}\n--- config:\n{text}")
    err = capsys.readouterr().err
    event(f"exit {rc}")
    check_answer(rc, err, f"run (in-process) of:\n{text}")
    _check_run(out, rc, err, text)
    assert not (d / "PWNED").exists()


@settings(max_examples=25, deadline=None, database=None, derandomize=True,
          suppress_health_check=SUPPRESS)  # fmt: skip
@given(cfg=configs(small=True, p_junk=0.1))
def test_run_in_process(workdir, capsys, monkeypatch, cfg):
    """``davinci run`` in-process (no start-up cost: many more runs in the time)."""
    _run_in_process(workdir, capsys, monkeypatch, cfg)


@pytest.mark.slow
@settings(max_examples=400, deadline=None, database=None, suppress_health_check=SUPPRESS)
@given(cfg=configs(small=True, p_junk=0.1))
def test_run_in_process_many(workdir, capsys, monkeypatch, cfg):
    _run_in_process(workdir, capsys, monkeypatch, cfg)
