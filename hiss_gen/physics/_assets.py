"""The few ``hiss_gen.assets`` functions physics needs, in one place: ``load_mesh`` (a new
trimesh for a MeshRef, object frame, metres), ``mesh_key`` (content hash of what a MeshRef
resolves to) and ``is_hollow`` (whether a family needs a convex decomposition)."""

from __future__ import annotations

from hiss_gen.assets import is_hollow, load_mesh, mesh_key  # noqa: F401
