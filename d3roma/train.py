"""``d3roma-train``: train the D3RoMa disparity-diffusion UNet.

    d3roma-train --data DIR/shards --out runs/exp1 --preset d3roma-pixel --cond left+right+raw
    accelerate launch --multi_gpu --num_processes 8 -m d3roma.train --data ... --out ... \
        --mixed-precision bf16
    ACCELERATE_USE_CPU=true torchrun --nproc_per_node 2 -m d3roma.train ...   # CPU processes
    d3roma-train --out runs/exp1 --resume            # continue from the newest checkpoint

The run folder ``--out`` gets ``config.json`` (the resolved :class:`d3roma.config.TrainConfig`),
``logs/`` (TensorBoard: train/loss, train/lr, val/epe, val/raw_epe ...), ``checkpoints/step-N/``
(``unet/``, ``scheduler/``, ``d3roma_config.json`` for eval/infer, plus ``state/`` and
``trainer_state.json`` for ``--resume``) and, at the end, the final export at its top level
(what ``d3roma-eval --model runs/exp1`` and ``d3roma.checkpoint.load_run`` read).

Determinism: the data order, crops, flips, noise and timesteps are pure functions of
``(seed, step, rank)`` (see :mod:`d3roma.data.stream`), so ``--resume`` continues from the same
step with the same data order as an uninterrupted run (same world size, workers, batch size).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from d3roma.config import (
    MODEL_PRESETS,
    SOURCE_KINDS,
    ModelConfig,
    SourceConfig,
    TrainConfig,
    load_config,
    model_preset,
    save_config,
    to_dict,
    validate,
)
from hiss_gen.errors import ConfigError, HissError, unknown_name
from d3roma import target as tgt
from d3roma.checkpoint import list_checkpoints, save_run
from hiss_gen.options import (
    OptionSpec,
    add_options,
    field_default,
    field_type,
    option_specs,
    parse_command_line,
)
from d3roma.conditioning import build_condition, cond_keys
from d3roma.data.build import open_sources, train_batches, validation_samples
from d3roma.data.frames import DataError, ShardFrames, check_members, detect_kind
from d3roma.diffusion import (
    endpoint_error,
    make_scheduler,
    masked_loss,
    sample_noise,
    sample_timesteps,
    training_target,
)
from d3roma.model import LatentCodec, build_unet, count_parameters, load_unet_dir, unet_forward
from d3roma.metrics import align_scale_shift
from d3roma.pipeline import D3RoMaPipeline
from hiss_gen.io import atomic_write_text, check_out_file, check_outputs_apart, quiet_closed_pipes

#: Options that may change when resuming (everything else must match the saved config).
RESUME_MUTABLE = {
    "max_steps",
    "save_every",
    "val_every",
    "log_every",
    "keep_checkpoints",
    "val_max_frames",
    "time_budget",
    "channels_last",
}
#: Presets sized for a GPU, and those a CPU trains in reasonable time.
GPU_PRESETS = ("d3roma-pixel", "small")
CPU_PRESETS = ("cpu", "tiny")
#: Optimiser steps timed at the start of a run for the seconds-per-step / ETA line.
TIMED_STEPS = 3


# ------------------------------------------------------------------------------------------ CLI
def parse_source(spec: str) -> SourceConfig:
    """``[KIND:]PATH[@WEIGHT]`` -> SourceConfig (KIND in SOURCE_KINDS)."""
    kind, path, weight = "auto", spec, 1.0
    head, sep, rest = spec.partition(":")
    if sep and head in SOURCE_KINDS:
        kind, path = head, rest
    elif sep and "/" not in head and len(head) > 1 and not Path(spec).exists():
        raise unknown_name("data kind", head, SOURCE_KINDS, f"--data {spec}")
    if "@" in path:
        p, _, w = path.rpartition("@")
        try:
            weight, path = float(w), p
        except ValueError:
            raise ConfigError(f"--data {spec}: weight {w!r} is not a number") from None
    try:
        return SourceConfig(path=path, kind=kind, weight=weight)
    except ConfigError as e:  # the field's own check (a weight <= 0, NaN, huge)
        raise ConfigError(f"--data {spec}: {e}") from None


#: argparse group of each config section ("source": a field of every SourceConfig)
_GROUPS = {
    None: "run",
    "data": "data",
    "source": "data",
    "model": "model / diffusion / optimiser",
    "diffusion": "model / diffusion / optimiser",
    "optim": "model / diffusion / optimiser",
}


def section_class(cfg_cls: type, section: str | None) -> type:
    """The dataclass of a config section of ``cfg_cls`` (TrainConfig or a subclass): None is
    ``cfg_cls`` itself, ``"source"`` :class:`SourceConfig`, else the field's type."""
    if section is None:
        return cfg_cls
    if section == "source":
        return SourceConfig
    return field_type(cfg_cls, section)


def train_options(cfg_cls: type = TrainConfig) -> dict[str, tuple[str | None, OptionSpec]]:
    """Every d3roma-train option that sets a config field, generated from the fields of
    ``cfg_cls`` and its sections (those not declared ``option=False``): argparse dest ->
    (section, its :class:`~hiss_gen.options.OptionSpec`)."""
    out = {}
    for section in _GROUPS:
        for spec in option_specs(section_class(cfg_cls, section)).values():
            if spec.dest in out:
                raise TypeError(f"d3roma-train: two config fields make option {spec.flag}")
            out[spec.dest] = (section, spec)
    return out


def build_parser(cfg_cls: type = TrainConfig) -> argparse.ArgumentParser:
    """The ``d3roma-train`` argument parser, its config options generated from the fields of
    ``cfg_cls`` (:func:`train_options`). Their parse defaults are None: unset options keep the
    preset / saved-config value (see :func:`config_from_args`); the help shows the dataclass
    default."""
    p = argparse.ArgumentParser(
        prog="d3roma-train",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    groups = {title: p.add_argument_group(title) for title in dict.fromkeys(_GROUPS.values())}
    g = groups["run"]
    g.add_argument("--out", required=True, help="run folder")
    g.add_argument(
        "--preset",
        help=f"model preset: {', '.join(MODEL_PRESETS)} (default: "
        f"{field_default(ModelConfig, 'preset')})",
    )
    g.add_argument("--config", help="start from this config.json instead of the preset defaults")
    g.add_argument(
        "--resume",
        nargs="?",
        const="latest",
        default=None,
        help="continue from the newest checkpoint of --out (or the given checkpoint)",
    )
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    groups["data"].add_argument(
        "--data",
        action="append",
        metavar="[KIND:]PATH[@WEIGHT]",
        help=f"training source, repeatable (KIND: {', '.join(SOURCE_KINDS)})",
    )
    for section in _GROUPS:
        add_options(groups[_GROUPS[section]], section_class(cfg_cls, section), parser_default=None)
    return p


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """Resolve the run config: the saved ``{out}/config.json`` when resuming, else ``--config``
    or the preset defaults; then every option given on the command line. Validated."""
    out = Path(args.out)
    saved = out / "config.json"
    if args.resume:
        if not saved.is_file():
            raise ConfigError(f"--resume: {saved} does not exist (nothing to resume in {out})")
        cfg = load_config(saved)
    elif args.config:
        cfg = load_config(args.config)
    else:
        cfg = TrainConfig()
    if args.preset is not None:
        if args.resume and args.preset != cfg.model.preset:
            raise ConfigError(
                f"--resume: --preset {args.preset} differs from the run's {cfg.model.preset!r}"
            )
        keep = cfg.model
        cfg.model = model_preset(args.preset)
        cfg.model.pretrained_dir, cfg.model.latent = keep.pretrained_dir, keep.latent
    elif not args.resume and not args.config:
        cfg.model = model_preset("d3roma-pixel")
    cfg.out = str(out)
    changed = []
    options = train_options(type(cfg))
    for dest, (section, spec) in options.items():
        val = getattr(args, dest, None)
        if val is None or section == "source":
            continue
        obj = cfg if section is None else getattr(cfg, section)
        if args.resume and spec.name not in RESUME_MUTABLE and getattr(obj, spec.name) != val:
            changed.append(f"{spec.flag} ({getattr(obj, spec.name)!r} -> {val!r})")
        setattr(obj, spec.name, val)
    if args.data:
        sources = [parse_source(s) for s in args.data]
        if args.resume and [s.path for s in sources] != [s.path for s in cfg.data.sources]:
            changed.append("--data")
        if not args.resume:  # resuming with the same --data keeps the saved sources' options
            cfg.data.sources = sources
    for s in cfg.data.sources:
        # per-source options change what the run reads: like the others, fixed on --resume
        for dest, (section, spec) in options.items():
            val = getattr(args, dest, None)
            if (
                section != "source"
                or not val
                or (spec.name == "raw_dir" and _kind_of(s) != "sceneflow")
            ):
                continue  # unset, empty or 0: the source's own value stays
            if args.resume and getattr(s, spec.name) != val:
                changed.append(f"{spec.flag} of {s.path} ({getattr(s, spec.name)!r} -> {val!r})")
            setattr(s, spec.name, val)
    if args.raw_dir and not any(s.raw_dir for s in cfg.data.sources):  # given for nothing
        raise ConfigError(
            f"--sceneflow-raw {args.raw_dir}: no --data source is a SceneFlow root "
            f"({', '.join(f'{s.path} is {_kind_of(s)}' for s in cfg.data.sources) or 'none given'})"
        )
    if changed:
        raise ConfigError(
            "--resume continues the saved run; these options differ from "
            f"{saved}: {', '.join(changed)} (start a new --out instead)"
        )
    if (
        getattr(args, "flip_prob", None) is not None and cfg.data.hflip == "off"
    ):  # given for nothing
        raise ConfigError(
            f"--flip-prob {args.flip_prob:g}: flips are off; add --hflip auto, swap or plain"
        )
    if not cfg.data.sources:
        raise ConfigError(
            "--data is required (a shard folder, folder layout, HISS or SceneFlow root)"
        )
    return validate(cfg)


def preflight(cfg: TrainConfig, sources) -> None:
    """Fail fast with a clear message: every shard's first sample has the required members, and
    the crop fits inside the (resized) images of each source."""

    need_rgb = "rgb" in cond_keys(cfg.cond)
    for i, (sc, src) in enumerate(zip(cfg.data.sources, sources)):
        if isinstance(src, ShardFrames):
            first = None
            for sh in src.shards:
                for m in src.iter_members(sh):
                    check_members(m, where=sh, key=m["__key__"], need_rgb=need_rgb)
                    first = first or (m, sh)
                    break
            if first is None:
                raise DataError(f"{src.root}: the {src.split!r} shards are empty")
            frame = src.decode(first[0], first[1], need_rgb=need_rgb)
        else:
            frame = src.load(0, need_rgb=need_rgb)
        h, w = frame["left"].shape[:2]
        if cfg.data.resize:
            w, h = cfg.data.resize
        if i == 0 and cfg.data.frame_size is None:
            cfg.data.frame_size = (int(w), int(h))  # the training scale, saved with the config
        cw, ch = cfg.data.crop
        if cw > w or ch > h:
            raise ConfigError(
                f"--crop {cw}x{ch} is larger than the {w}x{h} images of --data "
                f"{sc.path}; use --crop <= {w}x{h} or --resize"
            )


# ------------------------------------------------------------------------------------- training
def _seed_of(*parts: int) -> int:
    import numpy as np

    # int() first: numpy 1.x refuses uint64 >> int
    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(1, np.uint64)[0]) >> 1


def _flat_hparams(cfg: TrainConfig) -> dict:
    out = {}

    def walk(prefix, d):
        for k, v in d.items():
            if isinstance(v, dict):
                walk(f"{prefix}{k}.", v)
            else:
                out[f"{prefix}{k}"] = v if isinstance(v, (int, float, str, bool)) else json.dumps(v)

    walk("", to_dict(cfg))
    return out


def _torch():
    import torch

    return torch


def validate_epe(
    unet, scheduler, cfg: TrainConfig, samples: list[dict], device, *, codec=None
) -> dict:
    """Validation on ``samples`` through the same sampler as ``d3roma-eval`` / ``d3roma-infer``
    (:class:`d3roma.pipeline.D3RoMaPipeline`): unguided DDPM with ``val_inference_steps`` steps,
    frame ``n`` seeded ``cfg.seed + n`` (as ``d3roma-eval --seed SEED`` seeds its frame ``n``).
    EPE (px) over valid GT pixels (per frame in ``per_frame``, and the mean over frames), and the
    raw disparity's EPE over the same pixels (holes count as 0 px) and over raw-valid pixels
    only. Models without a metric output (``rgb``, minmax on the GT range) are scale-and-shift
    aligned first, as in ``d3roma-eval``."""
    torch = _torch()

    pipe = D3RoMaPipeline.from_config(unet, scheduler, cfg, codec=codec)
    epe, raw_all, raw_valid, bad3 = [], [], [], []
    was_training = unet.training
    unet.eval()
    for n, smp in enumerate(samples):
        b = {k: v[None].to(device) if hasattr(v, "to") else v for k, v in smp.items()}
        img = {k: (b[k] + 1.0) / 2.0 for k in ("left", "right", "rgb") if k in b}  # -> [0, 1]
        gen = torch.Generator(device=device).manual_seed(cfg.seed + n)
        out = pipe(
            left=img.get("left"),
            right=img.get("right"),
            raw=b["raw_px"],
            rgb=img.get("rgb"),
            num_inference_steps=cfg.diffusion.val_inference_steps,
            scheduler="ddpm",
            guidance="none",
            generator=gen,
        )
        valid = b["valid"]
        pred = out.disparity
        if out.needs_alignment:
            pred = _align_scale_shift(pred, b["disp_px"], valid)
        epe.append(endpoint_error(pred, b["disp_px"], valid))
        raw_all.append(endpoint_error(b["raw_px"], b["disp_px"], valid))
        raw_valid.append(endpoint_error(b["raw_px"], b["disp_px"], valid & b["raw_valid"]))
        err = (pred - b["disp_px"]).abs()
        bad3.append(((err > 3) & valid).flatten(1).sum(1) / valid.flatten(1).sum(1).clamp(min=1))
    unet.train(was_training)
    cat = lambda xs: torch.cat(xs).nanmean().item()  # noqa: E731
    return {
        "epe": cat(epe),
        "raw_epe": cat(raw_all),
        "raw_epe_raw_valid": cat(raw_valid),
        "bad3": cat(bad3),
        "frames": len(samples),
        "per_frame": [
            {"key": smp["key"], "epe": float(e)} for smp, e in zip(samples, torch.cat(epe).tolist())
        ],
    }


def _align_scale_shift(x, gt, valid):
    """``d3roma.metrics.align_scale_shift`` (least-squares ``s * x + t`` matching ``gt`` on
    ``valid`` pixels, as ``d3roma-eval`` aligns) per image of a (B, 1, H, W) batch; an image
    with fewer than 2 valid pixels is returned as it is."""
    torch = _torch()
    out = torch.empty_like(x)
    for i in range(x.shape[0]):
        xi, gi, vi = (t[i, 0].detach().cpu().numpy() for t in (x, gt, valid.bool()))
        try:
            aligned, _, _ = align_scale_shift(xi, gi, vi)
        except ValueError:  # fewer than 2 valid pixels
            out[i] = x[i]
            continue
        out[i, 0] = torch.from_numpy(aligned).to(out.dtype)
    return out


class _EMA:
    """Exponential moving average of a module's parameters (kept as a full copy of the UNet, so
    it saves with ``save_pretrained`` and loads without pickles)."""

    def __init__(self, unet, decay: float):
        import copy

        self.model = copy.deepcopy(unet).eval().requires_grad_(False)
        self.decay = decay

    def update(self, unet) -> None:
        """``ema = decay * ema + (1 - decay) * current``."""
        torch = _torch()
        with torch.no_grad():
            for pe, p in zip(self.model.parameters(), unet.parameters()):
                pe.lerp_(p.detach().to(pe.dtype), 1.0 - self.decay)


def _latest_checkpoint(out: Path, resume: str) -> Path:

    if resume != "latest":
        p = Path(resume)
        if not (p / "trainer_state.json").is_file():
            raise ConfigError(
                f"--resume {resume}: not a training checkpoint (no trainer_state.json)"
            )
        return p
    ckpts = [c for c in list_checkpoints(out) if (c / "trainer_state.json").is_file()]
    if not ckpts:
        raise ConfigError(f"--resume: {out}/checkpoints has no complete checkpoint")
    return ckpts[-1]


RNG_KEYS = ("random_state", "numpy_random_seed", "torch_manual_seed")


def check_state_files(state_dir: Path, rank: int = 0) -> None:
    """Before a resume: every ``*.bin`` of the accelerate state loads as a safe (weights-only)
    checkpoint, and ``random_states_{rank}.pkl`` exists and holds the RNG states (accelerate
    would skip a damaged one silently, and the resumed run would draw other data). ConfigError
    naming the file otherwise."""
    from accelerate.utils.other import load

    files = sorted(state_dir.glob("*.bin")) + [state_dir / f"random_states_{rank}.pkl"]
    for f in files:
        if not f.is_file():
            raise ConfigError(
                f"--resume: {f} is missing; the checkpoint is incomplete (resume from "
                "an earlier one with --resume PATH, or start a new --out)"
            )
        try:
            obj = load(f, map_location="cpu")
        except Exception as e:  # noqa: BLE001 - unpickling refused, truncated, not a torch file
            raise ConfigError(
                f"--resume: {f} is not a safe checkpoint file ({type(e).__name__}: "
                f"{(str(e).splitlines() or [''])[0][:200]}); it is not loaded. Resume from "
                "an earlier checkpoint (--resume PATH) or start a new --out"
            ) from None
        if f.suffix == ".pkl" and not (isinstance(obj, dict) and all(k in obj for k in RNG_KEYS)):
            raise ConfigError(
                f"--resume: {f} does not hold the random states ({', '.join(RNG_KEYS)}); "
                "the resumed run would not continue the same data order. Resume from an "
                "earlier checkpoint (--resume PATH) or start a new --out"
            )


def _duration(seconds: float) -> str:
    s = round(seconds)
    if s < 120:
        return f"{seconds:.0f} s"
    if s < 7200:
        return f"{s // 60} min"
    if s < 172800:
        return f"{s // 3600} h {s % 3600 // 60:02d} min"
    return f"{s / 86400:.1f} days"


def device_warning(cfg: TrainConfig, device) -> str | None:
    """A warning when a GPU-sized preset is about to train on a CPU (None otherwise)."""
    if str(getattr(device, "type", device)) != "cpu" or cfg.model.preset not in GPU_PRESETS:
        return None
    return (
        f"warning: preset {cfg.model.preset!r} is sized for a GPU and this run is on the CPU, "
        "where one step can take minutes (d3roma-pixel: about 17 s per 320x256 sample on 2 "
        f"cores); presets that fit a CPU: {', '.join(CPU_PRESETS)} (--preset cpu)"
    )


def timing_line(per_step: float, timed: int, step: int, max_steps: int) -> str:
    """``d3roma-train: X s/step (...); ETA for --max-steps N: ...``; ``timed``: how many steps
    the figure averages (0: the first step alone, warm-up included)."""
    left = max(0, max_steps - step)
    how = (
        f"mean of {timed} step(s) after the first" if timed else "the first step, warm-up included"
    )
    return (
        f"d3roma-train: {per_step:.3g} s/step ({how}); ETA for --max-steps {max_steps}: "
        f"{_duration(per_step * left)} ({left} steps left)"
    )


@dataclass
class TrainRun:
    """What the pieces of one training run share (built by :func:`setup`): the resolved config,
    the accelerator, the opened sources, the prepared UNet / optimiser, the scheduler, the
    optional EMA copy and latent codec, and ``step``, the optimiser steps done so far."""

    cfg: TrainConfig
    acc: Any
    out: Path
    sources: list
    unet: Any
    optimizer: Any
    scheduler: Any
    ema: _EMA | None
    codec: LatentCodec | None
    n_params: int
    val_samples: list[dict] = field(default_factory=list)
    step: int = 0

    @property
    def rank(self) -> int:
        return self.acc.process_index

    @property
    def world(self) -> int:
        return self.acc.num_processes

    @property
    def device(self):
        return self.acc.device

    def export_model(self):
        """The weights a checkpoint or the final export holds: the EMA copy when kept."""
        return self.ema.model if self.ema is not None else self.acc.unwrap_model(self.unet)


def setup(cfg: TrainConfig, resume: str | None = None) -> TrainRun:
    """Everything before the first step: the accelerator, the sources (preflight-checked on
    every rank, so a bad input stops all of them), the checkpoint checks (a damaged resume
    checkpoint or a new run into a folder with checkpoints is refused before anything is
    written), ``config.json``, the model / scheduler / optimiser / EMA / codec, and on
    ``resume`` the saved training state. Prints the run's header line on the main process."""
    torch = _torch()
    from accelerate import Accelerator
    from accelerate.utils import ProjectConfiguration

    out = Path(cfg.out)
    o = cfg.optim
    try:  # several runs in one process (tests, notebooks) may differ in mixed precision
        from accelerate.state import AcceleratorState

        AcceleratorState._reset_state(reset_partial_state=False)
    except (ImportError, AttributeError):
        pass
    acc = Accelerator(
        mixed_precision=cfg.mixed_precision,
        gradient_accumulation_steps=o.grad_accum,
        log_with="tensorboard",
        project_config=ProjectConfiguration(project_dir=str(out), logging_dir=str(out / "logs")),
    )
    sources = open_sources(cfg)
    preflight(cfg, sources)
    if resume:
        check_state_files(_latest_checkpoint(out, resume) / "state", acc.process_index)
    if not resume and list_checkpoints(out):
        raise ConfigError(
            f"--out {out} already holds checkpoints; continue it with --resume or "
            "choose a new --out"
        )
    acc.wait_for_everyone()
    if acc.is_main_process:
        out.mkdir(parents=True, exist_ok=True)
        save_config(cfg, out / "config.json")  # on resume: with the new max_steps etc.

    torch.manual_seed(cfg.seed)  # identical init on every rank
    codec = LatentCodec(cfg.model.pretrained_dir, device=acc.device) if cfg.model.latent else None
    unet = build_unet(cfg.model, cfg.cond, out_channels=tgt.out_channels(cfg.diffusion.target))
    if cfg.channels_last:
        unet = unet.to(memory_format=torch.channels_last)
    scheduler = make_scheduler(cfg.diffusion, latent=cfg.model.latent)
    n_params = count_parameters(unet)
    ema = _EMA(unet, o.ema_decay) if o.ema else None
    optimizer = torch.optim.AdamW(
        unet.parameters(), lr=o.lr, betas=tuple(o.adam_betas), weight_decay=o.weight_decay
    )
    unet, optimizer = acc.prepare(unet, optimizer)
    run = TrainRun(
        cfg=cfg,
        acc=acc,
        out=out,
        sources=sources,
        unet=unet,
        optimizer=optimizer,
        scheduler=scheduler,
        ema=ema,
        codec=codec,
        n_params=n_params,
    )
    if resume:
        restore_state(run, resume)
    if ema is not None:
        ema.model.to(acc.device)

    run.val_samples = validation_samples(cfg)  # every rank: all must agree on when to validate
    if acc.is_main_process:
        acc.init_trackers("d3roma", config=_flat_hparams(cfg))
        acc.print(
            f"d3roma-train: {cfg.model.preset} ({n_params / 1e6:.2f} M params), cond "
            f"{cfg.cond}, {len(sources)} source(s), {len(run.val_samples)} val frames, "
            f"start step {run.step}, world {run.world}, device {run.device}"
        )
        warn = device_warning(cfg, run.device)
        if warn:
            acc.print(warn)
        if run.step < cfg.max_steps:
            acc.print(
                f"d3roma-train: timing the first {min(TIMED_STEPS, cfg.max_steps - run.step)} "
                "step(s) ..."
            )
    return run


def restore_state(run: TrainRun, resume: str) -> None:
    """Load the accelerate state (UNet, optimiser, RNGs), the EMA weights and ``step`` of the
    checkpoint ``resume`` names ("latest": the newest complete one); warn when the world size,
    workers or batch size differ (the data order then differs from an uninterrupted run)."""
    acc, d = run.acc, run.cfg.data
    ck = _latest_checkpoint(run.out, resume)
    state = json.loads((ck / "trainer_state.json").read_text())
    check_state_files(ck / "state", run.rank)
    try:
        acc.load_state(str(ck / "state"))
    except Exception as e:  # noqa: BLE001 - a damaged checkpoint is bad input: say which
        raise ConfigError(
            f"--resume: {ck / 'state'}: cannot restore the training state "
            f"({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}); "
            "resume from an earlier checkpoint (--resume PATH) or start a new --out"
        ) from None
    run.step = int(state["step"])
    if run.ema is not None:
        run.ema.model.load_state_dict(load_unet_dir(ck / "ema").state_dict())
    mismatch = {
        k: (state.get(k), v)
        for k, v in (
            ("world", run.world),
            ("num_workers", d.num_workers),
            ("batch_size", d.batch_size),
        )
        if state.get(k) != v
    }
    if mismatch:
        acc.print(
            f"warning: resuming with different {mismatch} (saved, now): the data order "
            "will not match an uninterrupted run"
        )


def train_step(run: TrainRun, batch: dict, micro: int) -> float:
    """One micro-batch: the condition and the diffusion variable, noise and timesteps drawn from
    ``(seed, rank, micro)``, the masked loss, backward, and the optimiser step (applied by
    accelerate only when the accumulation window closes). ``micro``: the run's micro-batch index
    (``step * grad_accum + k``). Returns the micro-batch loss."""
    torch = _torch()
    cfg, o, acc, device = run.cfg, run.cfg.optim, run.acc, run.device
    batch = {
        k: v.to(device, non_blocking=True) if hasattr(v, "to") else v for k, v in batch.items()
    }
    for g in run.optimizer.param_groups:  # constant LR after a linear warm-up
        g["lr"] = o.lr * min(1.0, (run.step + 1) / o.warmup_steps) if o.warmup_steps else o.lr
    gen = torch.Generator(device=device).manual_seed(_seed_of(cfg.seed, 77, run.rank, micro))
    with acc.accumulate(run.unet):
        if run.codec is not None:
            x0, cond = run.codec.encode_disp(batch["disp"]), run.codec.encode_cond(batch, cfg.cond)
            mask = run.codec.latent_mask(batch["valid"])
        else:
            x0, cond, mask = batch["disp"], build_condition(batch, cfg.cond), batch["valid"]
        kind = cfg.diffusion.target  # direct (paper) | residual | blend: d3roma.target
        base = tgt.raw_base(batch["raw"], batch["raw_valid"]) if tgt.needs_base(kind) else None
        x0 = tgt.to_diffusion(x0, base, kind)
        noise = sample_noise(x0.shape, cfg.diffusion, gen, device=device)
        t = sample_timesteps(x0.shape[0], cfg.diffusion.num_train_timesteps, gen, device)
        x_t = run.scheduler.add_noise(x0, noise, t)
        with acc.autocast():
            pred = unet_forward(run.unet, x_t, cond, t)
        pred = tgt.compose(pred, base, batch.get("raw_valid"), kind)
        target = training_target(run.scheduler, x0, noise, t)
        loss = masked_loss(pred.float(), target, mask, cfg.diffusion.loss)
        acc.backward(loss)
        if acc.sync_gradients and o.max_grad_norm > 0:
            acc.clip_grad_norm_(run.unet.parameters(), o.max_grad_norm)
        run.optimizer.step()
        run.optimizer.zero_grad(set_to_none=True)
    return float(loss.detach())


def log_train(run: TrainRun, step_loss: float, src_idx: int, start_step: int, t0: float) -> None:
    """TensorBoard ``train/*`` scalars at ``run.step``: the loss (mean over ranks), the learning
    rate, samples per second since ``t0`` and the source of the last batch."""
    torch = _torch()
    acc, d = run.acc, run.cfg.data
    mean_loss = acc.reduce(torch.tensor(step_loss, device=run.device), "mean").item()
    el = time.time() - t0
    acc.log(
        {
            "train/loss": mean_loss,
            "train/lr": run.optimizer.param_groups[0]["lr"],
            "train/samples_per_s": (run.step - start_step)
            * run.cfg.optim.grad_accum
            * d.batch_size
            * run.world
            / max(el, 1e-9),
            "train/source": src_idx,
        },
        step=run.step,
    )


def validation(run: TrainRun, write=print) -> dict | None:
    """Validation at ``run.step`` on the main process (:func:`validate_epe` of the EMA weights
    when kept), logged as ``val/*`` scalars and one line through ``write``; every rank waits for
    it. Returns the dict (with ``step``) on the main process, None on the others."""
    acc, v = run.acc, None
    if acc.is_main_process:
        v = validate_epe(
            run.export_model(), run.scheduler, run.cfg, run.val_samples, run.device, codec=run.codec
        )
        v["step"] = run.step
        acc.log(
            {f"val/{k}": x for k, x in v.items() if k not in ("step", "frames", "per_frame")},
            step=run.step,
        )
        write(
            f"step {run.step}: val EPE {v['epe']:.3f} px (raw {v['raw_epe']:.3f}, "
            f"raw on its valid pixels {v['raw_epe_raw_valid']:.3f}), bad3 {v['bad3']:.3f}"
        )
    acc.wait_for_everyone()
    return v


def prune_checkpoints(out: Path, keep: int) -> list[Path]:
    """Remove all but the newest ``keep`` complete checkpoints of run ``out`` (``keep`` 0: keep
    all). Returns the removed folders."""
    old = list_checkpoints(out)[:-keep] if keep > 0 else []
    for ck in old:
        shutil.rmtree(ck, ignore_errors=True)
    return old


def save_checkpoint(run: TrainRun, step: int) -> Path:
    """``checkpoints/step-N/``: the accelerate ``state/`` (every rank), and on the main process
    ``ema/``, ``trainer_state.json`` (what ``--resume`` checks) and the ``save_run`` export
    (``d3roma_config.json`` last: it marks the checkpoint complete); then the oldest beyond
    ``keep_checkpoints`` go. Returns the checkpoint folder."""
    cfg, acc = run.cfg, run.acc
    ck = run.out / "checkpoints" / f"step-{step:08d}"
    acc.wait_for_everyone()
    acc.save_state(str(ck / "state"), safe_serialization=True)
    if acc.is_main_process:
        export = run.export_model()
        if run.ema is not None:
            run.ema.model.save_pretrained(str(ck / "ema"), safe_serialization=True)
        atomic_write_text(
            ck / "trainer_state.json",
            json.dumps(
                {
                    "step": step,
                    "micro_step": step * cfg.optim.grad_accum,
                    "seed": cfg.seed,
                    "world": run.world,
                    "num_workers": cfg.data.num_workers,
                    "batch_size": cfg.data.batch_size,
                    "time": time.time(),
                },
                indent=2,
            ),
        )
        save_run(
            ck,
            export,
            run.scheduler,
            cfg,
            step=step,
            vae=run.codec.vae if run.codec is not None else None,
        )
        prune_checkpoints(run.out, cfg.keep_checkpoints)
    acc.wait_for_everyone()
    return ck


def finish(
    run: TrainRun,
    losses: list[float],
    vals: list[dict],
    keys: list | None,
    *,
    t0: float,
    export: bool,
) -> dict:
    """The end of a run: with ``export`` (``max_steps`` or the time budget reached, not an
    interruption) the final model at the run folder's top level; the trackers closed and
    ``train_summary.json`` written. Returns the summary (``keys`` only when recorded, and not in
    the file); ``seconds`` counts from ``t0``, the start of the loop."""
    acc = run.acc
    if export and acc.is_main_process:
        save_run(
            run.out,
            run.export_model(),
            run.scheduler,
            run.cfg,
            step=run.step,
            vae=run.codec.vae if run.codec is not None else None,
        )
    acc.end_training()
    summary = {
        "step": run.step,
        "losses": losses,
        "val": vals,
        "params": run.n_params,
        "seconds": time.time() - t0,
    }
    if keys is not None:
        summary["keys"] = keys
    if acc.is_main_process:
        atomic_write_text(
            run.out / "train_summary.json",
            json.dumps({k: v for k, v in summary.items() if k != "keys"}, indent=1, default=float),
        )
    return summary


def _out_of_time(run: TrainRun, t0: float) -> bool:
    """Whether ``time_budget`` seconds have passed since ``t0`` on any rank (so every rank stops
    at the same step, the slowest one's)."""
    if run.cfg.time_budget <= 0:
        return False
    torch = _torch()
    over = float(time.time() - t0 >= run.cfg.time_budget)
    return run.acc.reduce(torch.tensor(over, device=run.device), "max").item() > 0


def train(
    cfg: TrainConfig,
    *,
    resume: str | None = None,
    progress: bool = True,
    record: bool = False,
    stop_after: int | None = None,
) -> dict:
    """Run training for ``cfg`` (validated). Returns a summary dict: ``step``, ``losses``
    (per optimiser step, mean over micro-batches), ``val`` (list of validation dicts with
    ``step``), and with ``record`` the frame keys of every micro-batch (``keys``).
    ``stop_after`` stops after that many optimiser steps of *this call* without the final
    export, saving a checkpoint first (used to test interruption)."""
    from tqdm.auto import tqdm

    run = setup(cfg, resume)
    acc, accum = run.acc, cfg.optim.grad_accum
    batches = iter(
        train_batches(
            cfg, run.sources, rank=run.rank, world=run.world, start_micro=run.step * accum
        )
    )
    bar = tqdm(
        total=cfg.max_steps,
        initial=run.step,
        disable=not (progress and acc.is_main_process),
        desc="train",
        dynamic_ncols=True,
    )
    losses, vals, keys, micro_losses = [], [], [], []
    start_step, out_of_time = run.step, False
    run.unet.train()
    t0 = time.time()
    t_first = None  # end of the first step (it carries the warm-up; later steps are timed)
    while run.step < cfg.max_steps:
        src_idx, batch = next(batches)
        if record:
            keys.append(list(batch["key"]))
        micro_losses.append(train_step(run, batch, micro=run.step * accum + len(micro_losses)))
        if not acc.sync_gradients:
            continue
        run.step += 1
        step = run.step
        step_loss = sum(micro_losses) / len(micro_losses)
        micro_losses = []
        losses.append(step_loss)
        if run.ema is not None:
            run.ema.update(acc.unwrap_model(run.unet))
        bar.update(1)
        bar.set_postfix(loss=f"{step_loss:.4f}", src=src_idx)
        done = step - start_step
        if done == 1:
            t_first = time.time()
        if done == min(TIMED_STEPS, cfg.max_steps - start_step) and acc.is_main_process:
            per = (time.time() - t_first) / (done - 1) if done > 1 else time.time() - t0
            bar.write(timing_line(per, done - 1, step, cfg.max_steps))
        out_of_time = _out_of_time(run, t0)
        final = step == cfg.max_steps or out_of_time
        if out_of_time and step < cfg.max_steps:
            bar.write(f"d3roma-train: --time-budget {cfg.time_budget:g} s reached at step {step}")
        if step % cfg.log_every == 0 or final:
            log_train(run, step_loss, src_idx, start_step, t0)
        if cfg.val_every > 0 and run.val_samples and (step % cfg.val_every == 0 or final):
            v = validation(run, write=bar.write)
            if v is not None:
                vals.append(v)
        interrupted = stop_after is not None and done >= stop_after
        if step % cfg.save_every == 0 or final or interrupted:
            save_checkpoint(run, step)
        if interrupted or out_of_time:
            break
    bar.close()
    return finish(
        run,
        losses,
        vals,
        keys if record else None,
        t0=t0,
        export=run.step >= cfg.max_steps or out_of_time,
    )


def _kind_of(s: SourceConfig) -> str:
    """A source's kind, detected from its folder for ``auto`` (DataError for a missing one)."""
    return detect_kind(s.path) if s.kind == "auto" else s.kind


def _remove_failed_run(out: Path, new_out: bool) -> None:
    """A new run that fails (bad input, say a shard member that does not decode; an interrupt or
    a crash) leaves nothing: its folder (config.json, logs/) goes, unless it already holds a
    checkpoint (work worth keeping)."""

    if new_out and out.is_dir() and not list_checkpoints(out):
        shutil.rmtree(out, ignore_errors=True)


def main(argv=None) -> int:
    """Console entry point (``d3roma-train`` / ``python -m d3roma.train``). Exit 2 on bad input."""
    quiet_closed_pipes()  # `d3roma-train ... | head -1`: training goes on
    parser = build_parser()
    args, code = parse_command_line(parser, argv)
    if args is None:
        return code
    out = Path(args.out)
    new_out = not out.exists()
    try:
        check_out_file(out / "config.json", "--out")  # before any work
        cfg = config_from_args(args)
        # the run folder never lies in (or is) a dataset, a source or the pretrained weights
        check_outputs_apart(
            [("--out", out)],
            [("--data", s.path) for s in cfg.data.sources]
            + [
                ("--val-data", cfg.data.val_path or None),
                ("--pretrained", cfg.model.pretrained_dir or None),
                ("--config", getattr(args, "config", None)),
            ],
        )
        train(cfg, resume=args.resume, progress=not args.no_progress)
    except HissError as e:
        _remove_failed_run(out, new_out)
        print(f"d3roma-train: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        _remove_failed_run(out, new_out)
        print(
            "d3roma-train: interrupted; "
            + ("continue with --resume" if out.is_dir() else "nothing was saved"),
            file=sys.stderr,
        )
        return 130
    except BaseException:  # a bug: its traceback is for us, but a new run leaves no half folder
        _remove_failed_run(out, new_out)
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
