"""``reid.backend=sam2``: the paper's two-frame video {human_start, robot} through transformers
``Sam2VideoModel`` (from ``reid.model``).

Frame 0 is human_start with the object mask (object id 1) and the slot mask (object id 2) as mask
prompts; SAM2 propagates both to frame 1, the robot view. The processors need torchvision (absent
here), so the frames are prepared as SAM2's processor does: resized to the model's square
``image_size``, scaled to [0, 1] and normalised with the ImageNet mean/std; the low-resolution mask
logits are resized back to the robot image with ``torch.nn.functional.interpolate``.
"""
from __future__ import annotations

from typing import Any, ClassVar

import cv2
import numpy as np

from slerp.hf import local_model_dir
from slerp.types import Reidentification

IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], np.float32)
OBJECT_ID, SLOT_ID = 1, 2


class Sam2Reid:
    name: ClassVar[str] = "sam2"
    priority: ClassVar[int] = 100
    auto: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return local_model_dir(cfg.reid.model, "reid.model", context)

    def __init__(self, cfg: Any) -> None:
        from transformers import Sam2VideoModel

        from slerp.hf import model_path, torch_device

        self.device = torch_device(cfg)
        self.model = Sam2VideoModel.from_pretrained(model_path(cfg.reid.model, "reid.model")).to(self.device).eval()
        size = self.model.config.image_size
        self.size = int(size[0] if isinstance(size, (list, tuple)) else size)

    def _frame(self, image: np.ndarray) -> np.ndarray:
        resized = cv2.resize(image, (self.size, self.size), interpolation=cv2.INTER_LINEAR)
        return ((resized.astype(np.float32) / 255.0 - IMAGENET_MEAN) / IMAGENET_STD).transpose(2, 0, 1)

    def reidentify(self, human_image: np.ndarray, human_object_mask: np.ndarray, human_slot_mask: np.ndarray,
                   robot_image: np.ndarray) -> Reidentification:
        import torch
        from transformers.models.sam2_video.modeling_sam2_video import Sam2VideoInferenceSession

        shape = robot_image.shape[:2]
        video = torch.from_numpy(np.stack([self._frame(human_image), self._frame(robot_image)]))
        session = Sam2VideoInferenceSession(video=video, video_height=self.size, video_width=self.size, inference_device=self.device,
                                            inference_state_device=self.device, video_storage_device=self.device, dtype=torch.float32)
        prompted, notes = [], []
        for obj_id, mask, what in ((OBJECT_ID, human_object_mask, "object"), (SLOT_ID, human_slot_mask, "slot")):
            if not mask.any():
                notes.append(f"{what}: the human mask is empty")
                continue
            square = cv2.resize(mask.astype(np.float32), (self.size, self.size), interpolation=cv2.INTER_LINEAR) >= 0.5
            session.add_mask_inputs(session.obj_id_to_idx(obj_id), 0, torch.from_numpy(square)[None, None].float())
            prompted.append(obj_id)
        masks = {OBJECT_ID: np.zeros(shape, bool), SLOT_ID: np.zeros(shape, bool)}
        scores = {OBJECT_ID: 0.0, SLOT_ID: 0.0}
        if prompted:
            session.obj_with_new_inputs = list(prompted)
            with torch.inference_mode():
                self.model(inference_session=session, frame_idx=0)
                out = self.model(inference_session=session, frame_idx=1)
            logits = torch.nn.functional.interpolate(out.pred_masks.float(), size=shape, mode="bilinear", align_corners=False)[:, 0]
            object_scores = torch.sigmoid(out.object_score_logits.float().reshape(-1)).cpu().numpy()
            for row, obj_id in enumerate(session.obj_ids):
                masks[obj_id] = (logits[row] > 0).cpu().numpy()
                scores[obj_id] = float(object_scores[row])
                notes.append(f"{'object' if obj_id == OBJECT_ID else 'slot'}: SAM2 object score {scores[obj_id]:.3f}, "
                             f"{int(masks[obj_id].sum())} px")
        return Reidentification(masks[OBJECT_ID], masks[SLOT_ID], scores[OBJECT_ID], scores[SLOT_ID], notes)


BACKEND = Sam2Reid
