"""Per-frame lighting: sampling, colour temperature, IR calibration."""

import json
import math

import numpy as np

from hiss_gen.render import RenderSettings
from hiss_gen.render.lighting import (
    REFERENCE_IR_ALBEDO,
    blackbody_rgb,
    ir_calibration,
    light_irradiance,
    sample_lighting,
)
from hiss_gen.render.testscenes import ceiling_light, stereo_scene
from hiss_gen.sensor import rig_poses


def _scene(rig64, n_lights=4):
    scene, view = stereo_scene(rig64)
    lights = tuple(
        ceiling_light().model_copy(
            update={
                "name": f"l{i}",
                "pose": ceiling_light().pose.model_copy(update={"position": (i - 1.5, 0.5, 2.5)}),
            }
        )
        for i in range(n_lights)
    )
    return scene.model_copy(update={"lights": lights}), view


def test_sampling_is_seeded_and_in_range(rig64):
    scene, _ = _scene(rig64)
    st = RenderSettings()
    a = sample_lighting(scene, np.random.default_rng(5), st)
    b = sample_lighting(scene, np.random.default_rng(5), st)
    assert a == b
    assert json.loads(json.dumps(a.model_dump(mode="json")))["lights"][0]["light"]["name"] == "l0"
    draws = [sample_lighting(scene, np.random.default_rng(s), st) for s in range(40)]
    assert all(any(x.on for x in d.lights) for d in draws)
    assert len({tuple(x.on for x in d.lights) for d in draws}) > 1  # the number of lights varies
    half = np.array(scene.room.size[:2]) / 2
    for d in draws:
        lo, hi = scene.rig.ir_model.ambient  # the rig's sensor model, no override in st
        assert lo <= d.ir_ambient_ratio <= hi
        assert st.projector_power[0] * scene.rig.projector.power <= d.projector_power
        for x, orig in zip(d.lights, scene.lights):
            assert np.all(np.abs(x.light.pose.position[:2]) <= half)
            assert (
                abs(x.light.pose.position[0] - orig.pose.position[0])
                <= st.light_position_jitter + 1e-9
            )
            assert (
                st.light_power[0] - 1e-9 <= x.light.power / orig.power <= st.light_power[1] + 1e-9
            )
            assert (
                st.light_temperature_range[0]
                <= x.light.temperature
                <= st.light_temperature_range[1]
            )
    powers = {round(d.lights[0].light.power, 6) for d in draws}
    assert len(powers) == len(draws)


def test_scene_without_lights_gets_one(rig64):
    scene, _ = stereo_scene(rig64)
    scene = scene.model_copy(update={"lights": ()})
    d = sample_lighting(scene, np.random.default_rng(0), RenderSettings())
    assert len(d.lights) == 1 and d.lights[0].on and d.lights[0].light.kind == "area"


def test_blackbody_colours():
    for t in (2700, 4000, 6500, 9000):
        rgb = np.array(blackbody_rgb(t))
        assert abs(rgb @ [0.2126, 0.7152, 0.0722] - 1) < 1e-9 and rgb.min() >= 0
    warm, white, cool = map(
        np.array, (blackbody_rgb(2700), blackbody_rgb(6500), blackbody_rgb(9000))
    )
    assert warm[0] > 1.5 * warm[2]
    assert np.allclose(white, 1.0, atol=0.08)
    assert cool[2] > cool[0]


def test_ir_calibration_reproduces_ratio_and_exposure(rig64):
    scene, view = _scene(rig64)
    st = RenderSettings()
    lit = ir_calibration(scene, view, sample_lighting(scene, np.random.default_rng(2), st), st)
    proj = rig_poses(scene.rig, view.cam_to_world)["projector"][:3, 3]
    z = float(np.linalg.norm(np.array(view.target) - proj))
    assert math.isclose(lit.ir_target_distance, z)
    level = scene.rig.ir_model.dot_level
    assert math.isclose(
        lit.ir_exposure, level * z * z / (REFERENCE_IR_ALBEDO * scene.rig.projector.power)
    )
    e = sum(
        light_irradiance(x.light, np.array(view.target)) * x.light.ir_fraction
        for x in lit.lights
        if x.on
    )
    dot_irradiance = math.pi * lit.projector_power / z**2
    assert math.isclose(lit.ir_light_scale * e, lit.ir_ambient_ratio * dot_irradiance, rel_tol=1e-9)


def test_settings_override_the_rigs_ir_model(rig64):
    scene, view = _scene(rig64)
    rig = scene.rig.model_copy(
        update={
            "ir_model": scene.rig.ir_model.model_copy(
                update={"ambient": (0.7, 0.7), "dot_level": 0.2}
            )
        }
    )
    scene = scene.model_copy(update={"rig": rig})
    d = sample_lighting(scene, np.random.default_rng(1), RenderSettings())
    assert d.ir_ambient_ratio == 0.7  # from the rig
    d = sample_lighting(scene, np.random.default_rng(1), RenderSettings(ir_ambient=(0.2, 0.2)))
    assert d.ir_ambient_ratio == 0.2  # the override wins
    a = ir_calibration(scene, view, d, RenderSettings())
    b = ir_calibration(scene, view, d, RenderSettings(ir_dot_level=0.4))
    assert math.isclose(b.ir_exposure / a.ir_exposure, 2.0)


def test_light_irradiance_falls_off(rig64):
    light = ceiling_light(z=2.0)
    below = np.array(light.pose.position) - [0, 0, 1.0]
    assert math.isclose(light_irradiance(light, below), light.power / math.pi, rel_tol=1e-9)
    assert math.isclose(
        light_irradiance(light, below - [0, 0, 1.0]), light.power / math.pi / 4, rel_tol=1e-9
    )
    assert (
        light_irradiance(light, np.array(light.pose.position) + [0, 0, 1.0]) == 0.0
    )  # behind the panel
