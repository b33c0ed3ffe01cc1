"""The model card (``README.md``) of every Slot-Net folder that ``save_pretrained`` writes.

The card is a Hugging Face model card: YAML metadata between ``---`` lines, then Markdown, so
``huggingface_hub.ModelCard.load(folder / "README.md")`` reads it and the hub shows it. The
metadata says where the weights came from (``base_model``: a hub id; ``slotnet.base_model``: any
reference, a local path too), what it was trained on (the training config's ``data`` section and
its sha256; the datagen manifests' config hash and tasks), its validation IoU (also as
``model-index`` results), the license and the intended use.

    model.card = CardFacts(base_model="facebook/sam-vit-base")   # what the next save_pretrained writes
    write_model_card(folder, model.config.to_dict(), model.card.facts())
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Protocol

import yaml

from slotnet.fsutil import atomic_write_text
from slotnet.hub import parse_hub_id

CARD_NAME = "README.md"
LICENSE = "apache-2.0"  # the project's license; SAM's weights are Apache-2.0 too
INTENDED_USE = (
    "Slot-Net predicts the placement slot: given a start image and an end image of a human placing an "
    "object, it segments where the object was put (the SLeRP paper's slot mask). It is meant for research "
    "on object placement from demonstrations and as the first stage of the SLeRP placement system; it is "
    "not a general segmentation model and was not evaluated for safety-critical use."
)


@dataclass(frozen=True)
class CardFacts:
    """What a card says beyond the model config; ``None`` fields are left out (or said to be unknown)."""

    base_model: str | None = None  # the weights it started from (a hub id or a path); None = random init
    data_config: Mapping[str, Any] | None = None  # the training config's data section
    datasets: tuple[Mapping[str, Any], ...] = ()  # per datagen folder: path, config_hash, tasks, triplets
    step: int | None = None  # optimizer steps trained
    val_iou: float | None = None  # validation slot IoU of the best model so far
    val_f1: float | None = None
    val_step: int | None = None  # the step of that validation
    extra: Mapping[str, Any] = field(default_factory=dict)

    def facts(self) -> "CardFacts":
        return self


class CardSource(Protocol):
    """Anything that gives the facts of the next save (a :class:`CardFacts`, or a training run's live view)."""

    def facts(self) -> CardFacts: ...


def config_sha256(config: Mapping[str, Any]) -> str:
    """sha256 of the canonical JSON (sorted keys) of a config section."""
    return hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()


def datagen_datasets(specs: Any) -> tuple[dict[str, Any], ...]:
    """The datagen folders among ``data.train`` entries (a folder, a list): path, config hash, tasks, triplets."""
    found = []
    for spec in specs if isinstance(specs, (list, tuple)) else [specs]:
        manifest = Path(str(spec)) / "manifest.json"
        try:
            data = json.loads(manifest.read_text())
        except (OSError, ValueError):
            continue  # shard globs and lists have no manifest: the data config still names them
        if isinstance(data, dict):
            found.append({"path": str(spec), "config_hash": data.get("config_hash"), "tasks": data.get("tasks"),
                          "triplets": data.get("triplets")})
    return tuple(found)


def card_metadata(config: Mapping[str, Any], facts: CardFacts) -> dict[str, Any]:
    """The YAML metadata of the card (keys the hub knows first, then the ``slotnet`` section)."""
    meta: dict[str, Any] = {"license": LICENSE, "library_name": "slotnet-factory", "pipeline_tag": "image-segmentation",
                            "tags": ["slotnet", "slerp", "sam", "placement", "image-segmentation"]}
    hub_id = parse_hub_id(facts.base_model) if facts.base_model else None
    if hub_id is not None:
        meta["base_model"] = hub_id.repo_id
    own: dict[str, Any] = {
        "base_model": facts.base_model or f"random init (preset {config.get('preset')})",
        "preset": config.get("preset"), "prompt": config.get("prompt"), "image_size": config.get("image_size"),
    }
    if facts.step is not None:
        own["step"] = int(facts.step)
    if facts.data_config is not None:
        own["data"] = {"config": json.loads(json.dumps(facts.data_config, default=str)),
                       "config_sha256": config_sha256(facts.data_config)}
    if facts.datasets:
        own["datasets"] = [dict(d) for d in facts.datasets]
    if facts.val_iou is not None:
        own["validation"] = {"iou": round(float(facts.val_iou), 4), "step": facts.val_step,
                             **({"f1": round(float(facts.val_f1), 4)} if facts.val_f1 is not None else {})}
        meta["model-index"] = [{"name": "slotnet", "results": [{
            "task": {"type": "image-segmentation", "name": "slot segmentation"},
            "dataset": {"type": "slotnet-datagen", "name": "validation split", "split": "val"},
            "metrics": [{"type": "iou", "value": round(float(facts.val_iou), 4), "name": "slot IoU"}],
        }]}]
    own.update(facts.extra)
    meta["slotnet"] = own
    return meta


def card_text(config: Mapping[str, Any], facts: CardFacts) -> str:
    """The whole ``README.md``: metadata, then a short description."""
    meta = card_metadata(config, facts)
    own = meta["slotnet"]
    validation = own.get("validation")
    score = (f"validation slot IoU {validation['iou']:.4f} at step {validation['step']}" if validation
             else "no validation score")
    lines = [
        "---", yaml.safe_dump(meta, sort_keys=False, allow_unicode=True).rstrip(), "---", "",
        "# Slot-Net", "",
        f"A Slot-Net checkpoint (preset {own['preset']}, {own['image_size']} px, prompt `{own['prompt']}`), "
        f"started from {own['base_model']}" + (f", trained {own['step']} steps" if "step" in own else "") + f"; {score}.",
        "", "## Intended use", "", INTENDED_USE, "",
        "## Use", "", "```python", "from slotnet.model import SlotNet", "",
        'model = SlotNet.from_pretrained("THIS_FOLDER_OR_HUB_ID")',
        "prediction = model.predict(start_rgb, end_rgb)   # .mask (H, W) bool, .score", "```", "",
        "The training data (`slotnet.data`, `slotnet.datasets` above) names the training config's data section "
        "with its sha256 and each datagen folder's config hash.", "",
    ]
    return "\n".join(lines)


def write_model_card(folder: str | Path, config: Mapping[str, Any], facts: CardFacts | None = None) -> Path:
    """Write ``folder/README.md`` atomically; return its path."""
    path = Path(folder) / CARD_NAME
    atomic_write_text(path, card_text(config, facts or CardFacts()))
    return path


def with_validation(facts: CardFacts, step: int, best_iou: float | None, best_step: int | None,
                    best_f1: float | None = None) -> CardFacts:
    """``facts`` at ``step``, with the best validation so far (None: not validated yet)."""
    if best_iou is None or best_step is None or best_step < 0:
        return replace(facts, step=step)
    return replace(facts, step=step, val_iou=best_iou, val_step=best_step, val_f1=best_f1)
