"""The imported textured glTF scene on the Blender backend: the floor texture (the file's UVs)
in the ground-truth rgb and colour image, the imported parts' classes in the class map, and
ground truth matching Mitsuba's."""

import numpy as np
import pytest

from hiss_gen.compose.example_room import class_problems, imported_scene, texture_problems
from hiss_gen.render import RenderSettings
from hiss_gen.sensor import rig_poses

pytestmark = pytest.mark.blender


@pytest.fixture(scope="module")
def pair(tmp_path_factory, blender, mitsuba, rig64):
    scene, view = imported_scene(tmp_path_factory.mktemp("impb"), rig64)
    st = RenderSettings(seed=3, spp_rgb=4, spp_ir=4, threads=2)
    b = blender.render(scene, view, ["gt", "color"], st, np.random.default_rng(0))
    m = mitsuba.render(scene, view, ["gt"], st, np.random.default_rng(0))
    return view, b, m


def test_texture_placed_by_uvs(pair, rig64):
    view, b, _ = pair
    assert texture_problems(b["rgb_gt"], rig64.ir, view.cam_to_world, depth=b["depth"]) == []
    cam = rig_poses(rig64, view.cam_to_world)["color"]
    assert texture_problems(b["color"], rig64.color, cam) == []


def test_classes_match_mitsuba(pair, rig64):
    view, b, m = pair
    assert class_problems(b, rig64, view) == []
    valid = (b["depth"] > 0) & (m["depth"] > 0)
    assert np.mean(b["cls"] == m["cls"]) >= 0.99
    assert np.mean(np.abs(b["depth"] - m["depth"])[valid] < 1e-3) >= 0.99


def test_every_map_builds_in_every_pass():
    import bpy

    from hiss_gen.compose.example_room import every_map_material
    from hiss_gen.render.blender.materials import ImageCache, build_material

    bpy.ops.wm.read_factory_settings(use_empty=True)
    m = every_map_material()
    images = ImageCache(bpy)
    for p in ("gt", "color", "ir"):
        mat = build_material(bpy, f"m_{p}", m, p, images, instance=0, cls=3)
        kinds = {n.bl_idname for n in mat.node_tree.nodes}
        assert "ShaderNodeTexImage" in kinds
        if p != "gt":
            assert {
                "ShaderNodeNormalMap",
                "ShaderNodeBsdfTransparent",
            } <= kinds  # normal map, cut-out


@pytest.mark.parametrize("alpha, visible", [(0.2, False), (0.8, True)])
def test_alpha_mask_cuts_out(alpha, visible, blender, rig64):
    from hiss_gen.assets.materials import imported_material
    from hiss_gen.render.testscenes import plane_scene
    from hiss_gen.spec import SurfaceMaps

    m = imported_material(
        SurfaceMaps(metallic=0.0, alpha=alpha, alpha_mode="mask"), (0.8, 0.2, 0.2)
    )
    scene, view, _, _ = plane_scene(rig64, tilt=0.0, material=m)
    st = RenderSettings(seed=3, spp_rgb=4, threads=2, color_exposure=1.0)
    out = blender.render(scene, view, ["color"], st, np.random.default_rng(0))
    assert (out["color"].mean() > 20) == visible


def test_ir_images_match_mitsuba(blender, mitsuba, rig64, tmp_path):
    """The imported room's IR pair (principled parts drawn as the presets are in IR) agrees
    with Mitsuba's as the composed scenes' do: mean within 10 %, NCC > 0.8."""
    from hiss_gen.render.testscenes import ncc

    scene, view = imported_scene(tmp_path, rig64)
    st = RenderSettings(seed=5, spp_ir=16, threads=2, ir_noise=False)
    a = mitsuba.render(scene, view, ["ir"], st, np.random.default_rng(1))
    b = blender.render(scene, view, ["ir"], st, np.random.default_rng(1))
    for k in ("ir_l", "ir_r"):
        ma, mb = float(a[k].mean()), float(b[k].mean())
        assert abs(ma - mb) < 0.1 * ma, (k, ma, mb)
        assert ncc(a[k].astype(np.float64), b[k].astype(np.float64)) > 0.8, k
