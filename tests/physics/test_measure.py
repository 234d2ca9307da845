"""The measurements themselves must see what they claim to (so the settle tests can fail)."""

from __future__ import annotations

import numpy as np
import pytest

from hiss_gen.physics import penetration_depths, resting_check
from hiss_gen.physics.demo import TABLE_TOP, make_scene, obj


def test_penetration_depth_of_known_overlap():
    # Two solid cans (3 cm radius) overlapping by 5 mm: A's surface reaches 5 mm into B.
    p = {"radius": 0.03, "height": 0.12}
    a = obj(1, "can", (0.0, 0.0), p, drop=0.0)
    b = obj(2, "can", (0.055, 0.0), p, drop=0.0)
    pen = penetration_depths(make_scene([a, b]), n_points=1500, rng=np.random.default_rng(0))
    assert pen[("can_01", "can_02")] == pytest.approx(0.005, abs=0.0005)
    far = obj(2, "can", (0.3, 0.0), p, drop=0.0)
    assert penetration_depths(make_scene([a, far])) == {}
    touching = obj(2, "can", (0.06005, 0.0), p, drop=0.0)  # 50 um apart
    assert penetration_depths(make_scene([a, touching]))[("can_01", "can_02")] == 0.0
    # Thin walls: crossing walls read at most about half a wall thickness (the metric measures
    # depth below the other's surface), so settle also checks the engine's contact depths.
    t = {"radius": 0.04, "height": 0.1, "base_ratio": 0.95, "wall": 0.003}
    c = obj(1, "tumbler", (0.0, 0.0), t, drop=0.0)
    d = obj(2, "tumbler", (0.075, 0.0), t, drop=0.0)
    depth = penetration_depths(make_scene([c, d]), n_points=1000)[("tumbler_01", "tumbler_02")]
    assert 0.001 < depth <= 0.0016


def test_resting_check_measures_the_gap():
    s = make_scene(
        [obj(1, "cup", (0.0, 0.0), drop=0.0123), obj(2, "bowl", (0.2, 0.0), drop=-0.004)]
    )
    g = resting_check(s)
    assert g["cup_01"] == pytest.approx(0.0123, abs=1e-9)
    assert g["bowl_02"] == pytest.approx(-0.004, abs=1e-9)
    off = make_scene([obj(1, "cup", (2.0, 0.0), z=TABLE_TOP)])
    off = off.model_copy(
        update={"objects": (off.objects[0].model_copy(update={"support": "none"}),)}
    )
    assert np.isnan(resting_check(off)["cup_01"])


@pytest.mark.parametrize("family", ["cup", pytest.param("mug", marks=pytest.mark.slow)])
def test_true_solid_matches_ray_containment(family):
    """The fast profile containment agrees with trimesh's ray test away from the surface."""
    from trimesh.proximity import closest_point

    from hiss_gen.physics.measure import TrueSolid, object_mesh

    o = obj(1, family, (0.1, -0.2), tilt=0.4, yaw=1.0, scale=(1.1, 1.1, 0.9))
    mesh = object_mesh(o)
    rng = np.random.default_rng(0)
    # (trimesh's ray test costs milliseconds per point here: keep the set small.)
    pts = np.vstack(
        [
            rng.uniform(*mesh.bounds, size=(150, 3)),
            mesh.sample(150) + rng.normal(scale=0.001, size=(150, 3)),
        ]
    )
    mine = TrueSolid(o).contains(pts)
    ray = np.asarray(mesh.contains(pts), dtype=bool)
    assert 30 < mine.sum() < len(pts) - 30
    bad = pts[mine != ray]
    if len(bad):
        _, dist, _ = closest_point(mesh, bad)
        # Disagreements only on the surface, or (mug) where the handle sinks into the wall:
        # inside both bodies, which the ray parity test counts as outside.
        assert family == "mug" or dist.max() < 1e-5, dist.max()
        assert mine[mine != ray].all()
