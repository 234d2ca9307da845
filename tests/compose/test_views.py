"""sample_views: rig poses that look at supports with visible objects, deterministically."""

import math

import numpy as np
import pytest

from hiss_gen.compose import compose, look_at, sample_views
from hiss_gen.compose.geometry import scene_mesh
from hiss_gen.compose.raycast import first_hits
from hiss_gen.errors import HissError
from hiss_gen.sensor.cameras import get_rig


@pytest.fixture(scope="module")
def scene():
    s = compose("kitchen", np.random.default_rng(4), get_rig("d415"), 4)
    return sample_views(s, np.random.default_rng(0), 4)


def test_views_geometry(scene):
    assert [v.index for v in scene.views] == [0, 1, 2, 3]
    K = scene.rig.ir.matrix()
    sx, sy, sz = scene.room.size
    with_objects = {o.support for o in scene.objects}
    for v in scene.views:
        m = np.array(v.cam_to_world)
        r, eye, target = m[:3, :3], m[:3, 3], np.array(v.target)
        np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-9)
        assert np.linalg.det(r) == pytest.approx(1.0)
        p = r.T @ (target - eye)
        u, w = K[0, 0] * p[0] / p[2] + K[0, 2], K[1, 1] * p[1] / p[2] + K[1, 2]
        assert p[2] > 0 and abs(u - K[0, 2]) < 0.5 and abs(w - K[1, 2]) < 0.5
        d = np.linalg.norm(target - eye)
        assert 0.4 <= d <= 1.5
        el = math.degrees(math.asin((eye[2] - target[2]) / d))
        assert 25 <= el <= 85
        rel = look_at(eye, target, 0.0)[:3, :3].T @ r
        roll = math.degrees(math.atan2(rel[1, 0], rel[0, 0]))
        assert -5 <= roll <= 5
        assert abs(eye[0]) < sx / 2 and abs(eye[1]) < sy / 2 and 0 < eye[2] < sz
        assert v.support in with_objects
        s = {x.name: x for x in scene.supports}[v.support]
        assert target[2] == pytest.approx(s.center[2])


def test_an_object_on_the_target_support_is_visible(scene):
    mesh, owner = scene_mesh(scene)
    K = scene.rig.ir.scaled(64, 36).matrix()
    uu, vv = np.meshgrid(np.arange(64.0), np.arange(36.0))
    for v in scene.views:
        ids = {o.id for o in scene.objects if o.support == v.support}
        depth, face = first_hits(mesh.triangles, np.array(v.cam_to_world), K, uu.ravel(),
                                 vv.ravel())
        seen = set(owner[face[face >= 0]].tolist())
        assert ids & seen, v
        # Nothing is closer than the sensor's minimum range over most of the image.
        assert np.mean(depth < 0.15) <= 0.05


def test_views_deterministic(scene):
    base = scene.model_copy(update={"views": ()})
    a = sample_views(base, np.random.default_rng(0), 4)
    assert a.views == scene.views
    b = sample_views(base, np.random.default_rng(1), 4)
    assert b.views != scene.views


def test_no_objects_is_an_error(scene):
    empty = scene.model_copy(update={"objects": (), "views": ()})
    with pytest.raises(HissError, match="no objects"):
        sample_views(empty, np.random.default_rng(0), 1)


def test_impossible_ranges_report_reasons(scene):
    base = scene.model_copy(update={"views": ()})
    with pytest.raises(HissError, match="outside room"):
        sample_views(base, np.random.default_rng(0), 1, distance=(8.0, 9.0), max_tries=5)
