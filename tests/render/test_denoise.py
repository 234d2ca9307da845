"""Colour denoising (issue 12): OIDN on the linear colour with albedo + normal guides, closer to
a high-spp reference than the noisy render; deterministic; never touches the IR images."""

import numpy as np
import pytest

from hiss_gen.render import RenderSettings
from hiss_gen.render.testscenes import stereo_scene

pytest.importorskip("pyoidn")


def _mse(a, b):
    return float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))


@pytest.fixture(scope="module")
def colour(renderer, rig64):
    """Noisy 4-spp, denoised 4-spp and a 256-spp reference colour image of one view, at one
    fixed exposure (the reference's, returned last), so that only the noise differs."""
    scene, view = stereo_scene(rig64)
    base = RenderSettings(seed=7, threads=2, denoise="none")
    ref = renderer.render(
        scene, view, ["color"], base.model_copy(update={"spp_rgb": 256}), np.random.default_rng(7)
    )["color"]
    exposure = renderer.last_color_exposure
    st = base.model_copy(update={"spp_rgb": 4, "color_exposure": exposure})
    noisy = renderer.render(scene, view, ["color"], st, np.random.default_rng(7))["color"]
    den = [
        renderer.render(
            scene,
            view,
            ["color"],
            st.model_copy(update={"denoise": "oidn"}),
            np.random.default_rng(7),
        )["color"]
        for _ in range(2)
    ]
    return ref, noisy, den, exposure


def test_denoised_differs_and_is_closer_to_the_reference(colour):
    ref, noisy, (den, _), _ = colour
    assert den.shape == noisy.shape == ref.shape and den.dtype == np.uint8
    assert not np.array_equal(den, noisy)
    # the ratio depends on where the light sits: 0.50 to 0.74 over frame seeds 7-10 when lights
    # moved per frame; 0.70 with this scene's placement (lights now move per scene)
    assert _mse(den, ref) < 0.8 * _mse(noisy, ref), (_mse(den, ref), _mse(noisy, ref))


def test_denoise_is_deterministic(colour):
    _, _, (a, b), _ = colour
    assert np.array_equal(a, b)


def test_ir_and_ground_truth_bit_identical_with_and_without_denoise(renderer, rig64):
    scene, view = stereo_scene(rig64)
    outs = {
        d: renderer.render(
            scene,
            view,
            ["gt", "color", "ir"],
            RenderSettings(seed=5, spp_rgb=2, spp_ir=4, threads=2, denoise=d),
            np.random.default_rng(5),
        )
        for d in ("none", "oidn")
    }
    for k in ("ir_l", "ir_r", "depth", "normal", "instance", "cls", "rgb_gt"):
        assert np.array_equal(outs["none"][k], outs["oidn"][k]), k
    assert not np.array_equal(outs["none"]["color"], outs["oidn"]["color"])


def test_denoise_setting_is_validated():
    from pydantic import ValidationError

    assert RenderSettings().denoise == "oidn"
    with pytest.raises(ValidationError, match="did you mean 'oidn'"):
        RenderSettings(denoise="oidm")
    with pytest.raises(ValidationError):
        RenderSettings(denoise=float("nan"))


def test_oidn_same_bytes_for_any_thread_count():
    from hiss_gen.render.denoise import oidn_denoise

    r = np.random.default_rng(0)
    c = np.abs(0.5 + 0.3 * r.standard_normal((36, 64, 3)))
    a = np.full_like(c, 0.5)
    n = np.zeros_like(c)
    n[..., 2] = 1.0
    outs = [oidn_denoise(c, a, n, threads=t) for t in (1, 2, None, 1)]
    assert all(np.array_equal(outs[0], o) for o in outs[1:])
    assert outs[0].std() < 0.5 * c.std()  # it denoised


def test_denoise_quality_fast_is_a_different_network_and_both_denoise(colour, renderer, rig64):
    """``denoise_quality``: "fast" (the default) runs a smaller network than "high": the images
    differ, both are closer to the 256-spp reference than the noisy one; unknown names refused."""
    from pydantic import ValidationError

    ref, noisy, _, exposure = colour
    scene, view = stereo_scene(rig64)
    st = RenderSettings(seed=7, threads=2, spp_rgb=4, color_exposure=exposure)
    assert st.denoise_quality == "fast"
    imgs = {
        q: renderer.render(
            scene,
            view,
            ["color"],
            st.model_copy(update={"denoise_quality": q}),
            np.random.default_rng(7),
        )["color"]
        for q in ("fast", "high")
    }
    assert not np.array_equal(imgs["fast"], imgs["high"])
    for q, img in imgs.items():
        assert _mse(img, ref) < 0.8 * _mse(noisy, ref), (q, _mse(img, ref), _mse(noisy, ref))
    with pytest.raises(ValidationError, match="allowed: fast, balanced, high"):
        RenderSettings(denoise_quality="ultra")
