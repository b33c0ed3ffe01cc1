"""Compositing: the placed crop's ROI warps, START and END on one background, and the pair that
the style steps then work on (:class:`PlacedPair`)."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from datagen.canvas.camera import differing_box
from datagen.canvas.geometry import CanvasTransform, Roi, blend, full_mask, sub_roi, warp_alpha, warp_image, warp_mask_stack
from datagen.stage_types import ObjectCentricImage, SlotAnnotation
from slotnet.errors import SampleError


@dataclass
class PlacedCrop:
    """The END crop, its alpha and its masks warped into the ROI of ``transform`` (the canvas is S x S)."""

    transform: CanvasTransform
    end_roi: np.ndarray  # (rh, rw, 3) uint8
    alpha_roi: np.ndarray  # (rh, rw) float32
    slot_roi: np.ndarray  # (rh, rw) bool
    object_roi: np.ndarray  # (rh, rw) bool
    change_roi: np.ndarray  # (rh, rw) bool: where the START crop differs
    # (h, w) float32 in crop pixels: what an outpainter must keep, when START's alpha differs from END's
    keep_alpha: np.ndarray | None = None

    def keep_alpha_roi(self) -> np.ndarray | None:
        """``keep_alpha`` warped into the ROI (None when START's alpha is END's); warped on demand:
        only an outpainter that paints the full END image reads it."""
        if self.keep_alpha is None:
            return None
        return warp_alpha(self.keep_alpha, self.transform.matrix, self.transform.roi)


def warp_crop(image: ObjectCentricImage, mask_stack: np.ndarray, keep_alpha: np.ndarray | None,
              transform: CanvasTransform, where: str) -> PlacedCrop:
    """Warp the end crop, its alpha and the (slot, object, change) ``mask_stack`` into the ROI.
    ``SampleError`` (naming ``where``) when the slot leaves the canvas."""
    matrix, roi = transform.matrix, transform.roi
    end_roi = warp_image(image.end_image, matrix, roi)
    alpha_roi = warp_alpha(image.foreground_alpha, matrix, roi)
    slot_roi, object_roi, change_roi = warp_mask_stack(mask_stack, 3, matrix, roi)
    if not slot_roi.any():
        raise SampleError(f"{where}: slot mask is empty after the canvas transform")
    return PlacedCrop(transform, end_roi, alpha_roi, slot_roi, object_roi, change_roi, keep_alpha)


@dataclass
class PlacedPair:
    """START and END (S, S, 3) uint8 with the placement they came from: what every style step
    (clutter, the video-style START, light, camera) reads and changes in place."""

    start: np.ndarray
    end: np.ndarray
    image: ObjectCentricImage  # the object-centric source (the pick object is cut from its END crop)
    slot: SlotAnnotation  # the slot of this triplet
    crop: PlacedCrop
    seed: int  # the unit seed
    # the camera's JPEG of each frame, when the camera encodes (canvas.photometric_jitter): what is
    # stored, with start / end the frames before it
    start_jpeg: bytes | None = None
    end_jpeg: bytes | None = None
    # a box (x0, y0, x1, y1) outside which START == END (empty: equal everywhere), widened by every
    # step that changes one frame alone (:meth:`mark_changed`); None: not tracked (then the frames
    # are compared: a full-frame pass)
    differs: Roi | None = None

    @property
    def transform(self) -> CanvasTransform:
        return self.crop.transform

    @property
    def alpha_roi(self) -> np.ndarray:
        return self.crop.alpha_roi

    @property
    def size(self) -> int:
        return self.crop.transform.canvas_size

    def mark_changed(self, roi: Roi) -> None:
        """One frame alone changed inside ``roi``: widen :attr:`differs` to cover it."""
        if self.differs is None:
            return
        x0, y0, x1, y1 = self.differs
        self.differs = roi if x0 >= x1 or y0 >= y1 else (min(x0, roi[0]), min(y0, roi[1]), max(x1, roi[2]), max(y1, roi[3]))

    def differing_box(self) -> Roi | None:
        """A box outside which START == END, or None when they are equal everywhere."""
        box = self.differs if self.differs is not None else differing_box(self.start, self.end)
        return None if box is None or box[0] >= box[2] or box[1] >= box[3] else box

    def slot_mask(self) -> np.ndarray:
        """bool (S, S): the target slot on the canvas."""
        return full_mask(self.crop.slot_roi, self.transform.roi, self.size)

    def object_mask(self) -> np.ndarray:
        """bool (S, S): the pick object in the target slot on the canvas."""
        return full_mask(self.crop.object_roi, self.transform.roi, self.size)


NO_CHANGE: Roi = (0, 0, 0, 0)  # :attr:`PlacedPair.differs` of frames equal everywhere


def start_change_box(crop: PlacedCrop) -> Roi:
    """The canvas box outside which :func:`composite_pair` makes START == END (:data:`NO_CHANGE`:
    nowhere): the box of the crop's change mask."""
    return sub_roi(crop.transform.roi, crop.change_roi) or NO_CHANGE


def composite_pair(background: np.ndarray, crop: PlacedCrop, start_crop: np.ndarray,
                   start_alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """END and START composited on the SAME ``background`` (S, S, 3) uint8: START == END wherever
    the crops agree (outside :func:`start_change_box`); START gets its own crop (``start_crop``,
    ``start_alpha``) where they differ. ``background`` may be drawn into (a fresh array of the caller's)."""
    transform = crop.transform
    matrix, roi = transform.matrix, transform.roi
    x0, y0, x1, y1 = roi
    changed = sub_roi(roi, crop.change_roi)
    if changed is not None:
        sx0, sy0, sx1, sy1 = changed
        start_background = background[sy0:sy1, sx0:sx1].copy()  # before `end` is drawn into the buffer
    # the background array is ours: draw END into it instead of copying 3 MB
    end = background if background.flags.writeable and background.flags.c_contiguous else background.copy()
    end[y0:y1, x0:x1] = blend(crop.end_roi, end[y0:y1, x0:x1], crop.alpha_roi)
    start = end.copy()
    if changed is not None:
        start_patch = warp_image(start_crop, matrix, changed)
        start_alpha_patch = warp_alpha(start_alpha, matrix, changed)
        blended = blend(start_patch, start_background, start_alpha_patch)
        inside = np.ascontiguousarray(crop.change_roi[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0]).view(np.uint8)
        region = start[sy0:sy1, sx0:sx1]
        # ``region[inside] = blended[inside]``: the same pixels, 100x faster than numpy's boolean indexing
        region[...] = cv2.copyTo(blended, inside, np.ascontiguousarray(region))
    return start, end
