#!/usr/bin/env python
"""Benchmark of the exact 1D weighted TV prox ``davinci_fluids.prox.tv1d`` against peers.

Problem solved by every row (unit masses unless the row says otherwise)::

    u = argmin_u  1/2 sum_i m_i (u_i - w_i)^2  +  sum_f lam_f |u_{f+1} - u_f|

Everything runs in ONE process, on the same arrays, so the timings are comparable:

* ours      ``tv1d(w, lam)`` (scalar lam), ``tv1d(w, lam_f)`` (face weights),
            ``tv1d(w, lam_f, mass)`` (mass and face weights: no peer solves that problem).
* exact     prox-tv ``tv1_1d(w, lam)`` (default method, hybrid taut string) and
            ``tv1w_1d(w, lam_f)``; TVDCondat2013 ``tvd_2017(w, lam)`` (unit weights only).
* iterative scikit-image ``denoise_tv_chambolle(w, weight=lam)``: in 1D its fixed point is
            exactly the prox above with lam = weight (its docstring's "weight = 1/lambda"
            refers to another parametrisation; see benchmarks/README.md).  Defaults
            (eps=2e-4, max_num_iter=200).
            PyProximal ``TV(dims=(N,), sigma=lam).prox(w, tau=1)``: prox of tau*sigma*TV,
            so sigma*tau = lam.  Defaults (niter=10, rtol=1e-4).
            Tight variants (skimage eps=1e-8, max_num_iter=2000; PyProximal niter=200,
            rtol=1e-12) show how far more iterations get.  Neither supports per-face
            weights (PyProximal's ``wx`` is only applied to its initial dual, so it is not
            a weighted TV) nor masses.

Columns: median wall time of warm calls (numba compiled beforehand), that time divided by
``numpy.cumsum`` of the same array measured in the same run, and the max abs error against
the exact solution (ours; ours itself is compared with prox-tv where both solve the same
problem).  A KKT certificate (dual from a cumulative sum) of ours is printed as well.

Usage (see benchmarks/README.md)::

    benchmarks/.venv-peers/bin/python benchmarks/bench_prox1d.py          # writes RESULTS.md
    benchmarks/.venv-peers/bin/python benchmarks/bench_prox1d.py --quick  # 1e4,1e5, no write
"""

from __future__ import annotations

import argparse
import datetime as _dt
import gc
import importlib.metadata as md
import os
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from _common import cpu_snapshot, finish, optional_import, other_load

SECTION = "## 1D proximal operator (tv1d)"
HERE = Path(__file__).resolve().parent
RESULTS = HERE / "RESULTS.md"
EPS = np.finfo(float).eps

# ---------------------------------------------------------------- solvers (import lazily)

try:
    from davinci_fluids.prox import tv1d  # type: ignore
except Exception as exc:  # noqa: BLE001 - the harness runs without ours (development)
    tv1d = None
    _OURS_ERR = repr(exc)
ptv = optional_import("prox_tv")
tvdc = optional_import("TVDCondat2013")
denoise_tv_chambolle = optional_import("skimage.restoration", "denoise_tv_chambolle")
pyproximal = optional_import("pyproximal")


# ---------------------------------------------------------------- data sets


@dataclass
class Case:
    """One problem instance: data w, face weights lam (scalar or N-1), masses (or None)."""

    w: np.ndarray
    lam: float | np.ndarray
    mass: np.ndarray | None = None


@dataclass
class Dataset:
    key: str
    title: str
    describe: str
    make: Callable[[int], dict[str, Case]]  # weights kind -> Case


def _face_mod(n: int) -> np.ndarray:
    xf = np.arange(1, n) / n  # face positions in [0, 1]
    return 1.0 + 0.5 * np.cos(5.0 * np.pi * xf)


def _mass_mod(n: int) -> np.ndarray:
    x = (np.arange(n) + 0.5) / n
    return 1.0 + 0.5 * np.sin(2.0 * np.pi * x)  # a graded mesh, mean cell mass ~1


def make_noisy(n: int) -> dict[str, Case]:
    rng = np.random.default_rng(20240601)
    levels = rng.uniform(-1.0, 1.0, 10)
    x = (np.arange(n) + 0.5) / n
    w = levels[np.minimum((x * 10).astype(int), 9)] + 0.2 * rng.standard_normal(n)
    lam = 1.0
    return {
        "unit": Case(w, lam),
        "face": Case(w, lam * _face_mod(n)),
        "mass+face": Case(w, lam * _face_mod(n), _mass_mod(n)),
    }


def make_smooth(n: int) -> dict[str, Case]:
    x = (np.arange(n) + 0.5) / n
    w = np.sin(3.0 * np.pi * x) + 0.3 * np.sin(11.0 * np.pi * x)
    lam = 0.01 * n  # N-independent physics: about 2/3 of the cells end up in 9 plugs
    return {
        "unit": Case(w, lam),
        "face": Case(w, lam * _face_mod(n)),
        "mass+face": Case(w, lam * _face_mod(n), _mass_mod(n)),
    }


# The paper's parabola v0 = U - alpha (x/x0)^2 on [-x0, x0], one implicit step of size dt:
# cell masses rho*h, face weights dt*gamma*sigma_xx.  lam_phys is chosen so that the central
# plug has half-width l_p = x0/2 ((PlugPosition): l_p^3 = 3 lam x0^2 / (2 rho alpha)).
PARA_LP = 0.5
PARA_LAM = 2.0 * PARA_LP**3 / 3.0


def make_parabola(n: int) -> dict[str, Case]:
    h = 2.0 / n
    x = -1.0 + (np.arange(n) + 0.5) * h
    w = 1.0 - x**2
    return {
        # identical minimiser: divide the objective by h
        "unit": Case(w, PARA_LAM / h),
        "mass": Case(w, PARA_LAM, np.full(n, h)),
    }


DATASETS = [
    Dataset(
        "noisy",
        "(a) noisy: piecewise constant + noise",
        "10 random levels in [-1, 1] on equal pieces + N(0, 0.2^2) noise; lam = 1 "
        "(face weights: lam·(1 + 0.5 cos 5πx_f); masses 1 + 0.5 sin 2πx_i)",
        make_noisy,
    ),
    Dataset(
        "smooth",
        "(b) smooth, large plugs",
        "w = sin 3πx + 0.3 sin 11πx, x = (i+1/2)/N; lam = 0.01 N (about 2/3 of the cells "
        "in 9 plugs, rest strictly monotone; same face/mass modulations as (a))",
        make_smooth,
    ),
    Dataset(
        "parabola",
        "(b') one implicit step of the paper's parabola",
        "w = 1 − x², x ∈ [−1, 1], h = 2/N; mass h and lam = 2 l_p³/3 with l_p = 1/2 "
        "(central plug of half-width 1/2 plus two end plugs); unit row: lam/h",
        make_parabola,
    ),
]


# ---------------------------------------------------------------- methods


@dataclass
class Method:
    name: str
    kind: str  # "ours" | "exact" | "iterative"
    weights: tuple[str, ...]  # which weight kinds it solves
    run: Callable[[Case], np.ndarray] | None
    jit: bool = False
    # cost exponent used to predict the next size (skip if predicted > --max-call-s); exact
    # peers are taken as worst-case quadratic since several are O(N^2) on smooth data.
    exponent: float = 2.0
    note: str = ""


def _ours(c: Case) -> np.ndarray:
    return tv1d(c.w, c.lam, c.mass)


def _ptv(c: Case) -> np.ndarray:
    if np.ndim(c.lam) == 0:
        return ptv.tv1_1d(c.w, c.lam)
    return ptv.tv1w_1d(c.w, c.lam)


def _tvd2017(c: Case) -> np.ndarray:
    return tvdc.tvd_2017(c.w, float(c.lam))


def _skimage(**kw) -> Callable[[Case], np.ndarray]:
    def run(c: Case) -> np.ndarray:
        return denoise_tv_chambolle(c.w, weight=float(c.lam), **kw)

    return run


def _pyprox(**kw) -> Callable[[Case], np.ndarray]:
    def run(c: Case) -> np.ndarray:
        op = pyproximal.TV(dims=(c.w.size,), sigma=float(c.lam), **kw)
        return op.prox(c.w, 1.0)

    return run


def methods() -> list[Method]:
    return [
        Method(
            "ours tv1d",
            "ours",
            ("unit", "face", "mass+face", "mass"),
            _ours if tv1d else None,
            jit=True,
            exponent=1.0,
        ),
        Method("prox-tv tv1_1d / tv1w_1d", "exact", ("unit", "face"), _ptv if ptv else None),
        Method("TVDCondat2013 tvd_2017", "exact", ("unit",), _tvd2017 if tvdc else None),
        Method(
            "skimage denoise_tv_chambolle (defaults)",
            "iterative",
            ("unit",),
            _skimage() if denoise_tv_chambolle else None,
            exponent=1.0,
        ),
        Method(
            "skimage denoise_tv_chambolle (eps=1e-8, 2000 it)",
            "iterative",
            ("unit",),
            _skimage(eps=1e-8, max_num_iter=2000) if denoise_tv_chambolle else None,
            exponent=1.0,
        ),
        Method(
            "pyproximal TV (defaults: niter=10)",
            "iterative",
            ("unit",),
            _pyprox() if pyproximal else None,
            exponent=1.0,
        ),
        Method(
            "pyproximal TV (niter=200, rtol=1e-12)",
            "iterative",
            ("unit",),
            _pyprox(niter=200, rtol=1e-12) if pyproximal else None,
            exponent=1.0,
        ),
    ]


# ---------------------------------------------------------------- measurement


def timed(fn: Callable[[], object], reps: int) -> list[float]:
    out = []
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for _ in range(reps):
            t0 = time.perf_counter()
            fn()
            out.append(time.perf_counter() - t0)
    finally:
        if gc_was:
            gc.enable()
    return out


def max_reps(n: int) -> int:
    return {10**4: 41, 10**5: 15, 10**6: 7}.get(n, 7)


def kkt_residual(c: Case, u: np.ndarray) -> float:
    """Optimality certificate, relative to max lam.

    Stationarity gives the face duals s_f = sum_{i<=f} m_i (u_i - w_i); optimality is
    |s_f| <= lam_f, s_f = lam_f sign(u_{f+1} - u_f) on faces that jump, and s_{N-1} = 0.
    """
    # extended precision, so that the certificate's own cumsum round-off (~N eps) is not
    # mistaken for the solver's
    ld = np.longdouble
    m = ld(1.0) if c.mass is None else c.mass.astype(ld)
    s = np.cumsum(m * (u.astype(ld) - c.w.astype(ld)))
    lam = np.broadcast_to(np.asarray(c.lam, dtype=float), (u.size - 1,))
    sf, closure = s[:-1], s[-1]
    jump = np.diff(u)
    tol = 64 * EPS * (np.max(np.abs(u)) + 1.0)
    moving = np.abs(jump) > tol
    viol = np.maximum(np.abs(sf) - lam, 0.0).astype(float)
    comp = np.where(moving, np.abs(sf - lam * np.sign(jump)), 0.0).astype(float)
    scale = max(float(np.max(lam)), 1e-300)
    return float(max(viol.max(initial=0.0), comp.max(initial=0.0), float(abs(closure))) / scale)


@dataclass
class Cell:
    t: float | None = None  # median seconds
    reps: int = 0
    err: float | None = None  # max abs error vs exact
    note: str = ""


@dataclass
class Row:
    dataset: str
    weights: str
    method: str
    kind: str
    cells: dict[int, Cell] = field(default_factory=dict)


def bench(sizes: list[int], max_call_s: float, budget_s: float, log=print):
    rows: dict[tuple[str, str, str], Row] = {}
    cums: dict[tuple[str, int], float] = {}
    kkts: dict[tuple[str, str, int], float] = {}
    cross: dict[tuple[str, str, int], float] = {}
    meths = methods()
    for ds in DATASETS:
        for n in sizes:
            cases = ds.make(n)
            w = cases["unit"].w
            cs = timed(lambda w=w: np.cumsum(w), max_reps(n) * 3)
            log(f"[{ds.key} N={fmt_n(n)}] cumsum {np.median(cs) * 1e3:.3f} ms")
            for wk, case in cases.items():
                # reference: ours if present, else prox-tv where it solves the problem
                ref = None
                results: dict[str, np.ndarray] = {}
                for m in meths:
                    if wk not in m.weights:
                        continue
                    row = rows.setdefault((ds.key, wk, m.name), Row(ds.key, wk, m.name, m.kind))
                    cell = Cell()
                    row.cells[n] = cell
                    if m.run is None:
                        cell.note = "not installed"
                        continue
                    prev = [k for k in sorted(row.cells) if k < n and row.cells[k].t is not None]
                    if prev:
                        pn = prev[-1]
                        predicted = row.cells[pn].t * (n / pn) ** m.exponent
                        if predicted > max_call_s:
                            cell.note = f"skipped (~{predicted:.0f} s predicted)"
                            log(f"  {wk:9s} {m.name:50s} {cell.note}")
                            continue
                    run = m.run
                    if m.jit:  # compile on a small instance of the same types, then warm up
                        small = ds.make(64)[wk]
                        run(small)
                    t0 = time.perf_counter()
                    u = np.asarray(run(case), dtype=float)
                    t_first = time.perf_counter() - t0
                    results[m.name] = u
                    if t_first > budget_s:
                        ts = [t_first]  # slow: the first call is the measurement
                    else:
                        reps = int(min(max_reps(n), max(3, budget_s / max(t_first, 1e-9))))
                        if t_first * reps > budget_s:
                            reps = max(1, int(budget_s / t_first))
                        ts = timed(lambda run=run, case=case: run(case), reps)
                    cell.t = float(np.median(ts))
                    cell.reps = len(ts)
                    log(f"  {wk:9s} {m.name:50s} {cell.t * 1e3:10.3f} ms  x{len(ts)}")
                # errors
                ours = results.get("ours tv1d")
                exact_peer = results.get("prox-tv tv1_1d / tv1w_1d")
                ref = ours if ours is not None else exact_peer
                for name, u in results.items():
                    cell = rows[(ds.key, wk, name)].cells[n]
                    if name == "ours tv1d":
                        if exact_peer is not None:
                            cell.err = float(np.max(np.abs(u - exact_peer)))
                        elif wk == "mass" and ptv is not None:
                            # constant mass h: same minimiser as unit mass with lam/h
                            cell.err = float(np.max(np.abs(u - results_unit_ref(cases, wk))))
                        kkts[(ds.key, wk, n)] = kkt_residual(case, u)
                    elif ref is not None:
                        cell.err = float(np.max(np.abs(u - ref)))
                # round-off floor: how far two independent exact peers are apart
                tvd = results.get("TVDCondat2013 tvd_2017")
                if exact_peer is not None and tvd is not None:
                    cross[(ds.key, wk, n)] = float(np.max(np.abs(exact_peer - tvd)))
            cs += timed(lambda w=w: np.cumsum(w), max_reps(n) * 3)
            cums[(ds.key, n)] = float(np.median(cs))
    return rows, cums, kkts, cross


def results_unit_ref(cases: dict[str, Case], wk: str) -> np.ndarray:
    c = cases[wk]
    h = float(c.mass[0])
    return ptv.tv1_1d(c.w, float(c.lam) / h)


# ---------------------------------------------------------------- report


def fmt_n(n: int) -> str:
    e = int(round(np.log10(n)))
    return f"1e{e}" if 10**e == n else str(n)


def fmt_t(t: float | None) -> str:
    if t is None:
        return "—"
    ms = t * 1e3
    for limit, digits in ((1, 3), (10, 2), (100, 1)):
        if ms < limit:
            return f"{ms:.{digits}f}"
    return f"{ms:.0f}"


def fmt_e(e: float | None) -> str:
    return "—" if e is None else ("0" if e == 0 else f"{e:.1e}")


WEIGHT_LABEL = {
    "unit": "unit",
    "face": "face weights",
    "mass+face": "mass and face weights",
    "mass": "mass (h) weights",
}


def table(rows, cums, sizes) -> str:
    out = []
    for ds in DATASETS:
        out.append(f"### {ds.title}\n")
        out.append(f"{ds.describe}.\n")
        head = "| weights | solver |" + "".join(
            f" N={fmt_n(n)} ms | ×cumsum | max err |" for n in sizes
        )
        out.append(head)
        out.append("|---|---|" + "---:|---:|---:|" * len(sizes))
        out.append(
            "| — | numpy.cumsum |"
            + "".join(f" {fmt_t(cums.get((ds.key, n)))} | 1 | |" for n in sizes)
        )
        for (dk, _wk, _mn), row in rows.items():
            if dk != ds.key:
                continue
            cells = []
            for n in sizes:
                c = row.cells.get(n, Cell(note="—"))
                cs = cums.get((dk, n))
                if c.t is None:
                    cells.append(f" {c.note or '—'} | | |")
                else:
                    ratio = f"{c.t / cs:.1f}" if cs else "—"
                    cells.append(f" {fmt_t(c.t)} | {ratio} | {fmt_e(c.err)} |")
            out.append(f"| {WEIGHT_LABEL[row.weights]} | {row.method} |" + "".join(cells))
        out.append("")
    return "\n".join(out)


def goals(rows, cums, sizes) -> list[tuple[str, bool | None, str]]:
    n = max(sizes)
    res = []
    big = 10**6
    if n < big:
        return [("goals are evaluated at N=1e6 (not run)", None, "")]

    def t(ds, wk, mn):
        row = rows.get((ds, wk, mn))
        return None if row is None or big not in row.cells else row.cells[big].t

    for ds in ("noisy", "smooth", "parabola"):
        ours = t(ds, "unit", "ours tv1d")
        cs = cums[(ds, big)]
        peers = {
            mn: t(ds, "unit", mn) for mn in ("prox-tv tv1_1d / tv1w_1d", "TVDCondat2013 tvd_2017")
        }
        peers = {k: v for k, v in peers.items() if v is not None}
        if ours is None:
            res.append((f"[{ds}] ours unit weights", None, "ours not available"))
            continue
        if peers:
            best = min(peers, key=peers.get)
            r = ours / peers[best]
            res.append(
                (
                    f"[{ds}] 1e6 unit weights: ours within 1.5x of fastest exact peer",
                    r <= 1.5,
                    f"ours {ours * 1e3:.2f} ms vs {best} {peers[best] * 1e3:.2f} ms = {r:.2f}x",
                )
            )
        r = ours / cs
        res.append(
            (
                f"[{ds}] 1e6 unit weights: ours <= 8x cumsum",
                r <= 8.0,
                f"{r:.2f}x ({ours * 1e3:.2f} ms vs cumsum {cs * 1e3:.3f} ms)",
            )
        )
        mf = t(ds, "mass+face", "ours tv1d")
        if mf is not None:
            r = mf / cs
            res.append(
                (
                    f"[{ds}] 1e6 mass and face weights: ours <= 12x cumsum",
                    r <= 12.0,
                    f"{r:.2f}x ({mf * 1e3:.2f} ms)",
                )
            )
    return res


def _version(dist: str) -> str:
    try:
        return md.version(dist)
    except md.PackageNotFoundError:
        return "not installed"


def machine_info() -> str:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba  # noqa: PLC0415

    ptv_dist = "prox-tv-sdist" if _version("prox-tv-sdist") != "not installed" else "prox-tv"
    obt = os.environ.get("OPENBLAS_CORETYPE")
    lines = [
        f"- date: {_dt.datetime.now().astimezone().strftime('%Y-%m-%d %H:%M %Z')}",
        f"- CPU: {cpu}; cores: {os.cpu_count()} (affinity {len(os.sched_getaffinity(0))})",
        f"- Python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}",
        f"- peers: {ptv_dist} {_version(ptv_dist)}, TVDCondat2013 {_version('TVDCondat2013')}, "
        f"scikit-image {_version('scikit-image')}, pyproximal {_version('pyproximal')}",
        f"- OPENBLAS_CORETYPE={obt!r} (set on some machines here; no BLAS is involved in "
        "cumsum or in any row, so it does not affect these timings)"
        if obt
        else "- OPENBLAS_CORETYPE: not set (it would not matter: no row uses BLAS)",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--sizes", default="1e4,1e5,1e6", help="comma separated N (default %(default)s)"
    )
    ap.add_argument("--quick", action="store_true", help="N = 1e4,1e5 and do not write RESULTS.md")
    ap.add_argument("--no-write", action="store_true", help="do not write RESULTS.md")
    ap.add_argument("--results", type=Path, default=RESULTS, help="file to update")
    ap.add_argument(
        "--max-call-s",
        type=float,
        default=20.0,
        help="skip a solver whose predicted single call exceeds this (s)",
    )
    ap.add_argument(
        "--budget-s",
        type=float,
        default=1.5,
        help="timing budget per solver and case (s); reps = budget / first call",
    )
    args = ap.parse_args(argv)
    sizes = [10**4, 10**5] if args.quick else [int(float(s)) for s in args.sizes.split(",")]
    if tv1d is None:
        print(
            f"NOTE: davinci_fluids.prox.tv1d not importable ({_OURS_ERR}); prox-tv is the "
            "reference",
            file=sys.stderr,
        )
    info = machine_info()
    print(info, flush=True)
    t0 = time.perf_counter()
    snap0 = cpu_snapshot()
    rows, cums, kkts, cross = bench(
        sizes, args.max_call_s, args.budget_s, log=lambda s: print(s, flush=True)
    )
    wall = time.perf_counter() - t0
    others = other_load(snap0, cpu_snapshot())
    md_table = table(rows, cums, sizes)
    kk = [
        "| data | weights | " + " | ".join(f"N={fmt_n(n)}" for n in sizes) + " |",
        "|---|---|" + "---:|" * len(sizes),
    ]
    for ds in DATASETS:
        for wk in ("unit", "face", "mass+face", "mass"):
            vals = [kkts.get((ds.key, wk, n)) for n in sizes]
            if any(v is not None for v in vals):
                kk.append(
                    f"| {ds.key} | {WEIGHT_LABEL[wk]} | "
                    + " | ".join(fmt_e(v) for v in vals)
                    + " |"
                )
    for ds in DATASETS:
        vals = [cross.get((ds.key, "unit", n)) for n in sizes]
        if any(v is not None for v in vals):
            kk.append(
                f"| {ds.key} | unit: max abs(prox-tv − tvd_2017), the round-off floor | "
                + " | ".join(fmt_e(v) for v in vals)
                + " |"
            )
    gl = goals(rows, cums, sizes)
    glines = [
        f"- {'PASS' if ok else ('FAIL' if ok is False else 'n/a ')} {name}: {detail}"
        for name, ok, detail in gl
    ]
    text = "\n".join(
        [
            "Exact weighted 1D TV prox `davinci_fluids.prox.tv1d` against peers, all in one "
            "process (`benchmarks/bench_prox1d.py`). Times are medians of warm calls in ms "
            "(numba compiled beforehand); ×cumsum is that time over `numpy.cumsum` of the same "
            "array in the same run; max err is max |u − u_exact| with u_exact = ours (for ours: "
            "against prox-tv where it solves the same problem, for the parabola's mass row "
            "against prox-tv with lam/h). skimage is run as `weight = lam` (exactly the same "
            "problem in 1D), PyProximal as `TV(sigma=lam).prox(w, tau=1)`; both with their "
            "default stopping rules unless the row says otherwise. 'skipped' = a single call "
            f"predicted over {args.max_call_s:.0f} s from the previous N (as O(N²) for exact "
            "peers, O(N) for iterative ones).",
            "",
            info,
            f"- benchmark wall time {wall:.0f} s; other processes kept {others:.2f} cores busy "
            f"on average during it (of {os.cpu_count()}; the timings assume ~0)",
            "",
            md_table,
            "### KKT certificate of ours (max violation / max lam), and the peers' spread\n",
            *kk,
            "",
            "### Goals\n",
            *glines,
            "",
            "### Notes on the peers\n",
            "- ours: exact taut string, a linearised scan (fast on noisy data) that hands over "
            "to the funnel (worst-case O(N)) where rescans outweigh progress; see "
            "`src/davinci_fluids/prox/_taut_string_kernel.py`. Its funnel workspace is kept "
            "between calls (per thread), so warm calls, as timed here, pay no page faults; the "
            "first call at a new size pays them once (a few ms at N=1e6).",
            "- prox-tv's weighted `tv1w_1d` (taut string) is quadratic on (b): about 0.025 s at "
            "1e4 and 2.5 s at 1e5, so it is skipped at 1e6; its unweighted default (hybrid taut "
            "string) and `tvd_2017` stay linear. (prox-tv's `condat` and `linearizedtautstring` "
            "methods and TVDCondat2013's `tvd_2013` are also quadratic on (b): ~3 s at 1e5; not "
            "rows here.)",
            "- The iterative peers barely move from w when lam is large (b, b'): their duals must "
            "grow to |p| = lam in steps of O(|∇w|), so even 2000 Chambolle iterations or 200 "
            "FISTA iterations leave errors of the size of the plug depth. On (a) they converge "
            "slowly (1e-2 after 200–2000 iterations).",
        ]
    )
    print()
    print(md_table)
    print("\n".join(kk))
    print()
    print("\n".join(glines))
    finish(text, section=SECTION, path=args.results, wall=wall, others=others,
           write=not (args.quick or args.no_write))  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
