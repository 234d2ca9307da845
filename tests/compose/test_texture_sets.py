"""Texture sets: a recipe surface's ``texture_dir`` (a folder of image textures, e.g. a CC0
set) replaces the procedural textures; a missing, empty or unreadable folder is a clear error
when the recipe is loaded (exit 2, nothing written)."""

import numpy as np
import pytest
import yaml
from PIL import Image

from hiss_gen import SCENES_DIR
from hiss_gen.compose import compose, load_recipe
from hiss_gen.errors import ConfigError
from hiss_gen.sensor.cameras import get_rig


def _set(folder):
    """A CC0-like set: one wood colour map with its normal and roughness maps, one tile map."""
    folder.mkdir()
    rng = np.random.default_rng(0)
    Image.fromarray((rng.random((8, 8, 3)) * 255).astype(np.uint8)).save(
        folder / "Wood049_1K_Color.jpg"
    )
    Image.fromarray(np.full((8, 8, 3), 128, np.uint8)).save(folder / "Wood049_1K_NormalGL.png")
    Image.fromarray(np.full((8, 8), 200, np.uint8)).save(folder / "Wood049_1K_Roughness.png")
    Image.fromarray(np.full((4, 4, 3), (200, 30, 30), np.uint8)).save(folder / "tiles_red.png")
    return folder


def _recipe(tmp_path, texture_dir, where=("room", "floor")):
    data = yaml.safe_load((SCENES_DIR / "office.yaml").read_text())
    sec = data
    for k in where[:-1]:
        sec = sec[k]
    sec[where[-1]] = {"presets": ["floor"], "texture_dir": texture_dir, "texture_size": [1.0, 2.0]}
    p = tmp_path / "r.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_colour_maps_only():
    from hiss_gen.assets.textures import is_colour_map

    assert is_colour_map("Wood049_1K_Color.jpg") and is_colour_map("tiles_red.png")
    assert is_colour_map("MarbleBaseColor.png")
    for f in (
        "Wood049_1K_NormalGL.png",
        "Wood049_1K_Roughness.png",
        "bricks_ao.png",
        "rock-height.tif",
        "PlanksDisplacement.jpg",
    ):
        assert not is_colour_map(f), f


def test_floor_draws_an_image_of_the_folder(tmp_path):
    from hiss_gen.assets.textures import image_texture, import_image

    _set(tmp_path / "tex")
    r = load_recipe(_recipe(tmp_path, "tex"))  # relative to the recipe file
    assert r.room.floor.texture_dir == str((tmp_path / "tex").resolve())
    wanted = {
        import_image(tmp_path / "tex" / f).sha256 for f in ("Wood049_1K_Color.jpg", "tiles_red.png")
    }
    seen = set()
    for seed in range(6):
        s = compose(r, np.random.default_rng(seed), get_rig("d415"), seed)
        floor = next(x for x in s.room.shell if x.name.startswith("floor"))
        tex = floor.material.texture
        assert tex.kind == "image" and 1.0 <= tex.scale <= 2.0
        seen.add(tex.image.sha256)
    assert seen == wanted  # both colour maps drawn, never the normal or roughness map
    img = image_texture(
        import_image(tmp_path / "tex" / "tiles_red.png")
    )  # linear RGB of the sRGB file
    assert img.shape == (4, 4, 3) and img[0, 0] == pytest.approx([0.578, 0.012, 0.012], abs=2e-3)


def test_image_texture_renders(tmp_path, rig64):
    pytest.importorskip("mitsuba")
    from hiss_gen.assets.textures import import_image
    from hiss_gen.render import RenderSettings, get_renderer
    from hiss_gen.render.testscenes import diffuse, plane_scene
    from hiss_gen.spec import Texture

    _set(tmp_path / "tex")
    tex = Texture(kind="image", image=import_image(tmp_path / "tex" / "tiles_red.png"), scale=0.5)
    scene, view, _, _ = plane_scene(rig64, material=diffuse(texture=tex))
    out = get_renderer("mitsuba").render(
        scene, view, ["gt"], RenderSettings(threads=2), np.random.default_rng(0)
    )
    rgb = out["rgb_gt"][out["depth"] > 0].astype(int)
    assert (rgb[:, 0] > 3 * rgb[:, 1] + 10).mean() > 0.95  # the red tiles, not the grey albedo


@pytest.mark.parametrize(
    "case, message",
    [
        ("missing", "missing: texture folder not found"),
        ("empty", "empty: no colour images"),
        ("only_normals", "only companion maps: a_normal.png"),
        ("broken", "broken.png: cannot read as an image"),
    ],
)
def test_bad_texture_folder_is_named(tmp_path, case, message):
    from hiss_gen.cli.main import main

    d = tmp_path / case
    if case != "missing":
        d.mkdir()
    if case == "only_normals":
        Image.fromarray(np.zeros((2, 2, 3), np.uint8)).save(d / "a_normal.png")
    if case == "broken":
        (d / "broken.png").write_bytes(b"\x89PNG not really")
    p = _recipe(tmp_path, case, where=("furniture", 0, "finish"))
    with pytest.raises(
        ConfigError,
        match=f"r.yaml: invalid recipe: field 'furniture\\[0\\].finish.texture_dir': .*{message}",
    ):
        load_recipe(p)
    out = tmp_path / "s.json"
    assert main(["scene", "--recipe", str(p), "--out", str(out)]) == 2
    assert not out.exists()


def test_textures_and_texture_dir_together_is_an_error(tmp_path):
    _set(tmp_path / "tex")
    data = yaml.safe_load(_recipe(tmp_path, "tex").read_text())
    data["room"]["floor"]["textures"] = {"wood": 1.0}
    (tmp_path / "r.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="either 'textures'.*or 'texture_dir'"):
        load_recipe(tmp_path / "r.yaml")
