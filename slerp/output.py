"""Writing a placement: masks as PNGs, ``result.json`` (paths relative to OUT) and ``overlay.jpg``.

    {"robot_object_mask": "object.png",
     "slots": [{"mask": "slot_0.png", "transform": [[4x4]] or null, "position": [x, y, z] (metres),
                "quaternion_xyzw": [x, y, z, w], "placed_centroid": [x, y, z], "base": {...} with extrinsics.json,
                "inliers": N, "score": S, "reason": ..}, ...],
     "human": {"slot_mask": "human_slot.png", "object_mask": "human_object.png", "end_object_mask": "human_end_object.png"},
     "backends": {...}, "models": {...}, ...}
The demonstrated slot comes first in ``slots``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from slerp.geometry import apply_transform, project_points, rotation_to_quaternion, to_base_frame
from slerp.place import Placement, robot_object_points
from slerp.scene import Scene
from slotnet.errors import UserError
from slotnet.imageio import write_image

OBJECT_COLOR = (255, 176, 0)  # yellow-orange, as in the paper's figures
SLOT_COLOR = (255, 0, 0)
PLACED_COLORS = ((0, 255, 0), (0, 200, 255), (255, 0, 255), (120, 255, 120), (255, 255, 255))


def tint(image: np.ndarray, mask: np.ndarray, color: tuple[int, int, int], alpha: float) -> np.ndarray:
    """RGB uint8 with ``mask`` tinted and outlined in ``color``."""
    out = image.copy()
    if mask.any():
        out[mask] = (image[mask].astype(np.float32) * (1 - alpha) + np.float32(color) * alpha).round().astype(np.uint8)
        contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(out, contours, -1, color, thickness=max(1, round(max(image.shape[:2]) / 400)))
    return out


def render_overlay(placement: Placement, scene: Scene, alpha: float) -> np.ndarray:
    """The robot view with the object (yellow), the slots (red) and the transformed object points
    projected for every slot with a transform (paper Fig. 6, bottom row): RGB uint8 (H, W, 3)."""
    image = scene.images["robot"]
    out = tint(image, placement.robot_object_mask, OBJECT_COLOR, alpha)
    for slot in placement.slots:
        out = tint(out, slot.mask, SLOT_COLOR, alpha * 0.6)
    points = robot_object_points(placement, scene)
    if len(points) > 20000:
        points = points[np.linspace(0, len(points) - 1, 20000).astype(np.int64)]
    h, w = image.shape[:2]
    for index, slot in enumerate(placement.slots):
        if slot.transform is None or len(points) == 0:
            continue
        pixels, in_front = project_points(apply_transform(slot.transform, points), scene.camera("robot"))
        cols = np.rint(pixels[in_front, 0]).astype(np.int64)
        rows = np.rint(pixels[in_front, 1]).astype(np.int64)
        keep = (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
        color = np.array(PLACED_COLORS[min(index, len(PLACED_COLORS) - 1)], np.float32)
        out[rows[keep], cols[keep]] = (out[rows[keep], cols[keep]] * 0.3 + color * 0.7).astype(np.uint8)
    return out


def pose_fields(transform: np.ndarray | None, centroid: np.ndarray | None) -> dict[str, Any]:
    """The 4x4 with its translation (``position``) and rotation as a quaternion, and where the object's centroid goes."""
    if transform is None:
        return {"transform": None, "position": None, "quaternion_xyzw": None, "placed_centroid": None}
    placed = None if centroid is None else [round(float(v), 6) for v in apply_transform(transform, centroid[None])[0]]
    return {"transform": [[float(v) for v in row] for row in transform],
            "position": [round(float(v), 6) for v in transform[:3, 3]],
            "quaternion_xyzw": [round(float(v), 6) for v in rotation_to_quaternion(transform[:3, :3])],
            "placed_centroid": placed}


def placement_json(placement: Placement, scene: Scene) -> dict[str, Any]:
    slots = []
    points = robot_object_points(placement, scene)
    centroid = points.mean(axis=0) if len(points) else None
    extrinsics = scene.extra.get("extrinsics")
    for index, slot in enumerate(placement.slots):
        entry = {"mask": f"slot_{index}.png", **pose_fields(slot.transform, centroid)}
        if extrinsics is not None:
            base = None if slot.transform is None else to_base_frame(slot.transform, extrinsics)
            entry["base"] = pose_fields(base, None if centroid is None else apply_transform(extrinsics, centroid[None])[0])
        slots.append({
            **entry,
            "inliers": int(slot.inliers),
            "score": round(float(slot.score), 6),
            "reason": slot.reason,
            "fits": slot.fits,
        })
    return {
        "scene": str(scene.folder),
        "robot_object_mask": "object.png",
        "object_score": round(placement.object_score, 6),
        "slots": slots,
        "human": {"slot_mask": "human_slot.png", "object_mask": "human_object.png", "end_object_mask": "human_end_object.png",
                  "sources": placement.demonstration.sources, "slot_score": placement.demonstration.slot_score},
        "backends": placement.backends,
        "backend_reasons": placement.backend_reasons,
        "models": placement.models,
        "depth": {"estimated_frames": placement.depth_estimated,
                  "scale": "estimated" if placement.depth_estimated else "measured"},
        "frame": "robot camera (x right, y down, z forward), metres",
        "base_frame": "extrinsics.json camera_to_base" if extrinsics is not None else None,
        "video": placement.video,
        "tray": placement.tray,
        "notes": placement.notes,
        "timings_s": placement.timings_s,
    }


def write_placement(placement: Placement, scene: Scene, out: str | Path, overlay_alpha: float = 0.5) -> dict[str, Any]:
    """Write every output file into ``out`` (created); returns the result dict."""
    from slotnet.evaluate import write_json

    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UserError(f"--out {out}: cannot create the folder ({err.strerror})") from None
    write_image(out / "object.png", placement.robot_object_mask)
    for index, slot in enumerate(placement.slots):
        write_image(out / f"slot_{index}.png", slot.mask)
    for stale in out.glob("slot_*.png"):  # from an earlier run that found more slots
        suffix = stale.stem[len("slot_"):]
        if suffix.isdigit() and int(suffix) >= len(placement.slots):
            stale.unlink()
    demo = placement.demonstration
    write_image(out / "human_slot.png", demo.slot_mask)
    write_image(out / "human_object.png", demo.object_mask)
    write_image(out / "human_end_object.png", demo.end_object_mask)
    write_image(out / "overlay.jpg", render_overlay(placement, scene, overlay_alpha))
    result = placement_json(placement, scene)
    write_json(out / "result.json", result)  # last: its presence means the folder is complete
    return result
