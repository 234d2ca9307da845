"""The IR camera's auto exposure and the room-light ratio set on the image: a rig gives the same
image statistics whatever the lamps and the surfaces, within the sensor's limits."""

import numpy as np
import pytest

from hiss_gen.render import get_renderer
from hiss_gen.render.post import auto_exposure_state, mix_ir, nominal_exposure
from hiss_gen.render.settings import RenderSettings
from hiss_gen.render.testscenes import diffuse, plane_scene
from hiss_gen.sensor import get_rig
from hiss_gen.sensor.ir_stats import dot_stats
from hiss_gen.spec import IRModel

AUTO = IRModel(
    exposure="auto",
    ae_setpoint=0.3,
    exposure_range=(0.01, 1.0),
    gain_range=(1.0, 4.0),
    ae_max_saturated=1.0,
)


def test_auto_exposure_meets_the_setpoint_within_its_limits():
    img = np.full((90, 160), 0.1, np.float32)
    # free: the metered mean goes to the setpoint
    st = auto_exposure_state(img, AUTO)
    assert st.scale * 0.1 == pytest.approx(0.3) and st.gain == 1.0
    # the nominal exposure 0.2 (units of exposure_range): x1.5 stays within the exposure limit
    st = auto_exposure_state(img, AUTO, nominal=0.2)
    assert st.scale == pytest.approx(3.0) and st.gain == 1.0
    # a dark frame: exposure at its limit (1.0 = 5 x 0.2), gain makes up the rest (x1.5 of 4)
    st = auto_exposure_state(img * 0.02 / 0.1, AUTO, nominal=0.2)  # needs x15
    assert st.gain == pytest.approx(3.0) and st.scale == pytest.approx(15.0)
    # too dark for both: exposure and gain at their limits, the frame stays dark
    st = auto_exposure_state(img * 0.001, AUTO, nominal=0.2)
    assert st.gain == 4.0 and st.scale == pytest.approx(20.0)
    # too bright for the shortest exposure: it stays bright
    st = auto_exposure_state(img * 1000, AUTO, nominal=0.2)  # needs x0.003: under the 0.01 limit
    assert st.scale == pytest.approx(0.01 / 0.2)
    # manual: the nominal exposure as it is
    assert tuple(auto_exposure_state(img, IRModel())) == (1.0, 1.0)


def test_highlight_guard_limits_clipping():
    img = np.full((100, 100), 0.1, np.float32)
    img[:10] = 2.0  # a bright window over 10 % of the frame, outside the metered region
    free = auto_exposure_state(img, AUTO)
    guarded = auto_exposure_state(img, AUTO.model_copy(update={"ae_max_saturated": 0.05}))
    assert np.mean(img * free.scale >= 1.0) == pytest.approx(0.10)
    assert np.mean(img * guarded.scale >= 1.0 - 1e-6) <= 0.10 and guarded.scale < free.scale
    assert nominal_exposure(2.0, 0.5) == pytest.approx(0.5)


def test_mix_ir_sets_the_room_light_ratio_on_the_image():
    rng = np.random.default_rng(0)
    dots = {k: rng.random((36, 64)).astype(np.float32) for k in ("ir_l", "ir_r")}
    room = {k: np.full((36, 64), 7.0, np.float32) for k in ("ir_l", "ir_r")}
    out = mix_ir(dots, room, 0.5)
    roi = (slice(7, 29), slice(13, 51))
    ambient = out["ir_l"][roi] - dots["ir_l"][roi]
    assert ambient.mean() == pytest.approx(0.5 * dots["ir_l"][roi].mean(), rel=1e-5)
    # both cameras get the same factor; no room light, or no ratio: as rendered
    assert np.allclose(out["ir_r"] - dots["ir_r"], ambient.mean())
    zero = {k: np.zeros((36, 64), np.float32) for k in ("ir_l", "ir_r")}
    assert np.array_equal(mix_ir(dots, zero, 0.5)["ir_l"], dots["ir_l"])
    assert np.array_equal(mix_ir(dots, room, None)["ir_l"], dots["ir_l"] + room["ir_l"])


def _render(model: IRModel, power: float = 1.0, albedo: float = 0.6, seed: int = 3):
    rig = get_rig("d415", resolution=(160, 90))
    rig = rig.model_copy(update={"ir_model": model})
    scene, view, _, _ = plane_scene(
        rig, distance=0.6, tilt=np.radians(20.0), material=diffuse(ir_albedo=albedo)
    )
    lights = tuple(
        light.model_copy(update={"power": light.power * power}) for light in scene.lights
    )
    scene = scene.model_copy(update={"lights": lights})
    st = RenderSettings(
        seed=seed,
        spp_ir=4,
        ir_sampler="multijitter",
        projector_power=(1.0, 1.0),
        light_position_jitter=0.0,
        light_power=(1.0, 1.0),
    )
    return get_renderer("mitsuba").render(scene, view, ["ir"], st, np.random.default_rng(seed))[
        "ir_l"
    ]


def test_same_background_under_lamps_of_half_and_twice_the_power():
    model = AUTO.model_copy(update={"ambient": (0.8, 0.8), "ae_max_saturated": 0.05})
    bg = {p: dot_stats(_render(model, power=p)).background for p in (0.5, 1.0, 2.0)}
    assert bg[0.5] == pytest.approx(bg[1.0], rel=0.1) and bg[2.0] == pytest.approx(bg[1.0], rel=0.1)


def test_auto_exposure_holds_the_image_where_a_fixed_exposure_does_not():
    auto = AUTO.model_copy(update={"ambient": (0.8, 0.8), "ae_max_saturated": 0.05})
    manual = auto.model_copy(update={"exposure": "manual"})
    a = {alb: _render(auto, albedo=alb) for alb in (0.25, 0.75)}
    m = {alb: _render(manual, albedo=alb) for alb in (0.25, 0.75)}
    # a fixed exposure follows the surface: three times the albedo, about three times the grey
    assert m[0.75].mean() / m[0.25].mean() > 2.5
    # the camera's AE meters both to its setpoint (0.3 of full scale over the central 60 %)
    for img in a.values():
        assert img[18:72, 32:128].mean() == pytest.approx(0.3 * 255, rel=0.05)
    st = {alb: dot_stats(img) for alb, img in a.items()}
    assert st[0.25].contrast == pytest.approx(st[0.75].contrast, rel=0.1)
