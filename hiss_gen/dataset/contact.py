"""Contact sheets: one row per frame, columns colour, IR left, IR right, GT depth, raw depth,
material mask, as an (H, W, 3) uint8 image."""

from __future__ import annotations

import numpy as np

from hiss_gen.format.schema import class_map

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
    lo, hi = (
        (float(np.percentile(valid, 1)), float(np.percentile(valid, 99)))
        if valid.size
        else (0.2, 5.0)
    )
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
        a = cv2.resize(
            a,
            (width, h),
            interpolation=cv2.INTER_AREA if key in ("color", "ir_l", "ir_r") else cv2.INTER_NEAREST,
        )
        cells.append(np.pad(a, ((2, 2), (2, 2), (0, 0)), constant_values=255))
    return np.concatenate(cells, axis=1)


def contact_sheet(frames: list[dict[str, np.ndarray]], width: int = 256) -> np.ndarray:
    """Stack rows of :func:`tile`, with a header naming the columns."""
    import cv2

    rows = [tile(f, width) for f in frames]
    head = np.full((22, rows[0].shape[1], 3), 255, np.uint8)
    for i, name in enumerate(
        ("colour", "IR left", "IR right", "GT depth", "raw depth (SGBM)", "class S/T/D")
    ):
        cv2.putText(
            head, name, (i * (width + 4) + 6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1
        )
    return np.concatenate([head, *rows], axis=0)


SHEET_COLUMNS = (
    "colour",
    "IR left",
    "IR right",
    "GT depth",
    "raw depth",
    "class S/T/D",
    "instances",
)


def _instance_rgb(inst: np.ndarray) -> np.ndarray:
    """(H, W) uint16 ids -> (H, W, 3) uint8, a fixed colour per id (golden-ratio hues), 0 black."""
    import cv2

    ids = np.arange(int(inst.max(initial=0)) + 1)
    hue = ((ids * 0.618034) % 1.0 * 179).astype(np.uint8)
    hsv = np.stack([hue, np.full_like(hue, 200), np.full_like(hue, 230)], -1)[None]
    lut = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0]
    lut[0] = 0
    return lut[inst]


def thumbnail_row(frame: dict[str, np.ndarray], meta: dict, width: int = 112) -> np.ndarray:
    """One contact-sheet row (colour, IR l/r, GT and raw depth, class and instance masks) as an
    (h, 7 * (width + 2), 3) uint8 image; missing images are grey."""
    import cv2

    cam = meta.get("camera", {})
    if "cls" not in frame and "instance" in frame:
        try:
            frame = {**frame, "cls": class_map(frame["instance"], meta.get("objects", {}))}
        except (KeyError, ValueError):
            pass
    ref = frame.get("depth", frame.get("ir_l"))
    h0, w0 = ref.shape[:2]
    lo, hi = float(cam.get("min_depth", 0.2)), float(cam.get("max_depth", 5.0))
    d = frame.get("depth")
    if d is not None and (d > 0).any():
        lo, hi = (float(x) for x in np.percentile(d[d > 0], [1, 99]))
    cells = []
    for key in ("color", "ir_l", "ir_r", "depth", "raw_depth", "cls", "instance"):
        a = frame.get(key)
        if a is None:
            a = np.full((h0, w0, 3), 128, np.uint8)
        elif key in ("depth", "raw_depth"):
            a = colorize_depth(np.nan_to_num(a), lo, hi)
        elif key == "cls":
            a = CLASS_RGB[np.clip(a, 0, 3)]
        elif key == "instance":
            a = _instance_rgb(a)
        elif a.ndim == 2:
            a = np.repeat(a[..., None], 3, -1)
        h = max(1, int(round(a.shape[0] * width / a.shape[1])))
        interp = cv2.INTER_AREA if key in ("color", "ir_l", "ir_r") else cv2.INTER_NEAREST
        a = cv2.resize(np.ascontiguousarray(a[..., :3]), (width, h), interpolation=interp)
        cells.append(a)
    hmax = max(c.shape[0] for c in cells)
    cells = [
        np.pad(c, ((1, 1 + hmax - c.shape[0]), (1, 1), (0, 0)), constant_values=255) for c in cells
    ]
    return np.concatenate(cells, axis=1).astype(np.uint8)
