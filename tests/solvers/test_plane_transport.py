"""The plane's momentum transport (solvers/plane/transport.py): its order on an exact
translation, and the properties both orders keep on random states (exact conservation of
momentum, a kinetic energy that never increases, a maximum principle)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from davinci_fluids.solvers.plane.implicit import upwind_face_density
from davinci_fluids.solvers.plane.mac import MacLayout
from davinci_fluids.solvers.plane.transport import (
    _advect_component,
    _energy_factor,
    advect_momentum,
    advective_rate,
)

pytestmark = pytest.mark.exact


def _translation_error(n: int, order: int, t_end: float = 0.25) -> float:
    """L1 error of the x-face component f = sin(2πx) cos(2πy) + ½ sin(2πy) carried by a
    uniform flow (U, W) = (1, ½) of unit density over a periodic [0, 1]² for ``t_end``,
    against the exact f(x − Ut, y − Wt), at Δt (U + W)/h = 0.3."""
    h = 1.0 / n
    U, W = 1.0, 0.5
    x_face = np.arange(n)[:, None] * h  # the x-faces (i, j) sit at (i h, (j + ½) h)
    y_face = (np.arange(n)[None, :] + 0.5) * h

    def exact(t):
        x, y = x_face - U * t, y_face - W * t
        return np.sin(2 * np.pi * x) * np.cos(2 * np.pi * y) + 0.5 * np.sin(2 * np.pi * y)

    steps = int(np.ceil(t_end * (U + W) / (0.3 * h)))
    dt = t_end / steps
    mass = np.full((n, n), h * h)
    flux_x = np.full((n, n), U * h)  # ρ U hy on the x-faces
    flux_y = np.full((n, n), W * h)  # ρ W hx on the y-faces
    free = np.ones((n, n), dtype=bool)
    f = exact(0.0)
    for _ in range(steps):
        f, lost, _theta = _advect_component(f, mass, mass, flux_x, flux_y, True, True, dt, free,
                                            order)  # fmt: skip
        assert lost == 0.0
    return float(np.abs(f - exact(t_end)).mean())


def test_translation_orders():
    """Upwind converges at first order, the Fromm–Heun transport with its limiters at second
    order (L1, between 32² and 64² and between 64² and 128²)."""
    errors = {order: [_translation_error(n, order) for n in (32, 64, 128)] for order in (1, 2)}
    orders = {k: np.log2(np.array(e[:-1]) / np.array(e[1:])) for k, e in errors.items()}
    assert np.all((orders[1] > 0.8) & (orders[1] < 1.2)), orders
    assert np.all(orders[2] > 1.8), orders
    assert errors[2][-1] < errors[1][-1] / 20, errors


@st.composite
def _states(draw):
    """A random MAC state: grid, walls, densities, velocities and the step's new density from
    the mass flux of the implicit step's face density, at an advective Courant number 0.25."""
    nx, ny = draw(st.integers(2, 6)), draw(st.integers(2, 6))
    periodic = (draw(st.booleans()), draw(st.booleans()))
    layout = MacLayout(nx, ny, 1.0 / nx, 0.7 / ny, periodic)
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    rho = rng.uniform(0.8, 1.2, (nx, ny))
    u = np.where(layout.free_u, rng.normal(size=(layout.nfx, ny)), 0.0)
    w = np.where(layout.free_w, rng.normal(size=(nx, layout.nfy)), 0.0)
    order = draw(st.sampled_from([1, 2]))
    dt = 0.25 / max(advective_rate(layout, u, w), 1e-12)
    rhat_x, rhat_y = upwind_face_density(layout, rho, u, w, order)
    rho_new = rho - dt * (layout.divergence_matrix(rhat_x, rhat_y) @ layout.join(u, w)).reshape(
        nx, ny
    )
    return layout, rho, rho_new, rhat_x, rhat_y, u, w, dt, order


@settings(max_examples=150, deadline=None)
@given(_states())
def test_transport_conserves_momentum_and_never_makes_kinetic_energy(state):
    """Both orders: the momentum of the free faces plus what the walls took equals the momentum
    before, to round-off; each component's kinetic energy does not increase; and every new
    velocity lies within the old velocities' range (0 included where there are walls)."""
    layout, rho, rho_new, rhat_x, rhat_y, u, w, dt, order = state
    moved = advect_momentum(layout, u, w, rho, rho_new, rhat_x, rhat_y, dt, order=order)
    mo_x, mo_y = layout.face_masses(rho)
    mn_x, mn_y = layout.face_masses(rho_new)
    for k, (old, new, m_old, m_new, free) in enumerate(
        ((u, moved.u, mo_x, mn_x, layout.free_u), (w, moved.w, mo_y, mn_y, layout.free_w))
    ):
        scale = float(np.sum(m_old * np.abs(old))) + 1e-300
        momentum = float(np.sum(m_new * new)) + moved.wall_impulse[k]
        assert abs(momentum - float(np.sum(m_old * old))) <= 1e-12 * scale
        energy_old = 0.5 * float(np.sum(m_old * old**2))
        assert 0.5 * float(np.sum(m_new * new**2)) <= energy_old * (1 + 1e-12)
        bounds = old if free.all() else np.append(old[free], 0.0)
        assert np.all(new[free] <= bounds.max() + 1e-12 * np.abs(bounds).max())
        assert np.all(new[free] >= bounds.min() - 1e-12 * np.abs(bounds).max())
        assert np.all(new[~free] == 0.0)
    assert 0.0 <= moved.order_factor <= 1.0
    assert order == 2 or moved.order_factor == 1.0


@pytest.mark.parametrize("order", [1, 2])
def test_uniform_velocity_stays_uniform(order):
    """A uniform flow over a periodic box at varying density: every face keeps its velocity
    (the transport is consistent, and the limiters do not act on a constant field)."""
    layout = MacLayout(7, 5, 1.0 / 7, 1.0 / 5, (True, True))
    rng = np.random.default_rng(3)
    rho = rng.uniform(0.8, 1.2, (7, 5))
    u, w = np.full((7, 5), 0.8), np.full((7, 5), -0.3)
    dt = 0.3 / advective_rate(layout, u, w)
    rhat_x, rhat_y = upwind_face_density(layout, rho, u, w, order)
    rho_new = rho - dt * (layout.divergence_matrix(rhat_x, rhat_y) @ layout.join(u, w)).reshape(
        7, 5
    )
    moved = advect_momentum(layout, u, w, rho, rho_new, rhat_x, rhat_y, dt, order=order)
    assert np.allclose(moved.u, 0.8, rtol=0, atol=1e-14)
    assert np.allclose(moved.w, -0.3, rtol=0, atol=1e-14)
    assert moved.order_factor == 1.0


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(-0.5, 1.5))
def test_energy_factor_is_the_largest_admissible(seed, where):
    """The energy guard's θ against brute force: the kinetic energy at θ stays within the
    budget, and at any larger θ ≤ 1 it exceeds it (the budget set between the upwind energy
    and the uncorrected one, or outside that range, by ``where``)."""
    rng = np.random.default_rng(seed)
    n = 12
    low, correction = rng.normal(size=n), rng.normal(size=n)
    mass = rng.uniform(0.5, 2.0, n)
    free = rng.random(n) < 0.8
    live = free & (mass > 0)

    def energy(theta):
        m = (low + theta * correction)[live]
        return 0.5 * float(np.sum(m * m / mass[live]))

    budget = energy(0.0) + where * (energy(1.0) - energy(0.0))
    theta = _energy_factor(low, correction, mass, free, budget)
    allowed = max(budget, energy(0.0))  # never asked to do better than upwind
    assert 0.0 <= theta <= 1.0
    assert energy(theta) <= allowed * (1 + 1e-12) + 1e-15
    larger = np.linspace(theta, 1.0, 50)[1:]
    if theta < 1.0:
        assert np.all([energy(t) > allowed for t in larger[larger > theta * (1 + 1e-9) + 1e-9]])


def test_energy_factor_of_a_correction_orthogonal_to_a_full_budget_is_zero():
    """The degenerate case of the guard's quadratic a θ² + b θ ≤ room: b = 0 and no room (the
    upwind energy fills the budget, the correction orthogonal to the momentum), met by an
    exactly uniform velocity, as the rigid polish leaves a jammed box.  Only θ = 0 is
    admissible; the root formula read 0/0 there (a NaN velocity stopped such a run)."""
    low = np.array([1.0, 1.0])
    correction = np.array([1e-20, -1e-20])  # Σ low·correction = 0 exactly
    mass = np.ones(2)
    free = np.ones(2, dtype=bool)
    theta = _energy_factor(low, correction, mass, free, budget=1.0)  # the upwind energy
    assert theta == 0.0
