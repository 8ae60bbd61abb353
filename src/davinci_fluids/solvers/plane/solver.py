r"""The plane stepper: the full compressible da Vinci fluid on a rectangle (docs/plane.md).

One loop step of size Δt (the ``[run] dt``, the largest step) is cut into substeps, each

1. **implicit** (:func:`~davinci_fluids.solvers.plane.implicit.implicit_step`): pressure,
   gravity, friction and walls together, with (Continuity) inside: the new face velocities
   and ``ρ^{n+1} = ρ^n − Δt div(ρ̂ v^{n+1})``, certified by a duality gap;
2. **transport** (:func:`~davinci_fluids.solvers.plane.transport.advect_momentum`): the
   momentum carried by the same mass fluxes.

The substep is bounded by the advective CFL only, ``Δt (|u|/hx + |w|/hy) ≤ cfl``; the sound
speed never enters, since the pressure is implicit in the new density.  A substep whose
solve is not certified, whose new density leaves ``[0, ρ_c)`` or whose new velocity breaks
the transport's bound ``Δt (|u|/hx + |w|/hy) ≤ 0.5`` is retried with half the size (at most ``max_retries``
times, then the run stops with :class:`~davinci_fluids.errors.SimulationError` and the last
good snapshot).

Physics lives in :mod:`davinci_fluids.model.plane` and :mod:`davinci_fluids.model.pressure`,
the discretisation in :mod:`~davinci_fluids.solvers.plane.mac`, ``implicit`` and
``transport``; this module is the time loop of one step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from davinci_fluids.analysis.budgets import BudgetIncrement
from davinci_fluids.errors import ConfigError, SimulationError
from davinci_fluids.fields import FieldSpec, State
from davinci_fluids.grids import CartesianGrid
from davinci_fluids.model.plane import PLANE_SIDES, PlaneForcing, PlaneMaterial, PlaneWalls
from davinci_fluids.model.profiles import as_profile
from davinci_fluids.solvers.base import Certificate, Term
from davinci_fluids.solvers.plane.implicit import WallSpec, galilean_components, implicit_step
from davinci_fluids.solvers.plane.mac import MacLayout
from davinci_fluids.solvers.plane.rigid import certified_strain_error, rigid_links
from davinci_fluids.solvers.plane.transport import advect_momentum, advective_rate

#: budget totals a step reports (each a Term with location "total")
BUDGET_TERMS = {
    "friction_dissipation": ("J m-1", "Coulomb friction dissipation of the step (volume and walls)"),
    "numerical_dissipation": ("J m-1", "numerical dissipation of the step (implicit Euler and transport)"),
    "work_walls": ("J m-1", "work of the moving walls in the step"),
    "work_body_force": ("J m-1", "work of the body force in the step"),
    "impulse_pressure_x": ("kg s-1", "x impulse of the pressure force in the step"),
    "impulse_pressure_y": ("kg s-1", "y impulse of the pressure force in the step"),
    "impulse_gravity_x": ("kg s-1", "x impulse of gravity in the step"),
    "impulse_gravity_y": ("kg s-1", "y impulse of gravity in the step"),
    "impulse_body_force_x": ("kg s-1", "x impulse of the body force in the step"),
    "impulse_body_force_y": ("kg s-1", "y impulse of the body force in the step"),
    "impulse_friction_x": ("kg s-1", "x impulse of volume friction in the step (nonzero only at walls)"),
    "impulse_friction_y": ("kg s-1", "y impulse of volume friction in the step (nonzero only at walls)"),
    "impulse_walls_x": ("kg s-1", "x impulse of wall friction and of transport into the walls"),
    "impulse_walls_y": ("kg s-1", "y impulse of wall friction and of transport into the walls"),
}  # fmt: skip


@dataclass
class PlaneReport:
    """What one loop step of the plane returns (see :class:`~davinci_fluids.solvers.base.StepReport`)."""

    velocity: State
    terms: dict[str, Term] = field(default_factory=dict)
    certificate: Certificate | None = None


def plane_grid(x: tuple[float, float], y: tuple[float, float], cells: tuple[int, int],
               walls: PlaneWalls) -> CartesianGrid:  # fmt: skip
    """The cell grid of a rectangle, axes ("x", "y") (arrays indexed [i, j] = (x_i, y_j))."""
    return CartesianGrid(("x", "y"), (x[0], y[0]), (x[1], y[1]), tuple(cells),
                         periodic=walls.periodic)  # fmt: skip


class PlaneSolver:
    """The plane stepper (module docstring).

    Parameters
    ----------
    material, forcing, walls
        :class:`~davinci_fluids.model.plane.PlaneMaterial`, ``PlaneForcing``, ``PlaneWalls``.
    grid
        The cell grid (:func:`plane_grid`).
    cfl
        Advective Courant number of the substeps, in (0, 0.5] (0.5 keeps the MUSCL mass
        flux positive).
    tolerance
        Certified relative duality gap of every implicit solve (and the outer residual of
        the ``paper`` closure, times 10).
    max_iter
        Dual iterations per solve.
    order
        1 or 2: order of the transport, of mass (the mass flux's face density) and of
        momentum (:func:`~davinci_fluids.solvers.plane.transport.advect_momentum`).
    max_retries
        Halvings of a substep before the run stops.
    """

    name = "plane"
    certified = True
    own_budgets = True
    #: the budget totals of every step (its tracker accumulates exactly these)
    budget_terms = BUDGET_TERMS
    diagnostics = ("plane",)
    fields = (
        FieldSpec("density", "kg m-3", "mass density"),
        FieldSpec("velocity_x", "m s-1", "x velocity (cell average of the face values)"),
        FieldSpec("velocity_y", "m s-1", "y velocity (cell average of the face values)"),
    )

    def __init__(self, material: PlaneMaterial, forcing: PlaneForcing, walls: PlaneWalls,
                 grid: CartesianGrid, *, cfl: float = 0.4, tolerance: float = 1e-6,
                 max_iter: int = 20_000, order: int = 2, max_retries: int = 12) -> None:  # fmt: skip
        if not (0 < cfl <= 0.5):
            raise ConfigError("run.cfl", f"must be in (0, 0.5], got {cfl}")
        if not (np.isfinite(tolerance) and 1e-14 <= tolerance < 1):
            raise ConfigError("run.tolerance", f"must be in [1e-14, 1), got {tolerance}")
        if order not in (1, 2):
            raise ConfigError("run.order", f"must be 1 or 2, got {order}")
        self.material, self.forcing, self.walls, self.grid = material, forcing, walls, grid
        self.cfl, self.tolerance, self.max_iter = float(cfl), float(tolerance), int(max_iter)
        self.order, self.max_retries = int(order), int(max_retries)
        # the dual iterations in the compiled loop (solvers/plane/_dual_kernel.py); False runs its readable
        # twin, the Python loop, which gives the same iterates (tests/solvers/test_plane_compiled.py)
        self.compiled = True
        nx, ny = grid.shape
        self.layout = MacLayout(nx, ny, grid.spacing[0], grid.spacing[1], tuple(grid.periodic))
        xc, yc = grid.centers(0), grid.centers(1)
        self.X, self.Y = np.meshgrid(xc, yc, indexing="ij")
        # gravity enters as a potential φ = −g·x only along walled axes: along a periodic axis
        # φ would jump at the seam, so that component acts as a uniform body force instead
        # (docs/plane.md, "Gravity along a periodic axis")
        periodic = np.array(grid.periodic, dtype=bool)
        g = np.asarray(forcing.gravity, dtype=float)
        self.gravity_potential = np.where(periodic, 0.0, g)
        self.gravity_kick = np.where(periodic, g, 0.0)
        self.potential = -(self.gravity_potential[0] * self.X + self.gravity_potential[1] * self.Y)
        lay = self.layout
        xf = grid.lower[0] + np.arange(lay.nfx) * lay.hx
        yf = grid.lower[1] + np.arange(lay.nfy) * lay.hy
        self.face_x = np.meshgrid(xf, yc, indexing="ij")  # positions of the u faces
        self.face_y = np.meshgrid(xc, yf, indexing="ij")  # positions of the w faces
        self.rho0 = material.density_at(self.X, self.Y)
        self.mass = self.rho0 * lay.area
        self.eos = material.pressure
        self._dual: np.ndarray | None = None
        # the dual of the substep before the last one, and the two substeps' sizes: for the
        # extrapolated warm start (:meth:`_extrapolated_dual`)
        self._dual_previous: np.ndarray | None = None
        self._substep_sizes: tuple[float, ...] = ()
        self._closure: np.ndarray | None = None
        for side in PLANE_SIDES:  # every wall velocity must evaluate
            walls[side].velocity_at(0.0)

    # --- state --------------------------------------------------------------------------
    def _state(self, rho, u, w) -> State:
        vx, vy = self.layout.cell_velocity(u, w)
        return State({"density": rho, "velocity_x": vx, "velocity_y": vy,
                      "face_velocity_x": u, "face_velocity_y": w})  # fmt: skip

    def initial_velocity(self, spec: Any) -> State:
        """The state at t = 0: ρ from the material, v from ``spec`` = (v_x, v_y), each a
        number or an expression in x, y, evaluated on its faces (0 on wall faces: no normal
        flow)."""
        if isinstance(spec, State):
            return spec
        if not isinstance(spec, list | tuple) or len(spec) != 2:
            raise ConfigError("initial.velocity",
                              f'must be a 2-vector ["vx", "vy"] of expressions in x, y, got {spec!r}')  # fmt: skip
        px = as_profile(spec[0], ("x", "y"), "initial.velocity[0]")
        py = as_profile(spec[1], ("x", "y"), "initial.velocity[1]")
        u = np.broadcast_to(np.asarray(px(x=self.face_x[0], y=self.face_x[1]), dtype=float),
                            self.face_x[0].shape).copy()  # fmt: skip
        w = np.broadcast_to(np.asarray(py(x=self.face_y[0], y=self.face_y[1]), dtype=float),
                            self.face_y[0].shape).copy()  # fmt: skip
        for key, arr in (("initial.velocity[0]", u), ("initial.velocity[1]", w)):
            if not np.all(np.isfinite(arr)):
                raise ConfigError(key, "must be finite everywhere in the domain")
        u[~self.layout.free_u] = 0.0
        w[~self.layout.free_w] = 0.0
        return self._state(self.rho0.copy(), u, w)

    # --- energies -------------------------------------------------------------------------
    def face_masses(self, rho: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Dual-cell masses of the x- and y-faces [kg m⁻¹] (with the density floor)."""
        return self.layout.face_masses(rho, self.density_floor)

    @property
    def density_floor(self) -> float:
        """Smallest face density of the inertia [kg m⁻³]: 1e-9 ρ_c (vacuum faces keep a tiny
        mass so that the implicit step stays strongly convex)."""
        return 1e-9 * self.material.max_density

    def energies(self, state: State) -> dict[str, float]:
        """Kinetic, stored (∫ρe) and potential (∫ρφ) energy [J m⁻¹], mass [kg m⁻¹] and
        momentum [kg s⁻¹] of a state (face velocities, dual-cell masses)."""
        return self._energies(state["density"], state["face_velocity_x"], state["face_velocity_y"])

    def _kinetic_energy(self, rho: np.ndarray, u: np.ndarray, w: np.ndarray) -> float:
        mx, my = self.face_masses(rho)
        return 0.5 * float(np.sum(mx * u * u) + np.sum(my * w * w))

    def _energies(self, rho: np.ndarray, u: np.ndarray, w: np.ndarray) -> dict[str, float]:
        mx, my = self.face_masses(rho)
        A = self.layout.area
        return {
            "mass": float(np.sum(rho) * A),
            "momentum_x": float(np.sum(mx * u)),
            "momentum_y": float(np.sum(my * w)),
            "kinetic_energy": self._kinetic_energy(rho, u, w),
            "stored_energy": float(np.sum(self.eos.energy_density(rho)) * A),
            "potential_energy": float(np.sum(rho * self.potential) * A),
        }

    # --- the step ------------------------------------------------------------------------------
    def _wall_specs(self, t: float) -> dict[str, WallSpec]:
        out = {}
        for side in PLANE_SIDES:
            wall = self.walls[side]
            out[side] = WallSpec(wall.type, wall.friction, wall.velocity_at(t))
        return out

    def _body_impulse(self, rho, t: float, h: float):
        """(velocity kick, impulse) per face of the body force and of gravity along the
        periodic axes, or (None, None) when there is neither."""
        kick_g = self.gravity_kick
        if self.forcing.body_force is None and not np.any(kick_g):
            return None, None
        lay = self.layout
        A = lay.area
        mx, my = self.face_masses(rho)
        if self.forcing.body_force is not None:
            fx = self.forcing.body_force_at(*self.face_x, t)[0]
            fy = self.forcing.body_force_at(*self.face_y, t)[1]
        else:
            fx, fy = np.zeros(mx.shape), np.zeros(my.shape)
        # impulse of the force density f on a face's dual cell, plus its mass times g
        ix = np.where(lay.free_u, h * (fx * A + mx * kick_g[0]), 0.0)
        iy = np.where(lay.free_w, h * (fy * A + my * kick_g[1]), 0.0)
        return (ix / mx, iy / my), (ix, iy)

    def _extrapolated_dual(self, h: float) -> list[np.ndarray]:
        """The last substep's dual extrapolated linearly, ``2 q_n − q_{n−1}``, as a further
        warm start of a substep of size ``h``; none unless the two substeps before had the
        same size ``h`` (the friction dual is an impulse, Δt times a stress).

        The implicit solve starts from it or from ``q_n``, whichever has the larger dual
        objective (:func:`~davinci_fluids.prox.primal_dual.solve_certified`'s
        ``dual0_alternatives``): the extrapolation predicts the new dual where the flow
        evolves smoothly and overshoots where it stops within a few steps (a settling box), and
        the dual objective tells them apart (benchmarks/RESULTS.md, "Dual block balance and
        extrapolated warm starts", stop 21).  The answer is the certified minimiser either way.
        """
        if self._dual_previous is not None and self._substep_sizes == (h, h):
            return [2.0 * self._dual - self._dual_previous]
        return []

    def _substep(self, rho, u, w, t: float, h: float):
        mat = self.material
        kick, impulse = self._body_impulse(rho, t + h, h)
        return implicit_step(
            self.layout, self.eos, rho, u, w, h, friction=mat.friction, closure=mat.closure,
            background_stress=mat.background_stress, walls=self._wall_specs(t + h),
            gravity=self.gravity_potential, potential=self.potential, body_impulse=kick,
            tol=self.tolerance, max_iter=self.max_iter, dual0=self._dual,
            dual0_alternatives=self._extrapolated_dual(h),
            closure0=self._closure, density_floor=self.density_floor, order=self.order,
            compiled=self.compiled,
        ), impulse  # fmt: skip

    def _acceptable(self, res, h: float) -> str | None:
        if not res.converged:
            return f"the implicit solve was not certified ({res.message})"
        rho = res.density
        if not np.all(np.isfinite(rho)) or rho.min() < 0:
            return f"the density became negative (min {np.nanmin(rho):.3g})"
        if rho.max() >= self.material.max_density:
            return f"the density reached max_density ({rho.max():.6g})"
        if advective_rate(self.layout, res.u, res.w) * h > 0.5:
            # transport is a convex combination (maximum principle, no kinetic energy gained)
            # only below this bound
            return "the new velocity breaks the advective CFL (0.5)"
        return None

    def step(self, state: State, t: float, dt: float) -> PlaneReport:
        """Advance from t to t + dt in CFL-bounded substeps (module docstring)."""
        rho = state["density"]
        u, w = state["face_velocity_x"], state["face_velocity_y"]
        totals = dict.fromkeys(BUDGET_TERMS, 0.0)
        gaps, gap_abs, iters, residuals, polished = [], 0.0, 0, [], []
        faces_x = np.zeros((3, self.layout.nfx, self.layout.ny))
        faces_y = np.zeros((3, self.layout.nx, self.layout.nfy))
        done, substeps, smallest, failures, order_factor = 0.0, 0, np.inf, 0, 1.0
        last = None
        before = self._energies(rho, u, w)
        while done < dt:
            remaining = dt - done
            rate = advective_rate(self.layout, u, w)
            h = remaining if rate * remaining <= self.cfl else self.cfl / rate
            if h >= remaining * (1 - 1e-12):
                h = remaining
            why = None
            for _attempt in range(self.max_retries + 1):
                res, impulse = self._substep(rho, u, w, t + done, h)
                why = self._acceptable(res, h)
                if why is None:
                    break
                h *= 0.5
            else:
                raise SimulationError(
                    f"the substep from t = {t + done:.6g} failed {self.max_retries + 1} times down "
                    f"to dt = {h * 2:.3g}: {why}"
                )
            moved = advect_momentum(
                self.layout, res.u, res.w, rho, res.density, *res.face_flux_density, h,
                self.density_floor, self.order,
            )  # fmt: skip
            un, wn, wall_transport = moved.u, moved.w, moved.wall_impulse
            order_factor = min(order_factor, moved.order_factor)
            after = self._energies(res.density, un, wn)
            # energy identity of the substep (docs/plane.md, "Budgets")
            body_work = 0.0
            if impulse is not None:
                body_work = float(np.sum(impulse[0] * res.u) + np.sum(impulse[1] * res.w))
                totals["impulse_body_force_x"] += float(impulse[0].sum())
                totals["impulse_body_force_y"] += float(impulse[1].sum())
            # E before the substep, after its implicit step (old inertia, new density) and
            # after its transport
            e0 = before["kinetic_energy"] + before["stored_energy"] + before["potential_energy"]
            e1 = (
                self._kinetic_energy(rho, res.u, res.w)
                + after["stored_energy"]
                + after["potential_energy"]
            )
            e2 = after["kinetic_energy"] + after["stored_energy"] + after["potential_energy"]
            implicit_loss = e0 - e1 + body_work + res.wall_work - res.friction_dissipation
            totals["friction_dissipation"] += res.friction_dissipation
            totals["work_walls"] += res.wall_work
            totals["work_body_force"] += body_work
            totals["numerical_dissipation"] += implicit_loss + (e1 - e2)
            for name, value in (("pressure", res.impulse_pressure), ("gravity", res.impulse_gravity),
                                ("friction", res.impulse_friction)):  # fmt: skip
                totals[f"impulse_{name}_x"] += float(value[0])
                totals[f"impulse_{name}_y"] += float(value[1])
            totals["impulse_walls_x"] += float(res.impulse_walls[0]) - float(wall_transport[0])
            totals["impulse_walls_y"] += float(res.impulse_walls[1]) - float(wall_transport[1])
            self._accumulate_faces(faces_x, faces_y, res, impulse)
            gaps.append(res.gap)
            polished.append(res.polished)
            gap_abs += res.gap_abs
            iters += res.iterations
            if np.isfinite(res.residual):
                residuals.append(res.residual)
                failures += int(res.residual > max(100 * self.tolerance, 1e-10))
            self._dual_previous, self._dual = self._dual, res.dual
            self._substep_sizes = (*self._substep_sizes[-1:], h)
            self._closure = res.closure_coefficient
            rho, u, w, before = res.density, un, wn, after
            done = dt if h == remaining else done + h  # the last substep lands on dt exactly
            substeps += 1
            smallest = min(smallest, h)
            last = res
        new = self._state(rho, u, w)
        terms: dict[str, Term] = {
            name: Term(totals[name], "total", units, long_name)
            for name, (units, long_name) in BUDGET_TERMS.items()
        }
        terms["substeps"] = Term(float(substeps), "total", "1", "substeps of the step")
        terms["smallest_substep"] = Term(float(smallest), "total", "s", "smallest substep")
        terms["outer_failures"] = Term(float(failures), "total", "1",
                                       "substeps whose paper-closure iteration did not converge")  # fmt: skip
        terms["transport_order_factor"] = Term(order_factor, "total", "1",
                                               "smallest energy-guard factor of the momentum transport")  # fmt: skip
        terms["rigid_links_x"], terms["rigid_links_y"] = (
            Term(a, "faces", "1", "cell links that move rigidly") for a in self.rigid_links(last)
        )
        terms["impulse_faces_x"] = Term(faces_x, "faces", "kg s-1",
                                        "impulses on the x-faces in the step: pressure, friction, gravity+body")  # fmt: skip
        terms["impulse_faces_y"] = Term(faces_y, "faces", "kg s-1",
                                        "impulses on the y-faces in the step: pressure, friction, gravity+body")  # fmt: skip
        residual = max(residuals) if residuals else float("nan")
        cert = Certificate(gap=max(gaps), gap_abs=gap_abs, iterations=iters,
                           polished=all(polished), residual=residual)  # fmt: skip
        return PlaneReport(new, terms, cert)

    def _accumulate_faces(self, faces_x, faces_y, res, impulse) -> None:
        """Face impulses of the substep: pressure, friction, gravity + body force."""
        lay = self.layout
        # pressure and gravity per face from the step's force split (see implicit_step)
        px, py = res.pressure_face_impulse
        gx, gy = res.gravity_face_impulse
        fx, fy = res.friction_face_force
        faces_x[0] += px
        faces_y[0] += py
        faces_x[1] += fx
        faces_y[1] += fy
        faces_x[2] += gx
        faces_y[2] += gy
        if impulse is not None:
            faces_x[2] += np.where(lay.free_u, impulse[0], 0.0)
            faces_y[2] += np.where(lay.free_w, impulse[1], 0.0)

    # --- rigidity ---------------------------------------------------------------------------
    def strain_tolerance(self, res) -> float:
        """Strain rate [s⁻¹] below which a link counts as rigid.

        A polished step (:mod:`~davinci_fluids.solvers.plane.rigid`) is rigid to round-off in
        its plugs: the floor ``1e3 eps max|v| / h``.  Otherwise a link must be rigid both
        within the certified velocity error ε = √(2 gap_abs / m_min) (4ε/h) *and* below
        √tolerance · V / h: the certified bound alone is too coarse to tell a slowly
        shearing region from a rigid one (it once made a whole box "rigid" while its velocity
        varied by 20 %), and the second bound keeps a region whose velocity differs by more
        than √tolerance of the flow's scale across a cell from ever being called a plug.  V is
        the flow's velocity scale: max|v| along walled axes, the velocity's range along the
        axes where a uniform velocity is a symmetry
        (:func:`~davinci_fluids.solvers.plane.implicit.galilean_components`), so that a
        carried flow has the plugs of the flow at rest; at least the speed of the step's held
        pressure force (:func:`~davinci_fluids.solvers.plane.implicit.pressure_force_speed`),
        so that a jammed flow, whose relative motion is the solver's error alone, is not
        tested against that error."""
        lay = self.layout
        h = min(lay.hx, lay.hy)
        vmax = float(max(np.abs(res.u).max(), np.abs(res.w).max(), 1e-300))
        floor = 1e3 * np.finfo(float).eps * vmax / h
        if res.polished:
            return floor
        mx, my = self.face_masses(res.density)
        certified = certified_strain_error(res.gap_abs, float(min(mx.min(), my.min())), h)
        # the flow's velocity scale, the same in every frame moving along the axes where that
        # is a symmetry: the round-off floor above is the lab frame's, the rigidity test is not
        frame = galilean_components(lay.periodic, self.walls)
        v_scale = max(lay.velocity_scale(lay.join(res.u, res.w), frame), res.force_speed)
        return floor + min(certified, np.sqrt(self.tolerance) * v_scale / h)

    def rigid_links(self, res) -> tuple[np.ndarray, np.ndarray]:
        """Rigid links of a step's result (:func:`~davinci_fluids.solvers.plane.rigid.rigid_links`),
        as floats (1: rigid) for the snapshot record."""
        lx, ly = rigid_links(self.layout, res.u, res.w, self.strain_tolerance(res),
                             vorticity=self.material.closure == "paper")  # fmt: skip
        return lx.astype(float), ly.astype(float)

    # --- protocol -----------------------------------------------------------------------
    def blank_terms(self) -> dict[str, np.ndarray]:
        lay = self.layout
        nan = np.nan
        return {
            "rigid_links_x": np.full((lay.nx, lay.ny), nan),
            "rigid_links_y": np.full((lay.nx, lay.ny), nan),
            "impulse_faces_x": np.full((3, lay.nfx, lay.ny), nan),
            "impulse_faces_y": np.full((3, lay.nx, lay.nfy), nan),
        }

    def budget_increment(self, before, report, t_new) -> BudgetIncrement:
        del before, report, t_new  # the plane's budgets are its own tracker's (plane_trackers)
        return BudgetIncrement()

    def get_state(self) -> dict[str, Any]:
        return {"dual": self._dual, "closure": self._closure,
                "dual_previous": self._dual_previous,
                "substep_sizes": list(self._substep_sizes)}  # fmt: skip

    def set_state(self, state: Any) -> None:
        state = state or {}
        self._dual = state.get("dual")
        self._closure = state.get("closure")
        # absent from checkpoints written before stop 21: the next substep then starts from
        # the plain warm start
        self._dual_previous = state.get("dual_previous")
        self._substep_sizes = tuple(float(h) for h in state.get("substep_sizes", ()))

    def settings(self) -> dict[str, Any]:
        return {"closure": self.material.closure, "cfl": self.cfl, "tolerance": self.tolerance,
                "max_iter": self.max_iter, "order": self.order,
                "density_floor": self.density_floor}  # fmt: skip

    def describe(self) -> dict[str, Any]:
        """The config tables of this solver (provenance of a run from Python)."""
        g = self.grid
        return {
            "geometry": {"kind": "plane", "x": [g.lower[0], g.upper[0]],
                         "y": [g.lower[1], g.upper[1]], "cells": list(g.shape)},
            "material": self.material.to_config(),
            "forcing": self.forcing.to_config(),
            "walls": self.walls.to_config(),
            "run": {"cfl": self.cfl, "tolerance": self.tolerance, "order": self.order},
        }  # fmt: skip


__all__ = ["BUDGET_TERMS", "PlaneReport", "PlaneSolver", "plane_grid"]
