"""Where the Galilean defect of study 2 sits at 32^2 (same settings as galilean.py)."""

import numpy as np
from common import galilean_pair

V, T, n = 0.5, 0.125, 32
a, b, s = galilean_pair(n, V, T)
pid = np.roll(a.plug_id.values[-1], s, axis=0)
print("plug_id values", np.unique(pid))
for k, off in (("density", 0), ("velocity_x", V), ("velocity_y", 0)):
    d = np.abs(b[k].values[-1] - off - np.roll(a[k].values[-1], s, axis=0))
    i = np.unravel_index(d.argmax(), d.shape)
    # distance (cells) to the nearest plug boundary of run A
    inplug = pid >= 0
    edge = inplug != np.roll(inplug, 1, 0)
    edge |= inplug != np.roll(inplug, -1, 0)
    edge |= inplug != np.roll(inplug, 1, 1)
    edge |= inplug != np.roll(inplug, -1, 1)
    print(
        k,
        "max",
        d.max(),
        "at",
        i,
        "in plug",
        bool(inplug[i]),
        "on plug edge",
        bool(edge[i]),
        "max on edge cells",
        d[edge].max() if edge.any() else None,
        "max off edge",
        d[~edge].max(),
        "edge cells",
        int(edge.sum()),
    )
