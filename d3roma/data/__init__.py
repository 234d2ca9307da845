"""Data readers for d3roma: frames from shards / folders / published HISS / SceneFlow
(:mod:`d3roma.data.frames`), frame -> sample transforms (:mod:`d3roma.data.transforms`) and
deterministic, resumable, mixed training streams (:mod:`d3roma.data.stream`).

Typical evaluation use (full resolution, deterministic order)::

    from d3roma.data import open_source, iter_frames, frame_to_sample, SampleSpec
    src = open_source("data/shards", split="test")
    for frame in iter_frames(src):
        sample = frame_to_sample(frame, SampleSpec(crop=None, norm="fixed"))
"""

from d3roma.data.frames import (  # noqa: F401
    REQUIRED_MEMBERS, DataError, FolderFrames, SceneFlowFrames, ShardFrames, assemble_frame,
    decode_shard_sample, detect_kind, iter_frames, open_source)
from d3roma.data.transforms import SampleSpec, frame_to_sample, warp_to_right  # noqa: F401
from d3roma.data.stream import FrameStream, MixedBatches, make_loader  # noqa: F401
from d3roma.data.build import (  # noqa: F401
    open_sources, sample_spec, train_batches, validation_samples)
