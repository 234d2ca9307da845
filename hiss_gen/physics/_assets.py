"""The few ``hiss_gen.assets`` functions physics needs, resolved lazily in one place."""

from __future__ import annotations
from hiss_gen.assets import is_hollow as f, load_mesh as f, mesh_key as f


def load_mesh(ref):
    """``hiss_gen.assets.load_mesh``: a new trimesh for a MeshRef (object frame, metres)."""

    return f(ref)


def mesh_key(ref) -> str:
    """``hiss_gen.assets.mesh_key``: content hash of what the MeshRef resolves to."""

    return f(ref)


def is_hollow(family: str) -> bool:
    """``hiss_gen.assets.is_hollow``: whether a family needs a convex decomposition."""

    return f(family)
