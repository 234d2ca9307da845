"""Bootstrap intervals over frames (d3roma.intervals): they match the pooled metric, shrink with
more frames, cover the true difference in a seeded simulation, and decide only when they can."""

from __future__ import annotations

import numpy as np
import pytest

from d3roma.intervals import bootstrap_intervals, paired_differences
from d3roma.metrics import _SUM_KEYS, add_sums, finalize, frame_sums


def _frame(rng, epe: float, n: int = 400) -> dict:
    """The sums of one frame of ``n`` pixels whose disparity error averages ``epe`` px."""
    gt = rng.uniform(20, 60, n)
    err = np.abs(rng.normal(0, epe * np.sqrt(np.pi / 2), n))  # E|N(0, s)| = s * sqrt(2 / pi)
    pred = gt + err * rng.choice([-1, 1], n)
    fxb = 24.5
    return frame_sums(pred, gt, fxb / pred, fxb / gt, np.ones(n, bool))


def _frames(rng, means) -> list[dict]:
    return [_frame(rng, m) for m in means]


def test_pooled_replicate_equals_finalize():
    from d3roma.intervals import _array, _pooled_metrics

    rng = np.random.default_rng(0)
    frames = _frames(rng, [0.8, 1.2, 1.0])
    pooled = None
    for f in frames:
        pooled = add_sums(pooled, f)
    ref = finalize(pooled)
    got = _pooled_metrics(_array(frames).sum(0, keepdims=True))
    for k, v in got.items():
        assert v[0] == pytest.approx(ref[k], rel=1e-12), k
    assert len(_SUM_KEYS) == _array(frames).shape[1]


def test_intervals_shrink_with_more_frames():
    rng = np.random.default_rng(1)
    width = {}
    for n in (10, 90):
        frames = _frames(rng, rng.normal(1.0, 0.3, n).clip(0.1))
        lo, hi = bootstrap_intervals(frames, n_boot=500, seed=2)["epe"]
        width[n] = hi - lo
    assert width[90] < 0.5 * width[10], width  # ~1/3 expected (sqrt(9))


def test_paired_interval_covers_the_true_difference():
    """200 seeded experiments of 20 frames: a method 0.2 px better than the sensor on average,
    frame difficulty shared by both (paired), frame-level noise its own. The 95 % interval must
    cover -0.2 in about 95 % of them; the verdict is 'better' in most."""
    rng = np.random.default_rng(3)
    cover, better = 0, 0
    runs = 200
    for _ in range(runs):
        difficulty = rng.uniform(0.6, 2.0, 20)
        raw = _frames(rng, difficulty)
        ours = _frames(rng, (difficulty - 0.2 + rng.normal(0, 0.15, 20)).clip(0.05))
        d = paired_differences(ours, raw, n_boot=300, seed=int(rng.integers(1 << 30)))["epe"]
        cover += d["lo"] <= -0.2 <= d["hi"]
        better += d["verdict"] == "better"
    assert 0.88 <= cover / runs <= 0.995, cover / runs
    assert better / runs > 0.9, better / runs


def test_no_difference_is_not_decided():
    rng = np.random.default_rng(4)
    undecided = 0
    for _ in range(100):
        difficulty = rng.uniform(0.6, 2.0, 15)
        a, b = _frames(rng, difficulty), _frames(rng, difficulty)
        undecided += (
            paired_differences(a, b, n_boot=300, seed=int(rng.integers(1 << 30)))["epe"]["verdict"]
            == "not decided"
        )
    assert undecided >= 85, undecided


def test_direction_and_degenerate_inputs():
    rng = np.random.default_rng(5)
    good, bad = _frames(rng, [0.2] * 8), _frames(rng, [2.0] * 8)
    d = paired_differences(good, bad, n_boot=200)
    assert (
        d["epe"]["verdict"] == "better" and d["d105"]["verdict"] == "better"
    )  # lower EPE, higher delta
    assert paired_differences(bad, good, n_boot=200)["mae"]["verdict"] == "worse"
    assert bootstrap_intervals(good[:1])["epe"] is None
    with pytest.raises(ValueError, match="same frames"):
        paired_differences(good, bad[:3])
    with pytest.raises(ValueError, match="level"):
        bootstrap_intervals(good, level=1.5)
