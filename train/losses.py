"""Dice + binary cross-entropy on mask logits (SAM's fine-tuning recipe, as in the paper).

Resolution (``loss.resolution``):

* ``low`` (default): at the low-resolution logit grid (B, 1, s, s), s = 4 x the embedding grid
  (256 for ViT-B at 1024 px). The target mask is area-downsampled to s x s, so it is a soft target
  in [0, 1] (the fraction of slot pixels under each logit cell). No upsampling of logits in the loop.
* ``input``: the logits are upscaled bilinearly to the input size S (what inference thresholds) and
  compared with the S x S mask.

Both losses are computed in float32 (also under bf16 autocast) and averaged over the batch.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F


def target_at(mask: torch.Tensor, size: int) -> torch.Tensor:
    """bool/uint8 mask (B, S, S) -> float (B, 1, size, size) in [0, 1] (area average)."""
    target = mask.float().unsqueeze(1)
    if target.shape[-1] == size:
        return target
    return F.adaptive_avg_pool2d(target, size)


def dice_loss(logits: torch.Tensor, target: torch.Tensor, eps: float = 1.0) -> torch.Tensor:
    """Soft Dice loss, 1 - (2 |p t| + eps) / (|p| + |t| + eps) per image, mean over the batch.

    ``logits`` and ``target`` (B, 1, h, w); ``eps`` = 1 keeps empty-mask images finite (SAM's choice at 256 x 256 logits).
    With few target pixels (small slots, a coarse grid) eps = 1 rewards predicting nothing: predicting
    0 on a 2-pixel target already scores 1/3, so use a smaller eps there.
    """
    prob = torch.sigmoid(logits.float()).flatten(1)
    target = target.float().flatten(1)
    numerator = 2.0 * (prob * target).sum(1) + eps
    denominator = prob.sum(1) + target.sum(1) + eps
    return (1.0 - numerator / denominator).mean()


def bce_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Pixel-mean binary cross-entropy with logits, (B, 1, h, w) -> scalar."""
    return F.binary_cross_entropy_with_logits(logits.float(), target.float())


def mask_loss(
    low_res_logits: torch.Tensor,
    mask: torch.Tensor,
    *,
    image_size: int,
    resolution: str = "low",
    dice_weight: float = 1.0,
    bce_weight: float = 1.0,
    dice_eps: float = 1.0,
) -> dict[str, torch.Tensor]:
    """``{"loss", "dice", "bce"}`` for low-res logits (B, 1, s, s) and the mask (B, S, S)."""
    if resolution == "low":
        logits = low_res_logits
        target = target_at(mask, int(low_res_logits.shape[-1]))
    elif resolution == "input":
        logits = F.interpolate(low_res_logits.float(), size=(image_size, image_size), mode="bilinear", align_corners=False)
        target = mask.float().unsqueeze(1)
    else:
        raise ValueError(f"loss.resolution must be 'low' or 'input', got {resolution!r}")
    dice = dice_loss(logits, target, eps=dice_eps)
    bce = bce_loss(logits, target)
    return {"loss": dice_weight * dice + bce_weight * bce, "dice": dice, "bce": bce}
