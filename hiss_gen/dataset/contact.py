"""Contact sheets: one row per frame, columns colour, IR left, IR right, GT depth, raw depth,
material mask, as an (H, W, 3) uint8 image."""

from __future__ import annotations

import numpy as np

CLASS_RGB = np.array([[40, 40, 40], [230, 190, 40], [60, 200, 230], [220, 70, 60]], np.uint8)
COLUMNS = ("color", "ir_l", "ir_r", "depth", "raw_depth", "cls")


def colorize_depth(depth: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """(H, W) metres -> (H, W, 3) uint8 turbo colour map; 0 (no depth / hole) is black."""
    import cv2

    t = np.clip((depth - lo) / max(hi - lo, 1e-6), 0, 1)
    img = cv2.applyColorMap((255 * (1 - t)).astype(np.uint8), cv2.COLORMAP_TURBO)[..., ::-1]
    img = img.copy()
    img[depth <= 0] = 0
    return img


def tile(frame: dict[str, np.ndarray], width: int = 256) -> np.ndarray:
    """One contact-sheet row for a frame dict (keys of the frame schema)."""
    import cv2

    depth = frame["depth"]
    valid = depth[depth > 0]
    lo, hi = (float(np.percentile(valid, 1)), float(np.percentile(valid, 99))) if valid.size else (0.2, 5.0)
    cells = []
    for key in COLUMNS:
        if key not in frame:
            a = np.zeros((*depth.shape, 3), np.uint8)
        elif key in ("depth", "raw_depth"):
            a = colorize_depth(frame[key], lo, hi)
        elif key == "cls":
            a = CLASS_RGB[np.clip(frame[key], 0, 3)]
        elif frame[key].ndim == 2:
            a = np.repeat(frame[key][..., None], 3, -1)
        else:
            a = frame[key]
        h = int(round(a.shape[0] * width / a.shape[1]))
        a = cv2.resize(a, (width, h), interpolation=cv2.INTER_AREA if key in ("color", "ir_l", "ir_r") else cv2.INTER_NEAREST)
        cells.append(np.pad(a, ((2, 2), (2, 2), (0, 0)), constant_values=255))
    return np.concatenate(cells, axis=1)


def contact_sheet(frames: list[dict[str, np.ndarray]], width: int = 256) -> np.ndarray:
    """Stack rows of :func:`tile`, with a header naming the columns."""
    import cv2

    rows = [tile(f, width) for f in frames]
    head = np.full((22, rows[0].shape[1], 3), 255, np.uint8)
    for i, name in enumerate(("colour", "IR left", "IR right", "GT depth", "raw depth (SGBM)", "class S/T/D")):
        cv2.putText(head, name, (i * (width + 4) + 6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    return np.concatenate([head, *rows], axis=0)
