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

Decoding, letterbox and augmentation of one sample are :mod:`train.decoding`.
"""
from __future__ import annotations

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
from slotnet.seeding import derive_seed
from train.augmentation import Augmentation
from train.decoding import DecodedCache, augment_letterboxed, collate, decode_for_training
from train.settings import data_settings, train_settings

log = logging.getLogger("train")

# A stream that decodes nothing this many times in a row is broken data, not a few bad samples.
MAX_BAD_IN_A_ROW = 1000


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
        augmentation: Augmentation | None,  # None: no augmentation
        shuffle_buffer: int,
        shuffle_initial: int,
        cache_mb: float,
        framing: str = "none",  # data.framing: the crop around the change (slotnet.framing) or the whole triplet
        framing_miss: str = "keep",  # data.framing_miss: a crop that misses the slot kept, or re-centred on it
        framing_departure: float = 0.0,  # data.framing_departure: the share of two-region pairs cut to the departure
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
        self.framing, self.framing_miss, self.framing_departure = framing, framing_miss, float(framing_departure)
        self.cache = DecodedCache(int(cache_mb * 2**20), framing, framing_miss) if cache_mb > 0 and not zooms else None

    def _decode(self, raw: dict[str, Any], rng: np.random.Generator | None, departure: bool = False) -> dict[str, Any]:
        if self.cache is None or departure:  # the cache holds each sample's own crop; a departure crop is cut anew
            return decode_for_training(raw, self.image_size, self.augmentation, rng, self.framing, self.framing_miss,
                                       departure)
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
                # its own draw, so the augmentation's stays as it is without departure crops
                departure = self.framing_departure > 0 and np.random.default_rng(
                    derive_seed(self.seed, self.rank, stream, segment, raw_pos, "departure")).random() < self.framing_departure
                try:
                    samples.append(self._decode(raw, rng, departure))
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
    data = data_settings(cfg)
    workers = data.num_workers
    dataset = TripletStream(
        shards,
        batch_size=train_settings(cfg).batch_size,
        image_size=image_size,
        seed=int(cfg["seed"]),
        rank=rank,
        world_size=world_size,
        num_streams=max(1, workers),
        segment_batches=segment_batches,
        start_batch=start_batch,
        end_batch=end_batch,
        positions=positions,
        augmentation=Augmentation.from_config(cfg["data"]["augment"]),
        shuffle_buffer=data.shuffle_buffer,
        shuffle_initial=data.shuffle_initial,
        cache_mb=data.cache_mb,
        framing=data.framing,
        framing_miss=data.framing_miss,
        framing_departure=data.framing_departure,
    )
    if dataset.shared:
        log.warning("only %d train shards for %d processes: every rank streams all of them", len(shards), world_size)
    kwargs: dict[str, Any] = {}
    if workers > 0:
        kwargs.update(prefetch_factor=data.prefetch_factor, persistent_workers=False,
                      worker_init_fn=_init_worker)
        # One decode thread per worker (workers are the parallelism; cv2's pool would fight the training
        # process for cores). Set in THIS process before the workers fork: a forked child that touches
        # a thread pool its parent had started (cv2.setNumThreads included) can deadlock.
        cv2.setNumThreads(1)
    return torch.utils.data.DataLoader(dataset, batch_size=None, num_workers=workers, **kwargs)
