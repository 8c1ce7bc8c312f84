"""The inverse perspective map's blob test: solid regions (robots, posts) out, lines kept."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mapmatch.features import GroundRectifier


def _in_blobs_reference(rect: GroundRectifier, pts: np.ndarray) -> np.ndarray:
    """The blob test written out plainly: clipped 2-D indices, open, dilate, look up."""
    cell = rect.blob_cell_m
    R = int(np.ceil(rect.max_range_m / cell)) + 1
    idx = np.clip(np.floor(pts / cell).astype(np.int64) + R, 0, 2 * R)
    img = np.zeros((2 * R + 1, 2 * R + 1), np.uint8)
    img[idx[:, 1], idx[:, 0]] = 1
    k = int(np.ceil(rect.max_feature_width_m / cell)) + 1
    blobs = cv2.morphologyEx(img, cv2.MORPH_OPEN, np.ones((k, k), np.uint8))
    if not blobs.any():
        return np.zeros(len(pts), bool)
    blobs = cv2.dilate(blobs, np.ones((5, 5), np.uint8))
    return blobs[idx[:, 1], idx[:, 0]].astype(bool)


@pytest.mark.parametrize("seed", range(8))
def test_blob_test_equals_the_plain_computation(seed):
    rng = np.random.default_rng(seed)
    rect = GroundRectifier(max_range_m=float(rng.uniform(2, 6)), max_feature_width_m=float(rng.uniform(0.05, 0.3)))
    line = np.column_stack([rng.uniform(0.5, 4, 3000), rng.normal(0.3, 0.01, 3000)])  # a thin painted line
    blob = rng.normal([2.0, -1.0], 0.2, (2000, 2))  # a robot's wedge
    far = rng.uniform(-20, 20, (50, 2))  # beyond the raster: clamped to its edge
    pts = np.vstack([line, blob, far])[rng.permutation(5050)]
    got = rect._in_blobs(pts)
    assert np.array_equal(got, _in_blobs_reference(rect, pts))
    assert got[np.abs(pts[:, 0] - 2.0) + np.abs(pts[:, 1] + 1.0) < 0.1].all()  # the robot's core is a blob


def test_thin_lines_alone_make_no_blob():
    rect = GroundRectifier(max_range_m=4.5, max_feature_width_m=0.15)
    x = np.linspace(0.5, 4.0, 2000)
    pts = np.vstack([np.column_stack([x, np.full_like(x, 0.5)]), np.column_stack([np.full_like(x, 2.0), x - 2])])
    assert not rect._in_blobs(pts).any()
