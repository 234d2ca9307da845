"""Deterministic, resumable training streams and batch-level mixing of several sources.

Every (process rank, DataLoader worker) pair - a *slot* - reads an infinite stream whose order is
a pure function of ``(seed, source index, slot)``:

* indexed sources (folders, HISS, SceneFlow): epoch-wise seeded permutations of all frames;
  slot ``s`` of ``S`` takes the global positions ``p = s (mod S)`` (exact epochs over the world);
* shards: split by node and worker (slot ``s`` reads shards ``s, s+S, ...``) when there are at
  least ``S`` shards, otherwise webdataset-style *resampled* (every slot reads all shards); each
  slot reads its shards in a fresh seeded order every pass, through a shuffle buffer of raw bytes.

Augmentation randomness of the ``j``-th element of a slot comes from
``default_rng([seed, source, slot, j])``, so an element is the same bytes whenever it is produced.
Resuming after ``k`` consumed batches re-creates each worker's stream and skips its share of
those batches *without decoding* (index arithmetic, or raw tar reads for shards); workers are
rotated so the DataLoader's round-robin continues where it stopped. Same seed, world size,
``num_workers`` and batch size => the same batches after a resume.
"""

from __future__ import annotations

import hashlib
import itertools

import numpy as np
import torch

from d3roma.data.frames import DataError, ShardFrames
from d3roma.data.transforms import SampleSpec, frame_to_sample

#: Shard members worth keeping in the shuffle buffer (the rest - normals, masks - are dropped).
KEEP_MEMBERS = ("__key__", "ir_l.png", "ir_r.png", "color.png", "color_ir.png", "depth.exr", "disp.exr",
                "raw_disp.exr", "raw_depth.exr", "meta.json")


def holdout_score(key: str) -> float:
    """Stable hash of a frame key in [0, 1): frames with score < val_fraction are held out."""
    return int(hashlib.sha1(key.encode()).hexdigest()[:8], 16) / 2**32


def worker_share(start_batches: int, role: int, num_workers: int) -> int:
    """Batches among the first ``start_batches`` that the DataLoader took from worker ``role``
    (round-robin ``i % num_workers``)."""
    return max(0, -(-(start_batches - role) // num_workers))


class FrameStream(torch.utils.data.IterableDataset):
    """Infinite stream of training samples from one opened source (see module doc).

    ``holdout``: frames with :func:`holdout_score` < holdout are excluded (and
    ``holdout_invert=True`` keeps only those). ``start_batches``: batches of ``batch_size``
    this rank already consumed from this source (for resume).
    """

    def __init__(self, source, spec: SampleSpec, *, seed: int = 0, source_index: int = 0,
                 rank: int = 0, world: int = 1, batch_size: int = 1, shuffle_buffer: int = 32,
                 holdout: float = 0.0, start_batches: int = 0):
        super().__init__()
        self.source, self.spec = source, spec
        self.seed, self.source_index = int(seed), int(source_index)
        self.rank, self.world = int(rank), int(world)
        self.batch_size, self.shuffle_buffer = int(batch_size), max(1, int(shuffle_buffer))
        self.holdout = float(holdout)
        self.start_batches = int(start_batches)
        if not isinstance(source, ShardFrames):
            keys = source.keys
            self.indices = [i for i, k in enumerate(keys) if holdout_score(k) >= self.holdout]
            if not self.indices:
                raise DataError(f"{source.root}: no training frames"
                                + (f" left after holding out {self.holdout:.0%}" if keys else ""))

    # -- raw (undecoded) streams: yield zero-argument decoders ---------------------------------
    def _indexed(self, slot: int, nslots: int):
        n = len(self.indices)
        for epoch in itertools.count():
            perm = np.random.default_rng([self.seed, self.source_index, 1_000_003, epoch]).permutation(n)
            first = (slot - epoch * n) % nslots
            for k in range(first, n, nslots):
                idx = self.indices[int(perm[k])]
                yield lambda idx=idx: self.source.load(idx, need_rgb=self.spec.need_rgb)

    def _sharded(self, slot: int, nslots: int):
        src: ShardFrames = self.source
        rng = np.random.default_rng([self.seed, self.source_index, 2_000_003, self.rank, slot])
        buf: list = []
        passes_empty = 0
        mine = src.shards[slot::nslots] if len(src.shards) >= nslots else list(src.shards)
        while True:
            order = rng.permutation(len(mine))  # a fresh shard order each pass
            got = 0
            for si in order:
                shard = mine[int(si)]
                for s in src.iter_members(shard):
                    if holdout_score(s["__key__"]) < self.holdout:
                        continue
                    got += 1
                    item = ({k: v for k, v in s.items() if k in KEEP_MEMBERS}, shard)
                    if len(buf) < self.shuffle_buffer:
                        buf.append(item)
                        continue
                    i = int(rng.integers(len(buf)))
                    out, buf[i] = buf[i], item
                    yield lambda out=out: src.decode(out[0], out[1], need_rgb=self.spec.need_rgb)
            if got == 0:
                passes_empty += 1
                if passes_empty > 1 or not buf:
                    raise DataError(f"{src.root}: shards of split {src.split!r} hold no training "
                                    "samples" + (" after hold-out" if self.holdout else ""))

    def __iter__(self):
        info = torch.utils.data.get_worker_info()
        w, nw = (info.id, info.num_workers) if info is not None else (0, 1)
        role = (w + self.start_batches) % nw  # continue the round-robin where it stopped
        skip = worker_share(self.start_batches, role, nw) * self.batch_size
        slot, nslots = self.rank * nw + role, self.world * nw
        raw = self._sharded(slot, nslots) if isinstance(self.source, ShardFrames) else \
            self._indexed(slot, nslots)
        for j, decode in enumerate(raw):
            if j < skip:
                continue
            rng = np.random.default_rng([self.seed, self.source_index, slot, j])
            yield frame_to_sample(decode(), self.spec, rng)


def make_loader(stream: FrameStream, num_workers: int = 0):
    """``DataLoader`` over a stream (batches of ``stream.batch_size``, in-order round-robin)."""
    return torch.utils.data.DataLoader(
        stream, batch_size=stream.batch_size, num_workers=num_workers,
        persistent_workers=False, prefetch_factor=2 if num_workers else None)


def choose_source(seed: int, micro_step: int, weights) -> int:
    """Which source micro-batch ``micro_step`` is drawn from: a pure function of the seed and the
    step, identical on every rank (so all ranks use one source, one resolution, per step)."""
    if len(weights) == 1:
        return 0
    p = np.asarray(weights, float)
    return int(np.random.default_rng([seed, 3_000_017, micro_step]).choice(len(p), p=p / p.sum()))


def batches_per_source(seed: int, micro_steps: int, weights) -> list[int]:
    """How many of the first ``micro_steps`` micro-batches came from each source."""
    counts = [0] * len(weights)
    for m in range(micro_steps):
        counts[choose_source(seed, m, weights)] += 1
    return counts


class MixedBatches:
    """Batch-level mixing of several sources (the paper mixes DREDS, HISS and SceneFlow this way).

    ``make(i, start_batches) -> DataLoader`` builds source ``i``'s loader. Iterating yields
    ``(source_index, batch)`` from micro-step ``start_micro`` on, forever.
    """

    def __init__(self, make, weights, *, seed: int = 0, start_micro: int = 0):
        self.make, self.weights, self.seed = make, list(weights), int(seed)
        self.start_micro = int(start_micro)

    def __iter__(self):
        counts = batches_per_source(self.seed, self.start_micro, self.weights)
        iters = [None] * len(self.weights)
        for m in itertools.count(self.start_micro):
            i = choose_source(self.seed, m, self.weights)
            if iters[i] is None:  # lazily, so unused sources start no workers
                iters[i] = iter(self.make(i, counts[i]))
            yield i, next(iters[i])
