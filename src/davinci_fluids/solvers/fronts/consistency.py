"""Physical-consistency checks of plug states: what front tracking refuses to follow.

With a uniform σ (any density) none of these can happen.  With a non-uniform σ a plug end
may recede, the internal friction of a plug may exceed its Coulomb capacity (the plug would
break), or a new extremum may form in the outer profile; front tracking refuses each with
:class:`FrontTrackingUnsupported` rather than ignoring it.  A plug left without a
consistent state (a missed event) is a :class:`SimulationError` in any case.
"""

from __future__ import annotations

import numpy as np

from davinci_fluids.errors import SimulationError

from .errors import FrontTrackingUnsupported
from .fields import _Fields
from .integrals import _Integrals
from .outer import _OuterFlow
from .records import _Plug, _State
from .sampling import _Sampling

#: Relative slack for the physical-consistency checks (non-uniform σ only).
_CHECK_RTOL = 1e-7


class _Checker:
    """Checks each accepted state against receding ends, breaking plugs and new extrema."""

    def __init__(
        self, f: _Fields, sampling: _Sampling, outer: _OuterFlow, integrals: _Integrals
    ) -> None:
        self.f = f
        self.sampling = sampling
        self.outer = outer
        self.integrals = integrals

    def check(self, st: _State, t: float) -> None:
        """Refuse evolutions front tracking cannot follow (only possible for non-uniform σ)."""
        if np.any(st.clamped):
            i = int(np.flatnonzero(st.clamped)[0])
            raise SimulationError(
                f"plug {st.plugs[i].id} has no consistent state at t = {t:.6g} s (a missed "
                "event); report this with the configuration"
            )
        if self.f.sigma_uniform:
            return
        nodes = self.sampling.nodes
        inside = np.zeros(nodes.size, dtype=bool)
        for i, p in enumerate(st.plugs):
            if p.whole:
                inside[:] = True
                continue
            self._check_ends(st, i, p, t)
            self._check_breaking(st, i, p, t, inside)
        fold_t = self.outer.fold_t
        folded = (~inside) & (fold_t <= t)
        if np.any(folded):
            j = int(np.flatnonzero(folded)[np.argmin(fold_t[folded])])
            raise FrontTrackingUnsupported(
                f"a new extremum of the outer profile forms at x = {nodes[j]:.6g} m, "
                f"t = {fold_t[j]:.6g} s (non-uniform normal stress); front tracking "
                "does not nucleate plugs after t = 0"
            )

    def _check_ends(self, st: _State, i: int, p: _Plug, t: float) -> None:
        """A plug end must not recede: s (V' − a(x)) points outward at each interior end."""
        f = self.f
        seeds = self.sampling.seeds
        ns = len(seeds)
        lo, hi = st.l[i], st.r[i]
        scale = (
            abs(f.g) + self.sampling.kappa_max + abs(st.FR[i] - st.FL[i]) / max(st.M[i], 1e-300)
        )
        tol = _CHECK_RTOL * scale
        for side, x, s in (
            ("left", lo, seeds[p.first].s_left),
            ("right", hi, seeds[p.last].s_right),
        ):
            free = not f.periodic and (
                (side == "left" and p.first == 0) or (side == "right" and p.last == ns - 1)
            )
            if free or st.M[i] <= 0:
                continue
            acc = f.g + s * float(f.kappa(np.array([x]))[0])
            growth = s * (st.Vdot[i] - acc) * (1 if side == "left" else -1)
            if growth > tol:
                raise FrontTrackingUnsupported(
                    f"the {side} end of plug {p.id} would recede at t = {t:.6g} s "
                    f"(x = {float(f.wrap(x)):.6g} m), which front tracking does not "
                    "follow (non-uniform normal stress)"
                )

    def _check_breaking(self, st: _State, i: int, p: _Plug, t: float, inside) -> None:
        """The plug must hold together; marks the nodes it covers in ``inside``."""
        f = self.f
        sp = self.sampling
        ig = self.integrals
        lo, hi = st.l[i], st.r[i]
        # Inside the plug the friction flux F(x) = F(l) + (V' − g) ∫ₗˣρ must fit |F| ≤ c.
        xs = sp.nodes
        for sh in (-f.length, 0.0, f.length) if f.periodic else (0.0,):
            y = xs + sh
            mask = (y >= lo) & (y <= hi)  # closed: a free end is a plug edge
            if not mask.any():
                continue
            inside |= mask
            Rl = ig.mass_to(np.array([lo]))
            Ry = ig.C_rho[mask] + (sh / f.length) * ig.M_total
            flux = st.FL[i] + (st.Vdot[i] - f.g) * (Ry - Rl[0])
            excess = np.abs(flux) - sp.c_n[mask] * (1 + _CHECK_RTOL) - 1e-12 * sp.c_max
            if np.any(excess > 0):
                xb = float(y[mask][int(np.argmax(excess))])
                raise FrontTrackingUnsupported(
                    f"plug {p.id} would break at t = {t:.6g} s (internal friction exceeds "
                    f"the Coulomb capacity at x = {float(f.wrap(xb)):.6g} m)"
                )
