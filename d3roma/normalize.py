"""Disparity <-> network space ([-1, 1]) mappings. GT and raw disparity always use the same one.

Two modes (``NORM_MODES``):

* ``"fixed"`` (official D3RoMa default): ``x = clamp(d, 0, max_disp) / max_disp * 2 - 1``.
  Invertible without side information; disparity above ``max_disp`` px saturates.
* ``"minmax"``: per image, ``x = clamp((d - lo) / (hi - lo), 0, 1) * 2 - 1`` with ``lo, hi``
  computed by :func:`disp_range` from a reference disparity map. Which reference is a training
  choice (``DataConfig.minmax_source``): ``"raw"`` (the raw sensor disparity, available at
  inference, so the mapping inverts exactly) or ``"gt"`` (scale-and-shift invariant training,
  as the paper's monocular variant: the prediction needs scale-and-shift alignment at evaluation).

All functions accept numpy arrays or torch tensors of any shape; ``lo`` / ``hi`` broadcast
(for batches use shape ``(B, 1, 1, 1)``). Disparity in pixels, 0 = invalid.
"""

from __future__ import annotations

import numpy as np
from hiss_gen.errors import unknown_name

NORM_MODES = ("fixed", "minmax")
#: Smallest ``hi - lo`` (px) used by minmax, so flat / empty references stay finite.
MIN_SPAN = 1.0


def _check(mode: str) -> None:
    if mode not in NORM_MODES:
        raise unknown_name("disparity normalisation mode", mode, NORM_MODES, "norm")


def normalize_disp(disp, mode: str = "fixed", *, max_disp: float = 128.0, lo=None, hi=None):
    """Disparity (px) -> network space [-1, 1]. Same type/shape as ``disp``.

    ``mode="fixed"`` uses ``max_disp``; ``mode="minmax"`` needs ``lo`` and ``hi`` (px,
    broadcastable, e.g. from :func:`disp_range`).
    """
    _check(mode)
    if mode == "fixed":
        return disp.clip(0.0, max_disp) / max_disp * 2.0 - 1.0
    if lo is None or hi is None:
        raise ValueError("normalize_disp(mode='minmax') needs lo and hi (see disp_range)")
    span = _span(lo, hi)
    return ((disp - lo) / span).clip(0.0, 1.0) * 2.0 - 1.0


def denormalize_disp(x, mode: str = "fixed", *, max_disp: float = 128.0, lo=None, hi=None):
    """Network space [-1, 1] -> disparity (px), the inverse of :func:`normalize_disp` (on the
    unclamped range). Values are clamped to [-1, 1] first, so the result is >= 0 (fixed) or within
    [lo, hi] (minmax)."""
    _check(mode)
    x = x.clip(-1.0, 1.0)
    if mode == "fixed":
        return (x + 1.0) * 0.5 * max_disp
    if lo is None or hi is None:
        raise ValueError("denormalize_disp(mode='minmax') needs lo and hi (see disp_range)")
    return (x + 1.0) * 0.5 * _span(lo, hi) + lo


def _span(lo, hi):
    d = hi - lo
    if hasattr(d, "clamp"):
        return d.clamp(min=MIN_SPAN)
    return np.maximum(d, MIN_SPAN)


def disp_range(ref, valid=None, *, quantiles: tuple[float, float] = (0.0, 1.0)):
    """Per-image ``(lo, hi)`` (px) of a reference disparity over its valid pixels.

    ``ref``: ``(H, W)`` (numpy, returns two floats) or ``(B, 1, H, W)`` / ``(B, H, W)`` torch
    (returns two ``(B, 1, 1, 1)`` tensors). ``valid`` defaults to ``ref > 0``. ``quantiles``
    (e.g. ``(0.02, 0.98)``) makes the range robust to outliers of a raw sensor map. Images with no
    valid pixel get ``(0, MIN_SPAN)``.
    """
    if hasattr(ref, "dim"):
        import torch

        b = ref.shape[0]
        r = ref.reshape(b, -1).float()
        v = (r > 0) if valid is None else valid.reshape(b, -1).bool()
        los, his = [], []
        for i in range(b):
            vals = r[i][v[i]]
            if vals.numel() == 0:
                los.append(0.0)
                his.append(MIN_SPAN)
                continue
            q = (
                torch.quantile(vals, torch.tensor(quantiles, dtype=vals.dtype))
                if (quantiles != (0.0, 1.0))
                else torch.stack([vals.min(), vals.max()])
            )
            los.append(float(q[0]))
            his.append(float(q[1]))
        shape = (b, 1, 1, 1)
        return (
            torch.tensor(los, device=ref.device).reshape(shape),
            torch.tensor(his, device=ref.device).reshape(shape),
        )
    r = np.asarray(ref, dtype=np.float32)
    v = r > 0 if valid is None else np.asarray(valid, bool)
    vals = r[v]
    if vals.size == 0:
        return 0.0, MIN_SPAN
    lo, hi = np.quantile(vals, quantiles) if quantiles != (0.0, 1.0) else (vals.min(), vals.max())
    return float(lo), float(hi)


def normalize_image(img):
    """uint8 image (any shape) -> float32 in [-1, 1] (``img / 127.5 - 1``)."""
    if hasattr(img, "dim"):
        return img.float() / 127.5 - 1.0
    return np.asarray(img, np.float32) / 127.5 - 1.0
