"""Checkpoints in diffusers ``save_pretrained`` layout, safetensors only; loading never unpickles.

A checkpoint (and a finished run folder) contains::

    unet/                 config.json + diffusion_pytorch_model.safetensors (EMA weights if EMA)
    scheduler/            scheduler_config.json (the DDPMScheduler used for training)
    d3roma_config.json    {"format": 1, "step": int, "config": TrainConfig dict, "cond_channels": [...],
                           "in_channels": int, "d3roma_version": str}

A run folder ``{out}`` holds ``config.json``, ``checkpoints/step-XXXXXXXX/`` (each with the files
above plus ``state/``, the Accelerate training state for ``--resume``), ``logs/`` (TensorBoard)
and, when training ends, the final export at its top level.
"""

from __future__ import annotations

import json
from pathlib import Path

from hiss_gen.errors import ConfigError
from d3roma import __version__
from d3roma.conditioning import cond_channels
from d3roma.config import from_dict, to_dict
from d3roma.model import LatentCodec, load_unet_dir
from hiss_gen.io import atomic_write_text

FORMAT = 1
META = "d3roma_config.json"


def save_run(path, unet, scheduler, cfg, *, step: int | None = None, extra: dict | None = None,
             vae=None):
    """Write ``unet/``, ``scheduler/`` and ``d3roma_config.json`` under ``path`` (created).

    ``unet``: a diffusers model (unwrapped, any device); ``scheduler``: a diffusers scheduler;
    ``cfg``: the resolved :class:`d3roma.config.TrainConfig`; ``vae``: the latent variant's
    AutoencoderKL (saved as ``vae/`` so the checkpoint is self-contained). The metadata file is
    written last and atomically, so a folder with ``d3roma_config.json`` is complete.
    """

    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    unet.save_pretrained(str(path / "unet"), safe_serialization=True)
    scheduler.save_pretrained(str(path / "scheduler"))
    if vae is not None:
        vae.save_pretrained(str(path / "vae"), safe_serialization=True)
    meta = {
        "format": FORMAT,
        "step": step,
        "config": to_dict(cfg),
        "cond_channels": cond_channels(cfg.cond),
        "in_channels": int(unet.config.in_channels),
        "d3roma_version": __version__,
    }
    meta.update(extra or {})
    atomic_write_text(path / META, json.dumps(meta, indent=2) + "\n")
    return path


def find_checkpoint(path) -> Path:
    """Resolve ``path`` to a complete checkpoint folder: ``path`` itself if it has
    ``d3roma_config.json``, else the newest ``path/checkpoints/step-*`` that has one."""
    path = Path(path)
    if (path / META).is_file():
        return path
    ckpts = list_checkpoints(path)
    if ckpts:
        return ckpts[-1]
    raise ConfigError(f"{path}: no d3roma checkpoint here (no {META} and no "
                      "checkpoints/step-*/ with one)")


def list_checkpoints(run_dir) -> list[Path]:
    """Complete ``checkpoints/step-*`` folders of a run, oldest first."""
    root = Path(run_dir) / "checkpoints"
    if not root.is_dir():
        return []
    done = [p for p in root.glob("step-*") if (p / META).is_file()]
    return sorted(done, key=lambda p: int(p.name.split("-")[1]))


def read_meta(path) -> dict:
    """The parsed ``d3roma_config.json`` of a checkpoint (resolved with :func:`find_checkpoint`)."""
    ck = find_checkpoint(path)
    return json.loads((ck / META).read_text(encoding="utf-8"))


def load_run(path, device="cpu"):
    """Load a checkpoint or run folder: ``(unet, scheduler, cfg)``.

    ``unet`` in eval mode on ``device`` (safetensors only: never unpickles), ``scheduler`` the
    training ``DDPMScheduler``, ``cfg`` the :class:`TrainConfig` it was trained with (``cfg.cond``,
    ``cfg.data.norm`` / ``max_disp`` / ``minmax_source``, ``cfg.diffusion`` ...).
    """
    from diffusers import DDPMScheduler


    ck = find_checkpoint(path)
    meta = json.loads((ck / META).read_text(encoding="utf-8"))
    if meta.get("format") != FORMAT:
        raise ConfigError(f"{ck / META}: unsupported checkpoint format {meta.get('format')!r}")
    cfg = from_dict(meta["config"], str(ck / META))
    unet = load_unet_dir(ck / "unet", device=device).eval()
    if str(device) != "cpu":
        unet = unet.to(device)
    scheduler = DDPMScheduler.from_pretrained(str(ck / "scheduler"), local_files_only=True)
    return unet, scheduler, cfg


def load_codec(path, device="cpu"):
    """The latent variant's :class:`d3roma.model.LatentCodec` from a checkpoint's ``vae/``
    (None for pixel-space checkpoints)."""

    ck = find_checkpoint(path)
    return LatentCodec(ck, device=device) if (ck / "vae").is_dir() else None
