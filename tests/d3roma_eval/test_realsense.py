"""Intrinsics parsing (JSON / YAML / rs-enumerate-devices -c) and RealSense capture IO."""

import json

import numpy as np
import pytest

from hiss_gen.format import realsense as rs
from d3roma import preview
from hiss_gen.errors import ConfigError


D415_640 = (
    "Infrared 1",
    (640, 360),
    (315.938415527344, 186.570373535156, 443.914611816406, 443.914611816406),
)
D415_1280 = (
    "Infrared 1",
    (1280, 720),
    (632.376831054688, 373.640747070312, 887.829223632812, 887.829223632812),
)


def test_parse_rs_enumerate_exact_resolution_and_baseline(rs_text):
    text = rs_text([D415_1280, D415_640, ("Infrared 2", (640, 360), (1, 2, 3, 4))])
    k = rs.parse_rs_enumerate(text, 640, 360)
    assert (k.width, k.height) == (640, 360)
    assert k.fx == pytest.approx(443.914611816406) and k.cy == pytest.approx(186.570373535156)
    assert k.baseline == pytest.approx(0.0547804273664951)
    assert k.fxb == pytest.approx(443.914611816406 * 0.0547804273664951)


def test_parse_rs_enumerate_rescales_same_aspect_and_refuses_other(rs_text):
    text = rs_text([D415_1280])
    k = rs.parse_rs_enumerate(text, 640, 360)
    assert k.fx == pytest.approx(887.829223632812 / 2)
    assert k.cx == pytest.approx((632.376831054688 + 0.5) / 2 - 0.5)
    with pytest.raises(ConfigError, match=r"640x480.*listed: 1280x720"):
        rs.parse_rs_enumerate(text, 640, 480)


def test_parse_rs_enumerate_missing_parts_are_named(rs_text):
    with pytest.raises(ConfigError, match="Infrared 1"):
        rs.parse_rs_enumerate("Device info:\n nothing here\n", 640, 360)
    text = rs_text([D415_640]).split("Extrinsic Parameters")[0]
    with pytest.raises(ConfigError, match="baseline"):
        rs.parse_rs_enumerate(text, 640, 360)


def test_json_and_yaml_intrinsics(tmp_path, rs_text):
    j = tmp_path / "cam.json"
    j.write_text(
        json.dumps(
            {
                "width": 640,
                "height": 360,
                "fx": 446.31,
                "ppx": 319.5,
                "ppy": 179.5,
                "baseline": 0.055,
                "depth_scale": 0.001,
            }
        )
    )
    k = rs.load_intrinsics(j, 320, 180)  # rescaled to the capture size
    assert k.fx == pytest.approx(223.155) and k.fy == pytest.approx(223.155)
    assert k.cx == pytest.approx(159.5) and k.baseline == 0.055
    y = tmp_path / "cam.yaml"
    y.write_text(
        "camera:\n  width: 96\n  height: 64\n  K: [[67.0, 0, 47.5], [0, 67.0, 31.5], [0, 0, 1]]\n"
        "  baseline_mm: 55\n"
    )
    k = rs.load_intrinsics(y)
    assert (k.fx, k.cx, k.baseline) == (67.0, 47.5, pytest.approx(0.055))
    t = tmp_path / "enum.txt"
    t.write_text(rs_text([D415_640]))
    assert rs.load_intrinsics(t, 640, 360).fx == pytest.approx(443.914611816406)


def test_intrinsics_errors_name_fields(tmp_path):
    j = tmp_path / "cam.json"
    j.write_text(json.dumps({"width": 640, "height": 360, "cx": 1, "cy": 2, "baseline": 0.05}))
    with pytest.raises(ConfigError, match=r"cam.json: missing intrinsics field\(s\) fx"):
        rs.load_intrinsics(j)
    j.write_text(
        json.dumps({"width": 640, "height": 360, "fx": 1, "cx": 1, "cy": 2, "baseline": 55})
    )
    with pytest.raises(ConfigError, match="millimetres"):
        rs.load_intrinsics(j)
    with pytest.raises(ConfigError, match="does not exist"):
        rs.load_intrinsics(tmp_path / "nope.json")


def test_depth_png_roundtrip_and_8bit_refused(tmp_path):
    import cv2

    z = np.array([[0.0, 0.5], [1.234, 70.0]], np.float32)  # 70 m exceeds 16-bit mm
    rs.write_depth_png(tmp_path / "d.png", z)
    raw = cv2.imread(str(tmp_path / "d.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and raw.tolist() == [[0, 500], [1234, 0]]
    assert np.allclose(rs.read_depth(tmp_path / "d.png"), [[0, 0.5], [1.234, 0]])
    cv2.imwrite(str(tmp_path / "d8.png"), (raw // 8).astype(np.uint8))
    with pytest.raises(ConfigError, match="8-bit image; expected a 16-bit depth PNG"):
        rs.read_depth(tmp_path / "d8.png")
    cv2.imwrite(str(tmp_path / "ir16.png"), raw)
    with pytest.raises(ConfigError, match="expected an 8-bit IR image"):
        rs.read_ir(tmp_path / "ir16.png")


def test_backproject_uses_intrinsics():
    k = rs.StereoIntrinsics(width=4, height=3, fx=2.0, fy=4.0, cx=1.5, cy=1.0, baseline=0.05)
    z = np.zeros((3, 4), np.float32)
    z[2, 3] = 2.0
    z[0, 0] = 1.0
    pts, vu = preview.backproject(z, k)
    assert vu.tolist() == [[0, 0], [2, 3]]
    assert np.allclose(
        pts,
        [[(0 - 1.5) * 1 / 2, (0 - 1.0) * 1 / 4, 1.0], [(3 - 1.5) * 2 / 2, (2 - 1.0) * 2 / 4, 2.0]],
    )
