"""Material presets (``materials/*.yaml``) and sampling them into :class:`hiss_gen.spec.Material`.

A preset is a family of real materials (clear glass, brushed aluminium, cardboard, ...) with an
STD class label and ranges; :func:`sample_material` draws one instance. The YAML schema is
documented in ``materials/README.md`` and enforced by :class:`MaterialPreset` (unknown fields,
bad classes, ``lo > hi`` ranges and out-of-domain values are errors naming the file and field).
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, ValidationError, model_validator

from hiss_gen.errors import ConfigError, closest, format_validation, unknown_name
from hiss_gen.format.schema import OBJECT_CLASSES as CLASSES
from hiss_gen.io import read_yaml_mapping
from hiss_gen.spec import Material
from hiss_gen.assets.families import OBJECT_FAMILIES
from hiss_gen.assets.textures import hsv_to_linear, sample_texture
import hiss_gen

#: Conductor names Mitsuba 3's ``conductor``/``roughconductor`` accept (its ``data/ior`` tables),
#: plus ``none`` (a perfect mirror scaled by ``specular``).
MITSUBA_CONDUCTORS: tuple[str, ...] = (
    "none", "a-C", "Ag", "Al", "AlAs", "AlAs_palik", "AlSb", "AlSb_palik", "Au", "Be", "Be_palik",
    "Cr", "CsI", "CsI_palik", "Cu", "Cu_palik", "Cu2O", "Cu2O_palik", "CuO", "CuO_palik", "d-C",
    "d-C_palik", "Hg", "Hg_palik", "HgTe", "HgTe_palik", "Ir", "Ir_palik", "K", "K_palik", "Li",
    "Li_palik", "MgO", "MgO_palik", "Mo", "Mo_palik", "Na_palik", "Nb", "Nb_palik", "Ni_palik",
    "Rh", "Rh_palik", "Se", "Se_palik", "Se-e", "Se-e_palik", "SiC", "SiC_palik", "SnTe",
    "SnTe_palik", "Ta", "Ta_palik", "Te", "Te_palik", "Te-e", "Te-e_palik", "ThF4", "ThF4_palik",
    "TiC", "TiC_palik", "TiN", "TiN_palik", "TiO2", "TiO2_palik", "TiO2-e", "TiO2-e_palik", "VC",
    "VC_palik", "V_palik", "VN", "VN_palik", "W",
)  # fmt: skip

BSDFS = ("diffuse", "plastic", "dielectric", "conductor")


def materials_dir() -> Path:
    """The folder of the built-in presets (``hiss_gen.MATERIALS_DIR``)."""

    return Path(hiss_gen.MATERIALS_DIR)


# ---------------------------------------------------------------------------------------------
# Schema


def _range(lo_ok: float, hi_ok: float):
    """A ``[lo, hi]`` range (or one number = fixed) inside the domain [lo_ok, hi_ok]."""

    def parse(v: Any) -> tuple[float, float]:
        if isinstance(v, bool):
            raise ValueError(f"expected a number or [lo, hi], got {v!r}")
        if isinstance(v, (int, float)):
            v = [v, v]
        if not isinstance(v, (list, tuple)) or len(v) != 2:
            raise ValueError(f"expected a number or a [lo, hi] list, got {v!r}")
        try:
            lo, hi = float(v[0]), float(v[1])
        except (TypeError, ValueError):
            raise ValueError(f"expected numbers in [lo, hi], got {v!r}") from None
        if lo > hi:
            raise ValueError(f"range [lo, hi] needs lo <= hi, got [{lo:g}, {hi:g}]")
        if lo < lo_ok or hi > hi_ok:
            raise ValueError(f"values must lie in [{lo_ok:g}, {hi_ok:g}], got [{lo:g}, {hi:g}]")
        return (lo, hi)

    return BeforeValidator(parse)


Unit = Annotated[tuple[float, float], _range(0.0, 1.0)]
Hue = Annotated[tuple[float, float], _range(0.0, 2.0)]  # may wrap past 1 (reds)
IOR = Annotated[tuple[float, float], _range(1.0, 3.0)]


class ColorSpec(BaseModel):
    """How to draw a linear-RGB colour. Exactly one form:

    * ``rgb``: per-channel ranges ``[[r_lo, r_hi], [g_lo, g_hi], [b_lo, b_hi]]`` (YAML shorthand:
      ``[r, g, b]`` fixed, or ``[[r, g, b], [r, g, b]]`` as lo and hi corners);
    * ``grey``: ``[lo, hi]`` a neutral grey level;
    * ``hue``/``saturation``/``value``: ranges in HSV of the sRGB-encoded colour (how people pick
      colours), converted to linear RGB.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    rgb: tuple[Unit, Unit, Unit] | None = None
    grey: Unit | None = None
    hue: Hue | None = None
    saturation: Unit | None = None
    value: Unit | None = None

    @model_validator(mode="before")
    @classmethod
    def _shorthand(cls, v: Any) -> Any:
        if isinstance(v, (list, tuple)):
            if len(v) == 3 and all(isinstance(c, (int, float)) for c in v):
                return {"rgb": [[c, c] for c in v]}
            if len(v) == 2 and all(isinstance(c, (list, tuple)) and len(c) == 3 for c in v):
                return {"rgb": [[v[0][i], v[1][i]] for i in range(3)]}
            raise ValueError(
                f"expected [r, g, b], [[r, g, b], [r, g, b]] or a mapping (rgb/grey/hue...), got {v!r}"
            )
        return v

    @model_validator(mode="after")
    def _one_form(self) -> ColorSpec:
        hsv = [self.hue, self.saturation, self.value]
        forms = [self.rgb is not None, self.grey is not None, any(x is not None for x in hsv)]
        if sum(forms) != 1:
            raise ValueError("give exactly one of: rgb, grey, or hue + saturation + value")
        if forms[2] and any(x is None for x in hsv):
            raise ValueError("an HSV colour needs all of hue, saturation and value")
        return self

    def sample(self, rng: np.random.Generator) -> tuple[float, float, float]:
        """Draw one linear-RGB colour."""
        if self.rgb is not None:
            return tuple(float(rng.uniform(lo, hi)) for lo, hi in self.rgb)
        if self.grey is not None:
            g = float(rng.uniform(*self.grey))
            return (g, g, g)

        h, s, v = (rng.uniform(*r) for r in (self.hue, self.saturation, self.value))
        return hsv_to_linear(h, s, v)

    def contains(self, c, tol: float = 1e-9) -> bool:
        """Whether a linear-RGB colour can come out of :meth:`sample` (rgb and grey forms; HSV
        colours only checked to be in [0, 1])."""
        c = np.asarray(c, dtype=np.float64)
        if self.rgb is not None:
            return all(lo - tol <= x <= hi + tol for x, (lo, hi) in zip(c, self.rgb))
        if self.grey is not None:
            lo, hi = self.grey
            return bool(np.ptp(c) <= tol and lo - tol <= c[0] <= hi + tol)
        return bool(((c >= -tol) & (c <= 1 + tol)).all())


class TextureSpec(BaseModel):
    """An optional procedural texture: ``palette`` of :func:`hiss_gen.assets.textures.
    sample_texture` (floor, wall, wood, fabric, any) used with ``probability``."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    palette: Literal["floor", "wall", "wood", "fabric", "any"] = "any"
    probability: Annotated[float, BeforeValidator(lambda v: _unit_float(v))] = 1.0


def _unit_float(v):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v <= 1.0:
        raise ValueError(f"expected a number in [0, 1], got {v!r}")
    return float(v)


class MaterialPreset(BaseModel):
    """One ``materials/<name>.yaml`` file. Ranges are ``[lo, hi]`` (uniform) or a single number.

    Fields used per bsdf: ``diffuse``: albedo, texture; ``plastic``: albedo, ior, roughness,
    texture; ``dielectric``: ior, roughness, tint, thin; ``conductor``: conductor, roughness,
    specular. ``ir_albedo`` (near-IR diffuse reflectance at ~850 nm, what the IR pass uses for the
    diffuse part) applies to every preset.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    name: str
    cls: Literal["S", "T", "D"]
    bsdf: Literal["diffuse", "plastic", "dielectric", "conductor"]
    description: str
    albedo: ColorSpec = ColorSpec(grey=(0.5, 0.5))
    ior: IOR = (1.5, 1.5)
    roughness: Unit = (0.0, 0.0)
    tint: ColorSpec = ColorSpec(grey=(1.0, 1.0))
    thin: bool = False
    conductor: tuple[str, ...] = ("none",)
    specular: ColorSpec = ColorSpec(grey=(1.0, 1.0))
    ir_albedo: Unit = (0.5, 0.5)
    texture: TextureSpec | None = None
    #: Object families this material is typical for (a hint for compose; empty = any).
    families: tuple[str, ...] = ()

    @model_validator(mode="before")
    @classmethod
    def _conductor_list(cls, v: Any) -> Any:
        if isinstance(v, dict) and isinstance(v.get("conductor"), str):
            v = {**v, "conductor": [v["conductor"]]}
        return v

    @model_validator(mode="after")
    def _consistent(self) -> MaterialPreset:

        for c in self.conductor:
            if c not in MITSUBA_CONDUCTORS:
                raise ValueError(
                    f"conductor: unknown Mitsuba conductor {c!r}{closest(c, MITSUBA_CONDUCTORS)}; "
                    f"allowed: {', '.join(MITSUBA_CONDUCTORS)}"
                )
        if not self.conductor:
            raise ValueError("conductor: give at least one name")
        # The class label drives masks and metrics, so it must agree with the optics.
        ok = {"dielectric": ("T",), "conductor": ("S",), "plastic": ("S", "D"), "diffuse": ("D",)}
        if self.cls not in ok[self.bsdf]:
            raise ValueError(
                f"cls: {self.cls!r} does not fit bsdf {self.bsdf!r}; allowed: {', '.join(ok[self.bsdf])}"
            )
        if self.thin and self.bsdf != "dielectric":
            raise ValueError(
                f"thin: only a dielectric can be thin, this preset's bsdf is {self.bsdf!r}"
            )
        if self.families:
            for f in self.families:
                if f not in OBJECT_FAMILIES:
                    raise ValueError(
                        f"families: unknown object family {f!r}{closest(f, OBJECT_FAMILIES)}; "
                        f"allowed: {', '.join(OBJECT_FAMILIES)}"
                    )
        return self


# ---------------------------------------------------------------------------------------------
# Loading


@functools.lru_cache(maxsize=256)
def _load_file(path: str, mtime_ns: int) -> MaterialPreset:
    p = Path(path)
    data = read_yaml_mapping(p, "material preset")
    try:
        preset = MaterialPreset.model_validate(data)
    except ValidationError as e:
        raise ConfigError(format_validation(p, e, MaterialPreset, "material preset")) from None
    return preset


def _preset_files() -> dict[str, Path]:
    """stem -> file of the built-in presets. Cached on the folder's mtime (a file added or
    removed changes it): composing one scene looks presets up about 700 times, and a glob + sort
    each time cost 0.3 s per scene."""
    d = materials_dir()
    if not d.is_dir():
        return {}
    return dict(_scan_presets(str(d), d.stat().st_mtime_ns))


@functools.lru_cache(maxsize=8)
def _scan_presets(folder: str, mtime_ns: int) -> tuple[tuple[str, Path], ...]:
    return tuple((p.stem, p) for p in sorted(Path(folder).glob("*.yaml")))


def load_preset(name_or_path) -> MaterialPreset:
    """Load a preset by name (``materials/<name>.yaml``) or from a YAML file path.

    Raises ConfigError naming the file and field for a malformed preset, or the closest name for
    an unknown one. Built-in presets must have ``name`` equal to their file stem.
    """
    s = str(name_or_path)
    if isinstance(name_or_path, Path) or s.endswith((".yaml", ".yml")) or "/" in s:
        p = Path(s)
        if not p.is_file():
            raise ConfigError(f"{p}: material preset file not found")
    else:
        files = _preset_files()
        if s not in files:
            raise unknown_name("material preset", s, files, where=str(materials_dir()))
        p = files[s]
    preset = _load_file(str(p.resolve()), p.stat().st_mtime_ns)
    if p.parent.resolve() == materials_dir().resolve() and preset.name != p.stem:
        raise ConfigError(
            f"{p}: field 'name' must equal the file name {p.stem!r}, got {preset.name!r}"
        )
    return preset


def list_presets(cls: str | None = None) -> list[str]:
    """Sorted names of the built-in presets, optionally only those of class ``'S'``, ``'T'``
    or ``'D'``."""
    if cls is not None and cls not in CLASSES:
        raise unknown_name("material class", cls, CLASSES)
    names = list(_preset_files())
    if cls is None:
        return names
    return [n for n in names if load_preset(n).cls == cls]


# ---------------------------------------------------------------------------------------------
# Sampling


def sample_preset(preset: MaterialPreset, rng: np.random.Generator) -> Material:
    """Draw a :class:`Material` from a loaded preset. Draw order is fixed (albedo, ior,
    roughness, tint, specular, conductor, ir_albedo, texture), so the same rng state gives the
    same material."""
    albedo = preset.albedo.sample(rng)
    ior = float(rng.uniform(*preset.ior))
    roughness = float(rng.uniform(*preset.roughness))
    tint = preset.tint.sample(rng)
    specular = preset.specular.sample(rng)
    conductor = preset.conductor[int(rng.integers(len(preset.conductor)))]
    ir_albedo = float(rng.uniform(*preset.ir_albedo))
    texture = None
    if preset.texture is not None and rng.random() < preset.texture.probability:
        texture = sample_texture(rng, preset.texture.palette, base=albedo)
    return Material(
        preset=preset.name,
        cls=preset.cls,
        bsdf=preset.bsdf,
        albedo=albedo,
        ior=ior,
        roughness=roughness,
        tint=tint,
        thin=preset.thin,
        conductor=conductor,
        specular=specular,
        ir_albedo=ir_albedo,
        texture=texture,
    )


def sample_material(name: str, rng: np.random.Generator) -> Material:
    """Sample preset ``name`` (or a preset YAML path) into a :class:`hiss_gen.spec.Material`."""
    return sample_preset(load_preset(name), rng)


def diffuse_material(
    rng: np.random.Generator | None = None,
    albedo=None,
    texture=None,
    preset: str = "diffuse_furniture",
) -> Material:
    """A class-D diffuse material for rooms and furniture.

    ``albedo`` (linear RGB) and ``texture`` (a Texture) override the preset; with ``rng=None``
    the preset's mid-range values are used (no randomness), otherwise they are sampled.
    """
    p = load_preset(preset)
    if p.bsdf != "diffuse":
        raise ConfigError(
            f"diffuse_material: preset {preset!r} has bsdf {p.bsdf!r}, needs 'diffuse'"
        )
    if rng is None:
        mid = _midpoint(p)
        m = Material(
            preset=p.name, cls="D", bsdf="diffuse", albedo=mid["albedo"], ir_albedo=mid["ir_albedo"]
        )
    else:
        m = sample_preset(p, rng)
    updates = {}
    if albedo is not None:
        updates["albedo"] = tuple(float(c) for c in albedo)
    if texture is not None:
        updates["texture"] = texture
    return m.model_copy(update=updates) if updates else m


def _midpoint(p: MaterialPreset) -> dict:
    a = p.albedo
    if a.rgb is not None:
        albedo = tuple((lo + hi) / 2 for lo, hi in a.rgb)
    elif a.grey is not None:
        g = sum(a.grey) / 2
        albedo = (g, g, g)
    else:
        albedo = hsv_to_linear(*(sum(r) / 2 for r in (a.hue, a.saturation, a.value)))
    return {"albedo": albedo, "ir_albedo": sum(p.ir_albedo) / 2}


# ---------------------------------------------------------------------------------------------
# Imported (glTF / USD) materials

#: Class rule of imported PBR materials (issue 13): above these, T and S.
TRANSMISSION_T = 0.5
METALLIC_S = 0.5


def imported_material(
    maps,
    base_color=(1.0, 1.0, 1.0),
    roughness: float = 1.0,
    ior: float = 1.5,
    thin: bool = False,
    mean_albedo: float | None = None,
) -> Material:
    """A :class:`Material` for an imported scene part's PBR material.

    ``maps``: its :class:`hiss_gen.spec.SurfaceMaps`; ``base_color``: linear RGB factor;
    ``roughness``: glTF perceptual roughness factor; ``ior`` of a transmissive material;
    ``thin``: the part is a sheet (not watertight); ``mean_albedo``: mean linear luminance of the
    base colour (texture x factor) when known, for the near-IR albedo.

    Class rule: ``transmission > 0.5`` or alpha ``blend`` -> T, a ``dielectric`` tinted by the
    base colour (GGX alpha = roughness^2; thin when alpha-blended or a sheet); else
    ``metallic > 0.5`` -> S, else D, both ``principled`` (the maps drawn as they are)."""
    rgb = tuple(float(np.clip(c, 0.0, 1.0)) for c in base_color[:3])
    lum = (
        float(0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2])
        if mean_albedo is None
        else float(mean_albedo)
    )
    r = float(np.clip(roughness, 0.0, 1.0))
    name = f"imported:{maps.source}" if maps.source else "imported"
    if maps.transmission > TRANSMISSION_T or maps.alpha_mode == "blend":
        return Material(
            preset=name,
            cls="T",
            bsdf="dielectric",
            albedo=rgb,
            ior=float(ior),
            roughness=r * r,
            tint=rgb,
            thin=bool(thin or maps.alpha_mode == "blend"),
            ir_albedo=0.02,
            maps=maps,
        )
    cls = "S" if maps.metallic > METALLIC_S else "D"
    # near-IR: paints and fabrics reflect about as much as in the visible; metals are mirrors
    ir = 0.02 if cls == "S" else float(np.clip(lum, 0.05, 0.9))
    return Material(
        preset=name,
        cls=cls,
        bsdf="principled",
        albedo=rgb,
        roughness=r,
        ior=float(ior),
        ir_albedo=ir,
        maps=maps,
    )
