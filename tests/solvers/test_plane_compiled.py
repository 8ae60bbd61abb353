"""The plane run with the compiled dual loop against the same run with its Python twin."""

import numpy as np
import pytest
from plane_helpers import plane_solver, run_plane

from davinci_fluids.model.boundary import Wall
from davinci_fluids.model.pressure import make_equation_of_state

pytestmark = pytest.mark.exact  # twins (docs/developer.md, "Tests")

_F = "exp(-20*((x-0.5)**2+(y-0.5)**2))"
BUMP = [f"0.5*{_F}", _F]
FIELDS = ("density", "velocity_x", "velocity_y")


def _both(make, velocity, **run):
    out = []
    for compiled in (False, True):
        solver = make()
        solver.compiled = compiled
        out.append(run_plane(solver, velocity, **run))
    return out


@pytest.mark.parametrize("closure", ["strain_rate", "paper"])
def test_compiled_and_python_loops_give_the_same_flow(closure):
    """The bump in a periodic box with both closures: the same fields to round-off, far below
    the certified precision (the compiled loop repeats the twin's operations in order, except
    that it multiplies the strain-rate node groups matrix-free, whose sums are ordered
    differently; so a solve may stop at a neighbouring check)."""
    py, nb = _both(lambda: plane_solver((10, 10), friction=0.3, closure=closure,
                                        tolerance=1e-7), BUMP, t_end=0.01, dt=0.01)  # fmt: skip
    np.testing.assert_array_equal(nb["step_substeps"], py["step_substeps"])
    for name in FIELDS:
        scale = float(np.max(np.abs(py[name].values)))
        np.testing.assert_allclose(nb[name].values, py[name].values, rtol=0,
                                   atol=1e-9 * scale)  # fmt: skip
    assert np.max(np.abs(nb["step_iterations"].values - py["step_iterations"].values)) <= 20


def test_compiled_loop_with_walls_gravity_and_a_power_law():
    """A box with frictional walls (one of them moving) under gravity, power law: the wall
    block and the power law's shifted solve compiled, the same flow as the Python loop."""
    eos = make_equation_of_state(law="power", scale=2.0, max_density=2.0, exponent=2.0)

    def make():
        from plane_helpers import walls_of

        walls = walls_of("box", bottom=Wall(type="frictional", friction=0.4, side="bottom"),
                         top=Wall(type="frictional", friction=0.3, velocity=0.5, side="top"))  # fmt: skip
        return plane_solver((10, 8), walls=walls, eos=eos, friction=0.2,
                            gravity=(0.0, -2.0), tolerance=1e-6)  # fmt: skip

    py, nb = _both(make, ["0", "0"], t_end=0.01, dt=0.01)
    for name in FIELDS:
        scale = max(float(np.max(np.abs(py[name].values))), 1e-300)
        np.testing.assert_allclose(nb[name].values, py[name].values, rtol=0,
                                   atol=1e-9 * scale)  # fmt: skip
    assert float(np.max(np.abs(py["velocity_x"].values[-1]))) > 0  # the moving wall drags
