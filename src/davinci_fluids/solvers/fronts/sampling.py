"""The sampled initial data: the uniform samples of v₀, the seeds, and the sampling nodes.

v₀ is sampled on at least :data:`MIN_SAMPLES` intervals of [a, b] (an even multiple of the
cells, so that every cell centre is a node).  The seeds of the plugs are found from these
samples; the nodes are the samples together with the seed points, so that no kink of v₀
lies inside a sampling interval, and carry v₀, ρ, c, ∂ₓv₀, κ and κ' for the outer flow and
the quadratures.  A periodic channel is checked for a seam in v₀ or σ first.
"""

from __future__ import annotations

import math

import numpy as np

from davinci_fluids.domains.channel import Channel
from davinci_fluids.model.material import DaVinciMaterial
from davinci_fluids.model.profiles import Profile

from .errors import FrontTrackingUnsupported
from .fields import _Fields
from .seeds import find_seeds

#: Minimum number of sampling intervals of v₀ on [a, b].
MIN_SAMPLES = 20000


class _Sampling:
    """Samples of v₀, scales of the velocity, the seeds, and the node values.

    Attributes
    ----------
    h
        The uniform sampling interval [m].
    v_ref, v_range, v_scale
        Mean, range and scale ``max|v₀| + range`` of the sampled v₀ [m s⁻¹].
    seeds
        The :class:`_Seed` list, with the traction capacity ``c_m`` at each.
    nodes
        Sampling nodes (uniform samples ∪ seed points), with ``v0_n``, ``rho_n``, ``c_n``,
        ``dv0_n``, ``kappa_n`` and ``dkappa_n`` there, and the maxima ``rho_max``,
        ``c_max`` and ``kappa_max`` (of |κ|) over them.
    """

    def __init__(
        self, f: _Fields, material: DaVinciMaterial, channel: Channel, initial: Profile
    ) -> None:
        self.f = f
        a, b, length = f.a, f.b, f.length
        # Sampling: an even multiple of the cells, so that every cell centre is a node.
        k = max(2, 2 * math.ceil(MIN_SAMPLES / (2 * channel.cells)))
        n = k * channel.cells
        self.h = length / n
        xs = a + self.h * np.arange(n + 1)
        xs[-1] = b
        vs = f.v0(xs)
        self.v_ref = float(np.mean(vs))
        self.v_range = float(np.ptp(vs))
        self.v_scale = float(np.max(np.abs(vs))) + self.v_range
        if f.periodic:
            self._check_seam(material, initial)
        self.seeds = find_seeds(f, xs, vs, self.h, self.v_range)
        for seed in self.seeds:
            seed.c_m = float(f.traction(np.array([seed.m]))[0])
        self._build_nodes(xs)
        self.rho_max = float(np.max(self.rho_n))
        self.c_max = float(np.max(self.c_n)) if self.c_n.size else 0.0
        self.kappa_max = float(np.max(np.abs(self.kappa_n))) if self.kappa_n.size else 0.0

    def _check_seam(self, material: DaVinciMaterial, initial: Profile) -> None:
        """Refuse v₀ or σ discontinuous across the periodic seam x = a ≡ b."""
        a, b = self.f.a, self.f.b
        # Evaluate the raw profiles at both ends (the wrapped ones would agree trivially).
        ends = np.array([a, b])
        raw = initial(x=ends)
        seam = abs(raw[1] - raw[0])
        if seam > 1e-9 * self.v_scale + 1e-300:
            raise FrontTrackingUnsupported(
                f"the initial velocity jumps by {seam:.3g} m/s across the periodic seam "
                f"x = {a:g} ≡ {b:g}; front tracking needs a continuous v0"
            )
        sig = material.normal_stress_at(ends)
        if abs(sig[1] - sig[0]) > 1e-9 * max(abs(sig[0]), 1e-300):
            raise FrontTrackingUnsupported(
                "the normal stress is discontinuous across the periodic seam"
            )

    def _build_nodes(self, xs: np.ndarray) -> None:
        """Sampling nodes = uniform grid ∪ seed points, so no kink of v₀ lies inside."""
        f = self.f
        pts = np.array([f.wrap(z) for s in self.seeds for z in (s.p, s.q, s.m)], dtype=float)
        if f.periodic:
            pts = pts[pts < f.b]
        keep = np.ones(xs.size, dtype=bool)
        if pts.size:
            # Drop grid nodes that (nearly) coincide with a seed point: the seed point wins.
            j = np.clip(np.searchsorted(xs, pts), 1, xs.size - 1)
            for idx in (j - 1, j):
                keep[idx[np.abs(xs[idx] - pts) < 1e-6 * self.h]] = False
            keep[0] = keep[-1] = True  # a and b stay nodes
        nodes = np.unique(np.concatenate([xs[keep], pts]))
        self.nodes = nodes
        self.v0_n = f.v0(nodes)
        self.rho_n = f.rho(nodes)
        self.c_n = f.traction(nodes)
        _, self.dv0_n, _ = f.stencil(f.v0, nodes, 1e-2 * self.h)
        self.kappa_n, self.dkappa_n = f.kappa(nodes, derivative=True)
