"""Sensor-like raw disparity and depth from a rectified IR pair with OpenCV semi-global matching.

Conventions: the right IR camera sits at +baseline along +x, so the right image at (u - d, v)
shows the left image's (u, v); disparity d = fx * baseline / z in pixels (left IR frame); 0
marks "no measurement" in every raw map (as a RealSense depth stream does).

The matcher imitates what a D415 does on chip (SENSORS.md): a fixed disparity search range sized
from the rig's depth range, a left-right consistency check, uniqueness and texture thresholds,
speckle removal, and a blank band on the left of the image where the search range runs off the
right image. The settings are the rig's (``StereoRig.matcher``, a
:class:`hiss_gen.spec.MatcherConfig`, fitted to a real sensor by ``hiss-gen calibrate``);
:func:`sgbm_params` turns them into the exact ``cv2.StereoSGBM_create`` arguments, so a frame's
settings can be logged and reproduced.
"""

from __future__ import annotations

import math

import numpy as np

from hiss_gen.errors import ConfigError
from hiss_gen.spec import MatcherConfig, StereoRig

#: OpenCV SGBM modes by name.
_MODES = {
    "sgbm": "STEREO_SGBM_MODE_SGBM",
    "hh": "STEREO_SGBM_MODE_HH",
    "3way": "STEREO_SGBM_MODE_SGBM_3WAY",
    "hh4": "STEREO_SGBM_MODE_HH4",
}

#: The matcher settings model lives in the spec (a rig carries its matcher); the old name stays.
SGBMConfig = MatcherConfig


def _ceil16(x: float) -> int:
    return max(16, int(math.ceil(x / 16.0)) * 16)


def sgbm_params(rig: StereoRig, config: MatcherConfig | None = None) -> dict:
    """The matcher's concrete settings for ``rig`` at its IR resolution (``config`` defaults to
    ``rig.matcher``).

    Returns a dict with the ``cv2.StereoSGBM_create`` keyword arguments (``minDisparity``,
    ``numDisparities``, ``blockSize``, ``P1``, ``P2``, ``disp12MaxDiff``, ``preFilterCap``,
    ``uniquenessRatio``, ``speckleWindowSize``, ``speckleRange``, ``mode`` as its name) plus
    ``band`` (blank left columns), ``pad`` (columns of zeros the images get on the left so that
    OpenCV's own band of ``minDisparity + numDisparities`` shrinks to ``band``),
    ``texture_threshold``, ``texture_window`` (odd),
    ``texture_blur`` (sigma px at this resolution), ``median``. Plain ints/floats/str,
    so it can go into meta.json."""
    c = config if config is not None else rig.matcher
    w, h = rig.ir.width, rig.ir.height
    fxb = rig.fxb
    min_d = c.min_disparity if c.min_disparity is not None else int(math.floor(fxb / rig.max_depth))
    if c.num_disparities is not None:
        if c.num_disparities % 16:
            raise ConfigError(
                f"sgbm num_disparities must be a multiple of 16, got {c.num_disparities}"
            )
        num_d = c.num_disparities
    else:
        num_d = min(_ceil16(fxb / rig.min_depth - min_d + 1), _ceil16(c.max_num_disparities))
    if c.block_size is not None:
        bs = c.block_size
    else:
        bs = max(3, int(round(5 * math.sqrt(w / 640.0))))
    if bs % 2 == 0:
        bs += 1
    area = (w * h) / (640 * 360)
    full_band = int(min_d + num_d)
    if not c.blank_left_band:
        band = 0
    elif c.left_band is None:
        band = full_band
    else:
        band = min(int(c.left_band), full_band)
    return {
        "minDisparity": int(min_d),
        "numDisparities": int(num_d),
        "blockSize": int(bs),
        "P1": int(round(c.p1_factor * bs * bs)),
        "P2": int(round(c.p2_factor * bs * bs)),
        "disp12MaxDiff": int(c.disp12_max_diff),
        "preFilterCap": int(c.pre_filter_cap),
        "uniquenessRatio": int(c.uniqueness_ratio),
        "speckleWindowSize": int(round(c.speckle_window_size * area)),
        "speckleRange": int(c.speckle_range),
        "mode": c.mode,
        "band": band,
        "pad": full_band - band,
        "texture_threshold": float(c.texture_threshold),
        "texture_window": int(c.texture_window if c.texture_window is not None else 2 * bs - 1) | 1,
        "texture_blur": float(c.texture_blur * w / 640.0),
        "median": int(c.median),
    }


def _check_pair(ir_l: np.ndarray, ir_r: np.ndarray, rig: StereoRig) -> None:
    for name, a in (("ir_l", ir_l), ("ir_r", ir_r)):
        if not isinstance(a, np.ndarray) or a.dtype != np.uint8 or a.ndim != 2:
            raise ValueError(
                f"{name} must be an (H, W) uint8 array, got "
                f"{getattr(a, 'dtype', type(a))} {getattr(a, 'shape', '')}"
            )
    if ir_l.shape != ir_r.shape:
        raise ValueError(f"ir_l {ir_l.shape} and ir_r {ir_r.shape} differ in shape")
    if ir_l.shape != (rig.ir.height, rig.ir.width):
        raise ValueError(
            f"images are {ir_l.shape[1]}x{ir_l.shape[0]} but rig {rig.name!r} is "
            f"{rig.ir.width}x{rig.ir.height}; use get_rig(..., resolution=(w, h))"
        )


def local_std(img: np.ndarray, k: int) -> np.ndarray:
    """(H, W) float32 standard deviation of ``img`` over a k x k box (reflected borders)."""
    import cv2

    f = img.astype(np.float32)
    m = cv2.boxFilter(f, -1, (k, k), borderType=cv2.BORDER_REFLECT)
    m2 = cv2.boxFilter(f * f, -1, (k, k), borderType=cv2.BORDER_REFLECT)
    return np.sqrt(np.maximum(m2 - m * m, 0.0))


def texture_map(img: np.ndarray, window: int, blur: float) -> np.ndarray:
    """(H, W) float32 texture measure (grey levels): :func:`local_std` over ``window`` of ``img``
    blurred with a Gaussian of sigma ``blur`` px (0: no blur)."""
    import cv2

    f = img.astype(np.float32)
    if blur > 0:
        f = cv2.GaussianBlur(f, (0, 0), blur, borderType=cv2.BORDER_REFLECT)
    return local_std(f, window)


def raw_disparity(
    ir_l: np.ndarray, ir_r: np.ndarray, rig: StereoRig, config: MatcherConfig | None = None
) -> np.ndarray:
    """Sensor-like disparity of a rectified IR pair.

    ``ir_l``, ``ir_r``: (H, W) uint8 grey at the rig's IR resolution (right camera at
    +baseline). Returns (H, W) float32 disparity in pixels (1/16 px sub-pixel steps), 0 where the
    matcher gave no valid match (left band, failed left-right/uniqueness/texture checks,
    speckles). ``config`` defaults to ``rig.matcher``. Depth-range clipping is done by
    :func:`raw_depth`."""
    import cv2

    _check_pair(ir_l, ir_r, rig)
    p = sgbm_params(rig, config)
    sgbm = cv2.StereoSGBM_create(
        minDisparity=p["minDisparity"],
        numDisparities=p["numDisparities"],
        blockSize=p["blockSize"],
        P1=p["P1"],
        P2=p["P2"],
        disp12MaxDiff=p["disp12MaxDiff"],
        preFilterCap=p["preFilterCap"],
        uniquenessRatio=p["uniquenessRatio"],
        speckleWindowSize=p["speckleWindowSize"],
        speckleRange=p["speckleRange"],
        mode=getattr(cv2, _MODES[p["mode"]]),
    )
    pad = p["pad"]
    if pad:
        # zeros on the left: a candidate that falls off the right image meets black, not dots,
        # so the truncated search range still finds the true match where it holds it
        ir_l = cv2.copyMakeBorder(ir_l, 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0)
        ir_r = cv2.copyMakeBorder(ir_r, 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0)
    raw = sgbm.compute(ir_l, ir_r)  # int16, 16x fixed point; invalid = (minDisparity - 1) * 16
    if pad:
        raw, ir_l = raw[:, pad:], ir_l[:, pad:]
    valid = raw >= p["minDisparity"] * 16
    disp = np.where(valid, raw.astype(np.float32) / 16.0, np.float32(0.0))
    if p["median"]:
        med = cv2.medianBlur(disp, p["median"])
        # a median over a window that contains holes is biased towards 0: keep those as they were
        disp = np.where(valid & (med > 0), med, disp)
    if p["texture_threshold"] > 0:
        disp[texture_map(ir_l, p["texture_window"], p["texture_blur"]) < p["texture_threshold"]] = (
            0.0
        )
    if p["band"]:
        disp[:, : p["band"]] = 0.0
    disp[disp < 0] = 0.0
    return disp.astype(np.float32, copy=False)


def disparity_to_depth(disp: np.ndarray, rig: StereoRig, clip_range: bool = False) -> np.ndarray:
    """Disparity (px) -> planar depth (m, left IR frame): z = fx * b / d; 0 stays 0 (and d <= 0
    gives 0). ``clip_range``: also zero depths outside [rig.min_depth, rig.max_depth].
    Returns float32 of the same shape (computed in float64)."""
    d = np.asarray(disp, dtype=np.float64)
    with np.errstate(divide="ignore"):
        z = np.where(d > 0, rig.fxb / np.where(d > 0, d, 1.0), 0.0)
    if clip_range:
        z[(z < rig.min_depth) | (z > rig.max_depth)] = 0.0
    return z.astype(np.float32)


def depth_to_disparity(depth: np.ndarray, rig: StereoRig) -> np.ndarray:
    """Planar depth (m) -> disparity (px): d = fx * b / z; 0 (or non-finite, or <= 0) gives 0.
    Returns float32 of the same shape (computed in float64)."""
    z = np.asarray(depth, dtype=np.float64)
    ok = np.isfinite(z) & (z > 0)
    d = np.where(ok, rig.fxb / np.where(ok, z, 1.0), 0.0)
    return d.astype(np.float32)


def raw_depth(
    ir_l: np.ndarray, ir_r: np.ndarray, rig: StereoRig, config: MatcherConfig | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(raw_disp, raw_depth): (H, W) float32 disparity px and planar depth m in the left IR
    frame, both 0 where invalid or where the depth falls outside [min_depth, max_depth] (so
    raw_disp == fx*b/raw_depth wherever either is non-zero)."""
    disp = raw_disparity(ir_l, ir_r, rig, config)
    depth = disparity_to_depth(disp, rig, clip_range=True)
    disp = np.where(depth > 0, disp, np.float32(0.0)).astype(np.float32)
    return disp, depth
