"""External scene meshes (OBJ, y-up GLB in centimetres, USD) and user object folders."""

from pathlib import Path

import numpy as np
import pytest
import trimesh

from hiss_gen.compose import compose, recipe_from_dict, sample_views
from hiss_gen.sensor.cameras import get_rig


def _box(extents, center):
    b = trimesh.creation.box(extents=extents)
    b.apply_translation(center)
    return b


def room_mesh() -> trimesh.Trimesh:
    """A 4 x 3 x 2.6 m room (floor at z = 0, walls, no ceiling), a 1.2 x 0.7 table (top 0.75 m)
    and a two-board shelf (0.9 x 0.3 boards at 0.5 and 1.0 m), offset from the origin."""
    parts = [_box((4.2, 3.2, 0.1), (0, 0, -0.05))]
    for x in (-2.05, 2.05):
        parts.append(_box((0.1, 3.2, 2.6), (x, 0, 1.3)))
    for y in (-1.55, 1.55):
        parts.append(_box((4.2, 0.1, 2.6), (0, y, 1.3)))
    parts.append(_box((1.2, 0.7, 0.04), (0.5, -0.3, 0.73)))
    for sx in (-1, 1):
        for sy in (-1, 1):
            parts.append(_box((0.05, 0.05, 0.71), (0.5 + sx * 0.55, -0.3 + sy * 0.3, 0.355)))
    for z in (0.5, 1.0):
        parts.append(_box((0.9, 0.3, 0.02), (-1.2, 1.3, z - 0.01)))
    for x in (-1.66, -0.74):
        parts.append(_box((0.02, 0.3, 1.0), (x, 1.3, 0.5)))
    m = trimesh.util.concatenate(parts)
    m.apply_translation((3.0, -1.0, 0.4))  # arbitrary file frame
    return m


def _check(scene):
    heights = sorted(round(s.center[2], 3) for s in scene.supports)
    assert heights == [0.5, 0.75, 1.0]
    assert scene.room.shell[0].mesh.source == "file"
    top = max(scene.supports, key=lambda s: s.size[0] * s.size[1])
    assert top.center[:2] == pytest.approx((0.5, -0.3), abs=0.01)  # re-centred room frame
    assert sorted(top.size) == pytest.approx([0.7, 1.2], abs=0.011)
    assert len(scene.objects) >= 4
    for o in scene.objects:
        assert o.support in {s.name for s in scene.supports}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("ext")
    m = room_mesh()
    m.export(d / "room.obj")
    y = m.copy()
    y.apply_transform(
        trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0])
    )  # z-up -> y-up
    y.apply_scale(100.0)
    y.export(d / "room_cm.glb")
    return d


def test_obj_scene(files):
    r = recipe_from_dict(
        {"slug": "ext", "external_mesh": "room.obj", "objects": {"count": 6}},
        source=files / "ext.yaml",
    )
    s = compose(r, np.random.default_rng(0), get_rig("d415"), 0)
    _check(s)
    assert s.scene_id == "ext_000000"
    s = sample_views(s, np.random.default_rng(0), 2)
    assert len(s.views) == 2


def test_yup_centimetre_glb(files):
    r = recipe_from_dict(
        {
            "slug": "ext",
            "external_mesh": str(files / "room_cm.glb"),
            "up_axis": "y",
            "scale": 0.01,
            "objects": {"count": 6},
        }
    )
    _check(compose(r, np.random.default_rng(1), get_rig("d415"), 1))


def test_usd_scene(files):
    pytest.importorskip("pxr")
    from pxr import Gf, Usd, UsdGeom, Vt

    m = room_mesh()
    stage = Usd.Stage.CreateNew(str(files / "room.usda"))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    # Write as quads where possible? Triangles plus one transform op are enough to exercise it.
    mesh = UsdGeom.Mesh.Define(stage, "/World/room")
    mesh.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*(p * 100.0)) for p in m.vertices]))
    mesh.CreateFaceVertexCountsAttr([3] * len(m.faces))
    mesh.CreateFaceVertexIndicesAttr([int(i) for i in m.faces.ravel()])
    UsdGeom.Xformable(mesh).AddTranslateOp().Set(Gf.Vec3d(10.0, 20.0, 0.0))
    stage.Save()
    r = recipe_from_dict(
        {"slug": "ext", "external_mesh": "room.usda", "objects": {"count": 6}},
        source=files / "ext.yaml",
    )
    _check(compose(r, np.random.default_rng(2), get_rig("d415"), 2))


def test_no_supports_is_a_clear_error(files, tmp_path):
    from hiss_gen.errors import ConfigError

    _box((4, 4, 0.1), (0, 0, 0)).export(tmp_path / "flat.obj")
    r = recipe_from_dict({"slug": "ext", "external_mesh": "flat.obj"}, source=tmp_path / "x.yaml")
    with pytest.raises(ConfigError, match="no horizontal support"):
        compose(r, np.random.default_rng(0), get_rig("d415"), 0)


def test_objects_from_folder(tmp_path):
    import yaml

    from hiss_gen import SCENES_DIR

    (tmp_path / "objs").mkdir()
    trimesh.creation.icosphere(radius=3.0).export(tmp_path / "objs" / "ball.obj")
    trimesh.creation.cone(radius=2.0, height=5.0).export(tmp_path / "objs" / "cone.ply")
    data = yaml.safe_load((SCENES_DIR / "kitchen.yaml").read_text())
    data["objects_from"] = "objs"
    data["objects"]["import_fraction"] = 1.0
    r = recipe_from_dict(data, source=tmp_path / "k.yaml")
    s = compose(r, np.random.default_rng(0), get_rig("d415"), 0, n_objects=5)
    assert len(s.objects) == 5
    for o in s.objects:
        assert o.family == "imported" and o.mesh.source == "file" and o.mesh.sha256
        assert 0.06 <= o.mesh.params["target_size"] <= 0.2


# ---------------------------------------------------------------------------------------------
# Scenes with materials (GLB/glTF): one shell part per material


@pytest.fixture(scope="module")
def textured(tmp_path_factory):
    from hiss_gen.compose.example_room import write_room

    d = tmp_path_factory.mktemp("textured")
    write_room(d / "room.glb")
    return d


def _textured_scene(folder, seed=0):
    r = recipe_from_dict(
        {"slug": "ext", "external_mesh": "room.glb", "up_axis": "y", "objects": {"count": 4}},
        source=folder / "ext.yaml",
    )
    return compose(r, np.random.default_rng(seed), get_rig("d415"), seed)


def test_glb_parts_keep_their_materials(textured):
    from hiss_gen.assets.textures import load_image

    s = _textured_scene(textured)
    by = {sh.material.maps.source: sh for sh in s.room.shell}
    assert sorted(by) == ["floor_tex", "glass", "steel", "table", "wall"]  # 4 walls: one part
    m = {k: sh.material for k, sh in by.items()}
    assert (m["glass"].cls, m["glass"].bsdf, m["glass"].thin) == ("T", "dielectric", False)
    assert (m["steel"].cls, m["steel"].bsdf, m["steel"].maps.metallic) == ("S", "principled", 1.0)
    assert m["steel"].roughness == pytest.approx(0.2)
    assert (m["table"].cls, m["wall"].cls, m["floor_tex"].cls) == ("D", "D", "D")
    assert m["wall"].albedo == pytest.approx((200 / 255, 200 / 255, 190 / 255), abs=1e-6)
    # the floor's base colour map, row 0 = the image's bottom row (v = 0): red left, blue right
    # there; green added in the top half
    img = load_image(m["floor_tex"].maps.base_color)
    assert img.shape == (16, 16, 3)
    assert img[0, 0].tolist() == [1.0, 0.0, 0.0] and img[0, -1].tolist() == [0.0, 0.0, 1.0]
    assert img[-1, 0].tolist() == [1.0, 1.0, 0.0] and img[-1, -1].tolist() == [0.0, 1.0, 1.0]
    # parts are placed where the file has them (this file is already in the room frame)
    from hiss_gen.compose.geometry import posed_mesh

    table = posed_mesh(by["table"].mesh, by["table"].pose, by["table"].scale)
    assert table.bounds == pytest.approx(np.array([[-0.3, 0.0, 0.71], [0.9, 0.8, 0.75]]), abs=1e-6)
    assert by["table"].mesh.params["uv"] == 1.0 and Path(by["table"].mesh.path).is_file()
    # the support is still found and the objects dropped onto it
    assert [round(x.center[2], 3) for x in s.supports] == [0.75]
    assert s.objects and {o.support for o in s.objects} == {s.supports[0].name}


def test_textured_scene_same_seed_same_bytes(textured):
    from hiss_gen.spec import Scene

    a, b = _textured_scene(textured, 3), _textured_scene(textured, 3)
    assert a.to_json() == b.to_json()
    assert Scene.from_json(a.to_json()) == a


def test_a_changed_part_file_is_refused(textured, tmp_path):
    import shutil

    from hiss_gen.assets import load_mesh
    from hiss_gen.errors import AssetError

    ref = _textured_scene(textured).room.shell[0].mesh
    copy = tmp_path / "part.glb"
    shutil.copy(ref.path, copy)
    with open(copy, "ab") as f:
        f.write(b"\0")
    with pytest.raises(AssetError, match="part.glb: sha256 mismatch"):
        load_mesh(ref.model_copy(update={"path": str(copy)}))


def test_missing_cached_image_is_named():
    from hiss_gen.assets.textures import load_image
    from hiss_gen.errors import AssetError
    from hiss_gen.spec import ImageRef

    with pytest.raises(AssetError, match="'floor.png:baseColor'.*not in the texture cache"):
        load_image(ImageRef(sha256="f" * 64, name="floor.png:baseColor"))


@pytest.mark.parametrize(
    "maps, cls, bsdf",
    [
        ({"metallic": 0.0}, "D", "principled"),
        ({"metallic": 0.6}, "S", "principled"),
        ({"metallic": 0.0, "transmission": 0.6}, "T", "dielectric"),
        ({"metallic": 1.0, "transmission": 0.9}, "T", "dielectric"),  # transmission wins
        ({"metallic": 0.0, "alpha": 0.3, "alpha_mode": "blend"}, "T", "dielectric"),
        ({"metallic": 0.0, "alpha": 0.3, "alpha_mode": "mask"}, "D", "principled"),
    ],
)
def test_class_rule_of_imported_materials(maps, cls, bsdf):
    from hiss_gen.assets.materials import imported_material
    from hiss_gen.spec import SurfaceMaps

    m = imported_material(SurfaceMaps(**maps), (0.5, 0.6, 0.7), roughness=0.5)
    assert (m.cls, m.bsdf) == (cls, bsdf)
    if maps.get("alpha_mode") == "blend":
        assert m.thin  # a see-through sheet
    if bsdf == "dielectric":
        assert m.tint == (0.5, 0.6, 0.7) and m.roughness == pytest.approx(0.25)  # GGX alpha


def test_gltf_without_metallic_factor_is_metal_as_gltf_says(tmp_path):
    """glTF's default metallicFactor is 1: a material without one is a metal (class S)."""
    from trimesh.visual.material import PBRMaterial

    from hiss_gen.compose.external import import_parts

    b = trimesh.creation.box(extents=(1, 1, 1))
    b.visual = trimesh.visual.TextureVisuals(material=PBRMaterial(name="m", roughnessFactor=0.3))
    b.export(tmp_path / "one.glb")
    shapes, _ = import_parts(tmp_path / "one.glb", "z", 1.0)
    assert [s.material.cls for s in shapes] == ["S"]


def test_scene_file_cli(textured, tmp_path):
    from hiss_gen.cli.main import main
    from hiss_gen.spec import Scene

    out = tmp_path / "s.json"
    assert (
        main(
            ["scene", "--scene-file", str(textured / "room.glb"), "--out", str(out), "--views", "1"]
        )
        == 0
    )
    s = Scene.load(out)
    assert s.recipe == "imported" and len(s.room.shell) == 5 and len(s.views) == 1
    # bad values: exit 2, nothing written
    for argv in (
        ["--scene-file", str(tmp_path / "none.glb")],
        ["--recipe", "office", "--scale", "2"],
        ["--scene-file", str(textured / "room.glb"), "--scale", "0"],
        [],
    ):
        o = tmp_path / "bad.json"
        assert main(["scene", *argv, "--out", str(o)]) == 2
        assert not o.exists()


def _usd_textured_room(path):
    """A USD stage (y-up, centimetres) with UsdPreviewSurface materials: a floor with a
    diffuse texture (vertex ``st``), a wall, a table, a steel box (metallic 1) and a glass box
    (opacity 0.1), all as in :func:`hiss_gen.compose.example_room.room_scene`."""
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt

    from hiss_gen.compose.example_room import quadrant_texture

    quadrant_texture().save(path.parent / "floor.png")
    st = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(st, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(st, 0.01)

    def material(name, diffuse, metallic=0.0, opacity=1.0, tex=None):
        m = UsdShade.Material.Define(st, f"/World/Looks/{name}")
        sh = UsdShade.Shader.Define(st, f"/World/Looks/{name}/pbr")
        sh.CreateIdAttr("UsdPreviewSurface")
        sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*diffuse))
        sh.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(metallic)
        sh.CreateInput("opacity", Sdf.ValueTypeNames.Float).Set(opacity)
        if tex:
            t = UsdShade.Shader.Define(st, f"/World/Looks/{name}/tex")
            t.CreateIdAttr("UsdUVTexture")
            t.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(tex)
            t.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
            sh.GetInput("diffuseColor").ConnectToSource(t.ConnectableAPI(), "rgb")
        m.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
        return m

    def box(name, lo, hi, m, uv=False):
        b = trimesh.creation.box(bounds=[lo, hi])
        # z-up metres -> this stage's y-up centimetres
        p = b.vertices[:, [0, 2, 1]] * np.array([100.0, 100.0, -100.0])
        mesh = UsdGeom.Mesh.Define(st, f"/World/{name}")
        mesh.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, q)) for q in p]))
        mesh.CreateFaceVertexCountsAttr([3] * len(b.faces))
        mesh.CreateFaceVertexIndicesAttr(
            [int(i) for i in b.faces.ravel()]
        )  # a rotation: winding kept
        if uv:
            s = np.c_[
                (b.vertices[:, 0] - lo[0]) / (hi[0] - lo[0]),
                (b.vertices[:, 1] - lo[1]) / (hi[1] - lo[1]),
            ]
            pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
                "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex
            )
            pv.Set(Vt.Vec2fArray([Gf.Vec2f(*map(float, x)) for x in s]))
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(m)

    wall = material("wall", (0.6, 0.6, 0.55))
    box(
        "floor",
        (-1.5, -1.2, -0.1),
        (1.5, 1.2, 0.0),
        material("floor", (1, 1, 1), tex="floor.png"),
        uv=True,
    )
    box("wall", (-1.6, -1.3, 0.0), (-1.5, 1.3, 2.5), wall)
    box("table", (-0.3, 0.0, 0.71), (0.9, 0.8, 0.75), wall)
    box(
        "steel",
        (0.5, 0.5, 0.75),
        (0.7, 0.7, 0.95),
        material("steel", (0.9, 0.9, 0.9), metallic=1.0),
    )
    box("glass", (-0.1, 0.5, 0.75), (0.1, 0.7, 0.95), material("glass", (1, 1, 1), opacity=0.1))
    st.Save()


def test_usd_preview_surface_materials(tmp_path):
    pytest.importorskip("pxr")
    from hiss_gen.assets.textures import load_image

    _usd_textured_room(tmp_path / "room.usda")
    r = recipe_from_dict(
        {"slug": "ext", "external_mesh": "room.usda", "objects": {"count": 3}},
        source=tmp_path / "ext.yaml",
    )
    s = compose(r, np.random.default_rng(0), get_rig("d415"), 0)
    m = {sh.material.maps.source.rsplit("/", 1)[-1]: sh.material for sh in s.room.shell}
    assert sorted(m) == ["floor", "glass", "steel", "wall"]
    assert (m["glass"].cls, m["glass"].bsdf, m["glass"].thin) == (
        "T",
        "dielectric",
        True,
    )  # opacity < 1
    assert (m["steel"].cls, m["wall"].cls, m["floor"].cls) == ("S", "D", "D")
    assert m["floor"].albedo == (1.0, 1.0, 1.0)  # the texture alone, no default grey factor
    img = load_image(m["floor"].maps.base_color)
    assert img[0, 0].tolist() == [1.0, 0.0, 0.0] and img[-1, -1].tolist() == [0.0, 1.0, 1.0]
    # y-up centimetres honoured: the table top is a 0.75 m support
    assert [round(x.center[2], 3) for x in s.supports] == [0.75]
    assert {o.support for o in s.objects} == {s.supports[0].name}


def test_obj_with_mtl_keeps_colours_and_map(tmp_path):
    """OBJ + MTL (trimesh writes room.obj, material.mtl, floor_tex.png): Kd colours and the
    floor's map_Kd are kept; MTL has no metal or glass, so every part is D."""
    from hiss_gen.assets.textures import load_image
    from hiss_gen.compose.example_room import room_scene

    room_scene().export(tmp_path / "room.obj")
    r = recipe_from_dict(
        {"slug": "ext", "external_mesh": "room.obj", "objects": {"count": 2}},
        source=tmp_path / "ext.yaml",
    )
    s = compose(r, np.random.default_rng(0), get_rig("d415"), 0)
    m = {sh.material.maps.source: sh.material for sh in s.room.shell}
    assert sorted(m) == ["floor_tex", "glass", "steel", "table", "wall"]
    assert {x.cls for x in m.values()} == {"D"}
    assert m["floor_tex"].albedo == (1.0, 1.0, 1.0)  # the map alone, not x the placeholder Kd
    assert load_image(m["floor_tex"].maps.base_color)[0, 0].tolist() == [1.0, 0.0, 0.0]
    assert m["wall"].albedo == pytest.approx(
        tuple(((200 / 255 + 0.055) / 1.055) ** 2.4 for _ in range(2))
        + (((190 / 255 + 0.055) / 1.055) ** 2.4,),
        abs=1e-6,
    )
    assert [round(x.center[2], 3) for x in s.supports] == [0.75]


@pytest.mark.parametrize("with_normals", [False, True])
def test_gltf_normals_flat_when_the_file_has_none(tmp_path, with_normals):
    """glTF 2.0 (3.7.2.1): a primitive without NORMAL is shaded flat, so the baked part's normals
    are its face normals (trimesh's average over a box's shared corners is 55 degrees off, which
    the two renderers shade differently); a file's own normals are kept (vertices not split)."""
    from hiss_gen.compose.external import _geometries

    sphere = trimesh.creation.icosphere(subdivisions=2)
    sphere.vertex_normals  # noqa: B018
    p = tmp_path / "s.glb"
    sphere.export(str(p), include_normals=with_normals)
    g = _geometries(p)[0]
    n = np.asarray(g.vertex_normals)[np.asarray(g.faces)]
    cos = np.einsum("fkj,fj->fk", n, np.asarray(g.face_normals))
    if with_normals:
        assert len(g.vertices) == len(sphere.vertices) and cos.min() < 0.999
    else:
        assert len(g.vertices) == 3 * len(g.faces) and cos.min() > 0.999
