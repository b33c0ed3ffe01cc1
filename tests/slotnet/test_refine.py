"""slotnet.refine: Slot-Net's probability map guided-filtered on START (refine.*)."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from slotnet.errors import UserError
from slotnet.framing import FramedSlotNet
from slotnet.model import SlotPrediction
from slotnet.refine import RefineSettings, guided_filter, refined_logits

GUIDED = RefineSettings.from_mapping({"mode": "guided", "radius": 1.0, "eps": 1e-3, "max_share": 0.25})


def _edge_and_ramp() -> tuple[np.ndarray, np.ndarray]:
    """A guide dark left of column 34 and bright from it (a little noise), and a blurry slot whose
    probability ramps from 0 at column 24 to 1 at 36 (0.5 at 30) on rows 8..55: the model's soft edge 4 px
    short of START's."""
    guide = np.full((64, 64, 3), 40, np.uint8)
    guide[:, 34:] = 200
    noise = np.random.default_rng(0).integers(-3, 4, guide.shape)
    guide = np.clip(guide + noise, 0, 255).astype(np.uint8)
    probability = np.zeros((64, 64), np.float32)
    probability[8:56] = np.clip((np.arange(64) - 24) / 12, 0, 1)
    return guide, probability


def test_a_flat_guide_makes_the_filter_a_double_box_mean() -> None:
    guide = np.full((40, 50, 3), 120, np.uint8)
    values = np.random.default_rng(1).random((40, 50)).astype(np.float32)
    filtered = guided_filter(guide, values, 3, 1e-3)
    box = cv2.boxFilter(values, -1, (7, 7), borderType=cv2.BORDER_REFLECT)
    expected = cv2.boxFilter(box, -1, (7, 7), borderType=cv2.BORDER_REFLECT)
    assert np.allclose(filtered, expected, atol=1e-5)


def test_the_mask_edge_moves_to_the_guide_edge() -> None:
    guide, probability = _edge_and_ramp()
    assert [int((probability[y] > 0.5).argmax()) for y in (12, 30, 50)] == [31, 31, 31]
    refined = guided_filter(guide, probability, 8, 1e-3) > 0.5
    for row in range(12, 52):  # away from the blob's top and bottom ends: the edge is START's, column 34
        assert not refined[row, :34].any() and refined[row, 34:].all()


def test_refined_logits_keep_what_they_do_not_filter() -> None:
    guide, probability = _edge_and_ramp()
    logits = np.log(np.clip(probability, 1e-4, 1 - 1e-4) / np.clip(1 - probability, 1e-4, 1)).astype(np.float32)
    logits[:, :20] = -50.0  # far from the slot: outside the filtered box (probability < 0.02, more than 2r+1 away)
    none = RefineSettings.from_mapping({"mode": "none"})
    assert refined_logits(logits, guide, none, 8.0) is logits
    assert refined_logits(logits, guide, GUIDED, 0.4) is logits  # a radius under one pixel: nothing to do
    empty = np.full((64, 64), -30.0, np.float32)
    assert np.array_equal(refined_logits(empty, guide, GUIDED, 8.0), empty)
    out = refined_logits(logits, guide, GUIDED, 8.0)  # radius 8 px
    assert out is not logits and np.array_equal(out[:, :7], logits[:, :7])  # the box starts 17 px left of column 24
    assert (out[12:52, 34:] > 0).all() and (out[12:52, :34] < 0).all()
    assert np.isfinite(out).all()


def test_the_radius_is_capped_by_the_mask_size_and_an_empty_mask_stays_empty() -> None:
    guide, _ = _edge_and_ramp()
    logits = np.full((64, 64), -8.0, np.float32)
    logits[30:34, 40:44] = 6.0  # a 4 x 4 slot: the cap is 0.25 x 4 = 1 px, not the 8 px of a token
    capped = refined_logits(logits, guide, GUIDED, 8.0)
    one_px = RefineSettings.from_mapping({"mode": "guided", "radius": 1.0, "eps": 1e-3, "max_share": 4.0})
    assert np.array_equal(capped, refined_logits(logits, guide, one_px, 1.0))
    assert not np.array_equal(capped, refined_logits(logits, guide, one_px, 8.0))
    faint = np.full((64, 64), -1.0, np.float32)  # probability 0.27 everywhere, nothing predicted
    assert refined_logits(faint, guide, GUIDED, 8.0) is faint


def test_framed_slotnet_refines_on_the_crop_start_with_the_radius_in_tokens() -> None:
    guide, probability = _edge_and_ramp()
    logits = np.log(np.clip(probability, 1e-4, 1 - 1e-4) / np.clip(1 - probability, 1e-4, 1)).astype(np.float32)

    class Fixed:
        prompt, image_size, patch_size = "diff", 32, 4  # one token = 4 x 64 / 32 = 8 px of the 64 px frame

        def predict_batch(self, starts, ends, dtype=None, batch_size=None) -> list[SlotPrediction]:
            return [SlotPrediction(logits > 0, 0.5, logits) for _ in starts]

    prediction = FramedSlotNet(Fixed(), "none", refine=GUIDED).predict(guide, guide)
    assert np.array_equal(prediction.logits, refined_logits(logits, guide, GUIDED, 8.0))
    assert np.array_equal(prediction.mask, prediction.logits > 0) and 0.5 < prediction.score < 1.0
    assert not prediction.mask[12:52, :34].any() and prediction.mask[12:52, 34:].all()


def test_bad_refine_settings_are_one_line_errors() -> None:
    assert RefineSettings.defaults().mode == "guided"
    with pytest.raises(UserError, match="refine.mode"):
        RefineSettings.from_mapping({"mode": "sharpen"})
    with pytest.raises(UserError, match="refine.radius"):
        RefineSettings.from_mapping({"radius": -1})


def test_slotnet_predict_refines_unless_told_not_to(tmp_path, capsys) -> None:
    from slotnet.cli import main
    from slotnet.imageio import read_mask
    from slotnet.model import SlotNet
    from tests.helpers.predict_cli import predict_argv

    guide, _ = _edge_and_ramp()
    end = guide.copy()
    end[20:44, 28:44] = 255
    argv = predict_argv(tmp_path, guide, end)
    model = SlotNet.from_pretrained(tmp_path / "ckpt")
    written = []
    for flags, refine in (([], RefineSettings.defaults()), (["--refine", "none"], None)):
        assert main(argv + ["--crop", "none"] + flags) == 0
        written.append(read_mask(tmp_path / "m.png", guide.shape[:2]))
        raw = model.predict(guide, end).logits
        expected = raw > 0 if refine is None else refined_logits(raw, guide, refine, 8 * 64 / 64) > 0
        assert np.array_equal(written[-1], expected)
    assert not np.array_equal(*written)
    assert main(argv + ["--refine", "sharp"]) == 2
    assert "--refine: invalid choice: 'sharp'" in capsys.readouterr().err
