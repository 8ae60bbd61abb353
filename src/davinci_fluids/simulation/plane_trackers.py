r"""The plane's diagnostics: budgets every step, and at the end pressure, ψ, plugs and the step
log (docs/plane.md, "Outputs").

Budgets (:class:`PlaneTracker`) are accumulated every step from the stepper's ``total`` terms
(their identities are in :mod:`davinci_fluids.solvers.plane.solver`) and sampled at output
times; plugs, ψ and the plug forces are computed at the end from the snapshots, so a resumed
run reproduces an uninterrupted one exactly.

Plugs in the plane are connected sets of cells linked by *rigid links*: two neighbouring
cells whose strain rates and the shear at the two nodes of their common face vanish within
the certified precision (for the ``paper`` closure also the vorticity: its plugs are
∇v = 0).  A plug's forces are the sums of the step's face impulses (pressure, friction,
gravity and body force) over the faces of its cells, divided by the step, each face weighted
by the share of its dual cell that lies in the plug (1 inside, about ½ on the plug's edge).
Every impulse is the discrete divergence of a face or node stress, so that sum *is* the
boundary integral of the stresses at the plug's edge, the mean of the two sides
((NormalForce), (FrictionForce); a discrete Gauss theorem), and (Accel) divides it by the
plug's mass.  Then (Accel) is exactly the implicit step's change of the plug's velocity (its
cells' mass-weighted mean of their averaged face values), to the solver's precision; the
transport adds what it carries through the edge.  Until stop 22 the sums ran over the faces
inside the plug only (the boundary integral half a cell inside the edge), and (Accel) and the
measured dV/dt differed by 2–4e-4 of a fixed plug's acceleration whatever the tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from davinci_fluids.analysis.plug_table import plug_table_variables
from davinci_fluids.analysis.plugs_plane import (
    PlaneTracking,
    link_components,
    plane_plug_table,
    plug_records_columns,
    psi_normal_speed,
    psi_plane,
)
from davinci_fluids.simulation.checkpoint import register_record_type
from davinci_fluids.simulation.simulation import register_diagnostic
from davinci_fluids.simulation.trackers import Contribution, Tracker, events_attribute

#: budget series on time: name -> (units, long name)
SERIES = {
    "mass": ("kg m-1", "total mass ∫ρ dA (per unit depth)"),
    "momentum_x": ("kg s-1", "total x momentum ∫ρv_x dA"),
    "momentum_y": ("kg s-1", "total y momentum ∫ρv_y dA"),
    "kinetic_energy": ("J m-1", "kinetic energy ∫½ρ|v|² dA"),
    "stored_energy": ("J m-1", "stored energy ∫ρe(ρ) dA"),
    "potential_energy": ("J m-1", "potential energy ∫ρ(−g·x) dA"),
}
#: per-step log: name -> (term, units, long name)
STEP_LOG = {
    "step_residual": ("", "1", "outer residual of the paper closure's iteration (NaN: strain_rate)"),
    "step_substeps": ("substeps", "1", "CFL substeps of the step"),
    "step_smallest_substep": ("smallest_substep", "s", "smallest substep of the step"),
    "step_outer_failures": ("outer_failures", "1", "substeps whose paper iteration did not converge"),
    "step_transport_order_factor": ("transport_order_factor", "1",
                                    "smallest energy-guard factor of the second-order momentum transport over the step (1: second order kept; 0: upwind)"),
}  # fmt: skip
#: the plug table's columns: name -> (units, long name), in the Dataset's order
PLANE_PLUG_COLUMNS = {
    "time": ("s", "saved time of the record"),
    "plug_id": ("1", "persistent plug id (kept until the plug merges or splits)"),
    "cells": ("1", "cells of the plug"),
    "area": ("m2", "plug area"),
    "mass": ("kg m-1", "plug mass (PlugMass), per unit depth"),
    "centroid_x": ("m", "x of the plug's centre of mass"),
    "centroid_y": ("m", "y of the plug's centre of mass"),
    "velocity_x": ("m s-1", "x velocity of the plug (momentum / mass)"),
    "velocity_y": ("m s-1", "y velocity of the plug (momentum / mass)"),
    "angular_velocity": ("s-1", "angular velocity of the least-squares rigid motion"),
    "normal_force_x": ("N m-1", "x normal force (NormalForce): pressure on the plug's boundary"),
    "normal_force_y": ("N m-1", "y normal force (NormalForce): pressure on the plug's boundary"),
    "friction_force_x": ("N m-1", "x friction force (FrictionForce) on the plug's boundary"),
    "friction_force_y": ("N m-1", "y friction force (FrictionForce) on the plug's boundary"),
    "body_force_x": ("N m-1", "x gravity and body force on the plug"),
    "body_force_y": ("N m-1", "y gravity and body force on the plug"),
    "acceleration_x": ("m s-2", "x acceleration (Accel): total force / mass of the plug's faces"),
    "acceleration_y": ("m s-2", "y acceleration (Accel): total force / mass of the plug's faces"),
    "touches_wall": ("1", "1 where the plug touches a wall"),
}


@register_record_type
@dataclass
class PlaneRecord:
    """Running totals, samples at output times and the step log."""

    totals: dict[str, float] = field(default_factory=dict)
    samples: list[dict[str, float]] = field(default_factory=list)
    steps: list[list[float]] = field(default_factory=list)


def label_links(link_x: np.ndarray, link_y: np.ndarray, min_cells: int = 2) -> np.ndarray:
    """Plug labels from the snapshot's rigid links (stored as floats)."""
    return link_components(link_x > 0.5, link_y > 0.5, min_cells)


class PlaneTracker(Tracker):
    """Budgets, the step log, pressure, ψ and plugs of a plane run (module docstring)."""

    name = "plane"

    def initialize(self, sim, state) -> PlaneRecord:
        # cumulative series: sums of the totals the stepper reports every step
        record = PlaneRecord(totals=dict.fromkeys(sim.solver.budget_terms, 0.0))
        record.samples.append({**sim.solver.energies(state.velocity), **record.totals})
        return record

    def handle(self, sim, state, step, record: PlaneRecord) -> None:
        terms = step.report.terms
        for name in record.totals:
            record.totals[name] += float(terms[name].values)
        cert = step.report.certificate
        record.steps.append([
            float(cert.residual) if cert is not None else np.nan,
            *(float(terms[t].values) for t, _, _ in list(STEP_LOG.values())[1:]),
        ])  # fmt: skip
        if step.at_snapshot:
            record.samples.append({**sim.solver.energies(step.report.velocity), **record.totals})

    def finalize(self, sim, state) -> Contribution:
        solver = sim.solver
        record: PlaneRecord = state.records[self.name]
        out = Contribution()
        for name, (units, long_name) in SERIES.items():
            out.variables[name] = ("time", np.array([s[name] for s in record.samples]),
                                   {"units": units, "long_name": long_name})  # fmt: skip
        for name, (units, long_name) in solver.budget_terms.items():
            out.variables[name] = ("time", np.array([s[name] for s in record.samples]),
                                   {"units": units, "long_name": f"cumulative {long_name.replace(' in the step', '').replace(' of the step', '')}"})  # fmt: skip
        log = np.array(record.steps, dtype=float).reshape(-1, len(STEP_LOG))
        for k, (name, (_, units, long_name)) in enumerate(STEP_LOG.items()):
            out.variables[name] = ("step", log[:, k], {"units": units, "long_name": long_name})
        snaps = state.records["snapshots"]
        times = np.array(snaps.time)
        rho = np.array([s["density"] for s in snaps.velocity])
        vx = np.array([s["velocity_x"] for s in snaps.velocity])
        vy = np.array([s["velocity_y"] for s in snaps.velocity])
        dims = ("time", "x", "y")
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            pressure = solver.eos.pressure(rho) + 0.5 * float(
                np.trace(solver.material.background_stress)
            )
        out.variables["pressure"] = (dims, pressure, {"units": "Pa", "long_name":
                                     "mean normal stress P(rho) + tr(sigma0)/2"})  # fmt: skip
        lay = solver.layout
        per = lay.periodic
        psi = np.array([psi_plane(a, b, lay.hx, lay.hy, per) for a, b in zip(vx, vy, strict=True)])
        out.variables["psi"] = (dims, psi, {"units": "s-2", "long_name":
                                "psi = 1/2 sum_ij (d_i v_j)^2 (THEORY.md 2.3)"})  # fmt: skip
        # (PsiNormal): the normal speed of the level sets of ψ, V = −∂ₜψ ∇ψ/|∇ψ|², between
        # consecutive snapshots (NaN at t = 0 and where ∇ψ = 0)
        speed = np.full((2, *psi.shape), np.nan)
        for n in range(1, times.size):
            dt = float(times[n] - times[n - 1])
            speed[:, n] = psi_normal_speed(psi[n - 1], psi[n], dt, lay.hx, lay.hy, per)
        for k, c in enumerate("xy"):
            out.variables[f"psi_normal_velocity_{c}"] = (dims, speed[k], {
                "units": "m s-1", "long_name": f"{c} component of the (PsiNormal) velocity "
                "-d_t psi grad psi / |grad psi|^2 of the level sets of psi, from the previous "
                "snapshot"})  # fmt: skip
        id_maps, rows, events = self._plugs(solver, snaps, times, rho, vx, vy)
        out.variables["plug_id"] = (dims, id_maps, {"units": "1", "long_name":
                                    "plug id (-1 outside plugs)"})  # fmt: skip
        out.variables.update(plug_table_variables(rows, times, PLANE_PLUG_COLUMNS))
        out.attrs["events"] = events_attribute(events)
        out.attrs["plug_rule"] = ("cells joined by rigid links: both cells' D_xx, D_yy and the node "
                                  "shear of their face (paper: and the vorticity) below the "
                                  "round-off floor 1e3 eps max|v|/h where the step was polished, "
                                  "else below min(4 eps/h, sqrt(tol) V/h), eps = "
                                  "sqrt(2 gap_abs/m_min), V the flow's velocity scale (max|v| "
                                  "along walled axes, the velocity's range along periodic axes "
                                  "without frictional walls)")  # fmt: skip
        return out

    def _plugs(self, solver, snaps, times, rho, vx, vy):
        lay = solver.layout
        grid = solver.grid
        x, y = grid.centers(0), grid.centers(1)
        tracking = PlaneTracking()
        id_maps = np.full(rho.shape, -1, dtype=np.int32)
        rows: list[dict] = []
        links_x = snaps.term("rigid_links_x")
        links_y = snaps.term("rigid_links_y")
        imp_x = snaps.term("impulse_faces_x")
        imp_y = snaps.term("impulse_faces_y")
        step_dt = np.array(snaps.step_dt)
        for n, t in enumerate(times):
            if n == 0 or not np.all(np.isfinite(links_x[n])):
                continue
            labels = label_links(links_x[n], links_y[n])
            ids = tracking.assign(labels, float(t))
            id_maps[n] = ids
            table = plane_plug_table(labels, rho[n], vx[n], vy[n], x=x, y=y, hx=lay.hx,
                                     hy=lay.hy, periodic=lay.periodic, time=float(t))  # fmt: skip
            forces = self._forces(solver, labels, rho[n], imp_x[n], imp_y[n], step_dt[n])
            for rec in table:
                label = rec.pop("label", None)
                pid = int(ids[labels == label][0]) if label is not None else -1
                f = forces.get(label, {})
                row = {c: rec.get(c, np.nan) for c in plug_records_columns}
                row.update(f)
                row["plug_id"] = pid
                row["time"] = float(t)
                rows.append(row)
        return id_maps, rows, tracking.events

    @staticmethod
    def _forces(solver, labels, rho, imp_x, imp_y, dt) -> dict[int, dict[str, float]]:
        """Per plug: the face impulses of its cells' faces over the step, per unit time, each
        weighted by the share of the face's dual cell that lies in the plug, and (Accel) over
        the plug's mass (module docstring)."""
        lay = solver.layout
        face_mass = solver.face_masses(rho)
        cell_mass = rho * lay.area
        out: dict[int, dict[str, float]] = {}

        def sides(axis: int):
            """For each face normal to ``axis`` and each of its two sides (low, high): the
            label of the cell there (0 outside the box) and that cell's half of the face's
            dual cell over the face's inertia."""
            n = labels.shape[axis]
            result = []
            for cell in (lay.face_cells_x, lay.face_cells_y)[axis]():
                inside = np.expand_dims((cell >= 0) & (cell < n), 1 - axis)
                cell = np.clip(cell, 0, n - 1)
                label = np.where(inside, np.take(labels, cell, axis=axis), 0)
                half = np.where(inside, 0.5 * np.take(cell_mass, cell, axis=axis), 0.0)
                result.append((label, half / face_mass[axis]))
            return result

        faces = ((sides(0), lay.free_u), (sides(1), lay.free_w))
        for label in range(1, int(labels.max(initial=0)) + 1):
            share_x, share_y = (
                np.where(free, sum(half * (lab == label) for lab, half in side), 0.0)
                for side, free in faces
            )
            rec = {}
            for k, part in enumerate(("normal_force", "friction_force", "body_force")):
                rec[f"{part}_x"] = float(np.sum(share_x * imp_x[k]) / dt)
                rec[f"{part}_y"] = float(np.sum(share_y * imp_y[k]) / dt)
            mass = float(cell_mass[labels == label].sum())
            fx = rec["normal_force_x"] + rec["friction_force_x"] + rec["body_force_x"]
            fy = rec["normal_force_y"] + rec["friction_force_y"] + rec["body_force_y"]
            rec["acceleration_x"] = fx / mass if mass > 0 else np.nan
            rec["acceleration_y"] = fy / mass if mass > 0 else np.nan
            out[label] = rec
        return out


def plane_tracker_for(stepper) -> Tracker:
    """The plane's tracker (registered as the diagnostic ``"plane"``)."""
    return PlaneTracker()


register_diagnostic("plane", plane_tracker_for)

__all__ = ["PlaneRecord", "PlaneTracker", "label_links"]
