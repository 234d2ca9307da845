"""Scene recipes: the YAML schema (pydantic, unknown fields are errors) and its loader.

A recipe says what a room *may* look like; :func:`hiss_gen.compose.compose` draws one scene from
it with a passed rng. Conventions of every recipe field (see ``scenes/README.md``):

* a **range** is ``[lo, hi]`` (``lo <= hi``) sampled uniformly, or one number (fixed);
* a **choice** is a list of names (equal weights) or a mapping ``{name: weight}``;
* colours are linear RGB in [0, 1]; lengths metres; powers watts; temperatures kelvin.

Errors name the YAML file, the field path (``furniture[2].size``), the bad value, the allowed
values and the closest allowed name.
"""

from __future__ import annotations

import re
import typing
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    field_validator,
    model_validator,
)

from hiss_gen.errors import AssetError, ConfigError, closest, format_validation, unknown_name
from hiss_gen.format.schema import OBJECT_CLASSES as CLASSES
from hiss_gen.io import read_yaml_mapping
from hiss_gen.compose.sampling import FORBIDDEN_PATH_WORDS, path_safe
from hiss_gen.spec.views import ViewChoice, ViewDistribution, resolve_views
from hiss_gen import SCENES_DIR
from hiss_gen.assets import OBJECT_FAMILIES, TEXTURE_KINDS, list_presets
from hiss_gen.assets.textures import texture_folder

#: Furniture kinds the composer can build (see :mod:`hiss_gen.compose.furniture`).
FurnitureKind = Literal[
    "table",
    "dining_table",
    "coffee_table",
    "desk",
    "counter",
    "cabinet",
    "shelf",
    "nightstand",
    "workbench",
    "wall_cabinet",
    "sofa",
    "chair",
    "bed",
]
FURNITURE_KINDS: tuple[str, ...] = typing.get_args(FurnitureKind)

#: How a piece is placed: back against a wall, in a corner, free in the room, or any of these.
Placement = Literal["wall", "corner", "center", "any"]
PLACEMENTS: tuple[str, ...] = typing.get_args(Placement)

#: Placement relative to an earlier furniture line (``near``).
Relation = Literal["front", "side", "above"]
RELATIONS: tuple[str, ...] = typing.get_args(Relation)


_SLUG = re.compile(r"^[a-z0-9][a-z0-9_]*$")


# ---------------------------------------------------------------------------------------------
# Field types: ranges, choices, colours.


def _pair(v: Any):
    if isinstance(v, bool):
        raise ValueError(f"expected a number or a [lo, hi] pair, got {v!r}")
    if isinstance(v, (int, float)):
        return (v, v)
    if isinstance(v, (list, tuple)) and len(v) == 2:
        return tuple(v)
    raise ValueError(f"expected a number or a [lo, hi] pair, got {v!r}")


def _ordered(v):
    if v[0] > v[1]:
        raise ValueError(f"range [{v[0]}, {v[1]}] has lo > hi; write [lo, hi] with lo <= hi")
    return v


def _positive(v):
    if v[0] <= 0:
        raise ValueError(f"range [{v[0]}, {v[1]}] must be > 0")
    return v


def _nonneg(v):
    if v[0] < 0:
        raise ValueError(f"range [{v[0]}, {v[1]}] must be >= 0")
    return v


FloatRange = Annotated[
    tuple[float, float], BeforeValidator(_pair), AfterValidator(_ordered), AfterValidator(_nonneg)
]
PosRange = Annotated[
    tuple[float, float], BeforeValidator(_pair), AfterValidator(_ordered), AfterValidator(_positive)
]
IntRange = Annotated[
    tuple[int, int], BeforeValidator(_pair), AfterValidator(_ordered), AfterValidator(_nonneg)
]
Size3 = tuple[PosRange, PosRange, PosRange]


def _to_weights(v: Any):
    if isinstance(v, str):
        return {v: 1.0}
    if isinstance(v, (list, tuple)):
        dup = sorted({str(k) for k in v if list(v).count(k) > 1})
        if dup:
            raise ValueError(f"repeated name(s) {', '.join(dup)} in choice list {list(v)!r}")
        return {str(k): 1.0 for k in v}
    return v


def _check_weights(d: dict[str, float]):
    bad = {k: w for k, w in d.items() if not w >= 0}
    if bad:
        raise ValueError(f"weights must be >= 0, got {bad!r}")
    if d and sum(d.values()) <= 0:
        raise ValueError(f"weights must not all be 0, got {d!r}")
    return d


#: A choice: a list of names (equal weights) or {name: weight}.
Weights = Annotated[dict[str, float], BeforeValidator(_to_weights), AfterValidator(_check_weights)]


def _rgb(v):
    if not all(0.0 <= c <= 1.0 for c in v):
        raise ValueError(f"colour {list(v)!r} must be linear RGB with every channel in [0, 1]")
    return v


RGB = Annotated[tuple[float, float, float], AfterValidator(_rgb)]
Fraction = Annotated[float, Field(ge=0.0, le=1.0)]


def _check_names(kind: str, names, allowed) -> None:
    allowed = list(allowed)
    for n in names:
        if n not in allowed:
            raise ValueError(
                f"unknown {kind} {n!r}{closest(n, allowed)}; allowed: {', '.join(sorted(allowed))}"
            )


def _path_safe_name(v: str | None, what: str) -> str | None:
    if v is None:
        return v
    if not _SLUG.match(v):
        raise ValueError(f"{what} {v!r} must match [a-z0-9][a-z0-9_]* (it becomes a folder name)")
    if not path_safe(v):
        raise ValueError(
            f"{what} {v!r} contains one of {', '.join(FORBIDDEN_PATH_WORDS)}: the D3RoMa HISS "
            f"loader skips such paths (e.g. use 'bdrm' for a bedroom)"
        )
    return v


# ---------------------------------------------------------------------------------------------
# Recipe sections.


class _R(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Finish(_R):
    """Appearance of a surface (floor, walls, a furniture body).

    A material preset from ``materials/`` is drawn from ``presets`` and sampled (its own albedo
    and texture ranges). Optional overrides give a recipe its own look: ``colors`` replaces the
    albedo by one of these base colours (+- ``jitter`` per channel), and ``textures`` replaces
    the texture kind (``plain`` = no texture; second colour = base * ``contrast``, period
    ``scale`` metres). With ``colors`` but no ``textures`` a preset texture is recoloured.
    ``texture_dir`` (a folder of image textures, e.g. a CC0 set; relative to the recipe file)
    replaces the procedural textures: each surface draws one colour image of the folder, which
    covers ``texture_size`` metres square (normal, roughness, AO, ... maps of a set are
    recognised by their file names and left out). Checked when the recipe is loaded: a missing
    folder, an empty one or an unreadable image is an error naming it."""

    presets: Weights = {"diffuse_furniture": 1.0}
    colors: list[RGB] = []
    jitter: Annotated[float, Field(ge=0.0, le=0.5)] = 0.03
    textures: Weights = {}
    contrast: FloatRange = (0.6, 0.9)
    scale: PosRange = (0.1, 0.4)
    texture_dir: str | None = None
    texture_size: PosRange = (0.5, 1.5)

    @field_validator("texture_dir")
    @classmethod
    def _texture_dir(cls, v, info):
        if v is None:
            return v

        q = Path(v).expanduser()
        base = (info.context or {}).get("base_dir") if info.context else None
        if not q.is_absolute() and base is not None:
            q = Path(base) / q
        try:
            texture_folder(q)
        except AssetError as e:
            raise ValueError(str(e)) from None
        return str(q.resolve())

    @model_validator(mode="after")
    def _one_texture_source(self):
        if self.texture_dir is not None and self.textures:
            raise ValueError(
                "give either 'textures' (procedural kinds) or 'texture_dir' (image files), not both"
            )
        return self

    @field_validator("textures")
    @classmethod
    def _kinds(cls, v):

        _check_names("texture kind", v, TEXTURE_KINDS)
        return v

    @field_validator("presets")
    @classmethod
    def _presets(cls, v):

        if not v:
            raise ValueError("give at least one material preset")
        _check_names("material preset", v, list_presets())
        return v


class Windows(_R):
    """Windows: ``count`` walls get one rectangular cut-out each (``width`` x ``height`` m,
    bottom edge ``sill`` m above the floor)."""

    count: Annotated[IntRange, AfterValidator(lambda v: _max(v, 4, "window count"))] = (0, 0)
    width: PosRange = (0.8, 1.4)
    height: PosRange = (0.8, 1.2)
    sill: PosRange = (0.8, 1.0)


def _min1(v, what):
    if v[0] < 1:
        raise ValueError(f"{what} {list(v)!r} must be >= 1")
    return v


#: Upper bounds of a recipe's counts, far above the bundled recipes' (at most 20 objects, 2 pieces
#: of a furniture kind): a typed extra zero is refused at load, not left to hang the physics.
MAX_OBJECTS = 256
MAX_FURNITURE = 32


def _max(v, hi, what):
    if v[1] > hi:
        raise ValueError(f"{what} {list(v)!r} must be <= {hi}")
    return v


class RoomSpec(_R):
    """An axis-aligned room: ``size`` = (x, y, height) ranges; floor at z = 0."""

    size: Size3
    wall_thickness: Annotated[float, Field(gt=0.0, le=1.0)] = 0.1
    # Factories: the presets are checked against materials/ when a recipe is loaded, not at
    # import time.
    floor: Finish = Field(default_factory=lambda: Finish(presets={"floor": 1.0}))
    walls: Finish = Field(default_factory=lambda: Finish(presets={"painted_wall": 1.0}))
    ceiling: Finish = Field(
        default_factory=lambda: Finish(
            presets={"painted_wall": 1.0}, colors=[(0.85, 0.85, 0.85)], textures={"plain": 1.0}
        )
    )
    windows: Windows = Windows()

    @field_validator("size")
    @classmethod
    def _big_enough(cls, v):
        if v[0][0] < 1.5 or v[1][0] < 1.5 or v[2][0] < 2.0:
            raise ValueError(
                f"room size {[list(r) for r in v]!r} too small: need x, y >= 1.5 m, height >= 2 m"
            )
        return v


class FurnitureSpec(_R):
    """One line of furniture: ``count`` pieces of ``kind``. ``size`` = (width along the wall,
    depth, height) ranges (a per-kind default if omitted). Support names are
    ``{name}{index}_{surface}`` (e.g. ``counter0_top``, ``shelf1_level2``)."""

    kind: FurnitureKind
    name: str | None = None  # prefix of part and support names (default: the kind)
    count: Annotated[
        IntRange, AfterValidator(lambda v: _max(v, MAX_FURNITURE, "furniture count"))
    ] = (1, 1)
    size: Size3 | None = None
    place: Placement | None = None  # default per kind
    finish: Finish | None = None  # body (default per kind: furniture/wood, fabric for sofas)
    top: Finish | None = None  # table top / worktop / shelf boards (default: the body's)
    accent: Finish | None = None  # legs, frames, chairs, plinths (default: the body's)
    levels: Annotated[IntRange, AfterValidator(lambda v: _max(v, 16, "levels"))] | None = (
        None  # shelf: boards above the floor; cabinet/workbench: ignored
    )
    chairs: IntRange = (0, 0)  # tables and desks: chairs pushed in around it
    mount_height: PosRange | None = None  # wall_cabinet: bottom edge above the floor
    near: str | None = None  # place relative to an earlier line (its name, or kind if unnamed)
    relation: Relation = "front"  # with near: front of / beside / above it
    holds_objects: Annotated[float, Field(ge=0.0)] = 1.0  # relative weight of its supports
    optional: bool = False  # skip (instead of failing) if it does not fit

    @field_validator("name")
    @classmethod
    def _name(cls, v):
        return _path_safe_name(v, "furniture name")

    @property
    def key(self) -> str:
        """The name other lines use in ``near`` (and the prefix of its pieces' names)."""
        return self.name or self.kind

    @model_validator(mode="after")
    def _levels(self):
        if self.levels is not None and self.levels[0] < 1:
            raise ValueError(f"levels {list(self.levels)!r} must be >= 1")
        return self


class LightsSpec(_R):
    """Room lights: ``ceiling`` area panels, ``lamps`` point lights (desk/floor lamps) and one
    daylight area light behind every window. Powers in watts, temperatures in kelvin."""

    ceiling: IntRange = (1, 2)
    ceiling_size: tuple[PosRange, PosRange] = ((0.3, 0.6), (0.3, 0.6))
    ceiling_power: PosRange = (40.0, 120.0)
    lamps: IntRange = (0, 1)
    lamp_power: PosRange = (5.0, 30.0)
    window_power: FloatRange = (50.0, 200.0)
    temperature: PosRange = (2700.0, 5000.0)
    window_temperature: PosRange = (5000.0, 6500.0)
    ir_fraction: FloatRange = (0.1, 0.4)


def _default_families():

    return {f: 1.0 for f in OBJECT_FAMILIES}


def _check_presets(cls: str, presets: dict[str, float]) -> None:

    allowed = list_presets(cls)
    for n in presets:
        if n in allowed:
            continue
        everything = list_presets()
        if n in everything:
            raise ValueError(
                f"material preset {n!r} is not of class {cls}; presets of class "
                f"{cls}: {', '.join(sorted(allowed))}"
            )
        raise ValueError(
            f"unknown material preset {n!r}{closest(n, allowed)}; allowed for "
            f"class {cls}: {', '.join(sorted(allowed))}"
        )


def _check_families(fams: dict[str, float]) -> None:

    _check_names("object family", fams, OBJECT_FAMILIES)


class ClassPresets(_R):
    """Material preset weights per STD class (a missing class uses all its presets)."""

    S: Weights | None = None
    T: Weights | None = None
    D: Weights | None = None

    @field_validator("S", "T", "D")
    @classmethod
    def _known(cls, v, info):
        if v is not None:
            _check_presets(info.field_name, v)
        return v

    def get(self, c: str) -> dict[str, float] | None:
        return getattr(self, c)


class ClassFamilies(_R):
    """Object family weights per STD class (a missing class uses ``objects.families``)."""

    S: Weights | None = None
    T: Weights | None = None
    D: Weights | None = None

    @field_validator("S", "T", "D")
    @classmethod
    def _known(cls, v):
        if v is not None:
            _check_families(v)
        return v

    def get(self, c: str, default=None):
        v = getattr(self, c)
        return default if v is None else v


class ObjectsSpec(_R):
    """The STD objects dropped onto the supports: how many, which classes, shape families and
    material presets (per class), and how they start (drop height, lying on their side)."""

    count: Annotated[IntRange, AfterValidator(lambda v: _max(v, MAX_OBJECTS, "objects count"))] = (
        8,
        16,
    )
    surfaces: Annotated[
        IntRange,
        AfterValidator(lambda v: _min1(v, "surfaces")),
        AfterValidator(lambda v: _max(v, 64, "surfaces")),
    ] = (1, 3)
    classes: Weights = {"T": 0.45, "S": 0.35, "D": 0.2}
    families: Weights = Field(default_factory=_default_families)
    class_families: ClassFamilies = ClassFamilies()  # per-class overrides of `families`
    materials: ClassPresets = ClassPresets()  # per-class preset weights
    drop_height: FloatRange = (0.01, 0.03)
    lying: Fraction = 0.1  # probability that a bottle/can/jar/box/tumbler starts on its side
    gap: Annotated[float, Field(ge=0.0)] = 0.01  # min xy gap between bounding circles, m
    import_size: PosRange = (0.06, 0.2)  # objects_from meshes: largest extent, m
    import_fraction: Fraction = 1.0  # with objects_from: fraction of objects taken from it

    @field_validator("classes")
    @classmethod
    def _classes(cls, v):
        _check_names("material class", v, CLASSES)
        return v

    @field_validator("families")
    @classmethod
    def _families(cls, v):
        _check_families(v)
        return v


class SupportDetection(_R):
    """Options of :func:`hiss_gen.compose.detect_supports` for an external scene mesh."""

    min_area: Annotated[float, Field(gt=0.0)] = 0.05
    normal_tol_deg: Annotated[float, Field(gt=0.0, lt=90.0)] = 10.0
    height_tol: Annotated[float, Field(gt=0.0)] = 0.01
    min_height: float = 0.3
    max_height: float = 2.0


class Recipe(_R):
    """A scene recipe (one YAML file in ``scenes/``). Either a procedural ``room`` with
    ``furniture``, or an ``external_mesh`` (GLB/OBJ/PLY/USD) whose supports are detected."""

    name: str = ""  # default: the file stem
    slug: str  # short path-safe id: scene ids are f"{slug}_{seed:06d}"
    description: str = ""
    room: RoomSpec | None = None
    furniture: list[FurnitureSpec] = []
    lights: LightsSpec = LightsSpec()
    objects: ObjectsSpec = ObjectsSpec()
    # object library: a folder of meshes with optional sidecars (hiss_gen.assets.library)
    objects_from: str | None = None
    external_mesh: str | None = None  # a whole scene mesh (e.g. an HSSD scene)
    up_axis: Literal["z", "y"] = "z"  # external_mesh up axis (glTF: y)
    scale: Annotated[float, Field(gt=0.0)] = 1.0  # external_mesh units -> metres
    supports: SupportDetection = SupportDetection()
    # camera distribution: a profile name (tabletop, room) or {profile: ..., distance: [lo, hi],
    # elevation_deg: [lo, hi], roll_deg: [lo, hi], target_jitter: m}; None: the default profile
    views: ViewChoice | None = None

    _file: Path | None = PrivateAttr(default=None)

    @field_validator("slug")
    @classmethod
    def _slug(cls, v):
        return _path_safe_name(v, "slug")

    @model_validator(mode="after")
    def _one_room(self):
        if (self.room is None) == (self.external_mesh is None):
            raise ValueError("give exactly one of 'room' (procedural) or 'external_mesh'")
        if self.external_mesh is not None and self.furniture:
            raise ValueError(
                "'furniture' is not allowed with 'external_mesh' (its supports are detected)"
            )
        if self.room is not None and not any(f.holds_objects > 0 for f in self.furniture):
            raise ValueError("at least one furniture line needs holds_objects > 0")
        seen: list[str] = []
        for i, f in enumerate(self.furniture):
            if f.near is not None and f.near not in seen:
                raise ValueError(
                    f"furniture[{i}].near: {f.near!r} is not an earlier furniture line"
                    f"{closest(f.near, seen)}; earlier lines: {', '.join(seen) or '(none)'}"
                )
            seen.append(f.key)
        return self

    def view_distribution(self, override=None) -> ViewDistribution:
        """The camera distribution of this recipe's views: the default profile, then this
        recipe's ``views``, then ``override`` (a :class:`hiss_gen.spec.ViewOverrides`, the
        command line's ``--view-*`` options)."""
        return resolve_views(self.views, override)

    @property
    def file(self) -> Path | None:
        """The YAML file this recipe came from (None if built in code)."""
        return self._file

    def resolve(self, p: str) -> Path:
        """A path of the recipe (``objects_from``, ``external_mesh``): absolute, or relative to
        the recipe file's folder."""
        q = Path(p).expanduser()
        if not q.is_absolute() and self._file is not None:
            q = self._file.parent / q
        return q.resolve()


# ---------------------------------------------------------------------------------------------
# Loading and error messages.


def list_recipes() -> list[str]:
    """Names (file stems) of the recipes in ``scenes/``, sorted."""

    return sorted(p.stem for p in Path(SCENES_DIR).glob("*.yaml"))


def load_recipe(name_or_path: str | Path) -> Recipe:
    """Load a recipe by name (``scenes/{name}.yaml``) or path; ConfigError on any problem."""

    s = str(name_or_path)
    p = Path(s).expanduser()
    if not (p.suffix in (".yaml", ".yml") or p.exists() or "/" in s):
        p = Path(SCENES_DIR) / f"{s}.yaml"
        if not p.is_file():
            raise unknown_name("recipe", s, list_recipes(), where=str(SCENES_DIR))
    if not p.is_file():
        raise ConfigError(f"{p}: recipe file not found")
    data = read_yaml_mapping(p, "recipe")
    data.setdefault("name", p.stem)
    return recipe_from_dict(data, source=p)


def recipe_from_dict(data: dict, source: str | Path = "<dict>") -> Recipe:
    """Validate a recipe mapping; ``source`` names it in errors and anchors relative paths."""
    if isinstance(data, dict) and not data.get("name"):
        src = Path(str(source))
        data = {
            **data,
            "name": src.stem if src.suffix in (".yaml", ".yml") else str(data.get("slug", "")),
        }
    # relative paths inside sections (texture_dir) are anchored at the recipe file's folder
    base = Path(str(source)).resolve().parent if str(source) != "<dict>" else None
    try:
        r = Recipe.model_validate(data, context={"base_dir": base})
    except ValidationError as e:
        raise ConfigError(format_validation(source, e, Recipe, "recipe")) from None
    if not isinstance(source, str) or source != "<dict>":
        r._file = Path(source).resolve()
    return r
