"""Duct cross-section solver: each implicit Euler step is one certified 2D weighted TV prox.

Discretisation (THEORY.md §3, "The duct cross-section").  The flow is v(x, y, t) ẑ on a
uniform grid of square cells of side h over the section's mask.  Integrating
ρ ∂ₜv = ρg + f + ∇·(γp ∇v/|∇v|) over a cell (per unit length of duct) and a step, implicitly
in the friction, gives the optimality conditions of

.. math::

    u^{n+1} = \\operatorname{argmin}_u \\tfrac12\\sum_c m_c (u_c - w_c)^2
        + \\mathrm{TV}_\\lambda(u) + \\sum_{f\\in\\text{walls}} c_f\\,|u_{c(f)} - V_w|,

with m_c = ρ_c h², w_c = u_c^n + Δt(g + f_c/ρ_c), λ_c = Δt γ p_c h (a difference of u over a
face, divided by h and times the face area h², is h·|Δu|), and wall capacities
c_f = Δt γ_w p_c h on every wall face.  :func:`davinci_fluids.prox.tv2d` solves it to a
certified relative duality gap (no regularisation of the friction) with the upwind TV of
Chambolle–Levine–Lucier; its plug polish makes plugs exactly uniform, and a region jammed
against the wall exactly equal to the wall velocity.

The dual variable of the solve is the friction impulse: on an interior face it is the
Coulomb flux Δt γp·n·∇v/|∇v| times the face length, on a wall face −Δt γ_w p·sgn(v − V_w)
(set-valued where the slip is 0).  :meth:`DuctSolver.step` recovers from it the net friction
impulse of every cell, which gives exact discrete budgets and plug forces as boundary
integrals (FrictionForce).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from davinci_fluids.analysis.budgets import BudgetIncrement
from davinci_fluids.domains.duct import Duct
from davinci_fluids.errors import ConfigError, SimulationError
from davinci_fluids.fields import FieldSpec
from davinci_fluids.model.material import DaVinciMaterial, Forcing
from davinci_fluids.model.profiles import Profile, ProfileSpec, as_profile
from davinci_fluids.prox._tv2d_reference import Problem, gap_terms, wall_faces
from davinci_fluids.prox.tv2d import _scale_exponents, tv2d
from davinci_fluids.solvers.base import Certificate, Term

#: smallest relative gap accepted: below ~1e-13 the gap of a double-precision pair is
#: dominated by rounding of P(u) itself, so the certificate could never be met
MIN_TOLERANCE = 1e-13


@dataclass(frozen=True)
class DuctStepResult:
    """One implicit duct step.

    Attributes
    ----------
    velocity : (ny, nx) new cell velocities [m s⁻¹] (0 outside the section).
    flux : (ny, nx) net friction impulse on each cell over the step, per unit duct length
        [N s m⁻¹]: interior Coulomb fluxes and wall friction (recovered from the dual).
    forcing_impulse : (ny, nx) impulse of gravity and body force on each cell [N s m⁻¹].
    wall_impulse : float, total impulse of wall friction on the flow [N s m⁻¹].
    wall_work : float, work of the moving walls on the flow [J m⁻¹].
    dissipation : float, Coulomb dissipation of the step [J m⁻¹] (≥ 0).
    gap : float, certified relative duality gap of the step.
    gap_abs : float, absolute gap [J m⁻¹]; bounds ½‖u − u*‖²_M.
    iterations : int, dual iterations of the solve.
    polished : bool, whether the plugs were made exactly uniform.
    """

    velocity: np.ndarray
    flux: np.ndarray
    forcing_impulse: np.ndarray
    wall_impulse: float
    wall_work: float
    dissipation: float
    gap: float
    gap_abs: float
    iterations: int
    polished: bool

    @property
    def terms(self) -> Mapping[str, Term]:
        """The step's impulses by name, with their locations (the stepper protocol)."""
        return {
            "flux": Term(self.flux, "cells", "N s m-1", "net friction impulse on each cell"),
            "forcing_impulse": Term(
                self.forcing_impulse, "cells", "N s m-1", "impulse of gravity and body force"
            ),
            "wall_impulse": Term(self.wall_impulse, "total", "N s m-1", "wall friction impulse"),
            "wall_work": Term(self.wall_work, "total", "J m-1", "work of the moving wall"),
            "dissipation": Term(self.dissipation, "total", "J m-1", "Coulomb dissipation"),
        }

    @property
    def certificate(self) -> Certificate:
        """The certified relative duality gap of the step's solve."""
        return Certificate(self.gap, self.gap_abs, self.iterations, self.polished)


def upwind_adjoint(q: np.ndarray) -> np.ndarray:
    """Kᵀq of the upwind TV's dual field: the net outflow of friction impulse of each cell.

    ``q[0..3]`` are the non-negative duals of (u_c − u_E), (u_c − u_W), (u_c − u_N),
    (u_c − u_S) on tv2d's axes (E/W along axis 0, N/S along axis 1); entries on faces that are
    not interior are 0, so wrapping with ``np.roll`` brings in zeros unless the axis is
    periodic.  ``(Kᵀq)_c = Σ_d q_{c,d} − Σ_d q_{d,c}``.
    """
    out = q[0] + q[1] + q[2] + q[3]
    out -= np.roll(q[0], 1, axis=0)  # the west neighbour's E entry points at c
    out -= np.roll(q[1], -1, axis=0)
    out -= np.roll(q[2], 1, axis=1)
    out -= np.roll(q[3], -1, axis=1)
    return out


class DuctSolver:
    """Certified implicit-Euler stepper of the duct flow v(x, y, t) ẑ.

    Parameters
    ----------
    material
        ρ, p (``normal_stress``, the isotropic lateral stress) and γ; profiles in x, y.
    forcing
        Gravity g along the duct and an optional body force f(x, y, t).
    duct
        The cross-section (:class:`~davinci_fluids.domains.Duct`); its cells must be
        square (dx = dy).
    tolerance
        Certified relative duality gap of every step (default 1e-8).
    max_iter
        Iteration cap of one step's solve.

    Notes
    -----
    Every step warm-starts the dual from the previous step's (scaled by the ratio of step
    sizes, since the dual is an impulse ∝ Δt).  A step whose gap cannot reach ``tolerance``
    raises :class:`~davinci_fluids.errors.SimulationError`; it never returns an uncertified
    field.
    """

    name = "duct"
    fields = (FieldSpec("velocity", "m s-1", "velocity along the duct (z)"),)
    #: trackers the loop adds for this stepper (:mod:`davinci_fluids.simulation.plug_trackers`)
    diagnostics = ("plugs",)
    #: every step carries a certificate (the loop's certificate tracker always writes its log)
    certified = True

    def __init__(
        self,
        material: DaVinciMaterial,
        forcing: Forcing,
        duct: Duct,
        *,
        tolerance: float = 1e-8,
        max_iter: int = 200_000,
    ) -> None:
        if not (np.isfinite(tolerance) and MIN_TOLERANCE <= tolerance < 1):
            raise ConfigError(
                "run.tolerance",
                f"must be a relative duality gap in [{MIN_TOLERANCE:g}, 1) (smaller gaps "
                f"cannot be certified in double precision), got {tolerance!r}",
            )
        h = duct.dx
        if abs(duct.dx - duct.dy) > 1e-9 * max(duct.dx, duct.dy):
            raise ConfigError(
                "geometry.cells",
                f"duct cells must be square (dx = dy), got dx = {duct.dx:.6g}, "
                f"dy = {duct.dy:.6g}; choose cells = [nx, ny] in the ratio of the box sides",
            )
        forcing.along_flow()  # a unidirectional flow: g along z, a number (else ConfigError)
        self.material = material
        self.forcing = forcing
        self.duct = duct
        self.tolerance = float(tolerance)
        self.max_iter = int(max_iter)
        self.h = h
        self.grid = duct.grid
        self.mask = duct.mask
        coords = self.grid.coordinates()  # arrays in the grid's (y, x) order
        self.X, self.Y = coords["x"], coords["y"]
        inside = self.mask
        rho = np.ones(inside.shape)
        p = np.zeros(inside.shape)
        rho[inside] = material.density_at(self.X[inside], self.Y[inside])
        p[inside] = material.normal_stress_at(self.X[inside], self.Y[inside])
        self.density = rho
        self.pressure = p
        #: mass per unit length of duct of each cell [kg m⁻¹]
        self.mass = np.where(inside, rho * h * h, 0.0)
        #: Coulomb capacity per unit Δt of each cell's upwind group, γ p h [N m⁻¹]
        self.capacity = np.where(inside, material.friction * p * h, 0.0)
        wall = duct.wall
        self.frictional_wall = wall.has_friction
        # γ_w p per true length of wall: staircase faces are weighted down to the wall they
        # digitise (Duct.wall_length_factor), else a round duct's wall is 27 % too strong
        factor = duct.wall_length_factor()
        self.wall_capacity = np.where(inside, wall.friction * p * h * factor, 0.0)
        #: (4, ny, nx) the E, W, N, S wall faces of each cell, as tv2d sees them (a neighbour
        #: outside the section or beyond a non-periodic array edge)
        self.wall_face_mask = wall_faces(inside, self.periodic)
        #: inside cells with at least one wall face
        self.wall_cells = self.wall_face_mask.any(axis=0)
        #: cell masses with 1 outside the section, where tv2d needs a positive placeholder
        self._mass_or_one = np.where(inside, self.mass, 1.0)
        self._dual: np.ndarray | None = None
        self._dual_dt = 0.0

    @property
    def periodic(self) -> tuple[bool, ...]:
        """Per array axis, in the grid's (y, x) order, as tv2d takes it."""
        return self.grid.periodic

    # --- the loop's interface ------------------------------------------------------------
    def initial_velocity(self, spec: ProfileSpec | Profile | np.ndarray) -> np.ndarray:
        """v(x, y, 0) on the cells [m s⁻¹]: number, expression in x, y, callable or array."""
        if isinstance(spec, np.ndarray) and spec.ndim == 2:
            if spec.shape != self.mask.shape:
                raise ConfigError(
                    "initial.velocity", f"array must have shape (ny, nx) = {self.mask.shape}"
                )
            v0 = np.array(spec, dtype=float)
        else:
            prof = as_profile(spec, ("x", "y"), "initial.velocity")
            v0 = np.zeros(self.mask.shape)
            v0[self.mask] = prof(x=self.X[self.mask], y=self.Y[self.mask])
        v0 = np.where(self.mask, v0, 0.0)
        if not np.all(np.isfinite(v0)):
            raise ConfigError("initial.velocity", "must be finite at every cell centre")
        return v0

    def blank_terms(self) -> dict[str, np.ndarray]:
        """The term record of t = 0: no step has acted (NaN fluxes, zero forcing)."""
        return {
            "flux": np.full(self.mask.shape, np.nan),
            "forcing_impulse": np.zeros(self.mask.shape),
        }

    def describe(self) -> dict[str, Any]:
        """The model and domain as config tables (provenance of runs built from Python)."""
        return {
            "material": self.material.to_config(),
            "forcing": self.forcing.to_config(),
            "geometry": self.duct.to_config(),
            "walls": self.duct.wall.to_config(),
            "run": {"method": "grid", "tolerance": self.tolerance, "max_iter": self.max_iter},
        }

    def settings(self) -> dict[str, Any]:
        """Solver settings for provenance."""
        return {
            "solver": "implicit Euler; certified 2D weighted TV prox (davinci_fluids.prox.tv2d,"
            " upwind TV, dual FISTA with restart, plug polish)",
            "cells": list(self.duct.cells),
            "shape": self.duct.shape,
            "tolerance": self.tolerance,
            "max_iter": self.max_iter,
        }

    def forcing_impulse(self, t_new: float, dt: float) -> np.ndarray:
        """Impulse of gravity and body force on each cell over a step ending at t_new."""
        impulse = self.mass * self.forcing.gravity * dt
        if self.forcing.body_force is not None:
            f = np.zeros(self.mask.shape)
            f[self.mask] = self.forcing.body_force_at(self.X[self.mask], t_new, self.Y[self.mask])
            impulse = impulse + dt * f * self.h * self.h
        return impulse

    def wall_velocity(self, t: float) -> float:
        """V_w(t) [m s⁻¹]."""
        return self.duct.wall.velocity_at(t)

    def get_state(self) -> dict[str, Any]:
        """What a checkpoint needs for a bitwise-equal resume (the warm-start dual)."""
        return {"dual": self._dual, "dual_dt": self._dual_dt}

    def set_state(self, state: dict[str, Any] | None) -> None:
        """Restore the warm-start dual of a checkpoint (checked: it is data from a file)."""
        if not state:
            return
        dual = state.get("dual") if isinstance(state, dict) else None
        dual_dt = state.get("dual_dt") if isinstance(state, dict) else None
        ok = (
            isinstance(dual, np.ndarray) and dual.ndim == 3 and dual.shape[1:] == self.mask.shape
            and dual.dtype.kind == "f" and bool(np.all(np.isfinite(dual)))
            and isinstance(dual_dt, float) and np.isfinite(dual_dt) and dual_dt > 0
        )  # fmt: skip
        if not ok:
            raise ConfigError(
                "--resume", "the checkpoint's warm-start dual does not fit this duct"
            )
        self._dual, self._dual_dt = dual, dual_dt

    def step(self, velocity: np.ndarray, t: float, dt: float) -> DuctStepResult:
        """Advance from t to t + dt by one certified implicit Euler step."""
        t_new = t + dt
        inside = self.mask
        impulse = self.forcing_impulse(t_new, dt)
        w = np.where(inside, velocity + impulse / self._mass_or_one, 0.0)
        v_wall = self.wall_velocity(t_new)
        dual0 = None
        if self._dual is not None:
            dual0 = self._dual * (dt / self._dual_dt)
        walls = self.frictional_wall
        u, info = tv2d(
            w,
            dt * self.capacity,
            mass=self._mass_or_one,
            mask=inside,
            wall_weight=dt * self.wall_capacity if walls else None,
            wall_value=v_wall if walls else None,
            tol=self.tolerance,
            max_iter=self.max_iter,
            dual0=dual0,
            periodic=self.periodic,
        )
        if not info.converged:
            raise SimulationError(
                f"run.tolerance: the step from t = {t:.6g} could not certify a relative gap "
                f"of {self.tolerance:.1e} ({info.message}); raise run.tolerance, or lower "
                f"run.dt or geometry.cells"
            )
        q = info.dual
        self._dual, self._dual_dt = q, dt
        u = np.where(inside, u, 0.0)
        gap, gap_abs = float(info.gap), float(info.gap_abs)
        z_tv = upwind_adjoint(q[:4])  # net Coulomb outflow of each cell
        q_wall = None
        if walls:
            cap = self.wall_face_mask * (dt * self.wall_capacity)[None]
            q_wall, u, changed = self._balance_stagnant_zones(
                u, w, z_tv, q[4:8], cap, info.plug_labels
            )
            if changed:
                gap, gap_abs = self._certified_gap(u, w, dt, v_wall, q[:4], z_tv, q_wall, cap)
                if gap > self.tolerance:  # cannot happen within the polish's margin; be safe
                    raise SimulationError(
                        f"run.tolerance: the step from t = {t:.6g} lost its certificate "
                        f"(gap {gap:.2e}) when a stagnant zone was released"
                    )
        flux, wall_impulse, wall_work, dissipation = self._impulses(u, q, z_tv, q_wall, v_wall)
        return DuctStepResult(
            velocity=u,
            flux=flux,
            forcing_impulse=impulse,
            wall_impulse=wall_impulse,
            wall_work=wall_work,
            dissipation=dissipation,
            gap=gap,
            gap_abs=gap_abs,
            iterations=int(info.iterations),
            polished=bool(info.polished),
        )

    def budget_increment(
        self, before: np.ndarray, report: DuctStepResult, t_new: float
    ) -> BudgetIncrement:
        """The step's budget terms: wall impulse Σ(−q_wall), wall work V_w·(wall impulse) and
        Coulomb dissipation ⟨K u − b, q⟩, all from the dual of the step."""
        del t_new  # the wall work is already in the report
        after = report.velocity
        return BudgetIncrement(
            impulse_forcing=float(np.sum(report.forcing_impulse)),
            work_forcing=float(np.sum(after * report.forcing_impulse)),
            impulse_walls=float(report.wall_impulse),
            work_walls=float(report.wall_work),
            dissipation_friction=float(report.dissipation),
            dissipation_numerical=float(0.5 * np.sum(self.mass * (after - before) ** 2)),
        )

    def _primal_of_dual(self, w, z_tv, q_wall) -> np.ndarray:
        """u(q) = w − M⁻¹Kᵀq, the primal the dual determines (0 outside the section)."""
        return np.where(self.mask, w - (z_tv + q_wall.sum(axis=0)) / self._mass_or_one, 0.0)

    def _balance_stagnant_zones(self, u, w, z_tv, q_wall, cap, labels):
        """Wall duals (and field) that balance every region's momentum exactly.

        The polish replaces a region by its mass-weighted mean, which keeps the region's
        momentum balance with the dual's boundary fluxes; a region snapped to the wall
        velocity (a stagnant zone) changes its momentum by at most M δ.  The wall friction
        on a stagnant zone is set-valued (it is held, not slipping), so the region's wall
        duals are shifted to carry exactly the impulse that holds it.  The shift is spread
        over the wall faces in proportion to their slack in the needed direction (c_f ∓ q_f),
        so every dual stays within its capacity (a valid Coulomb flux).  A region without
        enough slack is not held: it is slipping at less than δ, so it is released to its
        mass-weighted mean (the plain polish).  Budgets and plug forces then close to
        round-off.

        Returns ``(q_wall, u, changed)``; ``changed`` means a region was released and the gap
        must be certified again.
        """
        from scipy import ndimage  # loaded by a run's steps, not by the build of a duct

        q_wall = np.array(q_wall)
        if labels is None:
            return q_wall, u, False
        inside = self.mask
        u_of_q = self._primal_of_dual(w, z_tv, q_wall)
        residual = np.where(inside, self.mass * (u - u_of_q), 0.0)
        lab = np.where(inside, labels, -1)
        ids = np.unique(lab[(lab >= 0) & (cap.sum(axis=0) > 0)])
        if ids.size == 0:
            return q_wall, u, False
        # the wall impulse −Σ Δq_f must supply the region's residual Σ_R m (u − u(q)):
        # a positive residual needs the duals lowered (slack c_f + q_f), a negative one raised
        need = np.zeros(int(lab.max()) + 1)
        need[ids] = ndimage.sum_labels(residual, lab, ids)
        need_cell = np.where(lab >= 0, need[np.maximum(lab, 0)], 0.0)
        up = need_cell[None] < 0
        slack = np.maximum(np.where(up, cap - q_wall, cap + q_wall) * (cap > 0), 0.0)
        total = np.zeros_like(need)
        total[ids] = ndimage.sum_labels(slack.sum(axis=0), lab, ids)
        total_cell = np.where(lab >= 0, total[np.maximum(lab, 0)], 0.0)
        enough = total_cell >= np.abs(need_cell)
        # divided only where there is slack (not by max(slack, 1e-300): the slack is a
        # momentum, and the solver works at any scale; docs/tv2d.md, "Scale")
        fraction = np.divide(np.abs(need_cell), total_cell, out=np.zeros_like(need_cell),
                             where=enough & (total_cell > 0))  # fmt: skip
        q_wall = q_wall + np.where(up, 1.0, -1.0) * slack * fraction[None]
        # regions that the wall cannot hold; a residual at round-off level needs nothing
        momentum = max(float(np.abs(self.mass * u_of_q).max()), np.finfo(float).tiny)
        scale = 64 * np.finfo(float).eps * momentum
        release = ids[(total[ids] < np.abs(need[ids])) & (np.abs(need[ids]) > scale)]
        if release.size == 0:
            return q_wall, u, False
        mass = np.where(inside, self.mass, 0.0)
        mean = ndimage.sum_labels(mass * u_of_q, lab, release) / ndimage.sum_labels(
            mass, lab, release
        )
        value = np.zeros_like(need)
        value[release] = mean
        freed = np.isin(lab, release)
        return q_wall, np.where(freed, value[np.maximum(lab, 0)], u), True

    def _certified_gap(self, u, w, dt, v_wall, q_tv, z_tv, q_wall, cap) -> tuple[float, float]:
        """(relative, absolute) duality gap of (u, q), evaluated by the readable twin.

        Outside tv2d's safe range of scales the pair is evaluated divided by the same exact
        powers of two as tv2d's solve (velocities by 2^e_s, masses by 2^e_m, friction and
        duals by 2^(e_s + e_m)), so that the relative gap does not underflow or overflow
        (docs/tv2d.md, "Scale"); the absolute gap is returned in the problem's units.
        """
        inside = self.mask
        u_of_q = self._primal_of_dual(w, z_tv, q_wall)
        velocity = max(float(np.abs(w[inside]).max()), abs(float(v_wall)))
        e_s, e_m = _scale_exponents(velocity, float(self.mass[inside].max()))
        lam, mass, q = dt * self.capacity, self._mass_or_one, np.concatenate([q_tv, q_wall])
        if e_s or e_m:
            with np.errstate(over="ignore", under="ignore"):
                u, w, u_of_q, v_wall = (np.ldexp(a, -e_s) for a in (u, w, u_of_q, v_wall))
                lam, cap, q = (np.ldexp(a, -(e_s + e_m)) for a in (lam, cap, q))
                mass = np.where(inside, np.ldexp(mass, -e_m), 1.0)
        prob = Problem(
            w, lam, mass, inside, "upwind", cap, np.full(inside.shape, v_wall),
            periodic=self.periodic,
        )  # fmt: skip
        local, tv, fid = gap_terms(prob, u, q)
        gap_abs = local + 0.5 * float(np.sum(np.where(inside, mass, 0.0) * (u - u_of_q) ** 2))
        rel = gap_abs / max(abs(tv + fid), 1e-300)
        with np.errstate(over="ignore", under="ignore"):
            return rel, float(np.ldexp(gap_abs, 2 * e_s + e_m))

    def _impulses(self, u, q, z_tv, q_wall, v_wall):
        """Per-cell friction impulse, wall impulse and work, Coulomb dissipation (from q)."""
        inside = self.mask
        z = z_tv
        wall_impulse = wall_work = 0.0
        # Coulomb dissipation is the dual pairing <K u − b, q>: per upwind group
        # Σ_d q_{c,d}(u_c − u_d) ≥ 0, and q_f (u − V) on wall faces
        diffs = np.stack(
            [
                u - np.roll(u, -1, axis=0),
                u - np.roll(u, 1, axis=0),
                u - np.roll(u, -1, axis=1),
                u - np.roll(u, 1, axis=1),
            ]
        )
        dissipation = float(np.sum(q[:4] * diffs))
        if q_wall is not None:
            z = z + q_wall.sum(axis=0)
            wall_impulse = -float(np.sum(q_wall))
            wall_work = v_wall * wall_impulse
            dissipation += float(np.sum(q_wall * (u - v_wall)[None] * inside[None]))
        flux = np.where(inside, -z, 0.0)
        return flux, wall_impulse, wall_work, dissipation


__all__ = ["MIN_TOLERANCE", "DuctSolver", "DuctStepResult", "upwind_adjoint"]
