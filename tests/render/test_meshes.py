"""Render meshes: the crease split that gives smooth glassware and flat boxes
(:func:`hiss_gen.render.meshes.crease_split`), held against trimesh's ``smooth_shade``."""

import numpy as np
import pytest
import trimesh

from hiss_gen.assets import OBJECT_FAMILIES, build_mesh, sample_object_params
from hiss_gen.render.meshes import CREASE_ANGLE, crease_split, prepare_mesh


def _corners(v, n, f):
    """Per face corner (position, normal), faces sorted by their corner positions: (M, 3, 6)."""
    c = np.concatenate([v[f], n[f]], axis=2)
    order = np.lexsort(np.round(c[:, :, :3].reshape(len(f), -1), 9).T[::-1])
    return c[order]


def _cases():
    for fam in OBJECT_FAMILIES:
        yield fam, sample_object_params(fam, np.random.default_rng(3))
    yield "box", {"sx": 0.3, "sy": 0.2, "sz": 0.1}
    yield "cylinder", {"radius": 0.05, "height": 0.2}
    yield "sphere", {"radius": 0.04}


@pytest.mark.parametrize(
    "family,params", list(_cases()), ids=lambda x: x if isinstance(x, str) else ""
)
def test_crease_split_matches_trimesh_smooth_shade(family, params):
    mesh = build_mesh(family, params)
    # the reference from the bare arrays: a built mesh's cached face normals can be stale (below)
    ref = trimesh.graph.smooth_shade(
        trimesh.Trimesh(mesh.vertices, mesh.faces, process=False), angle=CREASE_ANGLE
    )
    v, n, f = crease_split(mesh.vertices, mesh.faces, CREASE_ANGLE)
    assert len(v) == len(ref.vertices), "a different split"
    assert f.shape == mesh.faces.shape and f.dtype == np.uint32
    assert np.allclose(
        _corners(v, n, f), _corners(ref.vertices, ref.vertex_normals, ref.faces), atol=1e-6
    )
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)


def test_box_is_flat_and_a_sphere_smooth():
    box = trimesh.creation.box((1.0, 2.0, 3.0))
    v, n, f = crease_split(box.vertices, box.faces)
    assert len(v) == 24  # 4 corners per side: every edge is a crease
    fn = box.face_normals
    assert np.allclose(n[f], fn[:, None, :])  # vertex normals are the face normals
    ball = trimesh.creation.icosphere(3)
    v, n, f = crease_split(ball.vertices, ball.faces)
    assert len(v) == len(ball.vertices)  # no crease: nothing split
    assert np.allclose(
        n, ball.vertices / np.linalg.norm(ball.vertices, axis=1, keepdims=True), atol=0.02
    )


def test_facet_is_its_own_flat_group():
    # a cylinder cap fan: coplanar large facet meeting the wall at 90 degrees, and a cone of
    # 20-degree steps: the steps below the crease angle are smooth, the cap stays flat
    cyl = trimesh.creation.cylinder(radius=0.1, height=0.05, sections=64)
    v, n, f = crease_split(cyl.vertices, cyl.faces)
    caps = np.abs(cyl.face_normals[:, 2]) > 0.99
    assert np.allclose(np.abs(n[f[caps]][..., 2]), 1.0)  # flat caps
    assert np.allclose(n[f[~caps]][..., 2], 0.0, atol=1e-9)  # smooth wall, normals radial


def test_normals_follow_the_winding_not_a_stale_cache():
    # the food container's cavity is an inverted hull; trimesh's concatenate kept its face
    # normals from before the inversion, so smooth_shade shaded the cavity as if it faced into
    # the wall. The split takes the normals from the winding: the cavity faces into the cavity.
    mesh = build_mesh(
        "food_container", sample_object_params("food_container", np.random.default_rng(3))
    )
    v, n, f = crease_split(mesh.vertices, mesh.faces)
    wound = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    assert (np.einsum("ij,ij->i", n[f].mean(axis=1), wound) > 0).all()
    inner = len(f) // 2  # concatenate([outer, inner])
    radial = mesh.triangles_center[inner:] * [1.0, 1.0, 0.0]
    assert np.mean(np.einsum("ij,ij->i", n[f[inner:]].mean(axis=1), radial) < 0) > 0.95


def test_prepare_mesh_read_only_and_degenerate_faces():
    mesh = trimesh.Trimesh(
        vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]],
        faces=[[0, 1, 2], [0, 1, 3]],
        process=False,
    )  # the second: zero area
    a = prepare_mesh(mesh)
    assert not a.vertices.flags.writeable and not a.normals.flags.writeable
    assert np.isfinite(a.normals).all()
    assert np.allclose(a.normals[a.faces[0]], [0, 0, 1])
