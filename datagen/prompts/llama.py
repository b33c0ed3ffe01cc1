"""prompts ``llama``: the paper's Llama scene prompts with transformers text generation.

The chat model (``prompts.model``: a local folder or a cached hub id, e.g.
meta-llama/Llama-3.1-8B-Instruct) is asked, through its chat template, for ONE JSON object with
exactly the keys ``top, bottom, style, objects, background`` (a paper example is in the prompt).
The reply is parsed and validated; a bad reply is retried with a new seed (derived from the
unit's seed and the attempt number), and after ``prompts.max_attempts`` failures the ``template``
backend answers. ``PromptResult.info`` records which happened::

    {"backend": "llama", "model": ..., "attempts": 2, "fallback": None | "template", "errors": [...]}

The pipeline caches one result per (task, model, seed, granularity unit, variant), so an LLM call
is made per source image x ``prompts.variants``, not per augmentation.
"""
from __future__ import annotations

import json
from typing import Any, ClassVar

from datagen import hf
from datagen.stage_types import PROMPT_KEYS, PromptResult
from slotnet import hub
from slotnet.config import Config
from slotnet.errors import UserError
from slotnet.seeding import derive_seed

MAX_FIELD_CHARS = 600

SYSTEM_PROMPT = (
    "You write scene descriptions for generating photos of everyday objects. "
    "Answer with ONE JSON object and nothing else. It has exactly the keys "
    '"top", "bottom", "style", "objects", "background", each a string.'
)
EXAMPLE_TASK = "mug on coaster"
EXAMPLE_REPLY = json.dumps({
    "top": "mug",
    "bottom": "coaster",
    "style": "High-quality and photorealistic, 2020s, modern, bright, morning time, 45-degree look-down view",
    "objects": "A ceramic mug with a textured, matte finish and a wooden coaster with a natural, rustic wood grain",
    "background": "A realistic kitchen table with a few daily supplies around, such as a jar of coffee beans and a "
                  "sugar bowl, with light, neutral-colored walls",
})


class PromptParseError(ValueError):
    """The model's reply is not a valid scene dict (the message says why, for info["errors"])."""


def _json_objects(text: str) -> list[Any]:
    """Every JSON value that starts at a ``{`` in ``text``, in order (models like to add chatter)."""
    decoder = json.JSONDecoder()
    found = []
    pos = text.find("{")
    while pos != -1:
        try:
            value, _ = decoder.raw_decode(text, pos)
            found.append(value)
        except json.JSONDecodeError:
            pass
        pos = text.find("{", pos + 1)
    return found


def parse_scene(text: str) -> dict[str, str]:
    """The first JSON object in ``text`` with exactly the keys of PROMPT_KEYS, values non-empty strings.

    A list of strings is accepted for a value and joined with ", " (models do that for "objects").
    Raises :class:`PromptParseError` with the reason otherwise.
    """
    candidates = [v for v in _json_objects(text) if isinstance(v, dict)]
    if not candidates:
        raise PromptParseError("no JSON object in the reply")
    reasons = []
    for value in candidates:
        keys = set(value)
        if keys != set(PROMPT_KEYS):
            missing, extra = sorted(set(PROMPT_KEYS) - keys), sorted(keys - set(PROMPT_KEYS))
            reasons.append(f"keys: missing {missing}, unexpected {extra}")
            continue
        scene: dict[str, str] = {}
        for key in PROMPT_KEYS:
            field = value[key]
            if isinstance(field, list) and all(isinstance(v, str) for v in field):
                field = ", ".join(field)
            if not isinstance(field, str) or not field.strip():
                reasons.append(f"{key} must be a non-empty string")
                break
            scene[key] = " ".join(field.split())[:MAX_FIELD_CHARS]
        else:
            return scene
    raise PromptParseError("; ".join(reasons))


def chat_messages(task: str) -> list[dict[str, str]]:
    """System prompt, one worked example (the paper's), then the task."""
    ask = ("Task: {}. Describe the pick object (top), the placement object (bottom), a photo style, the objects' looks "
           "and a realistic everyday background.")
    return [
        {"role": "system", "content": SYSTEM_PROMPT},
        {"role": "user", "content": ask.format(EXAMPLE_TASK)},
        {"role": "assistant", "content": EXAMPLE_REPLY},
        {"role": "user", "content": ask.format(task)},
    ]


def load_causal_lm(path: str, dtype: Any, device: str) -> tuple[Any, Any]:
    """(tokenizer, model) from a local folder, once per process."""

    def load() -> tuple[Any, Any]:
        from transformers import AutoModelForCausalLM, AutoTokenizer

        hf.quiet_diffusers()
        try:
            tokenizer = AutoTokenizer.from_pretrained(path, local_files_only=True)
            model = AutoModelForCausalLM.from_pretrained(path, dtype=dtype, local_files_only=True)
        except (OSError, ValueError) as err:
            raise UserError(f"prompts.model={path}: not a transformers causal-LM folder ({str(err).splitlines()[0]})") from None
        if not getattr(tokenizer, "chat_template", None):
            raise UserError(f"prompts.model={path}: the tokenizer has no chat template (use an instruct/chat model)")
        return tokenizer, model.to(device).eval()

    return hf.cached_load(("causal_lm", path, str(dtype), device), load)


class LlamaPrompts:
    """Chat-model scene prompts with validation, retries and the template as the last resort."""

    name: ClassVar[str] = "llama"
    priority: ClassVar[int] = 100
    auto: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Config, context: dict) -> tuple[bool, str]:
        missing = hf.missing_packages("transformers")
        return (False, missing) if missing else hub.check_refs({"prompts.model": cfg.prompts.model}, context)

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        pc = cfg.prompts
        if int(pc.max_attempts) < 1:
            raise UserError(f"prompts.max_attempts must be >= 1, got {pc.max_attempts}")
        self.device = hf.select_device(pc.device)
        self.dtype = hf.select_dtype(pc.dtype, self.device)
        self.model_path = hub.resolve(pc.model, "prompts.model")
        self.tokenizer, self.model = load_causal_lm(self.model_path, self.dtype, self.device)
        self._template: Any = None

    def reply(self, task: str, seed: int) -> str:
        """One generation for ``task``: the decoded new tokens (sampling seeded by ``seed``)."""
        import torch

        text = self.tokenizer.apply_chat_template(chat_messages(task), tokenize=False, add_generation_prompt=True)
        inputs = self.tokenizer(text, return_tensors="pt", add_special_tokens=False).to(self.device)
        temperature = float(self.cfg.prompts.temperature)
        pad_token_id = self.tokenizer.eos_token_id if self.tokenizer.pad_token_id is None else self.tokenizer.pad_token_id
        gen_kwargs: dict[str, Any] = {
            "max_new_tokens": int(self.cfg.prompts.max_new_tokens), "min_new_tokens": int(self.cfg.prompts.min_new_tokens),
            "do_sample": temperature > 0, "pad_token_id": pad_token_id,
        }
        if temperature > 0:
            gen_kwargs.update(temperature=temperature, top_p=0.95, top_k=0)
        devices = [torch.device(self.device)] if self.device.startswith("cuda") else []
        # sampling uses the global RNG: fork it so one unit's seed never leaks into (or from) others
        with torch.random.fork_rng(devices=devices), torch.inference_mode():
            torch.manual_seed(seed)
            if devices:
                torch.cuda.manual_seed(seed)
            output = self.model.generate(**inputs, **gen_kwargs)
        new_tokens = output[0, inputs["input_ids"].shape[1]:]
        return self.tokenizer.decode(new_tokens, skip_special_tokens=True)

    def generate(self, task: str, seed: int) -> PromptResult:
        errors: list[str] = []
        attempts = int(self.cfg.prompts.max_attempts)
        base = {"backend": self.name, "model": self.cfg.prompts.model, "model_path": self.model_path}
        for attempt in range(attempts):
            attempt_seed = seed if attempt == 0 else derive_seed(seed, "prompt_retry", attempt)
            reply = self.reply(task, attempt_seed)
            try:
                scene = parse_scene(reply)
            except PromptParseError as err:
                errors.append(f"attempt {attempt + 1}: {err}")
                continue
            return PromptResult(scene, {**base, "attempts": attempt + 1, "fallback": None, "errors": errors})
        if self._template is None:
            from datagen.prompts import PROMPTS

            self._template = PROMPTS.create("template", self.cfg)
        fallback = self._template.generate(task, seed)
        info = {**base, "attempts": attempts, "fallback": "template", "errors": errors, "template": fallback.info}
        return PromptResult(fallback.prompt, info)


BACKEND = LlamaPrompts
