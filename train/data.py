"""Training data: webdataset streams of (start, end, slot mask) triplets with an exact, resumable position.

Layout of the training stream (per process = per rank):

* The shard list is split between ranks by the rule of ``wds.split_by_node`` (``shards[rank::world]``,
  with the rank given explicitly by accelerate rather than read from the environment); a rank that
  would get no shard uses all of them (with its own seed) and a warning says so.
* The rank's stream is served by ``L = max(1, num_workers)`` *logical streams*. Global micro-batch
  ``b`` always comes from logical stream ``b % L``; a logical stream splits the rank's shards like
  ``wds.split_by_worker`` (``shards[l::L]``, or all of them when there are fewer shards than streams).
* Each logical stream resamples its shards forever (``resampled=True``: shuffled passes, a fresh
  order every pass), reads them with ``wds.tarfile_to_samples``, shuffles samples in a buffer,
  decodes with cv2, resizes, augments and batches. The loader yields exactly the number of batches
  the run needs (webdataset's ``with_epoch``), the same on every rank, so DDP ranks never wait.
* Every ``reseed_steps`` steps (a *segment*) each stream restarts from a seed derived from
  ``(seed, rank, stream, segment)``. Every batch carries ``(stream, segment, raw_pos)``: how many
  raw samples its stream has read in this segment. The training loop stores the last position of
  every stream in the checkpoint, and a resumed stream replays its segment up to there *without
  decoding* (tar reading and the shuffle buffer only), so the resumed batches are bit-identical to
  those of an uninterrupted run. Augmentation randomness is derived per sample from
  ``(seed, rank, stream, segment, raw_pos)``, never from a shared generator.
* Bad samples (corrupt JPEG, missing field, wrong mask size) raise :class:`SampleError` in decoding;
  they are skipped, counted in the batch (``bad``) and never fatal.

Shapes: ``start``/``end`` uint8 (B, 3, S, S), ``mask`` bool (B, S, S), S = the model's image size.
Train and infer on the same pixels: JPEGs are decoded in full (``slotnet.imageio.decode_image``, as
``slotnet evaluate`` does) and letterboxed with :func:`slotnet.preprocessing.letterbox_uint8`, the
resize of ``SlotNet.predict`` (longest side to S, antialiased bilinear, zero padding bottom/right), so
with augmentation off a batch equals what ``SlotNet.prepare_inputs`` builds from the same images.
Masks follow the same geometry (:func:`slotnet.preprocessing.letterbox_masks`: a pixel is in the mask
when at least half of it is covered), the target whose bilinear upsampling ``slotnet evaluate``
compares at the original resolution.
"""
from __future__ import annotations

import hashlib
import logging
import random
import signal
from dataclasses import dataclass, field
from itertools import islice
from typing import Any, Iterator, Mapping, Sequence

import cv2
import numpy as np
import torch
import webdataset as wds

from slotnet.errors import SampleError, UserError
from slotnet.preprocessing import letterbox_masks, letterbox_uint8
from slotnet.shardio import normalise_fields
from slotnet.triplets import decode_triplet

log = logging.getLogger("train")

# A stream that decodes nothing this many times in a row is broken data, not a few bad samples.
MAX_BAD_IN_A_ROW = 1000


def derive_seed(*parts: Any) -> int:
    """A 63-bit seed from any parts (sha256 of their text): independent streams, no shared RNG."""
    text = "|".join(str(p) for p in parts)
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little") & ((1 << 63) - 1)


# --------------------------------------------------------------------------------------------------
# decoding, resizing, augmentation
# --------------------------------------------------------------------------------------------------


def letterbox_pair(start: np.ndarray, end: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """RGB uint8 (H, W, 3) start and end -> letterboxed uint8 (S, S, 3) x2 and the valid (h, w).

    Calls :func:`slotnet.preprocessing.letterbox_uint8` (the resize of ``SlotNet.predict``) once on
    the pair; the HWC arrays are viewed as channels-last tensors, so no NCHW copy is made on the way in.
    """
    pair = torch.from_numpy(np.stack([start, end])).permute(0, 3, 1, 2)  # (2, 3, H, W), channels-last strides
    boxed, valid_hw = letterbox_uint8(pair, size)
    out = boxed.permute(0, 2, 3, 1).numpy()
    return np.ascontiguousarray(out[0]), np.ascontiguousarray(out[1]), valid_hw


def letterbox_mask(mask: np.ndarray, size: int) -> np.ndarray:
    """bool (H, W) -> bool (S, S) by :func:`slotnet.preprocessing.letterbox_masks` (coverage >= 0.5)."""
    target, _ = letterbox_masks(torch.from_numpy(np.ascontiguousarray(mask))[None], size)
    return target[0, 0].numpy() > 0.5


@dataclass(frozen=True)
class Augmentation:
    """Augmentation applied identically to start and end (and geometrically to the mask)."""

    hflip: float = 0.0
    vflip: float = 0.0
    brightness: float = 0.0
    contrast: float = 0.0
    saturation: float = 0.0
    hue_deg: float = 0.0
    scale: tuple[float, float] = (1.0, 1.0)
    pair_prob: float = 0.0
    pair_gain: float = 0.0
    pair_offset: float = 0.0
    pair_noise: float = 0.0

    @classmethod
    def from_config(cls, aug: Mapping[str, Any] | None) -> "Augmentation":
        if not aug:
            return cls()
        scale = aug.get("scale", [1.0, 1.0]) or [1.0, 1.0]
        return cls(
            hflip=float(aug.get("hflip", 0.0)),
            vflip=float(aug.get("vflip", 0.0)),
            brightness=float(aug.get("brightness", 0.0)),
            contrast=float(aug.get("contrast", 0.0)),
            saturation=float(aug.get("saturation", 0.0)),
            hue_deg=float(aug.get("hue_deg", 0.0)),
            scale=(float(scale[0]), float(scale[1])),
            pair_prob=float(aug.get("pair_prob", 0.0)),
            pair_gain=float(aug.get("pair_gain", 0.0)),
            pair_offset=float(aug.get("pair_offset", 0.0)),
            pair_noise=float(aug.get("pair_noise", 0.0)),
        )

    @property
    def zooms(self) -> bool:
        return self.scale != (1.0, 1.0)

    def crop(self, start: np.ndarray, end: np.ndarray, mask: np.ndarray, rng: np.random.Generator):
        """Random square-ish crop of side fraction ``U(scale)`` (full resolution, before resizing)."""
        if not self.zooms:
            return start, end, mask
        frac = float(rng.uniform(*self.scale))
        height, width = mask.shape
        crop_h, crop_w = max(1, int(round(height * frac))), max(1, int(round(width * frac)))
        y0 = int(rng.integers(0, height - crop_h + 1))
        x0 = int(rng.integers(0, width - crop_w + 1))
        window = (slice(y0, y0 + crop_h), slice(x0, x0 + crop_w))
        return start[window], end[window], mask[window]

    def photometric(self, start: np.ndarray, end: np.ndarray, mask: np.ndarray, rng: np.random.Generator):
        """Flips and colour jitter with ONE set of parameters for both frames (uint8 (S, S, 3))."""
        if rng.random() < self.hflip:
            start, end, mask = start[:, ::-1], end[:, ::-1], mask[:, ::-1]
        if rng.random() < self.vflip:
            start, end, mask = start[::-1], end[::-1], mask[::-1]
        if self.hue_deg > 0:
            shift = int(round(rng.uniform(-self.hue_deg, self.hue_deg) / 2.0))  # OpenCV hue is 0..179
            start, end = (_shift_hue(im, shift) for im in (start, end))
        gains = []
        if self.brightness > 0:
            gains.append(("b", float(rng.uniform(1 - self.brightness, 1 + self.brightness))))
        if self.contrast > 0:
            gains.append(("c", float(rng.uniform(1 - self.contrast, 1 + self.contrast))))
        if self.saturation > 0:
            gains.append(("s", float(rng.uniform(1 - self.saturation, 1 + self.saturation))))
        if gains:
            # The contrast pivot is the START frame's mean grey so both frames get the same affine map.
            pivot = float(cv2.cvtColor(np.ascontiguousarray(start), cv2.COLOR_RGB2GRAY).mean())
            start, end = (_jitter(im, gains, pivot) for im in (start, end))
        if self.pair_prob > 0 and rng.random() < self.pair_prob:
            # Camera differences between the two frames (exposure, sensor noise): independent per frame.
            start = _camera_jitter(start, self.pair_gain, self.pair_offset, self.pair_noise, rng)
            end = _camera_jitter(end, self.pair_gain, self.pair_offset, self.pair_noise, rng)
        return np.ascontiguousarray(start), np.ascontiguousarray(end), np.ascontiguousarray(mask)


def _shift_hue(image: np.ndarray, shift: int) -> np.ndarray:
    if shift == 0:
        return image
    hsv = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2HSV)
    hsv[..., 0] = ((hsv[..., 0].astype(np.int16) + shift) % 180).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


def _jitter(image: np.ndarray, gains: list[tuple[str, float]], pivot: float) -> np.ndarray:
    pixels = image.astype(np.float32)
    for kind, gain in gains:
        if kind == "b":
            pixels *= gain
        elif kind == "c":
            pixels = (pixels - pivot) * gain + pivot
        else:
            gray = pixels @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
            pixels = gray[..., None] + (pixels - gray[..., None]) * gain
    return np.clip(pixels + 0.5, 0, 255).astype(np.uint8)


def _camera_jitter(image: np.ndarray, gain: float, offset: float, noise: float, rng: np.random.Generator) -> np.ndarray:
    """x * U(1-gain, 1+gain) + U(-offset, offset) + N(0, noise^2), on uint8 (S, S, 3)."""
    pixels = image.astype(np.float32) * float(rng.uniform(1 - gain, 1 + gain)) + float(rng.uniform(-offset, offset))
    if noise > 0:
        pixels += rng.normal(0.0, noise, size=image.shape).astype(np.float32)
    return np.clip(pixels + 0.5, 0, 255).astype(np.uint8)


def decode_for_training(
    raw: dict[str, Any], image_size: int, augmentation: Augmentation | None, rng: np.random.Generator | None
) -> dict[str, Any]:
    """Raw webdataset sample -> ``{"key", "task", "start", "end", "mask", "valid_hw"}`` at ``image_size``.

    ``start``/``end`` uint8 (S, S, 3), ``mask`` bool (S, S), ``valid_hw`` the unpadded (h, w).
    Raises :class:`SampleError` on a bad sample. The mask is decoded with cv2 ourselves (webdataset's
    ``rgb8`` would make it 3-channel); the object mask is not needed for training and not decoded.
    JPEGs are decoded in full, never at a reduced DCT scale: a reduced decode gives other pixels
    than the decoder of ``slotnet evaluate`` / ``predict`` (see the module doc).
    """
    raw = normalise_fields(raw)  # start.jpeg / START.JPG members decode like start.jpg (as in evaluation)
    slim = {k: v for k, v in raw.items() if k != "objmask.png"}
    triplet = decode_triplet(slim)
    key, start, end, mask, task = triplet.key, triplet.start, triplet.end, triplet.slot_mask, triplet.task
    if augmentation is not None and rng is not None:
        start, end, mask = augmentation.crop(start, end, mask, rng)
    start, end, valid_hw = letterbox_pair(start, end, image_size)
    mask = letterbox_mask(mask, image_size)
    return augment_letterboxed({"key": key, "task": task, "start": start, "end": end, "mask": mask, "valid_hw": valid_hw},
                               image_size, augmentation, rng)


def augment_letterboxed(sample: dict[str, Any], image_size: int, augmentation: Augmentation | None,
                        rng: np.random.Generator | None) -> dict[str, Any]:
    """The photometric part of the augmentation (flips, colour, camera) on a letterboxed sample; new
    arrays where anything changes (the input sample is never written)."""
    if augmentation is None or rng is None:
        return sample
    start, end, mask = augmentation.photometric(sample["start"], sample["end"], sample["mask"], rng)
    # a flipped letterbox has its padding elsewhere: treat all as valid
    return dict(sample, start=start, end=end, mask=mask, valid_hw=(image_size, image_size))


class DecodedCache:
    """Decoded, letterboxed samples kept in memory (``data.cache_mb``), so that later epochs skip the
    JPEG and PNG decoding and the resize: the loader's main cost, and on a 2-core machine a cost
    the training thread pays too. Filled until ``limit_bytes``, then only read; the augmentation
    still runs on every use, so batches are exactly those of an uncached stream. Samples are kept
    read-only. Keyed by (shard url, sample key): two datasets may hold equal keys."""

    def __init__(self, limit_bytes: int) -> None:
        self.limit_bytes = int(limit_bytes)
        self.used_bytes = 0
        self.hits = 0
        self._entries: dict[tuple[str, str], dict[str, Any]] = {}

    def __len__(self) -> int:
        return len(self._entries)

    def decode(self, raw: dict[str, Any], image_size: int) -> dict[str, Any]:
        """The letterboxed, un-augmented sample of ``raw`` (from memory when seen before)."""
        key = (str(raw.get("__url__", "")), str(raw.get("__key__", "")))
        cached = self._entries.get(key)
        if cached is not None:
            self.hits += 1
            return cached
        sample = decode_for_training(raw, image_size, None, None)
        size = sum(sample[name].nbytes for name in ("start", "end", "mask"))
        if self.used_bytes + size <= self.limit_bytes:
            for name in ("start", "end", "mask"):
                sample[name].setflags(write=False)
            self._entries[key] = sample
            self.used_bytes += size
        return sample


def collate(samples: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Stack decoded samples: ``start``/``end`` uint8 (B, 3, S, S), ``mask`` bool (B, S, S), ``valid_hw`` int64 (B, 2)."""
    return {
        "start": torch.from_numpy(np.stack([s["start"] for s in samples])).permute(0, 3, 1, 2).contiguous(),
        "end": torch.from_numpy(np.stack([s["end"] for s in samples])).permute(0, 3, 1, 2).contiguous(),
        "mask": torch.from_numpy(np.stack([s["mask"] for s in samples])),
        "valid_hw": torch.tensor([s["valid_hw"] for s in samples], dtype=torch.int64),
        "keys": [s["key"] for s in samples],
        "tasks": [s["task"] for s in samples],
    }


# --------------------------------------------------------------------------------------------------
# the resumable training stream
# --------------------------------------------------------------------------------------------------


def split_shards_by_node(shards: Sequence[str], rank: int, world_size: int) -> tuple[list[str], bool]:
    """This rank's shards, as ``wds.split_by_node`` (``shards[rank::world]``); (shards, shared?).

    With fewer shards than ranks every rank streams all shards (``shared=True``): ranks then differ
    by seed only and may see the same samples.
    """
    if world_size <= 1:
        return list(shards), False
    mine = list(islice(shards, rank, None, world_size))
    if not mine:
        return list(shards), True
    return mine, False


def split_shards_by_stream(shards: Sequence[str], stream: int, num_streams: int) -> list[str]:
    """A logical stream's shards, as ``wds.split_by_worker``; all of them when there are too few."""
    if num_streams <= 1 or len(shards) < num_streams:
        return list(shards)
    return list(islice(shards, stream, None, num_streams))


def resampled_urls(shards: Sequence[str], seed: int) -> Iterator[dict[str, str]]:
    """Endless shard urls (``resampled=True``): a fresh seeded permutation every pass."""
    rng = random.Random(seed)
    order = list(shards)
    while True:
        rng.shuffle(order)
        for url in order:
            yield {"url": url}


@dataclass
class StreamPosition:
    """Where one logical stream stands: the segment and the raw samples read in it."""

    segment: int
    raw_pos: int


@dataclass
class DataState:
    """The resumable data position of one rank (saved in every checkpoint).

    ``positions[stream]`` is the position after the last batch the training loop CONSUMED from that
    stream (not what workers prefetched). ``batches`` counts consumed micro-batches.
    """

    batches: int = 0
    positions: dict[int, StreamPosition] = field(default_factory=dict)
    bad_samples: int = 0

    def consume(self, batch: Mapping[str, Any]) -> None:
        self.batches = int(batch["index"]) + 1
        self.positions[int(batch["stream"])] = StreamPosition(int(batch["segment"]), int(batch["raw_pos"]))
        self.bad_samples += int(batch["bad"])

    def state_dict(self) -> dict[str, Any]:
        return {
            "batches": self.batches,
            "bad_samples": self.bad_samples,
            "positions": {str(k): [v.segment, v.raw_pos] for k, v in self.positions.items()},
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.batches = int(state["batches"])
        self.bad_samples = int(state.get("bad_samples", 0))
        self.positions = {int(k): StreamPosition(int(v[0]), int(v[1])) for k, v in state["positions"].items()}


class TripletStream(torch.utils.data.IterableDataset):
    """Exactly the micro-batches ``[start_batch, end_batch)`` of one rank, resumable (see module doc).

    Yields collated batches (see :func:`collate`) plus ``index``, ``stream``, ``segment``,
    ``raw_pos``, ``bad`` (bad samples skipped while building it) and ``errors`` (their messages).
    """

    def __init__(
        self,
        shards: Sequence[str],
        *,
        batch_size: int,
        image_size: int,
        seed: int,
        rank: int,
        world_size: int,
        num_streams: int,
        segment_batches: int,
        start_batch: int,
        end_batch: int,
        positions: Mapping[int, StreamPosition] | None = None,
        augmentation: Augmentation | None = None,
        shuffle_buffer: int = 256,
        shuffle_initial: int = 64,
        cache_mb: float = 0.0,
    ) -> None:
        super().__init__()
        if not shards:
            raise ValueError("TripletStream needs at least one shard")
        self.rank_shards, self.shared = split_shards_by_node(shards, rank, world_size)
        self.batch_size = int(batch_size)
        self.image_size = int(image_size)
        self.seed = int(seed)
        self.rank = int(rank)
        self.num_streams = max(1, int(num_streams))
        self.segment_batches = max(1, int(segment_batches))
        self.start_batch = int(start_batch)
        self.end_batch = int(end_batch)
        self.positions = dict(positions or {})
        self.augmentation = augmentation
        self.shuffle_buffer = int(shuffle_buffer)
        self.shuffle_initial = int(shuffle_initial)
        # a zooming crop happens before the letterbox: nothing decoded is reusable then
        zooms = augmentation is not None and augmentation.zooms
        self.cache = DecodedCache(int(cache_mb * 2**20)) if cache_mb > 0 and not zooms else None

    def _decode(self, raw: dict[str, Any], rng: np.random.Generator | None) -> dict[str, Any]:
        if self.cache is None:
            return decode_for_training(raw, self.image_size, self.augmentation, rng)
        return augment_letterboxed(self.cache.decode(raw, self.image_size), self.image_size, self.augmentation, rng)

    def __len__(self) -> int:
        return max(0, self.end_batch - self.start_batch)

    def _raw_samples(self, stream: int, segment: int) -> Iterator[dict[str, Any]]:
        """Undecoded samples of one stream in one segment: resampled shards -> tar -> shuffle buffer."""
        shards = split_shards_by_stream(self.rank_shards, stream, self.num_streams)
        urls = resampled_urls(shards, derive_seed(self.seed, self.rank, stream, segment, "shards"))
        samples = wds.tarfile_to_samples(handler=wds.warn_and_continue)(urls)
        if self.shuffle_buffer > 1:
            rng = random.Random(derive_seed(self.seed, self.rank, stream, segment, "shuffle"))
            samples = wds.shuffle(self.shuffle_buffer, self.shuffle_initial, rng=rng)(samples)
        return samples

    def stream_batches(self, stream: int, indices: Sequence[int]) -> Iterator[dict[str, Any]]:
        """The batches with global ``indices`` (all ``≡ stream mod num_streams``, increasing)."""
        raw_iter: Iterator[dict[str, Any]] | None = None
        current_segment = -1
        raw_pos = 0
        for index in indices:
            segment = index // self.segment_batches
            if segment != current_segment:
                current_segment = segment
                raw_iter = self._raw_samples(stream, segment)
                raw_pos = 0
                saved = self.positions.get(stream)
                if saved is not None and saved.segment == segment and index == self._first_index(stream):
                    # Resume inside a segment: replay the raw stream (no decoding) up to the saved position.
                    for _ in range(saved.raw_pos):
                        next(raw_iter)
                    raw_pos = saved.raw_pos
            assert raw_iter is not None
            samples: list[dict[str, Any]] = []
            bad = 0
            errors: list[str] = []
            while len(samples) < self.batch_size:
                if bad > MAX_BAD_IN_A_ROW and not samples:
                    raise UserError(
                        f"data.train: {bad} samples in a row failed to decode (last: {errors[-1] if errors else '?'})"
                    )
                raw = next(raw_iter)
                raw_pos += 1
                rng = None
                if self.augmentation is not None:
                    rng = np.random.default_rng(derive_seed(self.seed, self.rank, stream, segment, raw_pos, "aug"))
                try:
                    samples.append(self._decode(raw, rng))
                except SampleError as err:
                    bad += 1
                    if len(errors) < 5:
                        errors.append(str(err))
            batch = collate(samples)
            batch.update(index=index, stream=stream, segment=segment, raw_pos=raw_pos, bad=bad, errors=errors)
            yield batch

    def _first_index(self, stream: int) -> int:
        """The first global batch index at or after ``start_batch`` served by ``stream``."""
        offset = (stream - self.start_batch) % self.num_streams
        return self.start_batch + offset

    def __iter__(self) -> Iterator[dict[str, Any]]:
        info = torch.utils.data.get_worker_info()
        if info is None:
            # In-process: interleave all logical streams round robin, exactly as workers would.
            iterators = [
                self.stream_batches(
                    (self.start_batch + w) % self.num_streams,
                    range(self.start_batch + w, self.end_batch, self.num_streams),
                )
                for w in range(self.num_streams)
            ]
            for index in range(self.start_batch, self.end_batch):
                yield next(iterators[(index - self.start_batch) % self.num_streams])
            return
        if info.num_workers != self.num_streams:
            raise RuntimeError(f"TripletStream built for {self.num_streams} streams, loader has {info.num_workers} workers")
        # DataLoader hands out worker w's batches in turn, starting at worker 0, so worker w plays the
        # stream whose next batch is start_batch + w.
        worker = info.id
        stream = (self.start_batch + worker) % self.num_streams
        yield from self.stream_batches(stream, range(self.start_batch + worker, self.end_batch, self.num_streams))


def _init_worker(_worker_id: int) -> None:
    # Ctrl-C reaches the whole process group; the training process handles it, workers must not die first.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def make_train_loader(
    shards: Sequence[str],
    cfg: Mapping[str, Any],
    *,
    image_size: int,
    rank: int,
    world_size: int,
    start_batch: int,
    end_batch: int,
    segment_batches: int,
    positions: Mapping[int, StreamPosition] | None = None,
) -> torch.utils.data.DataLoader:
    """The training DataLoader (``batch_size=None``: batching happens in the stream)."""
    data = cfg["data"]
    workers = int(data["num_workers"])
    dataset = TripletStream(
        shards,
        batch_size=int(cfg["train"]["batch_size"]),
        image_size=image_size,
        seed=int(cfg["seed"]),
        rank=rank,
        world_size=world_size,
        num_streams=max(1, workers),
        segment_batches=segment_batches,
        start_batch=start_batch,
        end_batch=end_batch,
        positions=positions,
        augmentation=Augmentation.from_config(data.get("augment")),
        shuffle_buffer=int(data["shuffle_buffer"]),
        shuffle_initial=int(data["shuffle_initial"]),
        cache_mb=float(data.get("cache_mb") or 0),
    )
    if dataset.shared:
        log.warning("only %d train shards for %d processes: every rank streams all of them", len(shards), world_size)
    kwargs: dict[str, Any] = {}
    if workers > 0:
        kwargs.update(prefetch_factor=int(data["prefetch_factor"]), persistent_workers=False,
                      worker_init_fn=_init_worker)
        # One decode thread per worker (workers are the parallelism; cv2's pool would fight the training
        # process for cores). Set in THIS process before the workers fork: a forked child that touches
        # a thread pool its parent had started (cv2.setNumThreads included) can deadlock.
        cv2.setNumThreads(1)
    return torch.utils.data.DataLoader(dataset, batch_size=None, num_workers=workers, **kwargs)
