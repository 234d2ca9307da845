"""Materials of rooms, furniture and objects drawn from recipe choices.

Room and furniture surfaces come from a :class:`~hiss_gen.compose.recipe.Finish` (a preset plus
optional colour / texture overrides, or image textures from a folder); objects from the recipe's
per-class preset weights,
restricted to presets whose ``families`` hint fits the object's family.
"""

from __future__ import annotations

import numpy as np

from hiss_gen.compose.sampling import uniform, weighted
from hiss_gen.spec import Material, Texture
from hiss_gen.assets import list_presets, load_preset, sample_material
from hiss_gen.assets.textures import import_image, texture_folder


def sample_finish(finish, rng: np.random.Generator) -> Material:
    """One :class:`Material` for a surface from a recipe ``Finish``."""

    m = sample_material(weighted(rng, finish.presets), rng)
    if m.bsdf not in ("diffuse", "plastic"):
        return m  # metal / glass surfaces keep their preset look (no albedo, no texture)
    albedo = m.albedo
    if finish.colors:
        base = np.asarray(finish.colors[int(rng.integers(len(finish.colors)))], dtype=np.float64)
        base = base + rng.uniform(-finish.jitter, finish.jitter, 3)
        albedo = tuple(float(c) for c in np.clip(base, 0.0, 1.0))
    tex = m.texture
    if finish.texture_dir is not None:
        tex = image_texture_of(finish.texture_dir, finish.texture_size, rng)
    elif finish.textures:
        kind = weighted(rng, finish.textures)
        tex = None if kind == "plain" else _texture(kind, albedo, finish, rng)
    elif finish.colors and tex is not None:
        tex = _texture(tex.kind, albedo, finish, rng)
    return m.model_copy(update={"albedo": albedo, "texture": tex})


_imported: dict = {}  # (path, size, mtime) -> ImageRef: a texture set is re-encoded once per process


def image_texture_of(folder: str, size_range, rng: np.random.Generator) -> Texture:
    """An image :class:`Texture` from a texture folder: one colour image drawn uniformly (by
    sorted name), put into the texture cache, covering ``size`` metres (drawn from
    ``size_range``) per repeat. AssetError naming the folder or file if it cannot be read."""

    files = texture_folder(folder, check=False)  # decoded when the recipe was loaded
    f = files[int(rng.integers(len(files)))]
    size = uniform(rng, size_range)
    st = f.stat()
    key = (str(f), st.st_size, st.st_mtime_ns)
    if key not in _imported:
        _imported[key] = import_image(f)
    return Texture(kind="image", image=_imported[key], scale=size)


def _texture(kind: str, albedo, finish, rng) -> Texture:
    a = np.asarray(albedo, dtype=np.float64)
    if kind == "tiles":  # colour b is the grout: a light neutral grey
        g = uniform(rng, (0.35, 0.7))
        b = np.array([g, g, g])
    else:
        b = a * uniform(rng, finish.contrast)
    return Texture(
        kind=kind,
        color_a=tuple(float(c) for c in np.clip(a, 0, 1)),
        color_b=tuple(float(c) for c in np.clip(b, 0, 1)),
        scale=uniform(rng, finish.scale),
        seed=int(rng.integers(0, 2**31 - 1)),
    )


def preset_families(name: str) -> tuple[str, ...]:
    """The ``families`` hint of a material preset (empty = fits any family)."""

    return tuple(load_preset(name).families)


def class_presets(spec, cls: str) -> dict[str, float]:
    """Preset weights of class ``cls`` for objects: the recipe's, or every preset of the class."""

    if spec.materials.get(cls) is not None:
        return dict(spec.materials.get(cls))
    return {n: 1.0 for n in list_presets(cls)}


def pick_object_material(
    spec, cls: str, rng: np.random.Generator, families: dict[str, float]
) -> tuple[str, str]:
    """Draw (family, preset) for one object of class ``cls``.

    The family is drawn from ``families`` among those that at least one of the class's presets
    suits (by the preset's ``families`` hint), then the preset among those that suit the family.
    If no combination fits, the hints are ignored. Returns (family, preset name)."""
    presets = {p: w for p, w in class_presets(spec, cls).items() if w > 0}
    fits = {p: preset_families(p) for p in presets}
    usable = {
        f: w
        for f, w in families.items()
        if w > 0 and any(not fam or f in fam for fam in fits.values())
    }
    if not usable:
        usable = {f: w for f, w in families.items() if w > 0}
        family = weighted(rng, usable)
        return family, weighted(rng, presets)
    family = weighted(rng, usable)
    ok = {p: w for p, w in presets.items() if not fits[p] or family in fits[p]}
    return family, weighted(rng, ok)
