"""Plug diagnostics as trackers, chosen by the grid's dimension.

Plugs, ψ and plug forces are computed at the end from the snapshots (not during the loop),
so a resumed run reproduces an uninterrupted one exactly.  A stepper asks for them by listing
``"plugs"`` in its ``diagnostics``; :func:`plug_tracker_for` then picks the 1D tracker
(:class:`ChannelPlugs`: a channel, or a pipe's radial reduction) or the 2D one
(:class:`SectionPlugs`: a duct cross-section).  The arithmetic is in
:mod:`davinci_fluids.analysis` (pure functions of arrays).
"""

from __future__ import annotations

import numpy as np

from davinci_fluids.analysis.channel_records import (
    PLUG_TOLERANCE_RULE,
    channel_plug_variables,
    grid_plug_records,
)
from davinci_fluids.analysis.section_records import section_plug_records, section_plug_variables
from davinci_fluids.grids import RadialGrid
from davinci_fluids.simulation.simulation import register_diagnostic
from davinci_fluids.simulation.trackers import (
    CertificateTracker,
    Contribution,
    SnapshotRecord,
    Tracker,
    events_attribute,
)


def _snapshot_arrays(state):
    """(times, velocity, friction impulse, forcing impulse, step sizes) stacked over the
    snapshots: what every plug analysis reads."""
    snaps: SnapshotRecord = state.records["snapshots"]
    return (np.array(snaps.time), np.array(snaps.velocity), snaps.term("flux"),
            snaps.term("forcing_impulse"), np.array(snaps.step_dt))  # fmt: skip


class ChannelPlugs(Tracker):
    """1D plug map, plug table, events, ψ and the friction stress on faces.

    Needs the step terms ``flux`` (friction impulse on faces) and ``forcing_impulse``
    (on cells).  On a :class:`~davinci_fluids.grids.RadialGrid` the left end is the pipe's
    axis, not a wall, and integrals are per unit length of pipe.
    """

    name = "plugs"

    def finalize(self, sim, state) -> Contribution:
        solver = sim.solver
        grid = solver.grid
        times, velocity, flux, impulse, step_dt = _snapshot_arrays(state)
        x = grid.centers(0)
        dx = grid.spacing[0]
        periodic = grid.periodic[0]
        radial = isinstance(grid, RadialGrid)
        plug_map, rows, events = grid_plug_records(
            times, velocity, flux, step_dt, impulse, x, dx, solver.mass, periodic, radial
        )
        with np.errstate(invalid="ignore"):
            stress = flux / step_dt[:, None]
        variables = channel_plug_variables(
            times=times, x=x, dx=dx, velocity=velocity, plug_map=plug_map, rows=rows, periodic=periodic,
            friction_stress=stress, radial=radial,
        )  # fmt: skip
        coords = {"x_face": variables.pop("x_face")}
        attrs = {"plug_tolerance": PLUG_TOLERANCE_RULE, "events": events_attribute(events)}
        return Contribution(variables, coords, attrs)


class SectionPlugs(Tracker):
    """2D plug maps, plug table, events, ψ and the net friction force density per cell.

    Needs the step terms ``flux`` (net friction impulse of each cell) and
    ``forcing_impulse``; where a step's polish was rejected, its certificate widens the plug
    tolerance (:func:`~davinci_fluids.analysis.section_records.section_plug_records`).
    """

    name = "plugs"

    def finalize(self, sim, state) -> Contribution:
        solver = sim.solver
        grid = solver.grid
        times, velocity, flux, impulse, step_dt = _snapshot_arrays(state)
        _, gap_abs, polished = CertificateTracker.at_snapshots(
            times, state.records.get("certificates", [])
        )
        ix, iy = grid.axis("x"), grid.axis("y")
        dx, dy = grid.spacing[ix], grid.spacing[iy]
        mask = grid.inside
        id_maps, psi, rows, events = section_plug_records(
            times=times, velocity=velocity, flux=flux, step_dt=step_dt, impulse=impulse,
            unpolished_gap_abs=np.where(polished, np.nan, gap_abs), mask=mask,
            x=grid.centers(ix), y=grid.centers(iy), dx=dx, dy=dy, mass=solver.mass,
            wall_cells=grid.wall_faces().any(axis=0),
            # the analysis names its axes: periodic (in x, in y), whatever the array order
            periodic=(grid.periodic[ix], grid.periodic[iy]),
        )  # fmt: skip
        with np.errstate(invalid="ignore", divide="ignore"):
            force_density = flux / (step_dt[:, None, None] * dx * dy)
        variables = section_plug_variables(times=times, id_maps=id_maps, psi=psi, rows=rows,
                                           mask=mask, force_density=force_density)  # fmt: skip
        return Contribution(variables, attrs={"events": events_attribute(events)})


def plug_tracker_for(stepper) -> Tracker | None:
    """The plug tracker for a stepper's grid: 1D or 2D (None for other dimensions)."""
    return {1: ChannelPlugs, 2: SectionPlugs}.get(stepper.grid.ndim, lambda: None)()


register_diagnostic("plugs", plug_tracker_for)

__all__ = ["ChannelPlugs", "SectionPlugs", "plug_tracker_for"]
