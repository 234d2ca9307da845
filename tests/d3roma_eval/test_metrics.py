"""Metric functions against hand-computed values (masks, holes, classes, alignment)."""

import numpy as np
import pytest

from d3roma.metrics import (
    MetricTable,
    align_scale_shift,
    compute_metrics,
    disparity_to_depth,
    format_markdown,
    region_masks,
    valid_mask,
)


def test_hand_computed_metrics_with_mask_and_hole():
    gt_z = np.array([[1.0, 2.0], [4.0, 10.0]])  # 10 m is outside [0.2, 5] -> not evaluated
    pred_z = np.array([[1.1, 0.0], [3.0, 9.0]])  # (0, 1) is a hole
    gt_d = np.array([[10.0, 5.0], [2.5, 1.0]])
    pred_d = np.array([[12.0, 0.0], [2.0, 1.0]])
    mask = valid_mask(gt_z, 0.2, 5.0)
    assert mask.tolist() == [[True, True], [True, False]]
    m = compute_metrics(pred_d, gt_d, pred_z, gt_z, mask)
    # evaluated: 3 px, predicted: 2 px ((0,0) and (1,0)); the hole is excluded from errors
    assert m["pixels"] == 3
    assert m["density"] == pytest.approx(200 / 3)
    assert m["epe"] == pytest.approx((2.0 + 0.5) / 2)
    assert m["mae"] == pytest.approx((0.1 + 1.0) / 2)
    assert m["rmse"] == pytest.approx(np.sqrt((0.01 + 1.0) / 2))
    assert m["rel"] == pytest.approx((0.1 / 1.0 + 1.0 / 4.0) / 2)
    # rates over all 3 evaluated px, the hole counts as a failure
    assert m["bad1"] == pytest.approx(100 * 2 / 3)  # |2.0| > 1 and the hole
    assert m["bad3"] == pytest.approx(100 * 1 / 3)  # only the hole
    # ratios: 1.1 and 4/3 -> 1.1 < 1.25 only; 1.1 is not < 1.05 or 1.10 (exactly 1.1)
    assert m["d105"] == pytest.approx(0.0)
    assert m["d125"] == pytest.approx(100 / 3)


def test_delta_thresholds_are_strict_and_symmetric():
    gt = np.array([[1.0, 1.0, 1.0, 1.0]])
    pred = np.array([[1.04, 1 / 1.04, 1.09, 1.3]])
    m = compute_metrics(gt * 0 + 1, gt * 0 + 1, pred, gt, np.ones_like(gt, bool))
    assert m["d105"] == pytest.approx(50.0)
    assert m["d110"] == pytest.approx(75.0)
    assert m["d125"] == pytest.approx(75.0)


def test_region_masks_and_pooled_table():
    gt_z = np.full((2, 3), 1.0)
    cls = np.array([[0, 1, 2], [3, 3, 0]], np.uint8)
    regions = region_masks(valid_mask(gt_z, 0.2, 5.0), cls)
    assert regions["obj"].sum() == 4 and regions["D"].sum() == 2 and regions["S"].sum() == 1
    gt_d = np.full((2, 3), 10.0)
    t = MetricTable()
    t.add("a", gt_d + 1, disparity_to_depth(gt_d + 1, 10.0), gt_d, gt_z, regions)
    t.add("a", gt_d + 3, disparity_to_depth(gt_d + 3, 10.0), gt_d, gt_z, regions)
    res = t.result()
    assert res["a"]["all"]["pixels"] == 12
    assert res["a"]["all"]["epe"] == pytest.approx(2.0)  # pooled over both frames
    assert res["a"]["T"]["epe"] == pytest.approx(2.0)
    assert res["a"]["all"]["bad1"] == pytest.approx(50.0)
    md = format_markdown(res, title="x", notes=["holes excluded"])
    assert "| a |" in md and "transparent (T)" in md and "holes excluded" in md


def test_empty_region_gives_none_not_nan():
    z = np.ones((2, 2))
    m = compute_metrics(z, z, z, z, np.zeros((2, 2), bool))
    assert m["pixels"] == 0 and m["epe"] is None and m["d125"] is None


def test_align_scale_shift_recovers_affine():
    rng = np.random.default_rng(0)
    gt = rng.uniform(5, 50, (8, 8))
    pred = (gt - 3.0) / 2.5
    mask = np.ones_like(gt, bool)
    mask[0] = False
    pred[0] = 1e6  # outside the mask: must not influence the fit
    out, a, b = align_scale_shift(pred, gt, mask)
    assert a == pytest.approx(2.5) and b == pytest.approx(3.0)
    assert np.allclose(out[mask], gt[mask])
    with pytest.raises(ValueError):
        align_scale_shift(pred, gt, np.zeros_like(mask))
