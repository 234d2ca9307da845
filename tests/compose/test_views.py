"""sample_views: rig poses that look at supports with visible objects, deterministically, from
the camera distribution of a profile (spec.views); the distribution model itself."""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from hiss_gen.compose import compose, look_at, sample_views
from hiss_gen.compose.geometry import scene_mesh
from hiss_gen.compose.raycast import first_hits
from hiss_gen.errors import ConfigError, HissError
from hiss_gen.sensor.cameras import get_rig
from hiss_gen.spec import (
    VIEW_PROFILES,
    ViewDistribution,
    ViewOverrides,
    resolve_views,
    view_profile,
)


def _angles(scene, v):
    """(distance, elevation deg, roll deg, target) of view ``v``."""
    m = np.array(v.cam_to_world)
    r, eye, target = m[:3, :3], m[:3, 3], np.array(v.target)
    d = np.linalg.norm(target - eye)
    el = math.degrees(math.asin(min(1.0, (eye[2] - target[2]) / d)))
    az = math.atan2(eye[1] - target[1], eye[0] - target[0])
    rel = look_at(eye, target, 0.0, azimuth=az)[:3, :3].T @ r
    roll = math.degrees(math.atan2(rel[1, 0], rel[0, 0]))
    return d, el, roll, target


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
        d, el, roll, _ = _angles(scene, v)
        # the default profile: tabletop range
        assert 0.5 <= d <= 0.95
        assert 32 <= el <= 90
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
        depth, face = first_hits(
            mesh.triangles, np.array(v.cam_to_world), K, uu.ravel(), vv.ravel()
        )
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


def test_views_record_their_distribution(scene):
    assert scene.view_distribution == VIEW_PROFILES["tabletop"]
    base = scene.model_copy(update={"views": ()})
    s = sample_views(base, np.random.default_rng(0), 3, VIEW_PROFILES["room"], distance=(1.0, 1.2))
    assert s.view_distribution.distance == (1.0, 1.2)
    assert s.view_distribution.elevation_deg == (25.0, 85.0)
    for v in s.views:
        d, el, roll, _ = _angles(s, v)
        assert 1.0 <= d <= 1.2 and 25 <= el <= 85 and -5 <= roll <= 5
    assert type(s).from_json(s.to_json()) == s


@pytest.mark.parametrize("name", sorted(VIEW_PROFILES))
def test_each_profile_samples_in_range(scene, name):
    p = view_profile(name)
    base = scene.model_copy(update={"views": ()})
    s = sample_views(base, np.random.default_rng(2), 4, p)
    for v in s.views:
        d, el, roll, target = _angles(s, v)
        assert p.distance[0] - 1e-9 <= d <= p.distance[1] + 1e-9
        assert p.elevation_deg[0] - 1e-6 <= el <= p.elevation_deg[1] + 1e-6
        assert p.roll_deg[0] - 1e-6 <= roll <= p.roll_deg[1] + 1e-6
        # the target is within the jitter of some object on the aimed support (xy)
        near = [
            np.abs(np.array(o.pose.position[:2]) - target[:2]).max()
            for o in s.objects
            if o.support == v.support
        ]
        assert min(near) <= p.target_jitter + 1e-9


def test_profiles_match_the_issue():
    t, r = VIEW_PROFILES["tabletop"], VIEW_PROFILES["room"]
    assert (t.distance, t.elevation_deg, t.target_jitter) == ((0.5, 0.95), (32.0, 90.0), 0.05)
    assert (r.distance, r.elevation_deg, r.roll_deg, r.target_jitter) == (
        (0.4, 1.5),
        (25.0, 85.0),
        (-5.0, 5.0),
        0.05,
    )
    assert resolve_views() == t  # the default


@pytest.mark.parametrize(
    "bad",
    [
        dict(distance=(0.05, 0.5)),
        dict(distance=(0.1, 0.5)),
        dict(distance=(1.0, 12.0)),
        dict(distance=(1.0, 10.0)),
        dict(distance=(1.0, 0.5)),
        dict(distance=(float("nan"), 1.0)),
        dict(distance=(0.5, float("inf"))),
        dict(elevation_deg=(-1.0, 30.0)),
        dict(elevation_deg=(30.0, 91.0)),
        dict(elevation_deg=(60.0, 30.0)),
        dict(roll_deg=(-90.0, 0.0)),
        dict(target_jitter=-0.01),
        dict(target_jitter=float("nan")),
        dict(fov=1.0),
    ],
)
def test_distribution_refuses_bad_values(bad):
    good = VIEW_PROFILES["tabletop"].model_dump()
    with pytest.raises(ValidationError):
        ViewDistribution(**{**good, **bad})
    if "fov" not in bad:
        with pytest.raises(ValidationError):
            ViewOverrides(**bad)


def test_distribution_is_frozen_and_documented():
    t = VIEW_PROFILES["tabletop"]
    with pytest.raises(ValidationError):
        t.distance = (0.2, 0.3)
    for name, f in ViewDistribution.model_fields.items():
        assert f.description, name


def test_overrides_apply_in_order():
    recipe = ViewOverrides(profile="room", distance=(0.3, 0.6))
    assert resolve_views(recipe).distance == (0.3, 0.6)
    assert resolve_views(recipe).elevation_deg == (25.0, 85.0)
    # a command-line profile replaces the recipe's choice; single fields replace one field
    assert resolve_views(recipe, ViewOverrides(profile="tabletop")) == VIEW_PROFILES["tabletop"]
    e = resolve_views(recipe, ViewOverrides(elevation_deg="40,60"))
    assert (e.distance, e.elevation_deg) == ((0.3, 0.6), (40.0, 60.0))
    with pytest.raises(ConfigError, match="tabletop"):
        view_profile("tabletp")


def test_look_at_vertical_view():
    # straight down: image right is perpendicular to the azimuth, as just below 90 degrees
    for az in (0.0, 1.0, -2.5):
        eye, target = np.array([0.3, -0.2, 1.5]), np.array([0.3, -0.2, 0.7])
        m = look_at(eye, target, 0.0, azimuth=az)
        r = m[:3, :3]
        np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)
        np.testing.assert_allclose(r[:, 2], [0, 0, -1], atol=1e-12)
        el = math.radians(89.99)
        near = target + 0.8 * np.array(
            [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)]
        )
        np.testing.assert_allclose(look_at(near, target, 0.0)[:3, :3], r, atol=1e-3)
    with pytest.raises(ValueError, match="vertical"):
        look_at((0, 0, 1.0), (0, 0, 0), 0.0)


def test_vertical_views_are_sampled(scene):
    base = scene.model_copy(update={"views": ()})
    top = ViewDistribution(
        distance=(0.6, 0.7), elevation_deg=(90.0, 90.0), roll_deg=(0.0, 0.0), target_jitter=0.0
    )
    s = sample_views(base, np.random.default_rng(0), 2, top)
    K = s.rig.ir.matrix()
    for v in s.views:
        m = np.array(v.cam_to_world)
        assert np.isfinite(m).all()
        np.testing.assert_allclose(m[:3, 2], [0, 0, -1], atol=1e-9)  # looks straight down
        p = m[:3, :3].T @ (np.array(v.target) - m[:3, 3])
        assert abs(K[0, 0] * p[0] / p[2]) < 0.5 and abs(K[1, 1] * p[1] / p[2]) < 0.5


def test_no_objects_is_an_error(scene):
    empty = scene.model_copy(update={"objects": (), "views": ()})
    with pytest.raises(HissError, match="no objects"):
        sample_views(empty, np.random.default_rng(0), 1)


def test_impossible_ranges_report_reasons(scene):
    base = scene.model_copy(update={"views": ()})
    with pytest.raises(HissError, match="outside room"):
        sample_views(base, np.random.default_rng(0), 1, distance=(8.0, 9.0), max_tries=5)
