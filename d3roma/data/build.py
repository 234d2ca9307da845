"""Glue from a :class:`d3roma.config.TrainConfig` to opened sources, the sample spec, the mixed
training batches and the validation set."""

from __future__ import annotations

import warnings

from d3roma.conditioning import cond_keys, is_stereo
from d3roma.config import DataConfig, SourceConfig, TrainConfig
from d3roma.data.frames import DataError, ShardFrames, open_source
from d3roma.data.stream import FrameStream, MixedBatches, holdout_score, make_loader
from d3roma.data.transforms import SampleSpec, frame_to_sample
from hiss_gen.errors import ConfigError


def resolve_flip(hflip: str, cond: str) -> str:
    """``DataConfig.hflip`` -> the flip actually applied for ``cond`` (ConfigError if unsafe)."""
    stereo, rgb = is_stereo(cond), "rgb" in cond_keys(cond)
    if hflip == "off":
        return "off"
    if hflip == "auto":
        if stereo and rgb:
            warnings.warn(f"--hflip auto: disabled for {cond!r} (no right colour view to swap)")
            return "off"
        return "swap" if stereo else "plain"
    if hflip == "plain" and stereo:
        raise ConfigError(f"--hflip plain breaks the left/right geometry of --cond {cond!r}; "
                          "use --hflip swap (mirror and swap the views) or off")
    if hflip == "swap" and rgb:
        raise ConfigError(f"--hflip swap cannot be used with --cond {cond!r} (no right colour "
                          "view); use off" + ("" if stereo else " or plain"))
    return hflip


def sample_spec(cfg: TrainConfig, *, train: bool = True) -> SampleSpec:
    """Training (random crop + flip) or validation (centred crop, no flip) spec for ``cfg``."""
    d = cfg.data
    mm = "gt" if cfg.cond == "rgb" else d.minmax_source
    return SampleSpec(
        crop=tuple(d.crop) if d.crop else None, random_crop=train,
        resize=tuple(d.resize) if d.resize else None,
        flip=resolve_flip(d.hflip, cfg.cond) if train else "off", flip_prob=d.flip_prob,
        norm=d.norm, max_disp=d.max_disp, minmax_source=mm, need_rgb="rgb" in cond_keys(cfg.cond))


def _open(sc: SourceConfig, d: DataConfig, split: str | None = None):
    return open_source(sc.path, sc.kind, split or sc.split, fxb=sc.fxb, min_depth=d.min_depth,
                       max_depth=d.max_depth, skip_words=tuple(sc.skip_words), raw_dir=sc.raw_dir)


def open_sources(cfg: TrainConfig) -> list:
    """Open every training source (DataError naming the path if one is missing / empty)."""
    if not cfg.data.sources:
        raise ConfigError("--data: at least one data directory is required")
    return [_open(sc, cfg.data) for sc in cfg.data.sources]


def _holdout_for(cfg: TrainConfig, i: int, src=None) -> float:
    """Hold-out threshold of training source ``i`` (frames with ``holdout_score < threshold`` are
    validation frames): only the first source, when validation has no ``val_split`` of its own.
    Indexed sources always hold out at least one frame (if they have two or more), so tiny
    datasets still validate; shards use the plain hash fraction (no key scan)."""
    if not (i == 0 and not cfg.data.val_path and _val_split_missing(cfg)):
        return 0.0
    frac = cfg.data.val_fraction
    if frac > 0 and src is not None and not isinstance(src, ShardFrames) and len(src.keys) > 1:
        lowest = min(holdout_score(k) for k in src.keys)
        frac = max(frac, lowest + 1e-12)
    return frac


def _val_split_missing(cfg: TrainConfig) -> bool:
    """True if the validation source has no ``val_split`` (then training frames are held out)."""
    try:
        _open(_val_source_cfg(cfg), cfg.data, cfg.data.val_split)
        return False
    except DataError:
        return True


def _val_source_cfg(cfg: TrainConfig) -> SourceConfig:
    if cfg.data.val_path:
        return SourceConfig(path=cfg.data.val_path)
    return cfg.data.sources[0]


def train_batches(cfg: TrainConfig, sources, *, rank: int = 0, world: int = 1,
                  start_micro: int = 0) -> MixedBatches:
    """Infinite ``(source_index, batch)`` iterator from micro-step ``start_micro`` on."""
    spec = sample_spec(cfg, train=True)
    d = cfg.data

    def make(i, start_batches):
        stream = FrameStream(sources[i], spec, seed=cfg.seed, source_index=i, rank=rank,
                             world=world, batch_size=d.batch_size, shuffle_buffer=d.shuffle_buffer,
                             holdout=_holdout_for(cfg, i, sources[i]), start_batches=start_batches)
        return make_loader(stream, d.num_workers)

    weights = [sc.weight for sc in cfg.data.sources]
    for i, s in enumerate(sources):  # fail early (in the main process) on empty sources
        if not isinstance(s, ShardFrames):
            FrameStream(s, spec, holdout=_holdout_for(cfg, i, s))
    return MixedBatches(make, weights, seed=cfg.seed, start_micro=start_micro)


def validation_samples(cfg: TrainConfig) -> list[dict]:
    """Up to ``val_max_frames`` validation samples (centred crop, deterministic): the
    ``val_split`` of the validation source, or its held-out ``val_fraction`` of training keys.
    Empty list when validation is impossible (no split and ``val_fraction == 0``)."""
    d = cfg.data
    if d.val_max_frames <= 0 or cfg.val_every <= 0:
        return []
    sc = _val_source_cfg(cfg)
    spec = sample_spec(cfg, train=False)
    if not _val_split_missing(cfg):
        src, keep = _open(sc, d, d.val_split), (lambda k: True)
    elif d.val_fraction > 0:
        src = _open(sc, d)
        thr = _holdout_for(cfg, 0, src) if not d.val_path else d.val_fraction
        keep = lambda k: holdout_score(k) < thr  # noqa: E731
    else:
        return []
    out = []
    if isinstance(src, ShardFrames):
        for sh in src.shards:
            for m in src.iter_members(sh):
                if keep(m["__key__"]):
                    out.append(frame_to_sample(src.decode(m, sh, need_rgb=spec.need_rgb), spec))
                if len(out) >= d.val_max_frames:
                    return out
        return out
    for i, k in enumerate(src.keys):
        if keep(k):
            out.append(frame_to_sample(src.load(i, need_rgb=spec.need_rgb), spec))
        if len(out) >= d.val_max_frames:
            break
    return out
