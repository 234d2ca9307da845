"""Sampling STD objects onto support surfaces (before physics).

Each object gets a class (S/T/D) from the recipe weights, a family and a material preset that
suit each other, random real-world dimensions, a random yaw (and, for bottles, cans, jars,
boxes and tumblers, sometimes lying on its side), and a start pose 1-3 cm above a support so
that ``hiss_gen.physics.settle`` drops it into a resting pose. Positions are rejection-sampled
inside the support rectangle (shrunk by its margin and the object's bounding circle) so that no
two objects' bounding circles overlap at the start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hiss_gen.compose.appearance import class_presets, pick_object_material
from hiss_gen.compose.sampling import integer, quat_from_matrix, rot_x, rot_z, uniform, weighted
from hiss_gen.spec import MeshRef, ObjectInstance, ObjectPart, Pose, SupportSurface
from hiss_gen.assets import FAMILY_PARTS, load_mesh, sample_material, sample_object_params
from hiss_gen.assets.household import PART_MATERIALS, sample_liquid
from hiss_gen.assets.library import keep_material

#: Families that may start lying on their side (they roll or rest stably that way).
LIE_FAMILIES: frozenset[str] = frozenset(
    {"bottle", "can", "jar", "box_object", "tumbler", "pet_bottle"}
)

#: Family name of objects imported from a folder of user meshes (``objects_from``).
IMPORTED_FAMILY = "imported"

#: Rough bulk densities (kg/m^3) by bsdf for the mass of the (solid) mesh volume.
_DENSITY = {"dielectric": 2500.0, "conductor": 5000.0, "plastic": 2300.0, "diffuse": 900.0}


@dataclass
class SupportSlot:
    """A support with its placement data: ``weight`` (relative share of objects) and
    ``clearance`` (free height above it, m)."""

    surface: SupportSurface
    weight: float
    clearance: float = math.inf


@dataclass
class _Body:
    mesh_ref: MeshRef
    family: str
    rot: np.ndarray  # (3, 3) body -> world rotation
    offset_xy: np.ndarray  # (2,) footprint centre in the rotated body frame
    radius: float  # bounding-circle radius of the footprint
    z_min: float  # lowest point in the rotated body frame
    height: float
    volume: float


def _body(ref: MeshRef, family: str, yaw: float, lying: bool, rng) -> _Body:

    mesh = load_mesh(ref)
    r = rot_z(yaw) @ rot_x(math.pi / 2) if lying else rot_z(yaw)
    v = mesh.vertices @ r.T
    lo, hi = v.min(axis=0), v.max(axis=0)
    c = (lo[:2] + hi[:2]) / 2
    radius = float(np.linalg.norm(v[:, :2] - c, axis=1).max())
    vol = float(abs(mesh.volume)) if mesh.is_volume else 0.2 * float(mesh.convex_hull.volume)
    return _Body(ref, family, r, c, radius, float(lo[2]), float(hi[2] - lo[2]), vol)


def object_count(spec, n_objects) -> tuple[int, int]:
    """The (lo, hi) object count: ``n_objects`` (int or (lo, hi)) overrides the recipe."""
    if n_objects is None:
        return tuple(spec.count)
    if isinstance(n_objects, (int, np.integer)):
        return (int(n_objects), int(n_objects))
    lo, hi = n_objects
    return (int(lo), int(hi))


def sample_objects(
    spec,
    slots: list[SupportSlot],
    rng: np.random.Generator,
    n_objects=None,
    library=None,
    tries: int = 40,
) -> list[ObjectInstance]:
    """Draw objects onto ``slots`` (see the module docstring); ids 1..N in placement order.

    ``spec``: the recipe's ``objects`` section; ``library``: the
    :class:`hiss_gen.assets.library.LibraryItem` list of ``objects_from``, used with probability
    ``spec.import_fraction`` (an item drawn by its weight; its class, material and size from its
    sidecars, else from the recipe, see :func:`library_object`). An object that fits nowhere
    (too big or tall for every support, or no free spot after ``tries`` draws per support) is
    skipped, so fewer than the drawn count may come back."""

    n = integer(rng, object_count(spec, n_objects))
    placed: dict[str, list[tuple[np.ndarray, float]]] = {s.surface.name: [] for s in slots}
    chosen = choose_surfaces(slots, integer(rng, spec.surfaces), rng)
    out: list[ObjectInstance] = []
    for _ in range(n):
        cls = weighted(rng, spec.classes)
        families = spec.class_families.get(cls, spec.families)
        family, preset = pick_object_material(spec, cls, rng, families)
        material = sample_material(preset, rng)
        yaw = uniform(rng, (-math.pi, math.pi))
        lie_draw = rng.random()
        name = None
        if library and rng.random() < spec.import_fraction:
            ref, material, name = library_object(spec, library, cls, material, rng)
            family = IMPORTED_FAMILY
        else:
            ref = MeshRef(
                source="procedural", family=family, params=sample_object_params(family, rng)
            )
        lying = family in LIE_FAMILIES and lie_draw < spec.lying
        body = _body(ref, family, yaw, lying, rng)
        drop = uniform(rng, spec.drop_height)
        spot = _find_spot(body, drop, chosen, placed, spec.gap, rng, tries)
        if spot is None and len(chosen) < len(slots):  # too big for the chosen ones: any other
            spot = _find_spot(body, drop, slots, placed, spec.gap, rng, tries)
        if spot is None:
            continue
        slot, xy = spot
        placed[slot.surface.name].append((xy, body.radius))
        top = slot.surface.center[2]
        pos = (
            float(xy[0] - body.offset_xy[0]),
            float(xy[1] - body.offset_xy[1]),
            float(top + drop - body.z_min),
        )
        oid = len(out) + 1
        mass = float(np.clip(_DENSITY[material.bsdf] * body.volume, 0.01, 3.0))
        out.append(
            ObjectInstance(
                id=oid,
                name=f"{name or family}_{oid:02d}",
                family=family,
                mesh=ref,
                pose=Pose(position=pos, quat=quat_from_matrix(body.rot)),
                material=material,
                support=slot.surface.name,
                mass=mass,
                parts=object_parts(ref, family, material, rng),
            )
        )
    return number_parts(out)


def library_object(spec, library, cls: str, material, rng):
    """(MeshRef with its ``target_size``, material, category) of one library object: the item
    drawn by weight; its class from its sidecar (or material preset, or own materials with
    ``keep``), else ``cls`` (the recipe's draw); its material the sidecar's preset, ``keep``, or
    else ``material`` when the class is the drawn one (or a preset of its class drawn from the
    recipe's class presets); its size from ``size`` / ``scale`` or ``spec.import_size``."""

    item = library[int(weighted(rng, {str(i): it.weight for i, it in enumerate(library)}))]
    size = item.target_size(rng, spec.import_size)
    ref = item.ref.model_copy(update={"params": {**item.ref.params, "target_size": size}})
    own = item.cls or ("D" if item.material == "keep" else None)
    if item.material == "keep":
        material = keep_material(item, own, rng)
    elif item.material is not None:
        material = sample_material(item.material, rng)
    elif own is not None and own != cls:
        material = sample_material(weighted(rng, class_presets(spec, own)), rng)
    return ref, material, item.category


def object_parts(ref: MeshRef, family: str, material, rng) -> tuple[ObjectPart, ...]:
    """The material parts of a multi-material family (:data:`hiss_gen.assets.FAMILY_PARTS`):
    the first part takes ``material``, the others draw theirs from
    :data:`hiss_gen.assets.household.PART_MATERIALS`; () for every other family (no rng draw,
    so one-material objects draw exactly as before). Part ids are set by :func:`number_parts`."""

    if ref.source != "procedural" or family not in FAMILY_PARTS:
        return ()
    parts = []
    for i, name in enumerate(FAMILY_PARTS[family]):
        m = material
        if i > 0:
            choice = PART_MATERIALS[family][name]
            m = (
                sample_liquid(rng)
                if choice == "liquid"
                else sample_material(weighted(rng, choice), rng)
            )
        parts.append(
            ObjectPart(
                id=1,
                name=name,
                material=m,
                mesh=MeshRef(source="procedural", family=f"{family}/{name}", params=ref.params),
            )
        )
    return tuple(parts)


def number_parts(objects: list[ObjectInstance]) -> list[ObjectInstance]:
    """Mask ids of parts: the first part shares its object's id, every other part gets the next
    id after all objects' (N + 1, N + 2, ... in object order), so object ids stay 1..N."""
    nxt = max((o.id for o in objects), default=0) + 1
    out = []
    for o in objects:
        if o.parts:
            parts = []
            for i, p in enumerate(o.parts):
                pid = o.id if i == 0 else nxt
                nxt += i > 0
                parts.append(p.model_copy(update={"id": pid}))
            o = o.model_copy(update={"parts": tuple(parts)})
        out.append(o)
    return out


def choose_surfaces(slots: list[SupportSlot], k: int, rng) -> list[SupportSlot]:
    """``k`` distinct slots drawn without replacement with probability ~ weight x area (the
    surfaces that get this scene's objects, so they are cluttered like HISS tabletops)."""
    pool = {
        str(i): s.weight * s.surface.size[0] * s.surface.size[1]
        for i, s in enumerate(slots)
        if s.weight > 0
    }
    out = []
    while pool and len(out) < k:
        i = weighted(rng, pool)
        out.append(slots[int(i)])
        del pool[i]
    return sorted(out, key=lambda s: slots.index(s))


def _find_spot(body: _Body, drop: float, slots, placed, gap, rng, tries):
    """(slot, world xy of the footprint centre) or None."""
    fits = []
    for s in slots:
        sx, sy = s.surface.size
        half = min(sx, sy) / 2 - s.surface.margin
        if s.weight > 0 and half >= body.radius and s.clearance >= body.height + drop + 0.01:
            fits.append(s)
    if not fits:
        return None
    weights = {str(i): s.weight * s.surface.size[0] * s.surface.size[1] for i, s in enumerate(fits)}
    for _ in range(3):
        s = fits[int(weighted(rng, weights))]
        sf = s.surface
        hx = sf.size[0] / 2 - sf.margin - body.radius
        hy = sf.size[1] / 2 - sf.margin - body.radius
        c, si = math.cos(sf.yaw), math.sin(sf.yaw)
        others = placed[sf.name]
        for _ in range(tries):
            lx, ly = uniform(rng, (-hx, hx)), uniform(rng, (-hy, hy))
            xy = np.array([sf.center[0] + c * lx - si * ly, sf.center[1] + si * lx + c * ly])
            if all(np.hypot(*(xy - q)) >= body.radius + r + gap for q, r in others):
                return s, xy
    return None
