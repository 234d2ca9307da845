"""An imported textured glTF scene renders with its own materials (Mitsuba): the floor's base
colour texture, placed by the file's UVs, in the ground-truth rgb and the colour image, and
the glass / steel / textured parts' classes (T, S, D) in the class map."""

import numpy as np
import pytest

from hiss_gen.compose.example_room import (
    class_problems,
    every_map_material,
    imported_scene,
    texture_problems,
)
from hiss_gen.sensor import rig_poses
from hiss_gen.spec import Scene


@pytest.fixture(scope="module")
def rendered(tmp_path_factory, renderer, settings, rig64):
    scene, view = imported_scene(tmp_path_factory.mktemp("imp"), rig64)
    out = renderer.render(scene, view, ["gt", "color"], settings, np.random.default_rng(0))
    return scene, view, out


def test_texture_in_ground_truth_rgb(rendered, rig64):
    scene, view, out = rendered
    assert texture_problems(out["rgb_gt"], rig64.ir, view.cam_to_world, depth=out["depth"]) == []


def test_texture_in_colour_image(rendered, rig64):
    scene, view, out = rendered
    cam = rig_poses(rig64, view.cam_to_world)["color"]
    assert texture_problems(out["color"], rig64.color, cam) == []


def test_imported_classes_in_class_map(rendered, rig64):
    scene, view, out = rendered
    assert class_problems(out, rig64, view) == []


def test_scene_json_re_renders_the_same_frame(rendered, renderer, settings):
    scene, view, out = rendered
    again = Scene.from_json(scene.to_json())
    assert again == scene
    gt = renderer.render(again, view, ["gt"], settings, np.random.default_rng(0))
    for k in ("depth", "cls", "rgb_gt"):
        assert np.array_equal(gt[k], out[k]), k


def test_every_map_compiles_in_every_pass():
    from hiss_gen.render.mitsuba.compile import bsdf_dict, emitter_dict
    from hiss_gen.render.mitsuba.variant import ensure_variant

    mi = ensure_variant(None)
    m = every_map_material()
    assert (m.cls, m.bsdf) == ("D", "principled")
    for p in ("gt_rgb", "color", "ir"):
        d = bsdf_dict(mi, m, p)
        mi.load_dict(d)
        if p != "gt_rgb":
            assert d["type"] == "mask" and d["material"]["material"]["type"] == "normalmap"
    assert emitter_dict(m, "color", mi)["type"] == "area"
    assert emitter_dict(m, "ir", mi) is None


@pytest.mark.parametrize("alpha, visible", [(0.2, False), (0.8, True)])
def test_alpha_mask_cuts_out(alpha, visible, renderer, settings, rig64):
    """glTF alpha ``mask`` mode: below the cutoff (0.5) the surface is not there (the colour
    image shows the empty room: black), above it is drawn."""
    from hiss_gen.assets.materials import imported_material
    from hiss_gen.render.testscenes import plane_scene
    from hiss_gen.spec import SurfaceMaps

    m = imported_material(
        SurfaceMaps(metallic=0.0, alpha=alpha, alpha_mode="mask"), (0.8, 0.2, 0.2)
    )
    scene, view, _, _ = plane_scene(rig64, tilt=0.0, material=m)
    st = settings.model_copy(update={"color_exposure": 1.0})
    out = renderer.render(scene, view, ["color", "gt"], st, np.random.default_rng(0))
    assert (out["depth"] > 0).all()  # ground truth keeps the surface (labels are not cut out)
    assert (out["color"].mean() > 20) == visible
