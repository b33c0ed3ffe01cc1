"""Pipeline stages on the disc build: removal and outpaint batches, a tall object's START, the template
prompt, rank claims, optional backend methods found by protocol, and the choice of slots per source."""
from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

from datagen.outpaint import OUTPAINT
from datagen.pipeline.workers import choose_slots
from datagen.sources import SOURCES
from datagen.stage_types import ObjectCentricImage, SlotAnnotation
from slotnet.errors import UserError
from slotnet.triplets import decode_triplet
from tests.helpers.disc_build import (
    TASK,
    DiscSource,
    FlatOutpaint,
    folder_bytes,
    make_cfg,
    register_backend,
    run_build,
    samples,
)

pytestmark = pytest.mark.usefixtures("disc_backends")


def test_outpaint_batches_follow_batch_size_and_do_not_change_the_samples(tmp_path: Path) -> None:
    FlatOutpaint.BATCHES = []
    run_build(tmp_path / "one", "per_slot=3", "num_sources=2")
    assert FlatOutpaint.BATCHES == []  # batch_size 1: plain outpaint() calls
    run_build(tmp_path / "two", "per_slot=3", "num_sources=2", "outpaint.batch_size=2")
    # 2 sources x 2 filled slots x 3 augmentations: groups of 2 + 1 (a group of one calls outpaint())
    assert FlatOutpaint.BATCHES == [2, 2, 2, 2]
    one = {k: v for k, v in ((s["__key__"], s) for s in samples(tmp_path / "one"))}
    two = {k: v for k, v in ((s["__key__"], s) for s in samples(tmp_path / "two"))}
    assert one == two


def test_template_prompt_uses_the_task_names_and_is_seeded() -> None:
    from datagen.prompts.template import TemplatePrompts

    gen = TemplatePrompts(make_cfg())
    a, b, c = gen.generate(TASK, 1), gen.generate(TASK, 1), gen.generate(TASK, 2)
    assert list(a.prompt) == ["top", "bottom", "style", "objects", "background"]
    assert a.prompt["top"] == "egg" and a.prompt["bottom"] == "egg carton"
    assert "egg" in a.prompt["objects"] and "egg carton" in a.prompt["objects"]
    assert a.prompt == b.prompt and a.prompt != c.prompt
    assert gen.generate("cup on saucer", 1).prompt["bottom"] == "saucer"


class StickOutSource(DiscSource):
    """Slot 0's object is tall: in END it also covers a bar above the tray (outside the tray's alpha).
    Its START (object removed) has the tray's alpha only, so the bar must become background."""

    name: ClassVar[str] = "stickout"
    BAR = (slice(0, 8), slice(24, 36))  # rows, cols of the part above the tray

    def load(self, task: str, source_id: str, seed: int) -> ObjectCentricImage:
        image = super().load(task, source_id, seed)
        end = image.end_image.copy()
        end[self.BAR] = (255, 0, 0)
        alpha = image.foreground_alpha.copy()
        alpha[self.BAR] = 1.0
        slots = []
        for slot in image.slots:
            start = slot.start_image.copy()
            if slot.slot_id == 0:
                start_alpha = image.foreground_alpha.copy()  # the bar is gone with the object
            else:
                start[self.BAR] = (255, 0, 0)  # another slot emptied: the tall object stays
                start_alpha = None
            slots.append(SlotAnnotation(slot.slot_id, slot.slot_mask, slot.object_mask, start, "egg", start_alpha))
        return ObjectCentricImage(source_id, task, end, alpha, slots, image.params)


class PastingOutpaint(FlatOutpaint):
    """Like the SDXL outpainter: returns the background with the kept foreground pasted back."""

    name: ClassVar[str] = "pasting"

    def outpaint(self, canvas_end: np.ndarray, canvas_alpha: np.ndarray, prompt: dict, seed: int) -> tuple[np.ndarray, dict]:
        background, info = super().outpaint(canvas_end, canvas_alpha, prompt, seed)
        a = canvas_alpha[..., None]
        return (background * (1 - a) + canvas_end * a).round().astype(np.uint8), info


def test_an_object_sticking_out_is_background_in_start_with_a_full_image_outpainter(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from datagen.pipeline import compose

    register_backend(monkeypatch, SOURCES, "stickout", StickOutSource)
    register_backend(monkeypatch, OUTPAINT, "pasting", PastingOutpaint)
    captured = []

    def capture(key: str, start: np.ndarray, end: np.ndarray, slot_mask: np.ndarray, object_mask: np.ndarray, meta: dict,
                jpeg_quality: int = 95, **encoded: bytes | None) -> dict[str, Any]:
        captured.append((meta["slot_id"], start, end))
        return {"__key__": key, "start.jpg": b"s", "end.jpg": b"e", "mask.png": b"m", "objmask.png": b"o", "json": b"{}"}

    monkeypatch.setattr(compose, "encode_triplet", capture)
    run_build(tmp_path / "out", "num_sources=2", "source.backend=stickout", "outpaint.backend=pasting",
              "canvas.rotation_deg=0")

    def red(image: np.ndarray) -> np.ndarray:
        return (image[..., 0] > 200) & (image[..., 1] < 60) & (image[..., 2] < 60)

    assert {slot_id for slot_id, _, _ in captured} == {0, 2}
    for slot_id, start, end in captured:
        assert red(end).sum() > 4  # the tall object is in every END
        if slot_id == 0:
            assert red(start).sum() == 0  # removed with its object: background, no ghost
        else:
            assert red(start).sum() == red(end).sum()


def test_removal_batches_follow_batch_size_and_do_not_change_the_samples(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from datagen.removal import REMOVAL
    from datagen.removal.opencv import OpenCVRemoval

    class BatchedOpenCV(OpenCVRemoval):
        name: ClassVar[str] = "batched"
        BATCHES: ClassVar[list[int]] = []

        def remove_batch(self, units: list) -> list:
            BatchedOpenCV.BATCHES.append(len(units))
            return [self.remove(*unit) for unit in units]

    register_backend(monkeypatch, REMOVAL, "batched", BatchedOpenCV)
    run_build(tmp_path / "one", "num_sources=2", "removal.backend=batched")
    assert BatchedOpenCV.BATCHES == []  # batch_size 1: plain remove() calls
    run_build(tmp_path / "two", "num_sources=2", "removal.backend=batched", "removal.batch_size=4")
    assert BatchedOpenCV.BATCHES == [2, 2]  # both filled slots of each source in one call
    one = {s["__key__"]: s for s in samples(tmp_path / "one")}
    two = {s["__key__"]: s for s in samples(tmp_path / "two")}
    assert one == two and len(one) == 8


def test_a_rank_other_than_0_waits_for_the_claim_of_rank_0_at_most_ranks_timeout_s(tmp_path: Path) -> None:
    import time

    t0 = time.monotonic()
    with pytest.raises(UserError, match=r"rank 1: rank 0 did not claim .* within 1 s"):
        run_build(tmp_path / "out", "ranks.timeout_s=1", rank_world=(1, 2))
    assert time.monotonic() - t0 < 30


def test_optional_backend_methods_are_found_by_their_protocols() -> None:
    from datagen.outpaint.procedural import ProceduralOutpaint
    from datagen.removal.opencv import OpenCVRemoval
    from datagen.stage_types import BackgroundPainter, BatchOutpainter, BatchRemoval

    flat = FlatOutpaint(None)
    assert isinstance(flat, BatchOutpainter) and not isinstance(flat, BackgroundPainter)
    painter = ProceduralOutpaint(make_cfg())
    assert isinstance(painter, BackgroundPainter)
    assert not isinstance(OpenCVRemoval(make_cfg()), BatchRemoval)


def test_slots_per_source_keeps_a_seeded_subset_of_each_sources_slots(tmp_path: Path) -> None:
    run_build(tmp_path / "all")
    full = [decode_triplet(s).meta for s in samples(tmp_path / "all")]
    run_build(tmp_path / "one", "slots_per_source=1")
    one = [decode_triplet(s).meta for s in samples(tmp_path / "one")]
    per_source: dict[str, set[int]] = {}
    for meta in one:
        per_source.setdefault(meta["source_id"], set()).add(meta["slot_id"])
    assert len(one) == len(full) // 2 and all(len(ids) == 1 for ids in per_source.values())
    chosen = {sid: next(iter(ids)) for sid, ids in per_source.items()}
    assert len(set(chosen.values())) > 1  # a choice per source, not always the first slot
    # the kept triplets are byte for byte those of the full build (the choice changes nothing else)
    by_key = {s["__key__"]: s for s in samples(tmp_path / "all")}
    assert all(by_key[s["__key__"]] == s for s in samples(tmp_path / "one"))
    run_build(tmp_path / "again", "slots_per_source=1")
    assert folder_bytes(tmp_path / "one") == folder_bytes(tmp_path / "again")
    assert choose_slots([1, 2, 3], None, 0) == [1, 2, 3] and choose_slots([1, 2, 3], 5, 0) == [1, 2, 3]
