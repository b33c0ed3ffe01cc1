"""Canvas stage: exact mask transfer under hand-computable transforms, ROI warps, transform sampling."""
from __future__ import annotations

import numpy as np
import pytest

from datagen import canvas as cv
from datagen.seeding import unit_seed


def _pattern(h: int = 5, w: int = 7) -> np.ndarray:
    """An asymmetric bool mask (no rotation or flip of it equals another)."""
    mask = np.zeros((h, w), dtype=bool)
    mask[0, :3] = True
    mask[1:4, 1] = True
    mask[4, 6] = True
    mask[2, 5] = True
    return mask


def test_integer_translation_is_exact() -> None:
    mask = _pattern()
    # crop centre (3, 2) -> canvas (10.0, 7.0): a pure shift by (+7, +5)
    matrix = cv.affine_matrix(mask.shape, 1.0, 0.0, (10.0, 7.0))
    (warped,) = cv.warp_masks([mask], matrix, (0, 0, 20, 16))
    expected = np.zeros((16, 20), dtype=bool)
    expected[5:10, 7:14] = mask
    np.testing.assert_array_equal(warped, expected)


def test_rotation_by_90_degrees_is_rot90_pixel_by_pixel() -> None:
    mask = _pattern()
    size = 24
    # +90 deg turns counter-clockwise on screen: crop (x, y) -> canvas (y - 2 + 12, -(x - 3) + 11)
    matrix = cv.affine_matrix(mask.shape, 1.0, 90.0, (12.0, 11.0))
    slot, obj = cv.warp_masks([mask, ~mask], matrix, (0, 0, size, size))
    expected = np.zeros((size, size), dtype=bool)
    expected[11 - 3:11 + 4, 12 - 2:12 + 3] = np.rot90(mask)  # rot90: counter-clockwise
    np.testing.assert_array_equal(slot, expected)
    # the second mask got the very same transform (one warp call for both)
    expected_obj = np.zeros((size, size), dtype=bool)
    expected_obj[8:15, 10:15] = np.rot90(~mask)
    np.testing.assert_array_equal(obj, expected_obj)
    # hand-checked single pixels: crop (0, 0) -> canvas x = 0 - 2 + 12 = 10, y = -(0 - 3) + 11 = 14
    assert slot[14, 10] and mask[0, 0]
    # crop (6, 4) -> canvas x = 4 - 2 + 12 = 14, y = -(6 - 3) + 11 = 8
    assert slot[8, 14] and mask[4, 6]


def test_scale_3_matches_the_hand_computed_inverse_map_and_roi_equals_full() -> None:
    mask = _pattern()
    # scale 3 about the crop centre (3, 2) -> canvas (20, 15): canvas (X, Y) samples crop
    # ((X - 20) / 3 + 3, (Y - 15) / 3 + 2); the fractions are thirds, so nearest is never a tie
    matrix = cv.affine_matrix(mask.shape, 3.0, 0.0, (20.0, 15.0))
    (full,) = cv.warp_masks([mask], matrix, (0, 0, 40, 30))
    expected = np.zeros((30, 40), dtype=bool)
    for y in range(30):
        for x in range(40):
            cx, cy = np.floor((x - 20) / 3 + 3 + 0.5), np.floor((y - 15) / 3 + 2 + 0.5)
            if 0 <= cx < 7 and 0 <= cy < 5:
                expected[y, x] = mask[int(cy), int(cx)]
    np.testing.assert_array_equal(full, expected)
    assert full.sum() == 9 * mask.sum()  # each crop pixel became a 3x3 block
    roi = (10, 8, 33, 24)
    (part,) = cv.warp_masks([mask], matrix, roi)
    np.testing.assert_array_equal(part, full[8:24, 10:33])


def test_image_warp_with_integer_shift_copies_pixels_exactly() -> None:
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, size=(6, 9, 3), dtype=np.uint8)
    matrix = cv.affine_matrix(image.shape[:2], 1.0, 0.0, (4.0 + 5, 2.5 + 3))  # centre (4, 2.5) -> shift (5, 3)
    out = cv.warp_image(image, matrix, (5, 3, 14, 9))
    np.testing.assert_array_equal(out, image)
    alpha = cv.warp_alpha(np.ones(image.shape[:2], np.float32), matrix, (0, 0, 20, 12))
    assert alpha[3:9, 5:14].min() == 1.0 and alpha.sum() == 6 * 9


def test_sampled_transform_keeps_the_crop_inside_the_margin() -> None:
    cfg = {"size": 256, "scale": [0.3, 0.6], "rotation_deg": 30.0, "margin": 0.02}
    for i in range(50):
        rng = np.random.default_rng(unit_seed(0, "t", i))
        t = cv.sample_transform((90, 120), cfg, rng)
        assert 0.3 <= t.scale <= 0.6 and -30 <= t.rotation_deg <= 30
        h, w = t.crop_size
        corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
        pts = cv.transform_points(t.matrix, corners)
        assert pts.min() >= 0.02 * 256 - 1e-6 - 0.5 and pts.max() <= 256 - 0.02 * 256 + 1e-6 - 0.5
        d = t.to_dict()
        assert d["matrix"] == [[round(float(v), 10) for v in row] for row in t.matrix]
        assert d["roi"] == list(t.roi)


def test_same_rng_seed_gives_the_same_transform() -> None:
    cfg = {"size": 128, "scale": [0.3, 0.6], "rotation_deg": 30.0, "margin": 0.02}
    a = cv.sample_transform((50, 60), cfg, np.random.default_rng(7))
    b = cv.sample_transform((50, 60), cfg, np.random.default_rng(7))
    c = cv.sample_transform((50, 60), cfg, np.random.default_rng(8))
    assert a.to_dict() == b.to_dict() and a.to_dict() != c.to_dict()


def test_unit_seed_is_stable_and_distinguishes_parts() -> None:
    assert unit_seed(0, "a", 1) == unit_seed(0, "a", 1)
    assert unit_seed(0, "a", 1) != unit_seed(0, "a1")
    assert unit_seed(0, "a", 1) != unit_seed(1, "a", 1)
    assert 0 <= unit_seed(123, "x") < 2**63
    # pinned value: a change to the seed derivation changes every dataset, so it must be deliberate
    assert unit_seed(0, "egg in egg carton", "0000", 0, 0) == 3913101175061391603


@pytest.mark.parametrize("jitter", [False, True])
def test_photometric_jitter_is_seeded(jitter: bool) -> None:
    image = np.full((32, 32, 3), 128, np.uint8)
    a, info_a = cv.photometric_jitter(image, 5)
    b, info_b = cv.photometric_jitter(image, 5)
    np.testing.assert_array_equal(a, b)
    assert info_a == info_b and not np.array_equal(a, image)
