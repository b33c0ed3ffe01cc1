"""Procedural outpainting: foreground kept bit for bit, prompt-driven, deterministic, clear of the object."""
from __future__ import annotations

import json

import numpy as np
import pytest

from datagen.outpaint import OUTPAINT
from datagen.outpaint.procedural import ProceduralOutpaint

S = 128


def _canvas() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    canvas = rng.integers(0, 256, (S, S, 3), dtype=np.uint8)
    alpha = np.zeros((S, S), np.float32)
    alpha[40:80, 50:90] = 1.0
    alpha[38:40, 50:90] = 0.5  # a soft edge
    return canvas, alpha


PROMPT = {"top": "egg", "bottom": "egg carton", "style": "photorealistic, warm, evening",
          "objects": "A white egg.", "background": "A kitchen with a marble kitchen island, a coffee mug and a few books."}


def test_foreground_kept_exactly_background_elsewhere() -> None:
    backend = OUTPAINT.create("procedural", {})
    canvas, alpha = _canvas()
    out, info = backend.outpaint(canvas, alpha, PROMPT, seed=3)
    assert out.shape == (S, S, 3) and out.dtype == np.uint8
    opaque = alpha == 1.0
    assert np.array_equal(out[opaque], canvas[opaque])
    background, _ = backend.background(S, alpha, PROMPT, seed=3)
    clear = alpha == 0.0
    assert np.array_equal(out[clear], background[clear])
    # half alpha: the mean of foreground and background (+-1 for rounding)
    half = alpha == 0.5
    expected = (canvas[half].astype(np.float32) + background[half]) / 2
    assert np.abs(out[half] - expected).max() <= 1.0
    assert info["backend"] == "procedural" and info["surface"] == "marble"
    json.dumps(info)  # recorded in every sample's metadata
    assert {"cup", "book"} <= set(info["distractors"]) or len(info["distractors"]) < 2


def test_deterministic_and_seed_dependent() -> None:
    backend = ProceduralOutpaint({})
    canvas, alpha = _canvas()
    a, _ = backend.outpaint(canvas, alpha, PROMPT, seed=7)
    b, _ = backend.outpaint(canvas, alpha, PROMPT, seed=7)
    c, _ = backend.outpaint(canvas, alpha, PROMPT, seed=8)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


@pytest.mark.parametrize("text, surface", [
    ("a warm wooden table", "wood"), ("a checkered tablecloth", "checkered"), ("a grey stone countertop", "stone"),
    ("a plain white countertop", "plain"), ("a linen cloth", "cloth"),
])
def test_surface_follows_the_prompt(text: str, surface: str) -> None:
    params = ProceduralOutpaint({}).scene_params(S, None, {"background": text, "style": ""}, seed=1)
    assert params["surface"] == surface


def test_distractors_keep_clear_of_the_object_unless_drawn_near() -> None:
    alpha = np.zeros((S, S), np.float32)
    alpha[32:96, 32:96] = 1.0
    for near, backend in ((0.0, ProceduralOutpaint({"outpaint": {"clutter_near": 0.0}})), (0.5, ProceduralOutpaint({}))):
        close = 0
        for seed in range(10):
            params = backend.scene_params(S, alpha, PROMPT, seed)
            for d in params["distractors"]:
                # distance from the distractor's centre to the object's box exceeds its radius
                dx = max(32 / S - d["x"], 0.0, d["x"] - 96 / S)
                dy = max(32 / S - d["y"], 0.0, d["y"] - 96 / S)
                if d["near"]:
                    close += np.hypot(dx, dy) <= d["r"]
                else:
                    assert np.hypot(dx, dy) > d["r"]
        assert (close > 0) == (near > 0)  # clutter_near lets some come right up to (under) the object


def test_the_room_light_falls_on_the_distractors_too(monkeypatch: pytest.MonkeyPatch) -> None:
    """The background's brightness halved: every pixel, the distractors' included, is halved (the
    light is applied after they are drawn, in one pass to grey levels)."""
    backend = ProceduralOutpaint({})
    _, alpha = _canvas()
    params = backend.scene_params(S, alpha, PROMPT, 3)
    assert params["distractors"], "the prompt names a mug and books: the scene has distractors"
    original = ProceduralOutpaint.scene_params

    def dimmed(self: ProceduralOutpaint, *args: object, **kwargs: object) -> dict:
        out = original(self, *args, **kwargs)  # type: ignore[arg-type]
        return dict(out, brightness=out["brightness"] * 0.5)

    bright, _ = backend.background(S, alpha, PROMPT, 3)
    monkeypatch.setattr(ProceduralOutpaint, "scene_params", dimmed)
    dim, _ = backend.background(S, alpha, PROMPT, 3)
    lit = bright < 250  # not saturated before
    assert np.abs(dim[lit].astype(float) - bright[lit] / 2).max() <= 1.5
