"""hiss-gen calibrate recovers a known (hidden) sensor from captures of it, and refuses bad
captures with one message, exit 2 and nothing written."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest
import yaml


def _cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "hiss_gen.cli.main", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


@pytest.fixture(scope="module")
def calibrated(hidden_captures, tmp_path_factory):
    out = tmp_path_factory.mktemp("calib")
    rig_yaml = out / "my_sensor.yaml"
    r = _cli(
        "calibrate",
        hidden_captures,
        "--out",
        rig_yaml,
        "--report",
        out / "calib.html",
        "--json-out",
        out / "calib.json",
        "--spp",
        8,
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    return rig_yaml, json.loads((out / "calib.json").read_text()), r


@pytest.mark.slow
def test_calibration_recovers_the_hidden_sensor(calibrated, hidden):
    from hiss_gen.sensor import get_rig

    rig_yaml, rec, _ = calibrated
    d415 = get_rig("d415", resolution=(480, 270))
    rig = get_rig(str(rig_yaml))  # the written rig loads like any rig file
    assert (rig.ir.width, rig.ir.height) == (480, 270)
    # matcher: the band is measured, uniqueness found by the search
    assert abs(rig.matcher.left_band - hidden["left_band"]) <= 2
    assert abs(rig.matcher.uniqueness_ratio - hidden["uniqueness_ratio"]) <= 5
    # the hidden dots are 2.5 px apart at 480x270 (the d415 pattern at 0.8 of the preset's scale),
    # under calibrate.MIN_RECOVER_SPACING: the pattern is kept and its scale fitted
    # (tests/calib/test_pattern_recovery.py and bench/sensor_loop_bench.py recover resolvable ones)
    assert rig.projector.pattern == "d415" and rec["pattern"] is None
    scale = math.tan(rig.projector.fov / 2) / math.tan(d415.projector.fov / 2)
    assert abs(scale / hidden["pattern_scale"] - 1) <= 0.05, scale
    amb = float(np.mean(rig.ir_model.ambient))
    assert abs(amb / hidden["ambient"] - 1) <= 0.5, amb
    # scores: the fitted matcher agrees better with the sensor's depth than the start rig's
    m = rec["matcher"]
    assert m["sensor_left_band_px"] == hidden["left_band"]
    assert m["after"]["objective"] > m["before"]["objective"]
    assert m["after"]["hole_iou"] > m["before"]["hole_iou"]
    assert m["after"]["agree_1px"] >= m["before"]["agree_1px"] - 1e-9
    assert m["after"]["hole_iou"] >= 0.9
    # IR statistics: every known figure of the verification renders (the nominal per-frame lighting,
    # calibrate.verification_settings) within 20 % of the real ones
    within = rec["ir"]["within_20pct_after"]
    for k in ("density", "area", "contrast", "spacing", "background"):
        assert within[k], (k, rec["ir"]["verify"][k], rec["ir"]["real"][k])


@pytest.mark.slow
def test_rig_file_records_inputs_and_renders(calibrated, hidden_captures):
    rig_yaml, rec, r = calibrated
    data = yaml.safe_load(rig_yaml.read_text())
    names = {c["name"] for c in data["calibration"]["captures"]}
    assert len(names) == 3
    sha = data["calibration"]["captures"][0]["sha256"]
    assert set(sha) >= {"0000_ir_l.png", "0000_ir_r.png", "0000_depth.png", "intrinsics.json"}
    assert "after" in data["calibration"]["matcher"] and "real" in data["calibration"]["ir_stats"]
    html = (rig_yaml.parent / "calib.html").read_text()
    assert html.count("data:image/png;base64,") >= 3 + 3 + 2  # crops, histograms, hole maps
    # --camera accepts it: a scene composes with the fitted rig
    out = rig_yaml.parent / "scene.json"
    r = _cli(
        "scene",
        "--recipe",
        "kitchen",
        "--seed",
        1,
        "--views",
        1,
        "--camera",
        rig_yaml,
        "--out",
        out,
    )
    assert r.returncode == 0, r.stderr
    scene = json.loads(out.read_text())
    assert scene["rig"]["matcher"]["left_band"] == data["matcher"]["left_band"]
    assert scene["rig"]["ir_model"]["ambient"] == data["ir_model"]["ambient"]


def test_realism_compares_dataset_with_captures(hidden_captures, tmp_path):
    """realism on a folder laid out like a dataset: figures for both sides, exit 0 without
    --strict; the hidden captures against themselves are within 20 % everywhere."""
    from hiss_gen.format.capture import load_captures
    from hiss_gen.calib.realism import realism

    caps = load_captures([hidden_captures])
    ds = tmp_path / "ds" / "train" / "scene0" / "table"
    ds.mkdir(parents=True)
    from hiss_gen.format.codecs import write_exr, write_png

    for i, c in enumerate(caps):
        write_png(ds / f"{i:04d}_ir_l.png", c.ir_l)
        write_exr(ds / f"{i:04d}_rawDisp.exr", c.disparity)
        (ds / f"{i:04d}_meta.json").write_text("{}")
    res = realism(tmp_path / "ds", caps)
    assert res["frames"] == 3 and res["all_within"] and res["warnings"] == []
    r = _cli("realism", tmp_path / "ds", "--real", hidden_captures, "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["compare"]["density"]["within"] is True


@pytest.mark.parametrize("value, why", [(255, "saturated"), (0, "black")])
@pytest.mark.slow
def test_realism_on_a_dataset_without_dots_says_why(hidden_captures, tmp_path, value, why):
    """An over-exposed (or black) dataset: no traceback, 0 dots, a warning naming the cause, and
    --strict fails it."""
    from hiss_gen.format.capture import load_captures
    from hiss_gen.format.codecs import write_exr, write_png

    caps = load_captures([hidden_captures])
    ds = tmp_path / "ds" / "train" / "scene0" / "table"
    ds.mkdir(parents=True)
    for i, c in enumerate(caps):
        write_png(ds / f"{i:04d}_ir_l.png", np.full_like(c.ir_l, value))
        write_exr(ds / f"{i:04d}_rawDisp.exr", np.zeros_like(c.disparity))
        (ds / f"{i:04d}_meta.json").write_text("{}")
    r = _cli("realism", tmp_path / "ds", "--real", hidden_captures)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert "no dots" in r.stderr and why in r.stderr, r.stderr
    line = next(li for li in r.stdout.splitlines() if li.startswith("dots per 1000 px"))
    assert line.split()[4] == "0" and line.rstrip().endswith("NO"), line
    r = _cli("realism", tmp_path / "ds", "--real", hidden_captures, "--strict")
    assert r.returncode == 1 and "Traceback" not in r.stderr


# ------------------------------------------------------------------------------ bad captures
def _small_capture(folder, w=64, h=36, stem="0000"):
    from hiss_gen.format.capture import write_capture
    from hiss_gen.format.realsense import StereoIntrinsics

    rng = np.random.default_rng(0)
    ir = rng.integers(0, 255, (h, w), dtype=np.uint8)
    z = np.full((h, w), 0.5, np.float32)
    intr = StereoIntrinsics(
        width=w, height=h, fx=44.0, fy=44.0, cx=w / 2 - 0.5, cy=h / 2 - 0.5, baseline=0.055
    )
    write_capture(folder, stem, ir, ir, z, intr)


def _break_right_missing(d):
    (d / "0000_ir_r.png").unlink()


def _break_sizes(d):
    import cv2

    cv2.imwrite(str(d / "0000_ir_r.png"), np.zeros((30, 50), np.uint8))


def _break_depth_8bit(d):
    import cv2

    cv2.imwrite(str(d / "0000_depth.png"), np.full((36, 64), 9, np.uint8))


def _break_intrinsics(d):
    (d / "intrinsics.json").write_text(
        json.dumps(
            {"width": 640, "height": 360, "fx": 443.9, "cx": 319.5, "cy": 179.5, "baseline": 0.055}
        )
    )


def _break_empty(d):
    for p in d.iterdir():
        p.unlink()


def _break_corrupt(d):
    (d / "0000_ir_l.png").write_bytes(b"\x89PNG\r\n\x1a\nnot really")


def _break_fx(d):
    (d / "intrinsics.json").write_text(
        json.dumps(
            {"width": 64, "height": 36, "fx": "abc", "cx": 31.5, "cy": 17.5, "baseline": 0.055}
        )
    )


@pytest.mark.parametrize(
    "breaker, expect",
    [
        (_break_right_missing, r"0000.*no ir r image"),
        (_break_sizes, r"0000_ir_r.png.*50x30.*64x36"),
        (_break_depth_8bit, r"0000_depth.png.*8-bit"),
        (_break_intrinsics, r"intrinsics.json.*640x360.*64x36"),
        (_break_empty, r"no capture found"),
        (_break_corrupt, r"0000_ir_l.png.*not a readable image"),
        (_break_fx, r"intrinsics.json.*'fx'.*'abc'"),
    ],
)
def test_bad_captures_exit_2_and_write_nothing(tmp_path, breaker, expect):
    import re

    cap = tmp_path / "cap"
    _small_capture(cap)
    breaker(cap)
    out = tmp_path / "out"
    out.mkdir()
    r = _cli("calibrate", cap, "--out", out / "rig.yaml", "--report", out / "r.html")
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert re.search(expect, r.stderr), r.stderr
    assert list(out.iterdir()) == []


@pytest.mark.slow
def test_bad_output_paths_refused_first(tmp_path, hidden_captures):
    out = tmp_path / "out"
    out.mkdir()
    for args, expect in (
        (["--out", out], "is a folder"),
        (["--out", out / "rig.txt"], ".yaml"),
        (["--out", tmp_path / "nope" / "rig.yaml"], "does not exist"),
        (["--out", out / "r.yaml", "--spp", "0"], "--spp"),
        (["--out", out / "r.yaml", "--threads", "0"], "--threads"),
        (["--out", out / "r.yaml", "--depth-scale", "abc"], "--depth-scale"),
        (["--out", out / "r.yaml", "--camera", "d999"], "allowed: d415, d435, hiss"),
        (["--out", out / "r.yaml", "--json-out", out / "x.txt"], ".json"),
    ):
        r = _cli("calibrate", hidden_captures, *args)
        assert r.returncode == 2 and expect in r.stderr and "Traceback" not in r.stderr, r.stderr
    r = _cli("calibrate", tmp_path / "nope", "--out", out / "r.yaml")
    assert r.returncode == 2 and "neither a capture folder" in r.stderr, r.stderr
    for args, expect in (
        (["--max-frames", "0"], "--max-frames"),
        (["--report", out], "is a folder"),
    ):
        r = _cli("realism", hidden_captures, "--real", hidden_captures, *args)
        assert r.returncode == 2 and expect in r.stderr and "Traceback" not in r.stderr, r.stderr
    r = _cli("realism", tmp_path / "nope", "--real", hidden_captures)
    assert r.returncode == 2 and "dataset folder not found" in r.stderr, r.stderr
    assert list(out.iterdir()) == []
    shutil.rmtree(out)


# ------------------------------------------------------------------ the D3RoMa real layout
_RS_TEXT = """Device info:
    Name                          : \tIntel RealSense D415

Intrinsic Parameters:

 Intrinsic of "Infrared 1" / 640x360 / {Y8}
  Width:      \t640
  Height:     \t360
  PPX:        \t315.938415527344
  PPY:        \t186.570373535156
  Fx:         \t443.914611816406
  Fy:         \t443.914611816406
  Distortion: \tBrown Conrady
  Coeffs:     \t0  \t0  \t0  \t0  \t0
  FOV (deg):  \t71.61 x 44.17

 Intrinsic of "Infrared 1" / 64x36 / {Y8}
  Width:      \t64
  Height:     \t36
  PPX:        \t31.5
  PPY:        \t17.5
  Fx:         \t44.39
  Fy:         \t44.39
  Distortion: \tBrown Conrady
  Coeffs:     \t0  \t0  \t0  \t0  \t0
  FOV (deg):  \t71.61 x 44.17

Extrinsic Parameters:
Extrinsic from "Infrared 1"\t  To\t  "Infrared 2" :
 Rotation Matrix:
   1             0             0
   0             1             0
   0             0             1

 Translation Vector: -0.0547804273664951  0  0
"""


def test_d3roma_real_layout_with_rs_enumerate_text(tmp_path):
    """One folder of NNNN_ir_l/_ir_r (3-channel grey), NNNN_depth (16-bit mm), optional rgb and
    raw disparity, and the saved `rs-enumerate-devices -c` text listing several resolutions."""
    import cv2

    from hiss_gen.format.capture import load_captures

    cap = tmp_path / "real"
    for stem in ("0000", "0001"):
        _small_capture(cap, stem=stem)
    cv2.imwrite(str(cap / "0000_rgb.png"), np.zeros((36, 64, 3), np.uint8))
    cv2.imwrite(str(cap / "0000_raw_disparity.png"), np.zeros((36, 64), np.uint16))
    (cap / "intrinsics.json").unlink()
    (cap / "intrinsics.txt").write_text(_RS_TEXT)
    caps = load_captures([cap])
    assert [c.name for c in caps] == ["real/0000", "real/0001"]
    c = caps[0]
    assert c.ir_l.shape == (36, 64) and c.ir_l.dtype == np.uint8
    assert (c.intr.width, c.intr.fx, c.intr.cx) == (
        64,
        44.39,
        31.5,
    )  # the 64x36 stream, not rescaled
    assert abs(c.intr.baseline - 0.0547804) < 1e-6
    assert np.allclose(c.depth, 0.5) and "0000_rgb.png" in c.sha256 and "intrinsics.txt" in c.sha256
    # a file stem names one capture
    assert [x.name for x in load_captures([cap / "0001"])] == ["0001"]


def test_rig_for_captures_keeps_square_pixels():
    """The user's unit's intrinsics and baseline go into the rig; fx/fy within 1 % render with
    fy = fx, more is refused; the colour camera scales uniformly (square pixels) for any aspect."""
    from hiss_gen.calib.calibrate import rig_for_captures
    from hiss_gen.format.capture import Capture
    from hiss_gen.format.realsense import StereoIntrinsics
    from hiss_gen.errors import ConfigError
    from hiss_gen.sensor import get_rig

    def cap(fx, fy, w=640, h=480):
        z = np.zeros((h, w), np.uint8)
        return Capture(
            "c",
            z,
            z,
            z.astype(np.float32),
            StereoIntrinsics(width=w, height=h, fx=fx, fy=fy, cx=320.0, cy=240.0, baseline=0.05),
        )

    rig = rig_for_captures(get_rig("d415"), cap(600.0, 600.9), "mine")
    assert (rig.ir.width, rig.ir.height, rig.ir.fx, rig.ir.fy, rig.baseline) == (
        640,
        480,
        600.0,
        600.0,
        0.05,
    )
    assert rig.color.fx == rig.color.fy and rig.name == "mine"
    with pytest.raises(ConfigError, match="differ by more than 1 %"):
        rig_for_captures(get_rig("d415"), cap(600.0, 620.0), "mine")
