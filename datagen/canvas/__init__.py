"""Canvas stage: place the object-centric crop on a ``canvas.size``² canvas with one affine
transform, composite START and END on one background, then give the pair its style.

Modules, in the order data flows:

* :mod:`~datagen.canvas.settings`: the ``canvas.*`` keys (:class:`CanvasSettings`, built once per process);
* :mod:`~datagen.canvas.geometry`: the crop -> canvas affine (:class:`CanvasTransform`, every
  parameter written to the sample json), its sampling and the ROI warps: images bilinear, alpha
  bilinear, masks nearest (a mask stays exactly binary);
* :mod:`~datagen.canvas.composite`: the placed crop (:class:`PlacedCrop`), START and END on the same
  background, and the :class:`PlacedPair` every style step works on;
* :mod:`~datagen.canvas.paste`: objects pasted on the free table; the clutter (copies of the pick
  object and smaller copies of the placement object, in BOTH frames, never over the placed object);
* :mod:`~datagen.canvas.video`: the ``"video"`` style (a human demonstration): the pick object also lies
  elsewhere in START: on the free table, on the placement object away from the slot, in another slot
  (END then shows that slot empty) or half out of view at the frame edge (``canvas.video_where``).
  The share is ``canvas.video_fraction``; the per-sample choice is ``derive_fraction(seed, "style")``.
  Otherwise ``"removal"`` (the paper's synthetic data): START is END with the pick object gone;
* :mod:`~datagen.canvas.camera`: the scene's light in BOTH frames alike (a smooth lighting gradient, a
  soft cast shadow, specular glare, defocus blur) and the camera's motion blur, drawn INDEPENDENTLY
  for START and END;
* :mod:`~datagen.canvas.jitter`: the camera's photometric jitter, per frame (exposure, white
  balance, sensor noise and JPEG, ``canvas.photometric_jitter``);
* :mod:`~datagen.canvas.style`: :func:`apply_style`, the steps above in order, every draw from the
  unit seed, every choice recorded.

The slot and object masks are never touched by the style: they stay the exact warps of the source masks.
"""
from __future__ import annotations

from datagen.canvas.camera import (
    LightGain,
    defocus,
    defocus_factor,
    differing_box,
    light_frame,
    light_pair,
    line_kernel,
    motion_blur,
    scene_light,
)
from datagen.canvas.composite import NO_CHANGE, PlacedCrop, PlacedPair, composite_pair, start_change_box, warp_crop
from datagen.canvas.geometry import (
    CanvasTransform,
    Roi,
    affine_matrix,
    bbox_roi,
    blend,
    full_mask,
    object_box,
    paste_roi,
    roi_matrix,
    sample_transform,
    stack_masks,
    sub_roi,
    transform_points,
    warp_alpha,
    warp_image,
    warp_mask_stack,
    warp_masks,
)
from datagen.canvas.jitter import noise_bank, noise_normals, photometric_jitter
from datagen.canvas.paste import cutout, free_table, paste_clutter, paste_free
from datagen.canvas.settings import (
    STYLES,
    VIDEO_WHERE,
    CameraSettings,
    CanvasSettings,
    LightSettings,
    PlacementSettings,
    StyleSettings,
)
from datagen.canvas.style import apply_style
from datagen.canvas.video import (
    edge_centres,
    keepout_mask,
    move_from_other_slot,
    place_object_elsewhere,
    place_pick_object_in_start,
    sample_style,
    video_where_order,
)

__all__ = [
    "NO_CHANGE", "STYLES", "VIDEO_WHERE", "CameraSettings", "CanvasSettings", "CanvasTransform", "LightGain", "LightSettings", "PlacedCrop",
    "PlacedPair", "PlacementSettings", "Roi", "StyleSettings", "affine_matrix", "apply_style", "bbox_roi", "blend",
    "defocus", "defocus_factor", "composite_pair", "cutout", "differing_box", "edge_centres", "free_table", "full_mask",
    "keepout_mask", "light_frame", "light_pair", "line_kernel", "motion_blur", "move_from_other_slot", "noise_bank", "noise_normals",
    "object_box",
    "paste_clutter", "paste_free", "paste_roi", "photometric_jitter", "place_object_elsewhere",
    "place_pick_object_in_start", "roi_matrix", "sample_style", "sample_transform", "scene_light", "stack_masks",
    "start_change_box", "sub_roi", "transform_points", "video_where_order", "warp_alpha", "warp_crop", "warp_image", "warp_mask_stack",
    "warp_masks",
]
