"""Small sampling and geometry helpers shared by the composer. Every function takes the rng
explicitly and consumes it the same way whatever the value of its range (a fixed ``(v, v)``
range still draws once), so adding a range to a recipe never shifts the other draws."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

#: Words the official D3RoMa HISS loader skips in paths (``data/stereo_datasets.py``): scene ids
#: and support names become folder names, so they must never contain these.
FORBIDDEN_PATH_WORDS: tuple[str, ...] = ("glass", "mirror", "bed")


def path_safe(name: str) -> bool:
    """True if ``name`` contains none of :data:`FORBIDDEN_PATH_WORDS` (case-insensitive)."""
    low = name.lower()
    return not any(w in low for w in FORBIDDEN_PATH_WORDS)


def uniform(rng: np.random.Generator, r: tuple[float, float]) -> float:
    """A float uniform in ``[lo, hi]`` (one draw)."""
    lo, hi = r
    return float(lo + (hi - lo) * rng.random())


def integer(rng: np.random.Generator, r: tuple[int, int]) -> int:
    """An int uniform in ``lo..hi`` inclusive (one draw)."""
    lo, hi = int(r[0]), int(r[1])
    return int(lo + min(int(rng.random() * (hi - lo + 1)), hi - lo))


def weighted(rng: np.random.Generator, weights: Mapping[str, float]) -> str:
    """A key of ``weights`` drawn with probability proportional to its weight (one draw; keys in
    their mapping order, which is the YAML order)."""
    keys = list(weights)
    w = np.array([float(weights[k]) for k in keys])
    c = np.cumsum(w / w.sum())
    i = int(np.searchsorted(c, rng.random(), side="right"))
    return keys[min(i, len(keys) - 1)]


def yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of a rotation by ``yaw`` radians about +z."""
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def quat_from_matrix(r: np.ndarray) -> tuple[float, float, float, float]:
    """(w, x, y, z) unit quaternion of a (3, 3) rotation matrix, with w >= 0 (canonical sign)."""
    from trimesh.transformations import quaternion_from_matrix

    m = np.eye(4)
    m[:3, :3] = r
    q = np.asarray(quaternion_from_matrix(m), dtype=np.float64)
    q /= np.linalg.norm(q)
    if q[0] < 0:
        q = -q
    return tuple(float(v) for v in q)


def rot_z(yaw: float) -> np.ndarray:
    """(3, 3) rotation by ``yaw`` radians about +z."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_x(angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` radians about +x."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rect_corners(center_xy, size, yaw: float) -> np.ndarray:
    """(4, 2) corners of a ``size`` (sx, sy) rectangle centred at ``center_xy`` rotated by ``yaw``."""
    hx, hy = size[0] / 2, size[1] / 2
    c = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    return c @ rot_z(yaw)[:2, :2].T + np.asarray(center_xy, dtype=np.float64)[:2]


def to_local(point_xy, center_xy, yaw: float) -> np.ndarray:
    """World (..., 2) xy points in the frame of a rectangle at ``center_xy`` rotated by ``yaw``."""
    d = np.asarray(point_xy, dtype=np.float64) - np.asarray(center_xy, dtype=np.float64)[:2]
    return d @ rot_z(yaw)[:2, :2]
