"""The image figures of SENSORS.md (spectral ring, falloff, saturation, noise) on images of
known structure, and dot statistics of images without dots (no crash, a reason)."""

import math

import numpy as np
import pytest

from hiss_gen.render.post import vignetting_map
from hiss_gen.sensor import get_rig
from hiss_gen.sensor.ir_stats import (
    compare,
    dot_stats,
    falloff,
    image_figures,
    pool,
    radius_map,
    ring_spectrum,
)


def lattice(
    freq: float, shape=(360, 640), angles=(0.0, 60.0, 120.0), bg=60.0, amp=90.0, noise=3.0, seed=0
):
    """A hexagonal lattice of bright spots at spatial frequency ``freq`` cycles/px on a flat
    background, Gaussian noise, uint8."""
    h, w = shape
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    s = sum(
        np.cos(2 * np.pi * freq * (x * math.cos(math.radians(a)) + y * math.sin(math.radians(a))))
        for a in angles
    )
    img = bg + amp * (s > 1.5) + np.random.default_rng(seed).normal(0, noise, shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def test_ring_spectrum_finds_a_lattice_and_its_directions():
    r = ring_spectrum(lattice(0.178))
    assert r["ring_freq"] == pytest.approx(0.178, abs=0.006)  # one bin is 0.005 cycles/px
    assert r["ring_sharpness"] > 50
    assert r["ring_anisotropy"] > 6  # three directions of 36 sectors
    # uniform random dots: no ring, no preferred direction
    rng = np.random.default_rng(1)
    scatter = np.clip(
        60 + 90 * (rng.random((360, 640)) < 0.1) + rng.normal(0, 3, (360, 640)), 0, 255
    ).astype(np.uint8)
    s = ring_spectrum(scatter)
    assert s["ring_sharpness"] < r["ring_sharpness"] / 10
    assert s["ring_anisotropy"] < 2


def test_falloff_of_a_cos4_vignetted_flat_image():
    rig = get_rig("d415")
    vig = vignetting_map(rig.ir, 4.0)
    img = np.clip(np.rint(200 * vig), 0, 255).astype(np.uint8)
    f = falloff(img)
    # the outer ring (beyond 0.8 of the half-diagonal) sees rays 33-40 deg off axis at fx 444
    r = radius_map(img.shape)
    expect = float(np.mean(200 * vig[r > 0.8]) / np.mean(200 * vig[r < 0.2]))
    assert f == pytest.approx(expect, rel=0.01)
    assert 0.35 < f < 0.5  # the real D415's 0.41 is the natural cos^4 law of its lens
    assert falloff(np.full((90, 160), 100, np.uint8)) == pytest.approx(1.0)


def test_saturation_and_noise_figures():
    img = lattice(0.178, noise=5.0)
    img[:36, :64] = 255  # 1 % of the image clipped
    fig = image_figures(img)
    assert fig["saturation"] == pytest.approx(float(np.mean(img == 255)))
    assert 0.01 <= fig["saturation"] < 0.012
    # noise: rms of the top-hat (image - sigma-4 blur) away from the dots: on a flat, dotless
    # image a little under the added noise (its own peaks count as dots and are left out); dots
    # raise the blur over the gaps between them, which counts too
    flat = np.clip(
        np.rint(80 + np.random.default_rng(3).normal(0, 5.0, (360, 640))), 0, 255
    ).astype(np.uint8)
    assert 0.7 * 5.0 < dot_stats(flat).noise < 5.0
    assert (
        dot_stats(lattice(0.15, noise=5.0, amp=120.0)).noise
        > dot_stats(lattice(0.15, noise=5.0, amp=30.0)).noise
    )


@pytest.mark.parametrize(
    "value, why", [(255, "saturated"), (0, "black"), (80, "no dot stands out")]
)
def test_images_without_dots_report_zero_and_why(value, why):
    img = np.full((120, 200), value, np.uint8)
    st = dot_stats(img)
    assert st.n_dots == 0 and st.density == 0.0
    assert math.isnan(st.area) and math.isnan(st.spacing)
    assert why in st.why_empty
    p = pool([st, dot_stats(lattice(0.178, shape=(120, 200)))])
    assert p.n_dots > 0  # pooling with a normal image works
    # a figure the simulation cannot measure is not "within"
    c = compare(st.figures(), {"density": 28.9, "area": 3.0})
    assert c["area"]["within"] is False and c["density"]["within"] is False
