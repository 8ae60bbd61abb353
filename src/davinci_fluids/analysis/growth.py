"""Growth-law fits of plugs, with the analytic law where the case has one.

A plug nucleated at a non-degenerate interior maximum or minimum grows as
l = A t^{1/3} with A = (3γσ/(2ρ c₂))^{1/3}, c₂ = |v₀''|/2 — (PlugPosition) read with α
(THEORY.md §2.4, §4.2).  A plug at a free end, where v₀ has slope s, grows as
w = (2γσ/(ρ|s|))^{1/2} t^{1/2} (see :func:`davinci_fluids.analytic.free_end_plug_width`).
Both are fitted as straight lines in log–log coordinates on the plug's life before any merge,
using only snapshots where the plug spans enough cells to be resolved.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: fewest cells a plug must span for its size to enter a fit
MIN_FIT_CELLS = 8


def _curvature(v0: Callable[[np.ndarray], np.ndarray], x: float, h: float) -> float:
    """Second derivative of the initial profile at x by a 4th-order central difference."""
    pts = x + h * np.array([-2.0, -1.0, 0.0, 1.0, 2.0])
    vals = v0(pts)
    return float((-vals[0] + 16 * vals[1] - 30 * vals[2] + 16 * vals[3] - vals[4]) / (12 * h**2))


def _slope(v0: Callable[[np.ndarray], np.ndarray], x: float, h: float) -> float:
    pts = x + h * np.array([-2.0, -1.0, 1.0, 2.0])
    vals = v0(pts)
    return float((vals[0] - 8 * vals[1] + 8 * vals[2] - vals[3]) / (12 * h))


def fit_growth(
    rows: list[dict[str, float]],
    events: list,
    *,
    initial: Callable[[np.ndarray], np.ndarray],
    traction: Callable[[np.ndarray], np.ndarray],
    density: Callable[[np.ndarray], np.ndarray],
    domain: tuple[float, float],
    dx: float,
    periodic: bool,
    free_ends: tuple[bool, bool] = (True, True),
    axis: bool = False,
) -> list[dict[str, object]]:
    """One entry per plug that grew from an extremum or a free end.

    Parameters
    ----------
    rows
        Plug records (time, plug_id, left, right, width, cells, at_wall, ...).
    events
        (time, kind, ids) tuples; a plug's fit stops at its first merge.
    initial, traction, density
        v₀(x), γσ_xx(x) and ρ(x) as vectorised callables, for the analytic prefactors.
    domain, dx, periodic
        The channel, for locating wall plugs and the finite-difference step.
    free_ends
        Whether the (left, right) ends are free; the t^{1/2} law holds only there.
    axis
        The left end is the axis r = 0 of a round pipe (the radial reduction).  A plug on the
        axis is fitted by its radius, against the axisymmetric law with the outer flow
        included, R = (2γp t/(ρk))^{1/3} for v₀ ≈ U − k r² (docs/axisymmetric.md).

    Returns
    -------
    list of dicts: plug_id, kind ("interior" or "wall"), size measure, fitted exponent and
    prefactor with the number of points and time range, and analytic exponent/prefactor
    (None where there is no closed form, e.g. a degenerate extremum).
    """
    merged_at: dict[int, float] = {}
    for t, kind, ids in events:
        if kind == "merge":
            for pid in ids:
                merged_at.setdefault(pid, t)
    by_id: dict[int, list[dict[str, float]]] = {}
    for r in rows:
        by_id.setdefault(int(r["plug_id"]), []).append(r)
    results = []
    a, b = domain
    h = 1e-3 * (b - a)
    for pid, recs in sorted(by_id.items()):
        recs = sorted(recs, key=lambda r: r["time"])
        first = recs[0]
        if len(recs) < 3:
            continue
        at_wall = bool(first["at_wall"])
        on_axis = axis and first["left"] <= a + 0.5 * dx
        if not on_axis and first["cells"] > max(4 * MIN_FIT_CELLS, 0.05 * (b - a) / dx):
            continue  # born large (a plateau, a split, a column at rest): not grown from a point
        stop = merged_at.get(pid, np.inf)
        use = [
            r for r in recs
            if r["time"] > 0 and r["time"] < stop and r["cells"] >= MIN_FIT_CELLS
            and (at_wall or not r["at_wall"])
        ]  # fmt: skip
        if len(use) < 3:
            continue
        t = np.array([r["time"] for r in use])
        if on_axis:
            fit = _axis_fit(pid, t, use, initial, traction, density, a, h)
            if fit is not None:
                results.append(fit)
            continue
        if at_wall:
            size = np.array([r["width"] for r in use])
            measure = "width"
            at_left = abs(first["left"] - a) < abs(first["right"] - b)
            x_wall = a if at_left else b
            x_probe = min(max(x_wall, a + 2 * h), b - 2 * h)
            s = _slope(initial, x_probe, h)
            tr, rho = float(traction(np.array([x_wall]))[0]), float(density(np.array([x_wall]))[0])
            free = free_ends[0] if at_left else free_ends[1]
            analytic = (
                (0.5, float(np.sqrt(2 * tr / (rho * abs(s))))) if s != 0 and free else (None, None)
            )
            origin = x_wall
        else:
            size = np.array([r["width"] for r in use]) / 2.0
            measure = "half_width"
            origin = _centre(first, (a, b), periodic)
            local = _local_parabola(initial, traction, density, origin, h)
            analytic = (None, None)
            if local is not None:
                c2, tr, rho = local
                analytic = (1.0 / 3.0, float(np.cbrt(3 * tr / (2 * rho * c2))))
        law = _LAWS["wall" if at_wall else "interior"] if analytic[0] else None
        results.append(_fit_record(pid, at_wall, float(origin), measure, t, size, analytic, law))
    return results


def _local_parabola(initial, traction, density, x: float, h: float):
    """``(c₂, γσ, ρ)`` at an extremum x, with v₀ ≈ v₀(x) − c₂ (ξ − x)²; ``None`` if degenerate.

    A curvature below the round-off of the difference formula means a degenerate extremum (no
    closed-form prefactor).
    """
    c2 = abs(_curvature(initial, x, h)) / 2.0
    scale = max(abs(float(initial(np.array([x]))[0])), 1.0)
    if c2 * h**2 < 1e-9 * scale:
        return None
    return c2, float(traction(np.array([x]))[0]), float(density(np.array([x]))[0])


def _axis_fit(pid, t, use, initial, traction, density, r0, h) -> dict[str, object] | None:
    """The fit of a plug on a round pipe's axis (its radius), with the axisymmetric law.

    ``None`` (no entry) when the axis plug did not grow from the maximum: a flat top
    (degenerate curvature), or a plug already well above the law at its first record (a
    plateau).  The channel's "born large" cell count does not apply here: with snapshots a few
    steps apart, a plug on the axis of a fine radial grid spans many cells at its first record
    while following the law.
    """
    size = np.array([r["right"] for r in use]) - r0
    # v₀ is even in r on a smooth radial profile, so the centred stencil across the axis holds
    local = _local_parabola(initial, traction, density, r0, h)
    if local is None:
        return None
    k, tr, rho = local
    prefactor = float(np.cbrt(2 * tr / (rho * k)))
    if size[0] > 1.5 * prefactor * t[0] ** (1.0 / 3.0):
        return None
    return _fit_record(pid, False, float(r0), "radius", t, size, (1.0 / 3.0, prefactor),
                       _LAWS["axis"], kind="axis")  # fmt: skip


def _fit_record(pid, at_wall, origin, measure, t, size, analytic, law,
                kind: str | None = None) -> dict[str, object]:  # fmt: skip
    """Least-squares line in log–log coordinates, as one summary.json entry."""
    slope, intercept = np.polyfit(np.log(t), np.log(size), 1)
    return {
        "plug_id": pid,
        "kind": kind or ("wall" if at_wall else "interior"),
        "origin": origin,
        "size": measure,
        "fit_exponent": float(slope),
        "fit_prefactor": float(np.exp(intercept)),
        "fit_points": int(len(t)),
        "fit_time_range": [float(t[0]), float(t[-1])],
        "analytic_exponent": analytic[0],
        "analytic_prefactor": analytic[1],
        "analytic_law": law,
    }


_LAWS = {
    "interior": "small-time law of the local parabola: l = (3 gamma sigma t / (2 rho c2))^(1/3)",
    "wall": "free end, small-time law: w = (2 gamma sigma t / (rho |v0'|))^(1/2)",
    "axis": "round pipe, outer flow included: R = (2 gamma p t / (rho k))^(1/3), v0 ~ U - k r^2",
}


def _centre(rec: dict[str, float], domain: tuple[float, float], periodic: bool) -> float:
    left, right = rec["left"], rec["right"]
    if periodic and left > right:  # across the seam
        length = domain[1] - domain[0]
        c = 0.5 * (left + right + length)
        return c - length if c >= domain[1] else c
    return 0.5 * (left + right)


#: fewest cells a 2D plug must cover for its equivalent radius to enter a fit
MIN_FIT_CELLS_2D = 12


def _hessian(v0: Callable[..., np.ndarray], x: float, y: float, h: float) -> np.ndarray:
    """2×2 Hessian of v₀(x, y) by central differences of step h."""
    f = lambda dx, dy: float(v0(np.array([x + dx]), np.array([y + dy]))[0])  # noqa: E731
    fxx = (f(h, 0) - 2 * f(0, 0) + f(-h, 0)) / h**2
    fyy = (f(0, h) - 2 * f(0, 0) + f(0, -h)) / h**2
    fxy = (f(h, h) - f(h, -h) - f(-h, h) + f(-h, -h)) / (4 * h**2)
    return np.array([[fxx, fxy], [fxy, fyy]])


def fit_growth_2d(
    rows: list[dict[str, float]],
    events: list,
    *,
    initial: Callable[..., np.ndarray],
    traction: Callable[..., np.ndarray],
    density: Callable[..., np.ndarray],
    cell_size: float,
    extent: float,
) -> list[dict[str, object]]:
    """Growth fits R_eq = A t^β of the duct's plugs (equivalent radius √(area/π)).

    A plug that nucleates at a non-degenerate interior extremum grows as t^{1/3} with a
    self-similar shape (THEORY.md §4.4).  Where the extremum is isotropic,
    v₀ ≈ U − k r², the prefactor is known with the outer flow included (the axisymmetric
    law, docs/axisymmetric.md): R³ = 2γp t/(ρk), i.e. R³ = 2γp x₀² t/(ρα) for
    v₀ = U − α r²/x₀².  For an elliptic extremum only the exponent is analytic.  Plugs at
    the wall (stagnant zones, wall plugs) are fitted without an analytic law.

    Parameters
    ----------
    rows
        2D plug records (time, plug_id, area, equivalent_radius, centroid_x, centroid_y,
        cells, touches_wall, ...).
    events
        (time, kind, ids); a plug's fit stops at its first merge.
    initial, traction, density
        v₀(x, y), γp(x, y) and ρ(x, y), vectorised.
    cell_size, extent
        Grid spacing h and the section's size (for the difference step and "born large").
    """
    merged_at: dict[int, float] = {}
    for t, kind, ids in events:
        if kind in ("merge", "split"):
            for pid in ids:
                merged_at.setdefault(int(pid), t)
    by_id: dict[int, list[dict[str, float]]] = {}
    for r in rows:
        by_id.setdefault(int(r["plug_id"]), []).append(r)
    results = []
    h = 1e-3 * extent
    for pid, recs in sorted(by_id.items()):
        recs = sorted(recs, key=lambda r: r["time"])
        first = recs[0]
        at_wall = bool(first["touches_wall"])
        if first["cells"] > 16 * MIN_FIT_CELLS_2D:
            continue  # born large (a column at rest, a split): not grown from a point
        stop = merged_at.get(pid, np.inf)
        use = [
            r for r in recs
            if 0 < r["time"] < stop and r["cells"] >= MIN_FIT_CELLS_2D
            and (at_wall or not r["touches_wall"])
        ]  # fmt: skip
        if len(use) < 3:
            continue
        t = np.array([r["time"] for r in use])
        size = np.array([r["equivalent_radius"] for r in use])
        x0, y0 = float(first["centroid_x"]), float(first["centroid_y"])
        analytic: tuple[float | None, float | None] = (None, None)
        law = None
        if not at_wall:
            eig = np.linalg.eigvalsh(_hessian(initial, x0, y0, h))
            scale = max(abs(float(initial(np.array([x0]), np.array([y0]))[0])), 1.0)
            definite = np.all(eig < 0) or np.all(eig > 0)
            if definite and np.min(np.abs(eig)) * h**2 > 1e-9 * scale:
                analytic = (1.0 / 3.0, None)
                law = "non-degenerate extremum: R ~ t^(1/3), self-similar shape"
                if abs(eig[0] - eig[1]) <= 1e-4 * np.max(np.abs(eig)):
                    k = 0.5 * float(np.mean(np.abs(eig)))
                    tr = float(traction(np.array([x0]), np.array([y0]))[0])
                    rho = float(density(np.array([x0]), np.array([y0]))[0])
                    analytic = (1.0 / 3.0, float(np.cbrt(2 * tr / (rho * k))))
                    law = "isotropic extremum v0 = U - k r^2: R^3 = 2 gamma p t / (rho k)"
        results.append(
            _fit_record(pid, at_wall, [x0, y0], "equivalent_radius", t, size, analytic, law)
        )
    return results
