"""The IR pass's room-light denoiser (``RenderSettings.ir_room_denoise``: ``smooth`` or OIDN on
the room light's component alone). It must take out the Monte Carlo noise of that component,
leave the projector's dots as rendered, keep the image's level and the albedo's texture."""

from __future__ import annotations

import numpy as np
import pytest

from hiss_gen.render import get_renderer
from hiss_gen.render.settings import RenderSettings
from hiss_gen.render.testscenes import plane_scene
from hiss_gen.sensor import get_rig

pytest.importorskip("pyoidn")


def _hp_rms(a: np.ndarray) -> float:
    """rms of (image - its sigma-2 Gaussian blur) over the central 60 %: the pixel-scale noise."""
    import cv2

    h, w = a.shape
    r = (a - cv2.GaussianBlur(a.astype(np.float32), (0, 0), 2))[
        h // 5 : 4 * h // 5, w // 5 : 4 * w // 5
    ]
    return float(np.sqrt(np.mean(r.astype(np.float64) ** 2)))


@pytest.fixture(scope="module")
def components():
    """(dots, room) of a flat wall at 160x90, 4 spp, with and without the denoiser (same seed)."""
    rig = get_rig("d415", resolution=(160, 90))
    scene, view, _, _ = plane_scene(rig, distance=0.6, tilt=0.0)
    r = get_renderer("mitsuba")
    out = {}
    for mode in ("none", "smooth", "oidn"):
        s = RenderSettings(seed=3, spp_ir=4, ir_room_denoise=mode)
        out[mode] = r.render_ir_components(scene, view, s, np.random.default_rng(3))
    return out


@pytest.mark.parametrize("mode", ["smooth", "oidn"])
def test_room_light_noise_is_taken_out(components, mode):
    noisy, clean = components["none"][1]["ir_l"], components[mode][1]["ir_l"]
    assert _hp_rms(clean) < 0.5 * _hp_rms(noisy), (_hp_rms(clean), _hp_rms(noisy))
    # the level stays: the ambient ratio is set on the means
    assert abs(clean.mean() / noisy.mean() - 1) < 0.03


@pytest.mark.parametrize("mode", ["smooth", "oidn"])
def test_dots_stay_as_rendered(components, mode):
    """The same samples: equal up to float rounding (the guides change the JIT kernel)."""
    for cam in ("ir_l", "ir_r"):
        np.testing.assert_allclose(
            components[mode][0][cam], components["none"][0][cam], rtol=1e-5, atol=1e-6
        )


def test_smooth_keeps_the_albedo_texture_and_unlit_pixels():
    from hiss_gen.render.post import smooth_room_light

    rng = np.random.default_rng(0)
    albedo = np.where(np.arange(640)[None, :] < 320, 0.2, 0.8) * np.ones(
        (48, 1)
    )  # a sharp edge (3 px sigma at 640)
    albedo[:4] = 0.0  # a black band (or missed rays): left alone
    light = 0.5 * (1 + 0.05 * rng.standard_normal((48, 640)))  # smooth light, MC noise on top
    room = albedo * light
    out = smooth_room_light(room, albedo)
    inner = out[4:]
    est = inner / albedo[4:]
    assert (
        abs(est.mean() - 0.5) < 0.002 and est.std() < 0.15 * light.std()
    )  # the noise gone on both sides ...
    assert (
        inner[:, 319].mean() < 0.3 * inner[:, 320].mean()
    )  # ... and the edge as sharp as the albedo's
    assert np.array_equal(out[:4], room[:4])


def test_render_job_resolves_auto_and_hashes_it():
    from hiss_gen.run.render import RenderJobConfig

    mitsuba, blender = RenderJobConfig(scenes=1), RenderJobConfig(scenes=1, renderer="blender")
    assert (mitsuba.room_denoiser(), blender.room_denoiser()) == ("smooth", "smooth")
    assert mitsuba.hashed_fields()["ir_room_denoise"] == "smooth"
    # frames of releases before the option keep their hash with --ir-room-denoise none
    assert (
        "ir_room_denoise" not in RenderJobConfig(scenes=1, ir_room_denoise="none").hashed_fields()
    )
    with pytest.raises(ValueError, match="Mitsuba only"):
        RenderJobConfig(scenes=1, renderer="blender", ir_room_denoise="oidn")
