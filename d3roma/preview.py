"""Previews and point clouds of d3roma's outputs: colour-mapped depth / uncertainty PNGs and PLY
point clouds. The RealSense capture readers are :mod:`hiss_gen.format.realsense`."""

from __future__ import annotations

import numpy as np

from hiss_gen.format.realsense import StereoIntrinsics
from hiss_gen.io import atomic_write_bytes


def colorize(
    values: np.ndarray, valid: np.ndarray | None = None, *, invert: bool = False
) -> np.ndarray:
    """(H, W) float -> (H, W, 3) uint8 RGB preview (OpenCV TURBO map, 2-98 % range of valid
    pixels; ``invert`` maps small values to warm colours, e.g. near depth). Invalid = black."""
    import cv2

    v = np.asarray(values, np.float64)
    ok = np.isfinite(v) & (v > 0) if valid is None else (np.asarray(valid, bool) & np.isfinite(v))
    out = np.zeros((*v.shape, 3), np.uint8)
    if not ok.any():
        return out
    lo, hi = np.percentile(v[ok], [2, 98])
    t = np.clip((v - lo) / max(hi - lo, 1e-12), 0, 1)
    if invert:
        t = 1 - t
    bgr = cv2.applyColorMap((t * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    out[ok] = bgr[..., ::-1][ok]
    return out


def backproject(depth_m: np.ndarray, intr: StereoIntrinsics, valid: np.ndarray | None = None):
    """Pixels with depth -> (N, 3) float32 points in the left IR camera frame (OpenCV axes, m):
    ``X = (u - cx) z / fx, Y = (v - cy) z / fy, Z = z``. Returns (points, (N, 2) int (v, u))."""
    z = np.asarray(depth_m, np.float64)
    ok = np.isfinite(z) & (z > 0) if valid is None else np.asarray(valid, bool) & (z > 0)
    v, u = np.nonzero(ok)
    zz = z[v, u]
    pts = np.stack([(u - intr.cx) * zz / intr.fx, (v - intr.cy) * zz / intr.fy, zz], axis=1)
    return pts.astype(np.float32), np.stack([v, u], axis=1)


def write_ply(path, points: np.ndarray, colors: np.ndarray | None = None) -> None:
    """Binary little-endian PLY of (N, 3) float32 points (+ optional (N, 3) uint8 colours), via
    trimesh, written atomically."""
    import trimesh

    pc = trimesh.PointCloud(np.asarray(points, np.float32), colors=colors)
    atomic_write_bytes(path, pc.export(file_type="ply", encoding="binary"))
