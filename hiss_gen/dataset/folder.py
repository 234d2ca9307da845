"""Writer for the D3RoMa-compatible folder layout (``{split}/{scene_id}/{surface}/{frame:04d}_*``).

Each file is written atomically; ``_meta.json`` is written last and marks the frame complete, so a
frame without it (a killed run) is re-rendered on resume.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hiss_gen.format.codecs import write_exr, write_png
from hiss_gen.format.schema import FOLDER_FILES, MASK_JSON_FILE, META_FILE
from hiss_gen.io import atomic_write_text


def frame_prefix(out: Path, split: str, scene_id: str, surface: str, frame: int) -> Path:
    """Path prefix of a frame's files: ``out/split/scene_id/surface/{frame:04d}``."""
    return Path(out) / split / scene_id / (surface or "view") / f"{frame:04d}"


def meta_path(prefix: Path) -> Path:
    return prefix.parent / f"{prefix.name}_{META_FILE}"


#: files every rendered frame has besides ``_meta.json`` (a frame missing one is re-rendered)
RENDERED_FILES = tuple(FOLDER_FILES.values()) + (MASK_JSON_FILE,)


def is_complete(prefix: Path, config_hash: str) -> bool:
    """True when the frame's meta exists, was written by the same frame-affecting config, and
    every other file of the frame exists (a deleted file makes the frame render again)."""
    mp = meta_path(prefix)
    if not mp.is_file():
        return False
    try:
        if json.loads(mp.read_text()).get("config_hash") != config_hash:
            return False
    except (ValueError, OSError):
        return False
    return all((prefix.parent / f"{prefix.name}_{suf}").is_file() for suf in RENDERED_FILES)


def normal_to_png(normal: np.ndarray) -> np.ndarray:
    """(H, W, 3) unit normals -> (H, W, 3) uint8 as round((n + 1) / 2 * 255); zero stays 0."""
    valid = np.any(normal != 0, axis=-1, keepdims=True)
    png = np.round((np.clip(normal, -1, 1) + 1.0) * 0.5 * 255.0).astype(np.uint8)
    return np.where(valid, png, 0).astype(np.uint8)


def write_frame(prefix: Path, frame: dict[str, np.ndarray], meta: dict) -> list[Path]:
    """Write one frame's arrays (keys of :mod:`hiss_gen.format.schema`) and its metadata.

    Returns the written paths, meta last."""
    prefix = Path(prefix)
    written = []

    def path(key: str) -> Path:
        return prefix.parent / f"{prefix.name}_{FOLDER_FILES[key]}"

    for key in ("color", "color_ir", "color_ir_mask", "rgb_gt", "ir_l", "ir_r", "instance"):
        if key in frame:
            write_png(path(key), frame[key])
            written.append(path(key))
    for key in ("depth", "disp", "raw_depth", "raw_disp", "normal"):
        if key in frame:
            write_exr(path(key), frame[key])
            written.append(path(key))
    if "normal" in frame:
        write_png(path("normal_png"), normal_to_png(frame["normal"]))
        written.append(path("normal_png"))
    mask_json = prefix.parent / f"{prefix.name}_{MASK_JSON_FILE}"
    atomic_write_text(
        mask_json, json.dumps(meta.get("objects", {}), indent=1, sort_keys=True) + "\n"
    )
    written.append(mask_json)
    mp = meta_path(prefix)
    atomic_write_text(mp, json.dumps(meta, indent=1, sort_keys=True) + "\n")
    written.append(mp)
    return written
