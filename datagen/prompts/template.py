"""Template prompts: the paper's scene dict {top, bottom, style, objects, background} from seeded
choices of word lists and the task's pick / placement names. No weights, runs anywhere."""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from datagen.stage_types import PROMPT_KEYS, PromptResult

STYLES = ("high-quality and photorealistic", "photorealistic", "natural, candid photo", "clean product-photo look")
ERAS = ("2020s", "modern", "contemporary", "mid-century modern", "Scandinavian", "rustic")
LIGHTS = ("bright", "bright and luminous", "soft and cozy", "warm", "cool daylight", "dim evening")
TIMES = ("morning", "noon", "afternoon", "evening")
VIEWS = ("45-degree look-down view", "top-down view", "eye-level shot", "30-degree look-down view")
TEXTURES = ("smooth", "glossy", "matte", "textured", "ribbed", "slightly worn")
MATERIALS = ("plastic", "wooden", "ceramic", "stainless steel", "cardboard", "glass", "silicone")
COLOURS = ("white", "black", "red", "blue", "green", "beige", "brown", "grey", "yellow", "pastel pink")
ROOMS = ("kitchen", "living room", "home office", "dining room", "workshop", "bathroom", "cafe")
SURFACES = (
    "a plain white countertop", "a warm wooden table", "a grey stone countertop", "a light oak desk",
    "a marble kitchen island", "a dark walnut table", "a checkered tablecloth", "a concrete workbench",
)
SUPPLIES = (
    "a glass jar of jam", "a stack of plates", "a coffee mug", "a notebook", "a fruit bowl", "a toaster",
    "a vase with flowers", "a few books", "a kitchen towel", "a water bottle", "a potted plant", "a stapler",
)
WALLS = ("soft, creamy white walls", "neutral-colored walls", "light grey walls", "a window with natural light", "tiled walls")


def _task_names(task: str) -> tuple[str, str]:
    """(pick, placement) of a task from the registry; falls back to splitting "X in/on Y"."""
    try:
        from datagen.tasks import get_task

        spec = get_task(task)
        return spec.pick, spec.placement
    except Exception:  # unknown tasks still get a sensible prompt
        for sep in (" in ", " on ", " into "):
            if sep in task:
                pick, placement = task.split(sep, 1)
                return pick.strip(), placement.strip()
        return task, "container"


class TemplatePrompts:
    """Seeded word-list prompts. Same (task, seed) -> same dict."""

    name: ClassVar[str] = "template"
    priority: ClassVar[int] = 10
    auto: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return True, "word lists, no weights"

    def __init__(self, cfg: Any) -> None:
        self.cfg = cfg

    def generate(self, task: str, seed: int) -> PromptResult:
        rng = np.random.default_rng(seed)

        def pick_one(options: Sequence[str]) -> str:
            return str(options[int(rng.integers(len(options)))])

        pick, placement = _task_names(task)
        style = ", ".join([pick_one(STYLES), pick_one(ERAS), pick_one(LIGHTS), pick_one(TIMES), pick_one(VIEWS)])
        objects = (
            f"A {pick_one(TEXTURES)} {pick_one(COLOURS)} {pick}, placed in a {pick_one(MATERIALS)} {placement} "
            f"with a {pick_one(TEXTURES)} surface."
        )
        supplies = rng.choice(len(SUPPLIES), size=2, replace=False)
        background = (
            f"A realistic, everyday {pick_one(ROOMS)} scene with {pick_one(SURFACES)}, "
            f"{SUPPLIES[int(supplies[0])]} and {SUPPLIES[int(supplies[1])]} around, and {pick_one(WALLS)}."
        )
        prompt = {"top": pick, "bottom": placement, "style": style, "objects": objects, "background": background}
        assert tuple(prompt) == PROMPT_KEYS
        return PromptResult(prompt, {"backend": self.name, "model": None})


BACKEND = TemplatePrompts
