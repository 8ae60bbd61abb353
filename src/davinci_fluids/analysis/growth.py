r"""Growth-law fits of plugs: which plug, over which window, with what uncertainty, against
which law.

A fit is only as good as the choices behind it, so each is made from the flow, not from a
cell count (issue 11):

1. **Which plugs.** The plugs that grew from a *seed* of the initial profile, matched by
   position: an interior extremum of v₀ (the t^{1/3} law), a free end where v₀ has a slope
   (the t^{1/2} law), a frictional wall that starts at v₀'s value there and can hold the
   plug (the linear law below), or a round pipe's axis.  A plug born elsewhere (at a moving
   wall, from a split, a stagnant zone by a duct's wall) is not fitted: it did not grow from
   a point, and no law is claimed for it.
2. **Which window.** From the plug's first record to the first event that ends the law:
   a merge or split involving it, the plug reaching a wall (for a seed inside the domain),
   or the plug filling the domain.  Only records that span :data:`MIN_FIT_CELLS` cells enter.
3. **Uncertainty.** Each size is known to :data:`EDGE_UNCERTAINTY` of a cell per edge
   (:data:`SUBCELL_EDGE_UNCERTAINTY` for a 2D plug's sub-cell edge); the
   fit is a weighted least-squares line in log–log coordinates whose covariance is that of
   the measurement model, inflated by the reduced χ² when the points scatter more
   (:func:`fit_power_law`).  An edge rule errs the same way at every snapshot, so the
   reported errors add (in quadrature) the shift of the fit when every size moves by the
   same ± uncertainty.  The prefactor at the analytic exponent is fitted too: that is
   the number comparable with the analytic prefactor.
4. **The law.** ``law_status`` is ``"agrees"`` when exponent and prefactor match the law
   within two standard errors, ``"disagrees"`` otherwise (with ``law_note`` saying why: most
   often the plug outgrew the range where v₀ is close to its local model, ``law_range``),
   ``"inconclusive"`` when the exponent is known too loosely to test anything (its error
   above :data:`INFORMATIVE_ERROR` of the law's exponent), and ``"no law"`` where the case
   has no closed form (``law_note`` says which).

The laws (THEORY.md §2.4, §4.2; docs/axisymmetric.md):

- interior extremum, v₀ ≈ v₀(x₀) − c₂(x − x₀)²: l = (3γσ t/(2ρc₂))^{1/3} (half-width);
- free end, slope s: w = (2γσ t/(ρ|s|))^{1/2};
- wall held plug: a frictional wall at rest relative to the material next to it
  (V_w = v₀(x_w), constant), with the outer flow v₀ + a t, a = g + sign(v₀')(γσ)'/ρ: the
  plug rides with the wall and its edge is where v₀ + a t = V_w, so w = abs(a) t / abs(v₀') for a
  linear v₀ near the wall, when a has the sign that moves the edge into the flow and the
  wall can hold the plug (γ_w ≥ γ);
- round pipe axis, v₀ ≈ U − k r²: R = (2γp t/(ρk))^{1/3} (the outer flow included);
- duct, isotropic extremum: the same as the pipe for R_eq = √(area/π); elliptic extremum:
  only the exponent 1/3 is analytic (self-similar shape).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from davinci_fluids._lazy import lazy_module

# SciPy loaded on first use (a growth fit), not by a validation (davinci_fluids._lazy)
ndimage = lazy_module("scipy.ndimage")

#: fewest cells a plug must span for its size to enter a fit
MIN_FIT_CELLS = 8
#: fewest cells a 2D plug must cover for its equivalent radius to enter a fit
MIN_FIT_CELLS_2D = 12
#: each edge of a plug is located to this fraction of a cell (measurement model of the fits)
EDGE_UNCERTAINTY = 0.5
#: the same for a 2D plug's sub-cell edge (the level set of the outer field): its equivalent
#: radius in the free disc is within 0.08 h of the exact one at 64², 128² and 256²
#: (tests/analysis/test_subcell_plugs.py)
SUBCELL_EDGE_UNCERTAINTY = 0.1
#: the local model of v₀ (parabola, line) holds while it is within this fraction of v₀
LAW_RANGE_TOLERANCE = 0.1
#: a fit agrees with a law when it is within this many standard errors of it
AGREEMENT_SIGMAS = 2.0
#: a fit tests a law only if its exponent is known to this fraction of the law's exponent
INFORMATIVE_ERROR = 0.1
#: fewest records a fit needs (a line and one degree of freedom)
MIN_FIT_POINTS = 3


# --- the fit ------------------------------------------------------------------------------
@dataclass(frozen=True)
class PowerLawFit:
    """``size = prefactor · t^exponent`` fitted on log–log axes, with standard errors."""

    exponent: float
    exponent_error: float
    prefactor: float
    prefactor_error: float
    points: int
    reduced_chi2: float


def fit_power_law(t: np.ndarray, size: np.ndarray, uncertainty: float | np.ndarray) -> PowerLawFit:
    r"""Weighted least squares of ``log size = log A + β log t``.

    Each point has the standard error ``σᵢ = uncertainty / sizeᵢ`` in ``log size`` (a size
    known to ``± uncertainty``).  The covariance is ``(XᵀWX)⁻¹`` (the measurement model),
    multiplied by the reduced χ² of the fit when that exceeds 1 (points scattered beyond the
    model, for example a law that does not hold over the window).

    Parameters
    ----------
    t : times [s], > 0.
    size : sizes [m], > 0.
    uncertainty : the absolute uncertainty of each size [m] (a number or one per point).

    Returns
    -------
    PowerLawFit (the prefactor's error is ``A σ_{log A}``).
    """
    t, size = np.asarray(t, dtype=float), np.asarray(size, dtype=float)
    n = t.size
    if n < MIN_FIT_POINTS:
        raise ValueError(f"a power-law fit needs at least {MIN_FIT_POINTS} points, got {n}")
    sigma = np.broadcast_to(np.asarray(uncertainty, dtype=float), size.shape) / size
    weight = 1.0 / sigma**2
    design = np.column_stack([np.ones(n), np.log(t)])
    normal = design.T @ (weight[:, None] * design)
    coef = np.linalg.solve(normal, design.T @ (weight * np.log(size)))
    residual = np.log(size) - design @ coef
    reduced = float(np.sum(weight * residual**2) / (n - 2)) if n > 2 else 0.0
    cov = np.linalg.inv(normal) * max(1.0, reduced)
    log_a, beta = coef
    prefactor = float(np.exp(log_a))
    return PowerLawFit(
        exponent=float(beta),
        exponent_error=float(np.sqrt(cov[1, 1])),
        prefactor=prefactor,
        prefactor_error=prefactor * float(np.sqrt(cov[0, 0])),
        points=n,
        reduced_chi2=reduced,
    )


def prefactor_at_exponent(
    t: np.ndarray, size: np.ndarray, uncertainty: float | np.ndarray, exponent: float
) -> tuple[float, float]:
    """The prefactor A of ``size = A t^exponent`` with the exponent fixed, and its standard
    error (the same measurement model as :func:`fit_power_law`, one free parameter)."""
    t, size = np.asarray(t, dtype=float), np.asarray(size, dtype=float)
    sigma = np.broadcast_to(np.asarray(uncertainty, dtype=float), size.shape) / size
    weight = 1.0 / sigma**2
    y = np.log(size) - exponent * np.log(t)
    log_a = float(np.sum(weight * y) / np.sum(weight))
    reduced = float(np.sum(weight * (y - log_a) ** 2) / (t.size - 1)) if t.size > 1 else 0.0
    a = float(np.exp(log_a))
    return a, a * float(np.sqrt(max(1.0, reduced) / np.sum(weight)))


# --- seeds --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Seed:
    """Where a plug can grow from, and its law.

    ``position``: x (1D) or (x, y) (2D); ``side``: "left"/"right" for ends; ``measure``: the
    size fitted; ``exponent``/``prefactor``: the law (None where there is none, with
    ``note`` saying why; the prefactor alone may be None: elliptic extremum);
    ``law_range``: the size up to which v₀'s local model behind the law is within
    :data:`LAW_RANGE_TOLERANCE` of v₀ [m].
    """

    kind: str
    position: float | tuple[float, float]
    measure: str
    exponent: float | None
    prefactor: float | None
    law: str | None
    note: str | None = None
    law_range: float = np.inf
    side: str | None = None


@dataclass(frozen=True)
class End:
    """One end of a 1D domain as the fits see it."""

    type: str  #: "free", "frictional" or "periodic"
    capacity: float = 0.0  #: γ_w σ at the wall [Pa]
    velocity: float = 0.0  #: wall velocity at t = 0 [m s⁻¹]
    steady: bool = True  #: whether the wall velocity is constant in time


_LAWS = {
    "extremum": "small-time law of the local parabola: l = (3 gamma sigma t / (2 rho c2))^(1/3)",
    "free_end": "free end, small-time law: w = (2 gamma sigma t / (rho |v0'|))^(1/2)",
    "wall": "plug held by the wall: w = |a| t / |v0'|, a = g + sign(v0') (gamma sigma)' / rho",
    "axis": "round pipe, outer flow included: R = (2 gamma p t / (rho k))^(1/3), v0 ~ U - k r^2",
    "isotropic": "isotropic extremum v0 = U - k r^2: R^3 = 2 gamma p t / (rho k)",
    "elliptic": "non-degenerate extremum: R ~ t^(1/3), self-similar shape",
}


def _curvature(v0: Callable[[np.ndarray], np.ndarray], x: float, h: float) -> float:
    """Second derivative of the initial profile at x by a 4th-order central difference."""
    pts = x + h * np.array([-2.0, -1.0, 0.0, 1.0, 2.0])
    vals = v0(pts)
    return float((-vals[0] + 16 * vals[1] - 30 * vals[2] + 16 * vals[3] - vals[4]) / (12 * h**2))


def _end_slope(f: Callable[[np.ndarray], np.ndarray], x: float, inward: float, h: float) -> float:
    """f'(x) at an end of the domain by the one-sided 4th-order difference (only points inside:
    x + inward·k·h, k = 0..4)."""
    vals = f(x + inward * h * np.arange(5.0))
    return float(inward * (-25 * vals[0] + 48 * vals[1] - 36 * vals[2] + 16 * vals[3]
                           - 3 * vals[4]) / (12 * h))  # fmt: skip


def _degenerate(curvature: float, v_top: float, h: float) -> bool:
    """A curvature below the round-off of the difference formula: a degenerate extremum."""
    return abs(curvature) / 2.0 * h**2 < 1e-9 * max(abs(v_top), 1.0)


def _parabola(v_top: float, curvature: float) -> Callable[[np.ndarray], np.ndarray]:
    """v₀'s local model at an extremum, v_top + ½ v₀'' d²."""
    return lambda d: v_top + 0.5 * curvature * d**2


def _one(f: Callable[[np.ndarray], np.ndarray], x: float) -> float:
    return float(f(np.array([x]))[0])


def _model_range(v0: Callable[[np.ndarray], np.ndarray], x0: float, model, directions,
                 limit: float) -> float:  # fmt: skip
    """Largest distance ξ ≤ ``limit`` from x0 along ``directions`` (±1) within which
    |v₀(x0 + dξ) − model(dξ)| ≤ LAW_RANGE_TOLERANCE |model(dξ) − model(0)|."""
    xi = np.linspace(0.0, limit, 2001)[1:]
    reach = limit
    for d in directions:
        exact = v0(x0 + d * xi)
        local = model(d * xi)
        bad = np.abs(exact - local) > LAW_RANGE_TOLERANCE * np.abs(local - model(0.0))
        if np.any(bad):
            reach = min(reach, float(xi[np.argmax(bad)]))
    return reach


def _extrema_1d(v0, a: float, b: float, periodic: bool, cells: int) -> list[float]:
    """Strict interior extrema of v₀ on [a, b] from the signs of differences of a fine sample
    (16 per cell), refined by the parabola through the three samples around each."""
    n = max(16 * cells, 2000)
    xs = np.linspace(a, b, n + 1)
    if periodic:
        xs = xs[:-1]
    vs = v0(xs)
    scale = max(float(np.ptp(vs)), 1e-300)
    d = np.diff(np.append(vs, vs[0])) if periodic else np.diff(vs)
    sign = np.where(np.abs(d) <= 1e-12 * scale, 0, np.sign(d))
    h = xs[1] - xs[0]
    out = []
    m = sign.size
    for i in range(m if periodic else m - 1):
        s0, s1 = sign[i], sign[(i + 1) % m]
        if s0 != 0 and s1 != 0 and s0 != s1:
            j = (i + 1) % xs.size  # the sample between the two differences
            f0, f1, f2 = vs[i], vs[j], vs[(j + 1) % xs.size]
            denom = f0 - 2 * f1 + f2
            shift = 0.5 * (f0 - f2) / denom if denom != 0 else 0.0
            x = xs[j] + h * float(np.clip(shift, -1.0, 1.0))
            if periodic:
                x = a + (x - a) % (b - a)
            out.append(x)
    return out


def seeds_1d(
    *,
    initial: Callable[[np.ndarray], np.ndarray],
    traction: Callable[[np.ndarray], np.ndarray],
    density: Callable[[np.ndarray], np.ndarray],
    domain: tuple[float, float],
    cells: int,
    ends: tuple[End, End],
    gravity: float = 0.0,
    axis: bool = False,
) -> list[Seed]:
    """The seeds of a channel or pipe: interior extrema of v₀, free ends with a slope,
    frictional walls that start at v₀'s value, and a pipe's axis (module docstring).

    ``initial``, ``traction`` (γσ), ``density`` are vectorised callables of x; ``axis``: the
    left end is a round pipe's axis r = 0 (``initial`` is then read at |r|).
    """
    a, b = domain
    length = b - a
    periodic = ends[0].type == "periodic"
    h = 1e-3 * length
    seeds: list[Seed] = []
    for x0 in _extrema_1d(initial, a, b, periodic, cells):
        if axis and x0 - a < 2 * h:
            continue  # the axis is its own seed below
        curvature = _curvature(initial, x0, h)
        c2 = abs(curvature) / 2.0
        v_top = _one(initial, x0)
        if _degenerate(curvature, v_top, h):
            seeds.append(Seed("extremum", x0, "half_width", None, None, None,
                              note="degenerate extremum (v0'' = 0): no closed-form law"))  # fmt: skip
            continue
        reach = _model_range(initial, x0, _parabola(v_top, curvature), (-1, 1), 0.5 * length)
        tr, rho = _one(traction, x0), _one(density, x0)
        seeds.append(Seed("extremum", x0, "half_width", 1.0 / 3.0,
                          float(np.cbrt(3 * tr / (2 * rho * c2))), _LAWS["extremum"],
                          law_range=reach))  # fmt: skip
    if axis:
        c = _curvature(initial, a, h)
        k = abs(c) / 2.0
        v_top = _one(initial, a)
        if not _degenerate(c, v_top, h):
            reach = _model_range(initial, a, _parabola(v_top, c), (1,), length)
            pre = float(np.cbrt(2 * _one(traction, a) / (_one(density, a) * k)))
            seeds.append(Seed("axis", a, "radius", 1.0 / 3.0, pre, _LAWS["axis"],
                              law_range=reach, side="left"))  # fmt: skip
    if periodic:
        return seeds
    for side, x_w, end, inward in (("left", a, ends[0], 1.0), ("right", b, ends[1], -1.0)):
        if axis and side == "left":
            continue
        s = _end_slope(initial, x_w, inward, h)
        if s == 0:
            continue
        v_w = _one(initial, x_w)
        line = lambda d, v=v_w, s=s: v + s * d  # noqa: E731
        reach = _model_range(initial, x_w, line, (inward,), length)
        tr, rho = _one(traction, x_w), _one(density, x_w)
        if end.type == "free":
            seeds.append(Seed("free_end", x_w, "width", 0.5,
                              float(np.sqrt(2 * tr / (rho * abs(s)))), _LAWS["free_end"],
                              law_range=reach, side=side))  # fmt: skip
            continue
        if end.type != "frictional" or abs(end.velocity - v_w) > 1e-9 * max(abs(v_w), 1.0):
            continue  # the material slips on the wall from the start: no plug grows there
        accel = gravity + np.sign(s) * _end_slope(traction, x_w, inward, h) / rho
        rate = (-accel if side == "left" else accel) / s
        note = None
        if not end.steady:
            note = "the wall's velocity changes in time: no closed-form law"
        elif rate <= 0:
            note = "the outer flow moves away from the wall's speed: no plug grows there"
        elif end.capacity < tr * (1.0 - 1e-12):
            note = "the wall cannot hold the plug (gamma_w < gamma): it slides, no closed form"
        if note is not None:
            seeds.append(Seed("wall", x_w, "width", None, None, None, note=note, side=side))
        else:
            seeds.append(Seed("wall", x_w, "width", 1.0, float(rate), _LAWS["wall"],
                              law_range=reach, side=side))  # fmt: skip
    return seeds


# --- matching, windows and the summary entries --------------------------------------------
def _first_event(events: list, kinds: tuple[str, ...] = ("merge", "split")) -> dict[int, float]:
    """The time of each plug's first event of the given kinds."""
    first: dict[int, float] = {}
    for t, kind, ids in events:
        if kind in kinds:
            for pid in ids:
                first.setdefault(int(pid), float(t))
    return first


def _by_id(rows: list[dict[str, float]]) -> dict[int, list[dict[str, float]]]:
    by_id: dict[int, list[dict[str, float]]] = {}
    for r in rows:
        by_id.setdefault(int(r["plug_id"]), []).append(r)
    return {pid: sorted(recs, key=lambda r: r["time"]) for pid, recs in sorted(by_id.items())}


def _match(seed_covers: Callable[[dict[str, float]], float | None],
           by_id: dict[int, list[dict[str, float]]]) -> int | None:  # fmt: skip
    """The plug that grew from a seed: of the plugs whose first record covers the seed
    (``seed_covers`` returns a distance, or None), the first born, then the nearest."""
    best = None
    for pid, recs in by_id.items():
        d = seed_covers(recs[0])
        if d is not None:
            key = (recs[0]["time"], d)
            if best is None or key < best[0]:
                best = (key, pid)
    return None if best is None else best[1]


def _window(recs, *, stop: float, ends_it: Callable[[dict[str, float]], str | None],
            min_cells: int) -> tuple[list[dict[str, float]], str]:  # fmt: skip
    """The records of the fit window and what ended it ("merge or split", "wall", "fills",
    "end of run")."""
    use = []
    # a plug that merges into an older one has no record at the merge: its event ends it
    reason = "merge or split" if np.isfinite(stop) else "end of run"
    for r in recs:
        if r["time"] >= stop:
            reason = "merge or split"
            break
        why = ends_it(r)
        if why is not None:
            reason = why
            break
        if r["time"] > 0 and r["cells"] >= min_cells:
            use.append(r)
    return use, reason


def _entry(pid: int, seed: Seed, origin, use, window_end: str, size: np.ndarray,
           uncertainty: float) -> dict[str, object]:  # fmt: skip
    """One summary.json entry: the fit over the window, and the verdict against the law."""
    t = np.array([r["time"] for r in use])
    fit = fit_power_law(t, size, uncertainty)
    # an edge rule errs the same way at every snapshot: besides the scatter, the fit carries
    # the shift that a common bias of ± uncertainty in every size gives it
    shifted = [fit_power_law(t, np.maximum(size + d, 1e-300), uncertainty)
               for d in (-uncertainty, uncertainty)]  # fmt: skip
    beta_sys = max(abs(f.exponent - fit.exponent) for f in shifted)
    pre_sys = max(abs(f.prefactor - fit.prefactor) for f in shifted)
    beta_err = float(np.hypot(fit.exponent_error, beta_sys))
    pre_err = float(np.hypot(fit.prefactor_error, pre_sys))
    entry: dict[str, object] = {
        "plug_id": pid,
        "kind": {"extremum": "interior", "free_end": "wall"}.get(seed.kind, seed.kind),
        "seed": seed.kind,
        "origin": origin,
        "size": seed.measure,
        "fit_exponent": fit.exponent,
        "fit_exponent_error": beta_err,
        "fit_prefactor": fit.prefactor,
        "fit_prefactor_error": pre_err,
        "fit_points": fit.points,
        "fit_time_range": [float(t[0]), float(t[-1])],
        "window_end": window_end,
        "size_uncertainty": uncertainty,
        "analytic_exponent": seed.exponent,
        "analytic_prefactor": seed.prefactor,
        "analytic_law": seed.law,
        "prefactor_at_analytic_exponent": None,
        "prefactor_at_analytic_exponent_error": None,
        "law_range": None if not np.isfinite(seed.law_range) else seed.law_range,
        "law_status": "no law",
        "law_note": seed.note,
    }
    if seed.exponent is None:
        return entry
    off = [abs(fit.exponent - seed.exponent) / beta_err]
    if seed.prefactor is not None:
        a_fix, a_err = prefactor_at_exponent(t, size, uncertainty, seed.exponent)
        a_sys = max(abs(prefactor_at_exponent(t, np.maximum(size + d, 1e-300), uncertainty,
                                              seed.exponent)[0] - a_fix)
                    for d in (-uncertainty, uncertainty))  # fmt: skip
        a_err = float(np.hypot(a_err, a_sys))
        entry["prefactor_at_analytic_exponent"] = a_fix
        entry["prefactor_at_analytic_exponent_error"] = a_err
        off.append(abs(a_fix - seed.prefactor) / a_err)
    if beta_err > INFORMATIVE_ERROR * seed.exponent:
        entry["law_status"] = "inconclusive"
        entry["law_note"] = (
            f"the exponent is known only to ± {beta_err:.2g}, too loosely to test the "
            f"law (too few snapshots, or a plug too small for the grid)"
        )
        return entry
    if max(off) <= AGREEMENT_SIGMAS:
        entry["law_status"] = "agrees"
        return entry
    entry["law_status"] = "disagrees"
    largest = float(np.max(size))
    if largest > seed.law_range:
        entry["law_note"] = (
            f"the law is the small-size limit: the plug's {seed.measure} reaches "
            f"{largest:.3g} in the window, beyond {seed.law_range:.3g}, where v0 departs from "
            f"its local model by more than {LAW_RANGE_TOLERANCE:.0%}"
        )
    else:
        entry["law_note"] = (
            f"the fit is {max(off):.1f} standard errors from the law inside the law's range "
            f"(grid too coarse for the plug, or a flow the law does not describe)"
        )
    return entry


def fit_growth(
    rows: list[dict[str, float]],
    events: list,
    *,
    initial: Callable[[np.ndarray], np.ndarray],
    traction: Callable[[np.ndarray], np.ndarray],
    density: Callable[[np.ndarray], np.ndarray],
    domain: tuple[float, float],
    dx: float,
    ends: tuple[End, End],
    gravity: float = 0.0,
    axis: bool = False,
) -> list[dict[str, object]]:
    """Growth fits of a channel's or pipe's plugs, one entry per plug grown from a seed
    (:func:`seeds_1d`), over its window, against its law (module docstring).

    ``rows``: plug records (time, plug_id, left, right, width, cells, at_wall); ``events``:
    (time, kind, ids); ``dx``: the cell size (size uncertainty and matching);
    ``axis``: the left end is a round pipe's axis (its plug is fitted by its radius).
    """
    a, b = domain
    cells = int(round((b - a) / dx))
    periodic = ends[0].type == "periodic"
    by_id = _by_id(rows)
    stop_at = _first_event(events)
    results = []
    for seed in seeds_1d(initial=initial, traction=traction, density=density, domain=domain,
                         cells=cells, ends=ends, gravity=gravity, axis=axis):  # fmt: skip
        x_s = float(seed.position)  # type: ignore[arg-type]
        if seed.kind == "extremum":

            def covers(r, x_s=x_s):
                c = _centre(r, domain, periodic)
                d = abs(c - x_s)
                if periodic:
                    d = min(d, b - a - d)
                return d if d <= 0.5 * r["width"] + dx and not r["at_wall"] else None
        else:

            def covers(r, x_s=x_s, side=seed.side):
                edge = r["left"] if side == "left" else r["right"]
                return abs(edge - x_s) if abs(edge - x_s) <= 0.5 * dx else None

        pid = _match(covers, by_id)
        if pid is None:
            continue
        recs = by_id[pid]

        def ends_it(r, seed=seed):
            if r["cells"] >= cells - 1:
                return "fills"
            if seed.kind == "extremum" and r["at_wall"]:
                return "wall"
            if seed.kind != "extremum":  # an end's plug reaching the other end fills it
                other = r["right"] if seed.side == "left" else r["left"]
                if abs(other - (b if seed.side == "left" else a)) <= 0.5 * dx and not periodic:
                    return "fills"
            return None

        use, reason = _window(recs, stop=stop_at.get(pid, np.inf), ends_it=ends_it,
                              min_cells=MIN_FIT_CELLS)  # fmt: skip
        if len(use) < MIN_FIT_POINTS:
            continue
        if seed.kind == "extremum":
            size = np.array([r["width"] for r in use]) / 2.0
            origin = _centre(recs[0], domain, periodic)
        elif seed.kind == "axis":
            size = np.array([r["right"] for r in use]) - a
            origin = a
        else:
            size = np.array([r["width"] for r in use])
            origin = x_s
        # an interior plug's half-width carries two edges (½(δ + δ)), an end's size one
        results.append(_entry(pid, seed, float(origin), use, reason, size,
                              EDGE_UNCERTAINTY * dx))  # fmt: skip
    return sorted(results, key=lambda e: e["plug_id"])


def _centre(rec: dict[str, float], domain: tuple[float, float], periodic: bool) -> float:
    left, right = rec["left"], rec["right"]
    if periodic and left > right:  # across the seam
        length = domain[1] - domain[0]
        c = 0.5 * (left + right + length)
        return c - length if c >= domain[1] else c
    return 0.5 * (left + right)


# --- 2D: the duct's cross-section ---------------------------------------------------------
def _hessian(v0: Callable[..., np.ndarray], x: float, y: float, h: float) -> np.ndarray:
    """2×2 Hessian of v₀(x, y) by central differences of step h."""
    f = lambda dx, dy: float(v0(np.array([x + dx]), np.array([y + dy]))[0])  # noqa: E731
    fxx = (f(h, 0) - 2 * f(0, 0) + f(-h, 0)) / h**2
    fyy = (f(0, h) - 2 * f(0, 0) + f(0, -h)) / h**2
    fxy = (f(h, h) - f(h, -h) - f(-h, h) + f(-h, -h)) / (4 * h**2)
    return np.array([[fxx, fxy], [fxy, fyy]])


def _gradient(v0, x: float, y: float, h: float) -> np.ndarray:
    f = lambda dx, dy: float(v0(np.array([x + dx]), np.array([y + dy]))[0])  # noqa: E731
    return np.array([(f(h, 0) - f(-h, 0)) / (2 * h), (f(0, h) - f(0, -h)) / (2 * h)])


def seeds_2d(
    *,
    initial: Callable[..., np.ndarray],
    traction: Callable[..., np.ndarray],
    density: Callable[..., np.ndarray],
    mask: np.ndarray,
    X: np.ndarray,
    Y: np.ndarray,
    cell_size: float,
    extent: float,
) -> list[Seed]:
    """Interior extrema of v₀ in a section: cells strictly above (below) their 8 neighbours,
    all inside, refined by Newton steps on v₀; the law from the Hessian (module docstring).

    ``mask``: the cells inside; ``X``, ``Y``: the cell centres, arrays of the mask's shape;
    ``cell_size``: h; ``extent``: the section's size (difference steps and the law's range).
    """
    v = np.where(mask, initial(X, Y), np.nan)
    h = 1e-3 * extent
    seeds: list[Seed] = []
    inner = mask & (ndimage.minimum_filter(mask.astype(int), size=3, mode="constant") == 1)
    for sign, filt in ((1.0, ndimage.maximum_filter), (-1.0, ndimage.minimum_filter)):
        filled = np.where(mask, v, -np.inf if sign > 0 else np.inf)
        peak = inner & (filled == filt(filled, size=3, mode="nearest"))
        # strict: at least one neighbour differs (a plateau is a plug at t = 0, not a seed)
        flat = ndimage.maximum_filter(filled, size=3) == ndimage.minimum_filter(filled, size=3)
        for idx in zip(*np.nonzero(peak & ~flat), strict=True):
            x0, y0 = float(X[idx]), float(Y[idx])
            for _ in range(4):  # Newton on ∇v₀ = 0 from the cell centre
                hess = _hessian(initial, x0, y0, h)
                if abs(np.linalg.det(hess)) < 1e-300:
                    break
                dx0, dy0 = np.linalg.solve(hess, _gradient(initial, x0, y0, h))
                if np.hypot(dx0, dy0) > cell_size:
                    break  # not converging to a point in this cell: keep the cell centre
                x0, y0 = x0 - dx0, y0 - dy0
            # an extremum between cells ties them: keep one seed per point
            if all(np.hypot(x0 - sd.position[0], y0 - sd.position[1]) > cell_size
                   for sd in seeds):  # fmt: skip
                seeds.append(_seed_2d(initial, traction, density, x0, y0, h, extent))
    return seeds


def _seed_2d(initial, traction, density, x0, y0, h, extent) -> Seed:
    eig = np.linalg.eigvalsh(_hessian(initial, x0, y0, h))
    v_top = float(initial(np.array([x0]), np.array([y0]))[0])
    scale = max(abs(v_top), 1.0)
    definite = bool(np.all(eig < 0) or np.all(eig > 0))
    if not definite or np.min(np.abs(eig)) * h**2 <= 1e-9 * scale:
        return Seed("extremum", (x0, y0), "equivalent_radius", None, None, None,
                    note="degenerate or saddle extremum: no closed-form law")  # fmt: skip
    # the range of the local paraboloid: along the 8 directions of the grid and the axes of H
    hess = _hessian(initial, x0, y0, h)
    reach = np.inf
    for angle in np.linspace(0.0, np.pi, 8, endpoint=False):
        e = np.array([np.cos(angle), np.sin(angle)])
        curv = float(e @ hess @ e) / 2.0
        along = lambda s, e=e: initial(x0 + s * e[0], y0 + s * e[1])  # noqa: E731
        model = lambda s, c=curv: v_top + c * s**2  # noqa: E731
        reach = min(reach, _model_range(along, 0.0, model, (-1, 1), 0.5 * extent))
    if abs(eig[0] - eig[1]) <= 1e-4 * np.max(np.abs(eig)):
        k = 0.5 * float(np.mean(np.abs(eig)))
        tr = float(traction(np.array([x0]), np.array([y0]))[0])
        rho = float(density(np.array([x0]), np.array([y0]))[0])
        return Seed("extremum", (x0, y0), "equivalent_radius", 1.0 / 3.0,
                    float(np.cbrt(2 * tr / (rho * k))), _LAWS["isotropic"], law_range=reach)  # fmt: skip
    return Seed("extremum", (x0, y0), "equivalent_radius", 1.0 / 3.0, None, _LAWS["elliptic"],
                law_range=reach)  # fmt: skip


def fit_growth_2d(
    rows: list[dict[str, float]],
    events: list,
    *,
    initial: Callable[..., np.ndarray],
    traction: Callable[..., np.ndarray],
    density: Callable[..., np.ndarray],
    mask: np.ndarray,
    X: np.ndarray,
    Y: np.ndarray,
    cell_size: float,
    extent: float,
) -> list[dict[str, object]]:
    """Growth fits R_eq = A t^β of a duct's plugs (equivalent radius √(area/π)) grown from
    an interior extremum of v₀ (:func:`seeds_2d`), over the window from their first record to
    their first merge or split, their first touch of the wall, or the plug filling the
    section; against the law (module docstring).  A plug by the wall (a stagnant zone) has no
    seed and is not fitted.
    """
    by_id = _by_id(rows)
    stop_at = _first_event(events)
    inside = int(np.count_nonzero(mask))
    results = []
    for seed in seeds_2d(initial=initial, traction=traction, density=density, mask=mask,
                         X=X, Y=Y, cell_size=cell_size, extent=extent):  # fmt: skip
        x_s, y_s = seed.position  # type: ignore[misc]

        def covers(r, x_s=x_s, y_s=y_s):
            d = float(np.hypot(r["centroid_x"] - x_s, r["centroid_y"] - y_s))
            ok = d <= r["equivalent_radius"] + cell_size and not r["touches_wall"]
            return d if ok else None

        pid = _match(covers, by_id)
        if pid is None:
            continue

        def ends_it(r):
            if r["cells"] >= inside:
                return "fills"
            return "wall" if r["touches_wall"] else None

        use, reason = _window(by_id[pid], stop=stop_at.get(pid, np.inf), ends_it=ends_it,
                              min_cells=MIN_FIT_CELLS_2D)  # fmt: skip
        if len(use) < MIN_FIT_POINTS:
            continue
        # the sub-cell radius (level set of the outer field) where the table has it
        key = "subcell_equivalent_radius" if "subcell_equivalent_radius" in use[0] else (
            "equivalent_radius")  # fmt: skip
        size = np.array([r[key] for r in use])
        first = by_id[pid][0]
        edge = SUBCELL_EDGE_UNCERTAINTY if key.startswith("subcell") else EDGE_UNCERTAINTY
        entry = _entry(pid, seed, [float(first["centroid_x"]), float(first["centroid_y"])],
                       use, reason, size, edge * cell_size)  # fmt: skip
        entry["size"] = key
        results.append(entry)
    return sorted(results, key=lambda e: e["plug_id"])
