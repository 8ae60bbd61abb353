"""Masks resampled to the grid (issue 12): ``[geometry] mask`` with ``cells`` makes the section
on that grid by the area rule, and the section converges to the drawn shape with resolution."""

import numpy as np
import pytest

from davinci_fluids.api import build
from davinci_fluids.domains.duct import resample_mask

pytestmark = pytest.mark.convergence

#: a disc of radius R centred in the unit box, drawn on a fine image
R, CENTRE, IMAGE = 0.37, (0.5, 0.5), 1024


def _raster(n: int) -> np.ndarray:
    """The disc rasterised at cell centres on an n x n grid of the unit box."""
    c = (np.arange(n) + 0.5) / n
    return (c[None, :] - CENTRE[0]) ** 2 + (c[:, None] - CENTRE[1]) ** 2 <= R**2


def test_the_area_rule_is_exact_on_blocks_and_an_identity_on_its_own_grid():
    rng = np.random.default_rng(0)
    coarse = rng.random((6, 9)) < 0.5
    fine = np.kron(coarse, np.ones((4, 3), dtype=bool))  # each coarse cell is a 4 x 3 block
    np.testing.assert_array_equal(resample_mask(fine, (9, 6)), coarse)
    np.testing.assert_array_equal(
        resample_mask(coarse, (27, 24)), np.kron(coarse, np.ones((4, 3), bool))
    )
    np.testing.assert_array_equal(resample_mask(fine, fine.shape[::-1]), fine)
    half = np.array([[True, False]])  # a cell half inside counts as inside
    assert resample_mask(half, (1, 1)).all()


def test_a_resampled_disc_converges_to_the_disc():
    image = _raster(IMAGE)
    differences = []
    for n in (32, 64, 128, 256):
        mask = resample_mask(image, (n, n))
        h = 1.0 / n
        c = (np.arange(n) + 0.5) * h
        distance = np.hypot(c[None, :] - CENTRE[0], c[:, None] - CENTRE[1])
        differ = mask != _raster(n)
        # every cell that differs from the disc's own rasterisation straddles its edge
        assert (np.abs(distance[differ] - R) <= h / np.sqrt(2) + 1.0 / IMAGE).all(), n
        # the area between the section and the drawn disc: each cell's share of inside
        # pixels by block means (n divides the image), against the cell's verdict
        share = image.reshape(n, IMAGE // n, n, IMAGE // n).mean(axis=(1, 3))
        differences.append(np.where(mask, 1.0 - share, share).sum() * h * h)
        assert differences[-1] <= 2 * np.pi * R * h / 2  # at most half an edge cell per h
    rates = np.log2(np.array(differences[:-1]) / differences[1:])
    assert (rates > 0.8).all() and (rates < 1.2).all(), (differences, rates)  # first order


def test_a_png_mask_with_cells_is_resampled_by_the_config(tmp_path):
    import matplotlib.image

    grey = np.where(_raster(300)[::-1], 1.0, 0.0)  # white inside; the top row is the largest y
    matplotlib.image.imsave(tmp_path / "disc.png", np.stack([grey] * 3, axis=-1))
    config = {"geometry": {"kind": "duct", "shape": "mask", "mask": str(tmp_path / "disc.png"),
                           "cells": [60, 60]}, "walls": {"type": "frictional", "friction": 0.5},
              "initial": {"velocity": 0.0}}  # fmt: skip
    duct = build(config).domain
    assert duct.mask.shape == (60, 60)
    np.testing.assert_array_equal(duct.mask, resample_mask(_raster(300), (60, 60)))
