"""Training throughput of the CPU tiny config, all figures from ONE run (ratios are what matter on a
shared machine):

(a) train steps on synthetic in-memory batches (model + loss + backward + AdamW only),
(b) the same steps fed by the real loader (train.data.make_train_loader) over 1024² shards,
    target (b) >= 0.9 x (a);
(c) the loader alone, samples/s with 0, 1 and 2 workers;
(d) achieved FLOP/s of a train step (torch.utils.flop_counter.FlopCounterMode) against a 2048²
    fp32 matmul measured in the same run.

    .venv/bin/python benchmarks/train_throughput.py [--steps 30] [--workers 1] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

REPO = Path(__file__).resolve().parents[1]


def _config(overrides: list[str]):  # -> Config
    from train.cli import load_train_config

    return load_train_config(REPO / "configs" / "slotnet_cpu_tiny.yaml", overrides)


def _train_step(model: Any, optimizer: torch.optim.Optimizer, batch: dict[str, Any], image_size: int) -> float:
    from train.losses import mask_loss

    pixel_start, pixel_prompt = model.prepare_letterboxed(batch["start"], batch["end"], batch["valid_hw"])
    low_res = model(pixel_start, pixel_prompt)
    loss = mask_loss(low_res, batch["mask"], image_size=image_size)["loss"]
    loss.backward()
    torch.nn.utils.clip_grad_norm_([p for p in model.parameters() if p.requires_grad], 1.0)
    optimizer.step()
    optimizer.zero_grad(set_to_none=True)
    return float(loss.detach())


def _synthetic_batch(batch_size: int, image_size: int) -> dict[str, Any]:
    generator = torch.Generator().manual_seed(0)
    start = torch.randint(0, 256, (batch_size, 3, image_size, image_size), dtype=torch.uint8, generator=generator)
    end = start.clone()
    end[..., image_size // 4: image_size // 2, image_size // 4: image_size // 2] = 200
    mask = torch.zeros(batch_size, image_size, image_size, dtype=torch.bool)
    mask[:, image_size // 4: image_size // 2, image_size // 4: image_size // 2] = True
    valid = torch.tensor([[image_size, image_size]] * batch_size)
    return {"start": start, "end": end, "mask": mask, "valid_hw": valid}


def measure_matmul(side: int = 2048, repeats: int = 5) -> float:
    """fp32 matmul FLOP/s (best of ``repeats``)."""
    a, b = torch.randn(side, side), torch.randn(side, side)
    a @ b
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t0)
    return 2 * side**3 / best


# a busy neighbour: decode a 1024² JPEG at 1/4 scale in a loop (what the loader does), single-threaded
NEIGHBOUR = """
import cv2, numpy as np
cv2.setNumThreads(1)
image = (np.indices((1024, 1024)).sum(0)[..., None] % 255).astype(np.uint8).repeat(3, 2)
ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 95])
while True:
    cv2.imdecode(buf, cv2.IMREAD_REDUCED_COLOR_4)
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=30, help="timed train steps for (a) and (b)")
    parser.add_argument("--workers", type=int, default=None, help="loader workers for (b) (default: the config's)")
    parser.add_argument("--samples", type=int, default=96, help="1024² triplets written for the loader")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures as JSON")
    parser.add_argument("--shards", choices=("datagen", "noise"), default="datagen",
                        help="datagen: real 1024² triplets from `datagen build` (embedded default); "
                             "noise: random-noise images, the worst case for JPEG decoding")
    args = parser.parse_args()

    from slotnet.model import SlotNet, SlotNetConfig
    from slotnet.triplets import resolve_shards
    from train.data import make_train_loader
    from train.testing import write_toy_dataset

    cfg = _config([])
    if cfg.train.threads:
        torch.set_num_threads(int(cfg.train.threads))  # as the training run does
    workers = int(cfg.data.num_workers if args.workers is None else args.workers)
    batch_size = int(cfg.train.batch_size)
    model = SlotNet(SlotNetConfig.from_preset(cfg.model.preset, image_size=cfg.model.image_size))
    model.set_trainable(list(cfg.model.train_parts))
    image_size = model.image_size
    optimizer = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-4)
    results: dict[str, Any] = {"threads": torch.get_num_threads(), "batch_size": batch_size,
                               "image_size": image_size, "loader_workers": workers}

    # (a) synthetic in-memory batches
    batch = _synthetic_batch(batch_size, image_size)
    for _ in range(3):
        _train_step(model, optimizer, batch, image_size)
    t0 = time.perf_counter()
    for _ in range(args.steps):
        _train_step(model, optimizer, batch, image_size)
    synthetic_s = time.perf_counter() - t0
    results["a_synthetic_samples_per_s"] = args.steps * batch_size / synthetic_s

    # (a') the same synthetic steps while another process decodes JPEGs on the other core: the
    # co-run ceiling. On a VM whose cores share cache and memory bandwidth, compute slows down when
    # the loader works beside it, however well the loader hides its own latency.
    neighbour = subprocess.Popen([sys.executable, "-c", NEIGHBOUR])
    try:
        time.sleep(1.0)
        t0 = time.perf_counter()
        for _ in range(args.steps):
            _train_step(model, optimizer, batch, image_size)
        corun_s = time.perf_counter() - t0
    finally:
        neighbour.kill()
        neighbour.wait()
    results["a_with_decoding_neighbour_samples_per_s"] = args.steps * batch_size / corun_s
    results["corun_ceiling"] = results["a_with_decoding_neighbour_samples_per_s"] / results["a_synthetic_samples_per_s"]

    with tempfile.TemporaryDirectory() as tmp:
        if args.shards == "noise":
            data = write_toy_dataset(Path(tmp) / "big", splits=("train", "train"), per_shard=args.samples // 2, size=1024)
        else:
            from datagen.pipeline import build
            from slotnet.config import load_config

            data = Path(tmp) / "big"
            per_source = 12  # about: 3 filled slots x 4 augmentations
            datagen_cfg = load_config(Path(__file__).resolve().parents[1] / "datagen" / "defaults.yaml", None, [
                "canvas.size=1024", f"num_sources={max(2, args.samples // per_source)}", "per_slot=4",
                "splits.val=0.0", "splits.test=0.0", "shards.max_samples=48"])
            build(datagen_cfg, ["egg in egg carton", "mug on coaster"], data, log=lambda m: None, progress=False,
                  rank_world=(0, 1))
        shards = resolve_shards(data, "train")
        results["shards"] = args.shards

        def loader(num_workers: int, batches: int):
            loader_cfg = _config([f"data.num_workers={num_workers}"])
            return make_train_loader(shards, loader_cfg, image_size=image_size, rank=0, world_size=1,
                                     start_batch=0, end_batch=batches, segment_batches=10**9)

        # (b) the real loader feeding the same steps (first batches warm the workers up)
        warmup = 3
        iterator = iter(loader(workers, args.steps + warmup))
        for _ in range(warmup):
            _train_step(model, optimizer, next(iterator), image_size)
        t0 = time.perf_counter()
        for _ in range(args.steps):
            _train_step(model, optimizer, next(iterator), image_size)
        loader_s = time.perf_counter() - t0
        del iterator
        results["b_loader_samples_per_s"] = args.steps * batch_size / loader_s
        results["b_over_a"] = results["b_loader_samples_per_s"] / results["a_synthetic_samples_per_s"]

        # (c) the loader alone
        for num_workers in (0, 1, 2):
            batches = max(8, args.steps)
            iterator = iter(loader(num_workers, batches + 2))
            next(iterator), next(iterator)
            t0 = time.perf_counter()
            for _ in range(batches):
                next(iterator)
            results[f"c_loader_only_{num_workers}_workers_samples_per_s"] = batches * batch_size / (time.perf_counter() - t0)
            del iterator

    # (d) FLOP/s of a train step vs a matmul
    from torch.utils.flop_counter import FlopCounterMode

    counter = FlopCounterMode(display=False)
    with counter:
        _train_step(model, optimizer, batch, image_size)
    step_flops = counter.get_total_flops()
    achieved = step_flops * args.steps / synthetic_s
    matmul = measure_matmul()
    results.update(train_step_gflop=step_flops / 1e9, achieved_gflop_per_s=achieved / 1e9,
                   matmul_2048_fp32_gflop_per_s=matmul / 1e9, achieved_over_matmul=achieved / matmul)

    for key, value in results.items():
        print(f"{key:45s} {value:.3f}" if isinstance(value, float) else f"{key:45s} {value}")
    target = "met" if results["b_over_a"] >= 0.9 else "NOT met"
    print(f"target (b) >= 0.9 x (a): {target}")
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
