"""Rig presets, resolution scaling and user rig YAML files."""

import math

import pytest

from hiss_gen.errors import ConfigError
from hiss_gen.sensor import PATTERN_FOV_DEG, RIG_PRESETS, get_rig, list_rigs, parse_resolution
from hiss_gen.spec import StereoRig


def test_presets_load_with_documented_values():
    assert list_rigs() == RIG_PRESETS == ("d415", "d435", "hiss")
    d415 = get_rig("d415")
    assert isinstance(d415, StereoRig)
    assert (d415.ir.width, d415.ir.height) == (640, 360)
    assert (d415.ir.fx, d415.ir.fy, d415.ir.cx, d415.ir.cy) == (
        443.9146,
        443.9146,
        315.9384,
        186.5704,
    )
    assert d415.baseline == 0.0547804 and d415.color_x == -0.015
    # derived colour intrinsics: 69.4 deg horizontal FOV at 640x360
    assert math.degrees(2 * math.atan(320 / d415.color.fx)) == pytest.approx(69.4)
    hiss = get_rig("hiss")
    assert (hiss.ir.fx, hiss.ir.cx, hiss.ir.cy, hiss.baseline) == (446.31, 319.5, 179.5, 0.055)
    assert hiss.color == hiss.ir and hiss.color_x == 0.0 and hiss.projector.x == 0.041
    assert (hiss.min_depth, hiss.max_depth) == (0.2, 5.0)
    d435 = get_rig("d435")
    assert d435.baseline == 0.050
    assert math.degrees(2 * math.atan(320 / d435.ir.fx)) == pytest.approx(87.0)
    assert d435.projector.pattern == "d435" and d415.projector.pattern == "d415"
    assert hiss.projector.fov == pytest.approx(
        math.radians(PATTERN_FOV_DEG[hiss.projector.pattern])
    )
    assert math.degrees(d435.projector.fov) == pytest.approx(95.5)  # SENSORS.md's D435 compromise
    # the d415 preset's sensor model is calibrated to the real D415 figures (SENSORS.md)
    assert math.degrees(d415.projector.fov) == pytest.approx(85.2)
    assert d415.matcher.left_band == 64 and d415.ir_model.blur_sigma > 0
    assert get_rig("d415", resolution=(1280, 720)).matcher.left_band == 128
    for r in (d415, hiss, d435):
        assert 0 < r.projector.x < r.baseline  # between the IR cameras
    assert get_rig("D415") == d415


def test_resolution_scaling_pixel_centre_convention():
    base = get_rig("d415")
    hi = get_rig("d415", (1280, 720))
    assert hi.ir.fx == pytest.approx(887.8292) and hi.ir.fy == pytest.approx(2 * base.ir.fy)
    assert hi.ir.cx == pytest.approx((base.ir.cx + 0.5) * 2 - 0.5)
    assert hi.ir.cy == pytest.approx((base.ir.cy + 0.5) * 2 - 0.5)
    assert (hi.color.width, hi.color.height) == (1280, 720)
    assert hi.color.fx == pytest.approx(2 * base.color.fx)
    assert hi.baseline == base.baseline and hi.fxb == pytest.approx(2 * base.fxb)
    lo = get_rig("hiss", parse_resolution("424x240"))
    assert (lo.ir.width, lo.ir.height) == (424, 240)
    assert lo.ir.cx == pytest.approx((319.5 + 0.5) * 424 / 640 - 0.5)
    # the real D415 unit's table at 480x270 agrees within a fraction of a pixel
    mid = get_rig("d415", (480, 270))
    assert mid.ir.fx == pytest.approx(332.936, abs=1e-3) and mid.ir.cx == pytest.approx(
        236.954, abs=0.2
    )
    assert get_rig("d415", (640, 360)) == base


def test_bad_resolutions():
    with pytest.raises(ConfigError, match=r"640x480.*aspect.*1280x720.*640x360"):
        get_rig("d415", (640, 480))
    for bad in ("640", "640x", "x360", "640*360", "0x360", "abc"):
        with pytest.raises(ConfigError, match="WIDTHxHEIGHT"):
            parse_resolution(bad)
    assert parse_resolution(" 1280X720 ") == (1280, 720)


def test_unknown_preset_suggests_closest():
    with pytest.raises(
        ConfigError,
        match=r"unknown camera rig 'd415x'.*did you mean 'd415'.*allowed: d415, d435, hiss",
    ):
        get_rig("d415x")
    with pytest.raises(ConfigError, match="did you mean 'hiss'"):
        get_rig("hisss")


GOOD = """
name: my_cam
ir: {width: 640, height: 360, fx: 450.0, cx: 320.1, cy: 180.2}
baseline: 0.06
color: {width: 640, height: 360, hfov_deg: 69.4}
color_x: -0.015
min_depth: 0.3
max_depth: 4.0
projector: {pattern: d435, x: 0.03}
"""


def test_user_yaml(tmp_path):
    p = tmp_path / "cam.yaml"
    p.write_text(GOOD)
    r = get_rig(str(p))
    assert r.name == "my_cam" and r.ir.fx == r.ir.fy == 450.0 and r.ir.cx == 320.1
    assert r.baseline == 0.06 and r.color_x == -0.015 and (r.min_depth, r.max_depth) == (0.3, 4.0)
    assert r.color.fx == pytest.approx(get_rig("d415").color.fx)
    assert r.projector.pattern == "d435" and r.projector.fov == pytest.approx(
        math.radians(PATTERN_FOV_DEG["d435"])
    )
    r2 = get_rig(str(p), (1280, 720))
    assert r2.ir.fx == 900.0
    # minimal file: colour defaults to the IR camera, principal point to the centre
    q = tmp_path / "min.yml"
    q.write_text("name: m\nir: {width: 320, height: 240, hfov_deg: 90}\nbaseline: 0.05\n")
    m = get_rig(str(q))
    assert m.ir.fx == pytest.approx(160.0) and m.ir.cx == 159.5 and m.color == m.ir


@pytest.mark.parametrize(
    "text, pattern",
    [
        (
            GOOD.replace("baseline: 0.06", "baselin: 0.06"),
            r"field 'baselin'.*did you mean 'baseline'.*allowed: baseline, calibration, color",
        ),
        (GOOD.replace("fx: 450.0", "fz: 450.0"), r"field 'ir.fz'.*allowed: cx, cy, fx, fy, height"),
        (GOOD.replace("baseline: 0.06", "baseline: -1"), r"field 'baseline'.*greater than 0.*-1"),
        (
            GOOD.replace("width: 640, height: 360, fx", "width: wide, height: 360, fx"),
            r"field 'ir.width'.*'wide'",
        ),
        (
            GOOD.replace("pattern: d435", "pattern: d453"),
            r"field 'projector.pattern'.*unknown projector pattern 'd453'.*allowed: d415, d435, random",
        ),
        (
            GOOD.replace("max_depth: 4.0", "max_depth: 0.1"),
            r"max_depth \(0.1\) must exceed min_depth",
        ),
        ("- just\n- a list\n", r"must be a YAML mapping"),
        ("name: [unclosed\n", r"not valid YAML"),
    ],
)
def test_malformed_yaml_names_file_and_field(tmp_path, text, pattern):
    p = tmp_path / "bad_rig.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=pattern) as e:
        get_rig(str(p))
    assert str(p) in str(e.value)


def test_missing_yaml_file(tmp_path):
    with pytest.raises(ConfigError, match="rig file not found"):
        get_rig(str(tmp_path / "nope.yaml"))
