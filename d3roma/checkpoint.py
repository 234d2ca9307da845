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

from hiss_gen.options import check_fields
from hiss_gen.errors import ConfigError
from d3roma import __version__
from d3roma.conditioning import cond_channels
from d3roma.config import from_dict, to_dict
from d3roma.model import LatentCodec, load_unet_dir
from hiss_gen.io import atomic_write_text, read_text_file

FORMAT = 1
META = "d3roma_config.json"


def save_run(
    path, unet, scheduler, cfg, *, step: int | None = None, extra: dict | None = None, vae=None
):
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
    raise ConfigError(
        f"{path}: no d3roma checkpoint here (no {META} and no checkpoints/step-*/ with one)"
    )


def list_checkpoints(run_dir) -> list[Path]:
    """Complete ``checkpoints/step-*`` folders of a run, oldest first."""
    root = Path(run_dir) / "checkpoints"
    if not root.is_dir():
        return []
    done = [p for p in root.glob("step-*") if (p / META).is_file()]
    return sorted(done, key=lambda p: int(p.name.split("-")[1]))


def _damaged(path, what: str, e: BaseException) -> ConfigError:
    """One message for a checkpoint part that the libraries fail to read (``e``: their error)."""
    first = (str(e).strip().splitlines() or [""])[0][:200]
    return ConfigError(
        f"{path}: {what} ({type(e).__name__}: {first}); the checkpoint is damaged "
        "or incomplete: use another step (checkpoints/step-*) or re-export the run"
    )


def _read_meta_file(ck: Path) -> dict:
    p = ck / META
    text = read_text_file(p, "checkpoint metadata")
    try:
        meta = json.loads(text)
    except ValueError as e:
        raise _damaged(p, "not valid JSON", e) from None
    if not isinstance(meta, dict) or not isinstance(meta.get("config"), dict):
        raise ConfigError(
            f"{p}: expected a JSON object with a 'config' mapping (written by d3roma-train); "
            "the checkpoint is damaged"
        )
    return meta


def read_meta(path) -> dict:
    """The parsed ``d3roma_config.json`` of a checkpoint (resolved with :func:`find_checkpoint`);
    ConfigError naming the file when it is unreadable, not JSON or not a checkpoint's."""
    return _read_meta_file(find_checkpoint(path))


def load_run(path, device="cpu"):
    """Load a checkpoint or run folder: ``(unet, scheduler, cfg)``.

    ``unet`` in eval mode on ``device`` (safetensors only: never unpickles), ``scheduler`` the
    training ``DDPMScheduler``, ``cfg`` the :class:`TrainConfig` it was trained with (``cfg.cond``,
    ``cfg.data.norm`` / ``max_disp`` / ``minmax_source``, ``cfg.diffusion`` ...).
    """
    from diffusers import DDPMScheduler

    ck = find_checkpoint(path)
    meta = _read_meta_file(ck)
    if meta.get("format") != FORMAT:
        raise ConfigError(
            f"{ck / META}: unsupported checkpoint format {str(meta.get('format'))[:20]!r}; "
            f"this d3roma reads format {FORMAT}"
        )
    cfg = from_dict(meta["config"], str(ck / META))
    try:
        check_fields(cfg)  # the training options' bounds: a hand-edited max_disp 0 is refused here
    except ConfigError as e:
        raise ConfigError(f"{ck / META}: {e}") from None
    # every part is checked before the libraries see it: their errors name no file (diffusers
    # even asks to check the internet connection for a missing scheduler/)
    for part, name in (("unet", "config.json"), ("scheduler", "scheduler_config.json")):
        if not (ck / part / name).is_file():
            raise ConfigError(
                f"{ck / part / name}: missing; the checkpoint is incomplete (copy the run's "
                f"{part}/ folder back, or use another step)"
            )
    try:
        unet = load_unet_dir(ck / "unet", device=device).eval()
    except ConfigError:
        raise
    except Exception as e:  # truncated safetensors, shapes that disagree with config.json, bad JSON
        raise _damaged(ck / "unet", "the UNet does not load", e) from None
    if str(device) != "cpu":
        unet = unet.to(device)
    if meta.get("in_channels") is not None and int(unet.config.in_channels) != meta["in_channels"]:
        raise ConfigError(
            f"{ck / 'unet' / 'config.json'}: in_channels {unet.config.in_channels}, but {META} "
            f"says {meta['in_channels']}; the checkpoint is damaged"
        )
    try:
        scheduler = DDPMScheduler.from_pretrained(str(ck / "scheduler"), local_files_only=True)
    except Exception as e:
        raise _damaged(ck / "scheduler", "the scheduler does not load", e) from None
    return unet, scheduler, cfg


def load_codec(path, device="cpu"):
    """The latent variant's :class:`d3roma.model.LatentCodec` from a checkpoint's ``vae/``
    (None for pixel-space checkpoints)."""

    ck = find_checkpoint(path)
    if not (ck / "vae").is_dir():
        return None
    try:
        return LatentCodec(ck, device=device)
    except ConfigError:
        raise
    except Exception as e:
        raise _damaged(ck / "vae", "the VAE does not load", e) from None
