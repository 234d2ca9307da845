"""95 % bootstrap intervals over frames for the pooled metrics of :mod:`d3roma.metrics`, and
paired differences between two methods evaluated on the same frames.

Why frames, not pixels: the pixels of one frame are not independent (one glass, one lamp, one
view), so an interval over pixels is far too narrow; a held-out table of a few frames must say
when it cannot tell a win from noise. Each bootstrap replicate draws the frames with
replacement, pools their sums as :class:`d3roma.metrics.MetricTable` does and computes every
metric (percentile interval). A difference is paired: both methods get the same drawn frames,
so what the frames share (their difficulty) cancels.

Inputs are lists of per-frame sums (:func:`d3roma.metrics.frame_sums` dicts), one per frame, in
the same frame order for the two methods of a difference.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from d3roma.metrics import _SUM_KEYS, METRICS

#: metric -> +1 where higher is better (rates of good pixels, density), -1 where lower is
HIGHER_IS_BETTER: dict[str, int] = {k: (1 if "↑" in label else -1) for k, label in METRICS.items()}


def _pooled_metrics(p: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`d3roma.metrics.finalize` on a (B, K) array of pooled sums (K = ``_SUM_KEYS``):
    metric -> (B,) float64, NaN where no pixel (or no predicted pixel) was evaluated."""
    s = {k: p[:, i] for i, k in enumerate(_SUM_KEYS)}
    n, npred = s["n"], s["n_pred"]
    with np.errstate(divide="ignore", invalid="ignore"):
        err = {
            k: np.where(npred > 0, s[k] / npred, np.nan) for k in ("abs_disp", "rel", "abs_depth")
        }
        rate = {
            k: np.where(n > 0, 100.0 * s[k] / n, np.nan)
            for k in ("bad1", "bad3", "d105", "d110", "d125")
        }
        return {
            "epe": err["abs_disp"],
            "bad1": rate["bad1"],
            "bad3": rate["bad3"],
            "rmse": np.where(npred > 0, np.sqrt(s["sq_depth"] / npred), np.nan),
            "rel": err["rel"],
            "mae": err["abs_depth"],
            "d105": rate["d105"],
            "d110": rate["d110"],
            "d125": rate["d125"],
            "density": np.where(n > 0, 100.0 * npred / n, np.nan),
        }


def _array(frames: Sequence[Mapping[str, float]]) -> np.ndarray:
    return np.array([[float(f[k]) for k in _SUM_KEYS] for f in frames], dtype=np.float64).reshape(
        -1, len(_SUM_KEYS)
    )


def _draws(n_frames: int, n_boot: int, seed: int) -> np.ndarray:
    """(n_boot, n_frames) counts: how often each frame is drawn in each replicate."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n_frames, size=(n_boot, n_frames))
    counts = np.zeros((n_boot, n_frames), np.float64)
    np.add.at(counts, (np.repeat(np.arange(n_boot), n_frames), idx.ravel()), 1.0)
    return counts


def _interval(x: np.ndarray, level: float) -> tuple[float, float] | None:
    x = x[np.isfinite(x)]
    if x.size < 2:
        return None
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(x, [a, 1.0 - a])
    return float(lo), float(hi)


def bootstrap_intervals(
    frames: Sequence[Mapping[str, float]], *, n_boot: int = 1000, level: float = 0.95, seed: int = 0
) -> dict[str, tuple[float, float] | None]:
    """metric -> (lo, hi): the ``level`` percentile interval of each pooled metric over
    ``n_boot`` resamplings of ``frames`` (None with fewer than 2 frames or no evaluated pixel)."""
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level}")
    arr = _array(frames)
    if len(arr) < 2:
        return {k: None for k in METRICS}
    m = _pooled_metrics(_draws(len(arr), n_boot, seed) @ arr)
    return {k: _interval(m[k], level) for k in METRICS}


def paired_differences(
    frames: Sequence[Mapping[str, float]],
    baseline: Sequence[Mapping[str, float]],
    *,
    n_boot: int = 1000,
    level: float = 0.95,
    seed: int = 0,
) -> dict[str, dict | None]:
    """metric -> {"diff", "lo", "hi", "verdict"}: the pooled metric of ``frames`` minus that of
    ``baseline`` (the same frames, another method), its paired bootstrap interval, and the
    verdict "better" / "worse" when the interval excludes zero on that side (by the metric's
    direction, :data:`HIGHER_IS_BETTER`), else "not decided". None where undefined."""
    a, b = _array(frames), _array(baseline)
    if a.shape != b.shape:
        raise ValueError(f"paired differences need the same frames: {len(a)} against {len(b)}")
    full_a, full_b = (
        _pooled_metrics(a.sum(0, keepdims=True)),
        _pooled_metrics(b.sum(0, keepdims=True)),
    )
    out: dict[str, dict | None] = {}
    if len(a) < 2:
        return {k: None for k in METRICS}
    w = _draws(len(a), n_boot, seed)
    ma, mb = _pooled_metrics(w @ a), _pooled_metrics(w @ b)
    for k in METRICS:
        diff = float(full_a[k][0] - full_b[k][0])
        ci = _interval(ma[k] - mb[k], level)
        if ci is None or not np.isfinite(diff):
            out[k] = None
            continue
        lo, hi = ci
        sign = HIGHER_IS_BETTER[k]
        verdict = "not decided"
        if lo > 0 or hi < 0:
            verdict = "better" if (lo > 0) == (sign > 0) else "worse"
        out[k] = {"diff": diff, "lo": lo, "hi": hi, "verdict": verdict}
    return out


def table_intervals(table, *, n_boot: int = 1000, seed: int = 0) -> dict:
    """{row: {region: {metric: [lo, hi] or None}}}: :func:`bootstrap_intervals` of every row and
    region of a :class:`d3roma.metrics.MetricTable` (its per-frame sums)."""
    return {
        row: {
            reg: {
                k: (list(v) if v else None)
                for k, v in bootstrap_intervals(fr, n_boot=n_boot, seed=seed).items()
            }
            for reg, fr in regs.items()
        }
        for row, regs in table.frames.items()
    }


def table_versus(table, baseline: str, *, n_boot: int = 1000, seed: int = 0) -> dict:
    """{row: {region: {metric: {diff, lo, hi, verdict}}}} for every row of ``table`` but
    ``baseline``: :func:`paired_differences` against it (every row was added for the same
    frames, in the same order, as :func:`d3roma.evaluate.evaluate` does)."""
    base = table.frames.get(baseline, {})
    return {
        row: {
            reg: paired_differences(fr, base[reg], n_boot=n_boot, seed=seed)
            for reg, fr in regs.items()
            if reg in base
        }
        for row, regs in table.frames.items()
        if row != baseline
    }
