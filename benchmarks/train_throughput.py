"""Training throughput of the CPU tiny config, all figures from ONE run (ratios are what matter on a
shared machine):

(a) train steps on synthetic in-memory batches (model + loss + backward + AdamW only),
(b) the same steps fed by the real loader (train.stream.make_train_loader) over datagen shards,
    target (b) >= 0.9 x (a);
(c) the loader alone, samples/s with 0, 1 and 2 workers;
(d) achieved FLOP/s of a train step (torch.utils.flop_counter.FlopCounterMode) against a 2048²
    fp32 matmul measured in the same run, on the same thread count.

Two settings, measured one after the other in the same run (``--setting both``, the default):
``old`` = fp32 autocast-free steps with the default AdamW (the loop before train/perf.py);
``new`` = what ``train.perf.configure_training`` chooses for the config (fused AdamW, threads) with
the config's ``train.mixed_precision`` (bf16 autocast only when asked for and native on this CPU;
``train.mixed_precision=bf16`` on the command line measures it). The step is the loop's: ``prepare_letterboxed`` + forward +
``mask_loss`` with the config's loss settings + backward + clipping + AdamW.

    .venv/bin/python benchmarks/train_throughput.py [--steps 30] [--workers 1] [--canvas 256] [--json out.json]

``--canvas`` is the datagen canvas side of the loader's shards: 256 is what the CPU recipe trains
on; 1024 is the paper-size worst case for JPEG decoding.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

REPO = Path(__file__).resolve().parents[1]


def _config(overrides: list[str]):  # -> Config
    from train.cli import load_train_config

    return load_train_config(REPO / "configs" / "slotnet_cpu_tiny.yaml", overrides)


def _train_step(model: Any, optimizer: torch.optim.Optimizer, batch: dict[str, Any], image_size: int,
                loss_cfg: Any, bf16: bool) -> float:
    """One step as train/loop.py does it (autocast = what accelerate's mixed precision does on CPU)."""
    from train.losses import mask_loss

    pixel_start, pixel_prompt = model.prepare_letterboxed(batch["start"], batch["end"], batch["valid_hw"])
    # accelerate autocasts the model's forward only (and returns fp32 outputs); the loss runs in fp32
    with torch.autocast("cpu", dtype=torch.bfloat16) if bf16 else contextlib.nullcontext():
        low_res = model(pixel_start, pixel_prompt).float()
    loss = mask_loss(low_res, batch["mask"], image_size=image_size, resolution=loss_cfg.resolution,
                     dice_weight=float(loss_cfg.dice_weight), bce_weight=float(loss_cfg.bce_weight),
                     dice_eps=float(loss_cfg.dice_eps))["loss"]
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


def _timed_steps(model: Any, optimizer: Any, batches: Any, steps: int, image_size: int, loss_cfg: Any, bf16: bool) -> float:
    """Seconds for ``steps`` train steps; ``batches`` is one batch (reused) or an iterator of batches."""
    t0 = time.perf_counter()
    for _ in range(steps):
        batch = batches if isinstance(batches, dict) else next(batches)
        _train_step(model, optimizer, batch, image_size, loss_cfg, bf16)
    return time.perf_counter() - t0


def _build_shards(tmp: Path, kind: str, canvas: int, samples: int) -> list[str]:
    from slotnet.triplets import resolve_shards
    from train.testing import write_toy_dataset

    if kind == "noise":
        data = write_toy_dataset(Path(tmp) / "big", splits=("train", "train"), per_shard=samples // 2, size=canvas)
    else:
        from datagen.pipeline import build
        from slotnet.config import load_config

        data = Path(tmp) / "big"
        per_source = 12  # about: 3 filled slots x 4 augmentations
        datagen_cfg = load_config(REPO / "datagen" / "defaults.yaml", None, [
            f"canvas.size={canvas}", f"num_sources={max(2, samples // per_source)}", "per_slot=4",
            "splits.val=0.0", "splits.test=0.0", "shards.max_samples=48"])
        build(datagen_cfg, ["egg in egg carton", "mug on coaster"], data, log=lambda m: None, progress=False,
              rank_world=(0, 1))
    return resolve_shards(data, "train")


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=30, help="timed train steps for (a) and (b)")
    parser.add_argument("--workers", type=int, default=None, help="loader workers for (b) (default: the config's)")
    parser.add_argument("--samples", type=int, default=96, help="triplets written for the loader")
    parser.add_argument("--canvas", type=int, default=256, help="side of the loader's triplets (256: the CPU recipe's data)")
    parser.add_argument("--setting", choices=("both", "new", "old"), default="both",
                        help="new: train.perf.configure_training's choices; old: fp32 + default AdamW; both: old then new")
    parser.add_argument("--threads", type=int, default=None,
                        help="compute threads of the steps (default: what train.perf chooses for the config)")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures as JSON")
    parser.add_argument("--shards", choices=("datagen", "noise"), default="datagen",
                        help="datagen: real triplets from `datagen build` (embedded default); "
                             "noise: random-noise images, the worst case for JPEG decoding")
    parser.add_argument("overrides", nargs="*", help="training config overrides (train.batch_size=16 ...)")
    return parser.parse_args()


@dataclass
class Bench:
    """What every step of the benchmark shares: the config, the settings compared, the figures."""

    args: argparse.Namespace
    cfg: Any
    settings: dict[str, dict[str, Any]]  # name -> {"bf16": bool, "optimizer": AdamW kwargs}
    names: list[str]
    workers: int
    batch_size: int
    image_size: int
    results: dict[str, Any] = field(default_factory=dict)
    models: dict[str, tuple[Any, Any]] = field(default_factory=dict)  # name -> (model, optimizer)


def set_up(args: argparse.Namespace) -> Bench:
    """The config, train.perf's choices (threads as the training run sets them, or ``--threads``)."""
    from slotnet.devices import cpu_has_native_bf16, mixed_precision_name, resolve_dtype
    from slotnet.model import SlotNetConfig
    from train.perf import configure_training

    cfg = _config(args.overrides)
    perf = configure_training(cfg, use_cpu=True)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    image_size = int(SlotNetConfig.from_preset(cfg.model.preset, image_size=cfg.model.image_size).image_size)
    # The loop's rule (train/setup.py on main): auto is fp32 on CPU, bf16 is opt-in and refused where not native.
    requested = str(cfg.train.mixed_precision)
    bf16 = mixed_precision_name(resolve_dtype("no" if requested == "auto" else requested, "cpu",
                                              option="train.mixed_precision")) == "bf16"
    bench = Bench(args, cfg, {"old": {"bf16": False, "optimizer": {}}, "new": {"bf16": bf16, "optimizer": dict(perf.optimizer_kwargs)}},
                  ["old", "new"] if args.setting == "both" else [args.setting],
                  int(cfg.data.num_workers if args.workers is None else args.workers), int(cfg.train.batch_size), image_size)
    bench.results.update({"threads": torch.get_num_threads(), "batch_size": bench.batch_size, "image_size": image_size,
                          "loader_workers": bench.workers, "canvas": args.canvas, "shards": args.shards,
                          "cpu_capability": torch.backends.cpu.get_cpu_capability(), "cpu_native_bf16": cpu_has_native_bf16(),
                          "new_setting": f"{perf.describe()}, mixed precision {'bf16' if bf16 else 'fp32'}"})
    return bench


def measure_synthetic_and_flops(bench: Bench) -> None:
    """(a) steps on synthetic batches and (d) their FLOP/s against a 2048² fp32 matmul measured before
    and after the settings' steps (the mean is the denominator of every ratio of this run)."""
    from torch.utils.flop_counter import FlopCounterMode

    from slotnet.model import SlotNet, SlotNetConfig

    cfg, args, results = bench.cfg, bench.args, bench.results
    synthetic = _synthetic_batch(bench.batch_size, bench.image_size)
    matmuls = [measure_matmul()]
    flops: dict[str, tuple[float, float]] = {}
    for name in bench.names:
        setting = bench.settings[name]
        model = SlotNet(SlotNetConfig.from_preset(cfg.model.preset, prompt=cfg.model.prompt, image_size=cfg.model.image_size,
                                                  global_attention=cfg.model.global_attention, rel_pos=cfg.model.rel_pos))
        model.set_trainable(list(cfg.model.train_parts))
        optimizer = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-4, **setting["optimizer"])
        bench.models[name] = (model, optimizer)
        _timed_steps(model, optimizer, synthetic, 3, bench.image_size, cfg.loss, setting["bf16"])
        seconds = _timed_steps(model, optimizer, synthetic, args.steps, bench.image_size, cfg.loss, setting["bf16"])
        results[f"{name}_a_synthetic_samples_per_s"] = args.steps * bench.batch_size / seconds
        counter = FlopCounterMode(display=False)
        with counter:
            _train_step(model, optimizer, synthetic, bench.image_size, cfg.loss, setting["bf16"])
        step_flops = counter.get_total_flops()
        flops[name] = (step_flops, step_flops * args.steps / seconds)
    matmuls.append(measure_matmul())
    matmul = sum(matmuls) / len(matmuls)
    results.update(matmul_2048_fp32_gflop_per_s_before=matmuls[0] / 1e9, matmul_2048_fp32_gflop_per_s_after=matmuls[1] / 1e9)
    for name, (step_flops, achieved) in flops.items():
        results.update({f"{name}_train_step_gflop": step_flops / 1e9, f"{name}_achieved_gflop_per_s": achieved / 1e9,
                        f"{name}_achieved_over_matmul": achieved / matmul})
    if len(bench.names) == 2:
        results["new_over_old_samples_per_s"] = results["new_a_synthetic_samples_per_s"] / results["old_a_synthetic_samples_per_s"]


def measure_corun(bench: Bench) -> None:
    """(a') the synthetic steps of the last setting while another process decodes JPEGs on the other
    core: the co-run ceiling. On a VM whose cores share cache and memory bandwidth, compute slows
    down when the loader works beside it, however well the loader hides its own latency."""
    name = bench.names[-1]
    model, optimizer = bench.models[name]
    synthetic = _synthetic_batch(bench.batch_size, bench.image_size)
    neighbour = subprocess.Popen([sys.executable, "-c", NEIGHBOUR])
    try:
        time.sleep(1.0)
        corun_s = _timed_steps(model, optimizer, synthetic, bench.args.steps, bench.image_size, bench.cfg.loss,
                               bench.settings[name]["bf16"])
    finally:
        neighbour.kill()
        neighbour.wait()
    results = bench.results
    results[f"{name}_a_with_decoding_neighbour_samples_per_s"] = bench.args.steps * bench.batch_size / corun_s
    results["corun_ceiling"] = results[f"{name}_a_with_decoding_neighbour_samples_per_s"] / results[f"{name}_a_synthetic_samples_per_s"]


def measure_loader(bench: Bench) -> None:
    """(b) the real loader feeding the last setting's steps and (c) the loader alone with 0, 1, 2 workers.

    The first batches warm the workers up; with ``data.cache_mb`` the warm-up is one epoch of the
    shards, so that (b) is the steady state of every later epoch (the first epoch is as without it)."""
    from train.stream import make_train_loader

    args, name, results = bench.args, bench.names[-1], bench.results
    model, optimizer = bench.models[name]
    bf16 = bench.settings[name]["bf16"]
    with tempfile.TemporaryDirectory() as tmp:
        shards = _build_shards(Path(tmp), args.shards, args.canvas, args.samples)

        def loader(num_workers: int, batches: int) -> Any:  # a torch DataLoader
            loader_cfg = _config([*args.overrides, f"data.num_workers={num_workers}"])
            return make_train_loader(shards, loader_cfg, image_size=bench.image_size, rank=0, world_size=1,
                                     start_batch=0, end_batch=batches, segment_batches=10**9)

        warmup = 3 + (-(-args.samples // bench.batch_size) if float(bench.cfg.data.cache_mb) > 0 else 0)
        results["b_warmup_batches"] = warmup
        iterator = iter(loader(bench.workers, args.steps + warmup))
        _timed_steps(model, optimizer, iterator, warmup, bench.image_size, bench.cfg.loss, bf16)
        loader_s = _timed_steps(model, optimizer, iterator, args.steps, bench.image_size, bench.cfg.loss, bf16)
        del iterator
        results[f"{name}_b_loader_samples_per_s"] = args.steps * bench.batch_size / loader_s
        results[f"{name}_b_over_a"] = results[f"{name}_b_loader_samples_per_s"] / results[f"{name}_a_synthetic_samples_per_s"]
        for num_workers in (0, 1, 2):
            batches = max(8, args.steps)
            iterator = iter(loader(num_workers, batches + warmup))
            for _ in range(warmup):
                next(iterator)
            t0 = time.perf_counter()
            for _ in range(batches):
                next(iterator)
            results[f"c_loader_only_{num_workers}_workers_samples_per_s"] = batches * bench.batch_size / (time.perf_counter() - t0)
            del iterator


def report(bench: Bench) -> None:
    name, results = bench.names[-1], bench.results
    for key, value in results.items():
        print(f"{key:45s} {value:.3f}" if isinstance(value, float) else f"{key:45s} {value}")
    met = results[f"{name}_b_over_a"] >= 0.9
    print(f"target (b) >= 0.9 x (a) [{name}]: {'met' if met else 'NOT met'}")
    ratio = results[f"{name}_achieved_over_matmul"]
    print(f"target achieved/matmul >= 0.5 [{name}]: {'met' if ratio >= 0.5 else 'NOT met'} ({ratio:.3f})")
    if bench.args.json is not None:
        bench.args.json.write_text(json.dumps(results, indent=1))


def main() -> int:
    bench = set_up(parse_args())
    measure_synthetic_and_flops(bench)
    measure_corun(bench)
    measure_loader(bench)
    report(bench)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
