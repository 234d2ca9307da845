"""load_mesh / mesh_key / caches and mesh-file import."""

import os

import numpy as np
import pytest
import trimesh

from hiss_gen.assets import (
    build_mesh,
    cache_dir,
    cache_info,
    clear_cache,
    import_folder,
    import_mesh_file,
    load_mesh,
    mesh_key,
)
from hiss_gen.errors import AssetError
from hiss_gen.spec import MeshRef


@pytest.fixture(autouse=True)
def isolated_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HISS_GEN_CACHE", str(tmp_path / "cache"))
    clear_cache()
    yield
    clear_cache()


CUP = MeshRef(
    source="procedural", family="cup", params={"height": 0.1, "radius": 0.04, "wall": 0.003}
)


def test_procedural_load_is_cached_in_memory_and_on_disk():
    a = load_mesh(CUP)
    assert cache_info()["misses"] == 1
    np.testing.assert_array_equal(a.vertices, build_mesh("cup", dict(CUP.params)).vertices)
    b = load_mesh(CUP)
    info = cache_info()
    assert info["memory_hits"] == 1 and info["misses"] == 1
    assert b.vertices.tobytes() == a.vertices.tobytes()
    # Copies: transforming one result does not change the cache.
    b.apply_translation([1.0, 0, 0])
    assert load_mesh(CUP).vertices.tobytes() == a.vertices.tobytes()
    # Disk cache: a fresh process (memory cleared) reads the npz instead of rebuilding.
    files = list(cache_dir().glob("*.npz"))
    assert [f.stem for f in files] == [mesh_key(CUP)]
    clear_cache()
    c = load_mesh(CUP)
    assert cache_info() == {"memory_hits": 0, "disk_hits": 1, "misses": 0, "size": 1}
    assert c.vertices.tobytes() == a.vertices.tobytes() and c.faces.tobytes() == a.faces.tobytes()
    assert c.is_watertight


def test_corrupt_disk_cache_entry_is_rebuilt():
    load_mesh(CUP)
    (cache_dir() / f"{mesh_key(CUP)}.npz").write_bytes(b"not an npz")
    clear_cache()
    m = load_mesh(CUP)
    assert cache_info()["misses"] == 1 and m.is_watertight


def test_mesh_key_is_canonical():
    k = mesh_key(CUP)
    assert len(k) == 64 and int(k, 16) >= 0
    same = MeshRef(
        source="procedural", family="cup", params=dict(reversed(list(CUP.params.items())))
    )
    assert mesh_key(same) == k
    other = MeshRef(source="procedural", family="cup", params={**CUP.params, "wall": 0.0031})
    assert mesh_key(other) != k
    assert mesh_key(MeshRef(source="procedural", family="tumbler", params=dict(CUP.params))) != k


def _write_box(path, extents=(2.0, 1.0, 0.5), offset=(5.0, -3.0, 7.0)):
    m = trimesh.creation.box(extents=extents)
    m.apply_translation(offset)
    m.export(str(path))
    return m


@pytest.mark.parametrize("ext", [".obj", ".ply", ".stl", ".glb"])
def test_import_real_file_scaled_and_recentred(tmp_path, ext):
    f = tmp_path / f"thing{ext}"
    _write_box(f)
    ref = import_mesh_file(f, target_size=0.2)
    assert ref.source == "file" and ref.sha256 and len(ref.sha256) == 64
    assert ref.params["target_size"] == 0.2
    m = load_mesh(ref)
    np.testing.assert_allclose(m.extents, [0.2, 0.1, 0.05], atol=1e-9)
    assert abs(m.bounds[0, 2]) < 1e-12
    np.testing.assert_allclose(m.bounds[:, :2].mean(axis=0), 0.0, atol=1e-12)
    assert m.is_watertight and m.volume > 0
    assert load_mesh(ref).vertices.tobytes() == m.vertices.tobytes()
    assert cache_info()["memory_hits"] == 1


def test_glb_scene_with_several_nodes_is_concatenated(tmp_path):
    s = trimesh.Scene()
    s.add_geometry(trimesh.creation.box(extents=(1, 1, 1)), node_name="a")
    s.add_geometry(
        trimesh.creation.icosphere(radius=0.5),
        node_name="b",
        transform=trimesh.transformations.translation_matrix([3.0, 0, 0]),
    )
    f = tmp_path / "scene.glb"
    s.export(str(f))
    m = load_mesh(import_mesh_file(f, target_size=0.4))
    assert m.body_count == 2
    np.testing.assert_allclose(m.extents[0], 0.4, atol=1e-6)  # 1 m box + gap + sphere = 4 m wide


def test_up_axis_y(tmp_path):
    f = tmp_path / "tall_in_y.obj"
    _write_box(f, extents=(0.5, 2.0, 1.0))
    m = load_mesh(import_mesh_file(f, target_size=1.0, up="y"))
    np.testing.assert_allclose(m.extents, [0.25, 0.5, 1.0], atol=1e-9)
    with pytest.raises(AssetError, match="up axis"):
        import_mesh_file(f, up="w")


def test_sha256_mismatch_detected(tmp_path):
    f = tmp_path / "a.obj"
    _write_box(f)
    ref = import_mesh_file(f)
    load_mesh(ref)
    _write_box(f, extents=(1.0, 1.0, 1.0))  # the file changes after import
    st = f.stat()  # (hashes are remembered per path+size+mtime: make sure the mtime moves)
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
    with pytest.raises(AssetError, match=r"a\.obj: sha256 mismatch"):
        load_mesh(ref)
    bad = ref.model_copy(update={"sha256": "0" * 64})
    with pytest.raises(AssetError, match="sha256 mismatch"):
        load_mesh(bad)


@pytest.mark.parametrize(
    "name,content,match",
    [
        ("garbage.obj", b"\x00\x01\x02 this is not a mesh \xff\xfe" * 20, "garbage.obj"),
        ("empty.ply", b"", "empty.ply: empty file"),
        ("notes.txt", b"v 0 0 0\n", "notes.txt: unsupported mesh format '.txt'.*allowed: .obj"),
        ("missing.obj", None, "missing.obj: mesh file not found"),
    ],
)
def test_broken_files_name_the_file(tmp_path, name, content, match):
    f = tmp_path / name
    if content is not None:
        f.write_bytes(content)
    with pytest.raises(AssetError, match=match):
        import_mesh_file(f)


def test_point_cloud_ply_is_rejected(tmp_path):
    f = tmp_path / "cloud.ply"
    trimesh.PointCloud(np.random.default_rng(0).random((50, 3))).export(str(f))
    with pytest.raises(AssetError, match="cloud.ply: a point cloud"):
        import_mesh_file(f)


def test_obj_without_faces_is_rejected(tmp_path):
    f = tmp_path / "verts_only.obj"
    f.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(AssetError, match="verts_only.obj"):
        import_mesh_file(f)


def test_import_folder_sorted_and_broken(tmp_path):
    for n in ("b.obj", "a.ply", "c.stl"):
        _write_box(tmp_path / n)
    (tmp_path / "readme.md").write_text("not a mesh, ignored")
    refs = import_folder(tmp_path, target_size=0.1)
    assert [r.path.rsplit("/", 1)[1] for r in refs] == ["a.ply", "b.obj", "c.stl"]
    assert all(r.params["target_size"] == 0.1 for r in refs)
    (tmp_path / "bad.obj").write_bytes(b"\xff\xfe garbage \x00" * 10)
    with pytest.raises(AssetError, match="bad.obj"):
        import_folder(tmp_path)
    with pytest.warns(UserWarning, match="bad.obj"):
        refs = import_folder(tmp_path, skip_broken=True)
    assert len(refs) == 3
    (tmp_path / "empty_dir").mkdir()
    with pytest.raises(AssetError, match="empty_dir: no mesh files"):
        import_folder(tmp_path / "empty_dir")
    with pytest.raises(AssetError, match="nothing_here: mesh folder not found"):
        import_folder(tmp_path / "nothing_here")


def test_file_ref_bad_params(tmp_path):
    f = tmp_path / "a.obj"
    _write_box(f)
    ref = import_mesh_file(f)
    with pytest.raises(AssetError, match="unknown mesh import parameter 'target'.*target_size"):
        load_mesh(ref.model_copy(update={"params": {"target": 0.1}}))


def test_usd_import(tmp_path):
    pytest.importorskip("pxr")
    from pxr import Gf, Usd, UsdGeom

    f = tmp_path / "quads.usda"
    stage = Usd.Stage.CreateNew(str(f))
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)  # centimetres: target_size makes units moot
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)  # (USD's fallback when unset is Y)
    xf = UsdGeom.Xform.Define(stage, "/root")
    xf.AddTranslateOp().Set(Gf.Vec3d(10, 20, 30))
    m = UsdGeom.Mesh.Define(stage, "/root/box")
    # The 6 faces of a box as quads (fan-triangulated on import), some wound inwards.
    v = np.array([[x, y, z] for x in (-2, 2) for y in (-1, 1) for z in (-0.5, 0.5)], dtype=float)
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    m.GetPointsAttr().Set([Gf.Vec3f(*p) for p in v])
    m.GetFaceVertexCountsAttr().Set([4] * 6)
    m.GetFaceVertexIndicesAttr().Set([i for q in quads for i in q])
    stage.Save()
    mesh = load_mesh(import_mesh_file(f, target_size=0.2))
    assert len(mesh.faces) == 12 and mesh.is_watertight and mesh.volume > 0
    np.testing.assert_allclose(mesh.extents, [0.2, 0.1, 0.05], atol=1e-7)
    assert abs(mesh.bounds[0, 2]) < 1e-12
    # A Y-up stage is turned z-up by the reader (its long x side stays, y and z swap).
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    stage.Save()
    mesh = load_mesh(import_mesh_file(f, target_size=0.2))
    np.testing.assert_allclose(mesh.extents, [0.2, 0.05, 0.1], atol=1e-7)
