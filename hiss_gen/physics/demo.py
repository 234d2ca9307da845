"""Hand-built scenes: a room with a floor and a wall, a table (box furniture with one support
surface) and objects posed a little above the table top, made from spec models only (no
recipe, no compose), so a test or a demo states exactly what it drops where.

>>> import numpy as np
>>> from hiss_gen.physics import settle
>>> from hiss_gen.physics.demo import make_scene, tabletop_objects
>>> out, report = settle(make_scene(tabletop_objects()), np.random.default_rng(0))
"""

from __future__ import annotations

import math

from hiss_gen.spec import (
    CameraIntrinsics,
    Furniture,
    Material,
    MeshRef,
    ObjectInstance,
    Pose,
    Room,
    Scene,
    Shape,
    StereoRig,
    SupportSurface,
)
from hiss_gen.assets import load_mesh

TABLE_TOP = 0.75  # m
TABLE_SIZE = (1.0, 0.6)  # m

GLASS = Material(preset="clear_glass", cls="T", bsdf="dielectric", ior=1.5)
STEEL = Material(preset="polished_steel", cls="S", bsdf="conductor")
CERAMIC = Material(preset="glazed_ceramic", cls="D", bsdf="plastic")
WOOD = Material(preset="wood", cls="D", bsdf="diffuse")


def _rig() -> StereoRig:
    k = CameraIntrinsics(width=64, height=36, fx=50.0, fy=50.0, cx=31.5, cy=17.5)
    return StereoRig(name="test", ir=k, baseline=0.055, color=k)


def room_and_table() -> tuple[Room, Furniture]:
    floor = Shape(
        name="floor",
        mesh=MeshRef(source="procedural", family="quad", params={"sx": 4.0, "sy": 4.0}),
        material=WOOD,
    )
    wall = Shape(
        name="wall0",
        mesh=MeshRef(
            source="procedural",
            family="wall",
            params={
                "sx": 4.0,
                "sz": 2.5,
                "thickness": 0.1,
                "window_w": 1.0,
                "window_h": 0.8,
                "window_x": 0.5,
                "window_z": 0.2,
            },
        ),
        pose=Pose(position=(0.0, 2.05, 1.25)),
        material=WOOD,
    )
    room = Room(size=(4.0, 4.0, 2.5), shell=(floor, wall))
    top_t = 0.04
    top = Shape(
        name="table_top",
        mesh=MeshRef(
            source="procedural",
            family="box",
            params={"sx": TABLE_SIZE[0], "sy": TABLE_SIZE[1], "sz": top_t},
        ),
        pose=Pose(position=(0.0, 0.0, TABLE_TOP - top_t / 2)),
        material=WOOD,
    )
    legs = tuple(
        Shape(
            name=f"table_leg{i}",
            mesh=MeshRef(
                source="procedural",
                family="box",
                params={"sx": 0.05, "sy": 0.05, "sz": TABLE_TOP - top_t},
            ),
            pose=Pose(position=(sx * 0.45, sy * 0.25, (TABLE_TOP - top_t) / 2)),
            material=WOOD,
        )
        for i, (sx, sy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1)))
    )
    table = Furniture(
        name="table",
        kind="table",
        parts=(top, *legs),
        supports=(SupportSurface(name="table_top", center=(0.0, 0.0, TABLE_TOP), size=TABLE_SIZE),),
    )
    return room, table


def obj(
    i: int,
    family: str,
    xy,
    params=None,
    material=GLASS,
    drop: float = 0.01,
    tilt: float = 0.0,
    yaw: float = 0.0,
    z: float | None = None,
    scale=(1.0, 1.0, 1.0),
) -> ObjectInstance:
    """An object ``drop`` m above the table top at ``xy`` (or at height ``z``), tilted about x."""
    ref = MeshRef(source="procedural", family=family, params=dict(params or {}))
    # Rotation: yaw about z, then tilt about x.
    cy, sy_, cx, sx = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(tilt / 2), math.sin(tilt / 2)
    q = (cy * cx, cy * sx, sy_ * sx, sy_ * cx)
    zz = TABLE_TOP + drop if z is None else z
    if tilt and z is None:
        m = load_mesh(ref)
        m.apply_transform(Pose(quat=q).matrix())
        zz = TABLE_TOP + drop - float(m.vertices[:, 2].min())
    return ObjectInstance(
        id=i,
        name=f"{family}_{i:02d}",
        family=family,
        mesh=ref,
        pose=Pose(position=(float(xy[0]), float(xy[1]), float(zz)), quat=q),
        scale=scale,
        material=material,
        support="table_top",
    )


def make_scene(objects, seed: int = 0) -> Scene:
    room, table = room_and_table()
    return Scene(
        scene_id=f"physics_test_{seed:06d}",
        recipe="test",
        seed=seed,
        room=room,
        furniture=(table,),
        objects=tuple(objects),
        rig=_rig(),
    )


def tabletop_objects():
    """Cups, bowls, bottles, a wine glass, a plate and a mug spread over the table, plus one cup
    whose centre is 5 cm beyond the table's +x edge (it must fall off)."""
    return [
        obj(1, "cup", (-0.35, -0.15), {"radius": 0.04, "height": 0.095}),
        obj(2, "bowl", (-0.12, -0.12), {"radius": 0.09, "height": 0.06}, material=CERAMIC),
        obj(3, "bottle", (0.12, -0.16), material=GLASS),
        obj(4, "wine_glass", (0.3, -0.1)),
        obj(5, "plate", (-0.3, 0.12), material=CERAMIC),
        obj(6, "mug", (-0.05, 0.13), material=CERAMIC, yaw=0.7),
        obj(7, "tumbler", (0.16, 0.1), material=GLASS),
        obj(8, "can", (0.35, 0.15), material=STEEL),
        obj(9, "cup", (TABLE_SIZE[0] / 2 + 0.05, 0.0), {"radius": 0.04, "height": 0.095}),
    ]
