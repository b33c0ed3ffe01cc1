"""The procedural render's distances do not depend on the process's history.

cv2's precise distance transform ran Intel IPP (one OpenCV thread, or a small image), whose square
roots were one ulp off or not depending on where its output rows lay in memory: one image of a
build changed with what the worker process had built before it. The distances are now the exact
ones (the square root of an integer squared distance, correctly rounded), the same in any process.
"""
from __future__ import annotations

import cv2
import numpy as np

from datagen.render.draw import inner_distance
from slerp.types import within_distance
from slotnet.imageio import exact_distance


def _brute_force_distance(inside: np.ndarray) -> np.ndarray:
    """float32: sqrt of the squared distance to the nearest zero pixel, in float64, rounded once."""
    zero_y, zero_x = np.nonzero(inside == 0)
    grid_y, grid_x = np.mgrid[:inside.shape[0], :inside.shape[1]]
    squared = ((grid_y[..., None] - zero_y) ** 2 + (grid_x[..., None] - zero_x) ** 2).min(axis=-1)
    return np.where(inside > 0, np.sqrt(squared.astype(np.float64)), 0.0).astype(np.float32)


def _shapes() -> list[np.ndarray]:
    """Binary coverages (float32 0/1) of a disc beside a box, of a few sizes."""
    shapes = []
    for t in range(5):
        mask = np.zeros((37 + t, 61 + 2 * t), np.uint8)
        cv2.circle(mask, (20 + 3 * t, 18), 14 + t, 1, -1)
        cv2.rectangle(mask, (35, 5), (58, 30 + t), 1, -1)
        shapes.append(mask.astype(np.float32))
    return shapes


def test_inner_distance_is_exact_wherever_the_arrays_land() -> None:
    previous_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)  # as in a build (where OpenCV took the IPP path)
    use_ipp = cv2.ipp.useIPP()
    try:
        shapes = _shapes()
        expected = [_brute_force_distance((c >= 0.5).astype(np.uint8)) + (c - 0.5).clip(0, 0.5) for c in shapes]
        held = []
        for pad in range(6):
            held.append(np.empty(pad * 16 + 8, np.uint8))  # the heap as other work leaves it
            for coverage, want in zip(shapes, expected, strict=True):
                got = inner_distance(coverage)
                assert got.dtype == np.float32
                np.testing.assert_array_equal(got, want)
        assert cv2.ipp.useIPP() == use_ipp  # OpenCV's IPP switch is left as it was
    finally:
        cv2.setNumThreads(previous_threads)


def test_exact_distance_of_a_view_and_within_distance() -> None:
    frame = np.zeros((50, 90), np.uint8)
    cv2.circle(frame, (40, 25), 19, 1, -1)
    view = frame[3:47, 5:83]  # not contiguous
    np.testing.assert_array_equal(exact_distance(view), _brute_force_distance(np.ascontiguousarray(view)))
    mask = frame.astype(bool)
    near = within_distance(mask, 4.5)
    assert np.array_equal(near, _brute_force_distance((~mask).astype(np.uint8)) <= 4.5)
    assert near[mask].all() and not near.all()
