"""The Blender backend's IR room-light smoothing (``ir_room_denoise: smooth``, as Mitsuba's):
the room light's Monte Carlo noise taken out, the projector's dots as rendered."""

import numpy as np
import pytest

from hiss_gen.render.settings import RenderSettings
from hiss_gen.render.testscenes import plane_scene
from hiss_gen.sensor import get_rig

pytestmark = pytest.mark.blender


def _hp_rms(a):
    import cv2

    h, w = a.shape
    r = (a - cv2.GaussianBlur(a.astype(np.float32), (0, 0), 2))[
        h // 5 : 4 * h // 5, w // 5 : 4 * w // 5
    ]
    return float(np.sqrt(np.mean(r.astype(np.float64) ** 2)))


def test_room_light_smoothed_dots_kept(blender):
    rig = get_rig("d415", resolution=(160, 90))
    scene, view, _, _ = plane_scene(rig, distance=0.6, tilt=0.0)
    out = {
        m: blender.render_ir_components(
            scene,
            view,
            RenderSettings(seed=3, spp_ir=4, ir_room_denoise=m),
            np.random.default_rng(3),
        )
        for m in ("none", "smooth")
    }
    noisy, clean = out["none"][1]["ir_l"], out["smooth"][1]["ir_l"]
    assert _hp_rms(clean) < 0.5 * _hp_rms(noisy), (_hp_rms(clean), _hp_rms(noisy))
    assert abs(clean.mean() / noisy.mean() - 1) < 0.03
    np.testing.assert_allclose(
        out["smooth"][0]["ir_l"], out["none"][0]["ir_l"], rtol=1e-5, atol=1e-6
    )
    with pytest.raises(Exception, match="smooth or none"):
        blender.render_ir_components(
            scene,
            view,
            RenderSettings(seed=3, spp_ir=4, ir_room_denoise="oidn"),
            np.random.default_rng(3),
        )
