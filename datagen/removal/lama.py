"""removal ``lama``: big-lama as a TorchScript file (``removal.lama_model``, a local ``.pt``).

I/O convention (the one of the public big-lama TorchScript export used by lama-cleaner)::

    out = module(image, mask)
    image: float32 (1, 3, H, W) RGB in [0, 1]; mask: float32 (1, 1, H, W) in {0, 1} (1 = fill)
    out:   float32 (1, 3, H, W) RGB in [0, 1];  H, W padded to a multiple of 8 (symmetric padding)

The same :class:`LamaInpainter` is the ``lama`` pre-fill and second round of the ``sdxl`` backend.
Pixels outside the (dilated) hole are pasted back exactly.
"""
from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from datagen import hf
from datagen.stage_types import ObjectCentricImage, RemovalResult, SlotAnnotation
from slotnet import hub
from slotnet.config import Config
from slotnet.errors import UserError
from slotnet.imageio import dilate_mask


class LamaInpainter:
    """A loaded big-lama TorchScript module; ``fill(image, hole)`` -> image with the hole filled."""

    def __init__(self, path: str, device: str = "cpu") -> None:
        import torch

        self.path = path
        self.device = device
        try:
            self.module = torch.jit.load(path, map_location=device).eval()
        except Exception as err:  # a bad user file
            raise UserError(f"removal.lama_model={path}: not a loadable TorchScript file ({type(err).__name__})") from None

    def fill(self, image: np.ndarray, hole: np.ndarray) -> np.ndarray:
        """RGB uint8 (H, W, 3) + bool (H, W) -> RGB uint8 (H, W, 3); unchanged outside ``hole``."""
        import torch

        height, width = hole.shape
        pad_h, pad_w = (-height) % 8, (-width) % 8
        img = np.pad(image, ((0, pad_h), (0, pad_w), (0, 0)), mode="symmetric")
        msk = np.pad(hole, ((0, pad_h), (0, pad_w)), mode="symmetric")
        img_t = torch.from_numpy(img).permute(2, 0, 1)[None].float().div(255.0).to(self.device)
        msk_t = torch.from_numpy(msk.astype(np.float32))[None, None].to(self.device)
        with torch.inference_mode():
            out = self.module(img_t, msk_t)
        out_np = out[0].permute(1, 2, 0).float().cpu().numpy()[:height, :width]
        filled = (np.clip(out_np, 0.0, 1.0) * 255.0).round().astype(np.uint8)
        return np.where(hole[..., None], filled, image)


def load_lama(cfg: Config, device: str = "cpu") -> LamaInpainter:
    path = hub.resolve(cfg.removal.lama_model, "removal.lama_model")
    return hf.cached_load(("lama", path, device), lambda: LamaInpainter(path, device))


class LamaRemoval:
    """Remove the pick object with big-lama (one forward pass, no prompt)."""

    name: ClassVar[str] = "lama"
    priority: ClassVar[int] = 50  # below sdxl (100), above the classical opencv (10)
    auto: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Config, context: dict) -> tuple[bool, str]:
        return hub.check_refs({"removal.lama_model": cfg.removal.lama_model}, context)

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        self.device = hf.select_device(cfg.removal.device)
        self.lama = load_lama(cfg, self.device)

    def remove(self, image: ObjectCentricImage, slot: SlotAnnotation, prompt: dict[str, str], seed: int) -> RemovalResult:
        hole = dilate_mask(slot.object_mask, int(self.cfg.removal.dilate_px))
        start = self.lama.fill(image.end_image, hole)
        info: dict[str, Any] = {"backend": self.name, "model": self.cfg.removal.lama_model, "model_path": self.lama.path,
                                "dilate_px": int(self.cfg.removal.dilate_px)}
        return RemovalResult(start_image=start, info=info)


BACKEND = LamaRemoval
