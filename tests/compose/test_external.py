"""External scene meshes (OBJ, y-up GLB in centimetres, USD) and user object folders."""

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
    y.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))  # z-up -> y-up
    y.apply_scale(100.0)
    y.export(d / "room_cm.glb")
    return d


def test_obj_scene(files):
    r = recipe_from_dict({"slug": "ext", "external_mesh": "room.obj", "objects": {"count": 6}},
                         source=files / "ext.yaml")
    s = compose(r, np.random.default_rng(0), get_rig("d415"), 0)
    _check(s)
    assert s.scene_id == "ext_000000"
    s = sample_views(s, np.random.default_rng(0), 2)
    assert len(s.views) == 2


def test_yup_centimetre_glb(files):
    r = recipe_from_dict({"slug": "ext", "external_mesh": str(files / "room_cm.glb"),
                          "up_axis": "y", "scale": 0.01, "objects": {"count": 6}})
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
    r = recipe_from_dict({"slug": "ext", "external_mesh": "room.usda", "objects": {"count": 6}},
                         source=files / "ext.yaml")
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
