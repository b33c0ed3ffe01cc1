"""Training-step speed of tiny Slot-Net variants, all measured in ONE process (ratios are what matter
on a shared machine): samples/s of the loop's step on synthetic batches, and its FLOP rate against a
2048² fp32 matmul measured right after it. Each variant and batch size is measured ``--repeats``
times, interleaved, and the best is kept.

    .venv/bin/python -m benchmarks.train_step_variants [--variants base,global,global_norel,base_bf16]
                                                       [--batch-sizes 8,16] [--steps 12] [--repeats 2]
                                                       [--profile 15]

``--profile N``: instead, ``torch.profiler`` over ``--steps`` steps of the first variant and batch
size: the top N ops by self CPU time (what the step's time goes to besides the matmuls).

Variants: ``base`` (the preset), ``global`` (model.global_attention=true), ``norel``
(model.rel_pos=false), ``bf16`` (autocast, only on a CPU with native bf16), ``eager`` (transformers'
eager attention instead of the SDPA kernel the model uses), ``cl`` (the model's
weights channels-last), ``compile`` (``torch.compile`` of the model, inductor; its compile time is
spent in the warm-up steps, not timed); join them with ``_``. ``--threads`` sets the compute threads.
"""
from __future__ import annotations

import argparse
import os
import time
from typing import Callable

import torch

from benchmarks.train_throughput import _config, _synthetic_batch, _train_step, measure_matmul


def make_step(variant: str, batch_size: int, image_size: int) -> tuple[Callable[[], float], float]:
    """A closure running one train step of ``variant`` (the step of train_throughput.py, i.e. the
    loop's, on its synthetic batch with the CPU recipe's loss settings), and that step's FLOPs."""
    from torch.utils.flop_counter import FlopCounterMode

    from slotnet.devices import cpu_has_native_bf16
    from slotnet.model import SlotNet, SlotNetConfig

    parts = set(variant.split("_"))
    bf16 = "bf16" in parts
    if bf16 and not cpu_has_native_bf16():
        raise SystemExit(f"variant {variant}: this CPU has no native bf16")
    config = SlotNetConfig.from_preset("tiny", image_size=image_size, global_attention=True if "global" in parts else None,
                                       rel_pos=False if "norel" in parts else None)
    if "eager" in parts:
        sdpa_config = config.sam_config

        def eager_config() -> object:
            sam = sdpa_config()
            sam._attn_implementation = "eager"
            return sam
        config.sam_config = eager_config  # type: ignore[method-assign]
    model = SlotNet(config)
    model.set_trainable(["vision_encoder", "mask_decoder"])
    model.train()
    if "cl" in parts:
        model = model.to(memory_format=torch.channels_last)
    optimizer = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-4, fused=True)
    batch = _synthetic_batch(batch_size, image_size)
    loss_cfg = _config([]).loss

    def step() -> float:
        return _train_step(model, optimizer, batch, image_size, loss_cfg, bf16)

    # the FLOPs of the model's own ops, counted before compiling (a compiled graph counts its
    # decompositions, which would make the ratio of the same maths differ)
    counter = FlopCounterMode(display=False)
    with counter:
        step()
    if "compile" in parts:
        model.forward = torch.compile(model.forward)  # type: ignore[method-assign]
    for _ in range(3):
        step()
    return step, float(counter.get_total_flops())


def profile_steps(step: Callable[[], float], steps: int, rows: int) -> None:
    """Print the ``rows`` ops with the most self CPU time over ``steps`` steps, and their share."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(steps):
            step()
    averages = sorted(prof.key_averages(), key=lambda e: e.self_cpu_time_total, reverse=True)
    total = sum(e.self_cpu_time_total for e in averages)
    calls = sum(e.count for e in averages)
    print(f"{steps} steps, {calls / steps:.0f} ops a step, {total / steps / 1000:.1f} ms self CPU a step (profiled)")
    print(f"{'op':52s} {'calls/step':>10s} {'ms/step':>8s} {'share':>6s}")
    for e in averages[:rows]:
        print(f"{e.key[:52]:52s} {e.count / steps:10.1f} {e.self_cpu_time_total / steps / 1000:8.2f} "
              f"{e.self_cpu_time_total / total:6.1%}")
    rest = total - sum(e.self_cpu_time_total for e in averages[:rows])
    print(f"{'(the other ' + str(len(averages) - rows) + ' ops)':52s} {'':10s} {rest / steps / 1000:8.2f} {rest / total:6.1%}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", default="base,global,global_norel,base_bf16")
    parser.add_argument("--batch-sizes", default="8,16")
    parser.add_argument("--image-size", type=int, default=128)
    parser.add_argument("--steps", type=int, default=12)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--profile", type=int, default=0, help="profile the first variant instead: this many top ops")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if args.profile:
        step, flops = make_step(args.variants.split(",")[0], int(args.batch_sizes.split(",")[0]), args.image_size)
        profile_steps(step, args.steps, args.profile)
        return 0
    best: dict[tuple[str, int], tuple[float, float, float]] = {}
    for _ in range(args.repeats):
        for variant in args.variants.split(","):
            for batch_size in (int(b) for b in args.batch_sizes.split(",")):
                step, flops = make_step(variant, batch_size, args.image_size)
                t0, c0 = time.perf_counter(), time.process_time()
                for _ in range(args.steps):
                    step()
                seconds = (time.perf_counter() - t0) / args.steps
                cpu = (time.process_time() - c0) / args.steps
                ratio = flops / seconds / measure_matmul()
                old = best.get((variant, batch_size), (0.0, 0.0, 0.0))
                best[(variant, batch_size)] = (max(old[0], batch_size / seconds), max(old[1], batch_size / cpu), max(old[2], ratio))
    # samples per CPU-second: the load-insensitive figure with 1 thread (with more, CPU time adds up over threads)
    print(f"{'variant':20s} {'batch':>5s} {'samples/s':>10s} {'per CPU-s':>10s} {'FLOP/matmul':>12s}   "
          f"({args.threads} thread(s), {args.image_size} px, load {os.getloadavg()[0]:.1f})")
    for (variant, batch_size), (samples, per_cpu, ratio) in best.items():
        print(f"{variant:20s} {batch_size:5d} {samples:10.1f} {per_cpu:10.1f} {ratio:12.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
