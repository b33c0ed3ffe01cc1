"""Latency and peak memory of one Slot-Net prediction on CPU (random weights).

For each config (tiny, vit_b) and dtype (fp32, bf16 autocast) it times, interleaved in one run:

* ``predict``: ``SlotNet.predict(start, end)`` on a 480x640 RGB pair (resize, difference, normalise,
  pad, one batched encoder call, decoder, unpad, resize back, threshold, score);
* ``encoder``: one bare ``sam.vision_encoder`` call on a batch of 2 preprocessed images.

Target: predict <= 1.10 x encoder (decoder + pre/post-processing add at most 10 %), and a vit_b fp32
prediction peaks at <= 5 GB resident memory (VmHWM, reset before the measured call).

    .venv/bin/python -m benchmarks.slotnet_latency --configs tiny,vit_b --reps 2 --json out.json
"""
from __future__ import annotations

import argparse
import contextlib
import functools
import json
import os
import statistics
import sys
import time
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING, Callable

import numpy as np
import torch

from slotnet.errors import cli_entry

if TYPE_CHECKING:
    from slotnet.model import SlotNet


def _reset_peak_rss() -> bool:
    """Reset the kernel's resident-set high-water mark (VmHWM) of this process; False if not allowed."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def _peak_rss_gb() -> float:
    """VmHWM of this process in GB (10^9 bytes), from /proc/self/status."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024 / 1e9
    return float("nan")


def _time(call: Callable[[], object]) -> float:
    begin = time.perf_counter()
    call()
    return time.perf_counter() - begin


class _StubEncoder(torch.nn.Module):
    """Stands in for the vision encoder: returns fixed embeddings (2B, C, g, g) at no cost."""

    def __init__(self, embeddings: torch.Tensor) -> None:
        super().__init__()
        self.embeddings = embeddings

    def forward(self, pixel_values: torch.Tensor) -> SimpleNamespace:
        return SimpleNamespace(last_hidden_state=self.embeddings[: pixel_values.shape[0]])


def time_overhead(model: "SlotNet", start: np.ndarray, end: np.ndarray, dtype: torch.dtype | None,
                  reps: int) -> float:
    """Median seconds of predict() with the encoder stubbed out: pre/post-processing + decoder + projection."""
    sam = model.sam
    channels = int(sam.config.vision_config.output_channels)
    grid = int(sam.config.vision_config.image_size) // int(sam.config.vision_config.patch_size)
    real_encoder = sam.vision_encoder
    sam.vision_encoder = _StubEncoder(torch.randn(2, channels, grid, grid, generator=torch.Generator().manual_seed(0)))
    try:
        model.predict(start, end, dtype=dtype)
        return statistics.median(_time(lambda: model.predict(start, end, dtype=dtype)) for _ in range(reps))
    finally:
        sam.vision_encoder = real_encoder


def encoder_call(model: "SlotNet", pixels: torch.Tensor, dtype: torch.dtype | None) -> None:
    """One bare vision-encoder call on preprocessed ``pixels`` (B, 3, S, S), autocast to ``dtype`` (None: fp32)."""
    autocast = torch.autocast("cpu", dtype=dtype) if dtype is not None else contextlib.nullcontext()
    with torch.inference_mode(), autocast:
        model.sam.vision_encoder(pixel_values=pixels)


def predict_call(model: "SlotNet", start: np.ndarray, end: np.ndarray, dtype: torch.dtype | None) -> None:
    model.predict(start, end, dtype=dtype)


def bench_config(preset: str, reps: int, warmup: int, dtypes: list[str], overhead_only: bool = False,
                 overhead_reps: int = 10) -> list[dict]:
    from slotnet.devices import autocast_dtype, dtype_name, resolve_dtype
    from slotnet.model import SlotNet, SlotNetConfig, count_parameters

    # parsed before the model is built: a dtype this CPU cannot run fast is a one-line error
    resolved = [autocast_dtype(resolve_dtype(name, "cpu", option="--dtypes")) for name in dtypes]
    model = SlotNet(SlotNetConfig.from_preset(preset)).eval()
    rng = np.random.default_rng(0)
    start = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    end = start.copy()
    end[100:220, 200:330] = rng.integers(0, 256, (120, 130, 3), dtype=np.uint8)
    size = model.image_size
    pixels = torch.randn(2, 3, size, size)
    rows = []
    for dtype in resolved:
        encode = functools.partial(encoder_call, model, pixels, dtype)
        predict = functools.partial(predict_call, model, start, end, dtype)
        overhead = time_overhead(model, start, end, dtype, overhead_reps)
        row: dict = {"config": preset, "dtype": dtype_name(dtype), "image_size": size,
                     "params_m": round(count_parameters(model) / 1e6, 2), "overhead_s": round(overhead, 4)}
        if overhead_only:
            rows.append(row)
            print(json.dumps(row), flush=True)
            continue
        for _ in range(warmup):
            encode()
            predict()
        peak_note = None
        if preset != "tiny" and dtype is None:
            peak_note = _reset_peak_rss()
        encoder_times, predict_times = [], []
        for _ in range(reps):  # interleaved so load changes on the shared machine hit both alike
            predict_times.append(_time(predict))
            encoder_times.append(_time(encode))
        encoder_median = statistics.median(encoder_times)
        row.update({
            "predict_s": round(statistics.median(predict_times), 4),
            "encoder_b2_s": round(statistics.median(encoder_times), 4),
            "ratio": round(statistics.median(p / e for p, e in zip(predict_times, encoder_times, strict=True)), 3),
            # 1 + (everything but the encoder) / encoder: robust to load, the overhead is timed many times
            "ratio_from_overhead": round(1 + overhead / encoder_median, 3),
            "predict_times_s": [round(t, 3) for t in predict_times],
            "encoder_times_s": [round(t, 3) for t in encoder_times],
            "reps": reps,
        })
        if peak_note is not None:
            row["peak_rss_gb"] = round(_peak_rss_gb(), 2) if peak_note else None
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


@cli_entry
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", default="tiny,vit_b", help="comma-separated presets (default tiny,vit_b)")
    parser.add_argument("--dtypes", default="fp32,bf16",
                        help="comma-separated: fp32, bf16 (bf16 only on a CPU with native bf16), auto")
    parser.add_argument("--reps", type=int, default=None, help="timed repetitions (default: tiny 10, others 2)")
    parser.add_argument("--warmup", type=int, default=1)
    parser.add_argument("--json", default=None, help="also write the rows to this file")
    parser.add_argument("--overhead-only", action="store_true",
                        help="only time predict() with the encoder stubbed out (no encoder call at all)")
    parser.add_argument("--overhead-reps", type=int, default=10)
    args = parser.parse_args(argv)
    load_before = os.getloadavg()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, load average {load_before[0]:.2f}",
          flush=True)
    rows = []
    for preset in args.configs.split(","):
        reps = args.reps if args.reps is not None else (10 if preset == "tiny" else 2)
        rows += bench_config(preset, reps, args.warmup, args.dtypes.split(","), args.overhead_only, args.overhead_reps)
    load_after = os.getloadavg()
    print(f"load average after: {load_after[0]:.2f}")
    for row in rows:
        if "ratio" not in row:
            print(f"{row['config']:6s} {row['dtype']}: predict without the encoder {row['overhead_s']:.3f} s")
            continue
        verdict = "ok" if row["ratio_from_overhead"] <= 1.10 else "OVER"
        peak = f", peak RSS {row['peak_rss_gb']} GB" if row.get("peak_rss_gb") is not None else ""
        print(f"{row['config']:6s} {row['dtype']}: predict {row['predict_s']:.3f} s, bare encoder (batch 2) "
              f"{row['encoder_b2_s']:.3f} s, ratio {row['ratio']:.3f}; predict without the encoder "
              f"{row['overhead_s']:.3f} s -> ratio {row['ratio_from_overhead']:.3f} ({verdict} vs 1.10){peak}")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "load_before": load_before, "load_after": load_after},
                                              indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
