"""The paper's slot-segmentation baselines (Table "Slot Segmentation Results"), as evaluation methods.

* ``image-diff``  - gray |start - end| > threshold (default 50). Gray is the decoder's luma
  (``cv2.IMREAD_GRAYSCALE``: libjpeg's Y channel for JPEG), whatever other methods are evaluated.
* ``object-mask`` - the ground-truth pick-object mask (``objmask.png``) used as the slot.
  Samples without objmask are not scored; a dataset without any objmask gets a note instead of a row.
* ``arrival-region`` - not the paper's: the changed region the object arrived in, from the RGB pair
  alone (:func:`slotnet.framing.arrival_region`; the largest changed region when only one changed).
* ``object-box``  - the objmask's bounding box as a SAM box prompt on the start image (a
  transformers SAM folder given with ``--sam``). SAM preprocessing without torchvision, from
  :mod:`slotnet.preprocessing`: resize the long side to the encoder size, SAM mean/std, zero-pad.

A method is a small class with ``name``, what it needs decoded (``needs_color``/``needs_gray``/
``needs_objmask``), ``info`` (extra JSON: threshold, checkpoint, ...) and
``predict(batch) -> list[bool (H, W) mask | None]`` (None: not applicable to that sample).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar, Protocol, Sequence

import cv2
import numpy as np

from slotnet.datasets import EvalSample
from slotnet.errors import UserError
from slotnet.framing import FramingSettings, arrival_region

BASELINE_NAMES = ("image-diff", "object-mask", "arrival-region", "object-box")
DEFAULT_DIFF_THRESHOLD = 50


class Method(Protocol):
    """An evaluated row of the table."""

    name: str
    label: str
    needs_color: bool
    needs_gray: bool
    needs_objmask: bool
    info: dict[str, Any]

    def predict(self, batch: Sequence[EvalSample]) -> list[np.ndarray | None]: ...


class ImageDiffBaseline:
    """Slot = pixels whose gray start/end difference exceeds ``threshold`` (uint8 levels)."""

    name: ClassVar[str] = "image-diff"
    needs_color = False
    needs_gray = True
    needs_objmask = False

    def __init__(self, threshold: int = DEFAULT_DIFF_THRESHOLD) -> None:
        if not 0 <= int(threshold) <= 255:
            raise UserError(f"--diff-threshold {threshold}: must be in 0..255")
        self.threshold = int(threshold)
        self.label = f"image-diff (> {self.threshold})"
        self.info = {"kind": "baseline", "threshold": self.threshold}

    def predict(self, batch: Sequence[EvalSample]) -> list[np.ndarray | None]:
        out: list[np.ndarray | None] = []
        for sample in batch:
            assert sample.start_gray is not None and sample.end_gray is not None
            out.append(cv2.absdiff(sample.start_gray, sample.end_gray) > self.threshold)
        return out


class ObjectMaskBaseline:
    """Slot = the ground-truth pick-object mask (the paper's "Object mask" row)."""

    name: ClassVar[str] = "object-mask"
    label = "object-mask"
    needs_color = False
    needs_gray = False
    needs_objmask = True

    def __init__(self) -> None:
        self.info = {"kind": "baseline"}

    def predict(self, batch: Sequence[EvalSample]) -> list[np.ndarray | None]:
        return [sample.object_mask for sample in batch]


class ArrivalRegionBaseline:
    """Slot = the changed region the object arrived in, told from its start place by which frame shows the
    object where (:func:`slotnet.framing.arrival_region`); the largest changed region when only one changed (a
    removal-style pair), empty when nothing did. Needs no weights and no masks."""

    name: ClassVar[str] = "arrival-region"
    label = "arrival-region"
    needs_color = True
    needs_gray = False
    needs_objmask = False

    def __init__(self) -> None:
        self.framing = FramingSettings.defaults()
        self.info = {"kind": "baseline"}

    def predict(self, batch: Sequence[EvalSample]) -> list[np.ndarray | None]:
        out: list[np.ndarray | None] = []
        for sample in batch:
            assert sample.start is not None and sample.end is not None
            region = arrival_region(sample.start, sample.end, self.framing)
            out.append(np.zeros(sample.shape, dtype=bool) if region is None else region)
        return out


def mask_box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """Bounding box (x0, y0, x1, y1), inclusive pixel coordinates, of a bool (H, W) mask; None if empty."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    return int(cols[0]), int(rows[0]), int(cols[-1]), int(rows[-1])


def sam_box(box: tuple[int, int, int, int], shape: tuple[int, int], image_size: int) -> list[float]:
    """Box (x0, y0, x1, y1) in original pixels -> the same box in the resized SAM input frame."""
    from slotnet.preprocessing import resized_shape

    h, w = resized_shape(shape[0], shape[1], image_size)
    sx, sy = w / shape[1], h / shape[0]
    x0, y0, x1, y1 = box
    return [x0 * sx, y0 * sy, x1 * sx, y1 * sy]


class ObjectBoxBaseline:
    """Slot = SAM's mask for the objmask's bounding box, prompted on the start image (batched)."""

    name: ClassVar[str] = "object-box"
    needs_color = True
    needs_gray = False
    needs_objmask = True

    def __init__(self, sam_dir: str | Path, device: str = "cpu") -> None:
        from slotnet.hub import resolve

        path = Path(resolve(sam_dir, "--sam"))
        if not (path / "config.json").is_file():
            raise UserError(f"--sam {sam_dir}: not a transformers SAM folder (no config.json)")
        import torch
        from transformers import SamModel

        try:
            self.model = SamModel.from_pretrained(str(path)).to(device).eval()
        except (OSError, ValueError, KeyError) as err:
            raise UserError(f"--sam {sam_dir}: cannot load a SAM model ({type(err).__name__}: {str(err).splitlines()[0]})") from None
        from slotnet import preprocessing

        self.torch, self.prep = torch, preprocessing
        self.device = device
        self.image_size = int(self.model.config.vision_config.image_size)
        self.label = f"object-box (SAM {path.name})"
        self.info = {"kind": "baseline", "sam": str(path)}

    def predict(self, batch: Sequence[EvalSample]) -> list[np.ndarray | None]:
        """One SAM call for the batch; each start is letterboxed on its own (sizes may differ)."""
        torch, prep = self.torch, self.prep
        out: list[np.ndarray | None] = [None] * len(batch)
        pixels, boxes, jobs = [], [], []
        for index, sample in enumerate(batch):
            if sample.object_mask is None:
                continue
            box = mask_box(sample.object_mask)
            if box is None:  # no object visible: the proxy slot is empty too
                out[index] = np.zeros(sample.shape, dtype=bool)
                continue
            assert sample.start is not None
            start_u8 = prep.images_to_tensor([sample.start], self.device)
            letterboxed, valid_hw = prep.letterbox_uint8(start_u8, self.image_size)
            valid = torch.tensor([valid_hw], dtype=torch.int64, device=self.device)
            pixels.append(prep.normalize_uint8(letterboxed, valid))
            boxes.append([sam_box(box, sample.shape, self.image_size)])
            jobs.append((index, valid_hw, sample.shape))
        if not jobs:
            return out
        with torch.inference_mode():
            result = self.model(
                pixel_values=torch.cat(pixels),
                input_boxes=torch.tensor(boxes, dtype=torch.float32, device=self.device),
                multimask_output=False,
            )
        low_res = result.pred_masks[:, 0].float()  # (B, 1, s, s)
        for row, (index, valid_hw, shape) in enumerate(jobs):
            logits = prep.logits_to_original(low_res[row : row + 1], valid_hw, shape, self.image_size)
            out[index] = (logits[0, 0] > 0).cpu().numpy()
        return out


def parse_baselines(text: str | None, sam: str | None) -> tuple[list[str], list[str]]:
    """``--baselines`` -> (names to run, notes). None means every baseline available (object-box only with --sam)."""
    notes: list[str] = []
    if text is None:
        names = ["image-diff", "object-mask"]
        if sam:
            names.append("object-box")
        else:
            notes.append("object-box: not evaluated (it needs --sam DIR, a transformers SAM folder)")
        return names, notes
    names = [part.strip() for part in text.split(",") if part.strip()]
    if names == ["none"]:
        return [], notes
    for name in names:
        if name not in BASELINE_NAMES:
            raise UserError(f"--baselines: unknown baseline {name!r} (choose from {', '.join(BASELINE_NAMES)}, or none)")
    if len(set(names)) != len(names):
        raise UserError(f"--baselines {text}: a baseline is listed twice")
    if "object-box" in names and not sam:
        raise UserError("--baselines object-box needs --sam DIR (a transformers SAM folder)")
    return names, notes


def build_baseline(name: str, diff_threshold: int = DEFAULT_DIFF_THRESHOLD, sam: str | None = None, device: str = "cpu") -> Method:
    """The baseline called ``name`` (see :data:`BASELINE_NAMES`)."""
    if name == "image-diff":
        return ImageDiffBaseline(diff_threshold)
    if name == "object-mask":
        return ObjectMaskBaseline()
    if name == "arrival-region":
        return ArrivalRegionBaseline()
    if name == "object-box":
        if not sam:
            raise UserError("baseline object-box needs a SAM folder (--sam DIR)")
        return ObjectBoxBaseline(sam, device)
    raise UserError(f"unknown baseline {name!r} (choose from {', '.join(BASELINE_NAMES)})")
