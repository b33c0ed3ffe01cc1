"""removal ``sdxl``: remove the pick object with diffusers' StableDiffusionXLInpaintPipeline.

Per work unit (one filled slot of one object-centric image)::

    hole    = dilate(object_mask, removal.dilate_px)               bool (H, W)
    prefill = cv2.inpaint | big-lama | nothing   (removal.prefill) at strength ~1 the object comes back otherwise
    gen     = SDXL inpaint(prefill, hole) at a multiple of 8 (long side <= removal.max_side), resized back to (H, W)
    alpha   = feathered hole (removal.feather_px), 1 on the object, 0 outside the hole
    start   = end * (1 - alpha) + gen * alpha                       pixels outside the hole are EXACTLY the end image
    if similarity(start[object], end[object]) > removal.residual_threshold:   the object is still there
        start = removal.fallback (opencv | lama) of the end image   (the paper's second round)

The prompt is built from the scene dict (``bottom`` = the placement object, ``style``) and the
negative prompt names the pick object. One CPU ``torch.Generator`` per unit makes a unit's output
depend only on its seed, also inside a batch (``remove_batch``).
"""
from __future__ import annotations

from typing import Any, ClassVar, Sequence

import cv2
import numpy as np

from datagen import hf
from datagen.removal.lama import load_lama
from datagen.removal.opencv import opencv_fill
from datagen.stage_types import ObjectCentricImage, RemovalResult, SlotAnnotation
from slotnet import hub
from slotnet.config import Config
from slotnet.errors import UserError
from slotnet.imageio import dilate_mask

FILL_CHOICES = ("none", "opencv", "lama")


def feather_alpha(object_mask: np.ndarray, hole: np.ndarray, feather_px: int) -> np.ndarray:
    """float32 (H, W) blend weight of the generated pixels: 1 on the object, a ramp in the dilation band, 0 outside the hole."""
    alpha = hole.astype(np.float32)
    if feather_px > 0:
        size = 2 * int(feather_px) + 1
        alpha = cv2.GaussianBlur(alpha, (size, size), sigmaX=feather_px / 2.0)
    alpha[~hole] = 0.0
    alpha[object_mask] = 1.0
    return alpha


def patch_similarity(a: np.ndarray, b: np.ndarray, region: np.ndarray) -> float:
    """Similarity in [-1, 1] of two RGB uint8 images inside ``region`` (bool (H, W)).

    Pearson correlation of the gray pixels (texture/shape of the object coming back); on a flat
    patch, where correlation is undefined, ``1 - mean |a - b| / 127.5`` (colour coming back).
    """
    if not region.any():
        return 0.0
    gray_a = cv2.cvtColor(a, cv2.COLOR_RGB2GRAY)[region].astype(np.float64)
    gray_b = cv2.cvtColor(b, cv2.COLOR_RGB2GRAY)[region].astype(np.float64)
    std_a, std_b = gray_a.std(), gray_b.std()
    if std_a < 1.0 or std_b < 1.0:
        return float(1.0 - np.abs(gray_a - gray_b).mean() / 127.5)
    return float(((gray_a - gray_a.mean()) * (gray_b - gray_b.mean())).mean() / (std_a * std_b))


def removal_prompts(prompt: dict[str, str], slot: SlotAnnotation) -> tuple[str, str]:
    """(prompt, negative prompt): the empty placement object in the scene's style; negative names the pick object."""
    bottom = (prompt.get("bottom") or "").strip()
    style = (prompt.get("style") or "").strip()
    pick = (slot.object_name or prompt.get("top") or "object").strip()
    text = ", ".join(p for p in (f"an empty {bottom}" if bottom else "an empty slot", "nothing in it", style) if p)
    negative = f"{pick}, a {pick} in the {bottom or 'slot'}, object, clutter, blurry"
    return text, negative


def load_inpaint_pipeline(path: str, vae_path: str | None, dtype: Any, device: str) -> Any:
    """StableDiffusionXLInpaintPipeline from a local folder, once per process per (path, vae, dtype, device)."""

    def load() -> Any:
        from diffusers import AutoencoderKL, StableDiffusionXLInpaintPipeline

        hf.quiet_diffusers()
        kwargs: dict[str, Any] = {**hf.dtype_kwargs(dtype), "add_watermarker": False}
        try:
            if vae_path is not None:
                kwargs["vae"] = hf.from_pretrained(AutoencoderKL, vae_path, **hf.dtype_kwargs(dtype))
            pipe = hf.from_pretrained(StableDiffusionXLInpaintPipeline, path, **kwargs)
        except (OSError, ValueError) as err:
            raise UserError(f"{path}: not a diffusers SDXL inpainting folder ({str(err).splitlines()[0]})") from None
        pipe.set_progress_bar_config(disable=True)
        return pipe.to(device)

    return hf.cached_load(("sdxl_inpaint", path, vae_path, str(dtype), device), load)


class SDXLRemoval:
    """SDXL inpainting of the dilated pick-object mask, with a pre-fill and a second round."""

    name: ClassVar[str] = "sdxl"
    priority: ClassVar[int] = 100
    auto: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Config, context: dict) -> tuple[bool, str]:
        keys: dict[str, str | None] = {"removal.model": cfg.removal.model}
        if cfg.removal.vae:
            keys["removal.vae"] = cfg.removal.vae
        if "lama" in (cfg.removal.prefill, cfg.removal.fallback):
            keys["removal.lama_model"] = cfg.removal.lama_model
        missing = hf.missing_packages("diffusers", "transformers")
        return (False, missing) if missing else hub.check_refs(keys, context)

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        rc = cfg.removal
        for key in ("prefill", "fallback"):
            if rc[key] not in FILL_CHOICES:
                raise UserError(f"removal.{key}={rc[key]!r}: use one of {', '.join(FILL_CHOICES)}")
        if int(rc.steps) < 1 or not 0.0 < float(rc.strength) <= 1.0:
            raise UserError(f"removal.steps must be >= 1 and removal.strength in (0, 1] (got {rc.steps}, {rc.strength})")
        self.device = hf.select_device(rc.device)
        self.dtype = hf.select_dtype(rc.dtype, self.device)
        self.model_path = hub.resolve(rc.model, "removal.model")
        self.vae_path = hub.resolve(rc.vae, "removal.vae") if rc.vae else None
        self.pipe = load_inpaint_pipeline(self.model_path, self.vae_path, self.dtype, self.device)
        self.lama = load_lama(cfg, self.device) if "lama" in (rc.prefill, rc.fallback) else None

    # --- helpers -----------------------------------------------------------------------------------
    def _fill(self, method: str, image: np.ndarray, hole: np.ndarray) -> np.ndarray:
        if method == "opencv":
            return opencv_fill(image, hole)
        if method == "lama":
            assert self.lama is not None
            return self.lama.fill(image, hole)
        return image

    def _prepare(self, image: ObjectCentricImage, slot: SlotAnnotation) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
        """(prefilled end image, hole, working (h, w) as multiples of 8)."""
        hole = dilate_mask(slot.object_mask, int(self.cfg.removal.dilate_px))
        prefilled = self._fill(self.cfg.removal.prefill, image.end_image, hole)
        height, width = hole.shape
        max_side = int(self.cfg.removal.get("max_side", 0) or 0)
        scale = min(1.0, max_side / max(height, width)) if max_side > 0 else 1.0  # SDXL memory grows with area
        return prefilled, hole, (hf.multiple_of(height * scale), hf.multiple_of(width * scale))

    # --- the stage ---------------------------------------------------------------------------------
    def remove(self, image: ObjectCentricImage, slot: SlotAnnotation, prompt: dict[str, str], seed: int) -> RemovalResult:
        """One unit: (H, W, 3) end image + slot -> RemovalResult with the (H, W, 3) start image."""
        return self.remove_batch([(image, slot, prompt, seed)])[0]

    def remove_batch(self, units: Sequence[tuple[ObjectCentricImage, SlotAnnotation, dict[str, str], int]]) -> list[RemovalResult]:
        """Several units; those with the same working size share one pipeline call (one generator each)."""
        prepared = [self._prepare(image, slot) for image, slot, _, _ in units]
        generated: list[np.ndarray | None] = [None] * len(units)
        groups: dict[tuple[int, int], list[int]] = {}
        for i, (_, _, work) in enumerate(prepared):
            groups.setdefault(work, []).append(i)
        batch_size = max(1, int(self.cfg.removal.batch_size))
        for (work_h, work_w), members in groups.items():
            for start in range(0, len(members), batch_size):
                chunk = members[start:start + batch_size]
                texts = [removal_prompts(units[i][2], units[i][1]) for i in chunk]
                images = [hf.to_pil(cv2.resize(prepared[i][0], (work_w, work_h), interpolation=cv2.INTER_AREA)) for i in chunk]
                masks = [hf.to_pil(cv2.resize(prepared[i][1].astype(np.uint8) * 255, (work_w, work_h), interpolation=cv2.INTER_NEAREST))
                         for i in chunk]
                out = self.pipe(
                    prompt=[t for t, _ in texts], negative_prompt=[n for _, n in texts], image=images, mask_image=masks,
                    height=work_h, width=work_w, num_inference_steps=int(self.cfg.removal.steps),
                    strength=float(self.cfg.removal.strength), guidance_scale=float(self.cfg.removal.guidance),
                    generator=[hf.cpu_generator(units[i][3]) for i in chunk], output_type="np",
                ).images
                hf.check_finite(np.asarray(out), f"removal sdxl ({units[chunk[0]][0].source_id})")
                for i, img in zip(chunk, hf.np_output_to_uint8(np.asarray(out)), strict=True):
                    generated[i] = img
        return [self._finish(units[i][0], units[i][1], prepared[i][1], generated[i], units[i][3]) for i in range(len(units))]

    def _finish(self, image: ObjectCentricImage, slot: SlotAnnotation, hole: np.ndarray, gen: np.ndarray | None,
                seed: int) -> RemovalResult:
        assert gen is not None
        end = image.end_image
        height, width = hole.shape
        if gen.shape[:2] != (height, width):
            gen = cv2.resize(gen, (width, height), interpolation=cv2.INTER_CUBIC)
        alpha = feather_alpha(slot.object_mask, hole, int(self.cfg.removal.feather_px))[..., None]
        blended = (end.astype(np.float32) * (1.0 - alpha) + gen.astype(np.float32) * alpha).round().astype(np.uint8)
        start = np.where(hole[..., None], blended, end)  # exact paste-back outside the hole
        similarity = patch_similarity(start, end, slot.object_mask)
        fallback_used = None
        if similarity > float(self.cfg.removal.residual_threshold) and self.cfg.removal.fallback != "none":
            fallback_used = self.cfg.removal.fallback
            start = self._fill(fallback_used, end, hole)
        info: dict[str, Any] = {
            "backend": self.name, "model": self.cfg.removal.model, "model_path": self.model_path,
            "vae": self.cfg.removal.vae, "steps": int(self.cfg.removal.steps), "strength": float(self.cfg.removal.strength),
            "guidance": float(self.cfg.removal.guidance), "prefill": self.cfg.removal.prefill,
            "residual_similarity": round(similarity, 4), "fallback": fallback_used, "seed": int(seed),
            "dtype": str(self.dtype).replace("torch.", ""), "device": self.device,
        }
        if fallback_used == "lama" and self.lama is not None:
            info["lama_model"] = self.lama.path
        return RemovalResult(start_image=start, info=info)


BACKEND = SDXLRemoval
