"""World-space geometry of a Scene: every shape's mesh with its scale and pose applied.

Shared by the exporters (USD, preview) and anything else that needs triangles in world metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiss_gen.spec import Material, MeshRef, Pose, Scene
from hiss_gen.compose.geometry import posed_mesh


@dataclass
class PosedMesh:
    """One shape in world coordinates: ``vertices`` (n, 3) float64 metres, ``faces`` (m, 3) int."""

    name: str
    kind: str  # "room" | "furniture" | "object"
    object_id: int  # ObjectInstance.id for objects, 0 otherwise
    material: Material
    vertices: np.ndarray
    faces: np.ndarray


def _posed(name, kind, oid, mesh_ref: MeshRef, scale, pose: Pose, material) -> PosedMesh:

    m = posed_mesh(mesh_ref, pose, scale)
    return PosedMesh(name, kind, oid, material, np.asarray(m.vertices), np.asarray(m.faces))


def scene_meshes(scene: Scene, include=("room", "furniture", "object")) -> list[PosedMesh]:
    """All shapes of ``scene`` posed in world coordinates, in a fixed order (room, furniture,
    objects)."""
    out: list[PosedMesh] = []
    if "room" in include:
        for s in scene.room.shell:
            out.append(_posed(s.name, "room", 0, s.mesh, s.scale, s.pose, s.material))
    if "furniture" in include:
        for f in scene.furniture:
            for s in f.parts:
                out.append(
                    _posed(
                        f"{f.name}/{s.name}", "furniture", 0, s.mesh, s.scale, s.pose, s.material
                    )
                )
    if "object" in include:
        for o in scene.objects:
            if o.parts:  # multi-material: one mesh per part, with the part's id and material
                out += [
                    _posed(
                        f"{o.name}/{p.name}", "object", p.id, p.mesh, o.scale, o.pose, p.material
                    )
                    for p in o.parts
                ]
                continue
            out.append(_posed(o.name, "object", o.id, o.mesh, o.scale, o.pose, o.material))
    return out


def display_color(m: Material) -> tuple[float, float, float]:
    """A plausible flat RGB for previews/USD: albedo, tint for glass, specular for metals."""
    if m.bsdf == "dielectric":
        return tuple(0.6 + 0.4 * np.asarray(m.tint) * np.array([0.8, 0.9, 1.0]))
    if m.bsdf == "conductor":
        return tuple(np.clip(np.asarray(m.specular) * 0.8, 0, 1))
    if m.texture is not None:
        return tuple((np.asarray(m.texture.color_a) + np.asarray(m.texture.color_b)) / 2)
    return tuple(m.albedo)
