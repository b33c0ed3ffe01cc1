"""slerp.slot_model.predict_slot: Slot-Net on the crop around the human frames' change (demo.slotnet_crop)."""
from __future__ import annotations

import numpy as np
import pytest

from slerp.slot_model import predict_slot
from slotnet.errors import UserError
from slotnet.model import SlotPrediction


class ShapeModel:
    """Marks every pixel of what it is given (so the mask is the crop itself) and records the input sizes."""

    prompt = "diff"
    image_size = 64
    patch_size = 8

    def __init__(self) -> None:
        self.seen: list[tuple[int, int]] = []

    def predict(self, start, end, dtype=None) -> SlotPrediction:
        return self.predict_batch([start], [end])[0]

    def predict_batch(self, starts, ends, dtype=None, batch_size=None) -> list[SlotPrediction]:
        self.seen += [s.shape[:2] for s in starts]
        return [SlotPrediction(np.ones(s.shape[:2], bool), 0.5, np.ones(s.shape[:2], np.float32)) for s in starts]


def test_the_slot_is_predicted_on_the_change_crop_and_pasted_back() -> None:
    start = np.full((240, 320, 3), 90, np.uint8)
    end = start.copy()
    end[100:140, 150:190] = 200  # the object arrived: a 40 px change
    model = ShapeModel()
    mask, score = predict_slot(model, start, end, "change", "none")
    assert score == 0.5 and mask.shape == (240, 320)
    ys, xs = np.nonzero(mask)
    # the crop is a square around the change, larger than it (margin) and smaller than the frame
    assert model.seen[0][0] == model.seen[0][1] == int(mask.sum() ** 0.5)
    assert xs.min() < 150 and xs.max() >= 190 and ys.min() < 100 and ys.max() >= 140 and mask.mean() < 0.5
    whole, _ = predict_slot(model, start, end, "none", "none")
    assert whole.all() and model.seen[-1] == (240, 320)
    # one changed region: the arrival crop frames it as the change crop does, with the wider arrival margin
    around, _ = predict_slot(model, start, end, "arrival", "none")
    assert around.sum() > mask.sum() and around[100:140, 150:190].all() and not around.all()
    with pytest.raises(UserError, match="demo.slotnet_crop must be 'auto', 'none', 'change' or 'arrival'"):
        predict_slot(model, start, end, "tray")
    with pytest.raises(UserError, match="demo.slotnet_refine must be 'none' or 'guided', got 'sharp'"):
        predict_slot(model, start, end, "change", "sharp")


def test_demo_slotnet_refine_snaps_the_slot_to_the_start_frame_or_leaves_it() -> None:
    from slotnet.refine import RefineSettings, refined_logits

    start = np.full((64, 64, 3), 40, np.uint8)
    start[:, 34:] = 200  # START's edge at column 34; the model's soft edge is at 30
    ramp = np.broadcast_to(((np.arange(64) - 30) / 3).astype(np.float32), (64, 64)).copy()

    class Ramp(ShapeModel):
        def predict_batch(self, starts, ends, dtype=None, batch_size=None) -> list[SlotPrediction]:
            return [SlotPrediction(ramp > 0, 0.5, ramp) for _ in starts]

    raw, _ = predict_slot(Ramp(), start, start.copy(), "none", "none")
    refined, _ = predict_slot(Ramp(), start, start.copy(), "none", "guided")
    assert np.array_equal(raw, ramp > 0)
    expected = refined_logits(ramp, start, RefineSettings.defaults(), 8 * 64 / 64) > 0
    assert np.array_equal(refined, expected) and not np.array_equal(refined, raw)
