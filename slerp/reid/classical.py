"""``reid.backend=classical``: keypoints + homography carry the human masks into the robot view.

Object: SIFT keypoints on the human object mask are matched (ratio test, mutual check) against the
whole robot image; a RANSAC homography maps the human object mask (warped as a float image and cut
at 0.5, so its edge is sub-pixel) into the robot view. Demonstrated slot: the same with the
keypoints of a context disc around the slot (slot size x ``reid.slot_context``, without the object):
similar slots look alike, so the slot is located by its surroundings, not by its own look.
"""
from __future__ import annotations

from typing import Any, ClassVar

import cv2
import numpy as np

from slerp.features import match_descriptors, sift_features
from slerp.types import Reidentification, within_distance
from slotnet.imageio import dilate_mask


def warp_mask(mask: np.ndarray, homography: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """bool (h, w) -> bool (H, W) through a 3x3 homography (bilinear on the 0/1 image, cut at 0.5)."""
    warped = cv2.warpPerspective(mask.astype(np.float32), homography, (shape[1], shape[0]), flags=cv2.INTER_LINEAR)
    return warped >= 0.5


def slot_size(mask: np.ndarray) -> float:
    """sqrt of the mask area, px."""
    return float(np.sqrt(max(int(mask.sum()), 1)))


class ClassicalReid:
    name: ClassVar[str] = "classical"
    priority: ClassVar[int] = 10
    auto: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return True, "SIFT + homography (no weights)"

    def __init__(self, cfg: Any) -> None:
        self.cfg = cfg.reid
        self.max_features = int(cfg.reid.max_features)

    def _locate(self, human_points: np.ndarray, human_desc: np.ndarray, robot_points: np.ndarray, robot_desc: np.ndarray,
                what: str) -> tuple[np.ndarray | None, int, str]:
        pairs, _ = match_descriptors(human_desc, robot_desc, float(self.cfg.ratio), True)
        need = int(self.cfg.min_matches)
        if len(pairs) < max(need, 4):
            return None, len(pairs), f"{what}: {len(pairs)} keypoint matches < {max(need, 4)} needed"
        src = human_points[pairs[:, 0]].reshape(-1, 1, 2)
        dst = robot_points[pairs[:, 1]].reshape(-1, 1, 2)
        homography, inliers = cv2.findHomography(src, dst, cv2.RANSAC, float(self.cfg.ransac_px), maxIters=5000, confidence=0.999)
        count = int(inliers.sum()) if inliers is not None else 0
        if homography is None or count < need:
            return None, count, f"{what}: {count} homography inliers < {need} needed"
        return homography, count, f"{what}: {count} homography inliers of {len(pairs)} matches"

    def reidentify(self, human_image: np.ndarray, human_object_mask: np.ndarray, human_slot_mask: np.ndarray,
                   robot_image: np.ndarray) -> Reidentification:
        shape = robot_image.shape[:2]
        notes: list[str] = []
        robot_points, robot_desc = sift_features(robot_image, max_features=self.max_features)
        human_points, human_desc = sift_features(human_image, max_features=self.max_features)
        hp = np.rint(human_points).astype(np.int64)

        def inside(mask: np.ndarray) -> np.ndarray:
            return mask[np.clip(hp[:, 1], 0, mask.shape[0] - 1), np.clip(hp[:, 0], 0, mask.shape[1] - 1)]

        object_mask = np.zeros(shape, bool)
        object_score = 0.0
        sel = inside(dilate_mask(human_object_mask, 2)) if human_object_mask.any() else np.zeros(len(hp), bool)
        homography, count, note = self._locate(human_points[sel], human_desc[sel], robot_points, robot_desc, "object")
        notes.append(note)
        if homography is not None:
            object_mask = warp_mask(human_object_mask, homography, shape)
            object_score = count / max(int(sel.sum()), 1)

        slot_mask = np.zeros(shape, bool)
        slot_score = 0.0
        if human_slot_mask.any():
            context = within_distance(human_slot_mask, float(self.cfg.slot_context) * slot_size(human_slot_mask))
            context &= ~dilate_mask(human_object_mask, 4)
            sel = inside(context)
            rp = np.rint(robot_points).astype(np.int64)
            off_object = ~dilate_mask(object_mask, 4)[np.clip(rp[:, 1], 0, shape[0] - 1), np.clip(rp[:, 0], 0, shape[1] - 1)]
            homography, count, note = self._locate(human_points[sel], human_desc[sel], robot_points[off_object],
                                                   robot_desc[off_object], "slot")
            notes.append(note)
            if homography is not None:
                slot_mask = warp_mask(human_slot_mask, homography, shape)
                slot_score = count / max(int(sel.sum()), 1)
        else:
            notes.append("slot: the human slot mask is empty")
        return Reidentification(object_mask, slot_mask, float(object_score), float(slot_score), notes)


BACKEND = ClassicalReid
