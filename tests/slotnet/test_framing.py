"""slotnet.framing: the change box of a hand-made pair, the crop around it, and the exact paste back."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from slotnet.cli import main
from slotnet.errors import UserError
from slotnet.framing import OUTSIDE_LOGIT, FramedSlotNet, FramingSettings, change_box, crop_box, frame_box, parse_crop
from slotnet.model import SlotNet, SlotNetConfig, SlotPrediction
from slotnet.refine import RefineSettings, refined_logits
from tests.helpers.predict_cli import predict_argv

UNREFINED = RefineSettings.from_mapping({"mode": "none"})
EXACT = FramingSettings.from_mapping({"blur": 0.0, "threshold": 20.0, "relative": 0.0, "keep": 0.1, "margin": 0.5,
                                      "min_side": 0.0})


def _pair() -> tuple[np.ndarray, np.ndarray]:
    """A 200 x 300 grey start; an end 10 % brighter everywhere (an exposure change) whose block x 70:100, y 40:60
    changed by 120 levels, and a 2-pixel speck at (250, 150) (noise: far below 10 % of the block)."""
    rng = np.random.default_rng(0)
    start = rng.integers(90, 110, (200, 300, 3)).astype(np.uint8)
    end = np.clip(start.astype(np.float32) * 1.1, 0, 255).astype(np.uint8)
    end[40:60, 70:100] = np.clip(end[40:60, 70:100].astype(np.int32) + 120, 0, 255).astype(np.uint8)
    end[150, 250:252] = 255
    return start, end


def test_the_change_box_of_a_hand_made_difference() -> None:
    start, end = _pair()
    assert change_box(start, end, EXACT) == (70, 40, 100, 60)
    assert change_box(start, start.copy(), EXACT) is None
    assert frame_box(start, start.copy(), "change", EXACT) == (0, 0, 300, 200)  # nothing changed: the whole frame
    blurred = FramingSettings.from_mapping({**vars(EXACT), "blur": 0.005})
    x0, y0, x1, y1 = change_box(start, end, blurred)
    assert abs(x0 - 70) <= 2 and abs(y0 - 40) <= 2 and abs(x1 - 100) <= 2 and abs(y1 - 60) <= 2


def test_the_crop_grows_squares_and_clamps() -> None:
    # long side 30, grown by 0.5 x 30 on each side: a 60 px square centred on the box
    assert crop_box((70, 40, 100, 60), (200, 300), EXACT) == (55, 20, 115, 80)
    # near the corner it is shifted into the frame, not cut
    assert crop_box((0, 0, 30, 20), (200, 300), EXACT) == (0, 0, 60, 60)
    # long side 180 x 1.5 = 270: more than the frame's height (the whole height), shifted into the width
    assert crop_box((20, 10, 150, 190), (200, 300), FramingSettings.from_mapping({**vars(EXACT), "margin": 0.25})) == (
        0, 0, 270, 200)
    assert crop_box((70, 40, 100, 60), (200, 300), FramingSettings.from_mapping({**vars(EXACT), "min_side": 0.25})) == (
        55, 20, 115, 80)
    assert crop_box((70, 40, 80, 50), (200, 300), FramingSettings.from_mapping({**vars(EXACT), "min_side": 0.5})) == (
        25, 0, 125, 100)
    start, end = _pair()
    assert frame_box(start, end, "change", EXACT) == (55, 20, 115, 80)
    assert frame_box(start, end, (250, 150, 400, 400), EXACT) == (250, 150, 300, 200)  # a user box, cut to the frame


class ThresholdModel:
    """A stand-in that marks the bright start pixels of whatever it is given, logits = start red - 128."""

    prompt = "diff"
    image_size = 64
    patch_size = 8

    def __init__(self) -> None:
        self.seen: list[tuple[int, int]] = []

    def predict_batch(self, starts, ends, dtype=None, batch_size=None) -> list[SlotPrediction]:
        out = []
        for start in starts:
            self.seen.append(start.shape[:2])
            logits = start[..., 0].astype(np.float32) - 128.0
            out.append(SlotPrediction(logits > 0, 0.75, logits))
        return out


def test_crop_and_paste_maps_the_mask_exactly_back() -> None:
    start, end = _pair()
    for frame, level in ((start, 200), (end, 220)):  # bright in both frames (under the exposure change): no change
        frame[45:55, 60:80] = level  # inside the crop (x 55:115, y 20:80)
        frame[150:160, 10:20] = level  # outside the crop: no slot there
    model = ThresholdModel()
    framed = FramedSlotNet(model, "change", EXACT, UNREFINED)
    prediction = framed.predict(start, end)
    assert framed.last_boxes == [(55, 20, 115, 80)] and model.seen == [(60, 60)]
    expected = np.zeros((200, 300), bool)
    expected[45:55, 60:80] = True
    assert prediction.mask.shape == (200, 300) and np.array_equal(prediction.mask, expected)
    assert prediction.score == 0.75
    assert np.array_equal(prediction.logits[20:80, 55:115], start[20:80, 55:115, 0].astype(np.float32) - 128.0)
    outside = np.ones((200, 300), bool)
    outside[20:80, 55:115] = False
    assert (prediction.logits[outside] == OUTSIDE_LOGIT).all()
    with pytest.raises(UserError, match="start is 300x200 but end is 30x20"):
        framed.predict(start, end[:20, :30])


def test_no_crop_is_the_model_itself_and_refined_by_default() -> None:
    model = SlotNet(SlotNetConfig.from_preset("tiny", image_size=64, patch_size=8)).eval()
    start, end = _pair()
    direct = model.predict(start, end)
    framed = FramedSlotNet(model, "none", refine=UNREFINED).predict(start, end)
    assert np.array_equal(framed.mask, direct.mask) and np.array_equal(framed.logits, direct.logits)
    assert framed.score == direct.score
    # by default (slotnet/defaults.yaml's refine) the model's logits are refined on START, one token = 8 x 300 / 64 px
    refined = FramedSlotNet(model, "none").predict(start, end)
    expected = refined_logits(direct.logits, start, RefineSettings.defaults(), 8 * 300 / 64)
    assert np.array_equal(refined.logits, expected) and np.array_equal(refined.mask, expected > 0)
    assert not np.array_equal(refined.logits, direct.logits)


def test_parse_crop_and_bad_settings() -> None:
    assert parse_crop("change") == "change" and parse_crop("none") == "none"
    assert parse_crop("1,2,30,40") == (1, 2, 30, 40)
    for bad in ("1,2,3", "5,2,3,40", "a,b,c,d", "middle"):
        with pytest.raises(UserError, match="--crop"):
            parse_crop(bad)
    with pytest.raises(UserError, match=r"framing\.margin must be in \[0, 4\]"):
        FramingSettings.from_mapping({"margin": 9.0})


def test_predict_cli_crops_and_names_the_crop(tmp_path: Path, capsys) -> None:
    argv = predict_argv(tmp_path, *_pair())
    assert main(argv + ["--crop", "10,20,74,84"]) == 0
    assert "predicted on the crop x 10:74, y 20:84" in capsys.readouterr().out
    mask = cv2.imread(str(tmp_path / "m.png"), cv2.IMREAD_UNCHANGED)
    assert mask.shape == (200, 300) and not mask[:20].any() and not mask[:, 74:].any()
    assert main(argv + ["--crop", "change"]) == 0
    assert "predicted on the crop x " in capsys.readouterr().out
    assert main(argv + ["--crop", "9,9"]) == 2
    err = capsys.readouterr().err
    assert "--crop 9,9: must be auto, none, change, arrival or X0,Y0,X1,Y1" in err and err.count("\n") == 1


def _moved_pair() -> tuple[np.ndarray, np.ndarray]:
    """A 200 x 300 grey pair in which a bright block left y 120:140, x 200:230 (bright in START) and arrived at
    y 40:60, x 30:60 (bright in END): the histograms' arrival is the latter, by a small margin."""
    rng = np.random.default_rng(1)
    start = rng.integers(90, 110, (200, 300, 3)).astype(np.uint8)
    end = start.copy()
    start[120:140, 200:230] = 230
    end[40:60, 30:60] = 230
    return start, end


def test_the_model_votes_between_the_two_changed_regions() -> None:
    from slotnet.framing import arrival_candidates, vote_scores

    start, end = _moved_pair()
    candidates = arrival_candidates(start, end, EXACT)
    # both cross pairs look alike (block to block, grey to grey): the histograms barely tell them apart
    assert candidates is not None and 0 < candidates.evidence < 0.1
    arrival, departure = candidates.boxes
    assert arrival[0] < 60 < departure[0]  # the histograms' arrival is the END block's crop
    # the stand-in marks START's bright pixels: all its probability lies in the departure's crop
    for vote, chosen, calls in ((None, arrival, 1), (100.0, arrival, 2), (0.1, departure, 2)):
        model = ThresholdModel()
        settings = FramingSettings.from_mapping({**vars(EXACT), "vote": vote})
        prediction = FramedSlotNet(model, "arrival", settings, UNREFINED).predict(start, end)
        assert len(model.seen) == calls
        x0, y0, x1, y1 = chosen
        assert prediction.mask[y0:y1, x0:x1].sum() == (prediction.mask.sum() if chosen == departure else 0)
        outside = np.ones((200, 300), bool)
        outside[y0:y1, x0:x1] = False
        assert (prediction.logits[outside] == OUTSIDE_LOGIT).all()  # the chosen crop's prediction, pasted there
    # the scores by hand: each crop's probability mass inside its own region (grown by 3 px), as shares,
    # + weight x evidence for the first; the second crop's mass lies in its corner, outside its region
    first = np.full((arrival[3] - arrival[1], arrival[2] - arrival[0]), 0.5, np.float32)
    second = np.zeros((departure[3] - departure[1], departure[2] - departure[0]), np.float32)
    second[:5, :5] = 1.0
    np.testing.assert_allclose(vote_scores(candidates, [first, second], 2.0), [1 + 2 * candidates.evidence, -2 * candidates.evidence],
                               rtol=1e-6)
    second[120 - departure[1] - 3, 200 - departure[0] - 3] = 1.0  # the grown region's corner: inside
    grown = (20 + 6) * (30 + 6) * 0.5
    np.testing.assert_allclose(vote_scores(candidates, [first, second], 0.0), [grown / (grown + 1), 1 / (grown + 1)], rtol=1e-6)
    with pytest.raises(UserError, match=r"framing\.vote"):
        FramingSettings.from_mapping({"vote": -1.0})
