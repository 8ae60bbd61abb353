"""Finite-volume channel solver: each implicit Euler step is one exact weighted TV prox.

Discretisation (THEORY.md §3).  Cells i of width h_i carry the mean velocity u_i.  Integrating
ρ ∂ₜv = ρg + f + ∂ₓ(γσ_xx sgn ∂ₓv) over a cell and a step, implicitly in the friction, gives

.. math::

    m_i (u_i^{n+1} - w_i) = s_{i+1} - s_i,\\qquad
    w_i = u_i^n + \\Delta t\\,(g + f_i^{n+1}/\\rho_i),\\qquad m_i = \\rho_i h_i,

where s_k/Δt is the friction flux γσ_xx sgn(∂ₓv) on face k, set-valued at zero jump.  These are
exactly the optimality conditions of

.. math::

    u^{n+1} = \\operatorname{argmin}_u \\tfrac12\\sum_i m_i (u_i - w_i)^2
        + \\Delta t \\sum_f c_f |u_{f+1} - u_f| + \\Delta t \\sum_{walls} c_w |u_b - V_w|,

with c_f = γσ_xx at interior faces and c_w = γ_w σ_xx at frictional walls, solved exactly by
:func:`davinci_fluids.prox.tv1d`.  No regularisation of sgn: plugs are exactly uniform.

The friction flux is recovered from the same conditions (:func:`friction_fluxes`), which gives
plug forces as boundary integrals (FrictionForce) and exact discrete budgets.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from davinci_fluids.analysis.budgets import BudgetIncrement, channel_increment
from davinci_fluids.domains.channel import Channel
from davinci_fluids.errors import ConfigError
from davinci_fluids.fields import FieldSpec
from davinci_fluids.grids import Grid, RadialGrid
from davinci_fluids.model.material import DaVinciMaterial, Forcing
from davinci_fluids.model.profiles import as_profile
from davinci_fluids.prox import tv1d
from davinci_fluids.prox.tv1d import fuse_rounding_plugs
from davinci_fluids.solvers.base import Certificate, Term

EPS = float(np.finfo(np.float64).eps)

#: the metrics a channel-like 1D grid may carry, by the name of the ``geometry`` argument
METRICS = ("planar", "axisymmetric")


@dataclass(frozen=True)
class StepResult:
    """One implicit step: the new velocity and what the budgets need.

    Attributes
    ----------
    velocity : (N,) new cell velocities [m s⁻¹].
    flux : (N+1,) friction impulse per area s_k on every face k (walls at 0 and N) over the
        step [Pa s]; flux/Δt is the friction stress.  Positive s_k pushes cell k upward (+ẑ).
    forcing_impulse : (N,) impulse of gravity and body force per area on each cell [Pa s].
    """

    velocity: np.ndarray
    flux: np.ndarray
    forcing_impulse: np.ndarray
    #: units of the impulses: per unit area of a channel, per unit length of a pipe
    per: str = "area"

    @property
    def terms(self) -> Mapping[str, Term]:
        """The step's impulses by name, with their locations (the stepper protocol)."""
        units = "Pa s" if self.per == "area" else "N s m-1"
        return {
            "flux": Term(self.flux, "faces", units, "friction impulse on faces over the step"),
            "forcing_impulse": Term(
                self.forcing_impulse, "cells", units, "impulse of gravity and body force"
            ),
        }

    @property
    def certificate(self) -> Certificate | None:
        """None: the step is exact (the taut string needs no certificate)."""
        return None


class ChannelGridSolver:
    """Exact implicit-Euler stepper of the channel flow on a finite-volume grid.

    Parameters
    ----------
    material, forcing, channel
        The model and the domain; validated when this object is built.
    metric
        ``"cartesian"`` (the channel, per unit area) or ``"radial"`` (a round pipe, on a
        :class:`~davinci_fluids.grids.RadialGrid`); the same choice as ``geometry``, by the
        grid's name for it.
    geometry
        Former name of ``metric``: ``"planar"`` (the channel, per unit area) or ``"axisymmetric"``: a round pipe with
        v = v(r) ẑ on r ∈ [0, R] = [channel.a, channel.b] (a = 0; the profiles' ``x`` is r; the
        right wall is the pipe wall).  The duct's TV flow then reduces exactly to a 1D weighted
        problem with cell masses ρπ(r₊² − r₋²) and face weights γp·2πr (THEORY.md §3).

    Notes
    -----
    With no forcing, uniform weights and free or far walls, one step of size t *is* the
    exact TV flow at time t (THEORY.md §3, after Jalalzai); the step size then matters only
    for output times.  With forcing, walls and non-uniform weights, implicit Euler is first
    order in Δt.
    """

    name = "grid"
    fields = (FieldSpec("velocity", "m s-1", "velocity along z"),)
    #: trackers the loop adds for this stepper (:mod:`davinci_fluids.simulation.plug_trackers`)
    diagnostics = ("plugs",)
    #: output dimension names: a pipe's r is written as ``x``, as it always was
    output_axes = ("x",)

    def __init__(
        self,
        material: DaVinciMaterial,
        forcing: Forcing,
        channel: Channel,
        *,
        geometry: str = "planar",
        metric: str | None = None,
    ) -> None:
        if metric is not None:  # the grid's metric by its own name; `geometry` is the old one
            if metric not in ("cartesian", "radial"):
                raise ConfigError("metric", f"must be 'cartesian' or 'radial', got {metric!r}")
            geometry = "planar" if metric == "cartesian" else "axisymmetric"
        if geometry not in METRICS:
            raise ConfigError("geometry", f"must be 'planar' or 'axisymmetric', got {geometry!r}")
        if geometry == "axisymmetric" and (channel.a != 0.0 or channel.periodic):
            raise ConfigError(
                "geometry.x", "a round pipe runs over r in [0, R]: a = 0, no periodic ends"
            )
        forcing.along_flow()  # a unidirectional flow: g along z, a number (else ConfigError)
        self.material = material
        self.forcing = forcing
        self.channel = channel
        self.geometry = geometry
        # The metric is the grid's: per unit area of the channel's (y, z) plane; or, for a
        # round pipe with v = v(r) ẑ, per unit length of pipe, the annulus area of a cell and
        # the circumference of a face (the TV of a radial function is ∫ γp |∂ᵣv| 2πr dr).
        grid: Grid = channel.grid if geometry == "planar" else RadialGrid(channel.b, channel.cells)
        self.grid = grid
        x = grid.centers(0)
        faces = grid.faces(0)
        self.x = x
        self.density = material.density_at(x)
        self.cell_measure = grid.cell_volumes
        face_measure = grid.face_areas(0)
        self.mass = self.density * self.cell_measure
        sigma_faces = material.normal_stress_at(faces)
        #: Coulomb capacities on every face (γσ_xx [Pa]; times 2πr for a pipe); the two ends
        #: hold the wall values.
        wall_friction = np.full(faces.size, material.friction)
        wall_friction[0] = channel.left.friction if channel.left.has_friction else 0.0
        wall_friction[-1] = channel.right.friction if channel.right.has_friction else 0.0
        self.capacity = wall_friction * sigma_faces * face_measure
        if channel.periodic:
            # the seam is an ordinary interior face of the cycle (σ is periodic in practice;
            # the mean of the two end values keeps the problem symmetric if it is not)
            self.seam_capacity = material.friction * 0.5 * (sigma_faces[0] + sigma_faces[-1])
            self.capacity[0] = self.capacity[-1] = 0.0
        else:
            self.seam_capacity = 0.0
        self._uniform_mass = bool(np.all(self.mass == self.mass[0]))

    # --- the loop's interface (shared with the duct solver) --------------------------------
    def initial_velocity(self, spec) -> np.ndarray:
        """v(x, 0) on the cells [m s⁻¹]: number, expression in x, callable or array.

        For a round pipe an expression may use ``r`` (the distance from the axis) as well as
        ``x`` (the same coordinate); a callable takes ``x``.
        """
        if isinstance(spec, np.ndarray) and spec.ndim == 1:
            v0 = np.asarray(spec, dtype=float)
            if v0.shape != self.x.shape:
                raise ConfigError("initial.velocity", f"array must have {self.x.size} values")
        elif self.geometry == "axisymmetric" and not callable(spec):
            v0 = as_profile(spec, ("r", "x"), "initial.velocity")(r=self.x, x=self.x)
        else:
            v0 = as_profile(spec, ("x",), "initial.velocity")(x=self.x)
        if not np.all(np.isfinite(v0)):
            raise ConfigError("initial.velocity", "must be finite at every cell centre")
        return v0

    def blank_terms(self) -> dict[str, np.ndarray]:
        """The term record of t = 0: no step has acted (NaN fluxes, zero forcing)."""
        return {"flux": np.full(self.x.size + 1, np.nan), "forcing_impulse": np.zeros(self.x.size)}

    def get_state(self) -> None:
        """The stepper keeps no state between steps (checkpoints store nothing for it)."""
        return None

    def set_state(self, state) -> None:
        del state

    def budget_increment(
        self, before: np.ndarray, report: StepResult, t_new: float
    ) -> BudgetIncrement:
        """The step's budget terms from its face impulses (:func:`channel_increment`)."""
        return channel_increment(
            before, report.velocity, self.mass, report.forcing_impulse, report.flux,
            self.wall_velocities(t_new), self.channel.periodic,
        )  # fmt: skip

    def describe(self) -> dict[str, Any]:
        """The model and domain as config tables (provenance of runs built from Python)."""
        ch = self.channel
        if self.geometry == "axisymmetric":
            geometry: dict[str, Any] = {"kind": "pipe", "radius": ch.b, "cells": int(ch.cells)}
            walls: dict[str, Any] = ch.right.to_config()
        else:
            geometry = ch.to_config()
            walls = {"left": ch.left.to_config(), "right": ch.right.to_config()}
        return {
            "material": self.material.to_config(),
            "forcing": self.forcing.to_config(),
            "geometry": geometry,
            "walls": walls,
            "run": {"method": "grid"},
        }

    def settings(self) -> dict[str, Any]:
        """Solver settings for provenance."""
        out: dict[str, Any] = {
            "solver": "implicit Euler; exact weighted taut-string TV prox (davinci_fluids.prox.tv1d)",
            "cells": self.channel.cells,
        }
        if self.geometry == "axisymmetric":
            out["geometry"] = "pipe (exact radial reduction: x is the distance r from the axis)"
        return out

    def forcing_impulse(self, t_new: float, dt: float) -> np.ndarray:
        """Impulse per area of gravity and body force over a step ending at t_new [Pa s]."""
        impulse = self.mass * self.forcing.gravity * dt
        if self.forcing.body_force is not None:
            impulse = impulse + dt * self.forcing.body_force_at(self.x, t_new) * self.cell_measure
        return impulse

    def wall_velocities(self, t: float) -> tuple[float, float]:
        """(V_left, V_right) at time t [m s⁻¹]."""
        return self.channel.left.velocity_at(t), self.channel.right.velocity_at(t)

    def step(self, velocity: np.ndarray, t: float, dt: float) -> StepResult:
        """Advance from t to t + dt by one exact implicit Euler step."""
        t_new = t + dt
        impulse = self.forcing_impulse(t_new, dt)
        w = velocity + impulse / self.mass
        v_left, v_right = self.wall_velocities(t_new)
        left = (dt * self.capacity[0], v_left) if self.capacity[0] > 0 else None
        right = (dt * self.capacity[-1], v_right) if self.capacity[-1] > 0 else None
        u = tv1d(
            w,
            dt * self.capacity[1:-1],
            None if self._uniform_mass and self.mass[0] == 1.0 else self.mass,
            left_wall=left,
            right_wall=right,
            periodic=dt * self.seam_capacity if self.channel.periodic else None,
        )
        # a plug at capacity on every face would carry the sums' rounding into the next step
        # (fuse_rounding_plugs): make it exactly uniform, to the step's rounding bound
        scale = max(np.max(np.abs(u)), np.max(np.abs(w)), abs(v_left), abs(v_right))
        u = fuse_rounding_plugs(
            u, self.mass, 2 * u.size * EPS * scale, periodic=self.channel.periodic
        )
        flux = friction_fluxes(
            u, w, self.mass, dt * self.capacity, (v_left, v_right),
            dt * self.seam_capacity if self.channel.periodic else None,
        )  # fmt: skip
        return StepResult(u, flux, impulse, "area" if self.geometry == "planar" else "length")


def friction_fluxes(
    u: np.ndarray,
    w: np.ndarray,
    mass: np.ndarray,
    capacity: np.ndarray,
    wall_velocity: tuple[float, float],
    seam_capacity: float | None = None,
) -> np.ndarray:
    """Friction impulses s_k on faces k = 0..N from a solved step (the dual variable).

    From m_i (u_i − w_i) = s_{i+1} − s_i, s is known up to s_0, which is fixed by any face where
    the Coulomb law is sharp: s_k = c_k sgn(u_k − u_{k−1}) at a jump, s_0 = c_L sgn(u_0 − V_L) at
    a slipping wall, s_0 = 0 at a free end.  Where no such face exists (one rigid plug held by
    the walls) the flux is not unique and the feasible value nearest zero is returned.

    Parameters
    ----------
    u, w, mass : (N,) solution, data and cell masses.
    capacity : (N+1,) Δt·c on faces; entries 0 and N are the walls (0 for a free end).
    wall_velocity : (V_L, V_R).
    seam_capacity : Δt·c of the periodic seam, or None.

    Returns
    -------
    (N+1,) array; for a periodic channel entries 0 and N are equal (the seam).
    """
    n = u.size
    cumulative = np.concatenate(([0.0], np.cumsum(mass * (u - w))))  # s_k − s_0
    if seam_capacity is None and capacity[0] == 0.0:
        return cumulative  # free left end: s_0 = 0
    jumps = np.diff(u)
    scale = np.max(np.abs(u)) + np.max(np.abs(w)) + 1e-300
    tol = 2 * n * np.finfo(float).eps * scale
    candidates = []  # (|jump|, s_0) from every face where the Coulomb law is sharp
    big = np.flatnonzero(np.abs(jumps) > tol)
    if big.size:
        k = big[np.argmax(np.abs(jumps[big]))] + 1
        candidates.append((abs(jumps[k - 1]), capacity[k] * np.sign(jumps[k - 1]) - cumulative[k]))
    if seam_capacity is not None:
        jump = u[0] - u[-1]
        if abs(jump) > tol:
            candidates.append((abs(jump), seam_capacity * np.sign(jump)))
    else:
        slip_left = u[0] - wall_velocity[0]
        if capacity[0] > 0 and abs(slip_left) > tol:
            candidates.append((abs(slip_left), capacity[0] * np.sign(slip_left)))
        slip_right = wall_velocity[1] - u[-1]
        if capacity[-1] > 0 and abs(slip_right) > tol:
            candidates.append(
                (abs(slip_right), capacity[-1] * np.sign(slip_right) - cumulative[-1])
            )
        elif capacity[-1] == 0:
            candidates.append((np.inf, -cumulative[-1]))  # free right end: s_N = 0
    if candidates:
        s0 = max(candidates, key=lambda c: c[0])[1]
    else:
        # one plug stuck to the walls: any s_0 within both capacities is a valid flux
        upper = min(capacity[0], capacity[-1] - cumulative[-1])
        lower = max(-capacity[0], -capacity[-1] - cumulative[-1])
        s0 = float(np.clip(0.0, lower, upper))
    return s0 + cumulative
