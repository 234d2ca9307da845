"""Frame (numpy, native resolution) -> training sample (torch tensors): resize, crop, stereo-aware
horizontal flip, normalisation.

Sample dict (what the loaders yield; batched by ``default_collate`` to a leading ``B``):

==============  ======================  =======================================================
key             tensor                  meaning
==============  ======================  =======================================================
``left``        float32 (1, h, w)       left IR in [-1, 1]
``right``       float32 (1, h, w)       right IR in [-1, 1]
``rgb``         float32 (3, h, w)       colour in [-1, 1] (only if requested)
``raw``         float32 (1, h, w)       raw disparity, normalised like ``disp`` (holes -> the
                                        normalised value of 0 px, i.e. -1 in ``fixed`` mode)
``disp``        float32 (1, h, w)       GT disparity in [-1, 1] (d3roma.normalize)
``valid``       bool (1, h, w)          GT usable (camera depth range, inside the view)
``raw_valid``   bool (1, h, w)          raw disparity present (> 0)
``disp_px``     float32 (1, h, w)       GT disparity, px (0 invalid)
``raw_px``      float32 (1, h, w)       raw disparity, px (0 = hole)
``norm_lo``     float32 (1, 1, 1)       minmax range (px); 0 / max_disp in ``fixed`` mode
``norm_hi``     float32 (1, 1, 1)
``fxb``         float32 ()              fx * baseline of the (resized) image, px * m
``min_depth``   float32 ()              camera range (m)
``max_depth``   float32 ()
``key``         str                     frame key;  ``source``: source path
==============  ======================  =======================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from d3roma.data.frames import DataError
from d3roma.normalize import disp_range, normalize_disp


@dataclass(frozen=True)
class SampleSpec:
    """How frames become samples (resolved from DataConfig + the conditioning mode)."""

    crop: tuple[int, int] | None = (320, 240)
    """Crop (W, H); None = whole image."""
    random_crop: bool = True
    """Random crop position (training) or centred (validation)."""
    resize: tuple[int, int] | None = None
    """Resize (W, H) before cropping; disparity and fxb scale with the width ratio."""
    flip: str = "off"
    """Resolved flip: ``off`` | ``swap`` | ``plain``."""
    flip_prob: float = 0.5
    norm: str = "fixed"
    max_disp: float = 128.0
    minmax_source: str = "raw"
    need_rgb: bool = False
    """Decode and emit ``rgb``."""


def resize_frame(frame: dict, size: tuple[int, int]) -> dict:
    """Resize a frame to ``size=(W, H)``: images with area / linear filtering, disparity, raw and
    masks nearest (no mixing across depth edges); disparity and fxb times ``W_new / W``."""
    import cv2

    w, h = size
    h0, w0 = frame["left"].shape[:2]
    if (w, h) == (w0, h0):
        return frame
    sx = w / w0
    interp = cv2.INTER_AREA if w < w0 else cv2.INTER_LINEAR
    out = dict(frame)
    for k in ("left", "right", "rgb"):
        if k in frame:
            out[k] = cv2.resize(frame[k], (w, h), interpolation=interp)
    for k in ("disp", "raw"):
        out[k] = cv2.resize(frame[k], (w, h), interpolation=cv2.INTER_NEAREST) * sx
    if "depth" in frame:
        out["depth"] = cv2.resize(frame["depth"], (w, h), interpolation=cv2.INTER_NEAREST)
    out["valid"] = cv2.resize(frame["valid"].astype(np.uint8), (w, h),
                              interpolation=cv2.INTER_NEAREST).astype(bool)
    out["fxb"] = frame["fxb"] * sx
    return out


def crop_frame(frame: dict, size: tuple[int, int], rng: np.random.Generator | None) -> dict:
    """Crop ``size=(W, H)`` at a random position (``rng``) or centred (``rng=None``).
    DataError naming the frame if the crop is larger than the image."""
    w, h = size
    H, W = frame["left"].shape[:2]
    if w > W or h > H:
        raise DataError(f"--crop {w}x{h} is larger than the {W}x{H} image of frame "
                        f"{frame['key']!r} ({frame['source']}); use a crop <= {W}x{H} or --resize")
    if rng is None:
        y, x = (H - h) // 2, (W - w) // 2
    else:
        y, x = int(rng.integers(0, H - h + 1)), int(rng.integers(0, W - w + 1))
    out = dict(frame)
    for k in ("left", "right", "rgb", "disp", "raw", "valid", "depth"):
        if k in frame:
            out[k] = frame[k][y:y + h, x:x + w]
    return out


def warp_to_right(disp: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward-warp a left-view disparity ``(H, W)`` px into the right view: pixel (v, u) goes
    to (v, round(u - d)); where several land on one pixel the largest disparity (nearest surface)
    wins. Returns ``(disp_right, valid_right)``; pixels nothing lands on (occlusions, 1 px cracks
    from rounding) are invalid. Positions are rounded to the pixel grid (<= 0.5 px shift)."""
    h, w = disp.shape
    ok = valid & (disp > 0)
    cols = np.rint(np.arange(w, dtype=np.float32)[None, :] - disp).astype(np.int64)
    ok &= (cols >= 0) & (cols < w)
    rows = np.broadcast_to(np.arange(h)[:, None], (h, w))
    out = np.zeros(h * w, np.float32)
    np.maximum.at(out, rows[ok] * w + cols[ok], disp[ok])
    out = out.reshape(h, w)
    return out, out > 0


def flip_frame(frame: dict, mode: str) -> dict:
    """Horizontal flip. ``plain``: mirror every map (breaks stereo geometry; only for modes
    without the IR pair). ``swap``: the stereo-correct flip - the mirrored right image becomes the
    left and vice versa; GT and raw disparity are re-projected into the new left view
    (:func:`warp_to_right`, then mirrored), so ``new_left(u) == new_right(u - d)`` still holds."""
    out = dict(frame)
    f = lambda a: np.ascontiguousarray(a[:, ::-1])  # noqa: E731
    if mode == "plain":
        for k in ("left", "right", "rgb", "disp", "raw", "valid", "depth"):
            if k in frame:
                out[k] = f(frame[k])
        return out
    if mode != "swap":
        raise ValueError(f"flip mode {mode!r}")
    if "rgb" in frame:
        raise DataError("hflip 'swap' cannot flip an rgb image (there is no right colour view)")
    out["left"], out["right"] = f(frame["right"]), f(frame["left"])
    d, v = warp_to_right(frame["disp"], frame["valid"])
    r, _ = warp_to_right(frame["raw"], frame["raw"] > 0)
    out["disp"], out["valid"], out["raw"] = f(d), f(v), f(r)
    if "depth" in frame:
        dep = np.zeros_like(d)
        dep[v] = frame["fxb"] / d[v]
        out["depth"] = f(dep)
    return out


def frame_to_sample(frame: dict, spec: SampleSpec, rng: np.random.Generator | None = None) -> dict:
    """Apply resize -> crop -> flip -> normalise; returns the sample dict (module doc).
    ``rng`` drives the random crop and flip (None: centred crop, no flip)."""
    import torch

    if spec.resize is not None:
        frame = resize_frame(frame, spec.resize)
    if spec.crop is not None:
        frame = crop_frame(frame, spec.crop, rng if spec.random_crop else None)
    if spec.flip != "off" and rng is not None and rng.random() < spec.flip_prob:
        frame = flip_frame(frame, spec.flip)
    if spec.need_rgb and "rgb" not in frame:
        raise DataError(f"frame {frame['key']!r} ({frame['source']}) has no colour image "
                        "(color_ir.png), needed by rgb conditioning")
    disp, raw, valid = frame["disp"], frame["raw"], frame["valid"] & (frame["disp"] > 0)
    if spec.norm == "minmax":
        src = "gt" if spec.minmax_source == "gt" else "raw"
        lo, hi = disp_range(disp, valid) if src == "gt" else disp_range(raw, raw > 0)
    else:
        lo, hi = 0.0, spec.max_disp
    kw = dict(mode=spec.norm, max_disp=spec.max_disp, lo=lo, hi=hi)
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a))  # noqa: E731
    s = {
        "left": t(frame["left"].astype(np.float32) / 127.5 - 1.0)[None],
        "right": t(frame["right"].astype(np.float32) / 127.5 - 1.0)[None],
        "raw": t(normalize_disp(raw, **kw).astype(np.float32))[None],
        "disp": t(normalize_disp(disp, **kw).astype(np.float32))[None],
        "valid": t(valid)[None],
        "raw_valid": t(raw > 0)[None],
        "disp_px": t(np.where(valid, disp, 0).astype(np.float32))[None],
        "raw_px": t(raw.astype(np.float32))[None],
        "norm_lo": torch.full((1, 1, 1), float(lo)),
        "norm_hi": torch.full((1, 1, 1), float(hi)),
        "fxb": torch.tensor(float(frame["fxb"])),
        "min_depth": torch.tensor(float(frame["min_depth"])),
        "max_depth": torch.tensor(float(frame["max_depth"])),
        "key": frame["key"],
        "source": frame["source"],
    }
    if spec.need_rgb:
        s["rgb"] = t(frame["rgb"].astype(np.float32).transpose(2, 0, 1) / 127.5 - 1.0)
    return s
