"""Canvas stage: exact mask transfer under hand-computable transforms, ROI warps, transform sampling."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from datagen import canvas
from datagen.stage_types import ObjectCentricImage, SlotAnnotation
from slotnet.seeding import derive_seed
from tests.helpers.canvas import apply_style as _apply_style
from tests.helpers.canvas import canvas_settings as _settings
from tests.helpers.canvas import sample_transform as _sample_transform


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
    matrix = canvas.affine_matrix(mask.shape, 1.0, 0.0, (10.0, 7.0))
    (warped,) = canvas.warp_masks([mask], matrix, (0, 0, 20, 16))
    expected = np.zeros((16, 20), dtype=bool)
    expected[5:10, 7:14] = mask
    np.testing.assert_array_equal(warped, expected)


def test_rotation_by_90_degrees_is_rot90_pixel_by_pixel() -> None:
    mask = _pattern()
    size = 24
    # +90 deg turns counter-clockwise on screen: crop (x, y) -> canvas (y - 2 + 12, -(x - 3) + 11)
    matrix = canvas.affine_matrix(mask.shape, 1.0, 90.0, (12.0, 11.0))
    slot, obj = canvas.warp_masks([mask, ~mask], matrix, (0, 0, size, size))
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
    matrix = canvas.affine_matrix(mask.shape, 3.0, 0.0, (20.0, 15.0))
    (full,) = canvas.warp_masks([mask], matrix, (0, 0, 40, 30))
    expected = np.zeros((30, 40), dtype=bool)
    for y in range(30):
        for x in range(40):
            cx, cy = np.floor((x - 20) / 3 + 3 + 0.5), np.floor((y - 15) / 3 + 2 + 0.5)
            if 0 <= cx < 7 and 0 <= cy < 5:
                expected[y, x] = mask[int(cy), int(cx)]
    np.testing.assert_array_equal(full, expected)
    assert full.sum() == 9 * mask.sum()  # each crop pixel became a 3x3 block
    roi = (10, 8, 33, 24)
    (part,) = canvas.warp_masks([mask], matrix, roi)
    np.testing.assert_array_equal(part, full[8:24, 10:33])


def test_image_warp_with_integer_shift_copies_pixels_exactly() -> None:
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, size=(6, 9, 3), dtype=np.uint8)
    matrix = canvas.affine_matrix(image.shape[:2], 1.0, 0.0, (4.0 + 5, 2.5 + 3))  # centre (4, 2.5) -> shift (5, 3)
    out = canvas.warp_image(image, matrix, (5, 3, 14, 9))
    np.testing.assert_array_equal(out, image)
    alpha = canvas.warp_alpha(np.ones(image.shape[:2], np.float32), matrix, (0, 0, 20, 12))
    assert alpha[3:9, 5:14].min() == 1.0 and alpha.sum() == 6 * 9


def test_sampled_transform_keeps_the_crop_inside_the_margin() -> None:
    cfg = {"size": 256, "scale": [0.3, 0.6], "rotation_deg": 30.0, "margin": 0.02}
    for i in range(50):
        rng = np.random.default_rng(derive_seed(0, "t", i))
        t = _sample_transform((90, 120), cfg, rng)
        assert 0.3 <= t.scale <= 0.6 and -30 <= t.rotation_deg <= 30
        h, w = t.crop_size
        corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
        pts = canvas.transform_points(t.matrix, corners)
        assert pts.min() >= 0.02 * 256 - 1e-6 - 0.5 and pts.max() <= 256 - 0.02 * 256 + 1e-6 - 0.5
        d = t.to_dict()
        assert d["matrix"] == [[round(float(v), 10) for v in row] for row in t.matrix]
        assert d["roi"] == list(t.roi)


def test_same_rng_seed_gives_the_same_transform() -> None:
    cfg = {"size": 128, "scale": [0.3, 0.6], "rotation_deg": 30.0, "margin": 0.02}
    a = _sample_transform((50, 60), cfg, np.random.default_rng(7))
    b = _sample_transform((50, 60), cfg, np.random.default_rng(7))
    c = _sample_transform((50, 60), cfg, np.random.default_rng(8))
    assert a.to_dict() == b.to_dict() and a.to_dict() != c.to_dict()


def test_unit_seed_is_stable_and_distinguishes_parts() -> None:
    assert derive_seed(0, "a", 1) == derive_seed(0, "a", 1)
    assert derive_seed(0, "a", 1) != derive_seed(0, "a1")
    assert derive_seed(0, "a", 1) != derive_seed(1, "a", 1)
    assert 0 <= derive_seed(123, "x") < 2**63
    # pinned value: a change to the seed derivation changes every dataset, so it must be deliberate
    assert derive_seed(0, "egg in egg carton", "0000", 0, 0) == 3913101175061391603


@pytest.mark.parametrize("jitter", [False, True])
def test_photometric_jitter_is_seeded_and_follows_its_switch(jitter: bool) -> None:
    image, slot = _source()
    start, end, t, alpha_roi = _composite(image, slot, 64, 2)
    keys = dict(PLAIN_STYLE, photometric_jitter=jitter)
    a_start, a_end, info_a = _apply_style(start.copy(), end.copy(), image, slot, t, alpha_roi, 5, keys)
    b_start, b_end, info_b = _apply_style(start.copy(), end.copy(), image, slot, t, alpha_roi, 5, keys)
    np.testing.assert_array_equal(a_start, b_start)
    np.testing.assert_array_equal(a_end, b_end)
    assert info_a == info_b
    assert ("photometric_jitter" in info_a["camera"]["start"]) == jitter
    # off: the camera leaves the frames as composited; on: both frames change
    assert np.array_equal(a_start, start) != jitter and np.array_equal(a_end, end) != jitter


# ------------------------------------------------------------------------------------ apply_style
def _source(seed: int = 0) -> tuple[ObjectCentricImage, SlotAnnotation]:
    """A 40 x 60 crop: a grey tray (alpha 1 inside a margin) with one bright object in a dark slot."""
    rng = np.random.default_rng(seed)
    end = np.zeros((40, 60, 3), np.uint8)
    end[:] = rng.integers(100, 160, 3)
    alpha = np.zeros((40, 60), np.float32)
    alpha[4:36, 4:56] = 1.0
    yy, xx = np.mgrid[:40, :60]
    slot_mask = (xx - 20) ** 2 + (yy - 20) ** 2 <= 64
    object_mask = (xx - 20) ** 2 + (yy - 20) ** 2 <= 25
    end[slot_mask] = (30, 30, 30)
    end[object_mask] = (250, 230, 40)
    start = end.copy()
    start[object_mask] = (30, 30, 30)
    slot = SlotAnnotation(0, slot_mask, object_mask, start, "egg")
    return ObjectCentricImage("s_0000", "egg in egg carton", end, alpha, [slot]), slot


def _composite(image: ObjectCentricImage, slot: SlotAnnotation, size: int, seed: int) -> tuple:
    """Removal-style START / END on a flat background, as the pipeline composites them."""
    canvas_cfg = {"size": size, "scale": [0.3, 0.35], "rotation_deg": 0.0, "margin": 0.02}
    t = _sample_transform(image.size, canvas_cfg, np.random.default_rng(seed))
    alpha_roi = canvas.warp_alpha(image.foreground_alpha, t.matrix, t.roi)
    background = np.full((size, size, 3), 90, np.uint8)
    x0, y0, x1, y1 = t.roi
    end = background.copy()
    end[y0:y1, x0:x1] = canvas.blend(canvas.warp_image(image.end_image, t.matrix, t.roi), end[y0:y1, x0:x1], alpha_roi)
    start = background.copy()
    start[y0:y1, x0:x1] = canvas.blend(canvas.warp_image(slot.start_image, t.matrix, t.roi), start[y0:y1, x0:x1], alpha_roi)
    return start, end, t, alpha_roi


PLAIN_STYLE = {"video_fraction": 0.0, "video_where": {"table": 1.0, "placement": 0.0, "other_slot": 0.0, "frame_edge": 0.0},
               "photometric_jitter": False, "light_gradient": 0.0, "shadow_prob": 0.0, "glare_prob": 0.0,
               "defocus_prob": 0.0, "motion_blur_prob": 0.0, "clutter_copies": [0, 0], "clutter_placements": [0, 0]}


@pytest.mark.parametrize("fraction", [0.0, 0.5, 1.0])
def test_style_fraction_is_honoured_and_decided_by_the_unit_seed(fraction: float) -> None:
    image, slot = _source()
    styles = []
    for i in range(60):
        seed = derive_seed(0, "aug", i)
        start, end, t, alpha_roi = _composite(image, slot, 96, i)
        clean_start = start.copy()
        _, _, extras = _apply_style(start, end, image, slot, t, alpha_roi, seed, dict(PLAIN_STYLE, video_fraction=fraction))
        styles.append(extras["style"])
        assert extras["style"] == canvas.sample_style(seed, fraction)  # a function of the seed alone
        if extras["style"] == "video":
            # the pick object (yellow) lies elsewhere in START, on the free table: START changed there only
            info = extras["pick_object_in_start"]
            x0, y0, x1, y1 = info["roi"]
            yellow = (start[..., 0] > 200) & (start[..., 2] < 120)
            assert yellow[y0:y1, x0:x1].sum() >= 10 and not (clean_start != start)[~_box(96, info["roi"])].any()
        else:
            assert "pick_object_in_start" not in extras and np.array_equal(start, clean_start)
    video = styles.count("video")
    if fraction == 0.0:
        assert video == 0
    elif fraction == 1.0:
        assert video == 60  # a small placement leaves room on the table every time
    else:
        assert 18 <= video <= 42  # binomial(60, 0.5): 5 sigma either way


def _box(size: int, roi: list[int]) -> np.ndarray:
    out = np.zeros((size, size), bool)
    out[roi[1]:roi[3], roi[0]:roi[2]] = True
    return out


def test_canvas_keys_are_checked_by_their_settings_class() -> None:
    from slotnet.errors import UserError

    with pytest.raises(UserError, match=r"canvas\.jitter_noise must be in \[0, 64\]"):
        _settings({"jitter_noise": 100.0})
    with pytest.raises(UserError, match="canvas.video_where must be a mapping with at least one weight > 0"):
        _settings({"video_fraction": 0.5, "video_where": dict.fromkeys(canvas.VIDEO_WHERE, 0.0)})
    assert _settings({"video_fraction": 0.0, "video_where": dict.fromkeys(canvas.VIDEO_WHERE, 0.0)}).style.video_fraction == 0.0


def test_camera_effects_hit_both_frames_independently_and_are_seeded() -> None:
    image, slot = _source()
    start, end, t, alpha_roi = _composite(image, slot, 96, 3)
    cfg = dict(PLAIN_STYLE, photometric_jitter=True, motion_blur_prob=1.0, motion_blur_max=0.2)
    a_start, a_end, extras = _apply_style(start.copy(), end.copy(), image, slot, t, alpha_roi, 11, cfg)
    b_start, b_end, again = _apply_style(start.copy(), end.copy(), image, slot, t, alpha_roi, 11, cfg)
    assert np.array_equal(a_start, b_start) and np.array_equal(a_end, b_end) and extras == again
    far = ~cv2.dilate(canvas.full_mask(alpha_roi > 0, t.roi, 96).view(np.uint8), np.ones((9, 9), np.uint8)).view(bool)
    # the flat table is identical in the clean pair; after the camera both frames differ from it and from each other
    assert np.array_equal(start[far], end[far])
    for styled, clean in ((a_start, start), (a_end, end)):
        assert np.abs(styled[far].astype(int) - clean[far]).mean() > 0.5
    assert np.abs(a_start[far].astype(int) - a_end[far]).mean() > 0.5
    cam = extras["camera"]
    assert cam["start"]["photometric_jitter"] != cam["end"]["photometric_jitter"]
    assert cam["start"]["motion_blur"] is not None and cam["end"]["motion_blur"] is not None
    for frame in ("start", "end"):
        jit = cam[frame]["photometric_jitter"]
        assert 0.9 <= jit["gain"] <= 1.1 and 60 <= jit["jpeg_quality"] <= 95 and len(jit["white_balance"]) == 3


def test_scene_light_and_clutter_are_the_same_on_both_frames() -> None:
    image, slot = _source()
    start, end, t, alpha_roi = _composite(image, slot, 128, 5)
    cfg = dict(PLAIN_STYLE, light_gradient=0.5, shadow_prob=1.0, glare_prob=1.0, clutter_copies=[2, 2], clutter_placements=[1, 1])
    s2, e2, extras = _apply_style(start.copy(), end.copy(), image, slot, t, alpha_roi, 21, cfg)
    assert {"gradient", "cast_shadow", "glare"} <= set(extras["scene_light"])
    assert any(c["placed"] for c in extras["clutter"])
    # START and END were equal outside the slot's change before: with the same light and clutter on
    # both (and no per-frame camera), they still are
    same_before = np.all(start == end, axis=2)
    np.testing.assert_array_equal(s2[same_before], e2[same_before])
    assert not np.array_equal(s2, start)
    # clutter never lands on the placed foreground
    fg = canvas.full_mask(alpha_roi > 0, t.roi, 128)
    for c in extras["clutter"]:
        if c["placed"]:
            x0, y0, x1, y1 = c["roi"]
            changed = np.abs(s2[y0:y1, x0:x1].astype(int) - start[y0:y1, x0:x1]).max(2) > 200
            assert c["kind"] in ("pick_object", "placement_object") and not (fg[y0:y1, x0:x1] & changed).any()


def test_photometric_jitter_without_noise_is_exactly_the_per_channel_gain_and_offset() -> None:
    image = np.broadcast_to(np.arange(256, dtype=np.uint8)[None, :, None], (8, 256, 3)).copy()
    settings = _settings({"jitter_noise": 0.0, "jitter_jpeg": [100, 100]}).camera
    for seed in range(20):
        out, info, _ = canvas.photometric_jitter(image, seed, settings)
        gains = info["gain"] * np.asarray(info["white_balance"])
        # the gains and the offset in one rounding and one saturation
        expected = np.clip(np.rint(image * gains + info["offset"]), 0, 255)
        assert np.abs(out.astype(int) - expected).max() <= 1  # the record is rounded to 6 digits
        assert info["noise_sigma"] == 0.0 and info["jpeg_quality"] == 100


def test_photometric_jitter_draws_stay_in_the_configured_ranges() -> None:
    image = np.full((16, 16, 3), 128, np.uint8)
    settings = _settings({}).camera  # datagen/defaults.yaml
    infos = [canvas.photometric_jitter(image, seed, settings)[1] for seed in range(300)]
    e, w, noise = settings.jitter_exposure, settings.jitter_white_balance, settings.jitter_noise
    gains = [i["gain"] for i in infos]
    balance = [b for i in infos for b in i["white_balance"]]
    sigmas = [i["noise_sigma"] for i in infos]
    qualities = [i["jpeg_quality"] for i in infos]
    assert 1 - e <= min(gains) < 1 - 0.8 * e and 1 + 0.8 * e < max(gains) <= 1 + e
    assert 1 - w <= min(balance) < 1 - 0.8 * w and 1 + 0.8 * w < max(balance) <= 1 + w
    assert 0 <= min(sigmas) < 0.1 * noise and 0.9 * noise < max(sigmas) <= noise
    lo, hi = settings.jitter_jpeg
    assert min(qualities) == lo and max(qualities) == hi and len(set(qualities)) > 0.8 * (hi - lo + 1)


def test_sensor_noise_has_the_recorded_std_and_no_bias() -> None:
    image = np.full((256, 256, 3), 128, np.uint8)
    settings = _settings({"jitter_exposure": 0.0, "jitter_white_balance": 0.0, "jitter_noise": 16.0}).camera
    checked = 0
    for seed in range(12):
        out, info, _ = canvas.photometric_jitter(image, seed, settings)
        residual = out.astype(np.float64) - np.rint(128 + info["offset"])  # the noise-free frame, rounded
        sigma = info["noise_sigma"]
        assert sigma / canvas.jitter.NOISE_SIGMA_STEP == round(sigma / canvas.jitter.NOISE_SIGMA_STEP)  # on the grid
        expected = np.sqrt(sigma ** 2 + 1 / 12)  # the noise, and its rounding to grey levels (sigma >= 1)
        if sigma < 1:
            assert residual.std() < 1.1 and abs(residual.mean()) < 0.02
            continue
        checked += 1
        assert abs(residual.std() - expected) < 0.02 * expected + 0.02, (seed, residual.std(), sigma)
        assert abs(residual.mean()) < 0.02 * expected + 0.02
        for c in range(3):  # every channel noisy, the channels independent
            assert abs(residual[..., c].std() - expected) < 0.03 * expected + 0.03
        if sigma > 2:
            assert abs(np.corrcoef(residual[..., 0].ravel(), residual[..., 1].ravel())[0, 1]) < 0.02
            # each quadrant has its own window of the bank: no two of them repeat each other
            quads = [residual[y0:y0 + 128, x0:x0 + 128, 0].ravel() for y0 in (0, 128) for x0 in (0, 128)]
            assert max(abs(np.corrcoef(a, b)[0, 1]) for i, a in enumerate(quads) for b in quads[i + 1:]) < 0.05
    assert checked >= 8
    # two frames of one pair get different noise
    a = canvas.photometric_jitter(image, 1, settings)[0].astype(int) - 128
    b = canvas.photometric_jitter(image, 2, settings)[0].astype(int) - 128
    assert abs(np.corrcoef(a.ravel(), b.ravel())[0, 1]) < 0.05


def test_the_camera_jpeg_is_encoded_once_at_the_drawn_quality() -> None:
    from slotnet.imageio import decode_image, encode_jpeg
    from tests.helpers.jpeg import jpeg_quant_tables

    rng = np.random.default_rng(0)
    image = cv2.GaussianBlur(rng.integers(0, 256, (64, 64, 3), dtype=np.uint8), (0, 0), 2.0)
    settings = _settings({}).camera
    tables = {q: jpeg_quant_tables(encode_jpeg(image, q)) for q in range(1, 101)}
    assert len({b"".join(t) for t in tables.values()}) == 100  # the tables tell the quality
    for seed in range(10):
        out, info, jpeg = canvas.photometric_jitter(image, seed, settings)
        assert jpeg_quant_tables(jpeg) == tables[info["jpeg_quality"]]
        assert jpeg == encode_jpeg(out, info["jpeg_quality"])  # one encode of the jittered frame
        assert np.abs(decode_image(jpeg, "start.jpg").astype(int) - out).mean() < 6


def test_a_long_motion_streak_at_half_resolution_is_close_to_the_full_one() -> None:
    rng = np.random.default_rng(3)
    image = cv2.resize(rng.integers(0, 256, (24, 24, 3), dtype=np.uint8), (192, 192), interpolation=cv2.INTER_CUBIC)
    settings = _settings({"motion_blur_prob": 1.0, "motion_blur_max": 0.2}).camera
    halves = 0
    for seed in range(6):
        out, info = canvas.motion_blur(image, seed, settings)
        assert info is not None
        full = cv2.filter2D(image, -1, canvas.line_kernel(info["length_px"], info["angle_deg"]), borderType=cv2.BORDER_REFLECT)
        if info["length_px"] > canvas.camera.MOTION_BLUR_FULL_MAX_PX:
            halves += 1
            assert info["resolution"] == 0.5
            inner = (slice(24, -24), slice(24, -24))
            # the streak is there: far closer to the full-resolution blur than the sharp frame is
            assert np.abs(out.astype(int) - full)[inner].mean() < 0.2 * np.abs(image.astype(int) - full)[inner].mean()
        else:
            assert "resolution" not in info and np.abs(out.astype(int) - full).max() <= 1
    assert halves >= 2


@pytest.mark.parametrize("sigma", [2.0, 2.5, 3.0, 6.0, 12.0])
def test_a_large_defocus_on_a_smaller_grid_is_close_to_the_full_resolution_blur(sigma: float) -> None:
    rng = np.random.default_rng(7)
    image = cv2.resize(rng.integers(0, 256, (32, 32, 3), dtype=np.uint8), (256, 256), interpolation=cv2.INTER_CUBIC)
    image[100:160, 60:200] = (250, 20, 30)  # hard edges too
    image = cv2.add(image, rng.integers(0, 6, image.shape, dtype=np.uint8))  # and a sensor's grain
    full = cv2.GaussianBlur(image, (0, 0), sigma)
    factor = canvas.defocus_factor(sigma, image.shape)
    assert factor > 1
    reduced = canvas.defocus(image, sigma, factor)
    inner = (slice(16, -16), slice(16, -16))  # away from the border rules
    diff = np.abs(reduced.astype(int) - full)[inner]
    assert diff.mean() < (0.5 if sigma < 3 else 1.0) and diff.max() <= 12
    # the blur's strength: the Laplacian std of the grey frame within 3 % (2x grid; 5 %: 4x) of the full blur's
    def laplacian_std(frame: np.ndarray) -> float:
        return float(cv2.Laplacian(cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY), cv2.CV_32F)[inner].std())
    assert abs(laplacian_std(reduced) / laplacian_std(full) - 1) < (0.03 if factor == 2 else 0.05)


def test_a_small_defocus_stays_at_full_resolution() -> None:
    assert canvas.defocus_factor(1.9, (256, 256, 3)) == 1 and canvas.defocus_factor(2.0, (256, 256, 3)) == 2
    assert canvas.defocus_factor(2.0, (255, 256, 3)) == 1  # a side the grid does not divide


@pytest.mark.parametrize("sigma", [0.0, 1.5, 3.5, 7.0])
def test_lighting_start_only_where_it_differs_equals_lighting_it_whole(sigma: float) -> None:
    rng = np.random.default_rng(4)
    end = rng.integers(0, 256, (96, 96, 3), dtype=np.uint8)
    gain, glare, _, _ = canvas.scene_light(96, 3, _settings({"light_gradient": 0.5, "shadow_prob": 1.0, "glare_prob": 1.0}).light)
    assert gain is not None and glare is not None
    factor = canvas.defocus_factor(sigma, end.shape)
    assert factor == {0.0: 1, 1.5: 1, 3.5: 2, 7.0: 4}[sigma]  # the large blurs run on a smaller grid
    for box in ((40, 30, 52, 41), (0, 0, 5, 90), (90, 80, 96, 96), (13, 57, 14, 58)):
        start = end.copy()
        start[box[1]:box[3], box[0]:box[2]] = rng.integers(0, 256, (box[3] - box[1], box[2] - box[0], 3))
        differs = canvas.differing_box(start, end)
        assert differs is not None
        lit_start, lit_end = canvas.light_pair(start, end, gain, glare, sigma, differs)
        np.testing.assert_array_equal(lit_end, canvas.light_frame(end, gain, glare, sigma, factor))
        np.testing.assert_array_equal(lit_start, canvas.light_frame(start, gain, glare, sigma, factor))
    same_start, _ = canvas.light_pair(end.copy(), end, gain, glare, sigma, canvas.differing_box(end.copy(), end))
    np.testing.assert_array_equal(same_start, canvas.light_frame(end, gain, glare, sigma, factor))


def test_settings_classes_read_exactly_the_keys_of_defaults_yaml() -> None:
    from datagen.defaults import DEFAULTS_YAML
    from datagen.outpaint.procedural import OutpaintRandomization
    from datagen.render.randomize import RenderRandomization
    from slotnet.config import load_config, read_yaml
    from slotnet.sections import section_keys

    defaults = read_yaml(DEFAULTS_YAML)
    groups = (canvas.PlacementSettings, canvas.StyleSettings, canvas.LightSettings, canvas.CameraSettings)
    read = [key for group in groups for key in section_keys(group)]
    assert sorted(read) == sorted(defaults["canvas"])  # every canvas key has one reader, and no reader a missing key
    assert set(section_keys(RenderRandomization)) <= set(defaults["source"])
    assert set(section_keys(OutpaintRandomization)) <= set(defaults["outpaint"])
    cfg = load_config(DEFAULTS_YAML, None, [])
    for cls in (canvas.CanvasSettings, RenderRandomization, OutpaintRandomization):
        assert cls.from_config(None) == cls.from_config(cfg)  # a partial config gets the YAML's defaults
    assert canvas.CanvasSettings.from_config({"canvas": {"size": 64}}).placement.size == 64


@pytest.mark.parametrize("rotation", [0.0, 30.0])
def test_fill_mode_gives_the_object_box_the_drawn_share_of_the_canvas_and_keeps_it_inside(rotation: float) -> None:
    alpha = np.zeros((120, 200), np.float32)
    alpha[30:90, 40:180] = 1.0  # the object: a 140 x 60 box off the crop centre
    box = canvas.object_box(alpha)
    assert box == (40, 30, 180, 90)
    size, margin = 128, 0.03
    cfg = {"size": size, "scale": [0.1, 0.2], "fill": [0.15, 0.6], "rotation_deg": rotation, "margin": margin}
    fills = []
    for seed in range(40):
        t = _sample_transform(alpha.shape, cfg, np.random.default_rng(seed), object_box=box)
        (patch,) = canvas.warp_masks([alpha > 0], t.matrix, t.roi)
        placed = canvas.full_mask(patch, t.roi, size)
        ys, xs = np.nonzero(placed)
        inside = margin * size - 1
        assert xs.min() >= inside and ys.min() >= inside and xs.max() <= size - 1 - inside and ys.max() <= size - 1 - inside
        if rotation == 0.0:  # an unturned box covers exactly its drawn share (to the pixel grid)
            assert abs(placed.mean() - t.fill) < 0.02 and 0.15 - 1e-9 <= t.fill <= 0.6 + 1e-9
        fills.append(t.fill)
        assert t.to_dict()["fill"] == round(t.fill, 6)
    assert max(fills) - min(fills) > 0.2  # the share is drawn, not fixed
    # without canvas.fill (or without a box) the legacy crop-scale mode is used, byte for byte
    legacy = {k: v for k, v in cfg.items() if k != "fill"}
    a = _sample_transform(alpha.shape, legacy, np.random.default_rng(3))
    b = _sample_transform(alpha.shape, dict(cfg, fill=None), np.random.default_rng(3), object_box=box)
    assert np.array_equal(a.matrix, b.matrix) and a.fill is None and "fill" not in a.to_dict()
