"""Same seed -> same bytes; lighting shared by the passes of one frame; scalar fallback."""

import hashlib

import numpy as np
import pytest

from hiss_gen.render import RenderSettings
from hiss_gen.render.testscenes import glass_on_table_scene, stereo_scene


def _digest(out):
    return {
        k: hashlib.sha256(np.ascontiguousarray(v).tobytes()).hexdigest() for k, v in out.items()
    }


def test_same_seed_same_bytes(renderer, rig64):
    scene, view = glass_on_table_scene(rig64)
    st = RenderSettings(seed=11, spp_rgb=4, spp_ir=4, threads=2)
    a = renderer.render(scene, view, ["gt", "color", "ir"], st, np.random.default_rng(11))
    b = renderer.render(scene, view, ["gt", "color", "ir"], st, np.random.default_rng(11))
    assert set(a) == {"depth", "normal", "instance", "cls", "rgb_gt", "color", "ir_l", "ir_r"}
    assert _digest(a) == _digest(b)
    c = renderer.render(
        scene, view, ["ir"], st.model_copy(update={"seed": 12}), np.random.default_rng(12)
    )
    assert _digest(c)["ir_l"] != _digest(a)["ir_l"]  # a new frame seed: new lighting and noise


def test_threads_do_not_change_bytes(renderer, rig64):
    scene, view = stereo_scene(rig64)
    outs = [
        renderer.render(
            scene,
            view,
            ["color", "ir"],
            RenderSettings(seed=5, spp_rgb=4, spp_ir=4, threads=t),
            np.random.default_rng(5),
        )
        for t in (1, 2)
    ]
    assert _digest(outs[0]) == _digest(outs[1])


def test_lighting_is_an_input(renderer, rig64):
    """The lighting is drawn once per frame (from the frame seed, whatever the rng state) and
    passed to the renderer: passing it gives the bytes of the default, another lighting others."""
    from hiss_gen.render.lighting import frame_lighting

    scene, view = stereo_scene(rig64)
    st = RenderSettings(seed=21, spp_rgb=1, spp_ir=1, threads=2)
    first = frame_lighting(scene, view, st, np.random.default_rng(0))
    assert first == frame_lighting(scene, view, st, np.random.default_rng(99))
    assert first.ir_exposure > 0 and first.ir_light_scale > 0
    assert not hasattr(renderer, "last_lighting")
    a = renderer.render(scene, view, ["ir"], st, np.random.default_rng(3))
    b = renderer.render(scene, view, ["ir"], st, np.random.default_rng(3), first)
    assert _digest(a) == _digest(b)
    other = frame_lighting(
        scene, view, st.model_copy(update={"seed": 22}), np.random.default_rng(0)
    )
    assert other != first
    c = renderer.render(scene, view, ["ir"], st, np.random.default_rng(3), other)
    assert _digest(c)["ir_l"] != _digest(a)["ir_l"]


@pytest.mark.slow
def test_scene_loaded_once_any_view_order(rig64):
    """The passes are loaded once per scene and each view set by parameter updates: a view
    rendered after another one gives the bytes of a fresh renderer's (resume, any worker count),
    and the second view loads nothing."""
    from hiss_gen.render.mitsuba.backend import MitsubaRenderer
    from hiss_gen.run.scene_job import make_scene

    scene, _ = make_scene("kitchen", 3, rig64, 2)
    st = RenderSettings(seed=7, spp_rgb=2, spp_ir=2, threads=2)
    passes = ["gt", "color", "ir"]

    def frame(r, v):
        return _digest(
            r.render(
                scene,
                scene.views[v],
                passes,
                st.model_copy(update={"seed": 7 + v}),
                np.random.default_rng(v),
            )
        )

    warm = MitsubaRenderer()
    first = frame(warm, 0)
    loaded = {p: id(e[0]) for p, e in warm.loaded.scenes.items()}
    second = frame(warm, 1)
    assert {p: id(e[0]) for p, e in warm.loaded.scenes.items()} == loaded  # updated, not reloaded
    assert second != first
    assert frame(MitsubaRenderer(), 1) == second
    assert frame(warm, 0) == first

    # a light moved (a lighting passed in): the updated scene renders as a freshly loaded one
    from hiss_gen.render.lighting import frame_lighting
    from hiss_gen.spec import Pose

    lit = frame_lighting(scene, scene.views[1], st, np.random.default_rng(0))
    s0 = lit.lights[0]
    pose = Pose(
        position=tuple(np.add(s0.light.pose.position, (0.2, 0.1, 0.0))), quat=s0.light.pose.quat
    )
    moved = lit.model_copy(
        update={
            "lights": (s0.model_copy(update={"light": s0.light.model_copy(update={"pose": pose})}),)
            + lit.lights[1:]
        }
    )
    got = [
        _digest(r.render(scene, scene.views[1], passes, st, np.random.default_rng(1), moved))
        for r in (warm, MitsubaRenderer())
    ]
    assert got[0] == got[1] and got[0] != second

    # release() (a worker's end of scene) frees the loaded passes and Dr.Jit's caches; the
    # next render loads again and gives the same bytes
    warm.release()
    assert warm.loaded.scenes == {} and warm.loaded.key is None
    assert frame(warm, 1) == second


@pytest.mark.filterwarnings("ignore::hiss_gen.render.mitsuba.variant.RenderWarning")
def test_scalar_variant_renders_the_same_ground_truth(rig64):
    """The scalar fallback (no libLLVM >= 16) gives the same ground truth and valid IR images
    (with the plain path tracer)."""
    from hiss_gen.render.mitsuba.backend import MitsubaRenderer

    scene, view = stereo_scene(rig64)
    llvm = MitsubaRenderer().render(
        scene, view, ["gt"], RenderSettings(seed=1), np.random.default_rng(0)
    )
    r = MitsubaRenderer(variant="scalar_rgb")
    try:
        out = r.render(
            scene, view, ["gt", "ir"], RenderSettings(seed=1, spp_ir=1), np.random.default_rng(0)
        )
        assert r.variant == "scalar_rgb"
    finally:
        from hiss_gen.render.mitsuba.variant import ensure_variant

        ensure_variant(None)  # back to the automatic variant for the other tests
    assert np.abs(out["depth"] - llvm["depth"]).max() < 1e-5
    assert np.array_equal(out["instance"], llvm["instance"]) and np.array_equal(
        out["cls"], llvm["cls"]
    )
    assert out["ir_l"].dtype == np.uint8 and out["ir_l"].std() > 0


def test_loaded_scene_lamp_moved_restored_off_on_renders_as_a_fresh_load():
    """A loaded scene keeps its light's vertex buffers while the light stays put (so the
    acceleration structure is kept between views): after a move, a move back, switching the
    light off and on again, every frame has the bytes of a freshly loaded renderer's."""
    from hiss_gen.render.lighting import frame_lighting
    from hiss_gen.render.mitsuba.backend import MitsubaRenderer
    from hiss_gen.sensor import get_rig
    from hiss_gen.spec import Pose

    scene, view = glass_on_table_scene(get_rig("d415", resolution=(32, 18)))
    st = RenderSettings(seed=3, spp_rgb=2, spp_ir=2, threads=2)
    passes = ["gt", "color", "ir"]
    base = frame_lighting(scene, view, st, np.random.default_rng(0))

    def first_light(**update):
        return base.model_copy(
            update={"lights": (base.lights[0].model_copy(update=update),) + base.lights[1:]}
        )

    light = base.lights[0].light
    moved = first_light(
        light=light.model_copy(
            update={
                "pose": Pose(
                    position=tuple(np.add(light.pose.position, (0.2, 0.1, 0.0))),
                    quat=light.pose.quat,
                )
            }
        )
    )
    off = first_light(on=False)
    fresh = {}

    def frame(r, lighting):
        return _digest(r.render(scene, view, passes, st, np.random.default_rng(1), lighting))

    warm = MitsubaRenderer()
    for name, lit in (
        ("base", base),
        ("moved", moved),
        ("base", base),
        ("off", off),
        ("base", base),
        ("moved", moved),
        ("off", off),
        ("moved", moved),
    ):
        if name not in fresh:
            fresh[name] = frame(MitsubaRenderer(), lit)
        assert frame(warm, lit) == fresh[name], name
    assert len(set(map(str, fresh.values()))) == 3  # the three lightings render differently


def test_lamps_placed_once_per_scene(rig64):
    """The lamp position jitter is drawn from ``scene.seed``: every frame of a scene has its lamps
    at the same place (static light geometry: the loaded scene keeps its acceleration structure),
    another scene seed places them elsewhere; the other draws stay per frame."""
    from hiss_gen.render.lighting import sample_lighting

    scene, _ = glass_on_table_scene(rig64)
    st = RenderSettings()
    a, b = (sample_lighting(scene, np.random.default_rng(s), st) for s in (1, 2))
    assert [x.light.pose for x in a.lights] == [x.light.pose for x in b.lights]
    assert a.lights[0].light.pose != scene.lights[0].pose and a.projector_power != b.projector_power
    c = sample_lighting(scene.model_copy(update={"seed": 1}), np.random.default_rng(1), st)
    assert c.lights[0].light.pose != a.lights[0].light.pose
