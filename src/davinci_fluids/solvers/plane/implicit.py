r"""The implicit step of the plane: pressure, gravity, friction and walls in one convex problem.

Given the density ρ^n and the face velocities w after transport (plus the body-force impulse),
the new face velocities v minimise (docs/plane.md, "The implicit step")

.. math::

    J(v) = ½‖v − w‖²_M + G(Δt\,D v)
          + Δt \sum_{nodes} c_n\, κ_n |B v|_n
          + Δt \sum_{wall faces} γ_w σ_{nn} ℓ |v_t − V_w|,

- ``M``: face masses ``ρ_face hx hy`` (ρ_face the mean of the two cells);
- ``D v = div(ρ̂ v)``: the conservative mass flux with the upwinded (MUSCL) face density ρ̂
  of ρ^n, so ``ρ^{n+1} = ρ^n − Δt D v`` (Continuity);
- ``G``: the change of stored and potential energy (:class:`StoredEnergy`), +∞ unless
  ``0 ≤ ρ^{n+1} < ρ_c``; its gradient is the force ``−ρ̂ ∇(h(ρ^{n+1}) + φ)``, i.e. the
  pressure gradient ``−∇P`` (ρ∇h = ∇P) and gravity ``ρ g``, implicit in ρ^{n+1};
- ``|B v|_n``: the node groups of the strain-rate norm (:meth:`MacLayout.strain_operator`),
  weights ``κ_n = √2 γ p_n hx hy (n/4)`` with ``p_n`` the mean normal stress of the cells
  around the node (P(ρ^n) plus the isotropic part of σ⁰), lagged;
- ``c_n``: 1 for ``closure = "strain_rate"`` (τ = √2γp D/|D|, THEORY.md §6); for
  ``closure = "paper"``, ``√2|D|/|G|`` of the previous outer iterate (where G = 0,
  the value just outside the plug: :func:`_paper_coefficient`), so
  that ``c √2 γ p D/|D| = 2γp D/|G|`` at the fixed point (THEORY.md §6);
- walls: Coulomb traction ``γ_w σ_nn`` against the slip ``v_t − V_w`` of the tangential
  velocity next to a frictional wall (``σ_nn = P + σ⁰_nn`` of the wall cells).

``J`` is strongly convex in the M norm, so the step has one solution, found by the certified
dual solver :func:`~davinci_fluids.prox.primal_dual.solve_certified` to a relative duality
gap, with the friction block of the dual weighted against the pressure block
(:func:`friction_block_scale`, a diagonal preconditioner of the dual).  Energy: comparing ``J(v)`` with ``J(0)`` gives ``E^{n+1} ≤ E^n + work − Δt·F(v)``: the
step never creates energy (its numerical dissipation is ``½‖v − w‖²_M`` and the convexity
defect of G, both ≥ 0).  Well-balance: a state with ``v = 0`` optimal (a discrete hydrostatic
or frictionally held state) is reproduced exactly by the next step, for every Δt, since the
optimality condition at ``v = 0`` does not involve Δt.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.ndimage import distance_transform_edt

from davinci_fluids.prox.operators import GroupNorm, WallTerm
from davinci_fluids.prox.primal_dual import solve_certified
from davinci_fluids.solvers.plane._dual_kernel import compile_inner_loop
from davinci_fluids.solvers.plane.energy import StoredEnergy
from davinci_fluids.solvers.plane.mac import (
    MacLayout,
    SparseOperator,
    StrainOperator,
    face_neighbours,
)
from davinci_fluids.solvers.plane.rigid import certified_strain_error, rigid_polish

#: machine epsilon of float64
EPS = float(np.finfo(float).eps)

#: sides of the rectangle in the order the wall terms are stacked
SIDES = ("left", "right", "bottom", "top")

#: the friction blocks' dual (node groups and walls) is scaled so that the node groups' row-sum
#: bound (:func:`dual_row_bound`) is this many times the pressure block's.  Chosen by
#: measurement on the plane's examples, two of the behaviour configs, the benchmark's bump and
#: two stiff settling boxes (benchmarks/RESULTS.md, "Dual block balance and extrapolated warm
#: starts", stop 21): geometric mean of the iterations 0.86, 0.75, 0.74 of the unbalanced
#: count at 3, 8, 12; at 12 the settling box's tolerance-1e-4 run was less accurate, and at 40
#: (node groups only) the stiffest box took 2.5× more
FRICTION_BLOCK_WEIGHT = 8.0

#: the averaged primal candidate of the certified solver (``solve_certified``'s
#: ``average_checks``): the mean of the primal iterates of this many recent gap checks.
#: Measured on the benchmark bump's jamming steps at 128² (benchmarks/RESULTS.md, "The
#: jamming phase", stop 26): with 8, 24–27 % fewer iterations on the steps of 1 300–4 800
#: iterations, 1–3 % fewer on the two hardest (6 800 and 8 100); 16 and 32 gained less
AVERAGE_CHECKS = 8


def dual_row_bound(A: sp.csr_matrix, mass: np.ndarray) -> float:
    r"""An upper bound of the largest Gershgorin row sum of the block's dual Gram matrix
    ``A M⁻¹ Aᵀ``: ``max_i (|A| M⁻¹ |A|ᵀ 1)_i`` (two sparse products, not the Gram itself).

    It sets the scale of a dual block only (:func:`friction_block_scale`); the solver's step
    comes from the rigorous bound of the whole stacked operator
    (:func:`~davinci_fluids.prox.primal_dual._gram_bound`).
    """
    magnitude = abs(A)
    column = magnitude.T @ np.ones(A.shape[0])
    return float(np.max(magnitude @ (column / mass), initial=0.0))


def friction_block_scale(pressure_rows: sp.csr_matrix, friction_rows: sp.csr_matrix,
                         mass: np.ndarray, weight: float | None = FRICTION_BLOCK_WEIGHT) -> float:  # fmt: skip
    r"""The factor ``s`` by which the friction blocks' rows (the node groups and the wall
    terms) are multiplied, and their weights divided: a diagonal preconditioner of the dual.

    Both blocks come normalised to unit norm bounds, but in the M⁻¹ metric of the dual their
    curvatures differ (on the benchmark's bump the pressure rows' Gershgorin sums are 2–5.5×
    the friction rows'), so one step 1/L gave the friction dual, which takes almost all the
    iterations (10 per substep without friction, 300–580 with γ = 0.3), a step several times
    smaller than its own curvature allows.  Scaling a block of the dual by ``s`` is the same
    problem (``q_f = s q̃_f``, balls of radius ``κ/s``), with the block's step multiplied by
    ``s²``.  ``s = √(weight · b_p / b_f)`` with ``b`` the blocks' :func:`dual_row_bound`;
    ``weight = None`` (or an empty block) gives 1, the unbalanced problem.
    """
    if weight is None:
        return 1.0
    b_p = dual_row_bound(pressure_rows, mass)
    b_f = dual_row_bound(friction_rows, mass)
    if not (b_p > 0.0 and b_f > 0.0):
        return 1.0
    return float(np.sqrt(weight * b_p / b_f))


def pressure_force_speed(pressure_rows: sp.csr_matrix, mass: np.ndarray,
                         dual: np.ndarray | None, dual_size: int) -> np.ndarray:  # fmt: skip
    r"""The speed ``|M⁻¹ K_pᵀ q_p|`` [m s⁻¹] that the pressure block of ``dual`` (with its
    gravity, whose potential it carries) gives each face in one step: for the previous
    substep's dual, the velocity that the pressure gradient net of gravity changed in that
    step, or that friction held.  Zeros without a dual (the first substep) or for one whose
    size is not the step's ``dual_size`` (which the solver refuses).

    It is a floor of the step's velocity scales (the energy scale of the stopping rule, the
    rigid polish's and the plug links' thresholds: each takes the larger of its own speed and
    this one).  A floor, not a term: the block's impulse includes gravity's, which the energy
    scale already counts as ``|g| Δt``, and a flow in motion keeps the scales it had.
    Without it those scales vanish where a flow jams: in a box that has come to rest, or that
    translates as one plug along a periodic axis, the relative motion is zero while the
    pressure gradient that friction holds is not, and a gap relative to the vanishing scale
    could only be met at float64's round-off (measured on the benchmark's bump at 128², once the
    box translates as one plug: 1 228 iterations a step on average, 118 with this floor;
    benchmarks/RESULTS.md, "Jammed flows", stop 25).
    Taken from the warm start rather than from the explicit gradient of P(ρ^n), which can be
    far larger than what the implicit step realises (by the square of the acoustic Courant
    number where the law is stiff).
    """
    n_p = pressure_rows.shape[0]
    if dual is None or np.size(dual) != dual_size:
        return np.zeros_like(mass)
    q_p = np.asarray(dual, dtype=np.float64).reshape(-1)[:n_p]
    return np.abs(pressure_rows.T @ q_p) / mass


def minmod(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The minmod limiter: the smaller slope when ``a`` and ``b`` agree in sign, else 0."""
    return np.where(a * b > 0, np.where(np.abs(a) < np.abs(b), a, b), 0.0)


def upwind_face_density(layout: MacLayout, rho: np.ndarray, u: np.ndarray, w: np.ndarray,
                        order: int = 2) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    r"""The face density ρ̂ of the mass flux: the value reconstructed on the upwind side of
    each face (by the sign of the predicted velocity), piecewise linear with the minmod
    limiter (``order = 2``, second order where ρ is smooth) or constant (``order = 1``).

    The reconstruction stays between the neighbouring cell values, so ρ̂ ≥ 0; where the
    predicted velocity is exactly 0 the face takes the mean of its two cells.  Non-periodic
    box edges use a zero slope in the edge cell.
    """

    def along(field: np.ndarray, vel: np.ndarray, axis: int) -> np.ndarray:
        f = np.moveaxis(field, axis, 0)
        v = np.moveaxis(vel, axis, 0)
        n = f.shape[0]
        periodic = layout.periodic[axis]
        if periodic:
            left = np.roll(f, 1, axis=0)
            right = np.roll(f, -1, axis=0)
        else:
            left = np.concatenate([f[:1], f[:-1]])
            right = np.concatenate([f[1:], f[-1:]])
        slope = minmod(f - left, right - f) if order == 2 else np.zeros_like(f)
        high_edge = f + 0.5 * slope  # value at the cell's high face
        low_edge = f - 0.5 * slope
        lo, hi = (np.clip(c, 0, n - 1) for c in face_neighbours(n, periodic))
        from_low = high_edge[lo]
        from_high = low_edge[hi]
        mean = 0.5 * (f[lo] + f[hi])
        out = np.where(v > 0, from_low, np.where(v < 0, from_high, mean))
        return np.moveaxis(out, 0, axis)

    return along(rho, u, 0), along(rho, w, 1)


@dataclass
class WallSpec:
    """One side of the rectangle as the implicit step sees it."""

    type: str  #: "periodic", "free" (free slip) or "frictional"
    friction: float = 0.0  #: γ_w
    velocity: float = 0.0  #: tangential wall velocity at the step's end time [m s⁻¹]


def galilean_components(periodic: Sequence[bool], walls) -> tuple[bool, bool]:
    """Along which axes ``(x, y)`` a uniform velocity is a symmetry of the step's problem: the
    axis is periodic (no wall stops its normal flow) and no frictional wall lies along it (a
    frictional wall's traction acts on the slip relative to the wall: the wall fixes the
    frame).  ``walls`` maps each side to an object with ``type`` and ``friction``
    (:class:`WallSpec` or :class:`~davinci_fluids.model.boundary.Wall`).

    The solver's velocity scales (the energy scale of the stopping rule, and the strain
    tolerance of the rigid links) are taken relative to the mean flow along these axes, so
    that a flow carried at a uniform velocity is solved and diagnosed as it is at rest
    (Galilean invariance, docs/plane.md)."""

    def frictional(side: str) -> bool:
        return walls[side].type == "frictional" and walls[side].friction > 0

    return (
        bool(periodic[0]) and not (frictional("bottom") or frictional("top")),
        bool(periodic[1]) and not (frictional("left") or frictional("right")),
    )


@dataclass
class ImplicitResult:
    """What the implicit step returns (face arrays are full, walls included)."""

    u: np.ndarray
    w: np.ndarray
    density: np.ndarray
    dual: np.ndarray
    #: gap_abs / max(|P|, |D|, E_ref): ≤ tolerance when converged, unless certified at the
    #: gap's round-off floor (``solve_certified``'s ``atol_limit``)
    gap: float
    gap_abs: float
    iterations: int
    converged: bool
    message: str
    polished: bool  #: the returned velocity is a certified rigid polish candidate
    #: the largest face speed of the warm start's pressure impulse [m s⁻¹]
    #: (:func:`pressure_force_speed`), the floor of the step's velocity scales
    force_speed: float
    residual: float  #: outer residual of the `paper` closure (NaN for strain_rate)
    outer: int  #: outer iterations
    friction_dissipation: float  #: Δt F(v) + Δt Σ wall terms [J m⁻¹]
    wall_work: float  #: work of the moving walls on the material [J m⁻¹]
    impulse_pressure: np.ndarray  #: total (x, y) impulse of the pressure force [kg s⁻¹]
    impulse_gravity: np.ndarray  #: total (x, y) impulse of gravity [kg s⁻¹]
    impulse_friction: np.ndarray  #: total (x, y) impulse of interior friction [kg s⁻¹]
    impulse_walls: np.ndarray  #: total (x, y) impulse of wall friction [kg s⁻¹]
    closure_coefficient: np.ndarray | None  #: c per node (paper closure), for warm starts
    face_flux_density: tuple[np.ndarray, np.ndarray]  #: ρ̂ on x- and y-faces
    friction_face_force: tuple[
        np.ndarray, np.ndarray
    ]  #: volume and wall friction impulse per face
    pressure_face_impulse: tuple[np.ndarray, np.ndarray]  #: pressure impulse per face
    gravity_face_impulse: tuple[np.ndarray, np.ndarray]  #: gravity impulse per face


def _face_sums(layout: MacLayout, impulse_vector: np.ndarray) -> np.ndarray:
    return np.array([impulse_vector[: layout.n_u].sum(), impulse_vector[layout.n_u :].sum()])


def implicit_step(
    layout: MacLayout,
    eos,
    rho: np.ndarray,
    u: np.ndarray,
    w: np.ndarray,
    dt: float,
    *,
    friction: float,
    closure: str,
    background_stress: np.ndarray,
    walls: dict[str, WallSpec],
    gravity: np.ndarray,
    potential: np.ndarray,
    body_impulse: tuple[np.ndarray, np.ndarray] | None = None,
    tol: float = 1e-6,
    max_iter: int = 20_000,
    dual0: np.ndarray | None = None,
    closure0: np.ndarray | None = None,
    outer_tol: float | None = None,
    max_outer: int = 30,
    density_floor: float = 0.0,
    order: int = 2,
    compiled: bool = True,
    friction_weight: float | None = FRICTION_BLOCK_WEIGHT,
    dual0_alternatives: Sequence[np.ndarray] = (),
) -> ImplicitResult:
    """One implicit step (see module docstring).

    Parameters
    ----------
    layout
        The MAC grid.
    eos
        Equation of state (P, W, h, W*, ``solve_shifted``).
    rho, u, w
        ρ^n (nx, ny) [kg m⁻³]; face velocities after transport [m s⁻¹].
    dt
        Step [s].
    friction, closure, background_stress
        γ, ``"paper"`` or ``"strain_rate"``, σ⁰ (2×2) [Pa].
    walls
        A :class:`WallSpec` per side.
    gravity, potential
        g along the walled axes (2,) [m s⁻²] (for the energy scale) and φ = −g·x per cell
        [J kg⁻¹] (gravity along a periodic axis comes in ``body_impulse``).
    body_impulse
        Δt f / ρ_face added to ``w`` on each face [m s⁻¹], or None.
    tol, max_iter, dual0
        Certified relative gap, iteration cap, warm start (the previous step's dual).
    dual0_alternatives
        Further warm starts of the first solve (an extrapolation of the previous duals): it
        starts from whichever, ``dual0`` included, has the largest dual objective.
    closure0
        The previous step's closure coefficient per node (paper closure).
    outer_tol, max_outer
        Outer fixed-point tolerance (relative change of v in the M norm) and cap (paper).
    density_floor
        Lower bound of the face masses' density [kg m⁻³] (vacuum faces keep a tiny inertia).
    order
        1 or 2: reconstruction order of ρ̂.
    compiled
        Run the dual iterations in the compiled loop (:mod:`._dual_kernel`;
        an ``expression`` law always runs in Python).  Its iterates equal the Python loop's bit
        for bit: the switch changes the time, not the answer.
    friction_weight
        The dual block balance of :func:`friction_block_scale` (None: unbalanced).  It changes
        the solver's path, not the problem: ``dual0`` and the returned ``dual`` are always in
        the unbalanced form, so a warm start or a checkpoint does not depend on it.
    """
    nx, ny = layout.nx, layout.ny
    A = layout.area
    mass = layout.join(*layout.face_masses(rho, density_floor))
    data = layout.join(u, w)
    if body_impulse is not None:
        data = data + layout.join(*body_impulse)
    rhat_x, rhat_y = upwind_face_density(layout, rho, u, w, order)
    Dmat = layout.divergence_matrix(rhat_x, rhat_y) * dt
    B = layout.strain_operator()
    h_min = min(layout.hx, layout.hy)
    pressure = eos.pressure(rho)
    # the mean normal stress; a tensile mean stress (a negative σ⁰ trace beyond P) carries no
    # Coulomb friction: the strength is clipped at 0, as at the walls
    p_iso = np.maximum(pressure + 0.5 * float(np.trace(background_stress)), 0.0)
    cells, count, _ = layout.node_cells()
    p_cells = p_iso.ravel()
    p_node = np.where(cells >= 0, p_cells[np.maximum(cells, 0)], 0.0).sum(axis=2) / np.maximum(
        count, 1
    )
    kappa = np.sqrt(2.0) * friction * p_node * A * count / 4.0 * dt  # (nnx, nny)

    # blocks balanced to unit norm bounds: the dual step is then one step for all of them
    Dop = SparseOperator(Dmat)
    alpha = 1.0 / Dop.norm_bound() if Dop.norm_bound() > 0 else 1.0
    B_norm = layout.strain_norm_bound  # SparseOperator(B).norm_bound(), once per grid
    beta = 1.0 / B_norm if B_norm > 0 else 1.0
    # and then the friction blocks (node groups and walls) weighted against the pressure block
    # in the dual's metric
    pressure_rows = Dmat * alpha
    friction_scale = friction_block_scale(pressure_rows, B * beta, mass, friction_weight)
    beta *= friction_scale
    stored = StoredEnergy(eos, rho, potential, A, scale=alpha)
    ops = [SparseOperator(pressure_rows)]
    ops.append(StrainOperator(layout, beta))
    friction_dual = slice(Dmat.shape[0], None)  # the node groups, then the walls
    wall_rows = []
    for side in SIDES:
        spec = walls[side]
        if spec.type != "frictional" or spec.friction <= 0:
            continue
        sel, wc = layout.wall_slip(side)
        normal = 0 if side in ("left", "right") else 1
        sigma_nn = 0.5 * (pressure.ravel()[wc[:, 0]] + pressure.ravel()[wc[:, 1]]) + float(
            background_stress[normal, normal]
        )
        length = layout.hy if normal == 0 else layout.hx
        wall_rows.append((side, sel, dt * spec.friction * np.maximum(sigma_nn, 0.0) * length,
                          spec.velocity))  # fmt: skip
    if wall_rows:
        Wmat = sp.vstack([r[1] for r in wall_rows]).tocsr()
        Wcoef = np.concatenate([r[2] for r in wall_rows])
        Wval = np.concatenate([np.full(r[1].shape[0], r[3]) for r in wall_rows])
        # the wall terms are friction too: weighted with the node groups (with the walls left
        # unweighted, a shear cell stopped on a certified iterate whose creep was 35× less
        # accurate)
        ops.append(SparseOperator(Wmat * friction_scale))
    outer_tol = max(10.0 * tol, 1e-10) if outer_tol is None else outer_tol

    def solve(coef: np.ndarray, q0, alternatives=()):
        fns_k = [stored, GroupNorm((kappa * coef).ravel() / beta, group_axes=(1,))]
        if wall_rows:
            fns_k.append(WallTerm(Wcoef / friction_scale, Wval * friction_scale))
        # absolute target: the energy scale of the step, i.e. the kinetic energy of the data
        # and of what gravity gives in one step, plus the work friction can do at that speed
        # over a cell (the friction terms are first order in a velocity error, so a gap
        # relative to this scale bounds the velocity error by about tol · v_ref); the speeds
        # are at least those the held pressure force gives in one step (``force``), which
        # stay finite where the flow jams
        g_speed = float(np.hypot(*gravity)) * dt

        def energy_scale(velocity: np.ndarray, speed: float) -> float:
            # speed: the flow's velocity scale (the friction work is at most that over a cell)
            v_ref = max(speed + g_speed, force_speed)
            if wall_rows:
                v_ref = max(v_ref, float(np.max(np.abs(Wval), initial=0.0)))
            scale = 0.5 * float(np.sum(mass * np.maximum(np.abs(velocity) + g_speed, force) ** 2))
            scale += v_ref / h_min * float(np.sum(kappa * coef))
            if wall_rows:
                scale += v_ref * float(np.sum(Wcoef))
            return scale

        # the scale in the frame of the mean flow, along the axes where that is a symmetry: a
        # scale in the lab frame would solve a carried flow less precisely, in proportion to
        # the carrying speed (docs/plane.md, "Galilean invariance").  Where float64 cannot
        # resolve that target (no relative motion at all), a gap at its round-off floor
        # counts, up to the lab frame's target: that fallback is never looser than the lab
        # frame's rule.  (The target itself can be: the range of a flow whose velocities
        # straddle 0 is up to twice its max|v|.)
        e_ref = energy_scale(relative, relative_speed)
        e_lab = energy_scale(data, lab_speed) if boosts[0] or boosts[1] else e_ref
        result = solve_certified(mass, data, ops, fns_k, tol=tol, max_iter=max_iter, dual0=q0,
                                 rescale=False, atol=tol * e_ref, atol_limit=tol * e_lab,
                                 polish=polish,
                                 inner_loop=compile_inner_loop if compiled else None,
                                 adaptive_checks=True, dual0_alternatives=alternatives,
                                 average_checks=AVERAGE_CHECKS)  # fmt: skip
        return result, e_ref

    # candidates whose near-rigid regions are made exactly rigid (kept only if certified
    # better): links below √tol · V / h are candidate plug links, V the velocity scale
    # (MacLayout.velocity_scale)
    boosts = galilean_components(layout.periodic, walls)
    relative = layout.relative_to_mean(data, mass, boosts)
    relative_speed = layout.velocity_scale(data, boosts)
    lab_speed = float(np.max(np.abs(data), initial=0.0))
    # the speeds the pressure force gives the faces in a step, from the warm start: they keep
    # the step's scales finite where a flow jams (pressure_force_speed).  dual0 is still in
    # the unbalanced form here, which changes only the friction blocks, not q_p
    dual_size = sum(int(np.prod(op.range_shape)) for op in ops)
    force = pressure_force_speed(pressure_rows, mass, dual0, dual_size)
    force_speed = float(np.max(force, initial=0.0))
    polish = rigid_polish(layout, mass, rotation=closure == "strain_rate",
                          tol=float(np.sqrt(tol)) / h_min, frame=boosts,
                          speed_floor=force_speed)  # fmt: skip
    if closure == "paper":
        # the first iterate is the strain-rate problem (c = 1), unless warm-started
        coef = np.ones(layout.nodes) if closure0 is None else closure0.copy()
    else:
        coef = np.ones(layout.nodes)

    def balanced(q):
        # from the unbalanced form (q_f = s q̃_f); a dual of another shape is left to the
        # solver, which refuses it
        q = np.array(q, dtype=np.float64)
        q.reshape(-1)[friction_dual] /= friction_scale
        return q

    if dual0 is not None:
        dual0 = balanced(dual0)
    res, e_ref = solve(coef, dual0, [balanced(q) for q in dual0_alternatives])
    iterations = res.iterations
    residual = float("nan")
    outer = 1
    if closure == "paper":
        v_prev = res.u
        # the outer residual is relative to the flow's scale in the frame of its mean flow, as
        # the stopping rule (the floor: the round-off of the lab frame's velocities)
        data_norm = max(float(np.sqrt(np.sum(mass * relative**2))),
                        1e3 * EPS * float(np.sqrt(np.sum(mass * data**2))), 1e-300)  # fmt: skip
        for _ in range(max_outer):
            outer += 1
            tol_g = certified_strain_error(res.gap_abs, float(mass.min()), h_min)
            # averaged (Krasnosel'skii–Mann) update: the same fixed points, and it breaks the
            # cycles of plug nodes switching on and off that the plain update falls into
            coef = 0.5 * (coef + _paper_coefficient(layout, res.u, tol_g=tol_g))
            res, e_ref = solve(coef, res.dual)
            iterations += res.iterations
            u_rel = layout.relative_to_mean(res.u, mass, boosts)
            norm = max(float(np.sqrt(np.sum(mass * u_rel**2))), data_norm)
            residual = float(np.sqrt(np.sum(mass * (res.u - v_prev) ** 2))) / norm
            v_prev = res.u
            if residual <= outer_tol or not res.converged:
                break
    v = res.u
    un, wn = layout.split(v)
    y = Dmat @ v
    rho_new = (rho.ravel() - y).reshape(nx, ny)
    # impulses of each block: M (v − w) = −Σ K_bᵀ q_b
    parts = ops[0].range_shape, ops[1].range_shape
    n0 = int(np.prod(parts[0]))
    n1 = int(np.prod(parts[1]))
    q = res.dual.ravel()
    q_p, q_f, q_w = q[:n0], q[n0 : n0 + n1], q[n0 + n1 :]
    dual = np.array(res.dual, dtype=np.float64)
    dual.reshape(-1)[friction_dual] *= friction_scale  # back to the unbalanced form
    imp_p_total = -(ops[0].adjoint(q_p))  # pressure + gravity (scaled block)
    # split gravity from pressure: the gravity part of the dual is −A φ (per cell, unscaled)
    imp_g = -(Dmat.T @ (-A * potential.ravel()))
    imp_p = imp_p_total - imp_g
    imp_f = -(ops[1].adjoint(q_f))
    imp_w = -(ops[2].adjoint(q_w)) if wall_rows else np.zeros_like(v)
    fric = float(np.sum(kappa * coef * np.linalg.norm(layout.node_strain(v), axis=2)))
    wall_work = 0.0
    if wall_rows:
        slip = Wmat @ v - Wval
        fric += float(np.sum(Wcoef * np.abs(slip)))
        # the wall's impulse on the material is −q_w (unbalanced); its work at the wall speed
        wall_work = float(np.sum(-dual.reshape(-1)[n0 + n1 :] * Wval))
    return ImplicitResult(
        u=un, w=wn, density=rho_new, dual=dual, gap_abs=res.gap_abs,
        # the gap relative to the larger of |P|, |D| and the step's energy scale: the quantity
        # the stopping rule bounds by the tolerance (docs/plane.md, "One step")
        gap=res.gap_abs / max(abs(res.primal), abs(res.dual_value), e_ref, 1e-300),
        iterations=iterations, converged=res.converged, message=res.message,
        polished=bool(res.polished), force_speed=force_speed,
        residual=residual, outer=outer, friction_dissipation=fric, wall_work=wall_work,
        impulse_pressure=_face_sums(layout, imp_p), impulse_gravity=_face_sums(layout, imp_g),
        impulse_friction=_face_sums(layout, imp_f), impulse_walls=_face_sums(layout, imp_w),
        closure_coefficient=coef if closure == "paper" else None,
        face_flux_density=(rhat_x, rhat_y), friction_face_force=layout.split(imp_f + imp_w),
        pressure_face_impulse=layout.split(imp_p), gravity_face_impulse=layout.split(imp_g),
    )  # fmt: skip


def _paper_coefficient(layout: MacLayout, v: np.ndarray, tol_g: float) -> np.ndarray:
    r"""``c = √2 |D|/|G|`` per node from the iterate ``v``; where ``|G| ≤ tol_g``, the value
    of the nearest node where G does not vanish.

    Where G = ∇v ≠ 0, ``c √2 γp D/|D| = 2γp D/|G|`` is the printed closure, and
    ``c ∈ [1, √2]`` (1 for a pure shear, √2 for a pure strain).  Where G = 0 the printed
    closure is set-valued: any ``τ = 2γp sym T`` with ``|T| ≤ 1``, so ``|τ| ≤ 2γp``.  Every
    ``c ∈ [0, √2]`` there gives a fixed point that solves the printed closure (the node's
    stress ``|τ| ≤ c √2 γp`` lies in that set), so the iteration must select one.  We take the
    coefficient of the flow just outside the plug, since the stress is continuous at a plug's
    edge: a plug in a shear then carries the shear stress γp at its edge, as in the channel.
    (``c = √2``, the largest capacity, lets each edge cell hold up to ``√2 γp`` and widens a
    plug by a cell per edge: 1.6 % at 400 cells; docs/plane.md "The two friction closures".)
    Where G vanishes at every node, ``c = 1``."""
    d = np.linalg.norm(layout.node_strain(v), axis=2)
    wv = np.abs(layout.node_vorticity(v))
    g = np.sqrt(d * d + wv * wv)
    moving = g > tol_g
    if not moving.any():
        return np.ones(layout.nodes)
    coef = np.sqrt(2.0) * d / np.where(moving, g, 1.0)
    if moving.all():
        return coef
    # nearest moving node, across the seam of a periodic axis (tile it three times)
    reps = tuple(3 if p else 1 for p in layout.periodic)
    tiled = np.tile(~moving, reps)
    _, (ix, iy) = distance_transform_edt(tiled, return_indices=True)
    sl = tuple(slice(n, 2 * n) if p else slice(None)
               for n, p in zip(layout.nodes, layout.periodic, strict=True))  # fmt: skip
    nearest = np.tile(coef, reps)[ix, iy][sl]
    return np.where(moving, coef, nearest)


__all__ = ["SIDES", "ImplicitResult", "WallSpec", "implicit_step", "minmod",
           "upwind_face_density"]  # fmt: skip
