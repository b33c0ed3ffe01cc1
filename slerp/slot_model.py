"""The one place slerp touches Slot-Net: load a checkpoint folder and predict the human slot mask."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def load_slotnet(checkpoint: str | Path, device: str = "cpu"):  # -> slotnet.model.SlotNet
    """``SlotNet.from_pretrained(checkpoint)`` (UserError when the folder is not a Slot-Net checkpoint)."""
    from slotnet.model import SlotNet

    return SlotNet.from_pretrained(checkpoint, device=device)


def predict_slot(model, start_rgb: np.ndarray, end_rgb: np.ndarray, crop: str = "none",
                 refine: str = "guided") -> tuple[np.ndarray, float]:
    """RGB uint8 (H, W, 3) start and end -> (slot mask bool (H, W), score), predicted on the crop around the
    start/end change (``crop="change"``, :mod:`slotnet.framing`; ``demo.slotnet_crop``), on the crop around the changed
    region the object arrived in (``arrival``), the whole frame (``none``) or as the checkpoint was trained (``auto``);
    the mask snapped to the start frame's edges (``refine="guided"``, :mod:`slotnet.refine`; ``demo.slotnet_refine``)."""
    from slotnet.errors import UserError
    from slotnet.framing import FramedSlotNet
    from slotnet.refine import MODES, RefineSettings

    if crop not in ("auto", "none", "change", "arrival"):
        raise UserError(f"config: demo.slotnet_crop must be 'auto', 'none', 'change' or 'arrival', got {crop!r}")
    if refine not in MODES:
        raise UserError(f"config: demo.slotnet_refine must be {' or '.join(repr(m) for m in MODES)}, got {refine!r}")
    settings = RefineSettings.from_mapping({"mode": refine})
    prediction = FramedSlotNet(model, crop, refine=settings).predict(start_rgb, end_rgb)
    return prediction.mask, float(prediction.score)
