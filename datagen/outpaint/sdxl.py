"""outpaint ``sdxl``: the diffusers outpainting recipe (ControlNet + SDXL + ZoeDepth), as in the paper.

For one canvas (S, S) with the placed end crop and its alpha::

    white   = object on a white canvas (the "neutral canvas")                    (S, S, 3)
    depth   = ZoeDepth(white), resized with F.interpolate, 2/85 percentile
              normalised and inverted (near = bright, as the zoe-depth ControlNet expects)
    pass 1  = StableDiffusionXLControlNetPipeline(outpaint.model) with
              [inpaint ControlNet (image: white), depth ControlNet (image: depth)]
              conditioning scales outpaint.inpaint_scale / depth_scale,
              guidance ends outpaint.inpaint_guidance_end / depth_guidance_end
    paste   = object pasted back with its alpha
    pass 2  = StableDiffusionXLInpaintPipeline(outpaint.refine_model) on the background,
              mask blurred by outpaint.refine_blur_px, strength outpaint.refine_strength,
              blended with the same blurred mask
    paste   = object pasted back again -> the full end image (S, S, 3)

``outpaint.steps`` is the step count of both passes. The pipeline composites the start crop on
the returned image, so start and end backgrounds are pixel-identical. ``outpaint_batch`` runs
several canvases through one pipeline call per pass (one CPU generator per canvas).
"""
from __future__ import annotations

from typing import Any, ClassVar, Sequence

import cv2
import numpy as np

from datagen import hf
from datagen.removal.sdxl import load_inpaint_pipeline
from slotnet import hub
from slotnet.config import Config
from slotnet.errors import UserError

MODEL_KEYS = ("model", "controlnet_inpaint", "controlnet_depth", "depth_model", "refine_model")
NEGATIVE_PROMPT = "blurry, lowres, text, watermark, deformed, cropped, floating objects, bad anatomy"
NEUTRAL_VALUE = 255  # the recipe's white canvas: the inpaint ControlNet fills white areas


def outpaint_prompt(prompt: dict[str, str]) -> tuple[str, str]:
    """(prompt for CLIP encoder 1, prompt_2 for encoder 2): background first (CLIP truncates at 77 tokens)."""
    background = (prompt.get("background") or "").strip()
    style = (prompt.get("style") or "").strip()
    objects = (prompt.get("objects") or "").strip()
    return ", ".join(p for p in (background, style) if p), ", ".join(p for p in (style, objects) if p)


def neutral_canvas(canvas_end: np.ndarray, canvas_alpha: np.ndarray) -> np.ndarray:
    """The placed object on a white canvas: uint8 (S, S, 3)."""
    alpha = canvas_alpha[..., None].astype(np.float32)
    return (canvas_end.astype(np.float32) * alpha + NEUTRAL_VALUE * (1.0 - alpha)).round().astype(np.uint8)


def paste_object(background: np.ndarray, canvas_end: np.ndarray, canvas_alpha: np.ndarray) -> np.ndarray:
    """Alpha-composite the placed object over ``background``; pixels with alpha 1 are exactly ``canvas_end``."""
    alpha = canvas_alpha[..., None].astype(np.float32)
    out = (canvas_end.astype(np.float32) * alpha + background.astype(np.float32) * (1.0 - alpha)).round().astype(np.uint8)
    return np.where(alpha >= 1.0, canvas_end, out)


def depth_to_control(depth: np.ndarray) -> np.ndarray:
    """Metric depth float (S, S) -> uint8 (S, S, 3), near = bright (controlnet_aux's Zoe detector normalisation)."""
    low, high = np.percentile(depth, 2), np.percentile(depth, 85)
    scaled = (depth - low) / max(float(high - low), 1e-6)
    gray = ((1.0 - scaled) * 255.0).clip(0, 255).astype(np.uint8)
    return np.repeat(gray[..., None], 3, axis=2)


def refine_mask(canvas_alpha: np.ndarray, blur_px: int) -> np.ndarray:
    """float32 (S, S) in [0, 1]: 1 on the background, 0 on the object, blurred across the edge."""
    mask = (canvas_alpha < 0.5).astype(np.float32)
    if blur_px > 0:
        size = 2 * int(blur_px) + 1
        mask = cv2.GaussianBlur(mask, (size, size), sigmaX=blur_px / 2.0)
    return mask


class SDXLOutpaint:
    """ControlNet (inpaint + ZoeDepth) SDXL outpainting with an SDXL-inpainting refine pass."""

    name: ClassVar[str] = "sdxl"
    priority: ClassVar[int] = 100
    auto: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Config, context: dict) -> tuple[bool, str]:
        missing = hf.missing_packages("diffusers", "transformers")
        if missing:
            return False, missing
        keys = {f"outpaint.{k}": cfg.outpaint[k] for k in MODEL_KEYS}
        if cfg.outpaint.get("vae"):
            keys["outpaint.vae"] = cfg.outpaint.vae
        return hub.check_refs(keys, context)

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        oc = cfg.outpaint
        if int(oc.steps) < 1 or not 0.0 < float(oc.refine_strength) <= 1.0:
            raise UserError(f"outpaint.steps must be >= 1 and outpaint.refine_strength in (0, 1] (got {oc.steps}, {oc.refine_strength})")
        self.device = hf.select_device(oc.device)
        self.dtype = hf.select_dtype(oc.dtype, self.device)
        self.paths = {k: hub.resolve(oc[k], f"outpaint.{k}") for k in MODEL_KEYS}
        self.vae_path = hub.resolve(oc.vae, "outpaint.vae") if oc.get("vae") else None
        self.pipe = hf.cached_load(("sdxl_controlnet", self.paths["model"], self.paths["controlnet_inpaint"],
                                    self.paths["controlnet_depth"], self.vae_path, str(self.dtype), self.device),
                                   self._load_controlnet_pipe)
        self.depth_processor, self.depth_model = hf.cached_load(
            ("zoedepth", self.paths["depth_model"], str(self.dtype), self.device), self._load_depth)
        # the refine pass uses the same loader (and cache) as removal: one copy when both name the same folder
        self.refine = load_inpaint_pipeline(self.paths["refine_model"], self.vae_path, self.dtype, self.device)

    def _load_controlnet_pipe(self) -> Any:
        from diffusers import ControlNetModel, StableDiffusionXLControlNetPipeline

        hf.quiet_diffusers()
        dtype_kw = hf.dtype_kwargs(self.dtype)
        try:
            controlnets = [hf.from_pretrained(ControlNetModel, self.paths[k], **dtype_kw)
                           for k in ("controlnet_inpaint", "controlnet_depth")]
            extra: dict[str, Any] = {}
            if self.vae_path is not None:
                from diffusers import AutoencoderKL

                extra["vae"] = hf.from_pretrained(AutoencoderKL, self.vae_path, **dtype_kw)
            pipe = hf.from_pretrained(StableDiffusionXLControlNetPipeline, self.paths["model"], controlnet=controlnets,
                                      **dtype_kw, add_watermarker=False, **extra)
        except (OSError, ValueError) as err:
            raise UserError(f"outpaint.model / controlnets: cannot load ({str(err).splitlines()[0]})") from None
        pipe.set_progress_bar_config(disable=True)
        return pipe.to(self.device)

    def _load_depth(self) -> tuple[Any, Any]:
        from transformers import AutoImageProcessor, ZoeDepthForDepthEstimation

        path = self.paths["depth_model"]
        try:
            processor = AutoImageProcessor.from_pretrained(path, local_files_only=True)
            model = ZoeDepthForDepthEstimation.from_pretrained(path, dtype=self.dtype, local_files_only=True)
        except (OSError, ValueError) as err:
            raise UserError(f"outpaint.depth_model={path}: not a ZoeDepth folder ({str(err).splitlines()[0]})") from None
        return processor, model.to(self.device).eval()

    # --- stages ------------------------------------------------------------------------------------
    def depth_maps(self, neutral: Sequence[np.ndarray]) -> list[np.ndarray]:
        """ZoeDepth of each (S, S, 3) neutral canvas -> control images uint8 (S, S, 3).

        The processor pads by default and only its post-processing (which needs torchvision)
        removes the padding, so padding is off and the output is resized with F.interpolate.
        """
        import torch

        size = neutral[0].shape[:2]
        inputs = self.depth_processor(images=[hf.to_pil(n) for n in neutral], return_tensors="pt", do_pad=False)
        pixel_values = inputs["pixel_values"].to(self.device, self.dtype)
        with torch.inference_mode():
            predicted = self.depth_model(pixel_values=pixel_values).predicted_depth  # (B, h, w)
        resized = torch.nn.functional.interpolate(predicted[:, None].float(), size=size, mode="bicubic", align_corners=False)
        return [depth_to_control(d[0].cpu().numpy()) for d in resized]

    def outpaint(self, canvas_end: np.ndarray, canvas_alpha: np.ndarray, prompt: dict[str, str],
                 seed: int) -> tuple[np.ndarray, dict[str, Any]]:
        """(S, S, 3) canvas + (S, S) alpha -> (full end image (S, S, 3), info)."""
        return self.outpaint_batch([(canvas_end, canvas_alpha, prompt, seed)])[0]

    def outpaint_batch(self, units: Sequence[tuple[np.ndarray, np.ndarray, dict[str, str], int]]
                       ) -> list[tuple[np.ndarray, dict[str, Any]]]:
        """Several canvases of the same size, ``outpaint.batch_size`` per pipeline call."""
        results: list[tuple[np.ndarray, dict[str, Any]]] = []
        batch_size = max(1, int(self.cfg.outpaint.batch_size))
        for start in range(0, len(units), batch_size):
            results.extend(self._run(units[start:start + batch_size]))
        return results

    def _run(self, units: Sequence[tuple[np.ndarray, np.ndarray, dict[str, str], int]]) -> list[tuple[np.ndarray, dict[str, Any]]]:
        oc = self.cfg.outpaint
        height, width = units[0][0].shape[:2]
        if any(u[0].shape[:2] != (height, width) for u in units):
            raise ValueError("outpaint_batch: all canvases of one call must have the same size")
        work_h, work_w = hf.multiple_of(height), hf.multiple_of(width)
        ends = [u[0] for u in units]
        alphas = [u[1].astype(np.float32) for u in units]
        texts = [outpaint_prompt(u[2]) for u in units]
        neutral = [neutral_canvas(e, a) for e, a in zip(ends, alphas, strict=True)]
        depth = self.depth_maps(neutral)

        def batch01(images: list[np.ndarray]) -> np.ndarray:
            """uint8 (S, S, 3) list -> float32 (B, h, w, 3) in [0, 1] at the working size."""
            return np.stack([cv2.resize(i, (work_w, work_h), interpolation=cv2.INTER_AREA) for i in images]).astype(np.float32) / 255.0

        def back(images: np.ndarray) -> list[np.ndarray]:
            return [cv2.resize(i, (width, height), interpolation=cv2.INTER_CUBIC) if i.shape[:2] != (height, width) else i
                    for i in hf.np_output_to_uint8(np.asarray(images))]

        pass1 = self.pipe(
            prompt=[t for t, _ in texts], prompt_2=[t2 for _, t2 in texts], negative_prompt=[NEGATIVE_PROMPT] * len(units),
            image=[batch01(neutral), batch01(depth)], height=work_h, width=work_w, num_inference_steps=int(oc.steps),
            guidance_scale=float(oc.guidance), controlnet_conditioning_scale=[float(oc.inpaint_scale), float(oc.depth_scale)],
            control_guidance_end=[float(oc.inpaint_guidance_end), float(oc.depth_guidance_end)],
            generator=[hf.cpu_generator(u[3]) for u in units], output_type="np",
        ).images
        hf.check_finite(np.asarray(pass1), "outpaint sdxl pass 1")
        pasted = [paste_object(bg, e, a) for bg, e, a in zip(back(pass1), ends, alphas, strict=True)]
        blur_masks = [refine_mask(a, int(oc.refine_blur_px)) for a in alphas]
        refine_steps = max(int(oc.steps), int(np.ceil(1.0 / float(oc.refine_strength))))  # >= 1 denoising step
        pass2 = self.refine(
            prompt=[t for t, _ in texts], prompt_2=[t2 for _, t2 in texts], negative_prompt=[NEGATIVE_PROMPT] * len(units),
            image=[hf.to_pil(cv2.resize(p, (work_w, work_h), interpolation=cv2.INTER_AREA)) for p in pasted],
            mask_image=[hf.to_pil(cv2.resize((m * 255).round().astype(np.uint8), (work_w, work_h))) for m in blur_masks],
            height=work_h, width=work_w, num_inference_steps=refine_steps, strength=float(oc.refine_strength),
            guidance_scale=float(oc.guidance), generator=[hf.cpu_generator(hf.derive_seed(u[3], "refine")) for u in units],
            output_type="np",
        ).images
        hf.check_finite(np.asarray(pass2), "outpaint sdxl pass 2")
        results = []
        for refined, base, mask, end, alpha, unit in zip(back(pass2), pasted, blur_masks, ends, alphas, units, strict=True):
            m = mask[..., None]
            blended = (refined.astype(np.float32) * m + base.astype(np.float32) * (1.0 - m)).round().astype(np.uint8)
            full = paste_object(blended, end, alpha)
            info: dict[str, Any] = {
                "backend": self.name, **{k: oc[k] for k in MODEL_KEYS}, "vae": oc.get("vae"), "model_paths": dict(self.paths),
                "steps": int(oc.steps), "refine_steps": refine_steps, "guidance": float(oc.guidance),
                "controlnet_conditioning_scale": [float(oc.inpaint_scale), float(oc.depth_scale)],
                "control_guidance_end": [float(oc.inpaint_guidance_end), float(oc.depth_guidance_end)],
                "refine_strength": float(oc.refine_strength), "seed": int(unit[3]),
                "dtype": str(self.dtype).replace("torch.", ""), "device": self.device,
            }
            results.append((full, info))
        return results


BACKEND = SDXLOutpaint
