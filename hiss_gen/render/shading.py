"""Renderer-neutral scene shading data shared by the Mitsuba and Blender backends: the shapes of
a Scene in render order with their labels, the diffuse stand-in albedo of the ground-truth pass,
metal reflectances, texture images. Pure numpy; no renderer imported.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from hiss_gen.format.schema import OBJECT_CLASS_CODES as CLASS_CODES  # S, T, D -> 1, 2, 3
from hiss_gen.io import safe_name  # noqa: F401
from hiss_gen.spec import Material, Scene
from hiss_gen.assets.textures import load_image, make_texture, srgb_to_linear

#: Approximate normal-incidence reflectance of Mitsuba's named conductors, linear sRGB (for
#: the diffuse ground-truth rgb) and in the near-IR around 850 nm (for the IR pass, which uses
#: a grey mirror: named metals are nearly colourless there). Others: grey 0.7 / 0.8.
#: The IR pass's light in the film's channels: the projector in red, room light and daylight in
#: green (every IR material is grey, so the channels never mix). The backend splits the film into
#: the two components (:func:`hiss_gen.render.post.mix_ir`), so the room-light-to-projector ratio
#: is set on the image itself, not from an estimate at one point.
IR_DOTS_RGB: tuple[float, float, float] = (1.0, 0.0, 0.0)
IR_ROOM_RGB: tuple[float, float, float] = (0.0, 1.0, 0.0)

CONDUCTOR_RGB: dict[str, tuple[float, float, float]] = {
    "Ag": (0.97, 0.96, 0.91),
    "Al": (0.91, 0.92, 0.92),
    "Au": (1.0, 0.78, 0.34),
    "Cu": (0.95, 0.64, 0.54),
    "Cr": (0.55, 0.56, 0.55),
}
CONDUCTOR_IR: dict[str, float] = {"Ag": 0.98, "Al": 0.87, "Au": 0.98, "Cu": 0.97, "Cr": 0.62}
IR_BLEND_MIN = 1e-3  # below this ir_albedo no diffuse lobe is blended into glass/metal in IR


@lru_cache(maxsize=64)
def texture_image(tex) -> np.ndarray:
    """(256, 256, 3) float32 linear RGB of a :class:`Texture` (cached; read-only)."""

    img = make_texture(tex, size=256)
    img.setflags(write=False)
    return img


def gt_albedo(m: Material):
    """Diffuse stand-in colour (linear RGB) of any material for the ground-truth rgb."""
    if m.bsdf in ("diffuse", "plastic", "principled"):
        return m.albedo
    if m.bsdf == "dielectric":
        return tuple(0.8 * t for t in m.tint)
    base = (
        CONDUCTOR_RGB.get(m.conductor, (0.7, 0.7, 0.7))
        if m.conductor != "none"
        else (1.0, 1.0, 1.0)
    )
    return tuple(0.8 * b * s for b, s in zip(base, m.specular))


def scene_shapes(scene: Scene):
    """Every static shape and object in render order: ``(key, mesh_ref, to_world (4, 4),
    scale (3,), material, instance id, class code)``; room and furniture have id 0, class 0,
    except the parts of an imported scene (materials with ``maps``): id 0 and their own class,
    so the class map shows an imported room's glass and metal; an object with ``parts`` gives
    one entry per part (its own id, material and class)."""
    out = []
    for i, s in enumerate(scene.room.shell):
        c = CLASS_CODES[s.material.cls] if s.material.maps is not None else 0
        out.append(
            (
                f"room_{i:02d}_{safe_name(s.name)}",
                s.mesh,
                s.pose.matrix(),
                s.scale,
                s.material,
                0,
                c,
            )
        )
    for fi, f in enumerate(scene.furniture):
        for pi, s in enumerate(f.parts):
            out.append(
                (
                    f"furn_{fi:02d}_{pi:02d}_{safe_name(s.name)}",
                    s.mesh,
                    s.pose.matrix(),
                    s.scale,
                    s.material,
                    0,
                    0,
                )
            )
    for o in scene.objects:
        if o.parts:  # a multi-material object: each part its own shape, id and class
            for p in o.parts:
                out.append(
                    (
                        f"obj_{p.id:05d}_{safe_name(o.name)}_{safe_name(p.name)}",
                        p.mesh,
                        o.pose.matrix(),
                        o.scale,
                        p.material,
                        p.id,
                        CLASS_CODES[p.material.cls],
                    )
                )
            continue
        out.append(
            (
                f"obj_{o.id:05d}_{safe_name(o.name)}",
                o.mesh,
                o.pose.matrix(),
                o.scale,
                o.material,
                o.id,
                CLASS_CODES[o.material.cls],
            )
        )
    return out


def analytic_sphere(ref, to_world, scale):
    """``(centre (3,), radius)`` when a shape is a uniformly scaled primitive sphere, else None
    (an exact sphere, or a finely tessellated one, beats the icosphere for ground-truth depth)."""
    if ref.source != "procedural" or ref.family != "sphere" or "radius" not in ref.params:
        return None
    s = np.asarray(scale, dtype=np.float64)
    if not np.allclose(s, s[0]) or s[0] <= 0:
        return None
    return np.asarray(to_world, dtype=np.float64)[:3, 3], float(ref.params["radius"]) * float(s[0])


def ir_texture(img: np.ndarray, ir_albedo: float) -> np.ndarray:
    """(H, W) float32 near-IR reflectance of a texture ``img`` (H, W, 3) linear RGB: its
    luminance scaled to mean ``ir_albedo``, clipped to [0, 0.98]."""
    lum = img @ np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)
    return np.clip(lum * (ir_albedo / max(float(lum.mean()), 1e-4)), 0.0, 0.98).astype(np.float32)


#: Near-IR reflectance (grey) of an imported metal (class S) part.
IMPORTED_METAL_IR = 0.8
MAP_KINDS: tuple[str, ...] = ("base", "alpha", "roughness", "metallic", "normal", "emissive")


@lru_cache(maxsize=64)
def map_image(ref, kind: str, factor=(1.0, 1.0, 1.0), scale: float = 1.0) -> np.ndarray:
    """One channel set of an imported material's map (:class:`hiss_gen.spec.ImageRef`), ready
    for a renderer, float32, row 0 at v = 0 (cached; read-only):

    * ``base``/``emissive``: (H, W, 3) linear RGB (sRGB decoded) x ``factor``;
    * ``alpha``: (H, W) the base colour's alpha (1 where it has none) x ``scale``;
    * ``roughness``/``metallic``: (H, W) glTF's G / B channel x ``scale``;
    * ``normal``: (H, W, 3) tangent-space normal in [0, 1] encoding, x/y scaled by ``scale``
      (glTF ``normalTexture.scale``) and renormalised."""

    a = load_image(ref)
    c = a.shape[2]
    if kind in ("base", "emissive"):
        rgb = a[..., :3] if c >= 3 else np.repeat(a[..., :1], 3, axis=2)
        out = srgb_to_linear(rgb) * np.asarray(factor, dtype=np.float64)
    elif kind == "alpha":
        out = (a[..., 3] if c == 4 else a[..., 1] if c == 2 else np.ones(a.shape[:2])) * scale
    elif kind in ("roughness", "metallic"):
        ch = {"roughness": 1, "metallic": 2}[kind]
        out = (a[..., ch] if c >= 3 else a[..., 0]) * scale
    elif kind == "normal":
        n = 2.0 * a[..., :3].astype(np.float64) - 1.0
        n[..., :2] *= scale
        n /= np.maximum(np.linalg.norm(n, axis=2, keepdims=True), 1e-8)
        out = 0.5 * n + 0.5
    else:
        raise ValueError(f"unknown map kind {kind!r}; allowed: {', '.join(MAP_KINDS)}")
    out = np.ascontiguousarray(np.clip(out, 0.0, None), dtype=np.float32)
    out.setflags(write=False)
    return out


def ir_reflectance_map(m: Material):
    """Near-IR base reflectance of a ``principled`` material: a grey (float) or an (H, W)
    map (the base colour's luminance scaled to ``ir_albedo``); metals (class S) a grey mirror."""
    if m.cls == "S":
        return IMPORTED_METAL_IR
    if m.maps is not None and m.maps.base_color is not None:
        return ir_texture(map_image(m.maps.base_color, "base", m.albedo), m.ir_albedo)
    return float(m.ir_albedo)
