"""In-memory ``mi.Mesh`` objects from the renderer-neutral arrays of :mod:`hiss_gen.render.meshes`."""

from __future__ import annotations

import numpy as np


def build_mi_mesh(
    mi,
    name: str,
    vertices: np.ndarray,
    normals: np.ndarray,
    faces: np.ndarray,
    bsdf,
    uv: np.ndarray | None = None,
    emitter=None,
):
    """An in-memory ``mi.Mesh`` with ``bsdf`` (an instantiated BSDF object) and optionally an
    area ``emitter`` (instantiated) attached.

    ``vertices``/``normals`` (N, 3) world space, ``faces`` (M, 3), ``uv`` optional (N, 2)."""
    props = mi.Properties()
    props["bsdf"] = bsdf
    if emitter is not None:
        props["emitter"] = emitter
    mesh = mi.Mesh(
        name,
        len(vertices),
        len(faces),
        props=props,
        has_vertex_normals=True,
        has_vertex_texcoords=uv is not None,
    )
    params = mi.traverse(mesh)

    def put(key, arr, dtype):
        # the buffer's own type: a JIT array (llvm/cuda) or a dynamic host array (scalar)
        params[key] = type(params[key])(np.ascontiguousarray(arr, dtype=dtype).ravel())

    put("vertex_positions", vertices, np.float32)
    put("vertex_normals", normals, np.float32)
    put("faces", faces, np.uint32)
    if uv is not None:
        put("vertex_texcoords", uv, np.float32)
    params.update()
    return mesh
