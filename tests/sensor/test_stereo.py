"""Raw disparity/depth from SGBM on synthetic IR pairs with exactly known disparity."""

import numpy as np
import pytest

from hiss_gen.errors import ConfigError
from hiss_gen.sensor import (
    SGBMConfig,
    depth_to_disparity,
    disparity_to_depth,
    get_rig,
    raw_depth,
    raw_disparity,
    sgbm_params,
)
from hiss_gen.sensor.patterns import pattern_scale
from hiss_gen.sensor.synthetic import synthetic_pair

FG = (400, 80, 500, 200, 55.0)  # u0, v0, u1, v1, disparity
FLAT = (180, 230, 300, 330)


@pytest.fixture(scope="module")
def rig():
    return get_rig("hiss")


@pytest.fixture(scope="module")
def pair(rig):
    """640x360: slanted background plane (disparity 23.6..38.4 px), a nearer rectangle, a
    textureless patch."""
    return synthetic_pair(
        640,
        360,
        np.random.default_rng(1),
        plane=(0.02, -0.01, 25.0),
        foreground=FG,
        flat=FLAT,
        scale=pattern_scale(rig),
    )


@pytest.fixture(scope="module")
def disp(pair, rig):
    return raw_disparity(pair["ir_l"], pair["ir_r"], rig)


def _interior(shape, band, margin=6):
    """Background pixels away from the band, the foreground rectangle (+ occluded strip) and
    the flat patch."""
    m = np.ones(shape, bool)
    m[:, :band] = False
    u0, v0, u1, v1, d = FG
    m[v0 - margin : v1 + margin, int(u0 - d) - margin : u1 + margin] = False
    a0, b0, a1, b1 = FLAT
    m[b0 - margin : b1 + margin, a0 - margin : a1 + margin] = False
    return m


def test_sgbm_params_sized_from_rig(rig):
    p = sgbm_params(rig)
    assert p["minDisparity"] == int(rig.fxb / rig.max_depth) == 4
    # covers fx*b/min_depth = 122.7 px: 4 + 128 - 1 >= 122.7
    assert p["numDisparities"] == 128 and p["numDisparities"] % 16 == 0
    assert p["blockSize"] == 5 and p["P1"] == 8 * 25 and p["P2"] == 32 * 25
    assert p["band"] == 132 and p["disp12MaxDiff"] == 1 and p["mode"] == "sgbm"
    hi = sgbm_params(get_rig("hiss", (1280, 720)))
    assert hi["blockSize"] == 7 and hi["numDisparities"] % 16 == 0
    assert hi["minDisparity"] + hi["numDisparities"] - 1 >= 2 * rig.fxb / rig.min_depth
    assert hi["speckleWindowSize"] == 4 * p["speckleWindowSize"]
    assert sgbm_params(rig, SGBMConfig(num_disparities=64, blank_left_band=False))["band"] == 0
    capped = sgbm_params(get_rig("hiss", (1280, 720)), SGBMConfig(max_num_disparities=128))
    assert capped["numDisparities"] == 128
    with pytest.raises(ConfigError, match="multiple of 16"):
        sgbm_params(rig, SGBMConfig(num_disparities=100))


def test_recovers_planar_disparity(pair, disp, rig):
    assert disp.dtype == np.float32 and disp.shape == (360, 640)
    m = _interior(disp.shape, sgbm_params(rig)["band"])
    valid = disp > 0
    assert valid[m].mean() > 0.9
    epe = np.abs(disp - pair["disp"])[m & valid].mean()
    assert epe < 0.3, epe
    # the nearer rectangle too
    u0, v0, u1, v1, d = FG
    fg = disp[v0 + 6 : v1 - 6, u0 + 6 : u1 - 6]
    assert (fg > 0).mean() > 0.9 and np.abs(fg[fg > 0] - d).mean() < 0.3


def test_left_band_is_zero(disp, rig):
    band = sgbm_params(rig)["band"]
    assert (disp[:, :band] == 0).all()
    assert (disp[:, band : band + 20] > 0).mean() > 0.8  # and only the band


def test_textureless_patch_invalid_by_texture_threshold(pair, disp, rig):
    a0, b0, a1, b1 = FLAT
    core = np.zeros(disp.shape, bool)
    core[b0 + 6 : b1 - 6, a0 + 6 : a1 - 6] = True
    assert (disp[pair["flat"]] > 0).mean() < 0.2
    assert (disp[core] > 0).mean() < 0.02
    # without the threshold SGM fills the patch by smoothness (so the threshold is what removes it)
    d0 = raw_disparity(pair["ir_l"], pair["ir_r"], rig, SGBMConfig(texture_threshold=0))
    assert (d0[core] > 0).mean() > 0.5


def test_occluded_strip_invalid(pair, disp):
    occ = pair["occluded"]
    assert occ.sum() > 1500  # the ~22 px strip left of the rectangle
    assert (disp[occ] > 0).mean() < 0.2


def test_raw_depth_consistent_and_in_range(pair, rig):
    d, z = raw_depth(pair["ir_l"], pair["ir_r"], rig)
    assert d.dtype == z.dtype == np.float32
    assert ((d > 0) == (z > 0)).all()
    nz = z > 0
    assert nz.mean() > 0.6
    np.testing.assert_allclose(d[nz], rig.fxb / z[nz], rtol=1e-5)
    assert z[nz].min() >= rig.min_depth and z[nz].max() <= rig.max_depth
    # same search range, narrower depth range: nearer-than-min matches are dropped from both maps
    near = rig.model_copy(update={"min_depth": 0.8})
    cfg = SGBMConfig(min_disparity=0, num_disparities=128)
    d2, z2 = raw_depth(pair["ir_l"], pair["ir_r"], near, cfg)
    d_all = raw_disparity(pair["ir_l"], pair["ir_r"], near, cfg)
    too_near = d_all > rig.fxb / 0.8
    assert too_near.sum() > 5000  # the foreground rectangle (55 px = 0.45 m)
    assert (z2[too_near] == 0).all() and (d2[too_near] == 0).all()
    assert (z2[(d_all >= rig.fxb / rig.max_depth) & ~too_near] > 0).all()


def test_depth_disparity_inverse(rig):
    z = np.array([[0.0, 0.2, 0.5], [1.0, 4.9, 7.0]], np.float32)
    d = depth_to_disparity(z, rig)
    assert d.dtype == np.float32 and d[0, 0] == 0
    np.testing.assert_allclose(d[z > 0], rig.fxb / z[z > 0].astype(np.float64), rtol=1e-7)
    back = disparity_to_depth(d, rig)
    np.testing.assert_allclose(back, z, rtol=1e-6)
    assert back[0, 0] == 0
    clipped = disparity_to_depth(d, rig, clip_range=True)
    assert clipped[1, 2] == 0 and clipped[1, 1] == pytest.approx(4.9)
    assert depth_to_disparity(np.array([np.inf, np.nan, -1.0]), rig).tolist() == [0, 0, 0]
    assert disparity_to_depth(np.array([-3.0, 0.0]), rig).tolist() == [0, 0]


def test_input_validation(pair, rig):
    with pytest.raises(ValueError, match="uint8"):
        raw_disparity(pair["ir_l"].astype(np.float32), pair["ir_r"], rig)
    with pytest.raises(ValueError, match="differ"):
        raw_disparity(pair["ir_l"], pair["ir_r"][:-1], rig)
    with pytest.raises(ValueError, match="resolution"):
        raw_disparity(pair["ir_l"], pair["ir_r"], get_rig("hiss", (1280, 720)))


def test_1280x720_and_sparser_d435_pattern():
    rig = get_rig("d415", (1280, 720))
    p = synthetic_pair(
        1280, 720, np.random.default_rng(2), plane=(0.0, 0.02, 50.0), scale=pattern_scale(rig)
    )
    d = raw_disparity(p["ir_l"], p["ir_r"], rig)
    m = np.zeros(d.shape, bool)
    m[8:-8, sgbm_params(rig)["band"] + 8 : -8] = True
    assert (d[m] > 0).mean() > 0.9 and np.abs(d - p["disp"])[m & (d > 0)].mean() < 0.3
    rig = get_rig("d435")
    p = synthetic_pair(
        640,
        360,
        np.random.default_rng(3),
        plane=(0.01, 0.0, 20.0),
        pattern="d435",
        scale=pattern_scale(rig),
    )
    d = raw_disparity(p["ir_l"], p["ir_r"], rig)
    m = np.zeros(d.shape, bool)
    m[8:-8, sgbm_params(rig)["band"] + 8 : -8] = True
    assert (d[m] > 0).mean() > 0.9 and np.abs(d - p["disp"])[m & (d > 0)].mean() < 0.3


def test_median_option_keeps_holes(pair, rig):
    d0 = raw_disparity(pair["ir_l"], pair["ir_r"], rig)
    d3 = raw_disparity(pair["ir_l"], pair["ir_r"], rig, SGBMConfig(median=3))
    assert ((d3 > 0) == (d0 > 0)).all()
    m = _interior(d0.shape, sgbm_params(rig)["band"]) & (d3 > 0)
    assert np.abs(d3 - pair["disp"])[m].mean() < 0.3


def test_left_band_narrower_than_the_search_range():
    """left_band pads the images: columns between the band and OpenCV's own band keep the
    matches their truncated search holds, and the rest is unchanged."""
    from hiss_gen.sensor import get_rig
    from hiss_gen.sensor.synthetic import synthetic_pair

    rig = get_rig("hiss")
    pair = synthetic_pair(640, 360, np.random.default_rng(0), plane=(0.0, 0.0, 30.0))
    full = raw_disparity(pair["ir_l"], pair["ir_r"], rig, SGBMConfig())
    p_full = sgbm_params(rig, SGBMConfig())
    narrow_cfg = SGBMConfig(left_band=64)
    assert sgbm_params(rig, narrow_cfg)["band"] == 64
    assert sgbm_params(rig, narrow_cfg)["pad"] == p_full["band"] - 64
    narrow = raw_disparity(pair["ir_l"], pair["ir_r"], rig, narrow_cfg)
    assert not (full[:, : p_full["band"]] > 0).any()
    assert not (narrow[:, :64] > 0).any()
    between = narrow[:, 70 : p_full["band"]]
    assert (between > 0).mean() > 0.9  # true disparity 30 px < column: still found
    ok = between > 0
    assert np.abs(between[ok] - 30.0).mean() < 0.5
    right = slice(p_full["band"] + 8, None)
    same = (full[:, right] > 0) & (narrow[:, right] > 0)
    assert (
        same.mean() > 0.95 and np.abs(full[:, right][same] - narrow[:, right][same]).mean() < 0.05
    )
