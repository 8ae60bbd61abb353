"""Convergence of the 2D TV prox under refinement: calibrable sets, against their exact TV flows."""

import numpy as np
import pytest
from tv2d_cases import cell_average, disc_in_disc

from davinci_fluids.prox.tv2d import tv2d

pytestmark = pytest.mark.convergence


def test_disc_is_calibrable_error_shrinks_under_refinement():
    errors = []
    for n in (24, 48, 96):
        _, info, l1, height = disc_in_disc(n, tol=1e-6)
        assert info.converged
        errors.append((l1, height))
    l1 = np.array([e[0] for e in errors])
    orders = np.log2(l1[:-1] / l1[1:])
    print("disc L1 errors", l1, "orders", orders)
    assert np.all(np.diff(l1) < 0)
    assert l1[-1] < 0.02
    assert errors[-1][1] < 0.01  # plateau height within 1 % of 1 − 2t/R


def test_rounded_square_is_calibrable_with_mass_weights():
    """A square of side a with corners rounded to radius a/3 ≥ a/(2+√π) is calibrable.

    Convex sets are calibrable iff their curvature ≤ Per/|C| (Alter–Caselles–Chambolle); here
    1/r = 3/a ≤ Per/|C|.  With uniform density ρ its plateau drops at rate Per/(ρ|C|).
    """
    side, r, t, rho = 0.8, 0.8 / 3, 0.04, 2.0
    area = side**2 - (4 - np.pi) * r**2
    per = 4 * side - (8 - 2 * np.pi) * r
    assert 1 / r <= per / area
    exact = 1.0 - t * per / (rho * area)
    c = side / 2 - r

    def shape(x, y):
        dx = np.maximum(np.abs(x) - c, 0)
        dy = np.maximum(np.abs(y) - c, 0)
        return (np.abs(x) <= side / 2) & (np.abs(y) <= side / 2) & (dx * dx + dy * dy <= r * r)

    errs = []
    for n in (24, 96):
        h = 2.0 / n
        w = cell_average(shape, n)
        u, info = tv2d(w, t * h, mass=rho * h * h, tol=1e-6)  # physical scaling m = ρh², λ = th
        assert info.converged
        errs.append(abs(u[n // 2, n // 2] - exact))
        # a plug: the centre region is exactly uniform after the polish
        if info.polished:
            core = u[n // 2 - 3 : n // 2 + 3, n // 2 - 3 : n // 2 + 3]
            assert np.unique(core).size == 1
    print("rounded square plateau errors", errs, "order", np.log2(errs[0] / errs[1]) / 2)
    # the error oscillates with the digitisation of the shape (docs/tv2d.md); over a factor 4
    # in h it falls clearly
    assert errs[1] < 0.5 * errs[0]
    assert errs[1] < 5e-3
