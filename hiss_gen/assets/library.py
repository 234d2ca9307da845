"""Object libraries: folders of user meshes (``objects_from``) with optional sidecar YAML.

Layout. Every mesh file (GLB/GLTF/OBJ/PLY/STL/OFF/USD, by :data:`MESH_EXTENSIONS`) anywhere
under the folder is one object. A file directly in the folder is its own category (its stem);
a file in a subfolder belongs to the category named by the first subfolder, so DREDS/GraspNet-
like trees (``mugs/a.obj``, ``mugs/b.obj``, ``bottles/...``) work as they are.

Sidecars (all optional; same fields, every field optional):

* ``_folder.yaml`` in any folder: defaults for every mesh below it (a nearer folder's file wins);
* ``<stem>.yaml`` beside ``<stem>.glb``: that mesh only (wins over the folders').

Fields: ``class`` (S, T or D), ``material`` (a preset name of ``materials/``, or ``keep`` for the
mesh's own materials), ``size`` (the real largest extent in metres, a number or ``[lo, hi]``)
or ``scale`` (file units -> metres, a number or ``[lo, hi]``, e.g. 0.001 for millimetres),
``category`` (a name), ``weight`` (relative count weight, >= 0; 0 leaves the mesh out) and
``up`` (the file's up axis x, y or z; default y for glTF/GLB, which are y-up by spec, else z).

Class rule without a sidecar class: the class of ``material`` (a preset has one); with
``material: keep`` the mesh's own materials (metallic > 0.5 -> S, alpha blend or alpha < 0.5
-> T, else D); with neither, the object draws its class from the recipe's ``objects.classes``
and its material from that class's presets, like a procedural object (DREDS does the same to
its CAD models). ``keep`` is recorded as data (``Material.preset == "keep"``, bsdf and values
of the nearest built-in preset of the class: S polished_steel, T clear_glass, D plastic_matte
with the mesh's base colour) until the renderers read a mesh's own PBR materials.

Meshes are checked when the library is loaded and repaired the way trimesh can (merged
vertices, degenerate and duplicate faces dropped, winding and inverted normals fixed, holes
filled; the same repair runs whenever the mesh is loaded, see ``repair`` in
:data:`hiss_gen.assets.meshes.FILE_PARAMS`). A mesh that cannot be read, has more than
:data:`MAX_FACES` faces, or encloses no volume even after repair is refused: AssetError naming
the file (exit 2 at the command line), before anything is written. Collision shapes of library
meshes are CoACD decompositions cached on disk by the mesh's content hash
(:mod:`hiss_gen.physics.collision`).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, field_validator

from hiss_gen.errors import AssetError, ConfigError, closest
from hiss_gen.io import load_yaml, read_text_file
from hiss_gen.spec import Material, MeshRef
from hiss_gen.assets.materials import list_presets, load_preset, sample_material
from hiss_gen.assets.meshes import MESH_EXTENSIONS, file_sha256, read_mesh_file, repair_mesh

FOLDER_SIDECAR = "_folder.yaml"
#: Most faces a library mesh may have (decimate bigger ones first, e.g. Blender's Decimate).
MAX_FACES = 500_000
#: Nearest built-in preset per class for ``material: keep``.
KEEP_PRESETS = {"S": "polished_steel", "T": "clear_glass", "D": "plastic_matte"}
_Y_UP = (".glb", ".gltf")


def _range(v: Any):
    if isinstance(v, bool) or v is None:
        raise ValueError(f"expected a number or [lo, hi], got {v!r}")
    if isinstance(v, (int, float)):
        v = [v, v]
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise ValueError(f"expected a number or a [lo, hi] list, got {v!r}")
    lo, hi = float(v[0]), float(v[1])
    if not (0 < lo <= hi) or not np.isfinite(hi):
        raise ValueError(f"needs 0 < lo <= hi, got [{lo:g}, {hi:g}]")
    return (lo, hi)


Range = Annotated[tuple[float, float], BeforeValidator(_range)]


class Sidecar(BaseModel):
    """One sidecar YAML (see the module docstring); unknown fields are errors."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, populate_by_name=True, allow_inf_nan=False
    )

    cls: Literal["S", "T", "D"] | None = Field(None, alias="class")
    material: str | None = None
    size: Range | None = None
    scale: Range | None = None
    category: str | None = None
    weight: Annotated[float, Field(ge=0.0)] | None = None
    up: Literal["x", "y", "z"] | None = None

    @field_validator("material")
    @classmethod
    def _preset(cls, v):
        if v is None or v == "keep":
            return v

        names = list_presets()
        if v not in names:
            raise ValueError(
                f"unknown material preset {v!r}{closest(v, names)}; allowed: keep, "
                f"{', '.join(names)}"
            )
        return v

    @field_validator("category")
    @classmethod
    def _category(cls, v):
        if v is not None and not slug(v):
            raise ValueError(f"category {v!r} has no letters or digits")
        return v


@dataclass(frozen=True)
class LibraryItem:
    """One library mesh, resolved: ``ref`` (file MeshRef without ``target_size``; sha256, up
    axis and repair set), ``category``, ``cls`` (None: drawn by the recipe), ``material`` (a
    preset, ``keep`` or None: drawn by class), ``size`` / ``scale`` ranges (None: unset),
    ``weight``, ``extent`` (largest bounding-box extent in file units, after the up turn) and
    ``base_color`` (linear RGB of the mesh's own main material, or None)."""

    path: Path
    ref: MeshRef
    category: str
    cls: str | None
    material: str | None
    size: tuple[float, float] | None
    scale: tuple[float, float] | None
    weight: float
    extent: float
    base_color: tuple[float, float, float] | None = None

    def target_size(self, rng: np.random.Generator, default: tuple[float, float]) -> float:
        """Draw the object's largest extent in metres: ``size``, else ``scale`` x extent, else
        uniform in ``default`` (the recipe's ``objects.import_size``)."""
        if self.size is not None:
            return float(rng.uniform(*self.size))
        if self.scale is not None:
            return float(rng.uniform(*self.scale)) * self.extent
        return float(rng.uniform(*default))


def slug(name: str) -> str:
    """``name`` lower-cased with every run of characters outside [a-z0-9] replaced by ``_``."""
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


def read_sidecar(path: Path) -> Sidecar:
    """Parse and validate one sidecar; AssetError naming the file, the field and what it
    allows."""
    try:
        data = load_yaml(read_text_file(path, "sidecar"), path) or {}
    except ConfigError as e:
        raise AssetError(str(e)) from None
    if not isinstance(data, dict):
        raise AssetError(f"{path}: a sidecar must be a YAML mapping, got {type(data).__name__}")
    try:
        return Sidecar.model_validate(data)
    except ValidationError as e:
        allowed = ["class", "material", "size", "scale", "category", "weight", "up"]
        msgs = []
        for err in e.errors():
            field = ".".join(str(x) for x in err["loc"]) or "(top level)"
            if err["type"] == "extra_forbidden":
                msgs.append(
                    f"unknown field {field!r}{closest(field, allowed)}; allowed: "
                    f"{', '.join(allowed)}"
                )
            else:
                msg = err["msg"].removeprefix("Value error, ")
                if err["type"] == "literal_error":
                    msg += f", got {err.get('input')!r}"
                msgs.append(f"field {'class' if field == 'cls' else field!r}: {msg}")
        raise AssetError(f"{path}: invalid sidecar: " + "; ".join(msgs)) from None


def _merge(*cars: Sidecar | None) -> dict:
    out: dict = {}
    for c in cars:  # later ones win: root folder, ..., nearest folder, the file's own
        if c is not None:
            out.update({k: getattr(c, k) for k in c.model_fields_set})
    return out


_LOADED: dict[tuple, list] = {}


def load_library(folder, check: bool = True) -> list[LibraryItem]:
    """Every mesh of the library ``folder`` (sorted by relative path) with its merged sidecar
    settings. ``check``: read and repair every mesh now (refusing broken ones, see the module
    docstring); the item order and content do not depend on the file system's listing order.
    Remembered per process while no file of the folder changes (size, mtime), so composing many
    scenes reads the library once. Raises AssetError naming the folder or file on any problem."""
    root = Path(folder)
    if not root.is_dir():
        raise AssetError(f"{root}: objects_from folder not found (or not a folder)")
    root = root.resolve()
    stamp = tuple(
        (str(p), p.stat().st_size, p.stat().st_mtime_ns)
        for p in sorted(root.rglob("*"))
        if p.is_file()
    )
    key = (str(root), check, stamp)
    if key not in _LOADED:
        if len(_LOADED) > 8:
            _LOADED.clear()
        _LOADED[key] = _load(root, check)
    return list(_LOADED[key])


def _load(root: Path, check: bool) -> list[LibraryItem]:

    folder_cars: dict[Path, Sidecar | None] = {}
    items = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        d = Path(dirpath)
        folder_cars[d] = read_sidecar(d / FOLDER_SIDECAR) if FOLDER_SIDECAR in filenames else None
        meshes = sorted(f for f in filenames if Path(f).suffix.lower() in MESH_EXTENSIONS)
        stems: dict[str, str] = {}
        for f in meshes:
            s = Path(f).stem
            if s in stems and f"{s}.yaml" in filenames:
                raise AssetError(
                    f"{d / (s + '.yaml')}: sidecar is ambiguous: both {stems[s]} and "
                    f"{f} have the stem {s!r}; rename one of them"
                )
            stems[s] = f
        for f in sorted(filenames):
            if f.endswith((".yaml", ".yml")) and f != FOLDER_SIDECAR and Path(f).stem not in stems:
                raise AssetError(
                    f"{d / f}: sidecar without a mesh: no mesh file named "
                    f"{Path(f).stem}.* here{closest(Path(f).stem, list(stems))}; "
                    f"sidecars are <mesh stem>.yaml or {FOLDER_SIDECAR}"
                )
        chain = [folder_cars[p] for p in reversed([d, *d.parents]) if p in folder_cars]
        for f in meshes:
            path = d / f
            own = path.with_suffix(".yaml")
            s = _merge(*chain, read_sidecar(own) if own.is_file() else None)
            where = own if own.is_file() else (d / FOLDER_SIDECAR)
            rel = path.relative_to(root)
            category = slug(
                s.get("category") or (rel.parts[0] if len(rel.parts) > 1 else path.stem)
            )
            if not category:
                raise AssetError(
                    f"{path}: no category: the name has no letters or digits; give "
                    "'category' in a sidecar"
                )
            cls, material = s.get("cls"), s.get("material")
            if material not in (None, "keep"):
                pc = load_preset(material).cls
                if cls is not None and cls != pc:
                    raise AssetError(
                        f"{where}: field 'material': preset {material!r} is of class "
                        f"{pc}, but 'class' says {cls}; give a preset of class {cls}"
                    )
                cls = pc
            if s.get("size") is not None and s.get("scale") is not None:
                raise AssetError(
                    f"{where}: give 'size' (real largest extent, m) or 'scale' (file "
                    "units -> m), not both"
                )
            weight = 1.0 if s.get("weight") is None else float(s["weight"])
            if weight == 0:
                continue
            up = s.get("up") or ("y" if path.suffix.lower() in _Y_UP else "z")
            ref = MeshRef(
                source="file",
                path=str(path),
                sha256=file_sha256(path),
                params={"up": {"x": 0.0, "y": 1.0, "z": 2.0}[up], "repair": 1.0},
            )
            extent, base = 1.0, None
            if check:
                extent, own_cls, base = inspect_mesh(path, up)
                if material == "keep" and cls is None:
                    cls = own_cls
            items.append(
                LibraryItem(
                    path,
                    ref,
                    category,
                    cls,
                    material,
                    s.get("size"),
                    s.get("scale"),
                    weight,
                    extent,
                    base,
                )
            )
    items.sort(key=lambda it: it.path.relative_to(root).as_posix())
    if not items:
        raise AssetError(
            f"{root}: no mesh files ({', '.join(MESH_EXTENSIONS)}) in the folder or "
            "its subfolders (or every one has weight 0)"
        )
    return items


def library_digest(folder) -> str:
    """sha256 (16 hex) of a library folder's content: every mesh and sidecar file's relative
    path and bytes (sorted), so a changed library changes a render run's frame hash."""
    import hashlib

    root = Path(folder)
    h = hashlib.sha256()
    if root.is_dir():
        for p in sorted(root.rglob("*")):
            if p.is_file() and p.suffix.lower() in (*MESH_EXTENSIONS, ".yaml", ".yml"):
                h.update(f"{p.relative_to(root).as_posix()}\0{file_sha256(p)}\0".encode())
    return h.hexdigest()[:16]


def inspect_mesh(path: Path, up: str) -> tuple[float, str | None, tuple | None]:
    """Read, check and repair one library mesh: (largest extent in file units, class from its
    own materials or None, base colour or None). AssetError naming the file when refused."""

    mesh = read_mesh_file(path)
    if len(mesh.faces) > MAX_FACES:
        raise AssetError(
            f"{path}: {len(mesh.faces)} faces, more than {MAX_FACES}; decimate it "
            "first (e.g. Blender's Decimate modifier or Open3D's "
            "simplify_quadric_decimation)"
        )
    m = repair_mesh(mesh, path)
    cls, base = own_material_class(path)
    return float(m.extents.max()), cls, base


def own_material_class(path: Path) -> tuple[str | None, tuple | None]:
    """(class, linear base colour) of a mesh file's own main material (the one on the most
    faces): metallic > 0.5 -> S; alpha blend or base alpha < 0.5 -> T; else D. (None, None)
    where the file has no PBR material (OBJ/PLY without one, USD)."""
    import trimesh

    if path.suffix.lower() not in (".glb", ".gltf", ".obj"):
        return None, None
    try:
        loaded = trimesh.load(str(path), process=False)
    except Exception:
        return None, None
    geoms = list(loaded.geometry.values()) if isinstance(loaded, trimesh.Scene) else [loaded]
    best, n = None, -1
    for g in geoms:
        mat = getattr(getattr(g, "visual", None), "material", None)
        if mat is not None and len(getattr(g, "faces", ())) > n:
            best, n = mat, len(g.faces)
    if best is None:
        return None, None
    if hasattr(best, "to_pbr"):
        best = best.to_pbr()
    metal = float(getattr(best, "metallicFactor", None) or 0.0)
    color = getattr(best, "baseColorFactor", None)
    rgba = np.asarray(color if color is not None else [255, 255, 255, 255], dtype=np.float64)
    rgba = rgba / 255.0 if rgba.max() > 1.0 else rgba
    alpha = float(rgba[3]) if len(rgba) > 3 else 1.0
    blend = str(getattr(best, "alphaMode", "") or "").upper() == "BLEND"
    cls = "S" if metal > 0.5 else ("T" if blend or alpha < 0.5 else "D")
    srgb = np.clip(rgba[:3], 0.0, 1.0)
    lin = np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)
    return cls, tuple(float(c) for c in lin)


def keep_material(item: LibraryItem, cls: str, rng: np.random.Generator) -> Material:
    """``material: keep`` as data: the nearest built-in preset of ``cls`` (:data:`KEEP_PRESETS`)
    sampled, named ``keep``, with the mesh's own base colour as albedo when it has one."""

    m = sample_material(KEEP_PRESETS[cls], rng)
    update: dict = {"preset": "keep"}
    if item.base_color is not None and m.bsdf in ("diffuse", "plastic"):
        update["albedo"] = item.base_color
    return m.model_copy(update=update)
