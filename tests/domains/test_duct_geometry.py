"""Duct cross-sections: shapes, masks from files, wall faces, and refused input."""

import numpy as np
import pytest

from davinci_fluids.errors import ConfigError
from davinci_fluids.geometry.duct import Duct, load_mask

pytestmark = pytest.mark.exact


def test_disk_and_annulus_areas_converge_to_exact():
    errors = []
    for n in (32, 64, 128, 256):
        errors.append(abs(Duct.disk(1.0, (n, n)).area / np.pi - 1))
    assert errors[-1] < 2e-3 and errors[-1] < errors[0]
    ring = Duct.annulus(1.0, 0.5, (256, 256))
    assert abs(ring.area / (np.pi * 0.75) - 1) < 3e-3
    assert not ring.mask[128, 128]  # the hole


def test_rectangle_walls_and_periodic_edges():
    box = Duct.rectangle((0, 2), (0, 1), (8, 4))
    fx, fy = box.wall_faces()
    assert fx.shape == (4, 9) and fy.shape == (5, 8)
    assert fx[:, 0].all() and fx[:, -1].all() and not fx[:, 1:-1].any()
    assert box.perimeter() == pytest.approx(6.0)
    tube = Duct.rectangle((0, 2), (0, 1), (8, 4), periodic=(True, False))
    fx, fy = tube.wall_faces()
    assert not fx.any() and fy[0].all() and fy[-1].all()


def test_mask_from_npy_and_png(tmp_path):
    import matplotlib.image

    mask = np.zeros((10, 12), bool)
    mask[2:7, 3:11] = True
    np.save(tmp_path / "m.npy", mask)
    assert (load_mask(tmp_path / "m.npy") == mask).all()
    # PNG rows run from the top of the section: the loaded mask is flipped to y upwards
    matplotlib.image.imsave(
        tmp_path / "m.png", mask[::-1].astype(float), cmap="gray", vmin=0, vmax=1
    )
    assert (load_mask(tmp_path / "m.png") == mask).all()
    duct = Duct.from_mask(tmp_path / "m.png", x=(0, 1.2), y=(0, 1.0))
    assert duct.cells == (12, 10) and duct.area == pytest.approx(40 * 0.01)


@pytest.mark.parametrize(
    "build, key",
    [
        (lambda: Duct.from_mask(np.zeros((8, 8), bool)), "geometry.mask: has no cells"),
        (lambda: Duct.annulus(1.0, 1.5), "geometry.inner_radius"),
        (lambda: Duct.disk(-1.0), "geometry.radius"),
        (lambda: Duct.rectangle(cells=(2, 10)), "geometry.cells"),
        (lambda: Duct.rectangle(x=(1, 0)), "geometry.x"),
        (lambda: Duct((0, 1), (0, 1), np.ones((4, 4), bool), periodic=(True, False), shape="disk"),
         "geometry.periodic"),
        (lambda: Duct.from_mask("nowhere.npy"), "file not found"),
    ],
)  # fmt: skip
def test_bad_sections_are_refused(build, key):
    with pytest.raises(ConfigError, match=key):
        build()


def test_staircase_wall_length_converges_to_the_true_perimeter():
    """The staircase of a digitised disk is 8R long; the corrected wall length is 2πR."""
    errors = []
    for n in (32, 64, 128, 256):
        disk = Duct.disk(1.0, (n, n))
        assert disk.perimeter() == pytest.approx(8.0)  # the uncorrected staircase
        errors.append(abs(disk.wall_length() / (2 * np.pi) - 1))
    assert errors[-1] < 1e-4 and all(b < a for a, b in zip(errors, errors[1:], strict=False))
    ring = Duct.annulus(1.0, 0.5, (128, 128))
    assert ring.wall_length() == pytest.approx(3 * np.pi, rel=1e-3)
    # the same disk given as a pixel mask: normals from the smoothed mask, within 0.5 %
    mask = Duct.from_mask(Duct.disk(1.0, (256, 256)).mask, (-1, 1), (-1, 1))
    assert mask.wall_length() == pytest.approx(2 * np.pi, rel=5e-3)
    box = Duct.rectangle((0, 2), (0, 1), (8, 4))
    assert box.wall_length() == pytest.approx(6.0)
