"""Turning a :class:`hiss_gen.spec.MeshRef` into a trimesh: procedural generation, file import,
and the two caches (in-memory LRU and on-disk npz, both keyed by :func:`mesh_key`).

File meshes are normalised like the procedural ones: uniformly scaled so the largest bounding-box
extent equals ``params["target_size"]`` (metres), rotated so the file's up axis becomes +z,
centred in x/y on the bounding-box centre and lifted so the lowest point is at z = 0.
"""

from __future__ import annotations

import hashlib
import json
import os
import threading
import warnings
from collections import OrderedDict
from pathlib import Path

import numpy as np
import trimesh

from hiss_gen.errors import AssetError, closest
from hiss_gen.spec import MeshRef
from hiss_gen.assets.families import build_mesh
from hiss_gen.io import atomic_write_with

#: Bumped whenever procedural geometry or file normalisation changes, so stale cache entries
#: (and stale hashes in old scene files) are never reused.
GEOMETRY_VERSION = 2

MESH_EXTENSIONS: tuple[str, ...] = (
    ".obj", ".ply", ".stl", ".glb", ".gltf", ".off", ".usd", ".usda", ".usdc", ".usdz",
)  # fmt: skip
_USD_EXTENSIONS = (".usd", ".usda", ".usdc", ".usdz")
#: Import options allowed in a file MeshRef's params.
#: up: 0 = x, 1 = y, 2 = z; repair: 1 = run :func:`repair_mesh` first;
#: ``uv`` = 1: the file's own texture coordinates are drawn (an imported scene part; see
#: :func:`load_textured_mesh`); geometry is the same either way.
FILE_PARAMS: dict[str, float] = {"target_size": 0.15, "up": 2.0, "repair": 0.0, "uv": 0.0}
_UP_AXES = {"x": 0.0, "y": 1.0, "z": 2.0}

_LRU_SIZE = 128
_lock = threading.Lock()
_memory: OrderedDict[str, trimesh.Trimesh] = OrderedDict()
_stats = {"memory_hits": 0, "disk_hits": 0, "misses": 0}


def cache_dir() -> Path:
    """``$HISS_GEN_CACHE/meshes`` (default ``~/.cache/hiss_gen/meshes``)."""
    root = os.environ.get("HISS_GEN_CACHE") or os.path.join(
        os.path.expanduser("~"), ".cache", "hiss_gen"
    )
    return Path(root) / "meshes"


def cache_info() -> dict[str, int]:
    """Counters since the last :func:`clear_cache`: ``memory_hits``, ``disk_hits``, ``misses``
    (meshes built or loaded from source) and ``size`` (entries in memory)."""
    with _lock:
        return {**_stats, "size": len(_memory)}


def clear_cache(disk: bool = False) -> None:
    """Empty the in-memory cache and reset the counters; ``disk=True`` also deletes the npz files
    of this process's cache folder."""
    with _lock:
        _memory.clear()
        for k in _stats:
            _stats[k] = 0
    if disk and cache_dir().is_dir():
        for f in cache_dir().glob("*.npz"):
            f.unlink(missing_ok=True)


_hashes: dict[tuple[str, int, int], str] = {}


def file_sha256(path) -> str:
    """sha256 hex digest of a file's bytes. Remembered per (path, size, mtime) so a large room
    mesh is not re-read for every frame; any change to the file changes the stat key."""
    p = Path(path)
    st = p.stat()
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    with _lock:
        if key in _hashes:
            return _hashes[key]
    h = hashlib.sha256()
    with open(p, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    digest = h.hexdigest()
    with _lock:
        if len(_hashes) > 4096:
            _hashes.clear()
        _hashes[key] = digest
    return digest


def mesh_key(ref: MeshRef) -> str:
    """Content hash (sha256 hex) of what ``ref`` resolves to.

    Procedural: family + sorted params + :data:`GEOMETRY_VERSION`. File: the file's sha256 (the
    stored ``ref.sha256`` if set, else the file is hashed) + sorted params + version. The same
    geometry always gives the same key, whatever the path.
    """
    params = sorted((k, float(v)) for k, v in ref.params.items())
    if ref.source == "procedural":
        content = {"v": GEOMETRY_VERSION, "family": ref.family, "params": params}
    else:
        digest = ref.sha256 or _hash_existing(ref.path)
        content = {"v": GEOMETRY_VERSION, "file_sha256": digest, "params": params}
    # repr of floats round-trips exactly, so equal params always give equal keys.
    blob = json.dumps(content, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


def _hash_existing(path) -> str:
    p = Path(path)
    if not p.is_file():
        raise AssetError(f"{p}: mesh file not found")
    return file_sha256(p)


def load_mesh(ref: MeshRef) -> trimesh.Trimesh:
    """The mesh of ``ref`` as a new ``trimesh.Trimesh`` (metres; a copy, safe to transform).

    Procedural refs call :func:`hiss_gen.assets.build_mesh`; file refs load via trimesh, check
    ``ref.sha256`` (mismatch -> AssetError naming the path) and normalise (see the module
    docstring). Results are cached in memory (LRU) and on disk (npz under :func:`cache_dir`).
    """
    if ref.source == "file":
        _verify_file(ref)
    key = mesh_key(ref)
    with _lock:
        hit = _memory.get(key)
        if hit is not None:
            _memory.move_to_end(key)
            _stats["memory_hits"] += 1
            return hit.copy()
    mesh = _read_disk(key)
    if mesh is not None:
        with _lock:
            _stats["disk_hits"] += 1
    else:
        mesh = _build(ref)
        _write_disk(key, mesh)
        with _lock:
            _stats["misses"] += 1
    with _lock:
        _memory[key] = mesh
        _memory.move_to_end(key)
        while len(_memory) > _LRU_SIZE:
            _memory.popitem(last=False)
    return mesh.copy()


def _build(ref: MeshRef) -> trimesh.Trimesh:
    if ref.source == "procedural":
        return build_mesh(ref.family, dict(ref.params))
    return _normalise(read_mesh_file(ref.path), ref)


def _verify_file(ref: MeshRef) -> None:
    p = Path(ref.path)
    if not p.is_file():
        raise AssetError(f"{p}: mesh file not found")
    if ref.sha256 is not None:
        got = file_sha256(p)
        if got != ref.sha256:
            raise AssetError(
                f"{p}: sha256 mismatch: the scene expects {ref.sha256} but the file has {got} "
                "(the file changed since it was imported; re-import it or restore the original)"
            )


def _read_disk(key: str) -> trimesh.Trimesh | None:
    f = cache_dir() / f"{key}.npz"
    if not f.is_file():
        return None
    try:
        with np.load(f) as z:
            v, fa = z["vertices"], z["faces"]
    except Exception:  # a corrupt cache entry is rebuilt, never trusted
        return None
    return trimesh.Trimesh(v, fa, process=False)


def _write_disk(key: str, mesh: trimesh.Trimesh) -> None:

    try:
        atomic_write_with(
            cache_dir() / f"{key}.npz",
            lambda tmp: np.savez(
                tmp,
                vertices=np.ascontiguousarray(mesh.vertices, dtype=np.float64),
                faces=np.ascontiguousarray(mesh.faces, dtype=np.int64),
            ),
        )
    except OSError as e:  # a read-only cache must not stop generation
        warnings.warn(f"could not write mesh cache {cache_dir()}: {e}", stacklevel=3)


# ---------------------------------------------------------------------------------------------
# Files


def read_mesh_file(path) -> trimesh.Trimesh:
    """Load a mesh file into one triangle mesh (a GLB/GLTF scene is flattened: each node's
    transform applied and all geometry concatenated). Raises AssetError naming the file when it
    is missing, has an unsupported extension, cannot be parsed, is a point cloud or is empty."""
    p = Path(path)
    if not p.is_file():
        raise AssetError(f"{p}: mesh file not found")
    ext = p.suffix.lower()
    if ext not in MESH_EXTENSIONS:
        raise AssetError(
            f"{p}: unsupported mesh format {ext or '(no extension)'!r}{closest(ext, MESH_EXTENSIONS)}; "
            f"allowed: {', '.join(MESH_EXTENSIONS)}"
        )
    if p.stat().st_size == 0:
        raise AssetError(f"{p}: empty file, not a mesh")
    try:
        if ext in _USD_EXTENSIONS:
            loaded = _read_usd(p)
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                loaded = trimesh.load(str(p), force=None, process=True)
    except AssetError:
        raise
    except Exception as e:
        raise AssetError(
            f"{p}: cannot read as {ext[1:].upper()}: {type(e).__name__}: {e}"
        ) from None
    mesh = _as_triangles(loaded, p)
    if len(mesh.faces) == 0 or len(mesh.vertices) < 3:
        raise AssetError(f"{p}: the file holds no triangles (an empty mesh)")
    if not np.isfinite(mesh.vertices).all():
        raise AssetError(f"{p}: the mesh has non-finite vertex coordinates")
    if float(mesh.extents.max()) <= 0:
        raise AssetError(f"{p}: the mesh is degenerate (zero size)")
    return mesh


def open_usd_stage(path):
    """``(stage, Usd, UsdGeom, up, meters_per_unit)`` of a USD file: ``up`` is "y" or "z" (the
    stage's up axis), the ``pxr`` modules come back for the caller's traversal. AssetError
    naming the file when usd-core is missing or the file is no USD stage."""
    try:
        from pxr import Usd, UsdGeom
    except ImportError:
        raise AssetError(
            f"{path}: reading USD needs the optional usd-core package (pip install usd-core)"
        ) from None
    stage = Usd.Stage.Open(str(path))
    if stage is None:
        raise AssetError(f"{path}: cannot open as a USD stage")
    up = "y" if str(UsdGeom.GetStageUpAxis(stage)).lower() == "y" else "z"
    return stage, Usd, UsdGeom, up, float(UsdGeom.GetStageMetersPerUnit(stage) or 1.0)


def _read_usd(p: Path) -> trimesh.Trimesh:
    """All ``UsdGeom.Mesh`` prims of a USD stage (world transforms applied, polygons fan-
    triangulated, stage units times metersPerUnit) as one z-up trimesh: a Y-up stage is turned
    to z-up here, since USD records its up axis (so leave ``up="z"`` for USD). Needs usd-core."""
    stage, Usd, UsdGeom, _, mpu = open_usd_stage(p)
    verts, faces, n = [], [], 0
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        mesh = UsdGeom.Mesh(prim)
        pts = np.asarray(mesh.GetPointsAttr().Get() or [], dtype=np.float64).reshape(-1, 3)
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get() or [], dtype=np.int64)
        idx = np.asarray(mesh.GetFaceVertexIndicesAttr().Get() or [], dtype=np.int64)
        if len(pts) == 0 or len(counts) == 0:
            continue
        m = np.asarray(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(Usd.TimeCode.Default()))
        pts = (np.c_[pts, np.ones(len(pts))] @ m)[:, :3] * mpu  # USD matrices are row-vector form
        starts = np.r_[0, np.cumsum(counts)[:-1]]
        tris = [
            (idx[s], idx[s + k], idx[s + k + 1])
            for s, c in zip(starts, counts)
            for k in range(1, c - 1)
        ]
        if mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded:
            tris = [t[::-1] for t in tris]
        verts.append(pts)
        faces.append(np.asarray(tris, dtype=np.int64).reshape(-1, 3) + n)
        n += len(pts)
    if not verts:
        raise AssetError(f"{p}: no UsdGeom.Mesh with faces in the USD stage")
    mesh = trimesh.Trimesh(np.vstack(verts), np.vstack(faces), process=True)
    if str(UsdGeom.GetStageUpAxis(stage)).upper() == "Y":  # the stage says which way is up
        mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    return mesh


def _as_triangles(loaded, p: Path) -> trimesh.Trimesh:
    if isinstance(loaded, trimesh.Scene):
        geoms = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
        if not geoms:
            kinds = sorted({type(g).__name__ for g in loaded.geometry.values()})
            found = (
                f"found only: {', '.join(kinds)}"
                if kinds
                else "nothing parsed: corrupt or not a mesh file"
            )
            raise AssetError(f"{p}: no triangle mesh in the file ({found})")
        return trimesh.util.concatenate(geoms)
    if isinstance(loaded, trimesh.PointCloud):
        raise AssetError(
            f"{p}: a point cloud ({len(loaded.vertices)} points, no faces), not a mesh"
        )
    if isinstance(loaded, trimesh.Trimesh):
        return trimesh.Trimesh(loaded.vertices, loaded.faces, process=True)
    raise AssetError(f"{p}: not a triangle mesh (trimesh read a {type(loaded).__name__})")


def _file_params(ref: MeshRef) -> dict[str, float]:
    for k in ref.params:
        if k not in FILE_PARAMS:
            raise AssetError(
                f"{ref.path}: unknown mesh import parameter {k!r}{closest(k, FILE_PARAMS)}; "
                f"allowed: {', '.join(FILE_PARAMS)}"
            )
    p = {**FILE_PARAMS, **ref.params}
    if not p["target_size"] > 0:
        raise AssetError(f"{ref.path}: target_size must be > 0 metres, got {p['target_size']!r}")
    if p["up"] not in (0.0, 1.0, 2.0):
        raise AssetError(f"{ref.path}: up must be 0 (x), 1 (y) or 2 (z), got {p['up']!r}")
    if p["repair"] not in (0.0, 1.0):
        raise AssetError(f"{ref.path}: repair must be 0 or 1, got {p['repair']!r}")
    return p


def _normalise(mesh: trimesh.Trimesh, ref: MeshRef) -> trimesh.Trimesh:
    p = _file_params(ref)
    if p["repair"]:
        mesh = repair_mesh(mesh, ref.path)
    mesh = mesh.copy()
    up = int(p["up"])
    if up == 1:  # y-up (glTF, most DCC exports): rotate +y onto +z
        mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    elif up == 0:  # x-up: rotate +x onto +z
        mesh.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [0, 1, 0]))
    mesh.apply_scale(p["target_size"] / float(mesh.extents.max()))
    lo, hi = mesh.bounds
    mesh.apply_translation([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    if mesh.is_watertight and mesh.volume < 0:
        mesh.invert()
    return mesh


def load_textured_mesh(ref: MeshRef) -> trimesh.Trimesh:
    """The mesh of a file ``ref`` with the file's vertices kept as they are (no merging), so its
    per-vertex UVs (``mesh.visual.uv``, (N, 2), v = 0 at the image's bottom) and normals
    (``mesh.vertex_normals``) stay aligned; normalised exactly as :func:`load_mesh` (same
    bounds, so the same placement). Not cached here: the renderers' MeshCache holds it."""
    _verify_file(ref)
    p = Path(ref.path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            loaded = trimesh.load(str(p), force="mesh", process=False)
    except Exception as e:
        raise AssetError(
            f"{p}: cannot read as {p.suffix[1:].upper()}: {type(e).__name__}: {e}"
        ) from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise AssetError(f"{p}: no triangle mesh in the file")
    loaded.vertex_normals  # noqa: B018  (read now, so that the transforms below carry them)
    return _normalise(loaded, ref)


def import_mesh_file(path, target_size: float = 0.15, up: str = "z") -> MeshRef:
    """Validate a mesh file and make a MeshRef for it.

    The file must load to a non-empty triangle mesh (AssetError naming the file otherwise). The
    ref stores the absolute path, the sha256 of the bytes and the import options: ``target_size``
    metres (largest bounding-box extent after scaling) and ``up`` (the file's up axis, "x", "y"
    or "z", stored as 0, 1, 2; USD stages declare theirs and are already z-up when read, so
    keep "z" for them). :func:`load_mesh` of the ref is base-at-z=0 and centred in x/y.
    """
    p = Path(path)
    if up not in _UP_AXES:
        raise AssetError(f"{p}: unknown up axis {up!r}; allowed: x, y, z")
    if not target_size > 0:
        raise AssetError(f"{p}: target_size must be > 0 metres, got {target_size!r}")
    read_mesh_file(p)
    return MeshRef(
        source="file",
        path=str(p.resolve()),
        sha256=file_sha256(p),
        params={"target_size": float(target_size), "up": _UP_AXES[up]},
    )


def import_folder(
    folder, target_size: float = 0.15, skip_broken: bool = False, up: str = "z"
) -> list[MeshRef]:
    """MeshRefs for every mesh file (by :data:`MESH_EXTENSIONS`) in ``folder``, sorted by name.

    A broken file raises AssetError naming it, or with ``skip_broken=True`` is skipped with a
    warning. An empty folder (no mesh files) is an error too.
    """
    d = Path(folder)
    if not d.is_dir():
        raise AssetError(f"{d}: mesh folder not found")
    files = sorted(f for f in d.iterdir() if f.is_file() and f.suffix.lower() in MESH_EXTENSIONS)
    if not files:
        raise AssetError(f"{d}: no mesh files ({', '.join(MESH_EXTENSIONS)}) in the folder")
    refs = []
    for f in files:
        try:
            refs.append(import_mesh_file(f, target_size=target_size, up=up))
        except AssetError as e:
            if not skip_broken:
                raise
            warnings.warn(f"skipping broken mesh: {e}", stacklevel=2)
    return refs


def repair_mesh(mesh, path) -> object:
    """What trimesh can fix, in place on a copy: merged vertices, degenerate and duplicate faces
    dropped, consistent winding, outward normals, holes filled. Returns the repaired
    ``trimesh.Trimesh``; AssetError naming ``path`` when nothing with a volume is left."""
    m = mesh.copy()
    m.merge_vertices()
    m.update_faces(m.nondegenerate_faces())
    m.update_faces(m.unique_faces())
    m.remove_unreferenced_vertices()
    if len(m.faces) == 0:
        raise AssetError(f"{path}: no usable triangles (all degenerate)")
    with np.errstate(invalid="ignore", divide="ignore"):  # a flat mesh: refused just below
        trimesh.repair.fix_winding(m)
        if not m.is_watertight:
            trimesh.repair.fill_holes(m)
        trimesh.repair.fix_inversion(m)
        try:
            hull_vol = float(m.convex_hull.volume)
        except Exception:  # qhull fails on flat or collinear input
            hull_vol = 0.0
    if not hull_vol > 1e-9 * float(m.extents.max()) ** 3:
        raise AssetError(
            f"{path}: the mesh is flat (it encloses no volume even as its convex "
            "hull), so it cannot be dropped as an object"
        )
    return m
