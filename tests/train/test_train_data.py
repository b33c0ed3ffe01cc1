"""Training data stream: decoding, augmentation, bad samples, rank split, exact resumable position; losses."""
from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from slotnet.errors import SampleError, UserError
from slotnet.triplets import resolve_shards
from train.augmentation import Augmentation
from train.cli import load_train_config
from train.decoding import decode_for_training, letterbox_mask, letterbox_pair
from train.loop import lr_lambda
from train.losses import bce_loss, dice_loss, mask_loss, target_at
from train.stream import DataState, TripletStream, make_train_loader
from train.testing import write_toy_dataset


@pytest.fixture(scope="module")
def toy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_toy_dataset(tmp_path_factory.mktemp("toy"), splits=("train",) * 4 + ("val",), per_shard=6, size=48)


# every augmentation off; a test turns on what it checks
NO_AUGMENTATION = dict(hflip=0.0, vflip=0.0, brightness=0.0, contrast=0.0, saturation=0.0, hue_deg=0.0, scale=(1.0, 1.0),
                       pair_prob=0.0, pair_gain=0.0, pair_offset=0.0, pair_noise=0.0, reverse=0.0)


def _augmentation(**fields: float | tuple[float, float]) -> Augmentation:
    return Augmentation(**{**NO_AUGMENTATION, **fields})


def _stream(shards: list[str], **kw) -> TripletStream:
    args = dict(batch_size=2, image_size=32, seed=3, rank=0, world_size=1, num_streams=1, segment_batches=4,
                start_batch=0, end_batch=6, augmentation=None, shuffle_buffer=8, shuffle_initial=4, cache_mb=0)
    args.update(kw)
    return TripletStream(shards, **args)


def test_letterbox_pads_bottom_right_and_keeps_mask_binary() -> None:
    image = np.full((50, 100, 3), 200, np.uint8)
    boxed, other, valid = letterbox_pair(image, image.copy(), 64)
    assert valid == (32, 64) and boxed.shape == (64, 64, 3) and boxed.dtype == np.uint8
    assert (boxed[:32] == 200).all() and (boxed[32:] == 0).all() and (other == boxed).all()
    # Masks: 128 x 64 -> 64 x 32 (2x), antialiased bilinear = a triangle filter over 4 source pixels
    # with weights 1/8, 3/8, 3/8, 1/8; a pixel is in the mask when that coverage is >= 0.5.
    mask = np.zeros((64, 128), bool)
    mask[11:20, 30:41] = True
    boxed_mask = letterbox_mask(mask, 64)
    assert boxed_mask.dtype == bool and boxed_mask.shape == (64, 64)
    # Separable: coverage = row factor x column factor. Rows: row 5 sees source rows 9..12 (11, 12 in:
    # 3/8 + 1/8 = 0.5), rows 6..8 are 1, row 9 sees 17..20 (7/8), rows 4 and 10 at most 1/8.
    # Columns: col 15 sees 29..32 (7/8), 16..19 are 1, col 20 sees 39..42 (39, 40 in: 0.5), col 14 and 21 <= 1/8.
    row_cover = {5: 0.5, 6: 1.0, 7: 1.0, 8: 1.0, 9: 0.875}
    col_cover = {15: 0.875, 16: 1.0, 17: 1.0, 18: 1.0, 19: 1.0, 20: 0.5}
    expected = np.zeros((64, 64), bool)
    for r, rc in row_cover.items():
        for c, cc in col_cover.items():
            expected[r, c] = rc * cc >= 0.5  # e.g. (5, 15): 0.4375 out, (5, 16): 0.5 in, (9, 20): 0.4375 out
    assert (boxed_mask == expected).all() and boxed_mask.sum() == 27


def test_augmentation_is_identical_for_start_and_end() -> None:
    rng = np.random.default_rng(0)
    start = rng.integers(0, 256, (16, 16, 3), dtype=np.uint8)
    end = start.copy()
    end[4:8, 4:8] = 255
    mask = np.zeros((16, 16), bool)
    mask[4:8, 4:12] = True
    aug = _augmentation(hflip=1.0, brightness=0.3, contrast=0.3, saturation=0.3, hue_deg=20.0)
    out_start, out_end, out_mask = aug.photometric(start, end, mask, np.random.default_rng(5))
    assert (out_mask == mask[:, ::-1]).all()
    unchanged = np.ones((16, 16), bool)
    unchanged[4:8, 4:8] = False
    unchanged = unchanged[:, ::-1]
    # Pixels equal in start and end stay equal: the same colour transform was applied to both.
    assert (out_start[unchanged] == out_end[unchanged]).all()
    assert not (out_start == start[:, ::-1]).all()  # and it did change the colours
    assert (out_end[4:8, 8:12] != out_start[4:8, 8:12]).any()


def test_bad_samples_are_skipped_and_counted(tmp_path: Path) -> None:
    def corrupt(key: str, sample: dict) -> dict | None:
        if key == "s0_001":
            sample["start.jpg"] = b"not a jpeg"
        if key == "s0_003":
            del sample["mask.png"]
        return sample

    folder = write_toy_dataset(tmp_path / "bad", splits=("train",), per_shard=6, size=32, corrupt=corrupt)
    batches = list(_stream(resolve_shards(folder, "train"), batch_size=4, end_batch=1, shuffle_buffer=0))
    assert batches[0]["keys"] == ["s0_000", "s0_002", "s0_004", "s0_005"]
    assert batches[0]["bad"] == 2 and batches[0]["raw_pos"] == 6
    assert "s0_001" in batches[0]["errors"][0] and "mask.png" in batches[0]["errors"][1]


def test_ranks_get_disjoint_shards_and_the_same_number_of_batches(toy: Path) -> None:
    shards = resolve_shards(toy, "train")[:3]  # 3 shards on 2 ranks: 2 and 1
    per_rank = [list(_stream(shards, rank=r, world_size=2, end_batch=7)) for r in (0, 1)]
    assert [len(b) for b in per_rank] == [7, 7]
    keys = [{k for b in batches for k in b["keys"]} for batches in per_rank]
    assert not keys[0] & keys[1]
    assert {k.split("_")[0] for k in keys[0]} == {"s0", "s2"} and {k.split("_")[0] for k in keys[1]} == {"s1"}


@pytest.mark.parametrize("resume_at", [3, 4])  # inside a segment (replay) and at a segment start
def test_resumed_loader_with_workers_gives_the_same_batches(toy: Path, resume_at: int) -> None:
    cfg = load_train_config(None, ["data.num_workers=2", "train.batch_size=2", "data.shuffle_buffer=8",
                                   "data.shuffle_initial=4", "data.augment.hflip=0.5", "data.augment.brightness=0.3"])
    shards = resolve_shards(toy, "train")
    common = dict(image_size=32, rank=0, world_size=1, end_batch=9, segment_batches=4)
    full = list(make_train_loader(shards, cfg, start_batch=0, **common))
    assert [b["index"] for b in full] == list(range(9))
    state = DataState()
    for batch in full[:resume_at]:
        state.consume(batch)
    restored = DataState()
    restored.load_state_dict(state.state_dict())
    resumed = list(make_train_loader(shards, cfg, start_batch=restored.batches, positions=restored.positions, **common))
    assert [b["index"] for b in resumed] == list(range(resume_at, 9))
    for a, b in zip(full[resume_at:], resumed, strict=True):
        assert a["keys"] == b["keys"]
        assert torch.equal(a["start"], b["start"]) and torch.equal(a["end"], b["end"]) and torch.equal(a["mask"], b["mask"])
    # Different segments are reseeded: the stream is not one period repeated.
    assert [b["keys"] for b in full[0:4]] != [b["keys"] for b in full[4:8]]


def test_decode_for_training_shapes(toy: Path) -> None:
    import webdataset as wds

    raw = next(iter(wds.WebDataset(resolve_shards(toy, "val"), shardshuffle=False)))
    sample = decode_for_training(raw, 24, None, None)
    assert sample["start"].shape == (24, 24, 3) and sample["start"].dtype == np.uint8
    assert sample["mask"].shape == (24, 24) and sample["mask"].dtype == bool and sample["valid_hw"] == (24, 24)


def test_losses_on_hand_computed_cases() -> None:
    mask = torch.zeros(1, 8, 8, dtype=torch.bool)
    mask[0, :4, :4] = True
    # Area-downsampled target: each 2x2 cell is the fraction of slot pixels.
    assert target_at(mask, 4)[0, 0].tolist() == [[1, 1, 0, 0], [1, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]]
    zero_logits = torch.zeros(1, 1, 4, 4)
    assert math.isclose(float(bce_loss(zero_logits, target_at(mask, 4))), math.log(2), rel_tol=1e-6)
    # sigmoid(0) = 0.5 everywhere: dice = 1 - (2*0.5*4 + 1) / (8 + 4 + 1) = 1 - 5/13
    assert math.isclose(float(dice_loss(zero_logits, target_at(mask, 4))), 1 - 5 / 13, rel_tol=1e-6)
    perfect = (target_at(mask, 4) * 2 - 1) * 50
    out = mask_loss(perfect, mask, image_size=8, resolution="low")
    assert float(out["dice"]) < 1e-6 and float(out["bce"]) < 1e-6
    out_input = mask_loss(zero_logits, mask, image_size=8, resolution="input", dice_weight=2.0, bce_weight=0.5)
    assert math.isclose(float(out_input["loss"]), 2 * (1 - (2 * 0.5 * 16 + 1) / (32 + 16 + 1)) + 0.5 * math.log(2), rel_tol=1e-6)


def test_lr_schedule() -> None:
    assert [lr_lambda(s, 4, 10, "cosine", 0.0) for s in range(4)] == [0.25, 0.5, 0.75, 1.0]
    assert lr_lambda(4, 4, 10, "cosine", 0.0) == 1.0
    assert math.isclose(lr_lambda(7, 4, 10, "cosine", 0.0), 0.5)
    assert math.isclose(lr_lambda(10, 4, 10, "cosine", 0.1), 0.1)
    assert lr_lambda(9, 4, 10, "constant", 0.0) == 1.0


def _write_shard(folder: Path, triplets: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> list[str]:
    """One shard of the given (start, end, mask) triplets, keys t000..; returns it as a shard list."""
    import webdataset as wds

    from slotnet.triplets import encode_triplet

    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "train-0000.tar"
    with wds.TarWriter(str(path)) as writer:
        for i, (start, end, mask) in enumerate(triplets):
            writer.write(encode_triplet(f"t{i:03d}", start, end, mask, mask, {"task": "parity"}))
    return [str(path)]


@pytest.mark.parametrize("prompt", ["diff", "signed"])
def test_loader_feeds_the_model_exactly_what_predict_builds(tmp_path: Path, prompt: str) -> None:
    """Train and infer on the same pixels: a training batch (augmentation off) through
    ``prepare_letterboxed`` equals ``prepare_inputs`` on the images ``slotnet evaluate`` decodes, bit for bit."""
    from slotnet.datasets import iter_samples
    from slotnet.model import SlotNet, SlotNetConfig
    from slotnet.preprocessing import images_to_tensor, letterbox_masks

    rng = np.random.default_rng(7)
    triplets = []
    for hw in [(150, 230), (230, 150), (96, 64)]:  # landscape, portrait (both letterboxed, 3.6x), 1.5x
        start = cv2.GaussianBlur(rng.integers(0, 256, (*hw, 3), dtype=np.uint8), (5, 5), 0)
        end = start.copy()
        mask = np.zeros(hw, bool)
        mask[hw[0] // 4: hw[0] // 2 + 3, hw[1] // 3: hw[1] // 2 + 5] = True
        end[mask] = rng.integers(0, 256, 3, dtype=np.uint8)
        triplets.append((start, end, mask))
    shards = _write_shard(tmp_path / "parity", triplets)
    model = SlotNet(SlotNetConfig.from_preset("tiny", prompt=prompt, image_size=64, patch_size=8))
    stream = _stream(shards, batch_size=1, image_size=64, end_batch=3, shuffle_buffer=0)
    batches = {b["keys"][0]: b for b in stream}
    evaluated = list(iter_samples(shards[0], "train", workers=0))
    assert sorted(batches) == [s.key for s in evaluated] == ["t000", "t001", "t002"]
    for sample in evaluated:
        batch = batches[sample.key]
        train_start, train_prompt = model.prepare_letterboxed(batch["start"], batch["end"], batch["valid_hw"])
        pred_start, pred_prompt = model.prepare_inputs(images_to_tensor([sample.start]), images_to_tensor([sample.end]))
        assert torch.equal(train_start, pred_start) and torch.equal(train_prompt, pred_prompt)
        target, valid_hw = letterbox_masks(torch.from_numpy(sample.slot_mask)[None], 64)
        assert torch.equal(batch["mask"][0], target[0, 0] > 0.5) and tuple(batch["valid_hw"][0].tolist()) == valid_hw
    assert tuple(batches["t000"]["valid_hw"][0].tolist()) == (42, 64) and tuple(batches["t001"]["valid_hw"][0].tolist()) == (64, 42)


def test_jpegs_are_decoded_in_full_and_bad_ones_still_caught(tmp_path: Path) -> None:
    import webdataset as wds

    from slotnet.triplets import decode_triplet

    folder = write_toy_dataset(tmp_path / "big", splits=("train",), per_shard=2, size=256)
    raws = list(wds.WebDataset(resolve_shards(folder, "train"), shardshuffle=False))
    sample = decode_for_training(raws[0], 64, None, None)
    reference = decode_triplet(raws[0])
    expected_start, _, _ = letterbox_pair(reference.start, reference.end, 64)
    assert (sample["start"] == expected_start).all()  # the full decode: no reduced-scale DCT shortcut
    broken = dict(raws[1])
    broken["end.jpg"] = broken["end.jpg"][:10]
    with pytest.raises(SampleError, match="s0_001 field end.jpg"):
        decode_for_training(broken, 64, None, None)


def test_pair_jitter_is_the_one_augmentation_drawn_per_frame() -> None:
    image = np.full((8, 8, 3), 100, np.uint8)
    aug = _augmentation(pair_prob=1.0, pair_gain=0.1, pair_offset=10.0)
    differing = 0
    for seed in range(10):
        out_start, out_end, _ = aug.photometric(image, image.copy(), np.zeros((8, 8), bool), np.random.default_rng(seed))
        # Gain/offset are uniform over a frame (no noise here) ...
        assert len(np.unique(out_start)) == 1 and len(np.unique(out_end)) == 1
        assert 80 <= int(out_start[0, 0, 0]) <= 120 and 80 <= int(out_end[0, 0, 0]) <= 120
        differing += int(out_start[0, 0, 0] != out_end[0, 0, 0])
    assert differing >= 8  # ... and drawn separately for the two frames
    off = _augmentation(pair_prob=0.0, pair_gain=0.1, pair_offset=10.0)
    same_start, same_end, _ = off.photometric(image, image.copy(), np.zeros((8, 8), bool), np.random.default_rng(1))
    assert (same_start == image).all() and (same_end == image).all()


def test_configure_training_sets_threads_and_the_fused_optimizer(monkeypatch: pytest.MonkeyPatch) -> None:
    from train import perf

    before = torch.get_num_threads()
    monkeypatch.setattr(perf, "cpu_has_native_bf16", lambda *args: False)  # the name perf looks up
    try:
        chosen = perf.configure_training(load_train_config(None, ["train.threads=1"]), use_cpu=True)
        assert torch.get_num_threads() == 1 and chosen.threads == 1 and not chosen.native_bf16
        assert chosen.optimizer_kwargs == {"fused": True} and "CPU native bf16 no" in chosen.describe()
        # the fused CPU AdamW accepts the loop's arguments and steps
        param = torch.nn.Parameter(torch.ones(3))
        optimizer = torch.optim.AdamW([param], lr=0.1, weight_decay=0.01, **chosen.optimizer_kwargs)
        param.grad = torch.ones(3)
        optimizer.step()
        assert (param < 1).all()
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("augmented", [False, True])
def test_the_decoded_sample_cache_changes_no_batch_and_skips_decoding_later_epochs(toy: Path, augmented: bool,
                                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    from train import decoding

    shards = resolve_shards(toy, "train")[:2]  # 12 samples: 30 batches of 2 are 5 epochs
    aug = _augmentation(hflip=0.5, vflip=0.5, brightness=0.3, hue_deg=10.0, pair_prob=0.5, pair_gain=0.1, pair_noise=2.0)
    kw = dict(end_batch=30, segment_batches=40, augmentation=aug if augmented else None)
    plain = list(_stream(shards, **kw))
    decodes = []
    real_decode = decoding.decode_for_training
    monkeypatch.setattr(decoding, "decode_for_training", lambda *a, **k: decodes.append(1) or real_decode(*a, **k))
    stream = _stream(shards, cache_mb=64, **kw)
    cached = list(stream)
    for a, b in zip(plain, cached, strict=True):
        assert a["keys"] == b["keys"] and a["valid_hw"].tolist() == b["valid_hw"].tolist()
        assert torch.equal(a["start"], b["start"]) and torch.equal(a["end"], b["end"]) and torch.equal(a["mask"], b["mask"])
    # 60 samples drawn, each of the 12 decoded once (the stream in this process owns the cache)
    assert stream.cache is not None and len(stream.cache) == 12 and len(decodes) == 12 and stream.cache.hits == 48
    # a full cache stops growing but still serves; with a zoom nothing is cached
    small = _stream(shards, cache_mb=3 * 32 * 32 * 7 / 2**20, **kw)
    assert [b["keys"] for b in small] == [b["keys"] for b in plain] and small.cache is not None and len(small.cache) == 3
    assert _stream(shards, cache_mb=64, augmentation=_augmentation(scale=(0.8, 1.0))).cache is None


def test_cache_mb_is_range_checked() -> None:
    from train.setup import check_config

    with pytest.raises(UserError, match=r"data.cache_mb must be in \[0, 1048576\], got -1"):
        check_config(load_train_config(None, ["data.cache_mb=-1", "data.train=x"]))


def test_the_stream_order_for_one_seed_is_pinned(toy: Path) -> None:
    """Golden values: the stream's seeds are slotnet.seeding.derive_seed of (seed, rank, stream, segment, ...);
    a change here changes every training run's batches."""
    from slotnet.seeding import derive_seed

    assert derive_seed(3, 0, 0, 0, "shards") == 7181268964127593232
    assert derive_seed(3, 0, 0, 0, "shuffle") == 1925633664705423452
    assert derive_seed(3, 0, 0, 0, 1, "aug") == 2967340682676113904
    batches = list(_stream(resolve_shards(toy, "train"), end_batch=3, augmentation=_augmentation(hflip=0.5, brightness=0.3)))
    assert [b["keys"] for b in batches] == [["s2_001", "s2_005"], ["s2_000", "s2_003"], ["s2_004", "s0_000"]]
