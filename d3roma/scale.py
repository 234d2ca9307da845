"""The model's training scale and disparity range, for sampling at inference / evaluation.

A disparity model learns disparities in pixels of its training frames: the same scene at twice
the width has twice the disparity. ``d3roma-train`` records the training frames' size
(``TrainConfig.data.frame_size``, after ``--resize``); :func:`training_size` gives the size a
capture should be sampled at (the training width, the capture's aspect ratio), and
:func:`range_warning` says when the raw disparity handed to the model leaves the range it was
trained on (``fixed`` normalisation clips at ``max_disp``: such pixels come out flat at the bound).
"""

from __future__ import annotations

import numpy as np

#: Share of raw-valid pixels above ``max_disp`` that triggers :func:`range_warning`.
RANGE_TOLERANCE = 0.01


def training_size(cfg, native: tuple[int, int]) -> tuple[int, int] | None:
    """``(W, H)`` to sample a ``native`` ``(W, H)`` frame at: the run's ``data.resize`` if it had
    one, else the recorded training width with the frame's aspect ratio (``native`` itself when
    the widths agree). None when the run recorded neither (runs of older versions)."""
    if cfg is None:
        return None
    if cfg.data.resize:
        return tuple(int(v) for v in cfg.data.resize)
    if not cfg.data.frame_size:
        return None
    wt = int(cfg.data.frame_size[0])
    w, h = int(native[0]), int(native[1])
    if w == wt:
        return (w, h)
    return (wt, max(2, int(round(h * wt / w))))


def range_warning(raw_px, cfg, size: tuple[int, int] | None = None) -> str | None:
    """A warning when more than ``RANGE_TOLERANCE`` of the raw disparity's valid pixels (px, at
    the size the model samples at) lie above the run's ``max_disp`` (``fixed`` normalisation);
    None otherwise (``minmax`` runs normalise by the raw range itself)."""
    if cfg is None or cfg.data.norm != "fixed":
        return None
    raw = np.asarray(raw_px, np.float64)
    ok = np.isfinite(raw) & (raw > 0)
    if not ok.any():
        return None
    md = float(cfg.data.max_disp)
    frac = float((raw[ok] > md).mean())
    if frac <= RANGE_TOLERANCE:
        return None
    at = f" at {size[0]}x{size[1]}" if size else ""
    trained = cfg.data.resize or cfg.data.frame_size
    scale = (
        (
            f"; the model was trained on {trained[0]}x{trained[1]} frames, sample at that "
            "width (--size) so the disparity scales with it"
        )
        if trained
        else ""
    )
    return (
        f"warning: {100 * frac:.1f}% of the raw disparity{at} is above the model's trained "
        f"range 0-{md:g} px (max {raw[ok].max():.1f} px); those pixels are clipped to "
        f"{md:g} px (too far from the camera plane in depth){scale}"
    )
