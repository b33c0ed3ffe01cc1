"""Contact sheet of a build: one row per sample, start | end | slot overlay."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from datagen.shards import iter_shard_samples
from slotnet.errors import UserError
from slotnet.triplets import decode_triplet, resolve_shards

SLOT_COLOUR = np.array([255, 40, 40], dtype=np.float32)  # red: the slot
OBJECT_COLOUR = (40, 220, 40)  # green outline: the pick object in END


def overlay(image: np.ndarray, slot_mask: np.ndarray, object_mask: np.ndarray | None) -> np.ndarray:
    """RGB (H, W, 3) with the slot tinted red and the pick object outlined green."""
    out = image.astype(np.float32)
    out[slot_mask] = 0.45 * out[slot_mask] + 0.55 * SLOT_COLOUR
    out = out.astype(np.uint8)
    if object_mask is not None and object_mask.any():
        contours, _ = cv2.findContours(object_mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(out, contours, -1, OBJECT_COLOUR, max(1, image.shape[0] // 256))
    return out


def contact_sheet(folder: str | Path, count: int = 8, tile: int = 256, split: str | None = None) -> np.ndarray:
    """RGB sheet (rows*tile, 3*tile, 3) of the first ``count`` samples of ``folder``."""
    rows = []
    for shard in resolve_shards(folder, split):
        # a damaged shard or sample is a SampleError (a UserError) naming it: one line, exit 2
        for raw in iter_shard_samples(shard):
            trip = decode_triplet(raw, origin=shard)
            panels = [trip.start, trip.end, overlay(trip.start, trip.slot_mask, trip.object_mask)]
            row = np.concatenate([cv2.resize(p, (tile, tile), interpolation=cv2.INTER_AREA) for p in panels], axis=1)
            cv2.rectangle(row, (0, 0), (row.shape[1] - 1, row.shape[0] - 1), (255, 255, 255), 1)
            rows.append(row)
            if len(rows) >= count:
                return np.concatenate(rows, axis=0)
    if not rows:
        raise UserError(f"{folder}: no samples to preview")
    return np.concatenate(rows, axis=0)
