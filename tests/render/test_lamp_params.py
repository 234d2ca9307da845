"""Room lights of every kind (area, point, spot, daylight), on and off, set from view to view on
a tree loaded once per scene (``view_params`` applied through ``LoadedScenes``, as the renderer
does).

Regression: two lamps that were off in the view a tree was loaded for had equal IR intensities
(``uniform 0``); Mitsuba's ``load_dict`` merges equal nodes, so both lamps shared one spectrum,
``mi.traverse`` listed it under the first lamp only and the update of the second raised
``KeyError: 'light_02_lamp1.intensity.value'`` (a bedroom scene failed on every attempt)."""

import itertools

import numpy as np
import pytest

from hiss_gen.render import RenderSettings
from hiss_gen.render.lighting import ir_calibration, sample_lighting
from hiss_gen.render.testscenes import hand_scene, camera_view, look_at_cv, plane_scene, pose, rot_x
from hiss_gen.spec import Light, Pose

PASSES = ("gt", "gt_rgb", "color", "ir")


@pytest.fixture(scope="module")
def mi():
    from hiss_gen.render.mitsuba.loader import load_mitsuba

    return load_mitsuba(None)  # the variant set, the hiss integrators registered


def _lights():
    """Two of each kind, the lamps at the bedroom's heights; the second of each pair has the
    first's power, so that off *and* on they start out equal."""
    down = rot_x(np.pi)  # a spot's pose faces -z (down), as an area panel's
    return (
        Light(
            name="ceiling0",
            kind="area",
            pose=Pose(position=(-0.4, -0.2, 2.59)),
            size=(0.37, 0.43),
            power=50.0,
        ),
        Light(
            name="ceiling1",
            kind="area",
            pose=Pose(position=(0.5, 0.3, 2.59)),
            size=(0.37, 0.43),
            power=50.0,
        ),
        Light(name="lamp0", kind="point", pose=Pose(position=(-1.3, 1.76, 1.69)), power=18.0),
        Light(name="lamp1", kind="point", pose=Pose(position=(1.3, 1.76, 1.59)), power=18.0),
        Light(name="spot0", kind="spot", pose=pose((0.2, -1.0, 2.4), down), power=30.0),
        Light(name="spot1", kind="spot", pose=pose((-0.2, -1.0, 2.4), down), power=30.0),
    )


def _room(rig, lights, windows=1):
    scene, view, _, _ = plane_scene(rig)
    scene = hand_scene(rig, shapes=scene.room.shell, lights=lights)
    return scene.model_copy(
        update={"room": scene.room.model_copy(update={"windows": windows})}
    ), view


def _lighting(scene, view, st, on, seed=1, ir_light_scale=None):
    """A frame's lighting with the lights' on/off flags ``on`` (the powers drawn with ``seed``,
    then each light's power set to the scene's, so that pairs stay equal)."""
    lit = sample_lighting(scene, np.random.default_rng(seed), st)
    states = tuple(
        s.model_copy(
            update={"on": bool(o), "light": s.light.model_copy(update={"power": src.power})}
        )
        for s, o, src in zip(lit.lights, on, scene.lights)
    )
    lit = ir_calibration(scene, view, lit.model_copy(update={"lights": states}), st)
    if ir_light_scale is not None:  # an IR ambient of 0: every room light is 0 in the IR pass
        lit = lit.model_copy(update={"ir_light_scale": ir_light_scale})
    return lit


def _read(params, key, kind):
    v = params[key]
    if kind == "transform":
        return np.array(v.matrix, dtype=np.float64).reshape(4, 4)
    return np.array(v, dtype=np.float64).ravel()


def _check(mi, params, values):
    """Every parameter ``view_params`` names exists in the loaded scene and holds its value."""
    for key, (kind, value) in values.items():
        assert key in params, f"{key} is not a parameter of the loaded scene"
        want = np.asarray(value, dtype=np.float64)
        got = _read(params, key, kind)
        want = (
            want.reshape(got.shape) if want.size == got.size else np.broadcast_to(want, got.shape)
        )
        assert np.allclose(got, want, rtol=1e-5, atol=1e-7), f"{key}: {got} != {want}"


def _frames(scene, view, st):
    n = len(scene.lights)
    yield _lighting(
        scene, view, st, [1] + [0] * (n - 1)
    )  # every lamp and spot off (the failing view)
    yield _lighting(scene, view, st, [1] * n, seed=2)  # every light on, pairs equal
    yield _lighting(scene, view, st, [0, 0] + [1] * (n - 2), seed=3)  # the panels off
    yield _lighting(scene, view, st, [0, 1, 1, 0, 0, 1], seed=4)  # one of each pair on
    yield _lighting(
        scene, view, st, [1] * n, seed=5, ir_light_scale=0.0
    )  # IR: every light 0, sky 0


@pytest.mark.parametrize("pass_name", PASSES)
@pytest.mark.slow
def test_every_light_updates_between_views(mi, rig64, pass_name):
    """Loaded for each frame in turn, then set to every other frame: each light's own values."""
    from hiss_gen.render.mitsuba.backend import LoadedScenes, make_opaque
    from hiss_gen.render.mitsuba.compile import compile_scene, structure_key, view_params

    st = RenderSettings(variant=mi.variant())
    scene, view = _room(rig64, _lights())
    frames = list(_frames(scene, view, st))
    for first in range(len(frames)):
        loaded = LoadedScenes()

        def build(lit=frames[first]):
            s = mi.load_dict(compile_scene(scene, view, pass_name, st, lit))
            make_opaque(mi, s)
            return s

        for i in [first] + [j for j in range(len(frames)) if j != first] + [first]:
            values = view_params(scene, view, pass_name, st, frames[i])
            s = loaded.get(mi, structure_key(scene, st, frames[i]), pass_name, build, values)
            _check(mi, mi.traverse(s), values)
        loaded.clear()


def test_each_light_owns_its_parameters(mi, rig64):
    """Two lights loaded with equal values are two objects: setting one leaves the other."""
    from hiss_gen.render.mitsuba.compile import compile_scene

    st = RenderSettings(variant=mi.variant())
    scene, view = _room(rig64, _lights())
    for pass_name, lit in itertools.product(("color", "ir"), list(_frames(scene, view, st))[:2]):
        s = mi.load_dict(compile_scene(scene, view, pass_name, st, lit))
        params = mi.traverse(s)
        emitters = [k for k in params.keys() if k.endswith(("intensity.value", "radiance.value"))]
        assert len(emitters) == len(scene.lights) + 1, emitters  # + the daylight
        for k in emitters:
            old = {j: _read(params, j, "spectrum").copy() for j in emitters}
            params[k] = type(params[k])(123.0)
            params.update()
            for j in emitters:
                assert np.allclose(_read(params, j, "spectrum"), 123.0 if j == k else old[j]), (
                    pass_name,
                    k,
                    j,
                )
            params[k] = type(params[k])(*[float(x) for x in old[k]])
            params.update()


def test_failing_bedroom_lights_render_across_views(rig64, renderer):
    """The lights of the failing bedroom (a ceiling panel and two point lamps, both lamps off in
    the first view, then on, then the panel off) in three views, at 64x36, every pass; each view
    as a fresh renderer renders it alone (the tree loaded for the first view is updated, not
    rebuilt, and nothing of the earlier views is left in it)."""
    from hiss_gen.render import get_renderer

    st = RenderSettings(seed=3, spp_rgb=1, spp_ir=1, threads=2, denoise="none")
    lights = tuple(lt for lt in _lights() if lt.name in ("ceiling0", "lamp0", "lamp1"))
    scene, view = _room(rig64, lights)
    eyes = ([0.0, 0.0, 1.0], [0.3, 0.1, 1.1], [-0.25, 0.05, 0.9])
    views = []
    for i, eye in enumerate(eyes):
        target = np.array(view.target)
        v = camera_view(look_at_cv(np.array(eye), target), target)
        views.append(v.model_copy(update={"index": i}))
    scene = scene.model_copy(update={"views": tuple(views)})
    ons = ([1, 0, 0], [1, 1, 1], [0, 1, 1])
    frames = [_lighting(scene, v, st, on, seed=10 + i) for i, (v, on) in enumerate(zip(views, ons))]
    passes = ("gt", "color", "ir")
    renderer.release()
    seq = [
        renderer.render(scene, v, passes, st, np.random.default_rng(7 + i), lit)
        for i, (v, lit) in enumerate(zip(views, frames))
    ]
    renderer.release()
    for i in (2, 1):  # alone, in a renderer that never saw the other views
        fresh = get_renderer("mitsuba")
        alone = fresh.render(scene, views[i], passes, st, np.random.default_rng(7 + i), frames[i])
        fresh.release()
        assert alone.keys() == seq[i].keys()
        for k in alone:
            assert np.array_equal(alone[k], seq[i][k]), (i, k)
    # the lamps switched on between views: the second view is brighter in the colour pass
    assert seq[1]["color"].mean() > seq[0]["color"].mean()
