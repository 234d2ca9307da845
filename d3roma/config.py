"""Training / model / diffusion configuration as documented dataclasses (one docstring per field),
named model presets, and JSON round-tripping. The resolved :class:`TrainConfig` is saved as
``{out}/config.json`` and, inside every checkpoint, as ``d3roma_config.json``.

Sizes are ``(width, height)`` in pixels everywhere in this module (as on the CLI: ``320x240``).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any

from hiss_gen.options import bounded, check_fields, flag_for
from hiss_gen.errors import ConfigError, unknown_name
from d3roma.conditioning import COND_MODES, check_mode, cond_keys
from d3roma.normalize import NORM_MODES
from d3roma.target import TARGETS
from hiss_gen.io import atomic_write_text, read_text_file

SOURCE_KINDS = ("auto", "shards", "folders", "hiss", "sceneflow")
HFLIP_MODES = ("off", "auto", "swap", "plain")
PREDICTION_TYPES = ("sample", "epsilon", "v_prediction")
NOISE_TYPES = ("gaussian", "pyramid")
LOSS_TYPES = ("mse", "l1")
MIXED_PRECISION = ("no", "fp16", "bf16")
MINMAX_SOURCES = ("raw", "gt")


class _Checked:
    """A config dataclass that checks its fields' bounds and choices when built, so an API
    caller's values and a loaded ``config.json``'s meet the command line's checks."""

    def __post_init__(self):
        check_fields(self)


@dataclass
class SourceConfig(_Checked):
    """One training data source (mixed with the others at the batch level)."""

    path: str = bounded("", option=False)
    """Shard folder (``.../shards`` with ``{split}-*.tar``), our folder layout root, a published
    HISS root (``{root}/{split}/**/*depth.exr``) or a SceneFlow root."""
    kind: str = bounded("auto", choices=SOURCE_KINDS, flag="--data PATH:KIND", option=False)
    """One of ``SOURCE_KINDS``; ``auto`` detects from the folder contents."""
    weight: float = bounded(1.0, gt=0, le=1e6, flag="--data PATH@WEIGHT", option=False)
    """Relative probability that a batch is drawn from this source."""
    split: str = "train"
    """Split to train on (shard prefix / sub-folder; for SceneFlow ``TRAIN``/``TEST``)."""
    skip_words: tuple[str, ...] = bounded((), metavar="WORD[,WORD...]")
    """Skip frames whose path contains any of these words (the official HISS loader skips
    ``glass``, ``mirror``, ``bed``); empty = keep everything."""
    raw_dir: str = bounded("", flag="--sceneflow-raw", metavar="DIR")
    """SceneFlow only: root of precomputed raw disparity PFMs mirroring ``disparity/``; empty =
    compute raw disparity on the fly with OpenCV SGBM."""
    fxb: float = bounded(0.0, ge=0, le=1e7)
    """Override ``fx * baseline`` (px*m) for sources without meta.json (0 = default: HISS camera
    446.31 * 0.055; SceneFlow 1050 * 1.0)."""


@dataclass
class DataConfig(_Checked):
    """Data loading, augmentation and normalisation."""

    sources: list[SourceConfig] = field(default_factory=list)
    """Training sources; batches are drawn from one source at a time by weight."""
    val_path: str = bounded("", flag="--val-data", metavar="PATH")
    """Source for validation (default: the first source)."""
    val_split: str = "val"
    """Held-out split for validation EPE. If the source has no such split, ``val_fraction`` of
    the training frames (chosen by a hash of the frame key) is held out instead."""
    val_fraction: float = bounded(0.1, ge=0, lt=1)
    """Fraction of frame keys held out when there is no ``val_split`` (0 disables validation)."""
    val_max_frames: int = bounded(8, ge=0, le=100_000)
    """At most this many validation frames per validation run."""
    crop: tuple[int, int] = bounded((320, 240), ge=1, le=65536, check=lambda v: _wh(v))
    """Random crop ``(W, H)`` (the paper: 320x240). Must fit inside every image."""
    resize: tuple[int, int] | None = bounded(None, ge=1, le=65536, check=lambda v: _wh(v))
    """Resize whole images to ``(W, H)`` before cropping (disparity scaled with the width);
    ``None`` keeps the native resolution."""
    hflip: str = bounded("off", choices=HFLIP_MODES)
    """Horizontal flip augmentation: ``off`` (paper); ``swap`` mirrors both views and swaps them
    (GT and raw disparity re-projected into the new left view, occlusions marked invalid);
    ``plain`` mirrors (only for modes without a stereo pair); ``auto`` picks swap/plain."""
    flip_prob: float = bounded(0.5, ge=0, le=1)
    """Probability of a flip when ``hflip`` is not ``off``."""
    norm: str = bounded("fixed", choices=NORM_MODES)
    """Disparity normalisation (``d3roma.normalize.NORM_MODES``): ``fixed`` or ``minmax``."""
    max_disp: float = bounded(128.0, gt=0, le=100_000)
    """Upper bound (px) of the ``fixed`` normalisation (official default 128)."""
    minmax_source: str = bounded("raw", choices=MINMAX_SOURCES)
    """``minmax`` only: range taken from the ``raw`` disparity (invertible at inference) or the
    ``gt`` (scale-and-shift invariant; the ``rgb`` mode forces ``gt``)."""
    batch_size: int = bounded(6, ge=1, le=65_536)
    """Per-process batch size (the paper: 6 per GPU x 8 GPUs)."""
    num_workers: int = bounded(2, ge=0, le=256)
    """DataLoader worker processes per source (0 = load in the main process)."""
    shuffle_buffer: int = bounded(256, ge=1, le=1_000_000)
    """Shard streams: samples held in the shuffle buffer of each worker."""
    min_depth: float = bounded(0.0, ge=0, le=1e4)
    """Valid GT depth lower bound (m); 0 = from each frame's meta.json camera (HISS: 0.2)."""
    max_depth: float = bounded(0.0, ge=0, le=1e4)
    """Valid GT depth upper bound (m); 0 = from meta.json (HISS: 5.0)."""
    frame_size: tuple[int, int] | None = bounded(
        None, ge=1, le=65536, check=lambda v: _wh(v), option=False
    )
    """Recorded by ``d3roma-train`` (not an option): ``(W, H)`` of the first training source's
    frames after ``resize``, the model's training scale. ``d3roma-infer`` and ``d3roma-eval``
    sample at this width by default (disparity rescaled with it)."""


@dataclass
class ModelConfig(_Checked):
    """The denoising UNet (diffusers ``UNet2DModel``) or a pretrained latent variant."""

    preset: str = bounded("d3roma-pixel", option=False)
    """Name in ``MODEL_PRESETS`` this config was built from (informational once resolved)."""
    block_out_channels: tuple[int, ...] = bounded(
        (128, 128, 256, 256, 512, 512), ge=1, le=65536, option=False
    )
    """Channels per resolution level; the input must be a multiple of ``2**(levels-1)``
    (inputs are padded and the output cropped back by ``d3roma.model.unet_forward``)."""
    down_block_types: tuple[str, ...] = bounded(
        ("DownBlock2D",) * 4 + ("AttnDownBlock2D", "DownBlock2D"), option=False
    )
    """diffusers down block per level (spatial attention at the second-to-last level)."""
    up_block_types: tuple[str, ...] = bounded(
        ("UpBlock2D", "AttnUpBlock2D") + ("UpBlock2D",) * 4, option=False
    )
    """diffusers up block per level, deepest first."""
    layers_per_block: int = bounded(2, ge=1, le=16, option=False)
    """ResNet layers per block."""
    norm_num_groups: int = bounded(32, ge=1, le=4096, option=False)
    """GroupNorm groups (must divide every channel count)."""
    attention_head_dim: int = bounded(8, ge=1, le=4096, option=False)
    """Channels per attention head."""
    add_attention: bool = bounded(True, option=False)
    """Self-attention in the mid block (deepest level). Off for ``tiny``: with only 2 levels the
    deepest level is half resolution, and attention there costs O((H*W/4)^2) on CPU."""
    pretrained_dir: str = bounded("", flag="--pretrained", metavar="DIR")
    """Local directory with a pretrained ``unet/`` (and ``vae/`` if ``latent``); its ``conv_in``
    is widened to the conditioning channels. Never downloads."""
    latent: bool = False
    """Latent variant: disparity and conditions are encoded with the VAE in ``pretrained_dir``."""


@dataclass
class DiffusionConfig(_Checked):
    """DDPM training objective."""

    num_train_timesteps: int = bounded(128, ge=2, le=100_000, flag="--timesteps")
    """Diffusion steps T (the paper: 128)."""
    beta_schedule: str = bounded("squaredcos_cap_v2", option=False)
    """diffusers beta schedule (cosine, as in the paper)."""
    beta_start: float = bounded(1e-4, gt=0, lt=1, option=False)
    """First beta (used by linear schedules)."""
    beta_end: float = bounded(0.02, gt=0, lt=1, option=False)
    """Last beta (used by linear schedules)."""
    prediction_type: str = bounded("sample", choices=PREDICTION_TYPES)
    """Network target: ``sample`` (x0), ``epsilon`` or ``v_prediction``."""
    clip_sample: bool = bounded(True, option=False)
    """Clip x0 to [-clip_sample_range, clip_sample_range] while sampling (official default)."""
    clip_sample_range: float = bounded(1.0, gt=0, le=1e6, option=False)
    """Range of ``clip_sample``."""
    noise: str = bounded("pyramid", choices=NOISE_TYPES)
    """``pyramid`` (multi-resolution noise as in Marigold; the paper's appendix) or ``gaussian``
    (standard white noise; the paper's "randn noise" ablation)."""
    pyramid_discount: float = bounded(0.9, gt=0, le=1, option=False)
    """Pyramid noise: weight ratio between successive (coarser) levels."""
    loss: str = bounded("mse", choices=LOSS_TYPES)
    """``mse`` (paper) or ``l1``, averaged over valid GT pixels."""
    val_inference_steps: int = bounded(10, ge=1, le=100_000, flag="--val-steps")
    """DDPM steps of the validation sampler."""
    target: str = bounded("direct", choices=TARGETS)
    """What the diffusion variable is (``d3roma.target.TARGETS``): ``direct`` (the paper: the
    normalised GT disparity), ``residual`` (the correction to the normalised raw disparity; the
    sampler adds the raw back, so a zero output keeps it) or ``blend`` (a second output channel,
    a confidence ``c``: x0 = c * raw + (1 - c) * prediction; needs ``prediction_type``
    ``sample``). ``residual`` and ``blend`` need a ``raw`` condition and a pixel-space model.
    Saved with the checkpoint, so ``d3roma-eval`` / ``d3roma-infer`` sample it the same way."""


@dataclass
class OptimConfig(_Checked):
    """Optimiser, accumulation, EMA."""

    lr: float = bounded(1e-4, gt=0, le=10)
    """Constant learning rate of AdamW (after warm-up)."""
    weight_decay: float = bounded(0.0, ge=0, le=10)
    """AdamW weight decay."""
    adam_betas: tuple[float, float] = bounded((0.9, 0.999), ge=0, lt=1, option=False)
    """AdamW betas."""
    warmup_steps: int = bounded(0, ge=0, le=10**12)
    """Linear warm-up steps (0: constant from the start)."""
    grad_accum: int = bounded(1, ge=1, le=65_536)
    """Gradient accumulation steps per optimiser step."""
    max_grad_norm: float = bounded(1.0, ge=0, le=1e6)
    """Gradient clipping (0 disables)."""
    ema: bool = False
    """Keep an exponential moving average of the weights (exported as the run's ``unet/``)."""
    ema_decay: float = bounded(0.999, ge=0, lt=1)
    """EMA decay."""


@dataclass
class TrainConfig(_Checked):
    """A whole training run (what ``d3roma-train`` resolves and saves as ``config.json``)."""

    out: str = bounded("runs/exp", option=False)
    """Run folder: config.json, checkpoints/, logs/, and the final ``unet/``, ``scheduler/``."""
    cond: str = bounded("left+right+raw", choices=tuple(COND_MODES))
    """Conditioning mode: ``left+right+raw`` (the paper), ``left+right``, ``rgb+raw``,
    ``rgb+left+right+raw`` or ``rgb`` (``d3roma.conditioning.COND_MODES``)."""
    seed: int = bounded(0, ge=0, le=2**63 - 1)
    """Seed of everything random (data order, crops, noise, timesteps, init)."""
    max_steps: int = bounded(100_000, ge=1, le=10**12)
    """Optimiser steps to train."""
    mixed_precision: str = bounded("no", choices=MIXED_PRECISION)
    """Accelerate mixed precision: ``no``, ``fp16``, ``bf16``."""
    channels_last: bool = False
    """Keep the UNet in channels-last memory format (faster convolutions on recent GPUs,
    notably with bf16; same numbers up to rounding)."""
    time_budget: float = bounded(0.0, ge=0, le=10**9, metavar="SECONDS")
    """Stop training after this many seconds (checkpoint, validation and final export at the
    step reached, as at ``max_steps``); 0 = no limit."""
    save_every: int = bounded(1000, ge=1, le=10**12)
    """Save a resumable checkpoint every N optimiser steps (and at the end)."""
    val_every: int = bounded(1000, ge=0, le=10**12)
    """Validation EPE every N optimiser steps (0 disables)."""
    log_every: int = bounded(10, ge=1, le=10**12)
    """TensorBoard scalars every N optimiser steps."""
    keep_checkpoints: int = bounded(3, ge=0, le=100_000)
    """Keep the newest N checkpoints (0 = all)."""
    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    diffusion: DiffusionConfig = field(default_factory=DiffusionConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)


# ------------------------------------------------------------------------------------- presets
MODEL_PRESETS: dict[str, ModelConfig] = {
    # The paper's DREDS / HISS network: 6 levels, attention at the second-to-last; 113.7 M params.
    "d3roma-pixel": ModelConfig(preset="d3roma-pixel"),
    # One-GPU size: 5 levels (inputs padded to multiples of 16), attention at the second-to-last
    # level as in the paper's layout (at 1/8 resolution: 1200 tokens for 320x240); 8.7 M params.
    "small": ModelConfig(
        preset="small",
        block_out_channels=(32, 64, 128, 128, 128),
        down_block_types=("DownBlock2D",) * 3 + ("AttnDownBlock2D", "DownBlock2D"),
        up_block_types=("UpBlock2D", "AttnUpBlock2D") + ("UpBlock2D",) * 3,
        layers_per_block=2,
        norm_num_groups=16,
        attention_head_dim=32,
    ),
    # CPU proof-of-concept size: 4 levels (inputs padded to multiples of 8), no attention,
    # 1.0 M params; about 0.2 s per 160x96 training sample on 2 CPU cores.
    "cpu": ModelConfig(
        preset="cpu",
        block_out_channels=(16, 32, 64, 64),
        down_block_types=("DownBlock2D",) * 4,
        up_block_types=("UpBlock2D",) * 4,
        layers_per_block=1,
        norm_num_groups=8,
        attention_head_dim=8,
        add_attention=False,
    ),
    # Tests: 2 levels, ~41 k parameters (inputs padded to even sizes).
    "tiny": ModelConfig(
        preset="tiny",
        block_out_channels=(8, 16),
        down_block_types=("DownBlock2D", "DownBlock2D"),
        up_block_types=("UpBlock2D", "UpBlock2D"),
        layers_per_block=1,
        norm_num_groups=4,
        attention_head_dim=4,
        add_attention=False,
    ),
}


def model_preset(name: str) -> ModelConfig:
    """A copy of ``MODEL_PRESETS[name]``; ConfigError (with the closest name) if unknown."""
    if name not in MODEL_PRESETS:
        raise unknown_name("model preset", name, MODEL_PRESETS, "--preset")
    return dataclasses.replace(MODEL_PRESETS[name])


# ---------------------------------------------------------------------------------- validation
def _wh(v) -> None:
    """ValueError unless ``v`` is None or a ``(W, H)`` pair."""
    if v is not None and (not isinstance(v, (tuple, list)) or len(v) != 2):
        raise ValueError(f"expected WxH (two sizes), got {str(v)[:60]}")


def validate(cfg: TrainConfig) -> TrainConfig:
    """Check a whole run config: every field's declared bounds and choices (each config
    dataclass checks its own on construction too; this catches values set afterwards), then the
    rules between fields. ConfigError naming the option. Returns cfg."""
    check_fields(cfg)
    check_mode(cfg.cond)
    d, m, f = cfg.data, cfg.model, cfg.diffusion
    if f.target != "direct":
        if "raw" not in cond_keys(cfg.cond):
            raise ConfigError(
                f"--target {f.target}: needs the raw disparity among the conditions; "
                f"--cond {cfg.cond} has none (use left+right+raw, rgb+raw or "
                "rgb+left+right+raw)"
            )
        if m.latent:
            raise ConfigError(f"--target {f.target}: pixel-space models only (not with --latent)")
    if f.target == "blend":
        if f.prediction_type != "sample":
            raise ConfigError(
                f"--target blend: needs --prediction-type sample (the blend is "
                f"taken on the x0 prediction), got {f.prediction_type}"
            )
        if m.pretrained_dir:
            raise ConfigError(
                "--target blend: needs a fresh UNet with 2 output channels; not with --pretrained"
            )
    if d.max_depth > 0 and d.min_depth >= d.max_depth:
        raise ConfigError(
            f"--min-depth {d.min_depth:g} must be below --max-depth {d.max_depth:g} "
            "(0 = from each frame's camera)"
        )
    if f.val_inference_steps > f.num_train_timesteps:
        raise ConfigError(
            f"{flag_for(DiffusionConfig, 'val_inference_steps')} {f.val_inference_steps} must be "
            f"at most {flag_for(DiffusionConfig, 'num_train_timesteps')} {f.num_train_timesteps}"
        )
    if f.beta_schedule == "linear" and f.beta_start >= f.beta_end:
        raise ConfigError(
            f"diffusion.beta_start {f.beta_start:g} must be below beta_end {f.beta_end:g}"
        )
    if len(m.down_block_types) != len(m.block_out_channels) or len(m.up_block_types) != len(
        m.block_out_channels
    ):
        raise ConfigError(
            "model: block_out_channels, down_block_types and up_block_types must "
            f"have the same length, got {m.block_out_channels}, "
            f"{m.down_block_types}, {m.up_block_types}"
        )
    bad = [c for c in m.block_out_channels if c % m.norm_num_groups]
    if bad:
        raise ConfigError(
            f"model: norm_num_groups {m.norm_num_groups} does not divide channels {bad}"
        )
    if m.latent and not m.pretrained_dir:
        raise ConfigError(
            f"--latent needs {flag_for(ModelConfig, 'pretrained_dir')} DIR (a local folder with "
            "unet/ and vae/)"
        )
    return cfg


# ---------------------------------------------------------------------------------------- JSON
def to_dict(cfg) -> dict[str, Any]:
    """Plain-JSON dict of a config dataclass (tuples become lists)."""
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def _build(cls, data: dict, where: str):
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected an object, got {type(data).__name__}")
    names = {f.name: f for f in dataclasses.fields(cls)}
    unknown = [k for k in data if k not in names]
    if unknown:
        raise unknown_name("config field", unknown[0], names, where)
    kwargs = {}
    sub = {
        "data": DataConfig,
        "model": ModelConfig,
        "diffusion": DiffusionConfig,
        "optim": OptimConfig,
    }
    for k, v in data.items():
        if cls is TrainConfig and k in sub:
            kwargs[k] = _build(sub[k], v, f"{where}.{k}")
        elif cls is DataConfig and k == "sources":
            kwargs[k] = [_build(SourceConfig, s, f"{where}.sources[{i}]") for i, s in enumerate(v)]
        elif isinstance(v, list):
            kwargs[k] = tuple(v)
        else:
            kwargs[k] = v
    try:
        return cls(**kwargs)
    except ConfigError as e:  # a field's own check: name the file and the section
        raise ConfigError(f"{where}: {e}") from None
    except TypeError as e:  # a value of the wrong kind where a bound is compared
        raise ConfigError(f"{where}: {str(e)[:200]}") from None


def from_dict(data: dict, where: str = "config") -> TrainConfig:
    """Inverse of :func:`to_dict` for a TrainConfig; unknown fields raise ConfigError."""
    return _build(TrainConfig, data, where)


def save_config(cfg: TrainConfig, path) -> None:
    """Write ``cfg`` as indented JSON, atomically."""

    atomic_write_text(path, json.dumps(to_dict(cfg), indent=2) + "\n")


def load_config(path) -> TrainConfig:
    """Read a TrainConfig JSON written by :func:`save_config`."""
    text = read_text_file(path, "training config")
    try:
        data = json.loads(text)
    except ValueError as e:  # JSONDecodeError, and ints too long to convert
        raise ConfigError(f"{path}: not valid JSON ({str(e)[:200]})") from None
    return from_dict(data, str(path))
