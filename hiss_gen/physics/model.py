"""Compile a Scene into a MuJoCo model with ``mujoco.MjSpec`` (in code, no XML).

* Room shell and furniture parts are static world geoms: ``box``/``wall``/``quad``/``cylinder``/
  ``sphere`` primitives become exact MuJoCo primitives (a wall with a window is four boxes, a
  one-sided quad a 20 cm slab behind its face); any other mesh collides as its convex hull.
* Each object is a body with a free joint and one mesh geom per convex collision piece
  (:func:`hiss_gen.physics.collision.collision_parts`), the instance's per-axis ``scale`` applied
  to the piece vertices. Mass, centre of mass and full inertia are set explicitly from the
  scaled true mesh (trimesh mass properties at the material's density): MuJoCo would derive
  them from the pieces, which overlap and overfill cavities.
"""

from __future__ import annotations

import dataclasses
import json
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
import trimesh

from hiss_gen.physics.config import SettleConfig
from hiss_gen.assets import is_hollow, load_mesh, mesh_key
from hiss_gen.physics.collision import collision_templates, expand, resolve_method

_BOX_FAMILIES = ("box", "wall", "quad", "cylinder", "sphere")
_QUAD_THICKNESS = 0.2  # m: a one-sided quad (a floor) is a slab this thick behind it: no tunnelling


@dataclass
class ObjectBody:
    """One object's physical data. ``mesh``: the scaled true mesh in the object frame;
    ``templates``: scaled convex collision pieces as (vertices (n, 3) float64, faces (m, 3)
    int32, turns about z in rad) (see :mod:`hiss_gen.physics.collision`); ``mass`` kg, ``com``
    (3,) m and ``inertia`` (3, 3) kg m^2 about the com, object frame."""

    name: str
    mesh: object
    templates: list
    density: float
    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass
class BuiltModel:
    """A compiled model and the bookkeeping to read it back: ``objects[i]`` is body ``i + 1``
    (with free joint ``i``), ``collision_s`` the CPU seconds spent getting collision pieces."""

    spec: object
    model: object
    objects: list[ObjectBody]
    collision_s: float = 0.0
    static_geoms: int = 0
    notes: list[str] = field(default_factory=list)


def density_for(material, config: SettleConfig, family: str | None = None) -> float:
    """kg/m^3 of an object: ``config.family_densities[family]`` if listed, else the first
    keyword of ``config.densities`` found in the material's preset name, else
    ``config.bsdf_densities[material.bsdf]``, else 1000."""
    if family in config.family_densities:
        return float(config.family_densities[family])
    preset = material.preset.lower()
    for word, rho in config.densities.items():
        if word in preset:
            return float(rho)
    return float(config.bsdf_densities.get(material.bsdf, 1000.0))


_BODY_LRU = 256
_bodies: OrderedDict = OrderedDict()


def object_body(obj, config: SettleConfig) -> ObjectBody:
    """Load an ObjectInstance's mesh, scale it, and get its collision pieces and inertia.

    Memoised in memory by (mesh content hash, scale, density, decomposition settings): a scene
    settled again (or an object re-used) costs nothing here. The returned mesh is shared: do
    not modify it."""

    hollow = _is_hollow(obj.family, is_hollow)
    rho = density_for(obj.material, config, obj.family)

    method = resolve_method(obj.mesh, hollow, config)
    key = (
        mesh_key(obj.mesh),
        tuple(obj.scale),
        rho,
        hollow,
        json.dumps(config.decomposition_settings(method), sort_keys=True),
    )
    hit = _bodies.get(key)
    if hit is None:
        hit = _make_body(obj, hollow, rho, config)
        _bodies[key] = hit
        while len(_bodies) > _BODY_LRU:
            _bodies.popitem(last=False)
    else:
        _bodies.move_to_end(key)
    return dataclasses.replace(hit, name=obj.name)


def _make_body(obj, hollow: bool, rho: float, config: SettleConfig) -> ObjectBody:

    mesh = load_mesh(obj.mesh)
    templates = collision_templates(obj.mesh, hollow, config, mesh=mesh)
    scale = np.asarray(obj.scale, dtype=np.float64)
    if not np.allclose(scale, 1.0):
        mesh.apply_transform(np.diag([*scale, 1.0]))
        if scale[0] != scale[1]:  # turning about z and a non-uniform x/y scale do not commute
            templates = [(v, f, (0.0,)) for v, f in expand(templates)]
        templates = [(v * scale, f, a) for v, f, a in templates]
    mesh.density = rho
    props = mesh.mass_properties
    mass = float(props["mass"])
    com = np.asarray(props["center_mass"], dtype=np.float64)
    inertia = np.asarray(props["inertia"], dtype=np.float64)
    if not (np.isfinite(mass) and mass > 0):
        # Not a closed volume (an imported open surface): fall back to its convex hull.
        hull = mesh.convex_hull
        hull.density = rho
        props = hull.mass_properties
        mass = float(props["mass"])
        com = np.asarray(props["center_mass"], dtype=np.float64)
        inertia = np.asarray(props["inertia"], dtype=np.float64)
    # only the vertices are read later: a bare copy, without the mass-property and hull caches
    # trimesh keeps on the mesh (about 1 MB per object, most of a worker's growth over scenes)
    lean = trimesh.Trimesh(
        vertices=np.array(mesh.vertices), faces=np.array(mesh.faces), process=False
    )
    return ObjectBody(obj.name, lean, templates, rho, mass, com, inertia)


def _is_hollow(family: str, is_hollow) -> bool:
    try:
        return bool(is_hollow(family))
    except Exception:  # an imported object's family name is free text: treat as hollow-capable
        return True


def build_model(scene, config: SettleConfig | None = None, objects=None, bodies=None) -> BuiltModel:
    """MjSpec + compiled MjModel of ``scene`` (static shell and furniture, free objects).

    objects : the ObjectInstances to simulate (default ``scene.objects``), placed at their poses.
    bodies : precomputed :class:`ObjectBody` by name (reused across passes).
    """
    import time

    import mujoco

    config = config or SettleConfig()
    objects = list(scene.objects if objects is None else objects)
    spec = mujoco.MjSpec()
    spec.modelname = "settle"
    opt = spec.option
    opt.timestep = config.timestep
    opt.impratio = config.impratio
    opt.cone = {
        "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC,
        "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL,
    }[config.cone]
    opt.integrator = {
        "euler": mujoco.mjtIntegrator.mjINT_EULER,
        "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
        "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    }[config.integrator]
    opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    opt.sleep_tolerance = config.sleep_tolerance
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE

    n_static = 0
    for shape in [*scene.room.shell, *(p for f in scene.furniture for p in f.parts)]:
        n_static += _add_static(spec, shape, config, scene.supports)

    t0 = time.process_time()
    built = []
    for obj in objects:
        body = (bodies or {}).get(obj.name) or object_body(obj, config)
        built.append(body)
    collision_s = time.process_time() - t0

    for obj, ob in zip(objects, built):
        b = spec.worldbody.add_body(
            name=obj.name, pos=list(obj.pose.position), quat=list(obj.pose.quat)
        )
        b.add_freejoint()
        b.explicitinertial = True
        b.mass = ob.mass
        b.ipos = ob.com
        i = ob.inertia
        b.fullinertia = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]
        for k, (v, f, turns) in enumerate(ob.templates):
            mname = f"{obj.name}/{k}"
            spec.add_mesh(
                name=mname,
                uservert=np.ascontiguousarray(v, dtype=np.float64).ravel().tolist(),
                userface=np.ascontiguousarray(f, dtype=np.int32).ravel().tolist(),
            )
            for a in turns:  # one mesh, one geom per turn about the body's z axis
                b.add_geom(
                    type=mujoco.mjtGeom.mjGEOM_MESH,
                    meshname=mname,
                    quat=[float(np.cos(a / 2)), 0.0, 0.0, float(np.sin(a / 2))],
                    condim=config.condim,
                    friction=list(config.friction),
                    solref=list(config.solref),
                    solimp=[*config.solimp, 0.5, 2.0],
                    margin=config.margin,
                )
    model = spec.compile()
    return BuiltModel(spec, model, built, collision_s, n_static)


def _add_static(spec, shape, config: SettleConfig, supports=()) -> int:
    """Add the world geoms of one static Shape; returns how many were added."""
    import mujoco

    ref = shape.mesh
    pose = shape.pose
    scale = np.asarray(shape.scale, dtype=np.float64)
    rot = pose.matrix()[:3, :3]
    pos = np.asarray(pose.position, dtype=np.float64)
    kw = dict(
        condim=3,
        friction=list(config.friction),
        solref=list(config.solref),
        solimp=[*config.solimp, 0.5, 2.0],
    )
    fam = ref.family if ref.source == "procedural" else None
    p = ref.params

    def box(center_local, half):
        c = pos + rot @ (np.asarray(center_local) * scale)
        spec.worldbody.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=c.tolist(),
            quat=list(pose.quat),
            size=(np.asarray(half) * scale).tolist(),
            **kw,
        )

    if fam == "box":
        box((0, 0, 0), (p["sx"] / 2, p["sy"] / 2, p["sz"] / 2))
        return 1
    if fam == "quad":
        t = _QUAD_THICKNESS / max(scale[2], 1e-9)
        box((0, 0, -t / 2), (p["sx"] / 2, p["sy"] / 2, t / 2))
        return 1
    if fam == "wall":
        return _add_wall(box, p)
    if fam == "cylinder" and np.isclose(scale[0], scale[1]):
        spec.worldbody.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            pos=pos.tolist(),
            quat=list(pose.quat),
            size=[p["radius"] * scale[0], p["height"] / 2 * scale[2], 0],
            **kw,
        )
        return 1
    if fam == "sphere" and np.allclose(scale, scale[0]):
        spec.worldbody.add_geom(
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            pos=pos.tolist(),
            size=[p["radius"] * scale[0], 0, 0],
            **kw,
        )
        return 1
    # Any other mesh (an imported scene, a file furniture piece): its hull would fill rooms and
    # shelves, so it collides as its own surface near the supports instead.
    return _add_surface_prisms(spec, shape, supports, config, kw)


def _add_surface_prisms(spec, shape, supports, config: SettleConfig, kw) -> int:
    """The triangles of a static mesh near the support surfaces, each as a thin convex prism
    (the triangle extruded ``static_thickness`` m against its normal): objects meet the true
    surface. Near = the triangle's box touches a support rectangle grown by ``static_reach``
    sideways and from 5 cm below to ``static_reach`` above its top. At most
    ``max_static_triangles`` (the ones closest to a support centre; a warning says so)."""
    import warnings

    import mujoco

    mesh = load_mesh(shape.mesh)
    m = shape.pose.matrix() @ np.diag([*shape.scale, 1.0])
    v = np.asarray(mesh.vertices) @ m[:3, :3].T + m[:3, 3]
    tri = v[np.asarray(mesh.faces)]
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    near = np.zeros(len(tri), dtype=bool)
    dist = np.full(len(tri), np.inf)
    reach = config.static_reach
    for s in supports:
        c, sn = np.cos(s.yaw), np.sin(s.yaw)
        hx, hy = s.size[0] / 2 + reach, s.size[1] / 2 + reach
        ex = abs(c) * hx + abs(sn) * hy  # world box of the grown, rotated rectangle
        ey = abs(sn) * hx + abs(c) * hy
        blo = np.array([s.center[0] - ex, s.center[1] - ey, s.center[2] - 0.05])
        bhi = np.array([s.center[0] + ex, s.center[1] + ey, s.center[2] + reach])
        hit = ((lo <= bhi) & (hi >= blo)).all(axis=1)
        near |= hit
        d = np.linalg.norm(tri.mean(axis=1) - np.asarray(s.center), axis=1)
        dist = np.where(hit, np.minimum(dist, d), dist)
    idx = np.flatnonzero(near)
    if len(idx) > config.max_static_triangles:
        warnings.warn(
            f"settle: static mesh {shape.name!r} has {len(idx)} triangles near the supports; "
            f"colliding with the {config.max_static_triangles} closest (SettleConfig."
            "max_static_triangles)",
            stacklevel=4,
        )
        idx = idx[np.argsort(dist[idx], kind="stable")[: config.max_static_triangles]]
    n = 0
    for i in idx:
        t = tri[i]
        nrm = np.cross(t[1] - t[0], t[2] - t[0])
        area2 = np.linalg.norm(nrm)
        if area2 < 2e-8:  # < 0.1 cm^2: a sliver
            continue
        pts = np.vstack([t, t - config.static_thickness * nrm / area2])
        mname = f"static/{shape.name}/{n}"
        spec.add_mesh(name=mname, uservert=pts.ravel().tolist())
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mname, **kw)
        n += 1
    return n


def _add_wall(box, p) -> int:
    """A wall primitive (x-z slab, thickness along y) as boxes: one, or four around a window."""
    sx, sz, ty = p["sx"], p["sz"], p["thickness"]
    ww, wh = p.get("window_w", 0.0), p.get("window_h", 0.0)
    if ww <= 0 or wh <= 0:
        box((0, 0, 0), (sx / 2, ty / 2, sz / 2))
        return 1
    wx, wz = p.get("window_x", 0.0), p.get("window_z", 0.0)
    x0, x1, z0, z1 = wx - ww / 2, wx + ww / 2, wz - wh / 2, wz + wh / 2
    hx, hz = sx / 2, sz / 2
    n = 0
    for cx0, cx1, cz0, cz1 in (
        (-hx, x0, -hz, hz),
        (x1, hx, -hz, hz),
        (x0, x1, -hz, z0),
        (x0, x1, z1, hz),
    ):
        if cx1 - cx0 > 1e-6 and cz1 - cz0 > 1e-6:
            box(((cx0 + cx1) / 2, 0, (cz0 + cz1) / 2), ((cx1 - cx0) / 2, ty / 2, (cz1 - cz0) / 2))
            n += 1
    return n
