"""Projector patterns: loading, determinism of make_patterns.py, and the README's statistics."""

import importlib.util
import math

import numpy as np
import pytest

from hiss_gen import PATTERNS_DIR
from hiss_gen.errors import AssetError, ConfigError
from hiss_gen.sensor import PATTERN_FOV_DEG, PATTERN_NAMES, get_rig, load_pattern, pattern_scale


def _make_patterns():
    spec = importlib.util.spec_from_file_location(
        "make_patterns", PATTERNS_DIR / "make_patterns.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def mp():
    return _make_patterns()


def test_load_all_patterns():
    for name in PATTERN_NAMES:
        p = load_pattern(name)
        assert p.dtype == np.float32 and p.shape == (1000, 1600)
        assert p.min() == 0.0 and p.max() == 1.0
    a = load_pattern("d415")
    a[:] = 0  # a copy: the cache is not modified
    assert load_pattern("d415").max() == 1.0


def test_unknown_or_missing_pattern(tmp_path):
    with pytest.raises(ConfigError, match="did you mean 'd415'"):
        load_pattern("d41")
    with pytest.raises(AssetError, match="not found"):
        load_pattern(str(tmp_path / "none.png"))


def test_user_png_pattern(tmp_path):
    import cv2

    img = np.arange(12, dtype=np.uint8).reshape(3, 4) * 20
    cv2.imwrite(str(tmp_path / "p.png"), img)
    np.testing.assert_allclose(load_pattern(str(tmp_path / "p.png")), img / 255.0, rtol=1e-6)


def test_generator_reproduces_the_pngs(mp):
    for name, u8 in mp.build_all().items():
        ref = np.round(load_pattern(name) * 255).astype(np.uint8)
        assert np.array_equal(u8, ref), name


# The figures stated in projector_patterns/README.md.
README = {
    "d415": dict(
        per_1000px2=10.9,
        equiv_diameter_px=4.3,
        median_nn_px=7.2,
        fill_fraction=0.157,
        cam_density=50,
        cam_d=2.0,
    ),
    "d435": dict(
        per_1000px2=4.1,
        equiv_diameter_px=5.3,
        median_nn_px=11.4,
        fill_fraction=0.09,
        cam_density=23,
        cam_d=2.2,
    ),
}


# at the design FOV (the d415 and d435 presets widen it to their calibrated FOVs)
@pytest.mark.parametrize("name, rig", [("d415", "hiss"), ("d435", "d435")])
def test_statistics_match_readme(mp, name, rig):
    st = mp.dot_stats(np.round(load_pattern(name) * 255).astype(np.uint8))
    ref = README[name]
    for k in ("per_1000px2", "equiv_diameter_px", "median_nn_px", "fill_fraction"):
        assert st[k] == pytest.approx(ref[k], rel=0.05), k
    r = get_rig(rig)
    r = r.model_copy(
        update={
            "projector": r.projector.model_copy(update={"fov": math.radians(PATTERN_FOV_DEG[name])})
        }
    )
    s = pattern_scale(r)
    assert st["per_1000px2"] / s**2 == pytest.approx(ref["cam_density"], rel=0.05)
    assert st["equiv_diameter_px"] * s == pytest.approx(ref["cam_d"], rel=0.05)
    assert 1.9 <= st["equiv_diameter_px"] * s <= 3.0  # dots 2-3 px at 640x360, as on a D415


def test_d415_is_structured_not_uniform_random(mp):
    """Ring cells give a tight nearest-neighbour spacing (~3.7 camera px at 640x360 in the d415
    preset); uniform random dots of the same density would spread it widely."""
    from scipy.spatial import cKDTree

    xy, _, _ = mp.d415_dots()
    inside = (xy[:, 0] > 50) & (xy[:, 0] < 1550) & (xy[:, 1] > 50) & (xy[:, 1] < 950)
    nn = cKDTree(xy).query(xy[inside], k=2)[0][:, 1]
    med = np.median(nn)
    assert med * pattern_scale(get_rig("d415")) == pytest.approx(3.7, abs=0.4)  # real D415: 4.1 px
    assert np.mean(np.abs(nn / med - 1) < 0.2) > 0.8
    rng = np.random.default_rng(0)
    rnd = rng.uniform([0, 0], [1600, 1000], (len(xy), 2))
    nn_r = cKDTree(rnd).query(rnd, k=2)[0][:, 1]
    assert np.mean(np.abs(nn_r / np.median(nn_r) - 1) < 0.2) < 0.4
    # cells: the 55.4 px hexagonal lattice (rotated 2.5 deg) shows in the autocorrelation of
    # the dot image along all three lattice directions; half a period does not correlate
    img = load_pattern("d415").astype(np.float64) - load_pattern("d415").mean()
    f = np.fft.rfft2(img)
    ac = np.fft.irfft2(f * np.conj(f), s=img.shape)
    ac /= ac[0, 0]
    cell, rot = mp.D415["cell"], math.radians(mp.D415["lattice_deg"])
    for k in range(3):
        a = rot + k * math.pi / 3
        full = [int(round(cell * t)) for t in (math.sin(a), math.cos(a))]
        half = [int(round(cell / 2 * t)) for t in (math.sin(a), math.cos(a))]
        assert ac[full[0], full[1]] > 0.25 and ac[full[0], full[1]] > 10 * abs(ac[half[0], half[1]])
    assert math.isclose(get_rig("hiss").projector.fov, math.radians(80.0))


def _d415_preset_ir(name="d415", seed=0):
    """The pattern imaged at the d415 preset's scale on a fronto-parallel plane, no renderer:
    resampled by pattern_scale (area average), the central 640x360, the preset's lens blur,
    background 70 grey + dots, Gaussian noise 5 grey, uint8."""
    import cv2

    rig = get_rig("d415")
    pat = load_pattern(name)
    s = pattern_scale(rig, pat.shape[1])
    small = cv2.resize(
        pat, (round(pat.shape[1] * s), round(pat.shape[0] * s)), interpolation=cv2.INTER_AREA
    )
    h, w = rig.ir.height, rig.ir.width
    y0, x0 = (small.shape[0] - h) // 2, (small.shape[1] - w) // 2
    ir = cv2.GaussianBlur(small[y0 : y0 + h, x0 : x0 + w], (0, 0), rig.ir_model.blur_sigma)
    ir = 70.0 + 100.0 * ir + np.random.default_rng(seed).normal(0.0, 5.0, ir.shape)
    return np.clip(np.round(ir), 0, 255).astype(np.uint8)


def test_d415_spectral_ring_matches_the_real_sensor():
    """SENSORS.md's spectral ring of a real D415 IR image (0.178 cycles/px, sharpness 25 / 62,
    anisotropy 5.3 / 7.9): the d415 pattern at the d415 preset's scale shows the same lattice of
    ring cells (the uniform scatter it replaced: 0.233, 10.5, 2.8)."""
    from hiss_gen.sensor.ir_stats import REAL_FIGURES, ring_spectrum

    ir = _d415_preset_ir()
    assert ir.shape == (360, 640)
    ring = ring_spectrum(ir)
    assert ring["ring_freq"] == pytest.approx(REAL_FIGURES["d415"]["ring_freq"], rel=0.10), ring
    assert ring["ring_sharpness"] >= 15, ring
    assert ring["ring_anisotropy"] >= 4, ring
