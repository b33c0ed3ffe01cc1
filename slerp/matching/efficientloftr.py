"""``matching.backend=efficientloftr``: transformers ``EfficientLoFTRForKeypointMatching`` (detector-free
semi-dense matching) from ``matching.efficientloftr_model``.

The model's backbone, attention, coarse matching and fine feature fusion run as they are; the
pairing and the two fine refinement stages are written here, because in transformers 5.27
``EfficientLoFTRForKeypointMatching.forward`` gets three things wrong once a batch dimension is
added to the original code (each checked on a tiny random model):

* pairing: row 0 of its coarse output holds, at index j, the image-0 cell matched to image-1 cell j,
  and row 1, at index i, the image-1 cell matched to image-0 cell i; the fine stage and
  ``post_process_keypoint_matching`` pair the two rows entry by entry, which joins two different
  matches whenever a match changes the cell order (coarse pairs (5, 12), (188, 43), (62, 188) come
  out as (5, 12), (188, 188), (62, 43));
* the first fine stage gathers the window offset along the match dimension instead of the window
  dimension, so every point gets the offset of window pixel 0;
* its dual softmax runs over (matches, window 0) instead of over (window 0, window 1).

Here each mutual coarse pair (i, j) takes the fine window of cell i in image 0 and of cell j in
image 1; stage 1 is the dual-softmax argmax over the two windows, stage 2 the soft-argmax over the
3 x 3 neighbourhood in image 1 (the original EfficientLoFTR's fine matching), with the model's
``fine_matching_slice_dim`` and ``fine_matching_regress_temperature``. Window offsets keep the
model's convention (``- kernel // 2 + 0.5`` from the coarse corner), which its training used.
``matching.patch_side`` must be a multiple of 32 (coarse stride 8 x attention aggregation 4).
"""
from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from slerp.hf import local_model_dir
from slerp.matching.learned import LearnedMatcher
from slotnet.errors import UserError

LOFTR_MULTIPLE = 32


def coarse_pairs(matched_indices: Any, matching_scores: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mutual coarse matches of one pair: (cells of image 0 (M,), cells of image 1 (M,), scores (M,)).

    ``matched_indices`` / ``matching_scores`` (2, N) as ``EfficientLoFTRForKeypointMatching._coarse_matching``
    returns them for one batch element: row 0 at index j holds the image-0 cell matched to image-1 cell j.
    """
    row0 = matched_indices[0].cpu().numpy()
    scores = matching_scores[0].float().cpu().numpy()
    cells_1 = np.flatnonzero(row0 > -1)
    return row0[cells_1].astype(np.int64), cells_1.astype(np.int64), scores[cells_1].astype(np.float64)


def refine_pairs(config: Any, window_0: Any, window_1: Any, corners: Any) -> Any:
    """The two fine stages on M coarse pairs -> canvas pixels (2, M, 2).

    ``window_0`` (M, k*k, c): fine features of each pair's image-0 cell; ``window_1`` (M, (k+2)^2, c):
    of its image-1 cell with a one-pixel ring; ``corners`` (2, M, 2): the coarse cells' pixel corners (x, y).
    Fine features are at full canvas resolution (fine scale 1).
    """
    import torch

    count, area, channels = window_0.shape
    kernel = int(round(area**0.5))
    slice_dim = int(config.fine_matching_slice_dim)
    first_0, second_0 = window_0[..., :channels - slice_dim], window_0[..., channels - slice_dim:]
    first_1, second_1 = window_1[..., :channels - slice_dim], window_1[..., channels - slice_dim:]
    # stage 1: dual softmax between the two windows, best (image-0 pixel, image-1 pixel) pair
    scores = (first_0 / first_0.shape[-1] ** 0.5) @ (first_1 / first_1.shape[-1] ** 0.5).transpose(-1, -2)
    confidence = torch.softmax(scores, dim=1) * torch.softmax(scores, dim=2)  # (M, k*k, (k+2)^2)
    confidence = confidence.reshape(count, area, kernel + 2, kernel + 2)[..., 1:-1, 1:-1].reshape(count, area * area)
    best = confidence.argmax(dim=-1)
    pixel_0, pixel_1 = best // area, best % area  # window indices, row-major (y * k + x)
    steps = torch.arange(kernel, device=window_0.device, dtype=window_0.dtype) - kernel // 2 + 0.5
    offsets = torch.stack(torch.meshgrid(steps, steps, indexing="xy"), dim=-1).reshape(area, 2)  # (x, y)
    points_0 = corners[0] + offsets[pixel_0]
    points_1 = corners[1] + offsets[pixel_1]
    # stage 2: soft-argmax of image 0's pixel feature over the 3 x 3 around image 1's pixel
    rows = torch.arange(count, device=window_0.device)
    query = second_0[rows, pixel_0]  # (M, slice_dim)
    similarity = torch.einsum("mc,mrc->mr", query, second_1 / slice_dim**0.5).reshape(count, kernel + 2, kernel + 2)
    centre_y, centre_x = pixel_1 // kernel + 1, pixel_1 % kernel + 1  # in the ringed window
    ring = torch.arange(-1, 2, device=window_0.device)
    neighbourhood = similarity[rows[:, None, None], (centre_y[:, None] + ring)[:, :, None], (centre_x[:, None] + ring)[:, None, :]]
    heat = torch.softmax(neighbourhood.reshape(count, 9) / float(config.fine_matching_regress_temperature), dim=-1)
    heat = heat.reshape(count, 3, 3)
    shift = torch.stack([(heat.sum(dim=1) * ring).sum(-1), (heat.sum(dim=2) * ring).sum(-1)], dim=-1)
    return torch.stack([points_0, points_1 + shift])


def match_canvas(model: Any, pixel_values: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """EfficientLoFTR on a (1, 2, 3, H, W) pair -> canvas pixels of image 0 (M, 2), of image 1 (M, 2), scores (M,)."""
    import torch

    hidden = int(model.config.hidden_size)
    with torch.inference_mode():
        features = model.efficientloftr(pixel_values).feature_maps
        coarse = features[0]  # (1, 2, C, h, w)
        coarse_h, coarse_w = coarse.shape[-2:]
        coarse_scale = pixel_values.shape[-2] / coarse_h
        _, scores, matched = model._coarse_matching(coarse, coarse_scale)
        cells_0, cells_1, pair_scores = coarse_pairs(matched[0], scores[0])
        if len(cells_0) == 0:
            empty = np.zeros((0, 2))
            return empty, empty, np.zeros(0)
        fine_0, fine_1 = model.refinement_layer(coarse / hidden**0.5, features[1:])  # (1, h*w, k*k | (k+2)^2, c)
        if fine_0.shape[-2] != int(model.config.fine_kernel_size) ** 2:
            raise UserError(f"matching.efficientloftr_model: fine windows of {fine_0.shape[-2]} pixels, "
                            f"expected fine_kernel_size^2 = {int(model.config.fine_kernel_size) ** 2}")
        index_0 = torch.from_numpy(cells_0).to(fine_0.device)
        index_1 = torch.from_numpy(cells_1).to(fine_1.device)
        corners = torch.stack([torch.stack([index_0 % coarse_w, index_0 // coarse_w], -1),
                               torch.stack([index_1 % coarse_w, index_1 // coarse_w], -1)]).to(fine_0.dtype) * coarse_scale
        points = refine_pairs(model.config, fine_0[0, index_0], fine_1[0, index_1], corners).double().cpu().numpy()
    return points[0], points[1], pair_scores


class EfficientLoftrMatcher(LearnedMatcher):
    name: ClassVar[str] = "efficientloftr"
    priority: ClassVar[int] = 90
    auto: ClassVar[bool] = True
    model_class = "EfficientLoFTRForKeypointMatching"
    model_key = "efficientloftr_model"

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return local_model_dir(cfg.matching.efficientloftr_model, "matching.efficientloftr_model", context)

    def __init__(self, cfg: Any) -> None:
        side = int(cfg.matching.patch_side)
        if side < LOFTR_MULTIPLE or side % LOFTR_MULTIPLE:
            raise UserError(f"matching.patch_side={side}: efficientloftr needs a multiple of {LOFTR_MULTIPLE}")
        super().__init__(cfg)

    def canvas_matches(self, pixel_values: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return match_canvas(self.model, pixel_values)


BACKEND = EfficientLoftrMatcher
