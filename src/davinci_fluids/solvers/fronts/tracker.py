"""The tracker: one front-tracking run, assembled from its parts and marched to the outputs.

It builds, in order, the fields, the sampled initial data and seeds, the outer flow, the
interval integrals, the plug bookkeeping, the plug-state solver, the consistency checks,
the event machinery and the reporter; :meth:`_Tracker.run` nucleates the plugs at t = 0
and steps from event to event until every output time is reached.
"""

from __future__ import annotations

import numpy as np

from davinci_fluids.domains.channel import Channel
from davinci_fluids.model.material import DaVinciMaterial, Forcing
from davinci_fluids.model.profiles import Profile

from .consistency import _Checker
from .events import _Events
from .fields import _Fields
from .integrals import _Integrals
from .numerics import _EPS
from .outer import _OuterFlow
from .plugs import _PlugBook, remember
from .records import _State
from .report import _Reporter
from .sampling import _Sampling
from .states import _StateSolver


class _Tracker:
    """The collaborators of one run, and the march over the output times."""

    def __init__(
        self,
        material: DaVinciMaterial,
        forcing: Forcing,
        channel: Channel,
        initial: Profile,
        t_end: float,
        event_tolerance: float,
    ) -> None:
        f = self.f = _Fields(material, forcing, channel, initial)
        self.tol = max(float(event_tolerance), 4 * _EPS)
        self.t_end = float(t_end)
        self.sampling = _Sampling(f, material, channel, initial)
        self.outer = _OuterFlow(f, self.sampling, self.t_end)
        self.integrals = _Integrals(f, self.sampling)
        self.book = _PlugBook(f, self.sampling.seeds)
        self.states = _StateSolver(f, self.sampling, self.outer, self.integrals, self.book)
        self.checker = _Checker(f, self.sampling, self.outer, self.integrals)
        self.events = _Events(
            f, self.outer, self.states, self.checker, self.book, self.t_end, self.tol
        )
        self.reporter = _Reporter(f, self.sampling, self.outer)

    def run(self, times: np.ndarray) -> tuple[list[_State], list[dict]]:
        """Plug states at each output time, and the event log (nucleations first)."""
        plugs = self.book.initial_plugs()
        events = [{"time": 0.0, "kind": "nucleation", "plug_ids": [p.id]} for p in plugs]
        st = self.states.solve(0.0, plugs)
        remember(st)
        t_cur = 0.0
        states = []
        for t_out in times:
            while t_cur < t_out:
                t_cur, st, plugs = self.events.advance(t_cur, st, plugs, float(t_out), events)
            states.append(st)
        return states, events
