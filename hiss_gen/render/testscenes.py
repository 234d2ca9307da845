"""Tiny hand-built scenes with known geometry: public API, used by ``hiss-gen calibrate``'s
appearance fit (:mod:`hiss_gen.calib.appearance_fit` renders a capture's depth as a relief with
them), the renderer tests and the benches.

:func:`hand_scene` and :func:`camera_view` build a Scene and a View from parts; the named scenes
(:func:`plane_scene`, :func:`stereo_scene`, :func:`glass_on_table_scene`, ...) each return
``(scene, view)``. Geometry is in metres, world +z up; the camera looks along world
+y from the origin region, so the analytic depth of every surface is easy to compute. Materials
are built directly (no presets), so these scenes do not depend on ``materials/*.yaml``.
"""

from __future__ import annotations

import numpy as np

from hiss_gen.render.post import pixel_rays  # noqa: F401  (re-exported for tests)
from hiss_gen.spec.views import look_at_cv  # noqa: F401
from hiss_gen.spec import (
    Light,
    Material,
    MeshRef,
    ObjectInstance,
    Pose,
    Room,
    Scene,
    Shape,
    StereoRig,
    Texture,
    View,
)
from hiss_gen.render.lighting import frame_lighting
from hiss_gen.sensor import PATTERN_FOV_DEG, get_rig
from hiss_gen.spec import IRModel, MatcherConfig


def ideal_rig(name: str = "d415", resolution=None) -> StereoRig:
    """A preset's geometry (intrinsics, baseline, offsets) with an idealised sensor: the
    pattern's design FOV, the default IR imager (no lens blur, modest ambient) and the default
    matcher, so renderer tests of glass, dots and parity do not move when a preset's sensor model
    is recalibrated."""
    import math

    rig = get_rig(name, resolution=resolution)
    fov = math.radians(PATTERN_FOV_DEG.get(rig.projector.pattern, 80.0))
    return rig.model_copy(
        update={
            "ir_model": IRModel(),
            "matcher": MatcherConfig(),
            "projector": rig.projector.model_copy(update={"fov": fov}),
        }
    )


def quat_from_matrix(r: np.ndarray) -> tuple[float, float, float, float]:
    """(w, x, y, z) unit quaternion of a (3, 3) rotation matrix."""
    r = np.asarray(r, dtype=np.float64)
    w = np.sqrt(max(0.0, 1.0 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    x = np.sqrt(max(0.0, 1.0 + r[0, 0] - r[1, 1] - r[2, 2])) / 2
    y = np.sqrt(max(0.0, 1.0 - r[0, 0] + r[1, 1] - r[2, 2])) / 2
    z = np.sqrt(max(0.0, 1.0 - r[0, 0] - r[1, 1] + r[2, 2])) / 2
    x = np.copysign(x, r[2, 1] - r[1, 2])
    y = np.copysign(y, r[0, 2] - r[2, 0])
    z = np.copysign(z, r[1, 0] - r[0, 1])
    q = np.array([w, x, y, z])
    q /= np.linalg.norm(q)
    return tuple(float(c) for c in q)


def pose(position, rotation=None) -> Pose:
    """A Pose from a position and an optional (3, 3) rotation matrix."""
    quat = (1.0, 0.0, 0.0, 0.0) if rotation is None else quat_from_matrix(rotation)
    return Pose(position=tuple(float(c) for c in position), quat=quat)


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def diffuse(
    albedo=(0.6, 0.6, 0.6), ir_albedo: float = 0.6, texture: Texture | None = None
) -> Material:
    return Material(
        preset="test_diffuse",
        cls="D",
        bsdf="diffuse",
        albedo=tuple(albedo),
        ir_albedo=ir_albedo,
        texture=texture,
    )


def clear_glass(thin: bool = False) -> Material:
    return Material(
        preset="test_glass",
        cls="T",
        bsdf="dielectric",
        ior=1.5,
        tint=(1.0, 1.0, 1.0),
        thin=thin,
        ir_albedo=0.0,
    )


def mirror_metal() -> Material:
    return Material(
        preset="test_steel",
        cls="S",
        bsdf="conductor",
        conductor="none",
        specular=(0.9, 0.9, 0.9),
        ir_albedo=0.0,
    )


def ceiling_light(z: float = 2.5, power: float = 200.0) -> Light:
    return Light(
        name="ceiling",
        kind="area",
        pose=Pose(position=(0.3, 0.4, z)),
        size=(0.8, 0.8),
        power=power,
        temperature=4500.0,
        ir_fraction=0.3,
    )


def hand_scene(
    rig: StereoRig, shapes=(), objects=(), lights=(), room_size=(6.0, 6.0, 3.0)
) -> Scene:
    """A Scene of hand-placed parts: ``shapes`` (room shell meshes), ``objects`` and ``lights``
    (default: one ceiling light) in a ``room_size`` (m) room, seen by ``rig``."""
    room = Room(size=room_size, shell=tuple(shapes))
    return Scene(
        scene_id="test",
        recipe="test",
        seed=0,
        room=room,
        objects=tuple(objects),
        lights=tuple(lights) or (ceiling_light(),),
        rig=rig,
    )


def camera_view(cam_to_world: np.ndarray, target) -> View:
    """View 0 with the (4, 4) camera-to-world pose ``cam_to_world`` (OpenCV axes) looking at
    ``target`` (world, m)."""
    return View(
        index=0,
        cam_to_world=tuple(tuple(float(c) for c in row) for row in cam_to_world),
        target=tuple(float(c) for c in target),
    )


def plane_scene(
    rig: StereoRig,
    distance: float = 1.0,
    tilt: float = np.radians(30.0),
    material: Material | None = None,
):
    """A 4 m square plane ``distance`` m in front of a camera at (0, 0, 1) looking along +y,
    rotated by ``tilt`` radians about the world z axis. Returns ``(scene, view, point, normal)``
    with a point on the plane and its unit normal (world)."""
    eye = np.array([0.0, 0.0, 1.0])
    target = eye + [0.0, distance, 0.0]
    r = rot_z(tilt) @ rot_x(np.pi / 2)  # quad faces +z; rot_x(90) makes it face -y (the camera)
    plane = Shape(
        name="plane",
        mesh=MeshRef(source="procedural", family="quad", params={"sx": 4.0, "sy": 4.0}),
        pose=pose(target, r),
        material=material or diffuse(),
    )
    normal = r @ np.array([0.0, 0.0, 1.0])
    return (
        hand_scene(rig, shapes=[plane]),
        camera_view(look_at_cv(eye, target), target),
        target,
        normal,
    )


def sphere_scene(
    rig: StereoRig, distance: float = 1.0, radius: float = 0.25, offset=(0.05, 0.0, 0.03)
):
    """A sphere (object id 1, class D) of ``radius`` near the optical axis of a camera at
    (0, 0, 1) looking along +y, nothing behind it. Returns ``(scene, view, centre, radius)``."""
    eye = np.array([0.0, 0.0, 1.0])
    target = eye + [0.0, distance, 0.0]
    centre = target + np.asarray(offset)
    obj = ObjectInstance(
        id=1,
        name="ball",
        family="sphere",
        mesh=MeshRef(source="procedural", family="sphere", params={"radius": radius}),
        pose=pose(centre),
        material=diffuse(),
        support="none",
    )
    return (
        hand_scene(rig, objects=[obj]),
        camera_view(look_at_cv(eye, target), target),
        centre,
        radius,
    )


def stereo_scene(rig: StereoRig, distance: float = 1.2):
    """A textured back wall ``distance`` m away, a textured box (id 1) and a sphere (id 2) in
    front of it, all diffuse: for disparity and left/right consistency tests."""
    eye = np.array([0.0, 0.0, 1.0])
    target = eye + [0.0, distance, 0.0]
    tex = Texture(kind="checker", color_a=(0.8, 0.75, 0.7), color_b=(0.2, 0.25, 0.3), scale=0.12)
    wall = Shape(
        name="wall",
        mesh=MeshRef(source="procedural", family="quad", params={"sx": 6.0, "sy": 4.0}),
        pose=pose(target, rot_x(np.pi / 2)),
        material=diffuse(texture=tex),
    )
    noise = Texture(
        kind="noise", color_a=(0.9, 0.9, 0.85), color_b=(0.1, 0.15, 0.1), scale=0.1, seed=3
    )
    box = ObjectInstance(
        id=1,
        name="box",
        family="box",
        mesh=MeshRef(
            source="procedural", family="box", params={"sx": 0.25, "sy": 0.25, "sz": 0.25}
        ),
        pose=pose(eye + [-0.2, 0.75 * distance, -0.05], rot_z(0.5)),
        material=diffuse(texture=noise),
        support="none",
    )
    ball = ObjectInstance(
        id=2,
        name="ball",
        family="sphere",
        mesh=MeshRef(source="procedural", family="sphere", params={"radius": 0.12}),
        pose=pose(eye + [0.22, 0.65 * distance, 0.05]),
        material=diffuse((0.7, 0.3, 0.2)),
        support="none",
    )
    return hand_scene(rig, shapes=[wall], objects=[box, ball]), camera_view(
        look_at_cv(eye, target), target
    )


def glass_on_table_scene(
    rig: StereoRig,
    glass: Material | None = None,
    cup_radius: float = 0.05,
    cup_height: float = 0.11,
    camera_distance: float = 0.42,
):
    """A clear glass cup (id 1, class T) on a bright diffuse table top, seen from above at about
    35 degrees, with a back wall: the scene of the "dots through glass" test."""
    table_top = 0.75
    table = Shape(
        name="table",
        mesh=MeshRef(source="procedural", family="box", params={"sx": 1.6, "sy": 1.2, "sz": 0.04}),
        pose=pose((0.0, 0.0, table_top - 0.02)),
        material=diffuse((0.7, 0.68, 0.62), 0.7),
    )
    wall = Shape(
        name="wall",
        mesh=MeshRef(source="procedural", family="quad", params={"sx": 6.0, "sy": 3.0}),
        pose=pose((0.0, 0.7, 1.5), rot_x(np.pi / 2)),
        material=diffuse((0.8, 0.8, 0.8), 0.7),
    )
    cup = ObjectInstance(
        id=1,
        name="cup",
        family="cup",
        mesh=MeshRef(
            source="procedural",
            family="cup",
            params={
                "radius": cup_radius,
                "height": cup_height,
                "wall": 0.003,
                "base": 0.008,
                "base_ratio": 0.85,
            },
        ),
        pose=pose((0.0, 0.0, table_top + 0.001)),
        material=glass or clear_glass(),
        support="table",
    )
    target = np.array([0.0, 0.0, table_top + cup_height * 0.45])
    ang = np.radians(35.0)
    eye = target + camera_distance * np.array([0.0, -np.cos(ang), np.sin(ang)])
    return (
        hand_scene(rig, shapes=[table, wall], objects=[cup], lights=[ceiling_light(2.6)]),
        camera_view(look_at_cv(eye, target), target),
    )


def glass_sphere_on_table_scene(rig: StereoRig, radius: float = 0.05):
    """:func:`glass_on_table_scene` with a solid clear glass sphere (id 1, 2 interfaces between
    the camera and the table behind it) resting where the cup stands."""
    scene, view = glass_on_table_scene(rig)
    obj = scene.objects[0]
    ball = obj.model_copy(
        update={
            "name": "ball",
            "family": "sphere",
            "mesh": MeshRef(source="procedural", family="sphere", params={"radius": radius}),
            "pose": pose((0.0, 0.0, 0.75 + radius + 0.001)),
        }
    )
    return scene.model_copy(update={"objects": [ball]}), view


def ncc(a, b) -> float:
    """Normalised cross-correlation of two equally shaped arrays."""
    a = np.asarray(a, np.float64) - np.mean(a)
    b = np.asarray(b, np.float64) - np.mean(b)
    return float((a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum()))


def dot_pattern_png(path, spacing: int = 40, radius: int = 7, size=(1600, 1000)) -> str:
    """Write a coarse grid of discs (a test projector pattern whose dots are resolved even at
    160x90) to ``path``; returns the path as str."""
    import cv2

    w, h = size
    yy, xx = np.mgrid[0:h, 0:w]
    dx, dy = (xx % spacing) - spacing / 2, (yy % spacing) - spacing / 2
    img = np.where(dx * dx + dy * dy <= radius * radius, 255, 0).astype(np.uint8)
    cv2.imwrite(str(path), img)
    return str(path)


def count_dots(
    img: np.ndarray, region: np.ndarray, reference: np.ndarray, rel: float = 0.3
) -> float:
    """Projector dots per pixel of ``region`` in a linear IR image.

    A dot is a 3x3 local maximum (after a 0.7 px Gaussian) standing out of its 5x5 minimum by
    more than ``rel`` x the median contrast of the clear dots in ``reference`` (boolean mask,
    e.g. the bare table), so Monte Carlo speckle does not count."""
    import cv2

    s = cv2.GaussianBlur(np.asarray(img, np.float32), (0, 0), 0.7)
    contrast = s - cv2.erode(s, np.ones((5, 5), np.uint8))
    peak = (s >= cv2.dilate(s, np.ones((3, 3), np.uint8))) & (contrast > 0)
    ref = contrast[peak & reference]
    ref = float(np.median(ref[ref > 0.2 * ref.max()])) if ref.size else 0.0
    dots = peak & (contrast > rel * ref)
    return float(dots[region].mean()) if region.any() else 0.0


def glass_dot_stats(renderer, scene, view, settings) -> dict:
    """The "dots through glass" measure of any backend on a scene whose glass is instance 1:
    ``dots_glass``/``dots_table`` (:func:`count_dots` per pixel, through the eroded glass mask
    and on the up-facing room surfaces), ``mean_glass``/``mean_table`` (linear IR, 1 = full
    scale) and ``ir_pair_s`` (seconds of the IR pair). Renders the gt pass, then the linear IR
    pair with the same lighting."""
    import time

    import cv2

    lighting = frame_lighting(scene, view, settings, np.random.default_rng(0))
    gt = renderer.render(scene, view, ["gt"], settings, np.random.default_rng(0), lighting)
    t0 = time.perf_counter()
    lin = renderer.render_ir_linear(scene, view, settings, np.random.default_rng(1), lighting)[
        "ir_l"
    ]
    seconds = time.perf_counter() - t0
    glass = cv2.erode((gt["instance"] == 1).astype(np.uint8), np.ones((3, 3), np.uint8)).astype(
        bool
    )
    up = (gt["normal"] @ np.asarray(view.cam_to_world)[:3, :3].T)[..., 2] > 0.9
    table = (gt["instance"] == 0) & up & (gt["depth"] > 0)
    return {
        "dots_glass": count_dots(lin, glass, table),
        "dots_table": count_dots(lin, table, table),
        "mean_glass": float(lin[glass].mean()),
        "mean_table": float(lin[table].mean()),
        "ir_pair_s": round(seconds, 2),
    }
