"""SAM's pre- and post-processing in plain torch (no torchvision).

The forward direction (what ``segment-anything``'s ``ResizeLongestSide`` + ``preprocess`` do):

1. resize so the longest side is ``image_size`` (bilinear, antialiased, uint8 -> uint8):
   :func:`letterbox_uint8`, the ONE resize of the project - the training loader, validation,
   ``slotnet evaluate`` and ``SlotNet.predict`` all call it, so training and inference see the same
   pixels (ground-truth masks: :func:`letterbox_masks`, the same geometry);
2. the prompt image (:func:`prompt_uint8`, the one prompt builder): ``diff`` = grayscale
   ``|start - end|`` with cv2's fixed-point weights copied to 3 channels (the paper), or one of the
   other :data:`PROMPT_MODES`,
3. normalise with SAM's pixel mean/std on the 0-255 scale (the ImageNet statistics),
4. pad bottom/right with zeros *after* normalisation (so padding is "mean colour").

The inverse (SAM's ``postprocess_masks``): upscale the low-resolution logits to
``image_size``², crop the padding, resize to the original (H, W).

Steps 2-4 are split from step 1 so the ONNX graph can hold exactly steps 2-4 and give the same
numbers as :meth:`slotnet.model.SlotNet.predict` for every input size (the host does step 1).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

# SAM's pixel statistics on the 0-255 scale (= ImageNet mean/std x 255).
PIXEL_MEAN: tuple[float, float, float] = (123.675, 116.28, 103.53)
PIXEL_STD: tuple[float, float, float] = (58.395, 57.12, 57.375)

# cv2's RGB->gray fixed-point weights for uint8 (ITU-R 601, 15-bit):
# gray = (9798 R + 19235 G + 3735 B + 2**14) >> 15, so the prompt equals slotnet.imageio.gray_difference.
_GRAY_WEIGHTS: tuple[int, int, int] = (9798, 19235, 3735)


def resized_shape(height: int, width: int, image_size: int) -> tuple[int, int]:
    """(h, w) after resizing the longest side to ``image_size`` (SAM's ``get_preprocess_shape``)."""
    scale = image_size * 1.0 / max(height, width)
    return int(height * scale + 0.5), int(width * scale + 0.5)


def resize_uint8(images: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Resize uint8 images (B, 3, H, W) -> uint8 (B, 3, h, w), bilinear with antialiasing, rounded.

    A no-op (same tensor) when the size already matches. On CPU this is torch's native uint8
    kernel (the one torchvision uses; 6-9x faster than the float kernel); elsewhere the float
    kernel, rounded - the two differ by at most one grey level.
    """
    if tuple(images.shape[-2:]) == tuple(size):
        return images
    if images.device.type == "cpu":
        channels_last = images.contiguous(memory_format=torch.channels_last)
        resized = F.interpolate(channels_last, size=size, mode="bilinear", align_corners=False, antialias=True)
        return resized.contiguous()
    resized = F.interpolate(images.float(), size=size, mode="bilinear", align_corners=False, antialias=True)
    return resized.round_().clamp_(0, 255).to(torch.uint8)


def letterbox_uint8(images: torch.Tensor, image_size: int) -> tuple[torch.Tensor, tuple[int, int]]:
    """Resize (B, 3, H, W) uint8 to the longest side ``image_size`` and zero-pad bottom/right.

    Returns uint8 (B, 3, S, S) and the (h, w) of the valid (unpadded) region.
    """
    valid_hw = resized_shape(int(images.shape[-2]), int(images.shape[-1]), image_size)
    resized = resize_uint8(images, valid_hw)
    padded = F.pad(resized, (0, image_size - valid_hw[1], 0, image_size - valid_hw[0]))
    return padded, valid_hw


def letterbox_masks(masks: torch.Tensor, image_size: int) -> tuple[torch.Tensor, tuple[int, int]]:
    """Ground-truth masks bool/uint8 (B, H, W) -> float {0, 1} (B, 1, S, S) aligned with ``prepare_inputs``.

    Same geometry as the images (longest side to S, pad bottom/right with 0); a resized pixel is
    in the mask when its bilinear (antialiased) coverage is >= 0.5. Returns the valid (h, w) too,
    e.g. for :func:`valid_region_mask` to leave the padding out of a loss.
    """
    valid_hw = resized_shape(int(masks.shape[-2]), int(masks.shape[-1]), image_size)
    target = (masks > 0).float().unsqueeze(1)
    if tuple(target.shape[-2:]) != valid_hw:
        target = F.interpolate(target, size=valid_hw, mode="bilinear", align_corners=False, antialias=True)
        target = (target >= 0.5).float()
    return F.pad(target, (0, image_size - valid_hw[1], 0, image_size - valid_hw[0])), valid_hw


def gray_uint8(images: torch.Tensor) -> torch.Tensor:
    """RGB uint8 (B, 3, H, W) -> gray uint8 (B, 1, H, W), bit-identical to cv2.COLOR_RGB2GRAY."""
    weights = torch.tensor(_GRAY_WEIGHTS, dtype=torch.int32, device=images.device).view(1, 3, 1, 1)
    gray = ((images.to(torch.int32) * weights).sum(dim=1, keepdim=True) + 16384) // 32768
    return gray.to(torch.uint8)


def gray_difference_uint8(start: torch.Tensor, end: torch.Tensor) -> torch.Tensor:
    """|gray(start) - gray(end)| copied to 3 channels: uint8 (B, 3, H, W) (the paper's prompt image)."""
    diff = (gray_uint8(start).to(torch.int16) - gray_uint8(end).to(torch.int16)).abs()
    return diff.to(torch.uint8).expand(-1, 3, -1, -1)


def signed_difference_uint8(start: torch.Tensor, end: torch.Tensor) -> torch.Tensor:
    """Signed colour difference ``d = end - start`` per channel as uint8 ``128 + floor(d / 2)``: (B, 3, H, W).

    d in [-255, 255] maps onto [0, 255] exactly (``(d + 256) // 2``); unchanged pixels are 128. Unlike
    the grey ``|start - end|`` it tells "the object arrived here" from "the object left here".
    """
    diff = end.to(torch.int16) - start.to(torch.int16)
    return ((diff + 256) // 2).to(torch.uint8)  # // not >>: ONNX has no signed BitShift


def diff_end_start_uint8(start: torch.Tensor, end: torch.Tensor) -> torch.Tensor:
    """Channels [gray |start - end|, gray end, gray start]: uint8 (B, 3, H, W).

    The prompt branch then sees both frames beside the change, so it can tell the empty slot
    (changed, and plain in the start frame) from the place the pick object left.
    """
    gray_start, gray_end = gray_uint8(start), gray_uint8(end)
    diff = (gray_start.to(torch.int16) - gray_end.to(torch.int16)).abs().to(torch.uint8)
    return torch.cat([diff, gray_end, gray_start], dim=1)


# The prompt images (model.prompt / SlotNetConfig.prompt / config.json "prompt"); one builder each.
PROMPT_MODES: tuple[str, ...] = ("diff", "end", "signed", "diff_end")
PROMPT_HELP = ("diff: gray |start - end| x3 (the paper); end: the end image; signed: colour end - start as 128 + d/2; "
               "diff_end: [gray |start - end|, gray end, gray start]")


def valid_region_mask(valid_hw: torch.Tensor, image_size: int) -> torch.Tensor:
    """float (B, 1, S, S): 1 inside each sample's (h, w) valid region, 0 in the padding.

    ``valid_hw`` is int64 (B, 2). Written with arange comparisons so it exports to ONNX.
    """
    positions = torch.arange(image_size, device=valid_hw.device)
    rows = positions.view(1, image_size, 1) < valid_hw[:, 0].view(-1, 1, 1)
    cols = positions.view(1, 1, image_size) < valid_hw[:, 1].view(-1, 1, 1)
    return (rows & cols).unsqueeze(1).float()


def normalize_uint8(images: torch.Tensor, valid_hw: torch.Tensor | None = None) -> torch.Tensor:
    """uint8 (B, 3, S, S) -> float32 (B, 3, S, S): (x - mean) / std, and 0 outside ``valid_hw``.

    ``valid_hw`` int64 (B, 2) or None (whole image valid). Zero after normalisation is what SAM pads.
    """
    mean = torch.tensor(PIXEL_MEAN, device=images.device).view(1, 3, 1, 1)
    std = torch.tensor(PIXEL_STD, device=images.device).view(1, 3, 1, 1)
    pixels = (images.float() - mean) / std
    if valid_hw is not None:
        pixels = pixels * valid_region_mask(valid_hw, int(images.shape[-1]))
    return pixels


def prompt_uint8(start: torch.Tensor, end: torch.Tensor, prompt: str) -> torch.Tensor:
    """The prompt image uint8 (B, 3, H, W) of letterboxed uint8 start/end (B, 3, H, W); see :data:`PROMPT_MODES`.

    The one prompt builder: the training loop, validation, ``slotnet evaluate``, ``SlotNet.predict``
    and the ONNX graph all get their prompt from here.
    """
    if prompt == "diff":
        return gray_difference_uint8(start, end)
    if prompt == "end":
        return end
    if prompt == "signed":
        return signed_difference_uint8(start, end)
    if prompt == "diff_end":
        return diff_end_start_uint8(start, end)
    raise ValueError(f"unknown prompt mode {prompt!r} (use one of {', '.join(PROMPT_MODES)})")


def upscale_logits(low_res_logits: torch.Tensor, image_size: int) -> torch.Tensor:
    """Low-resolution logits (B, 1, s, s) -> (B, 1, S, S), bilinear (SAM's first postprocess step)."""
    return F.interpolate(low_res_logits.float(), size=(image_size, image_size), mode="bilinear", align_corners=False)


def logits_to_original(
    logits: torch.Tensor, valid_hw: tuple[int, int], original_hw: tuple[int, int], image_size: int
) -> torch.Tensor:
    """Logits (B, 1, s, s) or (B, 1, S, S) -> (B, 1, H, W) at the original size.

    Upscale to S x S, crop the bottom/right padding to ``valid_hw``, resize bilinearly to ``original_hw``.
    """
    if logits.shape[-1] != image_size:
        logits = upscale_logits(logits, image_size)
    cropped = logits[..., : valid_hw[0], : valid_hw[1]]
    if tuple(cropped.shape[-2:]) == tuple(original_hw):
        return cropped
    return F.interpolate(cropped, size=tuple(original_hw), mode="bilinear", align_corners=False)


def images_to_tensor(images: list, device: torch.device | str = "cpu") -> torch.Tensor:
    """Stack numpy uint8 (H, W, 3) images of one size into a uint8 tensor (B, 3, H, W)."""
    import numpy as np

    batch = np.stack([np.ascontiguousarray(image) for image in images])
    return torch.from_numpy(batch).permute(0, 3, 1, 2).contiguous().to(device)
