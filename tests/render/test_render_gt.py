"""Ground-truth pass on tiny real renders: depth, normals, labels against analytic geometry."""

import numpy as np
import pytest

from hiss_gen.render.testscenes import pixel_rays, plane_scene, sphere_scene
from hiss_gen.sensor import rig_poses
from hiss_gen.spec import CameraIntrinsics, View


def _cam(view):
    m = np.array(view.cam_to_world)
    return m[:3, :3], m[:3, 3]


def _off_centre(rig):
    """The rig with a strongly off-centre principal point (6.5 px right, 3.5 px down at 64x36)."""
    k = rig.ir
    ir = CameraIntrinsics(
        width=k.width,
        height=k.height,
        fx=k.fx,
        fy=k.fy,
        cx=k.width / 2 + 6.0,
        cy=k.height / 2 + 3.0,
    )
    return rig.model_copy(update={"ir": ir})


@pytest.mark.parametrize("strong_offset", [False, True])
def test_tilted_plane_depth_and_normal(renderer, settings, rig64, strong_offset):
    rig = _off_centre(rig64) if strong_offset else rig64
    scene, view, point, normal = plane_scene(rig, distance=1.1, tilt=np.radians(35))
    out = renderer.render(scene, view, ["gt"], settings, np.random.default_rng(0))
    r, o = _cam(view)
    d = pixel_rays(rig.ir)
    n_c, p_c = r.T @ normal, r.T @ (point - o)
    z = (p_c @ n_c) / (d @ n_c)  # planar depth of the plane through every pixel centre
    assert out["depth"].dtype == np.float32 and out["depth"].shape == (36, 64)
    assert np.abs(out["depth"] - z).max() < 1e-4
    assert np.ptp(z) > 0.3  # the tilt is visible, so an intrinsics error would show
    facing = n_c if n_c[2] < 0 else -n_c
    assert np.abs(out["normal"] - facing).max() < 1e-4
    assert not out["instance"].any() and not out["cls"].any()  # room geometry is background
    assert (
        out["rgb_gt"].dtype == np.uint8
        and out["rgb_gt"].shape == (36, 64, 3)
        and out["rgb_gt"].std() > 1
    )


def test_sphere_depth_normals_and_labels(renderer, settings, rig64):
    rig = _off_centre(rig64)
    scene, view, centre, radius = sphere_scene(rig, distance=1.0, radius=0.25)
    out = renderer.render(scene, view, ["gt"], settings, np.random.default_rng(0))
    r, o = _cam(view)
    c = r.T @ (centre - o)
    d = pixel_rays(rig.ir)
    # |t d - c|^2 = r^2  ->  a t^2 - 2 b t + (c.c - r^2) = 0
    a, b, cc = np.sum(d * d, -1), d @ c, c @ c - radius**2
    disc = b * b - a * cc
    hit = disc > 0
    t = np.where(hit, (b - np.sqrt(np.maximum(disc, 0))) / a, 0.0)
    clear = np.abs(disc) > 1e-3 * a  # pixels not grazing the silhouette
    assert np.array_equal((out["depth"] > 0)[clear], hit[clear])
    assert np.abs(out["depth"][hit & clear] - t[hit & clear]).max() < 1e-4
    assert np.all(out["depth"][~hit & clear] == 0)  # background: exactly 0, never inf/NaN
    assert np.isfinite(out["depth"]).all()
    n_true = (t[..., None] * d - c) / radius
    dots = np.sum(out["normal"] * n_true, -1)[hit & clear]
    assert dots.min() > 0.999
    assert np.array_equal(out["instance"][clear], np.where(hit, 1, 0)[clear].astype(np.uint16))
    assert np.array_equal(out["cls"][clear], np.where(hit, 3, 0)[clear].astype(np.uint8))
    assert out["instance"].dtype == np.uint16 and out["cls"].dtype == np.uint8
    assert np.all(out["normal"][~hit & clear] == 0)


def test_disparity_is_fxb_over_depth(renderer, settings, rig64):
    """Ground truth of the right camera: a left pixel (u, v) at depth z reappears at
    (u - fx * b / z, v) in the right image with the same depth (tilted plane, so depth varies
    along the rows and a wrong sign or scale would not match)."""
    scene, view, _, _ = plane_scene(rig64, distance=0.6, tilt=np.radians(40))
    left = renderer.render(scene, view, ["gt"], settings, np.random.default_rng(0))
    right_pose = rig_poses(rig64, view.cam_to_world)["ir_right"]
    rview = View(index=0, cam_to_world=tuple(map(tuple, right_pose)), target=view.target)
    right = renderer.render(scene, rview, ["gt"], settings, np.random.default_rng(0))
    z = left["depth"].astype(np.float64)
    disp = rig64.fxb / z
    assert disp.min() > 1 and np.ptp(disp) > 3  # 1.6 to 6.4 px at 64x36

    def right_depth_at(ur):
        v, u = np.mgrid[0:36, 0:64]
        ok = (ur >= 0) & (ur <= 62)
        u0 = np.floor(np.clip(ur, 0, 62)).astype(int)
        f = np.clip(ur, 0, 62) - u0
        inv = 1.0 / right["depth"].astype(np.float64)  # 1/z is linear along a row on a plane
        return 1.0 / ((1 - f) * inv[v, u0] + f * inv[v, u0 + 1]), ok

    u = np.arange(64, dtype=np.float64)[None, :]
    zr, ok = right_depth_at(u - disp)
    assert ok.mean() > 0.8
    assert np.abs(zr - z)[ok].max() < 1e-4
    zr_bad, ok_bad = right_depth_at(u + disp)
    assert np.abs(zr_bad - z)[ok_bad].mean() > 0.01


def _gt_direct(renderer, scene, view, settings, light_samples: int, seed: int = 1) -> np.ndarray:
    """The gt pass's direct shading (H, W, 3 linear) of the loaded gt_rgb scene, rendered by
    ``hiss_gt_rgb`` with ``light_samples`` points per light."""
    import drjit as dr
    import mitsuba as mi

    renderer.render(
        scene, view, ["gt"], settings, np.random.default_rng(0)
    )  # loads gt_rgb for this view
    s = renderer.loaded.scenes["gt_rgb"][0]
    integ = mi.load_dict({"type": "hiss_gt_rgb", "light_samples": light_samples})
    return np.array(mi.render(s, integrator=integ, spp=1, seed=dr.opaque(mi.UInt32, seed)))[..., :3]


def test_gt_rgb_lit_by_every_light(renderer, settings, rig64):
    # two ceiling lights of unequal power: the gt direct light of both is the sum of each one's.
    # Light samples drawn from the pixel-centre camera sampler were all 0.5, so one light (the
    # one the power CDF puts at 0.5) lit the whole image, scaled by 1 / its probability
    from hiss_gen.render.testscenes import hand_scene, ceiling_light, pose

    scene, view, _, _ = plane_scene(rig64, distance=1.2, tilt=0.0)
    left = ceiling_light(power=100.0).model_copy(update={"pose": pose((-1.0, 0.4, 2.0))})
    right = ceiling_light(power=300.0).model_copy(update={"pose": pose((1.0, 0.4, 2.0))})
    fixed = settings.model_copy(
        update={
            "light_on_prob": 1.0,
            "light_power": (1.0, 1.0),
            "light_temperature_jitter": 0.0,
            "light_position_jitter": 0.0,
        }
    )
    a, b, both = (
        _gt_direct(renderer, hand_scene(rig64, shapes=scene.room.shell, lights=ls), view, fixed, 1)
        for ls in ([left], [right], [left, right])
    )
    assert a.mean() > 0 and b.mean() > 0
    np.testing.assert_allclose(both, a + b, rtol=1e-4, atol=1e-6)


def test_gt_rgb_light_points(renderer, settings, rig64):
    from hiss_gen.render.testscenes import glass_on_table_scene

    scene, view = glass_on_table_scene(rig64)
    one = _gt_direct(renderer, scene, view, settings, 1)
    assert np.array_equal(
        one, _gt_direct(renderer, scene, view, settings, 1, seed=7)
    )  # one fixed point per light
    ref = _gt_direct(renderer, scene, view, settings, 256)
    err = {
        n: np.sqrt(np.mean((_gt_direct(renderer, scene, view, settings, n) - ref) ** 2))
        for n in (4, 64)
    }
    assert err[64] < 0.5 * err[4]  # the points differ: more of them, less noise in the penumbrae
    assert abs(_gt_direct(renderer, scene, view, settings, 64).mean() / ref.mean() - 1) < 0.02
