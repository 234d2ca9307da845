"""Same seed -> same bytes; lighting shared by the passes of one frame; scalar fallback."""

import hashlib

import numpy as np
import pytest

from hiss_gen.render import RenderSettings
from hiss_gen.render.testscenes import glass_on_table_scene, stereo_scene


def _digest(out):
    return {k: hashlib.sha256(np.ascontiguousarray(v).tobytes()).hexdigest() for k, v in out.items()}


def test_same_seed_same_bytes(renderer, rig64):
    scene, view = glass_on_table_scene(rig64)
    st = RenderSettings(seed=11, spp_rgb=4, spp_ir=4, threads=2)
    a = renderer.render(scene, view, ["gt", "color", "ir"], st, np.random.default_rng(11))
    b = renderer.render(scene, view, ["gt", "color", "ir"], st, np.random.default_rng(11))
    assert set(a) == {"depth", "normal", "instance", "cls", "rgb", "color", "ir_l", "ir_r"}
    assert _digest(a) == _digest(b)
    c = renderer.render(scene, view, ["ir"], st.model_copy(update={"seed": 12}), np.random.default_rng(12))
    assert _digest(c)["ir_l"] != _digest(a)["ir_l"]  # a new frame seed: new lighting and noise


def test_threads_do_not_change_bytes(renderer, rig64):
    scene, view = stereo_scene(rig64)
    outs = [renderer.render(scene, view, ["color", "ir"], RenderSettings(seed=5, spp_rgb=4, spp_ir=4, threads=t),
                            np.random.default_rng(5)) for t in (1, 2)]
    assert _digest(outs[0]) == _digest(outs[1])


def test_lighting_shared_across_pass_calls(renderer, rig64):
    """The lead renders the passes of a frame in separate calls: with the frame seed set, they
    see the same lighting whatever the rng state."""
    scene, view = stereo_scene(rig64)
    st = RenderSettings(seed=21, spp_rgb=1, spp_ir=1, threads=2)
    rng = np.random.default_rng(0)
    renderer.render(scene, view, ["color"], st, rng)
    first = renderer.last_lighting
    renderer.render(scene, view, ["ir"], st, rng)
    assert renderer.last_lighting == first
    assert first.ir_exposure > 0 and first.ir_light_scale > 0
    renderer.render(scene, view, ["ir"], st.model_copy(update={"seed": 22}), rng)
    assert renderer.last_lighting != first


@pytest.mark.filterwarnings("ignore::hiss_gen.render.mitsuba.variant.RenderWarning")
def test_scalar_variant_renders_the_same_ground_truth(rig64):
    """The scalar fallback (no libLLVM >= 16) gives the same ground truth and valid IR images
    (with the plain path tracer)."""
    from hiss_gen.render.mitsuba.backend import MitsubaRenderer

    scene, view = stereo_scene(rig64)
    llvm = MitsubaRenderer().render(scene, view, ["gt"], RenderSettings(seed=1), np.random.default_rng(0))
    r = MitsubaRenderer(variant="scalar_rgb")
    try:
        out = r.render(scene, view, ["gt", "ir"], RenderSettings(seed=1, spp_ir=1), np.random.default_rng(0))
        assert r.variant == "scalar_rgb"
    finally:
        from hiss_gen.render.mitsuba.variant import ensure_variant

        ensure_variant(None)  # back to the automatic variant for the other tests
    assert np.abs(out["depth"] - llvm["depth"]).max() < 1e-5
    assert np.array_equal(out["instance"], llvm["instance"]) and np.array_equal(out["cls"], llvm["cls"])
    assert out["ir_l"].dtype == np.uint8 and out["ir_l"].std() > 0
