"""Speed of `slotnet evaluate`'s image-diff baseline vs pure decoding of the same shards, in one run.

    .venv/bin/python -m benchmarks.evaluate_speed --n 1000 --size 1024

Generates N triplets of size² once into a temporary datagen-like folder (shards + manifest, split
test), then measures, interleaved ``--repeat`` times (best of each is reported):

* ``decode_triplet``  - the foundation decoder: RGB start/end + masks + json, one thread;
* ``reader``          - :func:`slotnet.datasets.iter_samples` as image-diff uses it (gray decode, N threads);
* ``image-diff``      - :func:`slotnet.evaluate.evaluate` with ``baselines=["image-diff", "object-mask"]``.

The target is image-diff close to the reader's decode speed (ratio near 1).
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np


def generate(folder: Path, count: int, size: int, seed: int = 0, per_shard: int = 200) -> Path:
    """Write ``count`` triplets of size x size as test shards + manifest.json; returns the folder."""
    import webdataset as wds

    from slotnet.triplets import encode_triplet

    rng = np.random.default_rng(seed)
    backgrounds = []
    for _ in range(4):  # a few textured tables, shifted per sample (cheap to make, realistic to code)
        yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
        image = np.stack([(xx * 0.15 + yy * 0.05) % 256, (yy * 0.2) % 256, (xx * 0.1 + 60) % 256], -1)
        image = image.astype(np.uint8)
        for _ in range(25):
            colour = tuple(int(c) for c in rng.integers(0, 256, 3))
            centre = (int(rng.integers(0, size)), int(rng.integers(0, size)))
            cv2.circle(image, centre, int(rng.integers(size // 40, size // 8)), colour, -1)
        image = cv2.GaussianBlur(image, (5, 5), 0)
        backgrounds.append(np.clip(image + rng.normal(0, 4, image.shape), 0, 255).astype(np.uint8))
    shards = []
    for shard_index in range(0, count, per_shard):
        name = f"test-{shard_index // per_shard:06d}.tar"
        with wds.TarWriter(str(folder / name)) as writer:
            n = min(per_shard, count - shard_index)
            for index in range(shard_index, shard_index + n):
                start = np.roll(backgrounds[index % 4], int(rng.integers(0, size)), axis=1)
                end = start.copy()
                side = int(rng.integers(size // 10, size // 4))
                y0, x0 = int(rng.integers(0, size - side)), int(rng.integers(0, size - side))
                slot = np.zeros((size, size), dtype=bool)
                slot[y0:y0 + side, x0:x0 + side] = True
                objmask = np.zeros_like(slot)
                cv2.circle(objmask.view(np.uint8), (x0 + side // 2, y0 + side // 2), side // 2 - 2, 1, -1)
                end[objmask] = rng.integers(0, 256, 3)
                writer.write(encode_triplet(f"bench_{index:06d}", start, end, slot, objmask, {"task": "bench"}))
        shards.append({"name": name, "split": "test", "count": n, "sha256": ""})
    (folder / "manifest.json").write_text(json.dumps({"shards": shards}))
    return folder


def time_decode_triplet(folder: Path) -> tuple[int, float]:
    """The foundation decoder over every sample (RGB), reading tars with slotnet.shardio, one thread."""
    from slotnet.shardio import iter_tar_samples
    from slotnet.triplets import decode_triplet, resolve_shards

    count, started = 0, time.perf_counter()
    for shard in resolve_shards(str(folder), "test"):
        for sample in iter_tar_samples(shard):
            decode_triplet(sample, shard)
            count += 1
    return count, time.perf_counter() - started


def time_reader(folder: Path, workers: int) -> tuple[int, float]:
    from slotnet.datasets import iter_samples

    started = time.perf_counter()
    count = sum(1 for _ in iter_samples(str(folder), "test", color=False, gray=True, workers=workers))
    return count, time.perf_counter() - started


def time_evaluate(folder: Path, workers: int) -> tuple[int, float, dict]:
    from slotnet.evaluate import evaluate

    started = time.perf_counter()
    result = evaluate([str(folder)], baselines=["image-diff", "object-mask"], workers=workers)
    seconds = time.perf_counter() - started
    return result["datasets"][str(folder)]["n"], seconds, result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1000, help="triplets to generate")
    parser.add_argument("--size", type=int, default=1024, help="image side, px")
    parser.add_argument("--workers", type=int, default=2, help="decode threads of the reader and evaluate")
    parser.add_argument("--repeat", type=int, default=2, help="interleaved repetitions (best is reported)")
    parser.add_argument("--data", default=None, help="reuse (or create and keep) this folder")
    args = parser.parse_args(argv)

    temp = None
    if args.data:
        folder = Path(args.data)
        folder.mkdir(parents=True, exist_ok=True)
    else:
        temp = tempfile.mkdtemp(prefix="evaluate_speed_")
        folder = Path(temp)
    try:
        if not (folder / "manifest.json").is_file():
            started = time.perf_counter()
            generate(folder, args.n, args.size)
            print(f"generated {args.n} triplets of {args.size}² in {time.perf_counter() - started:.1f} s", file=sys.stderr)
        best: dict[str, float] = {}
        counts: dict[str, int] = {}
        for _ in range(args.repeat):
            for name, measure in (("decode_triplet", lambda: time_decode_triplet(folder)),
                                  ("reader", lambda: time_reader(folder, args.workers)),
                                  ("image-diff", lambda: time_evaluate(folder, args.workers)[:2])):
                count, seconds = measure()
                counts[name] = count
                best[name] = min(best.get(name, float("inf")), seconds)
        rates = {name: counts[name] / best[name] for name in best}
        print(f"{args.n} triplets of {args.size}², workers={args.workers}, best of {args.repeat}:")
        print(f"  decode_triplet (RGB, 1 thread):           {rates['decode_triplet']:7.1f} triplets/s")
        print(f"  reader decode (gray, {args.workers} threads):          {rates['reader']:7.1f} triplets/s")
        print(f"  evaluate image-diff + object-mask:        {rates['image-diff']:7.1f} triplets/s")
        print(f"  ratio image-diff / reader decode:         {rates['image-diff'] / rates['reader']:.2f}")
        print(f"  ratio image-diff / decode_triplet:        {rates['image-diff'] / rates['decode_triplet']:.2f}")
    finally:
        if temp is not None:
            shutil.rmtree(temp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
