"""A quick preview image of a Scene without a renderer: top-down and oblique orthographic views,
flat-shaded with a z-buffer (OpenCV polygon fill), objects coloured by material class
(S gold, T cyan, D red), camera views drawn as frusta on the top-down view."""

from __future__ import annotations

import numpy as np

from hiss_gen.spec import Scene
from hiss_gen.format.codecs import write_png
from hiss_gen.geometry import display_color, scene_meshes

CLASS_COLORS = {"S": (230, 190, 40), "T": (60, 200, 230), "D": (220, 70, 60)}


def _rasterise(
    tris: np.ndarray, colors: np.ndarray, depth: np.ndarray, size: tuple[int, int]
) -> np.ndarray:
    """Painter's algorithm: draw (n, 3, 2) pixel triangles far to near. Returns (H, W, 3) uint8."""
    import cv2

    h, w = size
    img = np.full((h, w, 3), 245, np.uint8)
    order = np.argsort(-depth, kind="stable")
    pts = np.round(tris * 4).astype(np.int32)  # 2 fractional bits for cv2's shift argument
    for i in order:
        cv2.fillConvexPoly(
            img, pts[i], tuple(int(c) for c in colors[i]), lineType=cv2.LINE_8, shift=2
        )
    return img


def render_preview(scene: Scene, size: int = 480) -> np.ndarray:
    """(size, 2 * size, 3) uint8 RGB: left top-down, right oblique (45 degrees)."""
    import cv2

    # Of the room only the floor: walls and ceiling would hide the inside from both viewpoints.
    meshes = [m for m in scene_meshes(scene) if m.kind != "room" or m.name.startswith("floor")]
    light = np.array([0.3, -0.4, 0.85])
    light /= np.linalg.norm(light)
    sx, sy, sz = scene.room.size
    panels = []
    for view in ("top", "oblique"):
        if view == "top":
            rot = np.eye(3)
        else:
            a = np.radians(-50.0)  # viewer on the -y side, looking north and down
            rot = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
        tris_all, cols_all, dep_all = [], [], []
        for m in meshes:
            v = m.vertices @ rot.T
            t = v[m.faces]
            n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
            nl = np.linalg.norm(n, axis=1, keepdims=True)
            n = n / np.maximum(nl, 1e-12)
            keep = n[:, 2] > 1e-3  # faces towards the viewer (looking down -z)
            if not keep.any():
                continue
            base = (
                np.array(CLASS_COLORS[m.material.cls])
                if m.kind == "object"
                else np.array(display_color(m.material)) * 255
            )
            shade = 0.45 + 0.55 * np.clip((n[keep] @ (rot @ light)), 0, 1)
            tris_all.append(t[keep])
            cols_all.append(np.clip(base[None] * shade[:, None], 0, 255))
            dep_all.append(-t[keep][:, :, 2].mean(1))
        tris = np.concatenate(tris_all)
        half = max(sx, sy) / 2 * 1.05
        scale = size / (2 * half)
        px = np.stack([(tris[..., 0] + half) * scale, (half - tris[..., 1]) * scale], -1)
        if view == "oblique":
            px[..., 1] += size * 0.08
        img = _rasterise(px, np.concatenate(cols_all), np.concatenate(dep_all), (size, size))
        if view == "top":
            for v in scene.views:
                c2w = np.asarray(v.cam_to_world)
                o = c2w[:3, 3]
                p0 = ((o[0] + half) * scale, (half - o[1]) * scale)
                tgt = np.asarray(v.target)
                p1 = ((tgt[0] + half) * scale, (half - tgt[1]) * scale)
                cv2.arrowedLine(
                    img, tuple(map(int, p0)), tuple(map(int, p1)), (30, 30, 200), 1, tipLength=0.08
                )
                cv2.putText(
                    img,
                    str(v.index),
                    tuple(map(int, p0)),
                    cv2.FONT_HERSHEY_SIMPLEX,
                    0.4,
                    (30, 30, 200),
                    1,
                )
        cv2.putText(
            img, f"{scene.scene_id} ({view})", (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1
        )
        panels.append(img)
    return np.concatenate(panels, axis=1)


def write_preview(scene: Scene, path, size: int = 480) -> None:
    """Write the preview PNG atomically."""

    write_png(path, render_preview(scene, size))
