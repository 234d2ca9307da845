"""The raw-depth failure rate of `hiss-gen validate`: a pixel fails when its raw depth is a hole
or more than 2 % off the GT depth, counted per class right of the matcher's left band; the
[hole_rate] warning compares the T and S rates with the diffuse one."""

import numpy as np
import pytest

from hiss_gen.dataset.validate import ValidateOptions, check_frame, failure_rate_problems
from hiss_gen.dataset.validate.sensor_stats import failure_counts, failure_rates

H, W, BAND = 4, 10, 2
FXB = 20.0


def tiny_frame():
    """4 x 10 px, GT depth 1 m. Rows: 0 background, 1 S (id 1), 2 T (id 2), 3 D (id 3).
    Columns 0-1 are the matcher's band (holes there do not count). Right of the band, per row:
    S: one hole, one 5 % off, one 1.9 % off (ok); T: two valid but 10 % off (see-through) and
    one hole; D: one 3 % off; everything else exact."""
    depth = np.ones((H, W), np.float32)
    raw = depth.copy()
    raw[:, :BAND] = 0.0  # the band: holes everywhere
    raw[1, 2], raw[1, 3], raw[1, 4] = 0.0, 1.05, 1.019
    raw[2, 5], raw[2, 6], raw[2, 7] = 1.10, 0.90, 0.0
    raw[3, 9] = 0.97
    inst = np.zeros((H, W), np.uint16)
    inst[1], inst[2], inst[3] = 1, 2, 3
    disp = (FXB / depth).astype(np.float32)
    raw_disp = np.where(raw > 0, FXB / np.maximum(raw, 1e-6), 0).astype(np.float32)
    return {"depth": depth, "disp": disp, "raw_depth": raw, "raw_disp": raw_disp, "instance": inst}


OBJECTS = {"1": {"cls": "S"}, "2": {"cls": "T"}, "3": {"cls": "D"}}


def test_failure_counts_hole_or_relative_error():
    f = tiny_frame()
    cls = np.array([0, 1, 2, 3], np.uint8)[:, None].repeat(W, 1)
    got = failure_counts(f["depth"], f["raw_depth"], cls, 0.2, 5.0, band=BAND)
    n = W - BAND
    assert got == [[n, 0, 0], [n, 2, 1], [n, 3, 1], [n, 1, 0]]
    rates = failure_rates(got)
    assert rates["T"] == pytest.approx(3 / 8) and rates["D"] == pytest.approx(1 / 8)
    # without the band the band's holes count too; with a 10 % tolerance only holes and T's fail
    assert failure_counts(f["depth"], f["raw_depth"], cls, 0.2, 5.0)[3] == [W, 3, 2]
    assert failure_counts(f["depth"], f["raw_depth"], cls, 0.2, 5.0, BAND, rel=0.099)[2] == [
        n,
        3,
        1,
    ]
    assert failure_counts(f["depth"], f["raw_depth"], cls, 0.2, 5.0, BAND, rel=0.11)[2] == [n, 1, 1]
    # GT outside the camera's range is not judged
    assert failure_counts(f["depth"] * 10, f["raw_depth"], cls, 0.2, 5.0, BAND)[2] == [0, 0, 0]


def test_validate_frame_reports_failures_per_class():
    meta = {
        "scene_id": "s",
        "view": 0,
        "split": "train",
        "seed": 0,
        "poses": {},
        "objects": OBJECTS,
        "config_hash": "x",
        "sgbm": {"band": BAND},
        "camera": {
            "width": W,
            "height": H,
            "fx": FXB / 0.05,
            "fy": FXB / 0.05,
            "cx": 4.5,
            "cy": 1.5,
            "baseline": 0.05,
            "min_depth": 0.2,
            "max_depth": 5.0,
        },
    }
    probs, stats = check_frame(
        tiny_frame(), meta, OBJECTS, {}, "f", ValidateOptions(photometric=False)
    )
    assert probs == []
    assert stats["fail"] == [[8, 0, 0], [8, 2, 1], [8, 3, 1], [8, 1, 0]]
    # the old figure, holes over the whole width, stays
    assert stats["holes"] == [[10, 2], [10, 3], [10, 3], [10, 2]]


def test_hole_rate_warning_uses_failures():
    opts = ValidateOptions()
    px = np.array([5000, 5000, 5000, 5000])
    ok = {"background": 0.02, "S": 0.5, "T": 0.6, "D": 0.05}
    assert failure_rate_problems(ok, px, opts) == []
    # glass that reads the table behind it: few holes, many failures; the check sees it only
    # through the failure rate, so equal *failure* rates warn
    flat = {**ok, "T": 0.06, "S": 0.09}
    probs = failure_rate_problems(flat, px, opts)
    assert [p.where for p in probs] == ["T", "S"] and all(p.kind == "hole_rate" for p in probs)
    assert "0.060" in probs[0].message and "0.050" in probs[0].message
    # too few diffuse or T pixels: nothing to compare
    assert failure_rate_problems(flat, np.array([5000, 5000, 5000, 10]), opts) == []
    assert [
        p.where for p in failure_rate_problems(flat, np.array([5000, 5000, 10, 5000]), opts)
    ] == ["S"]
