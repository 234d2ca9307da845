"""Pydantic models of the Scene. See the package docstring for units and conventions."""

from __future__ import annotations

import json
import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from hiss_gen.spec.sensor import IRModel, MatcherConfig
from hiss_gen.spec.views import ViewDistribution
from hiss_gen.errors import ConfigError
from hiss_gen.io import atomic_write_text

SPEC_VERSION = 1

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Mat4 = tuple[
    tuple[float, float, float, float],
    tuple[float, float, float, float],
    tuple[float, float, float, float],
    tuple[float, float, float, float],
]


class _Data(BaseModel):
    """Base: frozen, no unknown fields, so a typo in a JSON file is an error, not silence."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class Pose(_Data):
    """Rigid body pose: ``position`` (3,) m, ``quat`` (4,) w,x,y,z unit quaternion, body->world."""

    position: Vec3 = (0.0, 0.0, 0.0)
    quat: Quat = (1.0, 0.0, 0.0, 0.0)

    @field_validator("quat")
    @classmethod
    def _unit(cls, q: Quat) -> Quat:
        n = math.sqrt(sum(c * c for c in q))
        if abs(n - 1.0) > 1e-6:
            raise ValueError(f"quat must be a unit quaternion (w, x, y, z), got norm {n:.6g}")
        return q

    def matrix(self):
        """(4, 4) float64 homogeneous body->world matrix (numpy imported lazily)."""
        import numpy as np

        w, x, y, z = self.quat
        r = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        m = np.eye(4)
        m[:3, :3] = r
        m[:3, 3] = self.position
        return m


class MeshRef(_Data):
    """Where a mesh comes from; ``hiss_gen.assets.load_mesh(ref)`` turns it into a trimesh.

    * ``source="procedural"``: ``family`` (e.g. ``"cup"``, ``"box"``) and its ``params`` (metres);
      regenerated deterministically from the params, cached by content hash.
    * ``source="file"``: a user mesh at ``path`` (OBJ/PLY/GLB/STL), with its ``sha256`` so a
      changed file is detected; ``params`` may hold import options (target size).
    """

    source: Literal["procedural", "file"]
    family: str | None = None
    params: dict[str, float] = Field(default_factory=dict)
    path: str | None = None
    sha256: str | None = None

    @model_validator(mode="after")
    def _check(self) -> MeshRef:
        if self.source == "procedural" and not self.family:
            raise ValueError("procedural MeshRef needs 'family'")
        if self.source == "file" and not self.path:
            raise ValueError("file MeshRef needs 'path'")
        return self


class ImageRef(_Data):
    """An image file by content: the PNG ``{sha256}.png`` in the texture cache
    (``hiss_gen.assets.textures.image_cache_dir()``, ``$HISS_GEN_CACHE/textures``), written when
    a scene or texture set was imported. ``name`` is where it came from (informative only), so
    a Scene JSON re-renders with the same pixels wherever the cache lives, and a changed image
    can never be picked up silently."""

    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    name: str = ""


class Texture(_Data):
    """A surface texture: procedural (made with numpy, ``hiss_gen.assets.textures.make_texture``)
    or an image file of a user's texture set.

    ``kind`` is one of ``checker``, ``stripes``, ``noise``, ``wood``, ``tiles``, ``plain``, or
    ``image`` (then ``image`` names the file, an sRGB colour image; colours are unused); colours
    are linear RGB in [0, 1]; ``scale`` is the texture period in metres; ``seed`` fixes the noise.
    """

    kind: str
    color_a: Vec3 = (0.5, 0.5, 0.5)
    color_b: Vec3 = (0.5, 0.5, 0.5)
    scale: float = 0.2
    seed: int = 0
    image: ImageRef | None = None

    @model_validator(mode="after")
    def _image(self) -> Texture:
        if (self.kind == "image") != (self.image is not None):
            raise ValueError("a texture has 'image' exactly when its kind is 'image'")
        return self


class SurfaceMaps(_Data):
    """The PBR material of an imported scene part (glTF metallic-roughness, or USD
    UsdPreviewSurface), kept as data so both renderers draw it the same way. Factors multiply
    the maps, as in glTF; the base colour factor is the Material's ``albedo`` (linear RGB) and
    the roughness factor its ``roughness`` (perceptual, glTF's).

    * ``base_color``: sRGB RGBA image (alpha = coverage), looked up with the mesh's own UVs;
    * ``metallic_roughness``: linear image, G = roughness, B = metallic (glTF);
    * ``normal``: tangent-space normal map (linear, +y up, OpenGL convention), ``normal_scale``;
    * ``emissive`` linear RGB factor (W/m^2/sr scale 1 = as bright as a white diffuse wall in
      the renderer's units) and ``emissive_map`` (sRGB);
    * ``metallic`` factor, ``transmission`` factor (KHR_materials_transmission);
    * ``alpha`` factor and ``alpha_mode`` (``opaque``, ``mask``: cut out below
      ``alpha_cutoff``, ``blend``: see-through, rendered as a thin dielectric);
    * ``source``: the material's name in the file."""

    base_color: ImageRef | None = None
    metallic_roughness: ImageRef | None = None
    normal: ImageRef | None = None
    normal_scale: float = 1.0
    emissive: Vec3 = (0.0, 0.0, 0.0)
    emissive_map: ImageRef | None = None
    metallic: float = Field(default=0.0, ge=0.0, le=1.0)
    transmission: float = Field(default=0.0, ge=0.0, le=1.0)
    alpha: float = Field(default=1.0, ge=0.0, le=1.0)
    alpha_mode: Literal["opaque", "mask", "blend"] = "opaque"
    alpha_cutoff: float = 0.5
    source: str = ""


class Material(_Data):
    """An instance of a material preset with its sampled parameters.

    ``cls`` is the STD class label used by masks and metrics: ``S`` specular, ``T`` transparent,
    ``D`` diffuse. ``bsdf`` is renderer-neutral:

    * ``diffuse``: ``albedo`` (linear RGB), optional ``texture``
    * ``plastic`` (diffuse base + dielectric coat, e.g. glazed ceramic): ``albedo``, ``ior``,
      ``roughness``
    * ``dielectric`` (glass, clear plastic): ``ior``, ``roughness`` (0 = smooth), ``tint``
      (transmittance colour), ``thin`` (thin-walled sheet)
    * ``conductor`` (metal): ``conductor`` (Mitsuba material name, e.g. ``Cu``, ``Al``, ``Au``,
      ``Cr``, ``Fe``/steel as ``none`` + ``specular``), ``roughness``, ``specular`` RGB
    * ``principled`` (an imported scene's own PBR material, class S or D): base colour
      ``albedo`` x ``maps.base_color``, ``maps.metallic``, ``roughness`` (glTF's perceptual
      roughness), normal map, emission and alpha cut-out from ``maps``

    ``maps`` (:class:`SurfaceMaps`) is set on every material of an imported scene (also the
    ``dielectric`` ones made from transmissive or alpha-blended glTF materials).
    """

    preset: str
    cls: Literal["S", "T", "D"]
    bsdf: Literal["diffuse", "plastic", "dielectric", "conductor", "principled"]
    albedo: Vec3 = (0.5, 0.5, 0.5)
    ior: float = 1.5
    roughness: float = 0.0
    tint: Vec3 = (1.0, 1.0, 1.0)
    thin: bool = False
    conductor: str = "none"
    specular: Vec3 = (1.0, 1.0, 1.0)
    ir_albedo: float = 0.5
    texture: Texture | None = None
    maps: SurfaceMaps | None = None


class Shape(_Data):
    """A static piece of geometry (room shell, furniture part): mesh + pose + scale + material."""

    name: str
    mesh: MeshRef
    pose: Pose = Pose()
    scale: Vec3 = (1.0, 1.0, 1.0)
    material: Material


class SupportSurface(_Data):
    """A horizontal rectangle objects are dropped onto: world ``center`` (x, y, z = top height),
    ``size`` (sx, sy) metres, ``yaw`` radians about +z, and a safety ``margin`` from its edges."""

    name: str
    center: Vec3
    size: tuple[float, float]
    yaw: float = 0.0
    margin: float = 0.02


class Furniture(_Data):
    """A piece of furniture: several shapes, and the support surfaces it offers."""

    name: str
    kind: str
    parts: tuple[Shape, ...]
    supports: tuple[SupportSurface, ...] = ()


class Room(_Data):
    """Axis-aligned room box centred on the origin in x, y with the floor at z = 0.

    ``size`` (sx, sy, sz) metres; ``shell`` are its floor/wall/ceiling shapes (with window cut-outs
    already in their meshes)."""

    size: Vec3
    shell: tuple[Shape, ...]
    windows: int = 0


class ObjectPart(_Data):
    """One material part of a multi-material object (a bottle's label, a glass's liquid).

    ``id`` >= 1 is the part's own instance id in masks (the first part, the main body, shares
    the object's id), so the mask map gives each part its class; ``mesh`` is in the object's
    body frame (the object's ``scale`` and ``pose`` apply)."""

    id: int = Field(ge=1)
    name: str
    mesh: MeshRef
    material: Material


class ObjectInstance(_Data):
    """A dropped STD object: ``id`` >= 1 is its instance id in masks; ``scale`` is applied in the
    body frame before ``pose``; ``support`` names the surface it rests on.

    ``parts`` (empty for one-material objects): the renderers draw these instead of ``mesh``,
    each with its own material, id and class; ``mesh`` (the union of the parts) stays what
    physics, views and composition use."""

    id: int = Field(ge=1)
    name: str
    family: str
    mesh: MeshRef
    pose: Pose
    scale: Vec3 = (1.0, 1.0, 1.0)
    material: Material
    support: str
    mass: float = 0.1
    parts: tuple[ObjectPart, ...] = ()


class DroppedObject(_Data):
    """An object removed by ``settle`` (fell off, not resting, unstable), kept for the record."""

    name: str
    family: str
    reason: str


class Light(_Data):
    """A room light. ``kind``: ``area`` (rectangle ``size`` facing -z of its pose), ``point`` or
    ``spot``; ``power`` watts; ``temperature`` kelvin (colour); ``ir_fraction`` scales it in IR."""

    name: str
    kind: Literal["area", "point", "spot"]
    pose: Pose
    size: tuple[float, float] = (0.5, 0.5)
    power: float = 100.0
    temperature: float = 4000.0
    ir_fraction: float = 0.3


class CameraIntrinsics(_Data):
    """Pinhole intrinsics in pixels at ``width`` x ``height`` (OpenCV: pixel centres at integers)."""

    width: int = Field(gt=0)
    height: int = Field(gt=0)
    fx: float = Field(gt=0)
    fy: float = Field(gt=0)
    cx: float
    cy: float

    def scaled(self, width: int, height: int) -> CameraIntrinsics:
        """Intrinsics at another resolution (same field of view, pixel-centre convention kept)."""
        sx, sy = width / self.width, height / self.height
        return CameraIntrinsics(
            width=width,
            height=height,
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
        )

    def matrix(self):
        """(3, 3) float64 camera matrix K."""
        import numpy as np

        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])


class Projector(_Data):
    """The IR dot projector: ``pattern`` name in ``projector_patterns/``, horizontal ``fov``
    radians, ``power`` (radiant scale), offset ``x`` metres along the rig's +x from the left IR,
    ``falloff``: its radial fall-off, cos(theta)^n of the angle off its axis (0 = none; laser
    diffraction patterns dim towards their edges)."""

    pattern: str = "d415"
    fov: float = math.radians(80.0)
    power: float = 1.0
    x: float = 0.041
    falloff: float = Field(0.0, ge=0, le=12)


class StereoRig(_Data):
    """An active stereo camera: IR intrinsics (both IR cameras identical, rectified), ``baseline``
    metres (right IR at +baseline along +x), colour camera offset ``color_x`` metres along +x
    and its intrinsics, depth range ``min_depth``..``max_depth`` metres, the projector, and the
    sensor model: how the IR imager renders (``ir_model``) and how the matcher turns the IR
    pair into raw depth (``matcher``)."""

    name: str
    ir: CameraIntrinsics
    baseline: float = Field(gt=0)
    color: CameraIntrinsics
    color_x: float = 0.0
    min_depth: float = 0.2
    max_depth: float = 5.0
    projector: Projector = Projector()
    ir_model: IRModel = IRModel()
    matcher: MatcherConfig = MatcherConfig()

    @property
    def fxb(self) -> float:
        """fx * baseline in px*m: disparity = fxb / depth."""
        return self.ir.fx * self.baseline


class View(_Data):
    """A camera view: ``cam_to_world`` (4, 4) pose of the left IR camera (OpenCV axes), the world
    point it looks at, and the support surface it was aimed at."""

    index: int = Field(ge=0)
    cam_to_world: Mat4
    target: Vec3
    support: str = ""


class Scene(_Data):
    """A composed (and, after ``settle``, physically resting) scene."""

    version: int = SPEC_VERSION
    scene_id: str
    recipe: str
    seed: int
    room: Room
    furniture: tuple[Furniture, ...] = ()
    objects: tuple[ObjectInstance, ...] = ()
    dropped: tuple[DroppedObject, ...] = ()
    lights: tuple[Light, ...] = ()
    rig: StereoRig
    views: tuple[View, ...] = ()
    #: the camera distribution the views were drawn from (None: no views sampled yet)
    view_distribution: ViewDistribution | None = None
    settled: bool = False

    @model_validator(mode="after")
    def _ids_unique(self) -> Scene:
        ids = [o.id for o in self.objects]
        if len(ids) != len(set(ids)):
            raise ValueError(f"object ids must be unique, got {ids}")
        # A part's mask id is its object's id (the main body) or one no other object uses.
        part_ids = [p.id for o in self.objects for p in o.parts if p.id != o.id]
        if len(set(part_ids)) != len(part_ids) or set(part_ids) & set(ids):
            raise ValueError(
                f"object part ids must be unique and differ from object ids, got {part_ids}"
            )
        return self

    @property
    def supports(self) -> tuple[SupportSurface, ...]:
        """All support surfaces of all furniture."""
        return tuple(s for f in self.furniture for s in f.supports)

    def to_json(self) -> str:
        """Byte-stable JSON (sorted keys, 1-space indent); floats round-trip exactly."""
        return json.dumps(self.model_dump(mode="json"), sort_keys=True, indent=1) + "\n"

    @classmethod
    def from_json(cls, text: str) -> Scene:
        return cls.model_validate_json(text)

    @classmethod
    def load(cls, path) -> Scene:
        """Read a scene JSON file; errors name the file."""
        from pathlib import Path

        p = Path(path)
        try:
            return cls.from_json(p.read_text())
        except FileNotFoundError:
            raise ConfigError(f"{p}: scene file not found") from None
        except ValueError as e:
            raise ConfigError(f"{p}: not a valid scene: {e}") from None

    def save(self, path) -> None:
        """Write atomically (temp file + rename)."""

        atomic_write_text(path, self.to_json())
