"""Reader of the folder layout: find frames and load them back into arrays."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from hiss_gen.format.codecs import decode_file
from hiss_gen.io import read_input_bytes
from hiss_gen.format.schema import FOLDER_FILES, class_map


def find_frames(root) -> list[Path]:
    """Sorted frame prefixes (``.../{frame:04d}``) under ``root`` that have a ``_meta.json``."""
    return sorted(
        p.with_name(p.name[: -len("_meta.json")]) for p in Path(root).rglob("*_meta.json")
    )


def read_frame(prefix, keys=None) -> tuple[dict[str, np.ndarray], dict]:
    """Load a frame's arrays (``keys`` of FOLDER_FILES, all present ones by default) and meta.

    Also derives ``cls`` (H, W) uint8 from the instance mask and the mask map."""
    prefix = Path(prefix)
    meta = json.loads(
        read_input_bytes(prefix.parent / f"{prefix.name}_meta.json", "frame metadata")
    )
    frame: dict[str, np.ndarray] = {}
    for key, suffix in FOLDER_FILES.items():
        if keys is not None and key not in keys:
            continue
        p = prefix.parent / f"{prefix.name}_{suffix}"
        if p.is_file():
            frame[key] = decode_file(p, str(p))
    if "instance" in frame:
        frame["cls"] = class_map(frame["instance"], meta.get("objects", {}))
    return frame, meta


def iter_frames(root, keys=None) -> Iterator[tuple[Path, dict[str, np.ndarray], dict]]:
    """Yield (prefix, arrays, meta) for every complete frame under ``root``."""
    for prefix in find_frames(root):
        frame, meta = read_frame(prefix, keys)
        yield prefix, frame, meta
