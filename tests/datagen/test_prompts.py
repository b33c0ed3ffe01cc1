"""prompts ``llama``: parse/validate, retries with new seeds, template fallback, on tiny Llamas (no mocks)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from datagen.prompts.llama import LlamaPrompts, PromptParseError, chat_messages, parse_scene
from datagen.stage_types import PROMPT_KEYS
from tests.helpers.configs import datagen_config
from tests.helpers.tiny_models import BAD_SCENE, GOOD_SCENE

pytestmark = pytest.mark.usefixtures("torch_one_thread")


def test_parse_scene_accepts_chatter_and_lists() -> None:
    scene = dict(GOOD_SCENE, objects=["a mug", "a coaster"])
    text = f"Sure! Here it is:\n```json\n{json.dumps(scene)}\n``` hope it helps {{not json}}"
    parsed = parse_scene(text)
    assert list(parsed) == list(PROMPT_KEYS) and parsed["objects"] == "a mug, a coaster"
    assert parsed["style"] == "photo, morning light"
    # the first VALID object wins, after an invalid one
    assert parse_scene(json.dumps(BAD_SCENE) + " " + json.dumps(GOOD_SCENE)) == GOOD_SCENE


@pytest.mark.parametrize("text, reason", [
    ("no braces at all", "no JSON object"),
    (json.dumps(BAD_SCENE), "missing ['background', 'bottom', 'objects', 'style']"),
    (json.dumps(dict(GOOD_SCENE, extra="x")), "unexpected ['extra']"),
    (json.dumps(dict(GOOD_SCENE, style="  ")), "style must be a non-empty string"),
    (json.dumps(dict(GOOD_SCENE, top=3)), "top must be a non-empty string"),
    ('{"top": "mug", "bottom": ', "no JSON object"),
])
def test_parse_scene_rejects(text: str, reason: str) -> None:
    with pytest.raises(PromptParseError, match=reason.replace("[", r"\[").replace("]", r"\]")):
        parse_scene(text)


def test_random_weights_fall_back_to_template(tiny_models: dict[str, Path]) -> None:
    cfg = datagen_config(f"prompts.model={tiny_models['llama']}", "prompts.min_new_tokens=6", "prompts.max_new_tokens=12",
                   "prompts.max_attempts=2")
    backend = LlamaPrompts(cfg)
    result = backend.generate("mug on coaster", seed=4)
    assert result.info["fallback"] == "template" and result.info["attempts"] == 2 and len(result.info["errors"]) == 2
    from datagen.prompts.template import TemplatePrompts

    assert result.prompt == TemplatePrompts(cfg).generate("mug on coaster", 4).prompt
    assert result.info["model_path"] == str(Path(tiny_models["llama"]).resolve())
    # the chat template really ran: the reply is new tokens only, and differs between seeds
    assert backend.reply("mug on coaster", 1) == backend.reply("mug on coaster", 1)
    assert backend.reply("mug on coaster", 1) != backend.reply("mug on coaster", 2)


def test_controlled_model_success_and_retry(forced_llama: Path) -> None:
    backend = LlamaPrompts(datagen_config(f"prompts.model={forced_llama}", "prompts.max_attempts=3"))
    assert backend.reply("mug on coaster", 0) in (json.dumps(BAD_SCENE), json.dumps(GOOD_SCENE))
    attempts = []
    for seed in range(12):
        result = backend.generate("mug on coaster", seed)
        if result.info["fallback"] is None:
            assert result.prompt == GOOD_SCENE
            assert len(result.info["errors"]) == result.info["attempts"] - 1
        else:
            assert result.info["attempts"] == 3 and result.info["fallback"] == "template"
        attempts.append(result.info["attempts"])
        assert backend.generate("mug on coaster", seed).info == result.info  # same seed, same story
    assert 1 in attempts and any(a >= 2 for a in attempts)  # first-try successes AND retries that succeeded


def test_available_and_messages(tiny_models: dict[str, Path]) -> None:
    assert LlamaPrompts.available(datagen_config(), {}) == (False, "prompts.model is not set")
    assert LlamaPrompts.available(datagen_config(f"prompts.model={tiny_models['llama']}"), {})[0]
    messages = chat_messages("egg in egg carton")
    assert [m["role"] for m in messages] == ["system", "user", "assistant", "user"]
    assert "egg in egg carton" in messages[-1]["content"] and set(json.loads(messages[2]["content"])) == set(PROMPT_KEYS)
