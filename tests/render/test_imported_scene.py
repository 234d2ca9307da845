"""An imported textured glTF scene renders with its own materials (Mitsuba): the floor's base
colour texture, placed by the file's UVs, in the ground-truth rgb and the colour image, and
the glass / steel / textured parts' classes (T, S, D) in the class map."""

import numpy as np
import pytest

from hiss_gen.compose.example_room import class_problems, imported_scene, texture_problems
from hiss_gen.sensor import rig_poses
from hiss_gen.spec import Scene


@pytest.fixture(scope="module")
def rendered(tmp_path_factory, renderer, settings, rig64):
    scene, view = imported_scene(tmp_path_factory.mktemp("imp"), rig64)
    out = renderer.render(scene, view, ["gt", "color"], settings, np.random.default_rng(0))
    return scene, view, out


def test_texture_in_ground_truth_rgb(rendered, rig64):
    scene, view, out = rendered
    assert texture_problems(out["rgb"], rig64.ir, view.cam_to_world, depth=out["depth"]) == []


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
    for k in ("depth", "cls", "rgb"):
        assert np.array_equal(gt[k], out[k]), k
