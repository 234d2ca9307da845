"""A small textured glTF room made with trimesh: the README's "Bring your own assets" example
(``python -m hiss_gen.compose.example_room room.glb``) and the imported-scene tests' scene.

A 3 x 2.4 m floor whose base-colour texture is red on its -x half and blue on its +x half,
with green added on its +y half (UVs over the floor), four walls, a white table (top at
0.75 m), a steel box (metallic 1) and a glass box (``KHR_materials_transmission`` 1) on it.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import trimesh
from PIL import Image
from trimesh.visual.material import PBRMaterial
from hiss_gen.assets.materials import imported_material
from hiss_gen.assets.textures import store_image
from hiss_gen.compose import compose, recipe_from_dict
from hiss_gen.io import atomic_write_bytes
from hiss_gen.format.schema import CLASS_CODES
from hiss_gen.spec.views import look_at_cv
from hiss_gen.spec import SurfaceMaps, View


def _box(extents, center, material, uv=None):
    b = trimesh.creation.box(extents=extents)
    b.apply_translation(center)
    if uv is None:
        uv = np.zeros((len(b.vertices), 2))
    b.visual = trimesh.visual.TextureVisuals(uv=uv, material=material)
    return b


def quadrant_texture(size: int = 16) -> Image.Image:
    """sRGB 8-bit: red where u < 0.5, blue where u >= 0.5, plus full green in the image's TOP
    half (v >= 0.5 in OBJ/trimesh UVs): red / blue near the floor's -y side, yellow / cyan on
    its +y side."""
    a = np.zeros((size, size, 3), dtype=np.uint8)
    a[:, : size // 2, 0] = 255
    a[:, size // 2 :, 2] = 255
    a[: size // 2, :, 1] = 255  # image rows go down: the first half is the top
    return Image.fromarray(a)


def room_scene() -> trimesh.Scene:
    """The room as a trimesh Scene (z-up, metres; the floor top at z = 0)."""
    floor_m = PBRMaterial(
        name="floor_tex",
        baseColorTexture=quadrant_texture(),
        metallicFactor=0.0,
        roughnessFactor=0.9,
    )
    wall_m = PBRMaterial(
        name="wall", baseColorFactor=[200, 200, 190, 255], metallicFactor=0.0, roughnessFactor=1.0
    )
    table_m = PBRMaterial(
        name="table", baseColorFactor=[230, 230, 230, 255], metallicFactor=0.0, roughnessFactor=0.7
    )
    steel_m = PBRMaterial(
        name="steel", baseColorFactor=[220, 220, 220, 255], metallicFactor=1.0, roughnessFactor=0.2
    )
    glass_m = PBRMaterial(
        name="glass", baseColorFactor=[255, 255, 255, 255], metallicFactor=0.0, roughnessFactor=0.0
    )
    floor = trimesh.creation.box(extents=(3.0, 2.4, 0.1))
    floor.apply_translation((0, 0, -0.05))
    # u follows x over the floor, v follows y
    uv = np.c_[(floor.vertices[:, 0] + 1.5) / 3.0, (floor.vertices[:, 1] + 1.2) / 2.4]
    floor.visual = trimesh.visual.TextureVisuals(uv=uv, material=floor_m)
    parts = {"floor": floor}
    for i, (e, c) in enumerate(
        [
            ((0.1, 2.4, 2.5), (-1.55, 0, 1.25)),
            ((0.1, 2.4, 2.5), (1.55, 0, 1.25)),
            ((3.2, 0.1, 2.5), (0, -1.25, 1.25)),
            ((3.2, 0.1, 2.5), (0, 1.25, 1.25)),
        ]
    ):
        parts[f"wall{i}"] = _box(e, c, wall_m)
    parts["table"] = _box((1.2, 0.8, 0.04), (0.3, 0.4, 0.73), table_m)
    parts["steel"] = _box((0.2, 0.2, 0.2), (0.6, 0.6, 0.85), steel_m)
    parts["glass"] = _box((0.2, 0.2, 0.2), (0.0, 0.6, 0.85), glass_m)
    return trimesh.Scene(parts)


def add_transmission(glb: bytes, material: str = "glass") -> bytes:
    """The GLB with ``KHR_materials_transmission`` (factor 1) on ``material`` (trimesh cannot
    write the extension)."""
    n = struct.unpack("<I", glb[12:16])[0]
    doc = json.loads(glb[20 : 20 + n])
    for m in doc["materials"]:
        if m.get("name") == material:
            m.setdefault("extensions", {})["KHR_materials_transmission"] = {
                "transmissionFactor": 1.0
            }
    doc.setdefault("extensionsUsed", []).append("KHR_materials_transmission")
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    rest = glb[20 + n :]
    body = struct.pack("<I", len(js)) + b"JSON" + js + rest
    return glb[:8] + struct.pack("<I", 12 + len(body)) + body


def write_room(path) -> None:
    """Write the room as a GLB file at ``path`` (atomically), +y up as glTF wants it (read it
    with ``up_axis: y``)."""

    scene = room_scene()
    scene.apply_transform(
        trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0])
    )  # z-up -> y-up
    atomic_write_bytes(path, add_transmission(scene.export(file_type="glb")))


# ---------------------------------------------------------------------------------------------
# The imported-scene render tests' view of it (both backends)

#: world point -> what the render must show there: floor texture quadrants (linear colour
#: order), the glass box (T) and the steel box (S) on the table
FLOOR_POINTS = {
    "red": (-0.7, -0.1, 0.0),
    "blue": (0.9, -0.1, 0.0),
    "yellow": (-1.1, 0.5, 0.0),
    "cyan": (1.2, 0.2, 0.0),
}
BOX_POINTS = {"T": (0.0, 0.6, 0.951), "S": (0.6, 0.6, 0.951)}
EYE, TARGET = (0.2, -1.0, 1.9), (0.2, 0.3, 0.5)


def imported_scene(folder, rig):
    """(scene, view) of the room GLB written into ``folder``, with no objects."""

    glb = Path(folder) / "room.glb"
    write_room(glb)
    r = recipe_from_dict(
        {"slug": "ext", "external_mesh": str(glb), "up_axis": "y", "objects": {"count": 1}}
    )
    scene = compose(r, np.random.default_rng(0), rig, 0).model_copy(update={"objects": ()})
    cam = look_at_cv(EYE, TARGET)
    view = View(
        index=0, cam_to_world=tuple(tuple(float(x) for x in row) for row in cam), target=TARGET
    )
    return scene, view


def pixel(k, cam_to_world, p) -> tuple[int, int, float]:
    """(row, col, planar depth) of world point ``p`` in a camera (OpenCV axes) with intrinsics
    ``k``."""
    pc = np.linalg.inv(np.asarray(cam_to_world)) @ np.r_[np.asarray(p, dtype=np.float64), 1.0]
    uvw = k.matrix() @ pc[:3]
    return int(round(uvw[1] / uvw[2])), int(round(uvw[0] / uvw[2])), float(pc[2])


def looks(img, k, cam_to_world, points: dict) -> dict:
    """What a camera sees at world ``points`` ({name: (x, y, z)}): {name: (row, col, planar
    depth of the point, img[row, col])}, or None for a point outside the image."""
    out = {}
    for name, p in points.items():
        r, c, z = pixel(k, cam_to_world, p)
        inside = 0 <= r < img.shape[0] and 0 <= c < img.shape[1]
        out[name] = (r, c, z, img[r, c]) if inside else None
    return out


def texture_problems(img, k, cam_to_world, depth=None) -> list[str]:
    """What is wrong with the floor texture as seen in ``img`` (H, W, 3) uint8 by a camera
    (intrinsics ``k``, ``cam_to_world`` OpenCV axes); [] when right: red / blue on the floor's
    -y half, yellow / cyan (green added) on its +y half, so a texture mirrored in u or v, or
    missing, is reported. With ``depth`` (the same camera's ground truth) each point must be
    visible (depth within 2 cm)."""
    bad = []
    for name, hit in looks(img, k, cam_to_world, FLOOR_POINTS).items():
        if hit is None:
            bad.append(f"{name}: point outside the image")
            continue
        r, c, z, rgb = hit
        if depth is not None and abs(float(depth[r, c]) - z) >= 0.02:
            bad.append(f"{name}: hidden (depth {float(depth[r, c]):.3f} m, point at {z:.3f} m)")
            continue
        red, green, blue = (int(x) for x in rgb)
        want_red = name in ("red", "yellow")
        want_green = name in ("yellow", "cyan")
        if (red > blue + 40) != want_red or (blue > red + 40) == want_red:
            bad.append(f"{name}: pixel {r},{c} is {tuple(rgb)}")
        elif want_green != (green > max(red, blue) / 2):
            bad.append(f"{name}: pixel {r},{c} is {tuple(rgb)} (green)")
    return bad


def class_problems(gt: dict, rig, view) -> list[str]:
    """What is wrong with the ground-truth ``cls``/``instance`` maps of the example room; []
    when the glass box shows T, the steel box S (both instance 0: parts of the room) and the
    textured floor D."""

    bad = []
    for cls, p in (*BOX_POINTS.items(), ("D", FLOOR_POINTS["red"])):
        r, c, z = pixel(rig.ir, view.cam_to_world, p)
        if abs(float(gt["depth"][r, c]) - z) >= 0.02:
            bad.append(f"{cls} point hidden at {r},{c}")
        elif gt["cls"][r, c] != CLASS_CODES[cls] or gt["instance"][r, c] != 0:
            bad.append(
                f"{cls} point at {r},{c}: class {gt['cls'][r, c]}, instance {gt['instance'][r, c]}"
            )
    return bad


def every_map_material():
    """A principled material with every map: base colour with alpha (mask mode), metallic-
    roughness, normal and emissive."""

    rgba = np.zeros((4, 4, 4), np.uint8)
    rgba[..., 0], rgba[..., 3] = 200, 255
    rgba[:2, :, 3] = 0  # the image's top half cut out
    mr = np.zeros((4, 4, 3), np.uint8)
    mr[..., 1], mr[..., 2] = 128, 255
    nrm = np.full((4, 4, 3), (128, 128, 255), np.uint8)
    maps = SurfaceMaps(
        base_color=store_image(Image.fromarray(rgba)),
        metallic_roughness=store_image(Image.fromarray(mr)),
        normal=store_image(Image.fromarray(nrm)),
        emissive=(0.5, 0.5, 0.5),
        emissive_map=store_image(Image.fromarray(rgba[..., :3])),
        metallic=0.2,
        alpha_mode="mask",
        source="full",
    )
    return imported_material(maps, (1.0, 1.0, 1.0), roughness=0.6)


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="write the textured example room as a GLB file")
    ap.add_argument("out", help="GLB file to write, e.g. room.glb")
    write_room(ap.parse_args(argv).out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
