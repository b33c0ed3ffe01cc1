"""Dice + binary cross-entropy on mask logits (SAM's fine-tuning recipe, as in the paper).

Resolution (``loss.resolution``):

* ``low`` (default): at the low-resolution logit grid (B, 1, s, s), s = 4 x the embedding grid
  (256 for ViT-B at 1024 px). The target mask is area-downsampled to s x s, so it is a soft target
  in [0, 1] (the fraction of slot pixels under each logit cell). No upsampling of logits in the loop.
* ``input``: the logits are upscaled bilinearly to the input size S (what inference thresholds) and
  compared with the S x S mask.

Both losses are computed in float32 (also under bf16 autocast) and averaged over the batch.

``loss.change_negative_weight`` (w, default 0 = off) weighs the BCE of the pixels that changed between
START and END but are no slot by 1 + w (the others by 1): in a video-style pair that is where the
object lay at the start, the second blob of the difference, which the tiny model marked as often as the
slot (docs/results.md). Every such pixel is a true negative, so the weight changes the emphasis, not
the labels. :func:`changed_negatives` finds them from the uint8 frames the model sees.
``loss.change_negative_ramp_steps`` raises w linearly from 0 over the first steps (the loop passes the step's w).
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


# A pixel changed when its largest channel difference, less the frame's median difference per channel (a global
# exposure offset of the pair augmentation), exceeds both of these (0-255 scale; as slotnet.framing's defaults).
CHANGE_THRESHOLD = 12.0
CHANGE_RELATIVE = 0.25
SLOT_MARGIN = 1 / 48  # the slot grown by this share of the side (one logit cell of the 192 px model) is no negative
OPENING = 1 / 48  # changed regions thinner than 2 x this share of the side are dropped: the edges a camera shake
                  # between the frames draws (a 4 px opening at 192 px); the place an object left is ~10-30 px wide


def changed_negatives(start: torch.Tensor, end: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """bool (B, S, S): pixels where uint8 (B, 3, S, S) ``start`` and ``end`` differ and that are not within
    :data:`SLOT_MARGIN` of the slot ``mask`` (B, S, S)."""
    diff = end.float() - start.float()
    diff = diff - diff.flatten(2).median(dim=2).values[..., None, None]
    change = diff.abs().amax(dim=1)
    peak = change.flatten(1).amax(dim=1).view(-1, 1, 1)
    changed = (change > torch.clamp(CHANGE_RELATIVE * peak, min=CHANGE_THRESHOLD)).float().unsqueeze(1)
    side = int(mask.shape[-1])
    opening = max(1, round(OPENING * side))
    changed = _grow(-_grow(-changed, opening), opening)  # erode, then dilate: a morphological opening
    near_slot = _grow(mask.float().unsqueeze(1), max(1, round(SLOT_MARGIN * side)))
    return (changed[:, 0] > 0) & ~(near_slot[:, 0] > 0)


def _grow(image: torch.Tensor, radius: int) -> torch.Tensor:
    """(B, 1, S, S) -> the maximum over each pixel's (2 radius + 1)^2 square (a dilation of a 0/1 image)."""
    return F.max_pool2d(image, 2 * radius + 1, stride=1, padding=radius)


def mask_loss(
    low_res_logits: torch.Tensor,
    mask: torch.Tensor,
    *,
    image_size: int,
    resolution: str = "low",
    dice_weight: float = 1.0,
    bce_weight: float = 1.0,
    dice_eps: float = 1.0,
    negatives: torch.Tensor | None = None,
    negative_weight: float = 0.0,
) -> dict[str, torch.Tensor]:
    """``{"loss", "dice", "bce"}`` for low-res logits (B, 1, s, s) and the mask (B, S, S); ``negatives`` (bool
    (B, S, S), :func:`changed_negatives`) get BCE weight 1 + ``negative_weight``."""
    if resolution == "low":
        logits = low_res_logits
        target = target_at(mask, int(low_res_logits.shape[-1]))
    elif resolution == "input":
        logits = F.interpolate(low_res_logits.float(), size=(image_size, image_size), mode="bilinear", align_corners=False)
        target = mask.float().unsqueeze(1)
    else:
        raise ValueError(f"loss.resolution must be 'low' or 'input', got {resolution!r}")
    dice = dice_loss(logits, target, eps=dice_eps)
    if negatives is None or negative_weight <= 0:
        bce = bce_loss(logits, target)
    else:
        weight = 1.0 + negative_weight * target_at(negatives, int(logits.shape[-1]))
        bce = F.binary_cross_entropy_with_logits(logits.float(), target.float(), weight=weight)
    return {"loss": dice_weight * dice + bce_weight * bce, "dice": dice, "bce": bce}
