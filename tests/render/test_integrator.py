"""The hiss_ir path tracer agrees with Mitsuba's own path tracer where both apply."""

import numpy as np
import pytest

from hiss_gen.render import RenderSettings
from hiss_gen.render.lighting import ir_calibration, sample_lighting
from hiss_gen.render.mitsuba.compile import compile_scene
from hiss_gen.render.testscenes import ncc, stereo_scene


def _render(mi, tree, integrator, spp=64):
    tree = dict(tree, integrator=integrator)
    return np.array(mi.render(mi.load_dict(tree), spp=spp, seed=3), dtype=np.float64)[..., :3]


@pytest.mark.parametrize("bounces", [1, 3])
def test_matches_mitsuba_path_on_diffuse_scene(rig64, bounces):
    """hiss_ir with ``max_diffuse = k`` equals ``path`` with ``max_depth = k + 1`` in a purely
    diffuse scene (same estimator up to MIS and noise), so its lighting is unbiased."""
    from hiss_gen.render.mitsuba import load_mitsuba

    mi = load_mitsuba()
    scene, view = stereo_scene(rig64)
    st = RenderSettings(seed=4)
    lit = ir_calibration(scene, view, sample_lighting(scene, np.random.default_rng(4), st), st)
    tree = compile_scene(scene, view, "color", st, lit)
    ours = _render(mi, tree, {"type": "hiss_ir", "max_diffuse": bounces})
    ref = _render(mi, tree, {"type": "path", "max_depth": bounces + 1})
    assert abs(ours.mean() / ref.mean() - 1) < 0.02

    def blur(x):
        return x.reshape(9, 4, 16, 4, 3).mean(axis=(1, 3))  # 4x4 blocks average the noise

    assert ncc(blur(ours), blur(ref)) > 0.97
    if bounces > 1:  # and the extra bounces matter in this scene, so the check has teeth
        direct = _render(mi, tree, {"type": "path", "max_depth": 2})
        assert ours.mean() > 1.02 * direct.mean()
