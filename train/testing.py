"""Hand-made triplet shards for tests and benchmarks (no datagen needed).

Each toy triplet: a textured start frame, an end frame with a coloured rectangle (the "object")
placed in a rectangular slot, and the slot mask. Written with :func:`slotnet.triplets.encode_triplet`
and ``webdataset.TarWriter``, with a datagen-style ``manifest.json``.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import webdataset as wds

from slotnet.triplets import MANIFEST_NAME, encode_triplet


def toy_triplet(rng: np.random.Generator, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """start, end uint8 (size, size, 3) and slot mask bool (size, size)."""
    base = rng.integers(80, 160, size=3).astype(np.int16)
    noise = rng.integers(-20, 20, size=(size, size, 3)).astype(np.int16)
    start = np.clip(base + noise, 0, 255).astype(np.uint8)
    end = start.copy()
    mask = np.zeros((size, size), dtype=bool)
    side = max(4, size // 5)
    y, x = rng.integers(0, size - side, size=2)
    h, w = rng.integers(side // 2, side, size=2)
    mask[y:y + h, x:x + w] = True
    end[mask] = rng.integers(0, 256, size=3).astype(np.uint8)
    return start, end, mask


def write_toy_dataset(
    out: str | Path,
    splits: Sequence[str] = ("train", "train", "val"),
    per_shard: int = 8,
    size: int = 96,
    seed: int = 0,
    corrupt: Callable[[str, dict[str, Any]], dict[str, Any] | None] | None = None,
) -> Path:
    """Write one shard per entry of ``splits`` (``{split}-{i:04d}.tar``) and ``manifest.json``.

    Keys are ``s{shard}_{i:03d}``. ``corrupt(key, sample)`` may return a changed sample (or None to
    keep it) to plant bad samples.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    entries = []
    for shard_index, split in enumerate(splits):
        name = f"{split}-{shard_index:04d}.tar"
        with wds.TarWriter(str(out / name)) as writer:
            for i in range(per_shard):
                start, end, mask = toy_triplet(rng, size)
                key = f"s{shard_index}_{i:03d}"
                sample = encode_triplet(key, start, end, mask, mask, {"task": f"toy_{split}"})
                if corrupt is not None:
                    sample = corrupt(key, sample) or sample
                writer.write(sample)
        digest = hashlib.sha256((out / name).read_bytes()).hexdigest()
        entries.append({"name": name, "split": split, "count": per_shard, "sha256": digest})
    (out / MANIFEST_NAME).write_text(json.dumps({"shards": entries}, indent=1))
    return out


def boosted_tiny_slotnet(image_size: int = 64, patch_size: int = 8, target_std: float = 3.0, seed: int = 0) -> Any:
    """A tiny random-weight :class:`~slotnet.model.SlotNet` whose masks are non-trivial (some pixels on, some off).

    Random SAM weights give logits of ~1e-4 around a constant; the logits are linear in the last
    layer of the used hypernetwork MLP, so scaling its weight and bias (an exact rescale) makes them
    O(``target_std``) on a toy pair. Deterministic for one ``seed``.
    """
    import torch

    from slotnet.model import SlotNet, SlotNetConfig
    from slotnet.preprocessing import images_to_tensor

    model = SlotNet(SlotNetConfig.from_preset("tiny", image_size=image_size, patch_size=patch_size)).eval()
    start, end, _ = toy_triplet(np.random.default_rng(seed), image_size)
    with torch.no_grad():
        low_res = model(*model.prepare_inputs(images_to_tensor([start]), images_to_tensor([end])))
        factor = target_std / float(low_res.std())
        last = model.sam.mask_decoder.output_hypernetworks_mlps[0].proj_out
        last.weight.mul_(factor)
        last.bias.mul_(factor)
    return model
