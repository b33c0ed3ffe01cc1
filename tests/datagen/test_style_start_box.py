"""The box outside which START == END, kept through the style steps (composite, clutter, the video
style) so the scene light is put on START only inside it: it covers every pixel that differs, and
lighting through it gives the frames lighting them whole gives."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from datagen.canvas import camera, differing_box, light_frame, style
from datagen.pipeline import build
from slotnet.config import load_config
from tests.helpers.paths import DATAGEN_DEFAULTS

FAST = ["source.backend=procedural", "removal.backend=oracle", "prompts.backend=template", "outpaint.backend=procedural",
        "canvas.size=192", "seed=0", "num_sources=3", "per_slot=3"]


@pytest.mark.parametrize("styles", [
    ["canvas.video_fraction=1.0", "canvas.clutter_copies=[1,2]", "canvas.clutter_placements=[1,1]"],
    ["canvas.video_fraction=1.0", "canvas.video_where={table: 0.0, placement: 0.0, other_slot: 1.0, frame_edge: 0.0}"],
    ["canvas.video_fraction=1.0", "canvas.video_where={table: 0.0, placement: 0.5, other_slot: 0.0, frame_edge: 0.5}"],
    ["canvas.video_fraction=0.0", "canvas.defocus_prob=1.0"],
], ids=["clutter-and-video", "other-slot", "placement-and-frame-edge", "removal-defocus"])
def test_the_tracked_box_covers_every_differing_pixel_and_lights_as_whole_frames(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, styles: list[str]) -> None:
    seen: list[tuple[Any, Any]] = []

    def checked(start: np.ndarray, end: np.ndarray, gain: Any, glare: Any, sigma: float, box: Any) -> Any:
        actual = differing_box(start, end)
        seen.append((box, actual))
        if actual is not None:
            assert box is not None and box[0] <= actual[0] and box[1] <= actual[1] and box[2] >= actual[2] and box[3] >= actual[3]
        lit_start, lit_end = camera.light_pair(start, end, gain, glare, sigma, box)
        factor = camera.defocus_factor(sigma, end.shape)
        np.testing.assert_array_equal(lit_start, light_frame(start, gain, glare, sigma, factor))
        np.testing.assert_array_equal(lit_end, light_frame(end, gain, glare, sigma, factor))
        return lit_start, lit_end

    monkeypatch.setattr(style, "light_pair", checked)
    cfg = load_config(DATAGEN_DEFAULTS, None, [*FAST, *styles])
    result = build(cfg, ["egg in egg carton"], tmp_path / "out", log=lambda m: None, progress=False)
    assert result.written >= 6 and len(seen) == result.written
    assert sum(actual is not None for _, actual in seen) >= len(seen) // 2  # the frames did differ
