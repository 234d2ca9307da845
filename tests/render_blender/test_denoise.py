"""Cycles' built-in OIDN on the colour pass (issue 12): closer to a high-spp reference than the
noisy render, deterministic, and the IR pair bit-identical with and without it."""

import numpy as np

from hiss_gen.render import RenderSettings
from hiss_gen.render.testscenes import stereo_scene


def _mse(a, b):
    return float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))


def test_cycles_denoised_colour_closer_to_reference_and_ir_untouched(blender, rig64):
    scene, view = stereo_scene(rig64)
    base = RenderSettings(seed=7, spp_ir=4, threads=2, denoise="none")
    ref = blender.render(
        scene, view, ["color"], base.model_copy(update={"spp_rgb": 256}), np.random.default_rng(7)
    )["color"]
    st = base.model_copy(update={"spp_rgb": 4, "color_exposure": blender.last_color_exposure})
    noisy = blender.render(scene, view, ["color", "ir"], st, np.random.default_rng(7))
    den = [
        blender.render(
            scene,
            view,
            ["color", "ir"],
            st.model_copy(update={"denoise": "oidn"}),
            np.random.default_rng(7),
        )
        for _ in range(2)
    ]
    assert not np.array_equal(den[0]["color"], noisy["color"])
    assert _mse(den[0]["color"], ref) < 0.7 * _mse(noisy["color"], ref)
    assert np.array_equal(den[0]["color"], den[1]["color"])  # deterministic
    for k in ("ir_l", "ir_r"):
        assert np.array_equal(den[0][k], noisy[k]), k
