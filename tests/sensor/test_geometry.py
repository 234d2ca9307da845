"""Rig device poses: offsets along the left IR camera's +x, OpenCV axes, disparity sign."""

import numpy as np
import pytest

from hiss_gen.sensor import POSE_KEYS, get_rig, rig_poses
from hiss_gen.spec import Pose


def _random_pose(seed):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return Pose(position=tuple(rng.uniform(-2, 2, 3)), quat=tuple(q)).matrix()


@pytest.mark.parametrize("name", ["d415", "d435", "hiss"])
def test_devices_sit_on_left_camera_x_axis(name):
    rig = get_rig(name)
    left = _random_pose(3)
    poses = rig_poses(rig, left)
    assert tuple(poses) == POSE_KEYS
    np.testing.assert_array_equal(poses["ir_left"], left)
    x_axis, origin = left[:3, 0], left[:3, 3]
    for key, off in (
        ("ir_right", rig.baseline),
        ("color", rig.color_x),
        ("projector", rig.projector.x),
    ):
        m = poses[key]
        np.testing.assert_allclose(m[:3, :3], left[:3, :3], atol=1e-12)  # rectified: same axes
        np.testing.assert_allclose(m[:3, 3], origin + off * x_axis, atol=1e-12)
        np.testing.assert_array_equal(m[3], [0, 0, 0, 1])
    assert np.linalg.norm(poses["ir_right"][:3, 3] - origin) == pytest.approx(rig.baseline)


def test_right_camera_sees_points_shifted_left_by_the_disparity():
    rig = get_rig("d415")
    left = _random_pose(7)
    poses = rig_poses(rig, left)
    K = rig.ir.matrix()
    rng = np.random.default_rng(0)
    cam_pts = np.stack(
        [rng.uniform(-0.5, 0.5, 20), rng.uniform(-0.3, 0.3, 20), rng.uniform(0.3, 4, 20)], 1
    )
    world = (left @ np.c_[cam_pts, np.ones(20)].T).T

    def project(c2w):
        pc = (np.linalg.inv(c2w) @ world.T).T[:, :3]
        uv = (K @ pc.T).T
        return uv[:, :2] / uv[:, 2:], pc[:, 2]

    (uv_l, z_l), (uv_r, z_r) = project(poses["ir_left"]), project(poses["ir_right"])
    np.testing.assert_allclose(z_l, z_r, atol=1e-9)  # rectified: same depth
    np.testing.assert_allclose(uv_l[:, 1], uv_r[:, 1], atol=1e-9)  # same row
    np.testing.assert_allclose(
        uv_l[:, 0] - uv_r[:, 0], rig.fxb / z_l, rtol=1e-9
    )  # u_r = u_l - fx b / z


def test_rejects_bad_shape():
    with pytest.raises(ValueError, match=r"\(4, 4\)"):
        rig_poses(get_rig("hiss"), np.eye(3))
