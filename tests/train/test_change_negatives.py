"""``loss.change_negative_weight``: the BCE weight on pixels that changed between START and END but are no
slot (in a video-style pair, where the object lay at the start)."""
from __future__ import annotations

from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from slotnet.errors import UserError
from train.cli import load_train_config
from train.cli import main as train_main
from train.losses import changed_negatives, mask_loss
from train.settings import loss_settings

SIDE = 96


def _video_pair() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """uint8 (1, 3, S, S) frames: the object (white 16 x 16) leaves A and arrives in the slot B; END is 10 brighter
    everywhere (an exposure change) and a 1 px line changes (an edge a camera shake draws)."""
    start = torch.full((1, 3, SIDE, SIDE), 90, dtype=torch.uint8)
    start[..., 10:26, 10:26] = 250  # the object at A
    end = start.clone()
    end[..., 10:26, 10:26] = 90  # A empty
    end[..., 60:76, 60:76] = 250  # the object in the slot B
    end[..., 40, :] = 200  # a thin changed line
    end = (end.int() + 10).clamp(0, 255).to(torch.uint8)
    mask = torch.zeros(1, SIDE, SIDE, dtype=torch.bool)
    mask[:, 60:76, 60:76] = True
    return start, end, mask


def test_the_place_the_object_left_is_the_only_changed_negative() -> None:
    start, end, mask = _video_pair()
    negatives = changed_negatives(start, end, mask)[0]
    place = torch.zeros(SIDE, SIDE, dtype=torch.bool)
    place[10:26, 10:26] = True
    assert torch.equal(negatives, place)  # not the slot, not the line, not the exposure change
    assert not changed_negatives(start, start, mask).any()  # nothing changed: no negatives


def test_the_weight_multiplies_the_bce_of_those_pixels_only() -> None:
    start, end, mask = _video_pair()
    negatives = changed_negatives(start, end, mask)
    logits = torch.zeros(1, 1, SIDE // 4, SIDE // 4)  # p = 0.5 everywhere: BCE log 2 on every pixel
    logits[..., 2:7, 2:7] = 3.0  # and the prediction marks the place the object left
    kwargs = dict(image_size=SIDE, resolution="input")
    plain = mask_loss(logits, mask, **kwargs)
    assert torch.equal(mask_loss(logits, mask, negatives=negatives, negative_weight=0.0, **kwargs)["bce"], plain["bce"])
    weighted = mask_loss(logits, mask, negatives=negatives, negative_weight=4.0, **kwargs)
    up = F.interpolate(logits, size=(SIDE, SIDE), mode="bilinear", align_corners=False)
    per_pixel = F.binary_cross_entropy_with_logits(up, mask.float().unsqueeze(1), reduction="none")[0, 0]
    expected = (per_pixel.sum() + 4.0 * per_pixel[negatives[0]].sum()) / per_pixel.numel()
    assert float(weighted["bce"]) == pytest.approx(float(expected), rel=1e-5)
    assert float(weighted["bce"]) > float(plain["bce"]) and torch.equal(weighted["dice"], plain["dice"])
    low = mask_loss(logits, mask, resolution="low", image_size=SIDE, negatives=negatives, negative_weight=4.0)
    assert float(low["bce"]) > float(mask_loss(logits, mask, resolution="low", image_size=SIDE)["bce"])


def test_the_loop_passes_the_batch_frames_when_the_weight_is_set(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from accelerate.state import AcceleratorState, GradientState

    from train import loop
    from train.setup import setup_run
    from train.testing import write_toy_dataset

    data = write_toy_dataset(tmp_path / "d", splits=("train",), per_shard=4, size=64)
    seen: list[tuple[int, ...]] = []

    def every_pixel_but_the_slot(start: torch.Tensor, end: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        seen.append(tuple(start.shape))
        assert start.dtype == end.dtype == torch.uint8 and mask.shape == start.shape[:1] + start.shape[2:]
        return ~mask

    monkeypatch.setattr(loop, "changed_negatives", every_pixel_but_the_slot)
    bce = {}
    for weight in (0.0, 3.0):
        AcceleratorState._reset_state(reset_partial_state=True)
        GradientState._reset_state()
        run = setup_run(load_train_config(None, [
            f"data.train={data}", "data.val=null", f"output_dir={tmp_path / str(weight)}", "train.log_with=none",
            "model.image_size=64", "train.batch_size=2", "data.num_workers=0", "data.shuffle_buffer=4",
            "data.shuffle_initial=2", f"loss.change_negative_weight={weight}"]))
        bce[weight] = loop.train_step(run).losses["bce"]
        run.accelerator.end_training()
    AcceleratorState._reset_state(reset_partial_state=True)
    GradientState._reset_state()
    assert seen == [(2, 3, 64, 64)]  # called for the weighted run only, on the batch's letterboxed frames
    assert bce[3.0] > 2.0 * bce[0.0]  # nearly every pixel is a negative weighed 1 + 3


def test_a_negative_weight_below_zero_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(UserError, match="loss.change_negative_weight"):
        loss_settings(load_train_config(None, ["loss.change_negative_weight=-1"]))
    assert loss_settings(load_train_config(None, [])).change_negative_weight == 0.0
    assert train_main(["slotnet", f"data.train={tmp_path}", "loss.change_negative_weight=-1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "loss.change_negative_weight" in err


def test_the_ramp_raises_the_weight_linearly_from_zero() -> None:
    ramped = loss_settings(load_train_config(None, ["loss.change_negative_weight=6",
                                                    "loss.change_negative_ramp_steps=300"]))
    assert [ramped.negative_weight_at(step) for step in (1, 150, 300, 301, 2400)] == [0.02, 3.0, 6.0, 6.0, 6.0]
    flat = loss_settings(load_train_config(None, ["loss.change_negative_weight=6"]))
    assert flat.change_negative_ramp_steps == 0 and flat.negative_weight_at(1) == 6.0  # no ramp: full weight at once
    with pytest.raises(UserError, match="loss.change_negative_ramp_steps"):
        loss_settings(load_train_config(None, ["loss.change_negative_ramp_steps=-1"]))


def test_the_loop_uses_the_ramped_weight_of_the_step(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from accelerate.state import AcceleratorState, GradientState

    from train import loop
    from train.setup import setup_run
    from train.testing import write_toy_dataset

    data = write_toy_dataset(tmp_path / "d", splits=("train",), per_shard=4, size=64)
    weights: list[float] = []
    plain_loss = loop.mask_loss

    def recording_loss(*args: object, negative_weight: float = 0.0, **kwargs: object) -> dict[str, torch.Tensor]:
        weights.append(negative_weight)
        return plain_loss(*args, negative_weight=negative_weight, **kwargs)

    monkeypatch.setattr(loop, "mask_loss", recording_loss)
    AcceleratorState._reset_state(reset_partial_state=True)
    GradientState._reset_state()
    run = setup_run(load_train_config(None, [
        f"data.train={data}", "data.val=null", f"output_dir={tmp_path / 'r'}", "train.log_with=none",
        "model.image_size=64", "train.batch_size=2", "data.num_workers=0", "data.shuffle_buffer=4",
        "data.shuffle_initial=2", "loss.change_negative_weight=4", "loss.change_negative_ramp_steps=4"]))
    for _ in range(5):
        loop.train_step(run)
    run.accelerator.end_training()
    AcceleratorState._reset_state(reset_partial_state=True)
    GradientState._reset_state()
    assert weights == [1.0, 2.0, 3.0, 4.0, 4.0]
