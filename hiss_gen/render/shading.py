"""Renderer-neutral scene shading data shared by the Mitsuba and Blender backends: the shapes of
a Scene in render order with their labels, the diffuse stand-in albedo of the ground-truth pass,
metal reflectances, texture images. Pure numpy; no renderer imported.
"""

from __future__ import annotations

import re
from functools import lru_cache

import numpy as np

from hiss_gen.format.schema import OBJECT_CLASS_CODES as CLASS_CODES  # S, T, D -> 1, 2, 3
from hiss_gen.spec import Material, Scene

#: Approximate normal-incidence reflectance of Mitsuba's named conductors, linear sRGB (for
#: the diffuse ground-truth rgb) and in the near-IR around 850 nm (for the IR pass, which uses
#: a grey mirror: named metals are nearly colourless there). Others: grey 0.7 / 0.8.
CONDUCTOR_RGB: dict[str, tuple[float, float, float]] = {
    "Ag": (0.97, 0.96, 0.91), "Al": (0.91, 0.92, 0.92), "Au": (1.0, 0.78, 0.34),
    "Cu": (0.95, 0.64, 0.54), "Cr": (0.55, 0.56, 0.55),
}
CONDUCTOR_IR: dict[str, float] = {"Ag": 0.98, "Al": 0.87, "Au": 0.98, "Cu": 0.97, "Cr": 0.62}
IR_BLEND_MIN = 1e-3  # below this ir_albedo no diffuse lobe is blended into glass/metal in IR


@lru_cache(maxsize=64)
def texture_image(tex) -> np.ndarray:
    """(256, 256, 3) float32 linear RGB of a :class:`Texture` (cached; read-only)."""
    from hiss_gen.assets.textures import make_texture

    img = make_texture(tex, size=256)
    img.setflags(write=False)
    return img


def gt_albedo(m: Material):
    """Diffuse stand-in colour (linear RGB) of any material for the ground-truth rgb."""
    if m.bsdf in ("diffuse", "plastic"):
        return m.albedo
    if m.bsdf == "dielectric":
        return tuple(0.8 * t for t in m.tint)
    base = CONDUCTOR_RGB.get(m.conductor, (0.7, 0.7, 0.7)) if m.conductor != "none" else (1.0, 1.0, 1.0)
    return tuple(0.8 * b * s for b, s in zip(base, m.specular))


def safe_name(name: str) -> str:
    """``name`` with every character outside [A-Za-z0-9_] replaced by ``_`` (a renderer id)."""
    return re.sub(r"[^A-Za-z0-9_]", "_", name)


def scene_shapes(scene: Scene):
    """Every static shape and object in render order: ``(key, mesh_ref, to_world (4, 4),
    scale (3,), material, instance id, class code)``; room and furniture have id 0, class 0."""
    out = []
    for i, s in enumerate(scene.room.shell):
        out.append((f"room_{i:02d}_{safe_name(s.name)}", s.mesh, s.pose.matrix(), s.scale, s.material, 0, 0))
    for fi, f in enumerate(scene.furniture):
        for pi, s in enumerate(f.parts):
            out.append((f"furn_{fi:02d}_{pi:02d}_{safe_name(s.name)}", s.mesh, s.pose.matrix(), s.scale,
                        s.material, 0, 0))
    for o in scene.objects:
        out.append((f"obj_{o.id:05d}_{safe_name(o.name)}", o.mesh, o.pose.matrix(), o.scale, o.material,
                    o.id, CLASS_CODES[o.material.cls]))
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
