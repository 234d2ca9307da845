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

Materials (issue 13). A file whose meshes carry materials (GLB/glTF: PBR metallic-roughness,
``KHR_materials_transmission`` and ``KHR_materials_ior``; OBJ: its MTL colours and diffuse
maps) keeps its look: :func:`import_parts` splits the scene into one part per material, each a
:class:`Shape` with its own :class:`Material` (:func:`hiss_gen.assets.materials.imported_material`:
T when transmissive or alpha-blended, S when metallic, else D) and maps (:class:`SurfaceMaps`).
Parts are baked into the mesh cache as GLB files holding positions, normals and UVs in the
room frame, named by the sha256 of their bytes (``imported/{sha256}.glb``), their images into
the texture cache by content hash
(:func:`hiss_gen.assets.textures.store_image`); the Scene JSON names both by hash, so it
re-renders the frame exactly. A file without materials stays one grey diffuse shape.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import trimesh

from hiss_gen.errors import AssetError, ConfigError
from hiss_gen.assets import diffuse_material, load_mesh
from hiss_gen.assets.materials import imported_material
from hiss_gen.assets.meshes import (
    MESH_EXTENSIONS,
    cache_dir,
    file_sha256,
    open_usd_stage,
    read_mesh_file,
)
from hiss_gen.assets.textures import open_image, srgb_to_linear, store_image
from hiss_gen.compose.raycast import upward_hits
from hiss_gen.compose.supports import floor_height
from hiss_gen.io import atomic_write_bytes
from hiss_gen.io import safe_name
from hiss_gen.spec import MeshRef, Pose, Shape, SurfaceMaps

USD_EXTENSIONS: tuple[str, ...] = (".usd", ".usda", ".usdc", ".usdz")
#: Formats read with their materials (trimesh scene graph).
MATERIAL_EXTENSIONS: tuple[str, ...] = (".glb", ".gltf", ".obj")

_UP = {"x": 0.0, "y": 1.0, "z": 2.0}


def read_usd(path) -> tuple[trimesh.Trimesh, str, float]:
    """Triangles of every mesh prim of a USD stage in stage units, with the stage's up axis
    ("y" or "z") and metersPerUnit. AssetError if usd-core is missing or there is no mesh."""
    stage, Usd, UsdGeom, up, mpu = open_usd_stage(path)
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

    sha = file_sha256(path)
    mesh, up, mpu = read_usd(path)
    out = cache_dir() / "usd" / f"{sha}.ply"
    if not out.is_file():
        atomic_write_bytes(out, mesh.export(file_type="ply"))
    return out, up, mpu


def load_external_shapes(recipe):
    """The external scene of ``recipe`` as ``(shapes, mesh)``: its shell :class:`Shape` list and
    the whole mesh in the room frame, floor surface at z = 0. A file with materials (see
    :func:`has_materials`) gives one shape per material; any other one grey diffuse shape."""

    src = recipe.resolve(recipe.external_mesh)
    if src.is_file() and has_materials(src):
        up, scale = recipe.up_axis, recipe.scale
        if src.suffix.lower() in USD_EXTENSIONS:  # the stage declares its up axis and units
            _, up, mpu = usd_geometries(src)
            scale *= mpu
        return import_parts(src, up, scale)
    ref, mesh = load_external(recipe)
    # Room frame: centred in x/y (load_mesh did that) and the floor surface at z = 0 (the top of
    # a floor slab, found by detect-like clustering, not the slab's underside).
    z_floor = floor_height(mesh)
    mesh.apply_translation((0.0, 0.0, -z_floor))
    shape = Shape(
        name="external",
        mesh=ref,
        pose=Pose(position=(0.0, 0.0, -z_floor)),
        material=diffuse_material(None),
    )
    return [shape], mesh


def load_external(recipe) -> tuple["object", "trimesh.Trimesh"]:
    """The external mesh of ``recipe`` as (Shape-ready MeshRef, mesh in the room frame)."""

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
        allowed = ", ".join(
            dict.fromkeys(MESH_EXTENSIONS + USD_EXTENSIONS)
        )  # MESH_EXTENSIONS holds USD too
        raise ConfigError(f"{where}: unsupported format {ext!r} of {src}; allowed: {allowed}")
    raw = read_mesh_file(path)
    target = scale * float(raw.extents.max())
    ref = MeshRef(
        source="file",
        path=str(Path(path).resolve()),
        sha256=file_sha256(path),
        params={"target_size": target, "up": _UP[up]},
    )
    return ref, load_mesh(ref)


def clearances(mesh: trimesh.Trimesh, supports, samples: int = 3) -> list[float]:
    """Free height above each support (m): the nearest surface straight above a
    ``samples`` x ``samples`` grid over its rectangle (inf if nothing is above)."""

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


# ---------------------------------------------------------------------------------------------
# Scenes with materials: one part per material


def _gltf_extensions(path: Path) -> list[dict]:
    """The ``materials`` array of a GLB/glTF file's JSON (for the extensions trimesh drops:
    transmission, ior); [] for other files or when unreadable."""
    import json
    import struct

    try:
        if path.suffix.lower() == ".glb":
            b = path.read_bytes()
            n = struct.unpack("<I", b[12:16])[0]
            doc = json.loads(b[20 : 20 + n])
        elif path.suffix.lower() == ".gltf":
            doc = json.loads(path.read_text())
        else:
            return []
    except (OSError, ValueError, struct.error):
        return []
    mats = doc.get("materials", [])
    return mats if isinstance(mats, list) else []


def _by_name(gltf_mats: list[dict]) -> dict[str, dict]:
    names = [m.get("name") for m in gltf_mats if isinstance(m, dict)]
    return {
        m["name"]: m
        for m in gltf_mats
        if isinstance(m, dict) and m.get("name") and names.count(m["name"]) == 1
    }


def _factor(v, default: float) -> float:
    return default if v is None else float(np.asarray(v, dtype=np.float64).ravel()[0])


def _rgba01(c, default=(1.0, 1.0, 1.0, 1.0)) -> np.ndarray:
    """trimesh colour (uint8 0..255 or float 0..1, RGB or RGBA) -> float RGBA in [0, 1]."""
    if c is None:
        return np.asarray(default, dtype=np.float64)
    a = np.asarray(c).ravel()
    a = a / 255.0 if a.dtype.kind in "ui" else a.astype(np.float64)
    return np.r_[a[:3], a[3] if len(a) > 3 else 1.0]


def _mean_lum(img, factor_rgb) -> float:
    """Mean linear luminance of a base colour: sRGB texture (Pillow image) x factor."""

    if img is None:
        c = np.asarray(factor_rgb)
    else:
        small = img.convert("RGB").resize((32, 32))
        c = (
            srgb_to_linear(np.asarray(small, dtype=np.float64) / 255.0).reshape(-1, 3).mean(0)
            * factor_rgb
        )
    return float(c @ np.array([0.2126, 0.7152, 0.0722]))


def part_material(visual, where: str, ext: dict[str, dict], images: dict, thin: bool):
    """The :class:`Material` of one trimesh visual (a PBR, simple or colour visual).

    ``ext`` maps glTF material names to their JSON (for transmission and ior); ``images``
    memoises stored images by ``id`` of the Pillow image (each stored once)."""
    from trimesh.visual.material import PBRMaterial, SimpleMaterial

    def img(im, kind):
        if im is None:
            return None
        if id(im) not in images:
            images[id(im)] = store_image(im, name=f"{where}:{kind}")
        return images[id(im)]

    mat = getattr(visual, "material", None)
    if isinstance(mat, SimpleMaterial) and not isinstance(mat, PBRMaterial):
        # OBJ/MTL: Kd (sRGB 8-bit in trimesh), or map_Kd alone when there is one (as Blender's
        # importer reads it: exporters write a placeholder Kd beside a map); no metal, rough
        kd = np.ones(3) if mat.image is not None else srgb_to_linear(_rgba01(mat.diffuse)[:3])
        maps = SurfaceMaps(base_color=img(mat.image, "map_Kd"), source=str(mat.name or ""))
        return imported_material(
            maps, kd, roughness=0.8, thin=thin, mean_albedo=_mean_lum(mat.image, kd)
        )
    if isinstance(mat, PBRMaterial):
        j = ext.get(str(mat.name), {}) if mat.name else {}
        x = j.get("extensions", {}) if isinstance(j, dict) else {}
        base = _rgba01(mat.baseColorFactor)
        mode = str(mat.alphaMode or "OPAQUE").lower()
        emissive = np.asarray(
            mat.emissiveFactor if mat.emissiveFactor is not None else (0, 0, 0), dtype=np.float64
        )
        maps = SurfaceMaps(
            base_color=img(mat.baseColorTexture, "baseColor"),
            metallic_roughness=img(mat.metallicRoughnessTexture, "metallicRoughness"),
            normal=img(mat.normalTexture, "normal"),
            normal_scale=float(
                ((j.get("normalTexture") or {}).get("scale", 1.0)) if isinstance(j, dict) else 1.0
            ),
            emissive=tuple(float(c) for c in np.clip(emissive[:3], 0, None)),
            emissive_map=img(mat.emissiveTexture, "emissive"),
            # glTF defaults: metallic 1, roughness 1 when the factor is absent
            metallic=float(np.clip(_factor(mat.metallicFactor, 1.0), 0, 1)),
            transmission=float(
                np.clip(
                    (x.get("KHR_materials_transmission") or {}).get("transmissionFactor", 0.0), 0, 1
                )
            ),
            alpha=float(np.clip(base[3], 0, 1)),
            alpha_mode=mode if mode in ("opaque", "mask", "blend") else "opaque",
            alpha_cutoff=_factor(mat.alphaCutoff, 0.5),
            source=str(mat.name or ""),
        )
        ior = float((x.get("KHR_materials_ior") or {}).get("ior", 1.5))
        return imported_material(
            maps,
            base[:3],
            roughness=_factor(mat.roughnessFactor, 1.0),
            ior=ior,
            thin=thin,
            mean_albedo=_mean_lum(mat.baseColorTexture, base[:3]),
        )
    # no material: colour visuals (their main colour, sRGB) or trimesh's default grey

    albedo = diffuse_material(None).albedo
    if getattr(visual, "kind", None) in ("vertex", "face"):
        albedo = srgb_to_linear(_rgba01(visual.main_color)[:3])
    return imported_material(SurfaceMaps(metallic=0.0), albedo, roughness=1.0, thin=thin)


def has_materials(path) -> bool:
    """Whether a mesh file is read with its materials (GLB/glTF/OBJ with a material or UVs; a
    USD stage with a UsdPreviewSurface bound to a mesh)."""
    p = Path(path)
    if p.suffix.lower() in USD_EXTENSIONS:
        return any(getattr(g.visual, "material", None) is not None for g in usd_geometries(p)[0])
    if p.suffix.lower() not in MATERIAL_EXTENSIONS:
        return False
    return any(getattr(g.visual, "kind", None) == "texture" for g in _geometries(p))


# -- USD: UsdPreviewSurface materials --------------------------------------------------------


def _usd_image(shader_input, where: str):
    """The Pillow image of the UsdUVTexture connected to a UsdPreviewSurface input, or None.
    Read through USD's asset resolver (so images inside a .usdz work)."""
    import io

    from PIL import Image

    if not shader_input or not shader_input.HasConnectedSource():
        return None
    src = shader_input.GetConnectedSource()[0]
    from pxr import Ar, UsdShade

    tex = UsdShade.Shader(src.GetPrim())
    f = tex.GetInput("file")
    asset = f.Get() if f else None
    if asset is None:
        return None
    resolved = asset.resolvedPath or asset.path
    try:
        buf = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(resolved)).GetBuffer()
        with Image.open(io.BytesIO(bytes(buf))) as im:
            im.load()
            return im.copy()
    except Exception:
        return open_image(resolved)  # AssetError naming the file if it cannot be read


def _usd_material(prim, cache: dict):
    """(trimesh PBRMaterial, extensions dict) of the UsdPreviewSurface bound to ``prim``; None
    when there is none. ``cache`` memoises by material path."""
    from pxr import UsdShade
    from trimesh.visual.material import PBRMaterial

    mat = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()[0]
    if not mat:
        return None
    key = str(mat.GetPath())
    if key in cache:
        return cache[key]
    shader = mat.ComputeSurfaceSource()[0]
    if not shader or shader.GetIdAttr().Get() != "UsdPreviewSurface":
        cache[key] = None
        return None

    def val(name, default):
        i = shader.GetInput(name)
        v = i.Get() if i and not i.HasConnectedSource() else None
        return default if v is None else v

    def inp(name):
        return shader.GetInput(name)

    textured = bool(inp("diffuseColor") and inp("diffuseColor").HasConnectedSource())
    diffuse = [
        float(c) for c in val("diffuseColor", (1.0, 1.0, 1.0) if textured else (0.18, 0.18, 0.18))
    ]
    opacity = float(val("opacity", 1.0))
    threshold = float(val("opacityThreshold", 0.0))
    see_through = opacity < 1.0 or bool(inp("opacity") and inp("opacity").HasConnectedSource())
    mode = ("MASK" if threshold > 0 else "BLEND") if see_through else "OPAQUE"
    use_metal = int(val("useSpecularWorkflow", 0)) == 0
    m = PBRMaterial(
        name=key,
        baseColorFactor=[*diffuse, min(opacity, 1.0)],
        baseColorTexture=_usd_image(inp("diffuseColor"), key),
        metallicFactor=float(val("metallic", 0.0)) if use_metal else 0.0,
        roughnessFactor=float(val("roughness", 0.5)),
        normalTexture=_usd_image(inp("normal"), key),
        emissiveFactor=[float(c) for c in val("emissiveColor", (0.0, 0.0, 0.0))],
        emissiveTexture=_usd_image(inp("emissiveColor"), key),
        alphaMode=mode,
        alphaCutoff=threshold if mode == "MASK" else None,
    )
    ext = {"extensions": {"KHR_materials_ior": {"ior": float(val("ior", 1.5))}}}
    cache[key] = (m, ext)
    return cache[key]


_usd_memo: dict = {}  # (path, sha256) -> result: a stage is parsed once per process


def usd_geometries(path) -> tuple[list[trimesh.Trimesh], str, float]:
    """Memoised :func:`read_usd_geometries` (copies of the meshes)."""

    key = (str(Path(path).resolve()), file_sha256(path))
    if key not in _usd_memo:
        if len(_usd_memo) > 4:
            _usd_memo.clear()
        _usd_memo[key] = read_usd_geometries(path)
    geoms, up, mpu = _usd_memo[key]
    return [g.copy() for g in geoms], up, mpu


def read_usd_geometries(path) -> tuple[list[trimesh.Trimesh], str, float]:
    """Every ``UsdGeom.Mesh`` of a USD stage as a trimesh in stage units with world transforms
    applied, its ``st`` texture coordinates (vertex or faceVarying; faces unshared per corner)
    and bound UsdPreviewSurface as a trimesh PBRMaterial; with the stage's up axis and
    metersPerUnit. AssetError if usd-core is missing or the stage has no mesh."""
    stage, Usd, UsdGeom, up, mpu = open_usd_stage(path)
    xf_cache, mats, out = UsdGeom.XformCache(), {}, []
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        m = UsdGeom.Mesh(prim)
        pts, counts, index = (
            m.GetPointsAttr().Get(),
            m.GetFaceVertexCountsAttr().Get(),
            m.GetFaceVertexIndicesAttr().Get(),
        )
        if pts is None or counts is None or index is None or len(pts) == 0:
            continue
        pts = np.asarray(pts, dtype=np.float64)
        xf = np.asarray(xf_cache.GetLocalToWorldTransform(prim), dtype=np.float64)
        pts = (np.c_[pts, np.ones(len(pts))] @ xf)[:, :3]  # USD: row vectors, p @ M
        index = np.asarray(index, dtype=np.int64)
        counts = np.asarray(counts, dtype=np.int64)
        starts = np.r_[0, np.cumsum(counts)[:-1]]
        tris = np.asarray(
            [(s0, s0 + k, s0 + k + 1) for s0, c in zip(starts, counts) for k in range(1, c - 1)],
            dtype=np.int64,
        ).reshape(-1, 3)  # corner ids
        if len(tris) == 0:
            continue
        if m.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded:
            tris = tris[:, ::-1]
        uv = np.zeros((len(index), 2))
        pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar("st")
        if pv and pv.HasValue():
            st = np.asarray(pv.ComputeFlattened(), dtype=np.float64).reshape(-1, 2)
            interp = pv.GetInterpolation()
            if interp == UsdGeom.Tokens.faceVarying and len(st) == len(index):
                uv = st
            elif interp in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying) and len(st) == len(pts):
                uv = st[index]
        got = _usd_material(prim, mats)
        g = trimesh.Trimesh(pts[index], tris, process=False)
        g.visual = trimesh.visual.TextureVisuals(uv=uv, material=got[0] if got else None)
        g.metadata["hiss_ext"] = got[1] if got else {}
        out.append(g)
    if not out:
        raise AssetError(f"{path}: no UsdGeom.Mesh with faces in the stage")
    return out, up, mpu


def _geometries(p: Path) -> list[trimesh.Trimesh]:
    import warnings

    if p.suffix.lower() in USD_EXTENSIONS:
        return usd_geometries(p)[0]

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            loaded = trimesh.load(str(p), force="scene", process=False)
        for g in loaded.geometry.values():
            if isinstance(g, trimesh.Trimesh) and "vertex_normals" not in g._cache.cache:
                # no NORMAL in the file: glTF 2.0 (3.7.2.1) wants flat normals, not trimesh's
                # average over shared corners (up to 55 degrees off a box's faces; Mitsuba and
                # Cycles then shade such walls differently). trimesh keeps a file's normals in
                # its cache and has no public "normals were given" flag.
                g.unmerge_vertices()
        geoms = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh) and len(g.faces)]
    except Exception as e:
        raise AssetError(
            f"{p}: cannot read as {p.suffix[1:].upper()}: {type(e).__name__}: {e}"
        ) from None
    if not geoms:
        raise AssetError(f"{p}: no triangle mesh in the file")
    return geoms


def _room_transform(verts: np.ndarray, up: str, scale: float) -> np.ndarray:
    """(4, 4) file -> room frame: up axis to +z, ``scale`` (file units -> m), centred in x/y and
    lowest point at z = 0 (the floor surface is found afterwards)."""
    m = np.eye(4)
    if up == "y":
        m = trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])
    elif up == "x":
        m = trimesh.transformations.rotation_matrix(-np.pi / 2, [0, 1, 0])
    m = np.diag([scale, scale, scale, 1.0]) @ m
    v = verts @ m[:3, :3].T
    lo, hi = v.min(0), v.max(0)
    m[:3, 3] = [-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]]
    return m


def _concat(geoms) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (N, 3) and faces (M, 3) of several meshes as one (vertices not merged)."""
    off = np.cumsum([0] + [len(g.vertices) for g in geoms])[:-1]
    return (
        np.vstack([np.asarray(g.vertices, dtype=np.float64) for g in geoms]),
        np.vstack([np.asarray(g.faces, dtype=np.int64) + o for g, o in zip(geoms, off)]),
    )


def _uv(g) -> np.ndarray:
    """(N, 2) texture coordinates of a mesh (its first set; zeros when it has none)."""
    uv = getattr(g.visual, "uv", None)
    if uv is None or len(uv) != len(g.vertices):
        return np.zeros((len(g.vertices), 2))
    return np.asarray(uv, dtype=np.float64)


def import_parts(src: Path, up: str, scale: float):
    """Bake a scene file with materials into per-material parts.

    Returns ``(shapes, room_mesh)``: one :class:`Shape` per material (file MeshRef of its baked
    part, ``uv`` flag set; pose = the part's offset in the room frame) and the whole scene as
    one trimesh in the room frame with the floor surface at z = 0 (for support detection)."""
    import hashlib

    geoms = _geometries(src)
    ext = _by_name(_gltf_extensions(src))
    for g in geoms:  # USD materials carry theirs (ior)
        if g.metadata.get("hiss_ext") and getattr(g.visual, "material", None) is not None:
            ext[str(g.visual.material.name)] = g.metadata["hiss_ext"]
    # one part per distinct material (equal materials of several nodes merge), in file order
    images: dict = {}
    groups: dict = {}
    for g in geoms:
        groups.setdefault(part_material(g.visual, src.name, ext, images, thin=False), []).append(g)
    allv, allf = _concat(geoms)
    to_room = _room_transform(allv, up, scale)
    whole = trimesh.Trimesh(trimesh.transform_points(allv, to_room), allf, process=True)
    z_floor = floor_height(whole)
    whole.apply_translation((0.0, 0.0, -z_floor))
    to_room[2, 3] -= z_floor
    shapes = []
    for k, (mat, gs) in enumerate(groups.items()):
        v, f = _concat(gs)
        v = trimesh.transform_points(v, to_room)
        n = (
            np.vstack([g.vertex_normals for g in gs]) @ to_room[:3, :3].T
        )  # uniform scale: renormalise
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        uv = np.vstack([_uv(g) for g in gs])
        lo, hi = v.min(0), v.max(0)
        offset = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
        if (
            mat.cls == "T"
            and not mat.thin
            and not trimesh.Trimesh(v, f, process=True).is_watertight
        ):
            mat = mat.model_copy(update={"thin": True})  # a glass sheet, not a solid
        mesh = trimesh.Trimesh(
            v - offset,
            f,
            vertex_normals=n,
            process=False,
            visual=trimesh.visual.TextureVisuals(uv=uv),
        )
        data = mesh.export(file_type="glb")
        # content-addressed: a part file never changes under a Scene JSON that names it
        part = cache_dir() / "imported" / f"{hashlib.sha256(data).hexdigest()}.glb"
        if not part.is_file():
            atomic_write_bytes(part, data)
        target = float(read_mesh_file(part).extents.max())
        ref = MeshRef(
            source="file",
            path=str(part.resolve()),
            sha256=file_sha256(part),
            params={"target_size": target, "up": 2.0, "uv": 1.0},
        )
        label = safe_name(mat.maps.source)[:24] if mat.maps.source else "part"
        shapes.append(
            Shape(
                name=f"external_{k:03d}_{label}",
                mesh=ref,
                pose=Pose(position=tuple(float(c) for c in offset)),
                material=mat,
            )
        )
    return shapes, whole
