"""A small textured glTF room made with trimesh, for the imported-scene tests and the README's
"Bring your own assets" example: a 3 x 2.4 m floor whose base-colour texture is red on its
-x half and blue on its +x half (UVs over the floor), four walls, a table (diffuse, white), a
steel box (metallic 1) and a glass box (KHR_materials_transmission 1) on the table."""

from __future__ import annotations

import json
import struct

import numpy as np
import trimesh
from PIL import Image
from trimesh.visual.material import PBRMaterial


def _box(extents, center, material, uv=None):
    b = trimesh.creation.box(extents=extents)
    b.apply_translation(center)
    if uv is None:
        uv = np.zeros((len(b.vertices), 2))
    b.visual = trimesh.visual.TextureVisuals(uv=uv, material=material)
    return b


def half_texture(size: int = 16) -> Image.Image:
    """Left half (u < 0.5) pure red, right half pure blue, sRGB 8-bit."""
    a = np.zeros((size, size, 3), dtype=np.uint8)
    a[:, : size // 2, 0] = 255
    a[:, size // 2:, 2] = 255
    return Image.fromarray(a)


def room_scene() -> trimesh.Scene:
    """The room as a trimesh Scene (z-up, metres; the floor top at z = 0)."""
    floor_m = PBRMaterial(name="floor_tex", baseColorTexture=half_texture(), metallicFactor=0.0,
                          roughnessFactor=0.9)
    wall_m = PBRMaterial(name="wall", baseColorFactor=[200, 200, 190, 255], metallicFactor=0.0,
                         roughnessFactor=1.0)
    table_m = PBRMaterial(name="table", baseColorFactor=[230, 230, 230, 255], metallicFactor=0.0,
                          roughnessFactor=0.7)
    steel_m = PBRMaterial(name="steel", baseColorFactor=[220, 220, 220, 255], metallicFactor=1.0,
                          roughnessFactor=0.2)
    glass_m = PBRMaterial(name="glass", baseColorFactor=[255, 255, 255, 255], metallicFactor=0.0,
                          roughnessFactor=0.0)
    floor = trimesh.creation.box(extents=(3.0, 2.4, 0.1))
    floor.apply_translation((0, 0, -0.05))
    # u follows x over the floor, v follows y
    uv = np.c_[(floor.vertices[:, 0] + 1.5) / 3.0, (floor.vertices[:, 1] + 1.2) / 2.4]
    floor.visual = trimesh.visual.TextureVisuals(uv=uv, material=floor_m)
    parts = {"floor": floor}
    for i, (e, c) in enumerate([((0.1, 2.4, 2.5), (-1.55, 0, 1.25)), ((0.1, 2.4, 2.5), (1.55, 0, 1.25)),
                                ((3.2, 0.1, 2.5), (0, -1.25, 1.25)), ((3.2, 0.1, 2.5), (0, 1.25, 1.25))]):
        parts[f"wall{i}"] = _box(e, c, wall_m)
    parts["table"] = _box((1.2, 0.8, 0.04), (0.3, 0.4, 0.73), table_m)
    parts["steel"] = _box((0.2, 0.2, 0.2), (0.6, 0.6, 0.85), steel_m)
    parts["glass"] = _box((0.2, 0.2, 0.2), (0.0, 0.6, 0.85), glass_m)
    return trimesh.Scene(parts)


def add_transmission(glb: bytes, material: str = "glass") -> bytes:
    """The GLB with ``KHR_materials_transmission`` (factor 1) on ``material`` (trimesh cannot
    write the extension)."""
    n = struct.unpack("<I", glb[12:16])[0]
    doc = json.loads(glb[20:20 + n])
    for m in doc["materials"]:
        if m.get("name") == material:
            m.setdefault("extensions", {})["KHR_materials_transmission"] = {"transmissionFactor": 1.0}
    doc.setdefault("extensionsUsed", []).append("KHR_materials_transmission")
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    rest = glb[20 + n:]
    body = struct.pack("<I", len(js)) + b"JSON" + js + rest
    return glb[:8] + struct.pack("<I", 12 + len(body)) + body


def write_room(path) -> None:
    """Write the room as a GLB file at ``path``."""
    from pathlib import Path

    Path(path).write_bytes(add_transmission(room_scene().export(file_type="glb")))
