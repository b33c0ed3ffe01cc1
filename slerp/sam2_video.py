"""transformers ``Sam2VideoModel`` run on a short list of frames, shared by ``reid.backend=sam2`` and
``demo.track_backend=sam2``.

The processors need torchvision (absent here), so the frames are prepared as SAM2's processor does:
resized to the model's square ``image_size``, scaled to [0, 1] and normalised with the ImageNet
mean/std. Mask prompts go on frame 0, one object id each; :meth:`Sam2Video.propagate` runs the
frames in order (the memory of the earlier frames carries each object along) and gives each
object's mask on the last frame, resized back with ``torch.nn.functional.interpolate``.
"""
from __future__ import annotations

from typing import Any

import cv2
import numpy as np

IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], np.float32)


class Sam2Video:
    """A loaded ``Sam2VideoModel`` (from the local folder or hub id ``reference`` of config key ``key``)."""

    def __init__(self, cfg: Any, reference: Any, key: str) -> None:
        from transformers import Sam2VideoModel

        from slerp.hf import model_path, torch_device

        self.device = torch_device(cfg)
        self.model = Sam2VideoModel.from_pretrained(model_path(reference, key)).to(self.device).eval()
        size = self.model.config.image_size
        self.size = int(size[0] if isinstance(size, (list, tuple)) else size)

    def frame(self, image: np.ndarray) -> np.ndarray:
        """float32 (3, S, S): one RGB uint8 frame as SAM2's processor prepares it."""
        resized = cv2.resize(image, (self.size, self.size), interpolation=cv2.INTER_LINEAR)
        return ((resized.astype(np.float32) / 255.0 - IMAGENET_MEAN) / IMAGENET_STD).transpose(2, 0, 1)

    def propagate(self, frames: list[np.ndarray], prompts: dict[int, np.ndarray],
                  shape: tuple[int, int]) -> dict[int, tuple[np.ndarray, float]]:
        """``{object id: (bool mask (H, W) on the last frame, object score in [0, 1])}`` for each id whose
        mask prompt on ``frames[0]`` is not empty; ``shape`` is the size of the masks returned."""
        import torch
        from transformers.models.sam2_video.modeling_sam2_video import Sam2VideoInferenceSession

        prompts = {obj_id: mask for obj_id, mask in prompts.items() if mask.any()}
        if not prompts or len(frames) < 1:
            return {}
        video = torch.from_numpy(np.stack([self.frame(f) for f in frames]))
        session = Sam2VideoInferenceSession(video=video, video_height=self.size, video_width=self.size, inference_device=self.device,
                                            inference_state_device=self.device, video_storage_device=self.device, dtype=torch.float32)
        for obj_id, mask in prompts.items():
            square = cv2.resize(mask.astype(np.float32), (self.size, self.size), interpolation=cv2.INTER_LINEAR) >= 0.5
            session.add_mask_inputs(session.obj_id_to_idx(obj_id), 0, torch.from_numpy(square)[None, None].float())
        session.obj_with_new_inputs = list(prompts)
        with torch.inference_mode():
            for out in self.model.propagate_in_video_iterator(session, start_frame_idx=0):
                last = out
        logits = torch.nn.functional.interpolate(last.pred_masks.float(), size=shape, mode="bilinear", align_corners=False)[:, 0]
        scores = torch.sigmoid(last.object_score_logits.float().reshape(-1)).cpu().numpy()
        return {obj_id: ((logits[row] > 0).cpu().numpy(), float(scores[row])) for row, obj_id in enumerate(session.obj_ids)}
