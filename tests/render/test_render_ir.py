"""IR pass on tiny real renders: projector geometry, stereo consistency, dots through glass."""

import math

import cv2
import numpy as np
import pytest

from hiss_gen.render import RenderSettings
from hiss_gen.render.testscenes import (
    clear_glass,
    count_dots,
    dot_pattern_png,
    glass_dot_stats,
    glass_on_table_scene,
    ideal_rig,
    ncc,
    pixel_rays,
    plane_scene,
    stereo_scene,
)


def _with_pattern(rig, pattern, x=None):
    proj = rig.projector.model_copy(
        update={"pattern": pattern, **({"x": x} if x is not None else {})}
    )
    return rig.model_copy(update={"projector": proj})


def _linear_ir(renderer, scene, view, st):
    """Both IR images before noise/quantisation (and the gt of the view)."""
    from hiss_gen.render.lighting import frame_lighting

    lighting = frame_lighting(scene, view, st, np.random.default_rng(0))
    gt = renderer.render(scene, view, ["gt"], st, np.random.default_rng(0), lighting)
    lin = renderer.render_ir_linear(scene, view, st, np.random.default_rng(1), lighting)
    return gt, lin


def test_projector_orientation_and_fov(renderer, rig64, tmp_path):
    """A projector at the camera lights a fronto-parallel plane with its pattern exactly where
    the pinhole geometry puts it (an L shape: a flip or a wrong FOV would not correlate)."""
    pat = np.zeros((1000, 1600), np.uint8)
    pat[100:500, 200:350] = 255
    pat[400:500, 200:700] = 255
    cv2.imwrite(str(tmp_path / "L.png"), pat)
    rig = _with_pattern(rig64, str(tmp_path / "L.png"), x=0.0)
    scene, view, _, _ = plane_scene(rig, distance=1.0, tilt=0.0)
    st = RenderSettings(seed=1, ir_ambient=(0.0, 0.0), spp_ir=16, threads=2)
    _, lin = _linear_ir(renderer, scene, view, st)
    d = pixel_rays(rig.ir)
    f = 800 / math.tan(rig.projector.fov / 2)
    up = (799.5 + f * d[..., 0]).astype(np.float32)
    vp = (499.5 + f * d[..., 1]).astype(np.float32)
    expected = cv2.remap(pat.astype(np.float32), up, vp, cv2.INTER_LINEAR)
    assert ncc(lin["ir_l"], expected) > 0.95
    assert ncc(lin["ir_l"], expected[:, ::-1]) < 0.3 and ncc(lin["ir_l"], expected[::-1]) < 0.3


def test_left_right_consistency_and_shared_exposure(renderer, tmp_path):
    """Right IR sampled at (u - d, v) matches left IR at (u, v) on diffuse, non-occluded pixels
    (160x90 with a pattern whose dots are resolved there; sensor noise on)."""

    rig = _with_pattern(
        ideal_rig("d415", resolution=(160, 90)), dot_pattern_png(tmp_path / "coarse.png")
    )
    scene, view = stereo_scene(rig)
    st = RenderSettings(seed=2, spp_ir=16, threads=2)
    out = renderer.render(scene, view, ["gt", "ir"], st, np.random.default_rng(2))
    assert (
        out["ir_l"].dtype == np.uint8
        and out["ir_l"].shape == (90, 160)
        and out["ir_r"].shape == (90, 160)
    )
    z = out["depth"].astype(np.float64)
    disp = np.where(z > 0, rig.fxb / np.maximum(z, 1e-9), 0).astype(np.float32)
    v, u = np.mgrid[0:90, 0:160].astype(np.float32)

    def right_at(shift):
        return cv2.remap(out["ir_r"].astype(np.float32), u + shift, v, cv2.INTER_LINEAR)

    # non-occluded: the left depth found at the matching right pixel agrees; away from depth edges
    z_at = cv2.remap(z.astype(np.float32), u - disp, v, cv2.INTER_NEAREST)
    edges = cv2.dilate(
        (np.abs(cv2.Laplacian(z.astype(np.float32), cv2.CV_32F)) > 0.01).astype(np.uint8),
        np.ones((5, 5), np.uint8),
    ).astype(bool)
    ok = (z > 0) & (u - disp >= 1) & ~edges & (np.abs(z_at - z) < 0.01)
    assert ok.mean() > 0.5
    good = ncc(out["ir_l"][ok], right_at(-disp)[ok])
    wrong = ncc(out["ir_l"][ok], right_at(disp)[ok])
    assert good > 0.9 and good > wrong + 0.3
    # one fixed exposure for both cameras: the same brightness where they see the same surfaces
    lm, rm = float(out["ir_l"][ok].mean()), float(right_at(-disp)[ok].mean())
    assert abs(lm - rm) < 0.03 * lm


@pytest.fixture(scope="module")
def glass_dots(renderer, tmp_path_factory):
    """Dot densities through a clear glass cup and on the bare table, with ``hiss_ir`` and with
    Mitsuba's plain ``path`` (a coarse test pattern so that dots are resolved at 160x90)."""

    pattern = dot_pattern_png(tmp_path_factory.mktemp("pat") / "coarse.png", spacing=40, radius=7)
    rig = _with_pattern(ideal_rig("d415", resolution=(160, 90)), pattern)
    scene, view = glass_on_table_scene(rig, glass=clear_glass())
    out = {}
    for integ in ("hiss_ir", "path"):
        st = RenderSettings(
            seed=1, ir_integrator=integ, spp_ir=16, ir_ambient=(0.0, 0.0), threads=2
        )
        d = glass_dot_stats(renderer, scene, view, st)
        out[integ] = {
            "glass": d["dots_glass"],
            "table": d["dots_table"],
            "glass_mean": d["mean_glass"],
            "table_mean": d["mean_table"],
        }
    return out


def test_dots_visible_through_glass(glass_dots):
    d = glass_dots["hiss_ir"]
    print("hiss_ir", d, "path", glass_dots["path"])
    assert d["table"] > 0.02  # the table shows the pattern
    assert d["glass"] >= 0.5 * d["table"]


def test_plain_path_tracer_shows_no_dots_through_glass(glass_dots):
    """The failure the integrator fixes: Mitsuba's path tracer renders what is behind a glass
    without projector dots (its shadow rays are blocked by the glass)."""
    p, h = glass_dots["path"], glass_dots["hiss_ir"]
    assert abs(p["table"] - h["table"]) < 0.15 * h["table"]  # same dots on the bare table
    assert p["glass"] < 0.15 * p["table"]
    assert p["glass_mean"] < 0.7 * h["glass_mean"]  # and less light through the glass


def test_dots_reflected_by_metal(renderer, tmp_path):
    """A mirror beside the camera shows the dotted wall it reflects (camera -> metal -> wall ->
    projector), as on a real sensor."""
    from hiss_gen.render.testscenes import diffuse, mirror_metal, pose, rot_z
    from hiss_gen.spec import MeshRef, ObjectInstance

    rig = _with_pattern(
        ideal_rig("d415", resolution=(160, 90)), dot_pattern_png(tmp_path / "coarse.png")
    )
    scene, view, _, _ = plane_scene(
        rig, distance=1.2, tilt=0.0, material=diffuse((0.6, 0.6, 0.6), 0.8)
    )
    mirror = ObjectInstance(
        id=1,
        name="mirror",
        family="box",
        mesh=MeshRef(source="procedural", family="box", params={"sx": 0.005, "sy": 0.5, "sz": 0.5}),
        pose=pose((0.25, 0.45, 1.0), rot_z(np.radians(-5))),
        material=mirror_metal(),
        support="none",
    )
    scene = scene.model_copy(update={"objects": (mirror,)})
    st = RenderSettings(seed=1, spp_ir=16, ir_ambient=(0.0, 0.0), threads=2)
    gt, lin = _linear_ir(renderer, scene, view, st)
    m = cv2.erode((gt["instance"] == 1).astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    wall = gt["instance"] == 0
    assert m.sum() > 1000
    assert count_dots(lin["ir_l"], m, wall) > 0.5 * count_dots(lin["ir_l"], wall, wall)
