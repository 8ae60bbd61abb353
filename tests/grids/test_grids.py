"""The grid notion: faces, walls, metric and coordinates, in 1D, 2D and 3D."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import davinci_fluids as dv
from davinci_fluids.prox import _tv2d_reference as R

pytestmark = pytest.mark.exact


@settings(max_examples=60, deadline=None)
@given(
    mask=arrays(bool, st.tuples(st.integers(3, 9), st.integers(3, 9))),
    periodic=st.tuples(st.booleans(), st.booleans()),
)
def test_faces_equal_the_prox_twin(mask, periodic):
    """The grid's interior and wall faces are the ones the 2D prox uses (same convention)."""
    grid = dv.CartesianGrid(("y", "x"), (0, 0), (1, 1), mask.shape, periodic, mask=mask)
    fx, fy = R.interior_faces(mask, periodic)
    gx, gy = grid.interior_faces()
    np.testing.assert_array_equal(gx, fx)
    np.testing.assert_array_equal(gy, fy)
    np.testing.assert_array_equal(grid.wall_faces(), R.wall_faces(mask, periodic))


def test_a_box_has_its_boundary_as_walls_in_3d():
    n = (3, 4, 5)
    grid = dv.CartesianGrid(("x", "y", "z"), (0, 0, 0), (1, 2, 3), n)
    walls = grid.wall_faces()
    assert walls.shape == (6, *n)
    assert walls.sum() == 2 * (n[0] * n[1] + n[1] * n[2] + n[0] * n[2])
    assert np.isclose(grid.cell_volumes.sum(), 6.0)
    periodic = dv.CartesianGrid(("x", "y", "z"), (0, 0, 0), (1, 2, 3), n, (True, True, True))
    assert not periodic.wall_faces().any()
    assert grid.measure_per == "volume"
    # face areas normal to z: dx*dy, one row per face position
    assert grid.face_areas("z").shape == (3, 4, 6)
    np.testing.assert_allclose(grid.face_areas("z"), (1 / 3) * (2 / 4))


def test_radial_metric_is_the_discs():
    grid = dv.RadialGrid(2.0, 50)
    assert np.isclose(grid.cell_volumes.sum(), np.pi * 4.0)
    faces = grid.faces(0)
    np.testing.assert_array_equal(grid.face_areas(0), 2 * np.pi * faces)
    assert grid.face_areas(0)[0] == 0.0  # the axis is no wall
    assert grid.measure_per == "length"


def test_domains_expose_their_grid_in_one_axis_convention():
    channel = dv.Channel(-1.0, 2.0, 30, dv.Wall("periodic", side="left"),
                         dv.Wall("periodic", side="right"))  # fmt: skip
    assert channel.grid.axes == ("x",) and channel.grid.periodic == (True,)
    np.testing.assert_array_equal(channel.grid.centers(0), channel.centers)
    duct = dv.Duct.rectangle((0, 2), (0, 1), (20, 10), periodic=(True, False))
    grid = duct.grid
    assert grid.axes == ("y", "x") and grid.shape == duct.mask.shape == (10, 20)
    # the config's [in_x, in_y] becomes per array axis, by name
    assert grid.periodic[grid.axis("x")] and not grid.periodic[grid.axis("y")]
    coords = grid.coordinates()
    assert coords["x"][3, 7] == grid.centers("x")[7] and coords["y"][3, 7] == grid.centers("y")[3]


def test_bad_grids_are_refused_with_the_key():
    with pytest.raises(dv.ConfigError, match="geometry.cells"):
        dv.CartesianGrid(("x",), (0,), (1,), (2,))
    with pytest.raises(dv.ConfigError, match="geometry.x"):
        dv.CartesianGrid(("x",), (1,), (0,), (5,))
