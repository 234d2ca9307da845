"""Object libraries (``objects_from``): sidecar classes, materials and sizes reach the scene JSON
and the mask; category folders without sidecars work; broken meshes are named (exit 2, nothing
written); repairs; collision shapes keyed by content."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from hiss_gen.assets.library import load_library, repair_mesh
from hiss_gen.errors import AssetError

CLI = [sys.executable, "-m", "hiss_gen.cli.main"]


def _write(path: Path, data) -> None:
    path.write_text(yaml.safe_dump(data))


def make_library(root: Path) -> Path:
    """One mesh per class with its own sidecar, plus a category folder without sidecars.

    can.obj (S by class, real size 0.12 m), ball.ply (T by preset clear_glass, 0.07 m),
    carton.stl (D by class, modelled in millimetres: scale 0.001 -> 0.1 m), mugs/ (two meshes,
    no sidecar: class and size from the recipe)."""
    root.mkdir(parents=True, exist_ok=True)
    trimesh.creation.cylinder(radius=3.0, height=10.0).export(root / "can.obj")
    _write(root / "can.yaml", {"class": "S", "size": 0.12, "category": "soda_can"})
    trimesh.creation.icosphere(subdivisions=2, radius=5.0).export(root / "ball.ply")
    _write(root / "ball.yaml", {"material": "clear_glass", "size": [0.07, 0.07]})
    trimesh.creation.box((100.0, 60.0, 40.0)).export(root / "carton.stl")
    _write(root / "carton.yaml", {"class": "D", "scale": 0.001})
    (root / "mugs").mkdir(exist_ok=True)
    trimesh.creation.cylinder(radius=0.04, height=0.09).export(root / "mugs" / "m1.obj")
    trimesh.creation.capsule(radius=0.03, height=0.05).export(root / "mugs" / "m2.obj")
    return root


EXPECT = {"soda_can": ("S", 0.12), "ball": ("T", 0.07), "carton": ("D", 0.1)}


def test_library_items_from_sidecars(tmp_path):
    lib = load_library(make_library(tmp_path / "lib"))
    by = {it.category: it for it in lib}
    assert sorted(by) == ["ball", "carton", "mugs", "soda_can"]
    assert [it.path.name for it in lib] == ["ball.ply", "can.obj", "carton.stl", "m1.obj", "m2.obj"]
    assert by["soda_can"].cls == "S" and by["soda_can"].size == (0.12, 0.12)
    assert by["ball"].cls == "T" and by["ball"].material == "clear_glass"
    assert by["carton"].cls == "D" and by["carton"].extent == pytest.approx(100.0)
    assert by["mugs"].cls is None and by["mugs"].size is None  # the recipe decides
    assert all(it.ref.sha256 and it.ref.params["repair"] == 1.0 for it in lib)


def test_compose_gives_sidecar_classes_and_sizes(tmp_path):
    from hiss_gen import SCENES_DIR
    from hiss_gen.compose import compose, recipe_from_dict
    from hiss_gen.assets import load_mesh
    from hiss_gen.sensor import get_rig

    make_library(tmp_path / "lib")
    data = yaml.safe_load((SCENES_DIR / "kitchen.yaml").read_text())
    data["objects_from"] = "lib"
    data["objects"]["import_fraction"] = 1.0
    r = recipe_from_dict(data, source=tmp_path / "k.yaml")
    s = compose(r, np.random.default_rng(1), get_rig("d415"), 1, n_objects=14)
    seen = set()
    for o in s.objects:
        cat = o.name.rsplit("_", 1)[0]
        assert o.family == "imported" and o.mesh.source == "file"
        size = float((load_mesh(o.mesh).extents * o.scale).max())  # object frame
        if cat in EXPECT:
            cls, want = EXPECT[cat]
            assert o.material.cls == cls, o.name
            assert size == pytest.approx(want, rel=1e-6), o.name
        else:
            assert cat == "mugs" and 0.06 <= size <= 0.2
        seen.add(cat)
    assert seen == {"soda_can", "ball", "carton", "mugs"}
    ball = next(o for o in s.objects if o.name.startswith("ball"))
    assert ball.material.preset == "clear_glass"


def test_folder_sidecar_and_file_sidecar_precedence(tmp_path):
    root = tmp_path / "lib"
    (root / "bottles").mkdir(parents=True)
    for n in ("a", "b"):
        trimesh.creation.cylinder(radius=1.0, height=4.0).export(root / "bottles" / f"{n}.obj")
    _write(root / "_folder.yaml", {"class": "T", "size": [0.2, 0.3]})
    _write(root / "bottles" / "_folder.yaml", {"weight": 2.0})
    _write(root / "bottles" / "b.yaml", {"class": "S", "size": 0.25, "weight": 0})
    trimesh.creation.box((1, 1, 1)).export(root / "cube.obj")
    lib = load_library(root)
    assert [(it.path.name, it.cls, it.size, it.weight) for it in lib] == [
        ("a.obj", "T", (0.2, 0.3), 2.0),
        ("cube.obj", "T", (0.2, 0.3), 1.0),
    ]  # b has weight 0


def test_keep_takes_the_class_of_the_mesh_own_material(tmp_path):
    root = tmp_path / "lib"
    root.mkdir()
    m = trimesh.creation.box((0.1, 0.1, 0.1))
    m.visual = trimesh.visual.TextureVisuals(
        material=trimesh.visual.material.PBRMaterial(
            baseColorFactor=[200, 30, 30, 255], metallicFactor=0.9, roughnessFactor=0.2
        )
    )
    m.export(root / "metal.glb")
    _write(root / "metal.yaml", {"material": "keep"})
    (item,) = load_library(root)
    assert item.cls == "S" and item.material == "keep" and item.ref.params["up"] == 1.0  # glTF y-up
    from hiss_gen.assets.library import keep_material

    mat = keep_material(item, item.cls, np.random.default_rng(0))
    assert mat.preset == "keep" and mat.cls == "S" and mat.bsdf == "conductor"


@pytest.mark.parametrize(
    "content,field",
    [
        ({"clas": "S"}, "unknown field 'clas'.*did you mean 'class'"),
        ({"class": "X"}, "field 'class'.*'S', 'T' or 'D'"),
        (
            {"material": "clear_glas"},
            "unknown material preset 'clear_glas'.*did you mean 'clear_glass'",
        ),
        ({"class": "S", "material": "clear_glass"}, "preset 'clear_glass' is of class T"),
        ({"size": [0.3, 0.1]}, "field 'size': needs 0 < lo <= hi"),
        ({"size": 0.1, "scale": 0.01}, "not both"),
        ({"weight": -1}, "field 'weight'"),
    ],
)
def test_bad_sidecars_name_file_and_field(tmp_path, content, field):
    root = tmp_path / "lib"
    root.mkdir()
    trimesh.creation.box((1, 1, 1)).export(root / "cube.obj")
    _write(root / "cube.yaml", content)
    with pytest.raises(AssetError, match=field) as e:
        load_library(root)
    assert "cube.yaml" in str(e.value)


def test_stray_sidecar_and_missing_folder(tmp_path):
    root = tmp_path / "lib"
    root.mkdir()
    trimesh.creation.box((1, 1, 1)).export(root / "cube.obj")
    _write(root / "cub.yaml", {"class": "D"})
    with pytest.raises(AssetError, match="cub.yaml: sidecar without a mesh.*did you mean 'cube'"):
        load_library(root)
    with pytest.raises(AssetError, match="objects_from folder not found"):
        load_library(tmp_path / "nope")
    with pytest.raises(AssetError, match="no mesh files"):
        load_library(
            tmp_path / "lib" / ".." / "lib" / ".." / "empty_dir" if False else _empty(tmp_path)
        )


def _empty(tmp_path):
    d = tmp_path / "empty"
    d.mkdir()
    return d


def test_repair_fixes_what_trimesh_can_and_refuses_flat(tmp_path):
    box = trimesh.creation.box((1.0, 1.0, 1.0))
    broken = trimesh.Trimesh(
        np.vstack([box.vertices, box.vertices]),  # duplicated vertices
        np.vstack([box.faces[:-1], box.faces[1:2], box.faces[:3] + 8]),
        process=False,
    )
    broken.invert()
    assert not broken.is_watertight
    fixed = repair_mesh(broken, "x.obj")
    assert fixed.is_watertight and fixed.volume == pytest.approx(1.0)
    flat = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2], [1, 3, 2]])
    with pytest.raises(AssetError, match="flat.pyl: the mesh is flat"):
        repair_mesh(flat, "flat.pyl")


def test_collision_shapes_are_keyed_by_content(tmp_path):
    from hiss_gen.physics import SettleConfig
    from hiss_gen.physics.collision import cache_path, resolve_method

    root = tmp_path / "lib"
    root.mkdir()
    m = trimesh.creation.annulus(r_min=0.5, r_max=1.0, height=1.0)
    m.export(root / "a.obj")
    (root / "b.obj").write_bytes((root / "a.obj").read_bytes())  # the same content, renamed
    a, b = load_library(root)
    cfg = SettleConfig(cache_dir=str(tmp_path / "cc"))
    ra = a.ref.model_copy(update={"params": {**a.ref.params, "target_size": 0.1}})
    rb = b.ref.model_copy(update={"params": {**b.ref.params, "target_size": 0.1}})
    assert resolve_method(ra, True, cfg) == "coacd"
    assert cache_path(ra, True, cfg) == cache_path(rb, True, cfg)


def _cli(*args):
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, timeout=900)


@pytest.mark.parametrize(
    "bad,needle",
    [
        ("garbage", "broken.obj"),
        ("flat", "broken.obj: the mesh is flat"),
    ],
)
def test_broken_mesh_is_named_exit_2_nothing_written(tmp_path, bad, needle):
    lib = make_library(tmp_path / "lib")
    if bad == "garbage":
        (lib / "mugs" / "broken.obj").write_bytes(b"\x00\x01 not a mesh \xff" * 50)
    else:
        trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]]).export(
            lib / "mugs" / "broken.obj"
        )
    out = tmp_path / "s.json"
    r = _cli("scene", "--recipe", "kitchen", "--objects-from", lib, "--out", out, "--views", 1)
    assert r.returncode == 2, r.stderr
    assert needle in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()
    data = tmp_path / "data"
    r = _cli(
        "render",
        "--scenes",
        1,
        "--out",
        data,
        "--objects-from",
        lib,
        "--recipes",
        "kitchen",
        "--resolution",
        "64x36",
    )
    assert r.returncode == 2 and "broken.obj" in r.stderr and "Traceback" not in r.stderr
    assert not data.exists() or not any(data.rglob("*.png"))


@pytest.mark.slow
def test_rendered_masks_and_scene_json_carry_sidecar_classes_and_sizes(tmp_path):
    lib = make_library(tmp_path / "lib")
    (lib / "mugs" / "m1.obj").unlink()
    (lib / "mugs" / "m2.obj").unlink()
    (lib / "mugs").rmdir()
    data = tmp_path / "data"
    r = _cli(
        "render",
        "--scenes",
        1,
        "--views-per-scene",
        1,
        "--out",
        data,
        "--objects-from",
        lib,
        "--recipes",
        "kitchen",
        "--resolution",
        "64x36",
        "--spp-rgb",
        1,
        "--spp-ir",
        2,
        "--seed",
        4,
        "--denoise",
        "none",
    )
    assert r.returncode == 0, r.stdout + r.stderr
    from hiss_gen.assets import load_mesh
    from hiss_gen.spec import Scene

    (scene_file,) = data.rglob("scene.json")
    s = Scene.load(scene_file)
    assert s.objects
    for o in s.objects:
        cls, size = EXPECT[o.name.rsplit("_", 1)[0]]
        assert o.material.cls == cls
        assert float((load_mesh(o.mesh).extents * o.scale).max()) == pytest.approx(size, rel=1e-6)
    import cv2

    (mask_json,) = data.rglob("*_mask.json")
    mask = cv2.imread(str(mask_json).replace("mask.json", "mask.png"), cv2.IMREAD_UNCHANGED)
    objects = json.loads(mask_json.read_text())
    objects = objects.get("objects", objects)
    by_id = {o.id: o for o in s.objects}
    ids = set(np.unique(mask).tolist()) - {0}
    assert ids and ids <= {int(k) for k in objects}
    for k, v in objects.items():
        assert v["cls"] == by_id[int(k)].material.cls
