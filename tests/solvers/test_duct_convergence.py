"""Convergence of the duct time loop under refinement: the calibrable disc and the paraboloid plug law."""

import numpy as np
import pytest
from duct_helpers import duct_run, paraboloid_radius_2d

import davinci_fluids as dv
from davinci_fluids import analytic
from davinci_fluids.analysis.plug_table import plug_table
from davinci_fluids.geometry.duct import Duct

pytestmark = pytest.mark.convergence


def test_calibrable_disc_falls_at_constant_rate_and_converges():
    """Disc C of radius R in a free round duct: height 1 − (γp/ρ)(Per/|C|) t (THEORY.md §4.5).

    The annulus around it is calibrable too (docs/tv2d.md), so the two-level field stays
    exact step after step; the error is the digitisation of the two circles only.
    """
    R, R_out, t_end = 0.4, 0.9, 0.05
    errors = []
    for n in (32, 64):
        duct = Duct.disk(R_out, (n, n))
        _, ds = duct_run(duct, v0=lambda x, y: (x**2 + y**2 < R**2) * 1.0, t_end=t_end,
                         dt=0.01, snapshots=6)  # fmt: skip
        t = ds.time.values
        centre = ds.velocity.values[:, n // 2, n // 2]
        exact = 1.0 - 2.0 * t / R
        errors.append(np.max(np.abs(centre - exact)))
        ring = ds.velocity.values[-1][(np.hypot(*np.meshgrid(duct.x_centers, duct.y_centers))
                                       > R + 3 * duct.dx) & duct.mask]  # fmt: skip
        assert np.ptp(ring) == 0.0  # the annulus is one exact plug
        assert ring[0] == pytest.approx(2 * R * t_end / (R_out**2 - R**2), rel=0.1)
    order = np.log2(errors[0] / errors[1])
    print(f"calibrable disc: centre-height errors {errors}, order {order:.2f}")
    assert errors[1] < 0.01 and errors[1] < errors[0]


def test_paraboloid_plug_law_2d_and_radial():
    """R³ = 2γp x₀² t/(ρα) with the outer flow included (docs/axisymmetric.md), in 2D.

    The radial 1D solver reproduces the law to 1e-4 (tests/test_pipe_radial.py and below).
    In 2D the plug's extent along the grid axes matches the law to a cell, and its equivalent
    radius √(area/π) converges to it slowly: the discrete TV's direction bias makes the plug
    an octagon, short along the diagonals (measured: 11 % at 42², 7.6 % at 84²; docs/duct.md).
    """
    kw = dict(friction=0.5, normal_stress=1.0, density=1.0, alpha=0.5, x0=0.5)
    errors = []
    for n in (42, 84):
        t, R, ds = paraboloid_radius_2d(n)
        R_exact = analytic.paraboloid_plug_radius(t, **kw)
        errors.append(np.max(np.abs(R / R_exact - 1)))
        centre = (
            np.isin(plug_table(ds)["time"], t)
            & (plug_table(ds)["touches_wall"] == 0)
            & (np.hypot(plug_table(ds)["centroid_x"], plug_table(ds)["centroid_y"]) < 1e-9)
        )
        half_x = 0.5 * (plug_table(ds)["bbox_x1"] - plug_table(ds)["bbox_x0"])[centre]
        h = 1.4 / n
        assert np.all(np.abs(half_x - R_exact) <= h)  # along the axes: within one cell
        V = plug_table(ds)["velocity"][centre]
    V_exact = analytic.paraboloid_plug_velocity(t, U=1.0, gravity=9.81, **kw)
    # the radial reduction of the same pipe
    material = dv.DaVinciMaterial(1.0, 1.0, 0.5)
    pipe = dv.ChannelGridSolver(material, dv.Forcing(9.81), dv.Channel(0.0, 0.7, 700),
                                geometry="axisymmetric")  # fmt: skip
    radial = dv.Simulation(pipe, "1 - 0.5*(x/0.5)**2", t_end=0.05, dt=5e-4, snapshots=11,
                           progress=False).run()  # fmt: skip
    sel = (plug_table(radial)["left"] <= 1e-12) & np.isin(plug_table(radial)["time"], t)
    R_radial = plug_table(radial)["right"][sel]
    print(f"paraboloid: 2D equivalent-radius errors {np.round(errors, 4)} (n = 42, 84), order "
          f"{np.log2(errors[0] / errors[1]):.2f}; radial {np.max(np.abs(R_radial / R_exact - 1)):.1e}; "
          f"2D plug velocity {np.max(np.abs(V / V_exact - 1)):.1e}")  # fmt: skip
    assert np.max(np.abs(R_radial / R_exact - 1)) < 1e-3
    assert errors[1] < 0.09 and errors[1] < 0.8 * errors[0]
    assert np.max(np.abs(V / V_exact - 1)) < 0.01


@pytest.mark.slow
def test_paraboloid_plug_radius_under_refinement_to_168():
    """The 2D paraboloid's equivalent plug radius against the axisymmetric law at 42², 84²
    and 168² (a longer study than the default suite's two resolutions): the error must shrink
    at every refinement.  The upwind TV's octagonal plugs limit the order (docs/duct.md)."""
    kw = dict(friction=0.5, normal_stress=1.0, density=1.0, alpha=0.5, x0=0.5)
    errors = []
    for n in (42, 84, 168):
        t, R, _ = paraboloid_radius_2d(n)
        errors.append(np.max(np.abs(R / analytic.paraboloid_plug_radius(t, **kw) - 1)))
    print(f"paraboloid 2D radius errors {np.round(errors, 4)} at 42, 84, 168")
    assert errors[0] > errors[1] > errors[2], errors
