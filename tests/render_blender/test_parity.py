"""Blender against Mitsuba on the same Scene and view: ground truth at pixel centres (depth within
1 mm on >= 99% of valid pixels, instance masks on >= 99% of pixels), projector geometry, IR
radiometry, and SGBM diffuse EPE within 0.2 px."""

import math

import cv2
import numpy as np
import pytest

from hiss_gen.render import RenderSettings
from hiss_gen.render.testscenes import (
    glass_on_table_scene,
    ideal_rig,
    ncc,
    plane_scene,
    sphere_scene,
    stereo_scene,
)

pytestmark = pytest.mark.blender


def _gt_agreement(a, b):
    """(fraction of pixels valid in both with |dz| < 1 mm, of pixels valid in either; instance
    agreement on the pixels either backend labels as an object (all pixels when none does);
    class agreement likewise; median normal dot) of two gt renders."""
    va, vb = a["depth"] > 0, b["depth"] > 0
    both = va & vb
    dz = np.abs(a["depth"].astype(np.float64) - b["depth"])
    depth_ok = float((both & (dz < 1e-3)).sum() / max(int((va | vb).sum()), 1))
    obj = (a["instance"] > 0) | (b["instance"] > 0)
    obj = obj if obj.any() else np.ones_like(obj)
    dots = np.sum(a["normal"] * b["normal"], axis=-1)[both]
    return (
        depth_ok,
        float(np.mean((a["instance"] == b["instance"])[obj])),
        float(np.mean((a["cls"] == b["cls"])[obj])),
        float(np.median(dots)) if dots.size else 1.0,
    )


@pytest.mark.parametrize(
    "make",
    [
        lambda rig: plane_scene(rig)[:2],
        lambda rig: sphere_scene(rig)[:2],
        lambda rig: stereo_scene(rig),
        lambda rig: glass_on_table_scene(rig),
    ],
    ids=["tilted_plane", "sphere", "boxes", "glass_cup"],
)
def test_ground_truth_matches_mitsuba(blender, mitsuba, rig64, make):
    """64x36 with an off-centre principal point (cx 31.14, cy 18.21)."""
    scene, view = make(rig64)
    st = RenderSettings(seed=3, threads=2)
    a = mitsuba.render(scene, view, ["gt"], st, np.random.default_rng(0))
    b = blender.render(scene, view, ["gt"], st, np.random.default_rng(0))
    assert {k: (v.shape, v.dtype) for k, v in a.items()} == {
        k: (v.shape, v.dtype) for k, v in b.items()
    }
    depth_ok, inst, cls, ndot = _gt_agreement(a, b)
    assert depth_ok >= 0.99 and inst >= 0.99 and cls >= 0.99, (depth_ok, inst, cls)
    assert ndot > 0.999


@pytest.fixture(scope="module")
def kitchen():
    """A composed, physics-settled kitchen scene and its first view at 320x180 (d415)."""
    from hiss_gen.run.scene_job import make_scene

    rig = ideal_rig("d415", resolution=(320, 180))
    scene, _ = make_scene("kitchen", 7, rig, 1)
    return scene, scene.views[0], rig


def test_composed_scene_ground_truth_matches_mitsuba(blender, mitsuba, kitchen):
    scene, view, _ = kitchen
    st = RenderSettings(seed=5, threads=2)
    a = mitsuba.render(scene, view, ["gt"], st, np.random.default_rng(0))
    b = blender.render(scene, view, ["gt"], st, np.random.default_rng(0))
    depth_ok, inst, cls, _ = _gt_agreement(a, b)
    print(
        f"kitchen 320x180: depth<1mm {depth_ok:.4f} instance {inst:.4f} class {cls:.4f} (object pixels)"
    )
    assert depth_ok >= 0.99 and inst >= 0.99 and cls >= 0.99
    assert (b["instance"] > 0).any()  # the view sees STD objects


def _diffuse_epe(out, rig) -> float:
    """Mean |SGBM disparity - true disparity| (px) over diffuse pixels (class D or room and
    furniture) that SGBM matched, right of the unmatched left band."""
    from hiss_gen.sensor import raw_depth, sgbm_params

    disp, _ = raw_depth(out["ir_l"], out["ir_r"], rig)
    z = out["depth"].astype(np.float64)
    true = np.where(z > 0, rig.fxb / np.maximum(z, 1e-9), 0.0)
    band = int(sgbm_params(rig)["band"])
    m = (z > 0) & (disp > 0) & ((out["cls"] == 3) | (out["instance"] == 0))
    m[:, :band] = False
    return float(np.abs(disp - true)[m].mean())


def test_sgbm_diffuse_epe_matches_mitsuba(blender, mitsuba, kitchen):
    scene, view, rig = kitchen
    st = RenderSettings(seed=5, spp_ir=16, threads=2)
    epe = {}
    for name, r in (("mitsuba", mitsuba), ("blender", blender)):
        out = r.render(scene, view, ["gt", "ir"], st, np.random.default_rng(1))
        epe[name] = _diffuse_epe(out, rig)
    print("diffuse EPE px", epe)
    assert epe["mitsuba"] < 1.5  # SGBM works on both
    assert abs(epe["blender"] - epe["mitsuba"]) <= 0.2


def test_ir_images_match_mitsuba(blender, mitsuba, kitchen):
    """Same lighting, exposure and projector: the noiseless IR images agree pixel by pixel."""
    scene, view, _ = kitchen
    st = RenderSettings(seed=5, spp_ir=16, threads=2, ir_noise=False)
    from hiss_gen.render.lighting import frame_lighting

    lighting = frame_lighting(scene, view, st, np.random.default_rng(1))
    a = mitsuba.render(scene, view, ["ir"], st, np.random.default_rng(1), lighting)
    b = blender.render(scene, view, ["ir"], st, np.random.default_rng(1), lighting)
    for k in ("ir_l", "ir_r"):
        ma, mb = float(a[k].mean()), float(b[k].mean())
        assert abs(ma - mb) < 0.1 * ma, (k, ma, mb)
        assert ncc(a[k].astype(np.float64), b[k].astype(np.float64)) > 0.8


def test_projector_orientation_and_fov(blender, rig64, tmp_path):
    """A projector at the camera puts an L-shaped slide on a fronto-parallel plane exactly where
    the pinhole geometry says (a flip or a wrong FOV would not correlate), with Mitsuba's
    radiometry: a white slide gives the same image value on and off axis."""
    from hiss_gen.render.testscenes import pixel_rays

    pat = np.zeros((1000, 1600), np.uint8)
    pat[100:500, 200:350] = 255
    pat[400:500, 200:700] = 255
    cv2.imwrite(str(tmp_path / "L.png"), pat)
    proj = rig64.projector.model_copy(update={"pattern": str(tmp_path / "L.png"), "x": 0.0})
    rig = rig64.model_copy(update={"projector": proj})
    scene, view, _, _ = plane_scene(rig, distance=1.0, tilt=0.0)
    st = RenderSettings(seed=1, ir_ambient=(0.0, 0.0), spp_ir=16, threads=2)
    lin = blender.render_ir_linear(scene, view, st, np.random.default_rng(1))
    d = pixel_rays(rig.ir)
    f = 800 / math.tan(rig.projector.fov / 2)
    expected = cv2.remap(
        pat.astype(np.float32),
        (799.5 + f * d[..., 0]).astype(np.float32),
        (499.5 + f * d[..., 1]).astype(np.float32),
        cv2.INTER_LINEAR,
    )
    assert ncc(lin["ir_l"], expected) > 0.95
    assert ncc(lin["ir_l"], expected[:, ::-1]) < 0.3 and ncc(lin["ir_l"], expected[::-1]) < 0.3

    cv2.imwrite(str(tmp_path / "white.png"), np.full((100, 160), 255, np.uint8))
    rig = rig64.model_copy(
        update={"projector": proj.model_copy(update={"pattern": str(tmp_path / "white.png")})}
    )
    scene, view, _, _ = plane_scene(rig, distance=1.0, tilt=0.0)
    img = blender.render_ir_linear(scene, view, st, np.random.default_rng(1))["ir_l"]
    assert np.allclose(img, img[18, 32], rtol=2e-3)  # Mitsuba's projector: flat on a facing plane


def _colour_pair(blender, mitsuba, scene, view, passes=("gt", "color")):
    """Both backends' renders; Blender's colour pass at the exposure Mitsuba's picked (128 spp:
    at 32 the Monte Carlo noise alone holds the correlation of glass scenes near 0.86); not
    denoised: this compares the renderers, not their denoisers."""
    st = RenderSettings(seed=4, spp_rgb=128, threads=2, denoise="none")
    a = mitsuba.render(scene, view, list(passes), st, np.random.default_rng(0))
    st = st.model_copy(update={"color_exposure": mitsuba.last_color_exposure})
    b = blender.render(scene, view, list(passes), st, np.random.default_rng(0))
    return a, b


def test_textures_are_placed_as_mitsuba_places_them(blender, mitsuba):
    """An asymmetric (wood) texture on a tilted plane: the same image in the ground-truth rgb and
    the colour pass; its mirror image would not correlate."""
    from hiss_gen.render.testscenes import diffuse
    from hiss_gen.spec import Texture

    rig = ideal_rig("d415", resolution=(160, 90))
    wood = Texture(
        kind="wood", color_a=(0.6, 0.4, 0.2), color_b=(0.2, 0.1, 0.05), scale=0.7, seed=3
    )
    scene, view, _, _ = plane_scene(
        rig, distance=1.0, tilt=np.radians(20), material=diffuse(texture=wood)
    )
    a, b = _colour_pair(blender, mitsuba, scene, view)
    for key in ("rgb_gt", "color"):
        ga, gb = a[key].mean(axis=-1).astype(np.float64), b[key].mean(axis=-1).astype(np.float64)
        assert ncc(ga, gb) > 0.9, key
        assert ncc(ga, gb) > ncc(ga, gb[::-1]) + 0.3, key


def test_thin_glass_matches_mitsuba(blender, mitsuba, tmp_path):
    """A thin-walled glass cup: the colour images agree, dots show through it with hiss_ir, and
    the plain path tracer model ("path") shadows them, as Mitsuba's thindielectric does."""
    from hiss_gen.render.testscenes import clear_glass, dot_pattern_png, glass_dot_stats

    rig = ideal_rig("d415", resolution=(160, 90))
    pattern = dot_pattern_png(tmp_path / "coarse.png", spacing=40, radius=7)
    rig = rig.model_copy(
        update={"projector": rig.projector.model_copy(update={"pattern": pattern})}
    )
    scene, view = glass_on_table_scene(rig, glass=clear_glass(thin=True))
    a, b = _colour_pair(blender, mitsuba, scene, view, ("gt", "color"))
    cup = a["instance"] == 1
    ca, cb = (
        a["color"].mean(axis=-1).astype(np.float64),
        b["color"].mean(axis=-1).astype(np.float64),
    )
    assert ncc(ca, cb) > 0.9
    assert abs(ca[cup].mean() - cb[cup].mean()) < 0.1 * ca[cup].mean()
    dots = {
        (name, integ): glass_dot_stats(
            r,
            scene,
            view,
            RenderSettings(
                seed=1, ir_integrator=integ, spp_ir=16, ir_ambient=(0.0, 0.0), threads=2
            ),
        )
        for name, r in (("mitsuba", mitsuba), ("blender", blender))
        for integ in ("hiss_ir", "path")
    }
    ratio = {k: v["dots_glass"] / v["dots_table"] for k, v in dots.items()}
    print(ratio)  # measured: 0.378 on both with hiss_ir; 0.04 (Mitsuba), 0.0 (Blender) with path
    for name in ("mitsuba", "blender"):
        assert ratio[(name, "hiss_ir")] > 0.3 and ratio[(name, "path")] < 0.15, name
    assert abs(ratio[("blender", "hiss_ir")] - ratio[("mitsuba", "hiss_ir")]) < 0.1


def test_portrait_camera_with_off_centre_principal_point(blender, mitsuba, rig64):
    """H > W, cx and cy off centre: Blender's shifts are fractions of the width either way."""
    k = rig64.ir.model_copy(
        update={"width": 36, "height": 64, "fx": 40.0, "fy": 40.0, "cx": 16.3, "cy": 35.6}
    )
    rig = rig64.model_copy(update={"ir": k})
    scene, view = plane_scene(rig)[:2]
    st = RenderSettings(seed=3, threads=2)
    a = mitsuba.render(scene, view, ["gt"], st, np.random.default_rng(0))
    b = blender.render(scene, view, ["gt"], st, np.random.default_rng(0))
    assert a["depth"].shape == (64, 36)
    assert _gt_agreement(a, b)[0] >= 0.99
