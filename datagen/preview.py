"""Contact sheet of a build: one row per sample, start | end | slot overlay (drawn by :mod:`slotnet.sheet`)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from slotnet.errors import UserError
from slotnet.shardio import iter_tar_samples, resolve_shards
from slotnet.sheet import overlay_slot, render_grid
from slotnet.triplets import decode_triplet


def contact_sheet(folder: str | Path, count: int = 8, tile: int = 256, split: str | None = None) -> np.ndarray:
    """RGB uint8 sheet (rows * tile, 3 * tile, 3) of the first ``count`` samples of ``folder``.

    Each panel is fitted into a ``tile`` x ``tile`` cell (aspect kept); the overlay shows the slot
    tinted red and the pick object outlined green (:func:`slotnet.sheet.overlay_slot`).
    """
    rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for shard in resolve_shards(folder, split):
        # a damaged shard or sample is a SampleError (a UserError) naming it: one line, exit 2
        for raw in iter_tar_samples(shard):
            trip = decode_triplet(raw, origin=shard)
            rows.append((trip.start, trip.end, overlay_slot(trip.start, trip.slot_mask, trip.object_mask)))
            if len(rows) >= count:
                return render_grid(rows, cell=tile)
    if not rows:
        raise UserError(f"{folder}: no samples to preview")
    return render_grid(rows, cell=tile)
