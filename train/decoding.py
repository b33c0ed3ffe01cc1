"""Decoding one training sample: full JPEG/PNG decode, the letterbox of ``SlotNet.predict``, the
photometric augmentation after it, the in-memory cache of decoded samples, and batching.

Train and infer on the same pixels: JPEGs are decoded in full (``slotnet.imageio.decode_image``, as
``slotnet evaluate`` does) and letterboxed with :func:`slotnet.preprocessing.letterbox_uint8`, the
resize of ``SlotNet.predict`` (longest side to S, antialiased bilinear, zero padding bottom/right), so
with augmentation off a batch equals what ``SlotNet.prepare_inputs`` builds from the same images.
Masks follow the same geometry (:func:`slotnet.preprocessing.letterbox_masks`: a pixel is in the mask
when at least half of it is covered), the target whose bilinear upsampling ``slotnet evaluate``
compares at the original resolution.

With ``data.framing: change`` every triplet is first cut to the crop around its start/end change
(:func:`slotnet.framing.frame_box`, the ``framing`` settings of slotnet/defaults.yaml): the crop
``FramedSlotNet(model, "change")`` predicts on, so the model trains at the scale it is used at.
``data.framing_miss: slot`` replaces a crop that misses the slot (under :data:`MISS_COVER` of its pixels
inside, or no change found: the whole frame) by the crop around the slot and the object in END: the crop
the framing makes when it finds the arrival. Such a crop cannot be right at inference either, and
training on it teaches only "mark nothing" (or the whole frame, at a scale the model does not resolve).
``data.framing_departure`` (with ``framing: arrival``) trains that share of the pairs with two changed regions
on the crop around the one the object did not arrive in (the departure), the slot's part of it as the target
(mostly nothing): the crop ``framing.vote`` shows the model at inference, asking where the object arrived.

Shapes: ``start``/``end`` uint8 (S, S, 3), ``mask`` bool (S, S); batched (B, 3, S, S) and (B, S, S).
"""
from __future__ import annotations

from dataclasses import replace
from typing import Any, Sequence

import numpy as np
import torch

from slotnet.framing import Box, Candidates, FramingSettings, arrival_candidates, arrival_crop, crop_box, cut, frame_box, region_box
from slotnet.preprocessing import letterbox_masks, letterbox_uint8
from slotnet.shardio import normalise_fields
from slotnet.triplets import decode_triplet
from train.augmentation import Augmentation


def letterbox_pair(start: np.ndarray, end: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """RGB uint8 (H, W, 3) start and end -> letterboxed uint8 (S, S, 3) x2 and the valid (h, w).

    Calls :func:`slotnet.preprocessing.letterbox_uint8` (the resize of ``SlotNet.predict``) once on
    the pair; the HWC arrays are viewed as channels-last tensors, so no NCHW copy is made on the way in.
    """
    pair = torch.from_numpy(np.stack([start, end])).permute(0, 3, 1, 2)  # (2, 3, H, W), channels-last strides
    boxed, valid_hw = letterbox_uint8(pair, size)
    out = boxed.permute(0, 2, 3, 1).numpy()
    return np.ascontiguousarray(out[0]), np.ascontiguousarray(out[1]), valid_hw


def letterbox_mask(mask: np.ndarray, size: int) -> np.ndarray:
    """bool (H, W) -> bool (S, S) by :func:`slotnet.preprocessing.letterbox_masks` (coverage >= 0.5)."""
    target, _ = letterbox_masks(torch.from_numpy(np.ascontiguousarray(mask))[None], size)
    return target[0, 0].numpy() > 0.5


MISS_MODES = ("keep", "slot")  # data.framing_miss: a crop that misses the slot is trained on as it is, or re-centred
MISS_COVER = 0.9  # a crop with under this share of the slot's pixels inside misses it


def pixels_inside(box: Box, mask: np.ndarray) -> int:
    """How many of ``mask``'s pixels lie in the crop ``box``."""
    x0, y0, x1, y1 = box
    return int(mask[y0:y1, x0:x1].sum())


def missed(box: Box, mask: np.ndarray) -> bool:
    """Whether the crop ``box`` misses the (non-empty) slot ``mask``: under :data:`MISS_COVER` of it inside, or
    the whole frame (the framing found no change)."""
    total = int(mask.sum())
    if not total:
        return False
    x0, y0, x1, y1 = box
    return pixels_inside(box, mask) < MISS_COVER * total or (x1 - x0, y1 - y0) == (mask.shape[1], mask.shape[0])


def slot_box(mask: np.ndarray, object_mask: np.ndarray | None, framing: str, settings: FramingSettings) -> Box:
    """The crop ``framing`` makes around the slot and the object in END (where the object arrived)."""
    region = mask if object_mask is None else mask | object_mask
    margin = settings.arrival_margin if framing == "arrival" else settings.margin
    return crop_box(region_box(region), mask.shape, replace(settings, margin=margin))


def departure_box(candidates: Candidates | None, mask: np.ndarray) -> Box | None:
    """Of the two arrival-crop candidates (:func:`slotnet.framing.arrival_candidates`), the one holding less of
    the slot: the crop the model's vote also predicts on. None with fewer than two changed regions."""
    if candidates is None or len(candidates.boxes) < 2:
        return None
    inside = [pixels_inside(box, mask) for box in candidates.boxes]
    return candidates.boxes[int(np.argmin(inside))]  # a tie (the slot in neither, or in both): the first


def framed_triplet(start: np.ndarray, end: np.ndarray, mask: np.ndarray, framing: str, miss: str = "keep",
                   object_mask: np.ndarray | None = None, departure: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The triplet cut to the crop ``FramedSlotNet(model, framing)`` predicts on (``none``: as it is); with
    ``miss="slot"``, a crop that misses the slot (:func:`missed`) is the one around the slot (:func:`slot_box`).
    ``departure`` (``framing="arrival"`` only): the crop around the departure (:func:`departure_box`) with the
    slot's part of it as the mask, where two regions changed; otherwise the crop as without it."""
    if framing == "none":
        return start, end, mask
    settings = FramingSettings.defaults()
    if departure:
        if framing != "arrival":
            raise ValueError(f"a departure crop needs framing 'arrival', not {framing!r}")
        candidates = arrival_candidates(start, end, settings)  # once: the departure's crop, or else the arrival's
        box = departure_box(candidates, mask)
        if box is not None:
            return cut(box, start, end, mask)
        box = arrival_crop(candidates, start.shape)
    else:
        box = frame_box(start, end, framing, settings)
    if miss == "slot" and missed(box, mask):
        box = slot_box(mask, object_mask, framing, settings)
    framed_start, framed_end, framed_mask = cut(box, start, end, mask)
    return framed_start, framed_end, framed_mask


def reversible(meta: dict[str, Any]) -> bool:
    """A triplet whose START shows the slot empty and the object nowhere (a removal-style canvas of a 2-D
    source): played backwards, nothing is placed. scene3d frames are canvas style ``removal`` but their
    START shows the object at its table place, so backwards it is placed there: not reversible."""
    backends = meta.get("backends")
    source = backends.get("source") if isinstance(backends, dict) else None
    return meta.get("style") == "removal" and source != "scene3d"


def decode_for_training(
    raw: dict[str, Any], image_size: int, augmentation: Augmentation | None, rng: np.random.Generator | None,
    framing: str = "none", framing_miss: str = "keep", departure: bool = False,
) -> dict[str, Any]:
    """Raw webdataset sample -> ``{"key", "task", "start", "end", "mask", "valid_hw"}`` at ``image_size``.

    ``start``/``end`` uint8 (S, S, 3), ``mask`` bool (S, S), ``valid_hw`` the unpadded (h, w).
    Raises :class:`SampleError` on a bad sample. The mask is decoded with cv2 ourselves (webdataset's
    ``rgb8`` would make it 3-channel); the object mask is decoded only for ``framing_miss="slot"``.
    ``departure``: the departure crop (:func:`framed_triplet`). JPEGs are decoded in full, never at a reduced
    DCT scale: a reduced decode gives other pixels than the decoder of ``slotnet evaluate`` / ``predict`` (see the module doc).
    """
    raw = normalise_fields(raw)  # start.jpeg / START.JPG members decode like start.jpg (as in evaluation)
    wanted = raw if framing != "none" and framing_miss == "slot" else {k: v for k, v in raw.items() if k != "objmask.png"}
    triplet = decode_triplet(wanted)
    key, task = triplet.key, triplet.task
    start, end, mask = framed_triplet(triplet.start, triplet.end, triplet.slot_mask, framing, framing_miss,
                                      triplet.object_mask, departure)
    if augmentation is not None and rng is not None:
        start, end, mask = augmentation.crop(start, end, mask, rng)
    start, end, valid_hw = letterbox_pair(start, end, image_size)
    mask = letterbox_mask(mask, image_size)
    sample = {"key": key, "task": task, "reversible": reversible(triplet.meta), "start": start, "end": end, "mask": mask,
              "valid_hw": valid_hw}
    return augment_letterboxed(sample, image_size, augmentation, rng)


def augment_letterboxed(sample: dict[str, Any], image_size: int, augmentation: Augmentation | None,
                        rng: np.random.Generator | None) -> dict[str, Any]:
    """The photometric part of the augmentation (flips, colour, camera) on a letterboxed sample; new
    arrays where anything changes (the input sample is never written)."""
    if augmentation is None or rng is None:
        return sample
    start, end, mask = augmentation.reversed(bool(sample.get("reversible")), sample["start"], sample["end"], sample["mask"], rng)
    start, end, mask = augmentation.photometric(start, end, mask, rng)
    # a flipped letterbox has its padding elsewhere: treat all as valid
    return dict(sample, start=start, end=end, mask=mask, valid_hw=(image_size, image_size))


class DecodedCache:
    """Decoded, letterboxed samples kept in memory (``data.cache_mb``), so that later epochs skip the
    JPEG and PNG decoding and the resize: the loader's main cost, and on a 2-core machine a cost
    the training thread pays too. Filled until ``limit_bytes``, then only read; the augmentation
    still runs on every use, so batches are exactly those of an uncached stream. Samples are kept
    read-only. Keyed by (shard url, sample key): two datasets may hold equal keys."""

    def __init__(self, limit_bytes: int, framing: str = "none", framing_miss: str = "keep") -> None:
        self.limit_bytes = int(limit_bytes)
        self.framing = framing
        self.framing_miss = framing_miss
        self.used_bytes = 0
        self.hits = 0
        self._entries: dict[tuple[str, str], dict[str, Any]] = {}

    def __len__(self) -> int:
        return len(self._entries)

    def decode(self, raw: dict[str, Any], image_size: int) -> dict[str, Any]:
        """The letterboxed, un-augmented sample of ``raw`` (from memory when seen before)."""
        key = (str(raw.get("__url__", "")), str(raw.get("__key__", "")))
        cached = self._entries.get(key)
        if cached is not None:
            self.hits += 1
            return cached
        sample = decode_for_training(raw, image_size, None, None, self.framing, self.framing_miss)
        size = sum(sample[name].nbytes for name in ("start", "end", "mask"))
        if self.used_bytes + size <= self.limit_bytes:
            for name in ("start", "end", "mask"):
                sample[name].setflags(write=False)
            self._entries[key] = sample
            self.used_bytes += size
        return sample


def collate(samples: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Stack decoded samples: ``start``/``end`` uint8 (B, 3, S, S), ``mask`` bool (B, S, S), ``valid_hw`` int64 (B, 2)."""
    return {
        "start": torch.from_numpy(np.stack([s["start"] for s in samples])).permute(0, 3, 1, 2).contiguous(),
        "end": torch.from_numpy(np.stack([s["end"] for s in samples])).permute(0, 3, 1, 2).contiguous(),
        "mask": torch.from_numpy(np.stack([s["mask"] for s in samples])),
        "valid_hw": torch.tensor([s["valid_hw"] for s in samples], dtype=torch.int64),
        "keys": [s["key"] for s in samples],
        "tasks": [s["task"] for s in samples],
    }
