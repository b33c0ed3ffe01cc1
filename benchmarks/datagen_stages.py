"""Seconds per call and per triplet of each datagen stage, generative (tiny models) vs classical, on CPU.

    .venv/bin/python -m benchmarks.datagen_stages --canvas 128 --reps 3 --threads 1
    .venv/bin/python -m benchmarks.datagen_stages --gpu-unet      # real-size SDXL UNet it/s at 1024^2, bf16 (CUDA only)

Builds the tiny random-weight models of tests/helpers/tiny_models.py into a temporary folder, renders one
procedural source (source.size px), then times, interleaved ``--reps`` times (best of each is
reported, so the ratios hold on a noisy shared machine):

* removal  ``sdxl`` (steps 2) vs ``opencv``       - once per filled slot
* prompts  ``llama`` (garbage -> template) vs ``template`` - once per (source, variant)
* outpaint ``sdxl`` (steps 2, both passes) vs ``procedural`` - once per triplet

per triplet = outpaint + removal / per_slot + prompts * variants / (slots * per_slot).
Tiny models say nothing about real-model speed: they measure the backends' own overhead
(pre/post-processing, pipeline set-up per call), which is what these figures are for.
"""
from __future__ import annotations

import argparse
import functools
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULTS = ROOT / "datagen" / "defaults.yaml"
TASK = "mug on coaster"


def best_of(fn: Callable[[int], Any], reps: int) -> float:
    times = []
    for rep in range(reps):
        start = time.perf_counter()
        fn(rep)
        times.append(time.perf_counter() - start)
    return min(times)


def stage_benchmark(args: argparse.Namespace) -> dict[str, Any]:
    import torch

    from datagen.outpaint import OUTPAINT
    from datagen.pipeline import source_seed
    from datagen.prompts import PROMPTS
    from datagen.removal import REMOVAL
    from datagen.sources import SOURCES
    from slotnet.config import load_config
    from tests.helpers import tiny_models

    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        models = tiny_models.build_all(tmp)
        cfg = load_config(DEFAULTS, None, [
            f"canvas.size={args.canvas}", f"source.size={args.source_size}", "removal.steps=2", "outpaint.steps=2",
            f"removal.model={models['inpaint']}", f"prompts.model={models['llama']}", "prompts.min_new_tokens=8",
            f"prompts.max_new_tokens={args.max_new_tokens}", "prompts.max_attempts=1",
            f"outpaint.model={models['base']}", f"outpaint.controlnet_inpaint={models['cn_inpaint']}",
            f"outpaint.controlnet_depth={models['cn_depth']}", f"outpaint.depth_model={models['zoe']}",
            f"outpaint.refine_model={models['inpaint']}",
        ])
        source = SOURCES.create("procedural", cfg)
        sid = sorted(source.source_ids(TASK))[0]
        image = source.load(TASK, sid, source_seed(cfg, TASK, sid))
        slot = image.slots[0]
        scene = PROMPTS.create("template", cfg).generate(TASK, 0).prompt
        size = args.canvas
        canvas = np.zeros((size, size, 3), np.uint8)
        alpha = np.zeros((size, size), np.float32)
        h, w = image.size
        scale = min(size * 0.5 / max(h, w), 1.0)
        import cv2

        crop = cv2.resize(image.end_image, (max(1, int(w * scale)), max(1, int(h * scale))))
        y0, x0 = (size - crop.shape[0]) // 2, (size - crop.shape[1]) // 2
        canvas[y0:y0 + crop.shape[0], x0:x0 + crop.shape[1]] = crop
        alpha[y0:y0 + crop.shape[0], x0:x0 + crop.shape[1]] = 1.0

        stages = {
            "removal": {n: REMOVAL.create(n, cfg) for n in ("sdxl", "opencv")},
            "prompts": {n: PROMPTS.create(n, cfg) for n in ("llama", "template")},
            "outpaint": {n: OUTPAINT.create(n, cfg) for n in ("sdxl", "procedural")},
        }
        calls = {
            "removal": lambda b, rep: b.remove(image, slot, scene, rep),
            "prompts": lambda b, rep: b.generate(TASK, rep),
            "outpaint": lambda b, rep: b.outpaint(canvas, alpha, scene, rep),
        }
        for stage, backends in stages.items():  # warm-up: first calls allocate and pick kernels
            for backend in backends.values():
                calls[stage](backend, 99)
        seconds: dict[str, dict[str, float]] = {s: {} for s in stages}
        for _ in range(args.reps):
            for stage, backends in stages.items():
                for name, backend in backends.items():
                    t = best_of(functools.partial(calls[stage], backend), 1)
                    seconds[stage][name] = min(seconds[stage].get(name, float("inf")), t)
        slots = len(image.slots)
        per_triplet = {}
        for kind, (rm, pr, op) in {"generative": ("sdxl", "llama", "sdxl"), "classical": ("opencv", "template", "procedural")}.items():
            per_triplet[kind] = (seconds["outpaint"][op] + seconds["removal"][rm] / args.per_slot
                                 + seconds["prompts"][pr] * args.variants / (slots * args.per_slot))
        return {"canvas": size, "source_size": list(image.size), "slots": slots, "per_slot": args.per_slot,
                "variants": args.variants, "threads": args.threads, "seconds_per_call": seconds,
                "seconds_per_triplet": per_triplet}


def gpu_unet(args: argparse.Namespace) -> dict[str, Any]:
    """UNet iterations/s of a real-size SDXL UNet (random weights) at 1024^2 (latents 128^2), bf16, CFG batch 2."""
    import torch
    from diffusers import UNet2DConditionModel

    if not torch.cuda.is_available():
        raise SystemExit("--gpu-unet needs CUDA")
    config = dict(  # stabilityai/stable-diffusion-xl-base-1.0 unet/config.json
        sample_size=128, in_channels=args.unet_in_channels, out_channels=4, layers_per_block=2,
        block_out_channels=(320, 640, 1280), down_block_types=("DownBlock2D", "CrossAttnDownBlock2D", "CrossAttnDownBlock2D"),
        up_block_types=("CrossAttnUpBlock2D", "CrossAttnUpBlock2D", "UpBlock2D"), transformer_layers_per_block=(1, 2, 10),
        attention_head_dim=(5, 10, 20), cross_attention_dim=2048, use_linear_projection=True, addition_embed_type="text_time",
        addition_time_embed_dim=256, projection_class_embeddings_input_dim=2816,
    )
    unet = UNet2DConditionModel(**config).to("cuda", torch.bfloat16).eval()
    batch = 2 * args.gpu_batch  # classifier-free guidance doubles the batch
    latents = torch.randn(batch, args.unet_in_channels, 128, 128, device="cuda", dtype=torch.bfloat16)
    text = torch.randn(batch, 77, 2048, device="cuda", dtype=torch.bfloat16)
    added = {"text_embeds": torch.randn(batch, 1280, device="cuda", dtype=torch.bfloat16),
             "time_ids": torch.randn(batch, 6, device="cuda", dtype=torch.bfloat16)}
    t = torch.tensor([500.0], device="cuda")
    with torch.inference_mode():
        for _ in range(3):
            unet(latents, t, encoder_hidden_states=text, added_cond_kwargs=added)
        torch.cuda.synchronize()
        start = time.perf_counter()
        for _ in range(args.gpu_iters):
            unet(latents, t, encoder_hidden_states=text, added_cond_kwargs=added)
        torch.cuda.synchronize()
    elapsed = time.perf_counter() - start
    return {"device": torch.cuda.get_device_name(0), "dtype": "bf16", "resolution": 1024, "images_per_call": args.gpu_batch,
            "unet_it_per_s": args.gpu_iters / elapsed, "params_m": sum(p.numel() for p in unet.parameters()) / 1e6,
            "peak_gib": torch.cuda.max_memory_allocated() / 2**30}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--canvas", type=int, default=128)
    parser.add_argument("--source-size", type=int, default=128)
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--per-slot", type=int, default=4)
    parser.add_argument("--variants", type=int, default=4)
    parser.add_argument("--max-new-tokens", type=int, default=64)
    parser.add_argument("--gpu-unet", action="store_true", help="also time a real-size SDXL UNet on CUDA")
    parser.add_argument("--gpu-only", action="store_true", help="only the GPU UNet figure")
    parser.add_argument("--gpu-batch", type=int, default=1)
    parser.add_argument("--gpu-iters", type=int, default=20)
    parser.add_argument("--unet-in-channels", type=int, default=4, help="9 for the inpainting UNet")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args()
    report: dict[str, Any] = {}
    if not args.gpu_only:
        report["stages"] = stage_benchmark(args)
        s = report["stages"]
        print(f"canvas {s['canvas']}, source {s['source_size']}, {s['slots']} slots, per_slot {s['per_slot']}, "
              f"variants {s['variants']}, {s['threads']} thread(s); best of {args.reps}")
        for stage, by_name in s["seconds_per_call"].items():
            print(f"  {stage:<9}" + "  ".join(f"{n} {v * 1000:8.1f} ms" for n, v in by_name.items()))
        g, c = s["seconds_per_triplet"]["generative"], s["seconds_per_triplet"]["classical"]
        print(f"  per triplet: generative {g:.3f} s, classical {c:.4f} s (ratio {g / c:.0f}x)")
    if args.gpu_unet or args.gpu_only:
        report["gpu_unet"] = gpu_unet(args)
        print(f"  SDXL UNet 1024^2 bf16 on {report['gpu_unet']['device']}: {report['gpu_unet']['unet_it_per_s']:.2f} it/s")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
