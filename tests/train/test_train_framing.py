"""data.framing (training on the crop that ``FramedSlotNet`` predicts on), data.framing_miss, data.framing_departure
and data.augment.reverse."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from slotnet.errors import UserError
from slotnet.framing import FramedSlotNet, FramingSettings, arrival_candidates, frame_box
from slotnet.model import SlotNet, SlotNetConfig, SlotPrediction
from slotnet.preprocessing import images_to_tensor, letterbox_masks
from train.augmentation import Augmentation
from train.cli import load_train_config
from train.decoding import MISS_COVER, departure_box, framed_triplet, missed, reversible, slot_box
from train.settings import data_settings
from train.stream import TripletStream

NO_AUGMENTATION = dict(hflip=0.0, vflip=0.0, brightness=0.0, contrast=0.0, saturation=0.0, hue_deg=0.0, scale=(1.0, 1.0),
                       pair_prob=0.0, pair_gain=0.0, pair_offset=0.0, pair_noise=0.0, reverse=0.0)


def _pair(top: int, left: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 200 x 300 noisy grey start; the end has a 24 x 30 block at (top, left) 120 levels brighter (the slot)."""
    rng = np.random.default_rng(top)
    start = rng.integers(90, 110, (200, 300, 3)).astype(np.uint8)
    end = start.copy()
    mask = np.zeros((200, 300), bool)
    mask[top:top + 24, left:left + 30] = True
    end[mask] = np.clip(end[mask].astype(np.int32) + 120, 0, 255).astype(np.uint8)
    return start, end, mask


def _shard(folder: Path, triplets: list[tuple[np.ndarray, np.ndarray, np.ndarray]], meta: dict[str, Any]) -> list[str]:
    import webdataset as wds

    from slotnet.triplets import encode_triplet

    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "train-0000.tar"
    with wds.TarWriter(str(path)) as writer:
        for i, (start, end, mask) in enumerate(triplets):
            writer.write(encode_triplet(f"t{i:03d}", start, end, mask, mask, {"task": "framing", **meta}))
    return [str(path)]


def _stream(shards: list[str], framing: str, augmentation: Augmentation | None = None, n: int = 2,
            framing_miss: str = "keep", cache_mb: float = 0, framing_departure: float = 0.0) -> TripletStream:
    return TripletStream(shards, batch_size=1, image_size=64, seed=3, rank=0, world_size=1, num_streams=1,
                         segment_batches=4, start_batch=0, end_batch=n, augmentation=augmentation, shuffle_buffer=0,
                         shuffle_initial=0, cache_mb=cache_mb, framing=framing, framing_miss=framing_miss,
                         framing_departure=framing_departure)


class _Recorder:
    """Stands where a Slot-Net does in FramedSlotNet; keeps the crops it is asked to predict on."""

    prompt = "signed"
    image_size = 64
    patch_size = 8

    def __init__(self) -> None:
        self.crops: list[tuple[np.ndarray, np.ndarray]] = []

    def predict_batch(self, starts: list[np.ndarray], ends: list[np.ndarray], dtype: Any = None,
                      batch_size: int | None = None) -> list[SlotPrediction]:
        self.crops += list(zip(starts, ends, strict=True))
        return [SlotPrediction(np.zeros(s.shape[:2], bool), 0.0, np.zeros(s.shape[:2], np.float32)) for s in starts]


def test_training_on_the_change_crop_sees_exactly_what_framed_predict_sees(tmp_path: Path) -> None:
    """data.framing=change: a training batch through ``prepare_letterboxed`` equals ``prepare_inputs`` on the crop
    that ``FramedSlotNet(model, "change")`` hands the model (the images ``slotnet evaluate`` decodes), bit for bit;
    the target is the mask cut the same way."""
    from slotnet.datasets import iter_samples

    shards = _shard(tmp_path / "d", [_pair(30, 40), _pair(150, 240)], {"style": "removal"})
    model = SlotNet(SlotNetConfig.from_preset("tiny", prompt="signed", image_size=64, patch_size=8))
    batches = {b["keys"][0]: b for b in _stream(shards, "change")}
    recorder = _Recorder()
    evaluated = list(iter_samples(shards[0], "train", workers=0))
    assert sorted(batches) == [s.key for s in evaluated] == ["t000", "t001"]
    for sample in evaluated:
        key, start, end, mask = sample.key, sample.start, sample.end, sample.slot_mask
        FramedSlotNet(recorder, "change").predict(start, end)
        crop_start, crop_end = recorder.crops[-1]
        x0, y0, x1, y1 = frame_box(start, end, "change", FramingSettings.defaults())
        assert crop_start.shape[:2] == (y1 - y0, x1 - x0) and (x1 - x0) < 300  # a crop, not the frame
        batch = batches[key]
        train_start, train_prompt = model.prepare_letterboxed(batch["start"], batch["end"], batch["valid_hw"])
        pred_start, pred_prompt = model.prepare_inputs(images_to_tensor([crop_start]), images_to_tensor([crop_end]))
        assert torch.equal(train_start, pred_start) and torch.equal(train_prompt, pred_prompt)
        target, _ = letterbox_masks(torch.from_numpy(np.ascontiguousarray(mask[y0:y1, x0:x1]))[None], 64)
        assert torch.equal(batch["mask"][0], target[0, 0] > 0.5) and batch["mask"][0].any()
    whole = {b["keys"][0]: b for b in _stream(shards, "none")}
    assert not torch.equal(whole["t000"]["start"], batches["t000"]["start"])  # framing none: the whole triplet


def test_data_framing_is_checked() -> None:
    cfg = load_train_config(None, ["data.train=x", "data.framing=zoom"])
    with pytest.raises(UserError, match="data.framing"):
        data_settings(cfg)
    with pytest.raises(UserError, match="data.framing_miss"):
        data_settings(load_train_config(None, ["data.train=x", "data.framing_miss=always"]))
    defaults = data_settings(load_train_config(None, ["data.train=x"]))
    assert (defaults.framing, defaults.framing_miss) == ("none", "keep")


def _missed_pair() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The change is a block at (30, 40); the slot, labelled, is at (150, 240): the arrival crop misses it.
    The object in END is drawn 6 px above the slot (it stands up out of it, as in a perspective view)."""
    start, end, _ = _pair(30, 40)
    slot = np.zeros(start.shape[:2], bool)
    slot[150:174, 240:270] = True
    object_mask = np.zeros_like(slot)
    object_mask[144:170, 240:270] = True
    return start, end, slot, object_mask


def test_a_training_crop_that_misses_the_slot_is_recentred_on_it_with_framing_miss_slot() -> None:
    start, end, slot, object_mask = _missed_pair()
    settings = FramingSettings.defaults()
    box = frame_box(start, end, "arrival", settings)
    assert missed(box, slot) and slot[box[1]:box[3], box[0]:box[2]].sum() == 0
    kept = framed_triplet(start, end, slot, "arrival", "keep", object_mask)
    assert kept[0].shape[:2] == (box[3] - box[1], box[2] - box[0]) and not kept[2].any()  # as inference frames it
    x0, y0, x1, y1 = slot_box(slot, object_mask, "arrival", settings)
    # around slot | object (rows 144..173, 30 px wide) grown by the arrival margin, squared: the whole slot inside
    side = max(round(30 * (1 + 2 * settings.arrival_margin)), round(settings.min_side * 200))
    assert (x1 - x0, y1 - y0) == (side, side) and (x0 + x1) / 2 == pytest.approx(255, abs=1)
    assert (y0 + y1) / 2 == pytest.approx(159, abs=1)
    framed_start, framed_end, framed_slot = framed_triplet(start, end, slot, "arrival", "slot", object_mask)
    assert np.array_equal(framed_start, start[y0:y1, x0:x1]) and np.array_equal(framed_end, end[y0:y1, x0:x1])
    assert framed_slot.sum() == slot.sum()
    # without the object mask the crop is the slot's own
    assert slot_box(slot, None, "arrival", settings)[1] > y0


def test_framing_miss_leaves_a_crop_that_holds_the_slot_and_covers_the_whole_frame_case() -> None:
    start, end, slot = _pair(30, 40)  # the change is the slot: the crop holds it
    for miss in ("keep", "slot"):
        out = framed_triplet(start, end, slot, "arrival", miss, slot)
        box = frame_box(start, end, "arrival", FramingSettings.defaults())
        assert np.array_equal(out[0], start[box[1]:box[3], box[0]:box[2]]) and out[2].sum() == slot.sum()
    # a crop holding under MISS_COVER of the slot misses it; an empty slot never does
    box = (0, 0, 300, 200)
    cut_slot = slot.copy()
    assert not missed((35, 25, 80, 60), cut_slot)
    assert missed((40, 30, 40 + int(30 * MISS_COVER) - 1, 54), cut_slot)
    assert not missed(box, np.zeros_like(slot))
    # nothing changed: frame_box gives the whole frame, which misses a small slot; slot re-centres on it
    assert missed(box, slot)
    x0, y0, x1, y1 = slot_box(slot, None, "arrival", FramingSettings.defaults())
    assert np.array_equal(framed_triplet(start, start, slot, "arrival", "slot", None)[0], start[y0:y1, x0:x1])
    assert (x1 - x0, y1 - y0) != (300, 200)
    assert framed_triplet(start, start, slot, "arrival", "keep", None)[0].shape == start.shape


def test_the_stream_recentres_missed_crops_cached_or_not(tmp_path: Path) -> None:
    start, end, slot, object_mask = _missed_pair()
    import webdataset as wds

    from slotnet.triplets import encode_triplet

    folder = tmp_path / "m"
    folder.mkdir()
    shard = folder / "train-0000.tar"
    with wds.TarWriter(str(shard)) as writer:
        writer.write(encode_triplet("t000", start, end, slot, object_mask, {"task": "framing", "style": "video"}))
    kept = next(iter(_stream([str(shard)], "arrival", n=1)))
    assert not kept["mask"].any()
    for cache_mb in (0, 64):
        recentred = next(iter(_stream([str(shard)], "arrival", n=1, framing_miss="slot", cache_mb=cache_mb)))
        expected = framed_triplet(start, end, slot, "arrival", "slot", object_mask)[2]
        target, _ = letterbox_masks(torch.from_numpy(np.ascontiguousarray(expected))[None], 64)
        assert torch.equal(recentred["mask"][0], target[0, 0] > 0.5) and recentred["mask"][0].any()


def _moved_pair() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An object-sized block leaves (50, 40) and arrives at (120, 230), the slot: two changed regions."""
    start, _, _ = _pair(50, 40)
    end = start.copy()
    start[50:74, 40:70] = np.clip(start[50:74, 40:70].astype(np.int32) + 120, 0, 255).astype(np.uint8)
    end[120:144, 230:260] = np.clip(end[120:144, 230:260].astype(np.int32) + 120, 0, 255).astype(np.uint8)
    slot = np.zeros(start.shape[:2], bool)
    slot[120:144, 230:260] = True
    return start, end, slot


def test_a_departure_crop_is_the_candidate_without_the_slot_with_its_share_of_the_slot_as_target() -> None:
    start, end, slot = _moved_pair()
    settings = FramingSettings.defaults()
    candidates = arrival_candidates(start, end, settings)
    assert candidates is not None and len(candidates.boxes) == 2
    box = departure_box(candidates, slot)
    x0, y0, x1, y1 = box  # type: ignore[misc]
    assert box in candidates.boxes and not slot[y0:y1, x0:x1].any() and x1 < 150  # around the block that left
    framed_start, framed_end, framed_slot = framed_triplet(start, end, slot, "arrival", "slot", slot, departure=True)
    assert np.array_equal(framed_start, start[y0:y1, x0:x1]) and np.array_equal(framed_end, end[y0:y1, x0:x1])
    assert framed_slot.shape == (y1 - y0, x1 - x0) and not framed_slot.any()
    # without the departure the crop holds the slot; one changed region: the departure crop is that crop
    assert framed_triplet(start, end, slot, "arrival", "slot", slot)[2].sum() == slot.sum()
    one_start, one_end, one_slot = _pair(30, 40)
    assert departure_box(arrival_candidates(one_start, one_end, settings), one_slot) is None
    for out, expected in zip(framed_triplet(one_start, one_end, one_slot, "arrival", "slot", one_slot, departure=True),
                             framed_triplet(one_start, one_end, one_slot, "arrival", "slot", one_slot), strict=True):
        assert np.array_equal(out, expected)
    with pytest.raises(ValueError, match="arrival"):
        framed_triplet(start, end, slot, "change", "slot", slot, departure=True)


def test_the_stream_cuts_the_drawn_share_to_departure_crops_cached_or_not(tmp_path: Path) -> None:
    start, end, slot = _moved_pair()
    shards = _shard(tmp_path / "d", [(start, end, slot)] * 40, {"style": "video"})
    for cache_mb in (0, 64):
        plain = list(_stream(shards, "arrival", n=40, framing_miss="slot", cache_mb=cache_mb))
        assert all(b["mask"][0].any() for b in plain)  # without departure crops every target holds the slot
        mixed = list(_stream(shards, "arrival", n=40, framing_miss="slot", cache_mb=cache_mb, framing_departure=0.5))
        empty = [not b["mask"][0].any() for b in mixed]
        assert 8 <= sum(empty) <= 32  # the share drawn per sample, about half
        for a, b, is_departure in zip(plain, mixed, empty, strict=True):
            assert torch.equal(a["start"], b["start"]) != is_departure  # the rest are the very same samples
        again = list(_stream(shards, "arrival", n=40, framing_miss="slot", cache_mb=cache_mb, framing_departure=0.5))
        assert [not b["mask"][0].any() for b in again] == empty  # the draw is the seed's
    assert all(not b["mask"][0].any() for b in _stream(shards, "arrival", n=5, framing_departure=1.0))


def test_framing_departure_needs_the_arrival_framing() -> None:
    from train.settings import check_config

    with pytest.raises(UserError, match="data.framing_departure 0.3 needs data.framing arrival"):
        check_config(load_train_config(None, ["data.train=x", "data.framing=change", "data.framing_departure=0.3"]))
    with pytest.raises(UserError, match="data.framing_departure"):
        data_settings(load_train_config(None, ["data.train=x", "data.framing=arrival", "data.framing_departure=1.5"]))
    assert check_config(load_train_config(None, ["data.train=x", "data.framing=arrival",
                                                 "data.framing_departure=0.3"])).data.framing_departure == 0.3


def test_reverse_plays_a_removal_triplet_backwards_with_an_empty_target() -> None:
    start, end, mask = _pair(30, 40)
    always = Augmentation(**{**NO_AUGMENTATION, "reverse": 1.0})
    out_start, out_end, out_mask = always.reversed(True, start, end, mask, np.random.default_rng(0))
    assert out_start is end and out_end is start and not out_mask.any() and out_mask.shape == mask.shape
    kept = always.reversed(False, start, end, mask, np.random.default_rng(0))
    assert kept[0] is start and kept[1] is end and kept[2] is mask
    rng, twin = np.random.default_rng(5), np.random.default_rng(5)
    never = Augmentation(**NO_AUGMENTATION)
    assert never.reversed(True, start, end, mask, rng)[2] is mask
    assert rng.random() == twin.random()  # reverse 0 draws nothing: other configs keep their augmentation streams


def test_only_2d_removal_style_triplets_are_reversible() -> None:
    assert reversible({"style": "removal", "backends": {"source": "procedural"}})
    assert not reversible({"style": "video", "backends": {"source": "procedural"}})
    assert not reversible({"style": "removal", "backends": {"source": "scene3d"}})  # START shows the object elsewhere
    assert not reversible({})


def test_the_stream_reverses_removal_samples_only(tmp_path: Path) -> None:
    triplets = [_pair(30, 40), _pair(150, 240)]
    augmentation = Augmentation(**{**NO_AUGMENTATION, "reverse": 1.0})
    removal = list(_stream(_shard(tmp_path / "r", triplets, {"style": "removal"}), "none", augmentation))
    video = list(_stream(_shard(tmp_path / "v", triplets, {"style": "video"}), "none", augmentation))
    plain = list(_stream(_shard(tmp_path / "p", triplets, {"style": "removal"}), "none", None))
    assert all(not b["mask"].any() for b in removal)
    assert all(b["mask"].any() for b in video)
    assert torch.equal(removal[0]["start"], plain[0]["end"]) and torch.equal(removal[0]["end"], plain[0]["start"])
