"""The numpy ray caster agrees with trimesh's reference ray tracer on a small scene."""

import numpy as np
import trimesh
from trimesh.ray.ray_triangle import RayMeshIntersector

from hiss_gen.compose import look_at
from hiss_gen.compose.raycast import camera_rays, first_hits


def test_first_hits_match_trimesh():
    box = trimesh.creation.box(extents=(1.0, 1.0, 0.5))
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.3)
    ball.apply_translation((0.2, 0.1, 0.55))
    floor = trimesh.creation.box(extents=(6, 6, 0.1))
    floor.apply_translation((0, 0, -0.3))
    mesh = trimesh.util.concatenate([box, ball, floor])
    pose = look_at((1.5, -1.2, 1.4), (0.1, 0.0, 0.3), roll=0.05)
    K = np.array([[30.0, 0, 15.5], [0, 30.0, 11.5], [0, 0, 1]])
    uu, vv = np.meshgrid(np.arange(32.0), np.arange(24.0))
    depth, face = first_hits(mesh.triangles, pose, K, uu.ravel(), vv.ravel())

    d_cam = camera_rays(K, uu.ravel(), vv.ravel())
    d_world = d_cam @ pose[:3, :3].T
    origins = np.tile(pose[:3, 3], (len(d_world), 1))
    loc, ray_idx, tri_idx = RayMeshIntersector(mesh).intersects_location(
        origins, d_world / np.linalg.norm(d_world, axis=1, keepdims=True), multiple_hits=False
    )
    ref = np.full(len(d_world), np.inf)
    ref[ray_idx] = (loc - pose[:3, 3]) @ pose[:3, 2]  # planar depth
    assert np.isfinite(depth).sum() == np.isfinite(ref).sum() > 500
    both = np.isfinite(ref)
    np.testing.assert_allclose(depth[both], ref[both], atol=1e-7)
    assert (face[~both] == -1).all()


def test_look_at_centres_the_target():
    pose = look_at((1.0, 2.0, 1.5), (0.0, 0.0, 0.7), roll=0.0)
    r = pose[:3, :3]
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) > 0
    p = r.T @ (np.array([0.0, 0.0, 0.7]) - pose[:3, 3])
    assert p[0] == 0 or abs(p[0]) < 1e-12
    assert abs(p[1]) < 1e-12 and p[2] > 0
    assert abs(r[2, 0]) < 1e-12  # no roll: image x axis horizontal
    assert r[2, 1] < 0  # image down is world down-ish
