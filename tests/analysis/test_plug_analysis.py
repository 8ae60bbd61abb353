"""Plug detection, ids over time, ψ and the weak (PsiNormal) speed on simple exact inputs."""

import numpy as np
import pytest

from davinci_fluids.analysis.plugs import (
    PlugRun,
    PlugTracker,
    find_plugs,
    plug_tolerance,
    psi_cells,
    psi_faces,
    psi_front_speed,
)

pytestmark = pytest.mark.exact


def test_runs_of_equal_values_are_plugs():
    u = np.array([0.0, 1.0, 1.0, 1.0, 2.0, 3.0, 3.0])
    assert find_plugs(u) == [PlugRun(1, 4), PlugRun(5, 7)]


def test_tolerance_is_the_kernel_rounding_not_a_magic_number():
    u = np.array([1.0, 1.0 + 1e-15, 2.0, 2.0 + 1e-9])
    assert np.isclose(
        plug_tolerance(u), 2 * 4 * np.finfo(float).eps * np.max(np.abs(u)), rtol=1e-15
    )
    assert find_plugs(u) == [PlugRun(0, 2)]  # 1e-15 is rounding; 1e-9 is a real difference


def test_periodic_plug_across_the_seam():
    u = np.array([5.0, 5.0, 1.0, 2.0, 3.0, 5.0, 5.0])
    assert find_plugs(u, periodic=True) == [PlugRun(5, 9)]
    assert find_plugs(u, periodic=False) == [PlugRun(0, 2), PlugRun(5, 7)]
    assert find_plugs(np.full(6, 2.0), periodic=True) == [PlugRun(0, 6)]


def test_ids_persist_and_merges_keep_the_oldest():
    tracker = PlugTracker(10)
    assert tracker.assign([PlugRun(1, 3), PlugRun(6, 8)], 0.0) == [0, 1]
    assert tracker.assign([PlugRun(0, 4), PlugRun(5, 9)], 1.0) == [0, 1]
    assert tracker.assign([PlugRun(0, 10)], 2.0) == [0]
    assert (2.0, "merge", (0, 1)) in tracker.events
    assert tracker.assign([PlugRun(0, 10)], 3.0) == [0]


def test_psi_zero_inside_plugs_half_gradient_squared_outside():
    dx = 0.1
    u = np.array([0.0, 0.2, 0.4, 0.4, 0.4, 0.3])
    faces = psi_faces(u, dx)
    np.testing.assert_allclose(faces, 0.5 * (np.diff(u) / dx) ** 2)
    cells = psi_cells(u, dx)
    assert cells[3] == 0.0 and cells[2] > 0 and cells[4] > 0


def test_weak_psi_speed_of_a_moving_jump():
    """A ψ step moving right by 3 faces in time 1: speed 3Δx, for either sign convention."""
    dx, outer = 0.01, 2.0
    before = np.r_[np.zeros(10), np.full(10, outer)]
    after = np.r_[np.zeros(13), np.full(7, outer)]
    assert np.isclose(psi_front_speed(before, after, 1.0, dx, 5, 18, outer), 3 * dx)
    # the mirror image: a left edge (ψ outside on the left) moving left
    assert np.isclose(psi_front_speed(before[::-1], after[::-1], 1.0, dx, 2, 15, -outer), -3 * dx)
