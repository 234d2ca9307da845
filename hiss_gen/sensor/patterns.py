"""Projector dot patterns: PNG images in ``projector_patterns/`` (see its README.md for how each
was made, its dot size and density, and the field of view it was designed for).

A pattern is angular: the projector spreads the image's width over ``fov`` (horizontal,
radians). ``PATTERN_FOV_DEG[name]`` is that design FOV (the ``hiss`` preset's; the ``d415`` and
``d435`` presets use FOVs calibrated to the real sensors, see :mod:`hiss_gen.sensor.cameras`).
At the design FOV one pattern pixel is about 0.47 (d415) / 0.42 (d435) camera pixels at 640x360
(:func:`pattern_scale`), so the 4-pixel d415 dots image to about 1.9 camera pixels and the
5-pixel d435 dots to about 2.2.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from hiss_gen import PATTERNS_DIR
from hiss_gen.errors import AssetError, unknown_name

#: Built-in patterns (files ``projector_patterns/{name}.png``).
PATTERN_NAMES: tuple[str, ...] = ("d415", "d435", "random")

#: Horizontal projector field of view (degrees) each pattern was designed for.
PATTERN_FOV_DEG: dict[str, float] = {"d415": 80.0, "d435": 90.0, "random": 80.0}


def pattern_scale(rig, pattern_width: int | None = None) -> float:
    """Camera pixels per pattern pixel near the image centre for ``rig`` (a StereoRig): the
    pattern's width spans 2 tan(fov / 2) in tangent space, a camera pixel 1 / fx. For a
    fronto-parallel surface this holds at every distance (the projector offset only shifts the
    pattern), so dot sizes and densities in the image do not change with depth."""
    import math

    w = pattern_width if pattern_width is not None else load_pattern(rig.projector.pattern).shape[1]
    return 2.0 * math.tan(rig.projector.fov / 2.0) / w * rig.ir.fx


def pattern_path(name: str) -> Path:
    """Path of a built-in pattern name, or ``name`` itself when it is a path to a PNG file."""
    if name in PATTERN_NAMES:
        return PATTERNS_DIR / f"{name}.png"
    p = Path(name)
    if p.suffix.lower() == ".png":
        if not p.is_file():
            raise AssetError(f"projector pattern file {str(p)!r} not found")
        return p
    raise unknown_name("projector pattern", name, PATTERN_NAMES)


def load_pattern(name: str) -> np.ndarray:
    """Load a projector pattern as (H, W) float32 in [0, 1] (8-bit grey / 255; colour PNGs are
    converted to grey). ``name``: a built-in name (``PATTERN_NAMES``) or a path to a PNG.

    The returned array is a fresh copy (callers may modify it)."""
    return _load(str(pattern_path(name))).copy()


def projector_image(projector) -> np.ndarray:
    """The irradiance image a renderer's projector emits for ``projector`` (a
    :class:`hiss_gen.spec.Projector`): its pattern (H, W) float32 in [0, 1] times the radial
    fall-off cos(theta)^falloff, theta the angle of each pattern pixel's ray off the projector
    axis (the pattern spans ``fov`` horizontally, square pixels). Read-only, cached."""
    path = str(pattern_path(projector.pattern))
    if not projector.falloff:
        return _load(path)
    return _with_falloff(path, float(projector.fov), float(projector.falloff))


@lru_cache(maxsize=8)
def _with_falloff(path: str, fov: float, power: float) -> np.ndarray:
    import math

    img = _load(path)
    h, w = img.shape
    t = 2.0 * math.tan(fov / 2.0) / w  # tangent-space size of one pattern pixel
    u, v = np.meshgrid((np.arange(w) + 0.5 - w / 2) * t, (np.arange(h) + 0.5 - h / 2) * t)
    out = (img * (1.0 / np.sqrt(1.0 + u * u + v * v)) ** power).astype(np.float32)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=8)
def _load(path: str) -> np.ndarray:
    import cv2

    img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise AssetError(
            f"projector pattern {path!r} is missing or unreadable"
            + (
                " (run projector_patterns/make_patterns.py)"
                if path.startswith(str(PATTERNS_DIR))
                else ""
            )
        )
    if img.ndim == 3:
        img = cv2.cvtColor(img[..., :3], cv2.COLOR_BGR2GRAY)
    scale = 65535.0 if img.dtype == np.uint16 else 255.0
    out = img.astype(np.float32) / scale
    out.setflags(write=False)
    return out


def splat_dots(
    xy: np.ndarray, diameter: np.ndarray, level: np.ndarray, shape: tuple[int, int], ss: int = 4
) -> np.ndarray:
    """Render anti-aliased discs into an (H, W) float64 image in [0, max(level)].

    ``xy`` (N, 2) dot centres (x = column, y = row) in pixels, where pixel (i, j) covers
    [j, j+1) x [i, i+1) (so an OpenCV pixel centre (u, v) is (u + 0.5, v + 0.5) here);
    ``diameter`` (N,) pixels; ``level`` (N,) dot value. Coverage comes from ss x ss supersamples
    per pixel; overlapping dots take the maximum. Used by ``make_patterns.py`` and the synthetic
    stereo pairs of the tests and bench."""
    h, w = shape
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    d = np.broadcast_to(np.asarray(diameter, np.float64), (len(xy),))
    lv = np.broadcast_to(np.asarray(level, np.float64), (len(xy),))
    img = np.zeros((h, w), np.float64)
    if len(xy) == 0:
        return img
    rad = int(np.ceil(d.max() / 2)) + 1
    oy, ox = np.mgrid[-rad : rad + 1, -rad : rad + 1]
    sub = (np.arange(ss) + 0.5) / ss
    sy, sx = np.meshgrid(sub, sub, indexing="ij")
    for chunk in np.array_split(np.arange(len(xy)), max(1, len(xy) // 4000)):
        cx, cy = xy[chunk, 0], xy[chunk, 1]
        px = np.floor(cx)[:, None, None] + ox  # (n, k, k) pixel columns
        py = np.floor(cy)[:, None, None] + oy
        dx = px[..., None, None] + sx - cx[:, None, None, None, None]  # (n, k, k, ss, ss)
        dy = py[..., None, None] + sy - cy[:, None, None, None, None]
        inside = dx * dx + dy * dy <= (d[chunk] / 2)[:, None, None, None, None] ** 2
        cov = inside.mean(axis=(-1, -2)) * lv[chunk, None, None]
        ok = (px >= 0) & (px < w) & (py >= 0) & (py < h) & (cov > 0)
        np.maximum.at(img, (py[ok].astype(np.intp), px[ok].astype(np.intp)), cov[ok])
    return img
