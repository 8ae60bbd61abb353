"""The local Newton refinement of the iso TV prox (``_tv2d_newton`` and its use in ``tv2d``).

Every claim is checked against an independent evaluation: the block's differences against the
readable twin's face differences, the certificate against P and D computed from their
definitions, and the refined answer against the first-order solve of the same problem within
both certificates (strong convexity).
"""

import numpy as np
import pytest
from seeds import stable_seed

from davinci_fluids.prox import _tv2d_newton as N
from davinci_fluids.prox import _tv2d_reference as R
from davinci_fluids.prox.tv2d import _reference_problem, _Setup, tv2d

pytestmark = pytest.mark.exact

PERIODIC = [(False, False), (True, False), (False, True), (True, True)]


def independent_gap(s, u, q):
    """``(P(u) − D(q), P(u))`` from the definitions (reference operators, no kernels)."""
    prob = _reference_problem(s)
    m = s.inside_bool
    n0, n1 = s.shape
    np.testing.assert_allclose(R.project_all(prob, q), q, atol=1e-13)  # q is feasible
    ui = np.where(m, u, 0.0)
    primal = 0.5 * np.sum((s.mass * (ui - s.w) ** 2)[m]) + R.tv_value(prob, ui)
    kt = R.apply_KT(prob, q)
    dual = np.sum((s.w * kt)[m]) - 0.5 * np.sum((kt**2 / s.mass)[m])
    if s.walls:
        b = np.broadcast_to(s.vw, (4, n0, n1)) * (s.cw > 0)  # wall entries: ⟨b, q⟩, b = V
        dual -= np.sum(b * q[s.ncomp :])
    return primal - dual, primal


def smooth_case(n, **kw):
    """A duct step on [−1, 1]²: paraboloid plus Δt g, friction λ = 0.0135/h (one central plug
    and plugs at the low corners; the benchmark's smooth image at a small size)."""
    h = 2.0 / n
    x = -1.0 + (np.arange(n) + 0.5) * h
    xx, yy = np.meshgrid(x, x, indexing="ij")
    return 1.05 - (xx**2 + yy**2), 0.0135 / h


@pytest.mark.parametrize("periodic", PERIODIC)
def test_block_differences_equal_the_twins_face_differences(periodic):
    """``K u_W + offsets`` are the groups' face differences, and no group outside the block
    depends on ``u_W``."""
    rng = np.random.default_rng(stable_seed(("block", periodic)))
    for _ in range(20):
        n0, n1 = rng.integers(2, 10, size=2)
        inside = rng.random((n0, n1)) < 0.85
        inside[0, 0] = True
        fx, fy = R.interior_faces(inside, periodic)
        u = np.where(inside, rng.normal(size=(n0, n1)), 0.0)
        ax, ay = R.face_differences(u, fx, fy)
        threshold = np.quantile(np.hypot(ax, ay)[inside], rng.uniform(0.05, 1.0))
        block = N.select_block(u, inside, fx, fy, threshold + 1e-12, margin=int(rng.integers(3)))
        assert block is not None
        assert np.all(inside.reshape(-1)[block.cells])
        cx, cy = block.offsets(u.reshape(-1))
        u_w = u.reshape(-1)[block.cells]
        np.testing.assert_allclose(block.kx @ u_w + cx, ax.reshape(-1)[block.groups], atol=1e-14)
        np.testing.assert_allclose(block.ky @ u_w + cy, ay.reshape(-1)[block.groups], atol=1e-14)
        # moving u on the block changes no difference outside its groups
        v = u.copy()
        v.reshape(-1)[block.cells] += rng.normal(size=block.cells.size)
        bx, by = R.face_differences(v, fx, fy)
        others = np.setdiff1d(np.arange(n0 * n1), block.groups)
        np.testing.assert_array_equal(bx.reshape(-1)[others], ax.reshape(-1)[others])
        np.testing.assert_array_equal(by.reshape(-1)[others], ay.reshape(-1)[others])


def test_newton_on_the_whole_grid_is_certified_by_the_full_problem():
    """With every cell in the block, the Newton sub-problem is the whole prox: started from a
    rough first-order pair (gap 1e-3), it reaches a pair certified to 1e-9 by P − D."""
    w, lam = smooth_case(24)
    s = _Setup(w, lam, None, None, None, None, "iso")
    u0, info0 = tv2d(w, lam, scheme="iso", tol=1e-3, newton=False, polish=False)
    assert info0.gap > 1e-5  # a rough start, far from the target
    block = N.select_block(u0, s.inside_bool, s.fx, s.fy, np.inf)
    assert block.cells.size == w.size
    cx, cy = block.offsets(u0.reshape(-1))
    assert not cx.any() and not cy.any()  # nothing is held fixed
    q0 = info0.dual
    u, qx, qy, steps = N.newton_solve(
        block, w.reshape(-1), np.ones(w.size), s.radius.reshape(-1), u0.reshape(-1),
        q0[0].reshape(-1), q0[1].reshape(-1), cx, cy, N.smoothing_levels(np.ptp(w), 1e-9),
    )  # fmt: skip
    q = np.stack([(qx * block.has_x).reshape(w.shape), (qy * block.has_y).reshape(w.shape)])
    gap, primal = independent_gap(s, u.reshape(w.shape), q)
    print(f"\nwhole-grid Newton: {steps} steps, relative gap {gap / primal:.2e}")
    assert gap / primal <= 1e-9


@pytest.mark.parametrize(
    "case",
    ["square", "disk mask", "frictional walls", "periodic x"],
)
def test_refined_solve_is_certified_and_agrees_with_the_first_order_solve(case):
    """On smooth data the refinement is used, its certificate is the true P − D of the
    returned pair, its plugs are exactly uniform, and it agrees with the first-order solve
    within both certificates."""
    n = 64
    w, lam = smooth_case(n)
    kw: dict = {}
    if case == "disk mask":
        xx, yy = np.meshgrid(*(2 * [-1.0 + (np.arange(n) + 0.5) * 2.0 / n]), indexing="ij")
        kw["mask"] = xx**2 + yy**2 <= 0.95
    elif case == "frictional walls":
        kw.update(wall_weight=0.02, wall_value=0.0)
    elif case == "periodic x":
        w = w - 0.5 * np.cos(np.pi * np.linspace(-1, 1, n, endpoint=False))[:, None]
        kw["periodic"] = (True, False)
    tol = 1e-9
    u, info = tv2d(w, lam, scheme="iso", tol=tol, **kw)
    assert info.converged and info.gap <= tol
    assert info.newton_steps > 0 and info.newton_cells > 0  # the refinement was exercised
    s = _Setup(w, lam, None, kw.get("mask"), kw.get("wall_weight"), kw.get("wall_value"), "iso",
               kw.get("periodic", (False, False)))  # fmt: skip
    gap, primal = independent_gap(s, u, info.dual)
    assert gap == pytest.approx(info.gap_abs, rel=1e-5, abs=1e-12 * primal)
    assert gap / primal <= tol
    if info.polished:
        labels = info.plug_labels
        for k in np.unique(labels[labels >= 0]):
            values = u[labels == k]
            assert np.all(values == values[0])  # plugs exactly uniform
    u_ref, info_ref = tv2d(w, lam, scheme="iso", tol=tol, newton=False, **kw)
    assert info_ref.converged and info_ref.newton_steps == 0
    inside = s.inside_bool
    dist = 0.5 * np.sum((u - u_ref)[inside] ** 2)
    assert dist <= 2.0 * (info.gap_abs + info_ref.gap_abs)  # strong convexity
    print(f"\n{case}: refined {info.iterations} it + {info.newton_steps} Newton steps "
          f"({info.newton_cells} cells), first-order {info_ref.iterations} it")  # fmt: skip


def test_refinement_is_not_tried_for_loose_tolerances_or_other_schemes():
    w, lam = smooth_case(48)
    _, info = tv2d(w, lam, scheme="iso", tol=1e-5)
    assert info.converged and info.newton_steps == 0
    _, info = tv2d(w, lam, tol=1e-9)  # upwind: the default scheme, no refinement
    assert info.converged and info.newton_steps == 0
    with pytest.raises(ValueError, match="scheme='iso' only"):
        tv2d(w, lam, scheme="upwind", newton=True)


def test_smoothing_levels_end_below_the_tolerance():
    levels = N.smoothing_levels(2.0, 1e-8)
    assert levels[0] == pytest.approx(N.EPS_START * 2.0)
    ratios = np.array(levels[:-1]) / np.array(levels[1:])
    np.testing.assert_allclose(ratios, N.EPS_FACTOR)
    assert levels[-1] <= 1e-2 * 1e-8 * 2.0 < levels[-2]


def test_refinement_without_polish_returns_the_certified_newton_pair():
    w, lam = smooth_case(64)
    u, info = tv2d(w, lam, scheme="iso", tol=1e-9, polish=False)
    assert info.converged and not info.polished and info.plug_labels is None
    assert info.newton_steps > 0
    s = _Setup(w, lam, None, None, None, None, "iso")
    gap, primal = independent_gap(s, u, info.dual)
    assert gap == pytest.approx(info.gap_abs, rel=1e-5, abs=1e-12 * primal)
    assert gap / primal <= 1e-9
