"""``compose(recipe, rng, rig, seed)``: one Scene drawn from a recipe.

Reads top to bottom: room size and windows, shell, furniture (built, then laid out), support
surfaces, lights, objects. Every random draw comes from the passed rng in this fixed order, so
the same recipe and seed give a byte-identical scene JSON in any process.
"""

from __future__ import annotations

import math

import numpy as np

from hiss_gen.compose.appearance import sample_finish
from hiss_gen.compose.furniture import DEFAULT_PLACE, DEFAULT_SIZES, build_piece
from hiss_gen.compose.layout import Layout
from hiss_gen.compose.lights import ceiling_lights, lamps, window_lights
from hiss_gen.compose.objects import SupportSlot, sample_objects
from hiss_gen.compose.recipe import Finish, Recipe, load_recipe
from hiss_gen.compose.room import build_shell, sample_windows
from hiss_gen.compose.sampling import integer, path_safe, rot_z, uniform, yaw_quat
from hiss_gen.compose.views import furniture_boxes, inside_boxes
from hiss_gen.errors import ConfigError
from hiss_gen.spec import Furniture, MeshRef, Pose, Room, Scene, Shape, StereoRig, SupportSurface
from hiss_gen.assets.library import load_library
from hiss_gen.compose.external import clearances, load_external_shapes
from hiss_gen.compose.geometry import posed_mesh
from hiss_gen.compose.raycast import upward_hits
from hiss_gen.compose.supports import detect_supports

#: Default finishes by kind when a recipe gives none (preset weights).
_DEFAULT_FINISH = {"diffuse_furniture": 2.0, "wood": 1.0}
_SOFT_FINISH = {"fabric": 1.0}

#: Room height given to an external mesh lower than this (no ceiling), metres.
EXTERNAL_MIN_HEIGHT = 2.6


def compose(
    recipe: Recipe | str,
    rng: np.random.Generator,
    rig: StereoRig,
    seed: int,
    scene_id: str | None = None,
    n_objects: int | tuple[int, int] | None = None,
) -> Scene:
    """Draw one :class:`Scene` from ``recipe`` (a Recipe, or a recipe name / YAML path).

    ``rng`` supplies every random draw; ``seed`` is recorded (the caller made ``rng`` from it);
    ``rig`` is the stereo camera of the scene; ``scene_id`` defaults to ``f"{slug}_{seed:06d}"``
    (path-safe for the D3RoMa loader); ``n_objects`` (int or (lo, hi)) overrides the recipe's
    object count. Objects start 1-3 cm above their supports (``settled=False``); views are added
    by :func:`hiss_gen.compose.sample_views`."""
    if isinstance(recipe, str):
        recipe = load_recipe(recipe)
    scene_id = scene_id if scene_id is not None else f"{recipe.slug}_{int(seed):06d}"
    if not path_safe(scene_id):
        raise ConfigError(
            f"scene_id {scene_id!r} contains glass/mirror/bed, which the D3RoMa "
            "HISS loader skips in paths"
        )
    windows = []
    if recipe.external_mesh is not None:
        room, furniture, slots, size = _external_room(recipe)
    else:
        room, furniture, slots, size, windows = _procedural_room(recipe, rng)
    supports = [s.surface for s in slots]

    # --- Lights -------------------------------------------------------------------------------
    boxes = furniture_boxes(furniture)
    lights = ceiling_lights(recipe.lights, size, rng)
    if recipe.external_mesh is not None:
        lights = _under_ceiling(lights, room)
    lights += lamps(
        recipe.lights, size, supports, rng, blocked=lambda p: inside_boxes(p, boxes, 0.05)
    )
    if recipe.room is not None:
        lights += window_lights(recipe.lights, size, windows, recipe.room.wall_thickness, rng)

    # --- Objects ------------------------------------------------------------------------------
    library = None
    if recipe.objects_from:  # a folder of user meshes with sidecars (hiss_gen.assets.library)
        library = load_library(recipe.resolve(recipe.objects_from))
    objects = sample_objects(recipe.objects, slots, rng, n_objects=n_objects, library=library)

    return Scene(
        scene_id=scene_id,
        recipe=recipe.name,
        seed=int(seed),
        room=room,
        furniture=tuple(furniture),
        objects=tuple(objects),
        lights=tuple(lights),
        rig=rig,
    )


# ---------------------------------------------------------------------------------------------
# Procedural room


def _procedural_room(recipe: Recipe, rng):
    spec = recipe.room
    size = tuple(uniform(rng, r) for r in spec.size)
    windows = sample_windows(spec.windows, size, rng)
    shell = build_shell(spec, size, windows, rng)
    room = Room(size=size, shell=shell, windows=len(windows))

    layout = Layout(size[:2], windows)
    furniture, slots = [], []
    counters: dict[str, int] = {}
    first: dict[str, object] = {}  # line key -> placement of its first piece (for `near`)
    for i, item in enumerate(recipe.furniture):
        n = integer(rng, item.count)
        for j in range(n):
            piece, mats = _build(item, rng)
            fp = piece.footprint()
            pl = None
            if item.near is not None and item.near in first:
                pl = layout.try_place_near(rng, fp, piece.z_range, first[item.near], item.relation)
            if pl is None:
                pl = layout.try_place(
                    rng, fp, piece.z_range, item.place or DEFAULT_PLACE[item.kind]
                )
            if pl is None:
                if item.optional or j >= item.count[0]:  # beyond the minimum count: optional
                    continue
                raise ConfigError(
                    f"{recipe.file or recipe.name}: furniture[{i}] ({item.kind}): no free spot "
                    f"in a {size[0]:.2f} x {size[1]:.2f} m room after 200 tries; enlarge "
                    f"room.size, lower its count or size, or set optional: true"
                )
            first.setdefault(item.key, pl)
            k = counters.get(item.key, 0)
            counters[item.key] = k + 1
            f, f_slots = _to_world(f"{item.key}{k}", piece, mats, pl, item.holds_objects)
            furniture.append(f)
            slots += f_slots
    return room, furniture, slots, size, windows


def _build(item, rng):
    """Build the piece of a furniture line with its three finishes (body, top, accent)."""
    size = tuple(uniform(rng, r) for r in (item.size or DEFAULT_SIZES[item.kind]))
    opt = {
        "chairs": integer(rng, item.chairs),
        "levels": item.levels,
        "mount_height": item.mount_height,
    }
    piece = build_piece(item.kind, size, rng, **opt)
    soft = item.kind in ("sofa", "bed")
    body = sample_finish(
        item.finish or Finish(presets=_SOFT_FINISH if soft else _DEFAULT_FINISH), rng
    )
    top = sample_finish(item.top, rng) if item.top else body
    accent = sample_finish(item.accent, rng) if item.accent else body
    if soft and not item.accent:  # wooden frame under the fabric
        accent = sample_finish(Finish(presets=_DEFAULT_FINISH), rng)
    return piece, {"body": body, "top": top, "accent": accent}


def _to_world(name, piece, mats, pl, holds: float):
    """Move a local piece to its placement: Furniture (box Shapes) and its SupportSlots."""
    r = rot_z(pl.yaw)
    origin = np.array([pl.x, pl.y, 0.0])
    parts = []
    for p in piece.parts:
        c = r @ np.asarray(p.center) + origin
        parts.append(
            Shape(
                name=f"{name}_{p.name}",
                mesh=MeshRef(
                    source="procedural",
                    family="box",
                    params={"sx": float(p.size[0]), "sy": float(p.size[1]), "sz": float(p.size[2])},
                ),
                pose=Pose(
                    position=tuple(float(v) for v in c), quat=yaw_quat(_wrap(pl.yaw + p.yaw))
                ),
                material=mats[p.finish],
            )
        )
    slots = []
    for s in piece.supports:
        c = r @ np.asarray(s.center) + origin
        surf = SupportSurface(
            name=f"{name}_{s.surface}",
            center=tuple(float(v) for v in c),
            size=(float(s.size[0]), float(s.size[1])),
            yaw=_wrap(pl.yaw),
        )
        slots.append(SupportSlot(surf, holds * s.weight, s.clearance))
    return Furniture(
        name=name, kind=piece.kind, parts=tuple(parts), supports=tuple(sl.surface for sl in slots)
    ), slots


def _wrap(a: float) -> float:
    """Angle in (-pi, pi]."""
    a = math.fmod(a + math.pi, 2 * math.pi)
    if a < 0:
        a += 2 * math.pi
    return float(a - math.pi) if a != 0 else float(math.pi)


# ---------------------------------------------------------------------------------------------
# External scene mesh


def _external_room(recipe: Recipe):

    # the shell (one shape, or one per material of a file with materials) and the whole mesh
    # in the room frame, floor surface at z = 0
    shapes, mesh = load_external_shapes(recipe)
    ext = mesh.extents
    # A mesh without a ceiling (a furnished floor plan) still gets a room height for lights
    # and cameras.
    size = (float(ext[0]), float(ext[1]), max(float(mesh.bounds[1, 2]), EXTERNAL_MIN_HEIGHT))
    d = recipe.supports
    found = detect_supports(
        mesh,
        min_area=d.min_area,
        normal_tol_deg=d.normal_tol_deg,
        height_tol=d.height_tol,
        min_height=d.min_height,
        max_height=d.max_height,
    )
    if not found:
        raise ConfigError(
            f"{recipe.file or recipe.name}: external_mesh: no horizontal support of at least "
            f"{d.min_area} m^2 between {d.min_height} and {d.max_height} m found; check "
            f"up_axis ({recipe.up_axis!r}) and scale ({recipe.scale}), or relax 'supports'"
        )
    clear = clearances(mesh, found)
    slots = [SupportSlot(s, 1.0, c) for s, c in zip(found, clear)]
    room = Room(size=size, shell=tuple(shapes), windows=0)
    furniture = [Furniture(name="external", kind="external", parts=(), supports=tuple(found))]
    return room, furniture, slots, size


def _under_ceiling(lights, room: Room):
    """Move ceiling panels of an external mesh 2 cm below the surface above them (its real
    ceiling), if there is one below the room height."""

    tri = np.vstack([np.asarray(posed_mesh(s.mesh, s.pose, s.scale).triangles) for s in room.shell])
    pts = np.array([[lt.pose.position[0], lt.pose.position[1], 1.2] for lt in lights]).reshape(
        -1, 3
    )
    up = upward_hits(tri, pts)
    out = []
    for lt, d in zip(lights, up):
        z = min(lt.pose.position[2], 1.2 + float(d) - 0.02)
        out.append(lt.model_copy(update={"pose": Pose(position=(*lt.pose.position[:2], z))}))
    return out
