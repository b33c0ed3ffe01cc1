"""`slotnet predict` argv for tests: a tiny random-weight checkpoint and a start/end pair written to disk."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from slotnet.imageio import write_image
from slotnet.model import SlotNet, SlotNetConfig


def predict_argv(folder: Path, start: np.ndarray, end: np.ndarray) -> list[str]:
    """``predict --checkpoint CKPT --start S --end E --out M`` with everything written under ``folder``."""
    checkpoint = folder / "ckpt"
    SlotNet(SlotNetConfig.from_preset("tiny", image_size=64, patch_size=8)).save_pretrained(checkpoint)
    write_image(folder / "s.png", start)
    write_image(folder / "e.png", end)
    return ["predict", "--checkpoint", str(checkpoint), "--start", str(folder / "s.png"), "--end", str(folder / "e.png"),
            "--out", str(folder / "m.png")]
