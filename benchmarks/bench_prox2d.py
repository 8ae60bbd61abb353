#!/usr/bin/env python
"""Benchmark of the 2D TV prox ``davinci_fluids.prox.tv2d.tv2d`` against peers.

Problem solved by every side-by-side row (unit masses, free = Neumann walls)::

    u = argmin_u  1/2 sum_c (u_c - f_c)^2  +  lam * sum_c |(D u)_c|,
    (D u)_c = (u[i+1, j] - u[i, j], u[i, j+1] - u[i, j])   (0 across the array border)

i.e. the forward-difference isotropic TV.  Everything runs in ONE process, on the same arrays:

* ours      ``tv2d(f, lam, scheme="iso")`` (free walls, mass 1): the same problem as the peers
            (FISTA, plug polish and, below 1e-6, the local Newton refinement);
            ``tv2d(f, lam)`` (default ``scheme="upwind"``): time to the same gap on its own
            (upwind-TV) problem.  Both stop on their certified relative duality gap.
* skimage   ``denoise_tv_chambolle(f, weight=lam, eps=0, max_num_iter=K)``: Chambolle's 2004
            projection iteration; ``weight`` is exactly lam (see benchmarks/README.md).
* PyProximal ``TV(dims=f.shape, sigma=lam, niter=K, rtol=0).prox(f, 1)``: Beck-Teboulle FISTA on
            the dual; the prox of tau*sigma*TV, so sigma*tau = lam.

Accuracy of any output u is measured in our certified terms:
``gap(u) = (P(u) - D(q_best)) / P(u)``, with P the objective above and q_best the best dual we
have (the largest D among our iso solves, the last one a continuation to ``--ref-tol``).  It
is computed as ``1/2 |u - u(q)|^2 + sum_c (lam |Du|_c - <Du_c, q_c>)`` (non-negative terms),
which bounds the true relative suboptimality from above.

The peers have no tolerance that means a gap, so their iteration count K is swept (doubling,
then geometric bisection of the bracket) within a time cap per peer and case; for each target
the cheapest tried setting that reaches it is reported, or the best gap reached with its time.
(skimage's ``eps`` criterion only picks the iteration at which to stop, at the same cost per
iteration, so sweeping ``max_num_iter`` with ``eps=0`` covers every ``eps``; likewise
PyProximal's ``rtol``.)

A second part measures what users pay: 20 implicit steps of a duct flow (the physics of
``examples/duct_paraboloid.toml``: round duct, frictional walls, mass rho h^2, upwind TV),
warm-started with ``dual0 = previous info.dual``, against cold starts of the same steps.

Usage (see benchmarks/README.md)::

    benchmarks/.venv-peers/bin/python benchmarks/bench_prox2d.py          # writes RESULTS.md
    benchmarks/.venv-peers/bin/python benchmarks/bench_prox2d.py --quick  # 64², 128², no write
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

SECTION = "## 2D proximal operator (tv2d)"
HERE = Path(__file__).resolve().parent
RESULTS = HERE / "RESULTS.md"
TARGETS = (1e-6, 1e-8)

# ---------------------------------------------------------------- solvers (import lazily)

try:
    from davinci_fluids.prox.tv2d import tv2d  # type: ignore
except Exception as exc:  # noqa: BLE001 - report and stop in main()
    tv2d = None
    _OURS_ERR = repr(exc)
denoise_tv_chambolle = optional_import("skimage.restoration", "denoise_tv_chambolle")
pyproximal = optional_import("pyproximal")


# ---------------------------------------------------------------- the shared objective


class IsoObjective:
    """P(u) = 1/2 |u - f|^2 + lam sum_c |(Du)_c| (forward differences, Neumann), and its dual.

    The dual q has shape (2, n0, n1): q[0] on the x-face (i, j)-(i+1, j), q[1] on the y-face
    (i, j)-(i, j+1), |q_c| <= lam; D(q) = min_u 1/2 |u - f|^2 + <Du, q> is attained at
    u(q) = f - D^T q.  This is written independently of tv2d (only its dual layout is shared).
    """

    def __init__(self, f: np.ndarray, lam: float):
        self.f = f
        self.lam = float(lam)

    @staticmethod
    def grad(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ax = np.zeros_like(u)
        ay = np.zeros_like(u)
        ax[:-1] = u[1:] - u[:-1]
        ay[:, :-1] = u[:, 1:] - u[:, :-1]
        return ax, ay

    @staticmethod
    def grad_T(qx: np.ndarray, qy: np.ndarray) -> np.ndarray:
        out = -qx - qy
        out[1:] += qx[:-1]
        out[:, 1:] += qy[:, :-1]
        return out

    def feasible(self, q: np.ndarray) -> np.ndarray:
        """Zero the entries on border faces and project onto |q_c| <= lam (a valid bound)."""
        qx = np.array(q[0], dtype=float)
        qy = np.array(q[1], dtype=float)
        qx[-1] = 0.0
        qy[:, -1] = 0.0
        norm = np.hypot(qx, qy)
        scale = np.where(norm > self.lam, self.lam / np.maximum(norm, 1e-300), 1.0)
        return np.stack([qx * scale, qy * scale])

    def primal(self, u: np.ndarray) -> float:
        ax, ay = self.grad(u)
        return 0.5 * float(np.sum((u - self.f) ** 2)) + self.lam * float(np.sum(np.hypot(ax, ay)))

    def u_of_q(self, q: np.ndarray) -> np.ndarray:
        return self.f - self.grad_T(q[0], q[1])

    def dual(self, q: np.ndarray) -> float:
        uq = self.u_of_q(q)
        ax, ay = self.grad(uq)
        return 0.5 * float(np.sum((uq - self.f) ** 2)) + float(np.sum(ax * q[0] + ay * q[1]))

    def gap_abs(self, u: np.ndarray, q: np.ndarray) -> float:
        """P(u) - D(q) as a sum of non-negative terms (q feasible)."""
        uq = self.u_of_q(q)
        ax, ay = self.grad(u)
        local = self.lam * np.hypot(ax, ay) - ax * q[0] - ay * q[1]
        return 0.5 * float(np.sum((u - uq) ** 2)) + float(np.sum(local))

    def rel_gap(self, u: np.ndarray, q: np.ndarray) -> float:
        return self.gap_abs(u, q) / max(abs(self.primal(u)), 1e-300)


# ---------------------------------------------------------------- test images


@dataclass
class Image:
    key: str
    title: str
    describe: str
    make: Callable[[int], tuple[np.ndarray, float]]


# (1) One implicit step of the duct flow in a square duct [-1, 1]² with free walls, from a
# paraboloidal maximum v0 = U - alpha r²/x0² (U = 1, alpha = 1, x0 = 1) plus dt g.  In the
# physical form m = rho h², lam = dt gamma p h; divided by rho h² (same minimiser) this is unit
# mass with lam = dt gamma p / (rho h).  dt gamma p / rho = R³ alpha / (2 x0²) with R = 0.3, the
# radius the axisymmetric law R³ = 2 gamma p x0² t / (rho alpha) (docs/axisymmetric.md) gives
# the central plug after one step of this size; the low corners form plugs too.
DUCT_R = 0.3
DUCT_CT = DUCT_R**3 / 2.0  # dt gamma p / rho
DUCT_GDT = 0.05  # dt g


def make_duct(n: int) -> tuple[np.ndarray, float]:
    h = 2.0 / n
    x = -1.0 + (np.arange(n) + 0.5) * h
    xx, yy = np.meshgrid(x, x, indexing="ij")
    return 1.0 - (xx**2 + yy**2) + DUCT_GDT, DUCT_CT / h


NOISE_SIGMA = 0.1
NOISE_LAM = 0.1


def make_noisy(n: int) -> tuple[np.ndarray, float]:
    rng = np.random.default_rng(20240602)
    x = (np.arange(n) + 0.5) / n
    xx, yy = np.meshgrid(x, x, indexing="ij")
    f = np.zeros((n, n))
    f[(xx > 0.2) & (xx < 0.6) & (yy > 0.1) & (yy < 0.5)] = 0.8
    f[(xx - 0.65) ** 2 + (yy - 0.65) ** 2 < 0.2**2] = 0.5
    f[(xx > 0.1) & (xx < 0.9) & (yy > 0.8) & (yy < 0.9)] = 1.0
    return f + NOISE_SIGMA * rng.standard_normal((n, n)), NOISE_LAM


IMAGES = [
    Image(
        "duct",
        "(1) duct step: paraboloid maximum, square duct, free walls",
        f"f = 1 − (x² + y²) + Δt g (Δt g = {DUCT_GDT}) on [−1, 1]², h = 2/n; "
        f"λ = Δt γ p/(ρ h) = {DUCT_CT:.4g}/h (unit-mass form of m = ρh², λ = Δtγph; a central "
        f"plug of radius ≈ {DUCT_R} forms, and plugs in the low corners)",
        make_duct,
    ),
    Image(
        "noisy",
        "(2) piecewise constant + noise (denoising)",
        f"three shapes (levels 0.8, 0.5, 1.0 on 0) on [0, 1]² + N(0, {NOISE_SIGMA}²) noise; "
        f"λ = {NOISE_LAM} (skimage's default weight)",
        make_noisy,
    ),
]


# ---------------------------------------------------------------- measurement helpers


LOADS: list[float] = []  # other processes' load during every timed call


def timed_call(fn: Callable[[], object]) -> tuple[object, float]:
    gc_was = gc.isenabled()
    gc.collect()
    gc.disable()
    try:
        s0 = cpu_snapshot()
        t0 = time.perf_counter()
        out = fn()
        t = time.perf_counter() - t0
        LOADS.append(other_load(s0, cpu_snapshot()))
    finally:
        if gc_was:
            gc.enable()
    return out, t


@dataclass
class Run:
    """One timed solve."""

    t: float
    iters: int
    gap: float  # certified relative gap (ours: its own; peers: against q_best)
    ok: bool = True  # ours: converged
    note: str = ""
    u: np.ndarray | None = field(default=None, repr=False)
    dual: np.ndarray | None = field(default=None, repr=False)
    times: list[float] = field(default_factory=list)
    newton: int = 0  # ours: Newton steps of the local refinement (iso)


def run_ours(f, lam, *, scheme, tol, max_iter, dual0=None, polish=True, **kw) -> Run:
    (u, info), t = timed_call(
        lambda: tv2d(
            f, lam, scheme=scheme, tol=tol, max_iter=max_iter, dual0=dual0, polish=polish, **kw
        )
    )
    note = "" if info.converged else info.message.split(";")[0]
    return Run(t, info.iterations, info.gap, info.converged, note, u, info.dual, [t],
               info.newton_steps)  # fmt: skip


def seconds_per_iter(f, lam, scheme: str, its: int = 300) -> float:
    """Seconds per iteration: the faster of two short probes (load spikes inflate one)."""
    best = np.inf
    for _ in range(2):
        r = run_ours(f, lam, scheme=scheme, tol=1e-300, max_iter=its, polish=False)
        best = min(best, r.t / max(r.iters, 1))
    return best


def run_skimage(f, lam, k: int) -> tuple[np.ndarray, float]:
    return timed_call(lambda: denoise_tv_chambolle(f, weight=lam, eps=0.0, max_num_iter=k))


def run_pyprox(f, lam, k: int) -> tuple[np.ndarray, float]:
    def go():
        op = pyproximal.TV(dims=f.shape, sigma=lam, niter=k, rtol=0.0)
        return np.asarray(op.prox(f.ravel(), 1.0)).reshape(f.shape)

    return timed_call(go)


@dataclass
class Sweep:
    name: str
    # (K, seconds, certified gap, P(u))
    points: list[tuple[int, float, float, float]] = field(default_factory=list)
    spent: float = 0.0
    cap: float = 0.0

    def best_for(self, target: float) -> tuple[int, float, float, float] | None:
        ok = [p for p in self.points if p[2] <= target]
        return min(ok, key=lambda p: p[1]) if ok else None

    def best_gap(self) -> tuple[int, float, float, float]:
        return min(self.points, key=lambda p: (p[2], p[1]))


def sweep_peer(name, call, measure, cap_s: float, k0: int, log) -> Sweep:
    """Doubling sweep of the iteration count K within cap_s, then bisect the target brackets."""
    sw = Sweep(name, cap=cap_s)
    per_it = None

    def point(k: int) -> float:
        nonlocal per_it
        u, t = call(k)
        g, pu = measure(u)
        sw.points.append((k, t, g, pu))
        sw.spent += t
        per_it = t / k
        log(f"    {name:10s} K={k:7d} {t:8.2f} s  gap {g:.2e}")
        return g

    k = k0
    while True:
        g = point(k)
        if g <= min(TARGETS):
            break
        nxt = 2 * k
        if sw.spent + per_it * nxt > cap_s:
            rest = int((cap_s - sw.spent) / per_it)
            if rest >= int(1.25 * k):  # spend what is left of the cap on one last, longer run
                point(rest)
            break
        k = nxt
    # refine the bracket of each target (the cheapest K that reaches it) by geometric bisection
    for target in TARGETS:
        for _ in range(3):
            hit = [p for p in sw.points if p[2] <= target]
            if not hit:
                break
            k_hi = min(p[0] for p in hit)
            below = [p[0] for p in sw.points if p[0] < k_hi]
            if not below:
                break
            k_lo = max(below)
            if k_hi / k_lo <= 1.2:
                break
            k_mid = int(round(np.sqrt(k_lo * k_hi)))
            if sw.spent + per_it * k_mid > cap_s or k_mid in (k_lo, k_hi):
                break
            point(k_mid)
    return sw


def extrapolate(sw: Sweep, target: float) -> tuple[float, float] | None:
    """Estimated seconds for the peer to reach target, from the log-log slope of its best gap.

    Fit over the doubling points with K >= K_max/8 of the best-so-far gap envelope;
    returns (seconds, slope) or None if there are too few points, (inf, slope) if the gap no
    longer falls.  An estimate, labelled as such in the report.
    """
    pts = sorted(sw.points)
    kmax = pts[-1][0]
    env, best = [], np.inf
    for k, t, g, _ in pts:
        best = min(best, g)
        env.append((k, t, best))
    sel = [(k, g) for k, _, g in env if k >= kmax / 8]
    if len(sel) < 3:
        return None
    slope = float(np.polyfit(np.log([k for k, _ in sel]), np.log([g for _, g in sel]), 1)[0])
    if slope > -0.05:
        return float("inf"), slope
    k_last, g_last = sel[-1]
    per_k = float(np.median([t / k for k, t, _ in env if k >= kmax / 8]))
    return k_last * (target / g_last) ** (1.0 / slope) * per_k, slope


# ---------------------------------------------------------------- the side-by-side benchmark


@dataclass
class CaseResult:
    image: str
    n: int
    lam: float
    ours: dict[tuple[str, float], Run] = field(default_factory=dict)  # (scheme, target)
    ref_gap: float = float("nan")  # gap of the best dual's own primal u(q)/ours (lower bound)
    ref_note: str = ""
    p_best: float = float("nan")  # smallest P seen (ours and peers)
    sweeps: dict[str, Sweep] = field(default_factory=dict)
    defaults: dict[str, tuple[float, float]] = field(default_factory=dict)  # name -> (t, gap)
    ours_vs_best: dict[float, float] = field(default_factory=dict)  # ours iso gap vs q_best
    load: float = 0.0
    wall: float = 0.0


def bench_case(img: Image, n: int, args, log) -> CaseResult:
    f, lam = img.make(n)
    obj = IsoObjective(f, lam)
    res = CaseResult(img.key, n, lam)
    scale = n / 256.0
    ours_cap = args.ours_cap * scale
    peer_cap = args.peer_cap * scale
    snap0 = cpu_snapshot()
    log(
        f"[{img.key} {n}²] lam = {lam:.4g}; caps: ours {ours_cap:.0f} s per solve, peers "
        f"{peer_cap:.0f} s per sweep"
    )

    # ours, iso (the peers' problem) and upwind (its own), 1e-6 then 1e-8
    duals, ref_us = [], []
    for scheme in ("iso", "upwind"):
        spi = seconds_per_iter(f, lam, scheme)
        max_iter = max(2000, int(ours_cap / spi) // 10 * 10)
        prev_ok = True
        for target in TARGETS:
            if not prev_ok:
                res.ours[(scheme, target)] = Run(
                    float("nan"), 0, float("nan"), False, "skipped: the looser target failed"
                )
                continue
            r = run_ours(f, lam, scheme=scheme, tol=target, max_iter=max_iter)
            res.ours[(scheme, target)] = r
            prev_ok = r.ok
            log(
                f"    ours {scheme:6s} tol {target:.0e}: {r.t:8.2f} s  {r.iters:7d} it  gap "
                f"{r.gap:.2e} {'ok' if r.ok else r.note}"
            )
            if scheme == "iso":
                duals.append(r.dual)
        if scheme == "iso":
            # reference dual: continue the tightest iso solve towards ref_tol in chunks of
            # < 2000 iterations (a continuation restarts FISTA, and tv2d's stagnation test
            # would compare it with its own starting gap), keeping the dual with the best D
            last = [res.ours[("iso", t)] for t in TARGETS if res.ours[("iso", t)].dual is not None]
            q = last[-1].dual
            t_ref, it_ref, d_prev, flat = 0.0, 0, -np.inf, 0
            while t_ref < args.ref_cap * scale:
                ref = run_ours(
                    f, lam, scheme="iso", tol=args.ref_tol, dual0=q, polish=False, max_iter=1990
                )
                t_ref += ref.t
                it_ref += ref.iters
                q = ref.dual
                duals.append(q)
                ref_us.append(ref.u)
                d = obj.dual(obj.feasible(q))
                flat = flat + 1 if d <= d_prev else 0
                d_prev = max(d, d_prev)
                if ref.ok or flat >= 3:
                    break
            res.ref_note = f"+{it_ref} it, {t_ref:.0f} s"
            log(f"    ours iso reference: +{it_ref} it {t_ref:.1f} s, last gap {ref.gap:.2e}")
    qs = [obj.feasible(q) for q in duals]
    dvals = [obj.dual(q) for q in qs]
    q_best = qs[int(np.argmax(dvals))]
    d_best = max(dvals)
    # the best primal we know bounds how loose q_best can be
    us = [r.u for (s, _), r in res.ours.items() if s == "iso" and r.u is not None] + ref_us
    p_best = min(obj.primal(u) for u in us)
    res.ref_gap = (p_best - d_best) / p_best
    for target in TARGETS:
        r = res.ours[("iso", target)]
        if r.u is not None:
            res.ours_vs_best[target] = obj.rel_gap(r.u, q_best)

    def measure(u):
        u = np.asarray(u, dtype=float).reshape(f.shape)
        return obj.rel_gap(u, q_best), obj.primal(u)

    # peers: defaults, then the sweeps
    peers = []
    if denoise_tv_chambolle is not None:
        u, t = timed_call(lambda: denoise_tv_chambolle(f, weight=lam))
        res.defaults["skimage"] = (t, measure(u)[0])
        peers.append(("skimage", lambda k: run_skimage(f, lam, k), 16))
    if pyproximal is not None:
        u, t = timed_call(
            lambda: np.asarray(pyproximal.TV(dims=f.shape, sigma=lam).prox(f.ravel(), 1.0))
        )
        res.defaults["pyproximal"] = (t, measure(u)[0])
        peers.append(("pyproximal", lambda k: run_pyprox(f, lam, k), 8))
    for name, call, k0 in peers:
        res.sweeps[name] = sweep_peer(name, call, measure, peer_cap, k0, log)
    res.p_best = min([p_best] + [p[3] for sw in res.sweeps.values() for p in sw.points])

    # paired re-timing where cheap: ours iso and each peer's chosen setting, alternately
    for target in TARGETS:
        r = res.ours[("iso", target)]
        if not r.ok:
            continue
        chosen = {nm: sw.best_for(target) for nm, sw in res.sweeps.items()}
        chosen = {nm: p for nm, p in chosen.items() if p is not None}
        if r.t + sum(p[1] for p in chosen.values()) > args.retime_s:
            continue
        for _ in range(args.reps - 1):
            again = run_ours(f, lam, scheme="iso", tol=target, max_iter=10**7)
            r.times.append(again.t)
            for nm, p in chosen.items():
                call = dict((a, c) for a, c, _ in peers)[nm]
                _, t = call(p[0])
                res.sweeps[nm].points.append((p[0], t, p[2], p[3]))
        r.t = float(np.median(r.times))
        for nm, p in chosen.items():
            ts = [q[1] for q in res.sweeps[nm].points if q[0] == p[0]]
            sw = res.sweeps[nm]
            sw.points = [q for q in sw.points if q[0] != p[0]]
            sw.points.append((p[0], float(np.median(ts)), p[2], p[3]))
    res.wall = time.perf_counter() - snap0[2]
    res.load = other_load(snap0, cpu_snapshot())
    log(
        f"    case wall {res.wall:.0f} s, other load {res.load:.2f} cores; reference dual: "
        f"(P_best − D_best)/P_best = {res.ref_gap:.1e}"
    )
    return res


# ---------------------------------------------------------------- mapping check (evidence)


def mapping_check(log) -> list[str]:
    """Solve one small random problem tightly with every solver; the minimisers must agree."""
    rng = np.random.default_rng(3)
    f = rng.standard_normal((24, 17))
    lam = 0.3
    obj = IsoObjective(f, lam)
    u, info = tv2d(f, lam, scheme="iso", tol=1e-14, polish=False, max_iter=10**6)
    q = obj.feasible(info.dual)
    lines = [
        f"- ours `tv2d(f, {lam}, scheme='iso')`, tol 1e-14: {info.iterations} it, its gap "
        f"{info.gap:.1e}; independent evaluation (this script's P and D from `info.dual`): gap "
        f"{obj.rel_gap(u, q):.1e}, |u − u(q)|∞ = {np.abs(u - obj.u_of_q(q)).max():.1e}"
    ]
    if denoise_tv_chambolle is not None:
        us = denoise_tv_chambolle(f, weight=lam, eps=0.0, max_num_iter=100_000)
        lines.append(
            f"- skimage `weight={lam}`, 1e5 iterations: |u − u_ours|∞ = {np.abs(us - u).max():.1e}"
            f", gap {obj.rel_gap(us, q):.1e} (Chambolle's iteration converges as O(1/k)); with "
            f"`weight={lam / 2}` instead: |Δu|∞ = "
            f"{np.abs(denoise_tv_chambolle(f, weight=lam / 2, eps=0.0, max_num_iter=20000) - u).max():.1e}"
        )
    if pyproximal is not None:
        op = pyproximal.TV(dims=f.shape, sigma=lam, niter=20_000, rtol=0.0)
        up = np.asarray(op.prox(f.ravel(), 1.0)).reshape(f.shape)
        v = rng.standard_normal(f.shape)
        ax, ay = obj.grad(v)
        lines.append(
            f"- PyProximal `TV(sigma={lam}).prox(f, 1)`, niter 2e4: |u − u_ours|∞ = "
            f"{np.abs(up - u).max():.1e}, gap {obj.rel_gap(up, q):.1e}; its own TV value "
            f"`TV(sigma={lam})(v)` on a random v equals λ·TV_iso(v) to "
            f"{abs(op(v.ravel()) - lam * np.sum(np.hypot(ax, ay))) / op(v.ravel()):.0e}"
        )
    for line in lines:
        log(line)
    return lines


# ---------------------------------------------------------------- warm start inside a run

# examples/duct_paraboloid.toml: rho 1, gamma 0.5, p 1, g 9.81, frictional wall gamma_w 0.5,
# disk of radius 1, v0 = 1 - 0.5 r²/0.25, dt 5e-4, tolerance 1e-8.
EX = {"rho": 1.0, "gamma": 0.5, "p": 1.0, "g": 9.81, "gamma_w": 0.5, "dt": 5e-4}


@dataclass
class WarmResult:
    n: int
    tol: float
    warm: list[tuple[int, float, float]] = field(default_factory=list)  # step, it, s
    cold: list[tuple[int, int, float]] = field(default_factory=list)
    total_warm: float = 0.0
    load: float = 0.0
    n_plugs_last: int = 0


def bench_warm(n: int, tol: float, steps: int, cold_every: int, log) -> WarmResult:
    h = 2.0 / n
    x = -1.0 + (np.arange(n) + 0.5) * h
    xx, yy = np.meshgrid(x, x, indexing="ij")
    r2 = xx**2 + yy**2
    mask = r2 < 1.0
    u = np.where(mask, 1.0 - 0.5 * r2 / 0.25, 0.0)
    m = EX["rho"] * h * h
    lam = EX["dt"] * EX["gamma"] * EX["p"] * h
    ww = EX["dt"] * EX["gamma_w"] * EX["p"] * h
    res = WarmResult(n, tol)
    snap0 = cpu_snapshot()
    q = None
    kw = {"mass": m, "mask": mask, "wall_weight": ww}
    for k in range(steps):
        w = np.where(mask, u + EX["dt"] * EX["g"], 0.0)
        r = run_ours(w, lam, scheme="upwind", tol=tol, max_iter=10**6, dual0=q, **kw)
        if not r.ok:
            raise RuntimeError(f"warm step {k} at {n}² did not converge: {r.note}")
        res.warm.append((k, r.iters, r.t))
        res.total_warm += r.t
        line = f"    warm {n}² tol {tol:.0e} step {k:2d}: {r.iters:6d} it {r.t:7.3f} s"
        if k >= 1 and (k - 1) % cold_every == 0:
            c = run_ours(w, lam, scheme="upwind", tol=tol, max_iter=10**6, **kw)
            res.cold.append((k, c.iters, c.t))
            line += f" | cold {c.iters:6d} it {c.t:7.3f} s"
        log(line)
        u = np.where(mask, r.u, 0.0)
        q = r.dual
    res.load = other_load(snap0, cpu_snapshot())
    return res


# ---------------------------------------------------------------- report


def fmt_t(t: float | None) -> str:
    if t is None or not np.isfinite(t):
        return "—"
    if t < 0.01:
        return f"{t * 1e3:.2f} ms"
    if t < 10:
        return f"{t:.2f} s"
    return f"{t:.0f} s"


def fmt_e(e: float | None) -> str:
    return "—" if e is None or not np.isfinite(e) else f"{e:.1e}"


def case_rows(c: CaseResult, target: float) -> tuple[list[str], dict]:
    """Markdown rows of one (case, target) and the numbers the goal needs."""
    rows = []
    iso = c.ours[("iso", target)]
    up = c.ours[("upwind", target)]

    def ours_cell(r: Run) -> str:
        its = f"{r.iters} + {r.newton} Newton" if r.newton else f"{r.iters}"
        if r.ok:
            return f"{fmt_t(r.t)} | {its} | {fmt_e(r.gap)}"
        if r.u is None:
            return f"— | — | {r.note}"
        return f"not reached in {fmt_t(r.t)} | {its} | {fmt_e(r.gap)} ({r.note})"

    vs = c.ours_vs_best.get(target)
    rows.append(
        f"| {c.n}² | {target:.0e} | ours iso (peers' problem) | {ours_cell(iso)} "
        f"(vs q_best: {fmt_e(vs)}) | |"
    )
    rows.append(f"| {c.n}² | {target:.0e} | ours upwind (own problem) | {ours_cell(up)} | |")
    best_peer = None
    lower = None  # the peers' longest runs (which fell short) when none reached it
    estimate = None  # (peer, extrapolated seconds) of the fastest-looking peer
    for nm, sw in c.sweeps.items():
        p = sw.best_for(target)
        label = {"skimage": "skimage", "pyproximal": "PyProximal"}[nm]
        if p is not None:
            speed = f"{p[1] / iso.t:.1f}×" if iso.ok else "—"
            rows.append(
                f"| {c.n}² | {target:.0e} | {label} (cheapest K reaching it) | {fmt_t(p[1])} | "
                f"{p[0]} | {fmt_e(p[2])} | {speed} |"
            )
            if best_peer is None or p[1] < best_peer[1]:
                best_peer = (label, p[1])
        else:
            kb, tb, gb, _ = sw.best_gap()
            kmax = max(sw.points, key=lambda q: q[0])
            speed = f"> {kmax[1] / iso.t:.1f}×" if iso.ok else "—"
            # could it have reached the target with a tighter q_best? (P(u) − P_best)/P(u)
            maybe = [q for q in sw.points if (q[3] - c.p_best) / q[3] <= target]
            what = "not reached"
            if maybe:
                what = f"not certified (q_best too loose; K = {min(q[0] for q in maybe)} is within"
                what += " the target of P_best)"
            ex = extrapolate(sw, target)
            est = ""
            if ex is not None:
                shown = fmt_t(ex[0]) if ex[0] < 1e5 else "> 1e5 s"
                est = f"; est. {shown} to reach it (gap ∝ K^{ex[1]:.2f})"
                if iso.ok and np.isfinite(ex[0]):
                    speed += f" (est. {ex[0] / iso.t:.0f}×)"
                if estimate is None or ex[0] < estimate[1]:
                    estimate = (label, ex[0])
            rows.append(
                f"| {c.n}² | {target:.0e} | {label}: {what} (sweep {sw.spent:.0f} s, cap "
                f"{sw.cap:.0f} s{est}); best | {fmt_t(tb)} | {kb} | {fmt_e(gb)} | {speed} |"
            )
            lower = kmax[1] if lower is None else min(lower, kmax[1])
    return rows, {"iso": iso, "best_peer": best_peer, "lower": lower, "estimate": estimate}


def goals(cases: list[CaseResult]) -> list[str]:
    out = []
    for c in cases:
        for target in TARGETS:
            _, g = case_rows(c, target)
            iso = g["iso"]
            tag = f"[{c.image} {c.n}² gap {target:.0e}]"
            if not iso.ok:
                out.append(f"- FAIL {tag} ours iso did not reach the gap ({iso.note})")
            elif g["best_peer"] is not None:
                nm, t = g["best_peer"]
                r = t / iso.t
                out.append(
                    f"- {'PASS' if r >= 10 else 'FAIL'} {tag} ≥ 10× the best peer: ours "
                    f"{fmt_t(iso.t)} vs {nm} {fmt_t(t)} = {r:.1f}×"
                )
            elif g["lower"] is not None:
                r = g["lower"] / iso.t
                line = (
                    f"{tag} no peer reached it within its cap; ours {fmt_t(iso.t)}, the peers' "
                    f"longest runs (which fall short) {fmt_t(g['lower'])}: > {r:.1f}×"
                )
                if r >= 10:
                    out.append(f"- PASS {line}")
                elif g["estimate"] is not None:
                    nm, t = g["estimate"]
                    re_ = t / iso.t
                    out.append(
                        f"- {'PASS' if re_ >= 10 else 'FAIL'} (extrapolated) {line}; the "
                        f"fastest by extrapolation, {nm}, would need about {fmt_t(t)} = "
                        f"{re_:.0f}×"
                    )
                else:
                    out.append(f"- n/a  {line}: not enough to decide 10×")
    return out


def warm_table(ws: list[WarmResult]) -> list[str]:
    out = [
        "| n | tol | warm: median it | warm: median time/step | cold: median it | cold: median "
        "time/step | cold/warm time (median of paired steps) | all warm steps | other load |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for w in ws:
        wk = [s for s in w.warm if s[0] >= 1]
        cold_steps = {s[0]: s for s in w.cold}
        ratios = [cold_steps[k][2] / t for k, _, t in wk if k in cold_steps]
        out.append(
            f"| {w.n}² | {w.tol:.0e} | {np.median([s[1] for s in wk]):.0f} | "
            f"{fmt_t(float(np.median([s[2] for s in wk])))} | "
            f"{np.median([s[1] for s in w.cold]):.0f} | "
            f"{fmt_t(float(np.median([s[2] for s in w.cold])))} | {np.median(ratios):.2f} | "
            f"{fmt_t(w.total_warm)} | {w.load:.2f} |"
        )
    return out


def _version(dist: str) -> str:
    try:
        return md.version(dist)
    except md.PackageNotFoundError:
        return "not installed"


def source_fingerprint() -> str:
    """Git commit, whether tv2d's files differ from it, and a hash of their current content."""
    import hashlib  # noqa: PLC0415
    import subprocess  # noqa: PLC0415

    root = HERE.parent
    prox = root / "src/davinci_fluids/prox"
    files = [
        prox / name
        for name in ("tv2d.py", "_tv2d_kernel.py", "_tv2d_reference.py", "_tv2d_newton.py")
    ] + sorted((prox / "_tv2d_kernels").glob("*.py"))  # the kernel families
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in files if p.exists())).hexdigest()
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--", *map(str, files)],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        head, dirty = "unknown", ""
    state = "modified in the working tree" if dirty else "as committed"
    return f"commit {head}, tv2d files {state} (sha256 {digest[:12]})"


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

    try:
        load = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        load = "n/a"
    lines = [
        f"- date: {_dt.datetime.now().astimezone().strftime('%Y-%m-%d %H:%M %Z')}",
        f"- CPU: {cpu}; cores: {os.cpu_count()} (affinity {len(os.sched_getaffinity(0))})",
        f"- Python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}"
        f", davinci-fluids {_version('davinci-fluids')}",
        f"- peers: scikit-image {_version('scikit-image')}, pyproximal {_version('pyproximal')} "
        f"(pylops {_version('pylops')})",
        f"- load average at the start (1/5/15 min): {load}",
        f"- tv2d source: {source_fingerprint()}",
    ]
    return "\n".join(lines)


def warmup(log) -> None:
    """Compile tv2d's kernels (both schemes, with and without walls) on small instances."""
    t0 = time.perf_counter()
    f = np.random.default_rng(0).random((16, 16))
    mask = np.ones((16, 16), dtype=bool)
    mask[0, 0] = False
    for scheme in ("iso", "upwind"):
        tv2d(f, 0.1, scheme=scheme, tol=1e-6)
        tv2d(f, 0.1, scheme=scheme, tol=1e-6, mass=0.5, mask=mask, wall_weight=0.1)
    log(f"numba warm-up {time.perf_counter() - t0:.1f} s")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="256,512", help="grid sizes n (n² cells), %(default)s")
    ap.add_argument("--warm-sizes", default="128,256", help="warm-start run sizes, %(default)s")
    ap.add_argument("--warm-tols", default="1e-6,1e-8", help="warm-start tolerances")
    ap.add_argument("--steps", type=int, default=20, help="steps of the warm-start run")
    ap.add_argument(
        "--quick",
        action="store_true",
        help="sizes 64,128 (warm 64,128), caps scaled down; no write",
    )
    ap.add_argument("--no-write", action="store_true", help="do not write RESULTS.md")
    ap.add_argument("--results", type=Path, default=RESULTS, help="file to update")
    ap.add_argument(
        "--peer-cap",
        type=float,
        default=250.0,
        help="time cap of each peer's sweep per case at 256² (s; ∝ n), %(default)s",
    )
    ap.add_argument(
        "--ours-cap",
        type=float,
        default=40.0,
        help="time cap of each of our solves at 256² (s; ∝ n), %(default)s",
    )
    ap.add_argument("--ref-tol", type=float, default=1e-11, help="reference solve tolerance")
    ap.add_argument(
        "--ref-cap",
        type=float,
        default=15.0,
        help="time cap of the reference continuation at 256² (s; ∝ n)",
    )
    ap.add_argument(
        "--retime-s",
        type=float,
        default=8.0,
        help="re-time ours and the chosen peer settings alternately when they "
        "cost less than this together (s)",
    )
    ap.add_argument("--reps", type=int, default=3, help="timings per re-timed setting")
    args = ap.parse_args(argv)
    if tv2d is None:
        print(f"davinci_fluids.prox.tv2d not importable: {_OURS_ERR}", file=sys.stderr)
        return 1
    if args.quick:
        sizes, warm_sizes = [64, 128], [64, 128]
    else:
        sizes = [int(s) for s in args.sizes.split(",") if s]
        warm_sizes = [int(s) for s in args.warm_sizes.split(",") if s]
    warm_tols = [float(s) for s in args.warm_tols.split(",") if s]

    def log(s: str) -> None:
        print(s, flush=True)

    info = machine_info()
    log(info)
    t_start = time.perf_counter()
    snap0 = cpu_snapshot()
    warmup(log)
    log("mapping check (24×17 random f, λ = 0.3):")
    mapping = mapping_check(log)

    cases = []
    for n in sizes:
        for img in IMAGES:
            cases.append(bench_case(img, n, args, log))
    warms = []
    for n in warm_sizes:
        for tol in warm_tols:
            warms.append(bench_warm(n, tol, args.steps, 1 if n <= 128 else 2, log))
    wall = time.perf_counter() - t_start
    others = other_load(snap0, cpu_snapshot())

    tables = []
    for img in IMAGES:
        tables.append(f"### {img.title}\n")
        tables.append(f"{img.describe}.\n")
        tables.append(
            "| n | target gap | solver | time | iterations (ours) / K (peers) | certified gap "
            "| peer time / ours iso |"
        )
        tables.append("|---|---|---|---:|---:|---:|---:|")
        for c in cases:
            if c.image != img.key:
                continue
            for target in TARGETS:
                tables.extend(case_rows(c, target)[0])
        for c in cases:
            if c.image != img.key:
                continue
            d = ", ".join(f"{nm} {fmt_t(t)} → gap {fmt_e(g)}" for nm, (t, g) in c.defaults.items())
            tables.append(
                f"\n{c.n}²: λ = {c.lam:.4g}; peers' default calls: {d}. Best dual: "
                f"(P_best − D_best)/P_best = {fmt_e(c.ref_gap)} (reference continuation "
                f"{c.ref_note}). Case wall time {c.wall:.0f} s, other processes' load "
                f"{c.load:.2f} cores."
            )
        tables.append("")
    gl = goals(cases)
    wt = warm_table(warms) if warms else []
    loads = np.array([x for x in LOADS if np.isfinite(x)])
    load_line = (
        f"- other processes' load during the timed calls: median {np.median(loads):.2f}, max "
        f"{loads.max():.2f} cores (of {os.cpu_count()})"
        if loads.size
        else ""
    )
    text = "\n".join(
        [
            "One implicit step (2D weighted TV prox) at n² cells, `davinci_fluids.prox.tv2d` "
            "against scikit-image's `denoise_tv_chambolle` and PyProximal's `TV`, all in one "
            "process on the same arrays (`benchmarks/bench_prox2d.py`; numba compiled "
            "beforehand). Every side-by-side row solves the unit-mass, free-wall, "
            "forward-difference isotropic problem min ½‖u − f‖² + λ Σ_c |(Du)_c| (ours: "
            "`scheme='iso'`; skimage: `weight=λ`; PyProximal: `TV(sigma=λ).prox(f, 1)`). "
            "'certified gap' is (P(u) − D(q_best))/P(u), with q_best our best dual (for ours "
            "the row gives its own certificate, and in brackets the same measure as the "
            "peers'); ours upwind is our default scheme, on its own problem, with its own "
            "certificate. Peers: the iteration count K is swept (doubling, then bisecting "
            "the bracket) within a time cap per peer and case; the row is the cheapest tried "
            "K that reaches the target, else the best gap of the sweep. Times are single "
            f"calls, or medians of {args.reps} alternating calls where ours and the chosen "
            f"peer settings together cost less than {args.retime_s:.0f} s. Peer time / ours "
            "iso is the speed-up at equal accuracy ('>': the peer's longest run, which fell "
            "short, over ours).",
            "",
            info,
            f"- benchmark wall time {wall:.0f} s; other processes kept {others:.2f} cores busy "
            f"on average during it (of {os.cpu_count()}; the timings assume ~0)",
            load_line,
            f"- caps: each peer's sweep {args.peer_cap:.0f} s per case at 256² "
            f"({args.peer_cap * 2:.0f} s at 512²); each of our solves {args.ours_cap:.0f} s at "
            f"256² ({args.ours_cap * 2:.0f} s at 512²) via `max_iter` from the faster of two "
            "300-iteration probes; the reference continuation "
            f"(tol {args.ref_tol:.0e}) {args.ref_cap:.0f} s at 256²",
            "",
            "### Mapping of the peers onto `tv2d(..., scheme='iso')` (24×17 random f, λ = 0.3, "
            "all solved tightly)\n",
            *mapping,
            "",
            *tables,
            "### Goal: ≥ 10× faster than the best peer at equal accuracy (ours iso)\n",
            *gl,
            "",
            f"### A whole time step inside a run (warm start, {args.steps} steps)\n",
            "The physics of `examples/duct_paraboloid.toml`: round duct of radius 1 on "
            "[−1, 1]² (mask), frictional wall (γ_w = 0.5, V = 0), ρ = 1, γ = 0.5, p = 1, "
            "g = 9.81, v₀ = 1 − 0.5 r²/0.25, Δt = 5e-4: each step is `tv2d(u_n + Δt g, "
            "Δtγph, mass=ρh², mask, wall_weight=Δtγ_w p h)` with the default upwind scheme, "
            "warm-started with `dual0` = the previous step's `info.dual` (step 0 is cold and "
            "left out of the medians). Cold: the same step solved from `dual0=None` (every "
            "step at ≤ 128², every other step above).\n",
            *wt,
            "",
            "### Notes\n",
            "- ours: FISTA on the dual with O'Donoghue–Candès restart, step 1/‖K‖² (8 for iso, "
            "16 for upwind), certified gap checked every 10 iterations; a time is the whole "
            "`tv2d` call (set-up, multilevel start, plug polish and, for iso at tolerances "
            "below 1e-6, the local Newton refinement of the plugs and their edges included; "
            "'+ N Newton' counts its steps, each one sparse LU on the block), serial build "
            "(tv2d's default below 4·10⁶ cells: the threaded build lost at every size measured "
            "on this 2-core machine, docs/tv2d.md).",
            "- skimage: Chambolle's 2004 projection iteration, fixed step τ = 1/4, O(1/k); it "
            "evaluates its energy every iteration; its default stop (`eps=2e-4` on the energy "
            "change relative to E₀, ≤ 200 iterations) ends at gaps of 1e-2.",
            "- PyProximal: FISTA on the dual (Beck–Teboulle), step 1/(8λ), no restart; its "
            "momentum is t_k = (1 + √(4t²_{k−1}))/2 = t_{k−1} + ½ (the usual +1 under the root "
            "is missing), so its gap is not monotone in K; it evaluates `TV.__call__` (which "
            "builds a pylops `Gradient`) every iteration for its `rtol` test, even with "
            "`rtol=0`; `niter=K` runs K + 1 iterations; u is taken from the extrapolated dual.",
            "- Certified gaps of the peers bound their true relative suboptimality from above, "
            "loose by at most (P_best − D_best)/P_best (given per case); a peer whose P is within "
            "the target of P_best but not certified is marked 'not certified'.",
            "- '>' ratios and the goal lines without a peer time use the peer's longest tried "
            "run, which fell short; this is not a proof that the peer needs longer (PyProximal "
            "is not monotone in K), only that no tried setting within the cap reached the target.",
            "- 'est.' (rows and goal lines marked 'extrapolated'): K_needed = K_last·(target/"
            "gap_last)^(1/slope), with the slope of log(best gap so far) against log K over the "
            "sweep points with K ≥ K_max/8, times the median seconds per iteration there. A "
            "rough estimate, not a measurement.",
            "- The machine's 2 cores are shared: the load line above says how busy the other "
            "core was. Ratios between rows of one case are fairer than absolute times; re-run "
            "the script (one command) to refresh.",
        ]
    )
    log("")
    log("\n".join(tables))
    log("\n".join(gl))
    log("\n".join(wt))
    finish(text, section=SECTION, path=args.results, wall=wall, others=others,
           write=not (args.quick or args.no_write), log=log)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
