"""Keep the sensor's raw disparity where it is right (issue 23, item 3).

A stereo sensor's raw disparity is accurate where its matcher found a consistent match, and
wrong mostly where it returns a hole or a see-through read (glass, metal). ``lr`` fusion keeps
the raw value where the sensor reports one (its left-right check passed: raw > 0; the
project's SGBM and a RealSense both leave a hole otherwise) *and* the diffusion sample agrees
with it within ``threshold`` px; everywhere else it takes the sample. So a raw value survives
only where an independent estimate confirms it, and a see-through read that the model
disagrees with is replaced.

Pure numpy on (H, W) disparity arrays in pixels at one resolution.
"""

from __future__ import annotations

import numpy as np

#: ``--fuse`` values: ``none`` (the sample as it is), ``lr`` (see the module docstring).
FUSE_MODES: tuple[str, ...] = ("none", "lr")
#: Default agreement threshold (px at the sampling resolution). Measured (bench/fuse_bench.py,
#: bench/RESULTS.md): every threshold from 0.5 to 16 px beat the unfused sample on S, T and D
#: of held-out scenes at 320x180, the more the larger up to 8 px, for a CPU-scale checkpoint
#: that is worse than the raw sensor everywhere. But a threshold must stay under the error of
#: glass's see-through reads (5-10 px at 640x360, SENSORS.md; 2.5-5 px at 320x180), or fusion
#: puts them back wherever the model's answer is near them: 2 px is the largest measured value
#: below that.
DEFAULT_THRESHOLD: float = 2.0


def fuse_lr(
    pred: np.ndarray, raw: np.ndarray, threshold: float = DEFAULT_THRESHOLD
) -> tuple[np.ndarray, np.ndarray]:
    """``pred``, ``raw``: (H, W) disparity (px; raw 0 or non-finite = hole). Returns
    ``(fused, kept)``: fused (H, W) float32 = raw where ``kept`` = (raw valid) & (|pred - raw|
    <= threshold), else pred; kept (H, W) bool."""
    pred = np.asarray(pred, np.float32)
    raw = np.asarray(raw, np.float32)
    if pred.shape != raw.shape:
        raise ValueError(f"fuse_lr: prediction {pred.shape} and raw {raw.shape} differ in shape")
    if not threshold >= 0:
        raise ValueError(f"fuse_lr: threshold must be >= 0 px, got {threshold}")
    valid = np.isfinite(raw) & (raw > 0)
    kept = valid & (np.abs(pred - np.where(valid, raw, 0)) <= threshold)
    return np.where(kept, raw, pred).astype(np.float32), kept


def fuse(
    mode: str, pred: np.ndarray, raw: np.ndarray, threshold: float = DEFAULT_THRESHOLD
) -> tuple[np.ndarray, np.ndarray]:
    """Dispatch on ``mode`` (``FUSE_MODES``): ``none`` returns ``(pred, all False)``."""
    if mode == "none":  # the sample untouched (its dtype kept: an aligned float64 stays exact)
        return np.asarray(pred), np.zeros(np.shape(pred), bool)
    if mode == "lr":
        return fuse_lr(pred, raw, threshold)
    raise ValueError(f"fuse: unknown mode {mode!r}; allowed: {', '.join(FUSE_MODES)}")
