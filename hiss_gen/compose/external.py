"""External scene meshes: a user's whole room (GLB/GLTF/OBJ/PLY/STL/OFF, or USD via usd-core)
as the scene's shell, with its support surfaces detected automatically.

The mesh becomes one :class:`Shape` with a file :class:`MeshRef` whose import options make
``hiss_gen.assets.load_mesh`` reproduce the room frame of :class:`hiss_gen.spec.Room`: the
file's up axis turned to +z, scaled by the recipe's ``scale`` (``target_size`` = scale x the
largest extent), centred in x/y and lifted so its lowest point (the floor) is at z = 0.

USD files (``.usd``, ``.usda``, ``.usdc``, ``.usdz``) are read with ``pxr`` (every ``UsdGeom.Mesh``
prim, world transforms applied, polygons fan-triangulated, stage ``metersPerUnit`` and
``upAxis`` honoured) and converted once to a PLY in the mesh cache keyed by the USD file's
sha256; the MeshRef points at that PLY.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import trimesh

from hiss_gen.errors import AssetError, ConfigError

USD_EXTENSIONS: tuple[str, ...] = (".usd", ".usda", ".usdc", ".usdz")
_UP = {"x": 0.0, "y": 1.0, "z": 2.0}


def read_usd(path) -> tuple[trimesh.Trimesh, str, float]:
    """Triangles of every mesh prim of a USD stage in stage units, with the stage's up axis
    ("y" or "z") and metersPerUnit. AssetError if usd-core is missing or there is no mesh."""
    try:
        from pxr import Usd, UsdGeom
    except ImportError:
        raise AssetError(f"{path}: reading USD needs usd-core: pip install usd-core") from None
    stage = Usd.Stage.Open(str(path))
    if stage is None:
        raise AssetError(f"{path}: cannot open as a USD stage")
    up = str(UsdGeom.GetStageUpAxis(stage)).lower()
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage) or 1.0)
    cache = UsdGeom.XformCache()
    verts, faces, base = [], [], 0
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        m = UsdGeom.Mesh(prim)
        pts = m.GetPointsAttr().Get()
        counts = m.GetFaceVertexCountsAttr().Get()
        index = m.GetFaceVertexIndicesAttr().Get()
        if pts is None or counts is None or index is None or len(pts) == 0:
            continue
        pts = np.asarray(pts, dtype=np.float64)
        xf = np.asarray(cache.GetLocalToWorldTransform(prim), dtype=np.float64)
        # USD matrices are row-vector convention: p_world = p @ M.
        pts = np.c_[pts, np.ones(len(pts))] @ xf
        index = np.asarray(index, dtype=np.int64)
        tris, k = [], 0
        for c in np.asarray(counts, dtype=np.int64):
            for j in range(1, c - 1):
                tris.append((index[k], index[k + j], index[k + j + 1]))
            k += c
        if not tris:
            continue
        verts.append(pts[:, :3])
        faces.append(np.asarray(tris, dtype=np.int64) + base)
        base += len(pts)
    if not verts:
        raise AssetError(f"{path}: no UsdGeom.Mesh with faces in the stage")
    mesh = trimesh.Trimesh(np.vstack(verts), np.vstack(faces), process=True)
    return mesh, ("y" if up == "y" else "z"), mpu


def usd_to_ply(path) -> tuple[Path, str, float]:
    """Convert a USD file to a cached PLY (stage units); returns (ply path, up axis,
    metersPerUnit). The cache file is named by the USD file's sha256, so it is reused."""
    from hiss_gen.assets.meshes import cache_dir, file_sha256
    from hiss_gen.io import atomic_write_bytes

    sha = file_sha256(path)
    mesh, up, mpu = read_usd(path)
    out = cache_dir() / "usd" / f"{sha}.ply"
    if not out.is_file():
        atomic_write_bytes(out, mesh.export(file_type="ply"))
    return out, up, mpu


def load_external(recipe) -> tuple["object", "trimesh.Trimesh"]:
    """The external mesh of ``recipe`` as (Shape-ready MeshRef, mesh in the room frame)."""
    from hiss_gen.assets import load_mesh
    from hiss_gen.assets.meshes import MESH_EXTENSIONS, file_sha256, read_mesh_file
    from hiss_gen.spec import MeshRef

    src = recipe.resolve(recipe.external_mesh)
    where = f"{recipe.file or '<recipe>'}: external_mesh"
    if not src.is_file():
        raise ConfigError(f"{where}: file not found: {src}")
    up, scale = recipe.up_axis, recipe.scale
    ext = src.suffix.lower()
    if ext in USD_EXTENSIONS:
        path, usd_up, mpu = usd_to_ply(src)
        up, scale = usd_up, scale * mpu
    elif ext in MESH_EXTENSIONS:
        path = src
    else:
        allowed = ", ".join(MESH_EXTENSIONS + USD_EXTENSIONS)
        raise ConfigError(f"{where}: unsupported format {ext!r} of {src}; allowed: {allowed}")
    raw = read_mesh_file(path)
    target = scale * float(raw.extents.max())
    ref = MeshRef(source="file", path=str(Path(path).resolve()), sha256=file_sha256(path),
                  params={"target_size": target, "up": _UP[up]})
    return ref, load_mesh(ref)


def clearances(mesh: trimesh.Trimesh, supports, samples: int = 3) -> list[float]:
    """Free height above each support (m): the nearest surface straight above a
    ``samples`` x ``samples`` grid over its rectangle (inf if nothing is above)."""
    from hiss_gen.compose.raycast import upward_hits

    tri = np.asarray(mesh.triangles)
    out = []
    for s in supports:
        u = (np.arange(samples) + 0.5) / samples - 0.5
        lx, ly = np.meshgrid(u * s.size[0], u * s.size[1])
        c, si = math.cos(s.yaw), math.sin(s.yaw)
        x = s.center[0] + c * lx.ravel() - si * ly.ravel()
        y = s.center[1] + si * lx.ravel() + c * ly.ravel()
        pts = np.column_stack([x, y, np.full(x.shape, s.center[2] + 0.005)])
        out.append(float(upward_hits(tri, pts).min()) + 0.005)
    return out
