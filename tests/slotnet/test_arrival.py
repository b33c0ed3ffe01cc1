"""slotnet.arrival: which changed region the object arrived in, and the slot taken off its start place."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from slotnet.arrival import ArrivalSelect, ArrivalSettings, arrival_regions, departure_to_drop
from slotnet.cli import main
from slotnet.errors import UserError
from slotnet.framing import OUTSIDE_LOGIT, FramingSettings, change_regions
from slotnet.model import SlotPrediction
from tests.helpers.predict_cli import predict_argv

EXACT = FramingSettings.from_mapping({"blur": 0.0, "threshold": 20.0, "relative": 0.0, "keep": 0.1, "margin": 0.5,
                                      "min_side": 0.0})
NO_GROWTH = ArrivalSettings.from_mapping({"grow": 0.0, "both_share": 0.3})
START_PLACE = (slice(100, 124), slice(30, 54))  # on the table
SLOT = (slice(63, 87), slice(153, 177))  # inside the empty slot's floor (y 60:90, x 150:180)


def _demonstration() -> tuple[np.ndarray, np.ndarray]:
    """A 160 x 240 noisy grey table with a dark empty slot; a red object with a yellow band lies on the
    table in START and in the slot in END, which is 10 % brighter (the light changed)."""
    rng = np.random.default_rng(4)
    table = rng.integers(95, 110, (160, 240, 3)).astype(np.uint8)
    table[60:90, 150:180] = (40, 40, 60)
    block = np.zeros((24, 24, 3), np.uint8)
    block[:] = (200, 40, 40)
    block[8:14] = (220, 200, 40)
    start, end = table.copy(), table.copy()
    start[START_PLACE] = block
    end[SLOT] = block
    end = np.clip(end.astype(np.float32) * 1.1, 0, 255).astype(np.uint8)
    return start, end


def _region_of(box: tuple[slice, slice]) -> np.ndarray:
    region = np.zeros((160, 240), bool)
    region[box] = True
    return region


def test_change_regions_are_the_kept_ones_largest_first_with_their_labels() -> None:
    start, end = _demonstration()
    end[10:14, 200:204] = 255  # a 16 px speck: under keep (10 %) of the largest
    labels, kept = change_regions(start, end, EXACT)
    assert len(kept) == 2 and kept[0, 4] >= kept[1, 4]  # cv2's area column, largest first
    assert {tuple(np.argwhere(labels == row[-1]).min(axis=0)) for row in kept} == {(100, 30), (63, 153)}
    _, none = change_regions(start, start.copy(), EXACT)
    assert none.shape == (0, 6)


def test_the_object_arrived_where_end_shows_what_start_showed_elsewhere() -> None:
    start, end = _demonstration()
    regions = arrival_regions(start, end, EXACT)
    assert regions is not None and regions.evidence > 0.3
    assert np.array_equal(regions.arrival, _region_of(SLOT)) and np.array_equal(regions.departure, _region_of(START_PLACE))
    # the same pair played backwards: the object went from the slot to the table
    backwards = arrival_regions(end, start, EXACT)
    assert backwards is not None
    assert np.array_equal(backwards.arrival, _region_of(START_PLACE)) and np.array_equal(backwards.departure, _region_of(SLOT))
    removal = start.copy()
    removal[START_PLACE] = end[START_PLACE]  # no object on the table: one changed region
    assert arrival_regions(removal, end, EXACT) is None


class MarkingModel:
    """A stand-in Slot-Net whose logits are +5 on ``marked`` and -5 elsewhere."""

    prompt = "diff"
    image_size = 64

    def __init__(self, marked: np.ndarray) -> None:
        self.marked = marked

    def predict_batch(self, starts, ends, dtype=None, batch_size=None) -> list[SlotPrediction]:
        logits = np.where(self.marked, 5.0, -5.0).astype(np.float32)
        return [SlotPrediction(self.marked.copy(), 0.5, logits) for _ in starts]


def test_a_slot_on_both_regions_is_taken_off_the_start_place() -> None:
    start, end = _demonstration()
    both = _region_of(SLOT) | _region_of(START_PLACE)
    select = ArrivalSelect(MarkingModel(both), EXACT, NO_GROWTH)
    prediction = select.predict(start, end)
    assert select.last_dropped == [True]
    assert np.array_equal(prediction.mask, _region_of(SLOT))
    assert (prediction.logits[START_PLACE] == OUTSIDE_LOGIT).all() and (prediction.logits[SLOT] == 5.0).all()
    assert prediction.score == pytest.approx(1.0 / (1.0 + np.exp(-5.0)))  # the mean probability of what is left
    # grown regions: the drop reaches 2 px past the start place (0.01 x 240) and never into the arrival
    drop = departure_to_drop(both, start, end, EXACT, ArrivalSettings.from_mapping({"grow": 0.01}))
    assert drop is not None and drop[START_PLACE].all() and not (drop & _region_of(SLOT)).any()
    assert drop[98, 40] and drop[125, 40] and drop[110, 28] and drop[110, 55] and not drop[97, 40] and not drop[110, 27]


def test_a_slot_the_model_put_in_one_region_is_left_as_it_is() -> None:
    start, end = _demonstration()
    mostly_slot = _region_of(SLOT)
    mostly_slot[100:104, 30:54] = True  # 96 px of 672 on the start place: a share of 0.14 < 0.3
    select = ArrivalSelect(MarkingModel(mostly_slot), EXACT, NO_GROWTH)
    assert np.array_equal(select.predict(start, end).mask, mostly_slot) and select.last_dropped == [False]
    removal = start.copy()
    removal[START_PLACE] = end[START_PLACE]
    both = _region_of(SLOT) | _region_of(START_PLACE)
    assert departure_to_drop(both, removal, end, EXACT, NO_GROWTH) is None  # one region changed: nothing to tell apart
    assert departure_to_drop(np.zeros((160, 240), bool), start, end, EXACT, NO_GROWTH) is None


def test_bad_settings_name_the_key() -> None:
    with pytest.raises(UserError, match=r"arrival\.both_share must be in \[0, 0\.5\]"):
        ArrivalSettings.from_mapping({"both_share": 0.9})


def test_predict_cli_select_arrival(tmp_path: Path, capsys) -> None:
    argv = predict_argv(tmp_path, *_demonstration()) + ["--crop", "change"]
    assert main(argv + ["--select", "arrival"]) == 0
    assert "predicted on the crop x " in capsys.readouterr().out and (tmp_path / "m.png").is_file()
    assert main(argv + ["--select", "nearest"]) == 2
    err = capsys.readouterr().err
    assert "argument --select: invalid choice: 'nearest'" in err and err.count("\n") == 1


def test_the_arrival_region_baseline_is_the_slot_region_or_the_one_change() -> None:
    from slotnet.baselines import build_baseline
    from slotnet.datasets import EvalSample

    start, end = _demonstration()
    removal = start.copy()
    removal[START_PLACE] = end[START_PLACE]
    empty = np.zeros((160, 240), bool)
    samples = [EvalSample(key, "test", empty, None, {}, start=s, end=e)
               for key, s, e in (("video", start, end), ("removal", removal, end), ("still", start, start.copy()))]
    baseline = build_baseline("arrival-region")
    video, one_region, nothing = baseline.predict(samples)
    # the framing defaults (a 2 px blur of the difference) widen each region by about a pixel
    for mask in (video, one_region):
        assert mask[SLOT].all() and mask.sum() < 1.2 * _region_of(SLOT).sum() and not mask[START_PLACE].any()
    assert nothing is not None and not nothing.any()


def test_the_arrival_crop_frames_the_slot_region_not_the_start_place() -> None:
    from slotnet.framing import frame_box

    start, end = _demonstration()
    settings = FramingSettings.from_mapping({**vars(EXACT), "arrival_margin": 0.5})
    # the slot region x 153:177, y 63:87 (24 px): a 48 px square around its centre
    assert frame_box(start, end, "arrival", settings) == (141, 51, 189, 99)
    assert frame_box(end, start, "arrival", settings) == (18, 88, 66, 136)  # played backwards: the table place
    removal = start.copy()
    removal[START_PLACE] = end[START_PLACE]
    assert frame_box(removal, end, "arrival", settings) == (141, 51, 189, 99)  # one region: that one
    assert frame_box(start, start.copy(), "arrival", settings) == (0, 0, 240, 160)  # nothing changed: the whole frame
    # the change crop holds both places
    x0, y0, x1, y1 = frame_box(start, end, "change", settings)
    assert x0 <= 30 and x1 >= 177 and y0 <= 63 and y1 >= 124


def test_a_checkpoint_keeps_the_crop_it_was_trained_on_and_inference_frames_alike(tmp_path: Path, capsys) -> None:
    import json

    from slotnet.evaluate import load_slotnet_methods
    from slotnet.framing import FramedSlotNet
    from slotnet.model import SlotNet, SlotNetConfig
    from train.cli import load_train_config
    from train.setup import build_model

    assert build_model(load_train_config(None, ["model.image_size=64", "data.framing=arrival"])).framing == "arrival"
    plain = SlotNet(SlotNetConfig.from_preset("tiny", image_size=64, patch_size=8))
    plain.save_pretrained(tmp_path / "plain")
    assert "framing" not in json.loads((tmp_path / "plain" / "config.json").read_text())  # as before: the whole frame
    assert SlotNet.from_pretrained(tmp_path / "plain").framing == "none"
    plain.config.framing = "arrival"
    plain.save_pretrained(tmp_path / "cropped")
    loaded = SlotNet.from_pretrained(tmp_path / "cropped")
    assert json.loads((tmp_path / "cropped" / "config.json").read_text())["framing"] == "arrival"
    assert loaded.framing == "arrival" and FramedSlotNet(loaded, "auto").crop == "arrival"
    assert FramedSlotNet(SlotNet.from_pretrained(tmp_path / "plain"), "auto").crop == "none"
    # slotnet evaluate frames a cropped checkpoint's pairs as it was trained; predict --crop auto too
    (method,) = load_slotnet_methods([str(tmp_path / "cropped")])
    assert method.info["crop"] == "arrival" and method.label.endswith("crop=arrival)")
    start, end = _demonstration()
    expected = FramedSlotNet(loaded, "arrival").predict(start, end).mask
    assert np.array_equal(method.model.predict(start, end).mask, expected)
    argv = predict_argv(tmp_path / "cli", start, end)
    argv[argv.index("--checkpoint") + 1] = str(tmp_path / "cropped")
    capsys.readouterr()
    assert main(argv) == 0
    x0, x1, y0, y1 = (int(v) for v in re.search(r"crop x (\d+):(\d+), y (\d+):(\d+)", capsys.readouterr().out).groups())
    # the arrival crop around the slot region (centre 165, 75; about 25 px grown by 0.75 x that on each side)
    assert abs((x0 + x1) / 2 - 165) <= 2 and abs((y0 + y1) / 2 - 75) <= 2 and 50 <= x1 - x0 <= 70 and x1 - x0 == y1 - y0
    with pytest.raises(UserError, match="framing 'tray' is unknown"):
        SlotNetConfig(framing="tray")
