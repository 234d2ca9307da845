"""World-space meshes of a Scene (for ray casting and support detection; renderers build their
own). Shapes and objects: ``load_mesh(ref)``, scaled in the body frame, then posed."""

from __future__ import annotations

import numpy as np
import trimesh
from hiss_gen.assets import load_mesh


def posed_mesh(mesh_ref, pose, scale=(1.0, 1.0, 1.0)) -> trimesh.Trimesh:
    """The mesh of ``mesh_ref`` in world coordinates: body-frame ``scale`` (3,), then ``pose``."""

    m = load_mesh(mesh_ref)
    t = pose.matrix() @ np.diag([*scale, 1.0])
    m.apply_transform(t)
    return m


def scene_mesh(scene, objects: bool = True, hull_objects: bool = False):
    """One world mesh of the room shell, furniture and (optionally) objects.

    Returns ``(mesh, owner)``: ``owner`` (F,) int32 per face, the ObjectInstance id for object
    faces and 0 for room / furniture. ``hull_objects`` replaces each object by its convex hull
    (far fewer faces; enough for coarse visibility tests)."""
    parts, owners = [], []
    for s in scene.room.shell:
        parts.append(posed_mesh(s.mesh, s.pose, s.scale))
        owners.append(0)
    for f in scene.furniture:
        for s in f.parts:
            parts.append(posed_mesh(s.mesh, s.pose, s.scale))
            owners.append(0)
    if objects:
        for o in scene.objects:
            m = posed_mesh(o.mesh, o.pose, o.scale)
            parts.append(m.convex_hull if hull_objects else m)
            owners.append(o.id)
    owner = np.concatenate(
        [np.full(len(p.faces), k, dtype=np.int32) for p, k in zip(parts, owners)]
    )
    mesh = trimesh.util.concatenate(parts)
    return mesh, owner
