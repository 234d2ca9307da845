"""Captures of a hidden sensor, rendered and written in the D3RoMa authors' real-capture layout."""

from __future__ import annotations

import math

import numpy as np
import pytest

#: The hidden sensor the calibration must recover (issue 11): band 64, uniqueness 15, pattern
#: scale 0.8 of the d415 preset's, ambient 0.3.
HIDDEN = {"left_band": 64, "uniqueness_ratio": 15, "pattern_scale": 0.8, "ambient": 0.3}


def hidden_rig():
    from hiss_gen.sensor import get_rig

    rig = get_rig("d415", resolution=(480, 270))
    fov = 2 * math.atan(HIDDEN["pattern_scale"] * math.tan(rig.projector.fov / 2))
    return rig.model_copy(
        update={
            "projector": rig.projector.model_copy(update={"fov": fov}),
            "ir_model": rig.ir_model.model_copy(
                update={"ambient": (HIDDEN["ambient"],) * 2, "blur_sigma": 0.0}
            ),
            "matcher": rig.matcher.model_copy(
                update={
                    "left_band": HIDDEN["left_band"],
                    "uniqueness_ratio": HIDDEN["uniqueness_ratio"],
                }
            ),
        }
    )


@pytest.fixture(scope="session")
def hidden():
    """The hidden sensor's values (:data:`HIDDEN`)."""
    return dict(HIDDEN)


@pytest.fixture(scope="session")
def hidden_captures(tmp_path_factory):
    """A folder of 3 captures (480x270) of glass on a table seen by :func:`hidden_rig`: IR pair
    rendered with Mitsuba, the "sensor's depth" from the hidden matcher, intrinsics.json."""
    from hiss_gen.format.capture import write_capture
    from hiss_gen.format.realsense import StereoIntrinsics
    from hiss_gen.render import get_renderer
    from hiss_gen.render.settings import RenderSettings
    from hiss_gen.render.testscenes import glass_on_table_scene, glass_sphere_on_table_scene
    from hiss_gen.sensor import raw_depth

    rig = hidden_rig()
    folder = tmp_path_factory.mktemp("captures")
    r = get_renderer("mitsuba")
    k = rig.ir
    intr = StereoIntrinsics(
        width=k.width, height=k.height, fx=k.fx, fy=k.fy, cx=k.cx, cy=k.cy, baseline=rig.baseline
    )
    scenes = [
        glass_on_table_scene(rig, camera_distance=0.45),
        glass_on_table_scene(rig, camera_distance=0.6),
        glass_sphere_on_table_scene(rig),
    ]
    for i, (scene, view) in enumerate(scenes):
        o = r.render(
            scene, view, ["ir"], RenderSettings(seed=10 + i, spp_ir=8), np.random.default_rng(i)
        )
        _, z = raw_depth(o["ir_l"], o["ir_r"], rig)
        write_capture(folder, f"{i:04d}", o["ir_l"], o["ir_r"], z, intr)
    return folder
