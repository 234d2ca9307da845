"""Registered colour: the colour camera's image warped into the left IR camera with the GT depth.

The colour camera of a rig sits ``color_x`` metres along the left IR camera's +x with the same
orientation (``hiss_gen.sensor.geometry``) and its own intrinsics (the d415 preset: 15 mm to the
left, 69.4 deg HFOV against the IR's 71.6 deg), so ``color.png`` is not pixel-aligned with
``ir_l.png`` / ``depth.exr``. :func:`register_color` resamples it at every left-IR pixel:

* back-project left-IR pixel (u, v) with GT depth z (left IR intrinsics), move it by
  ``-color_x`` along x into the colour camera, project with the colour intrinsics:
  ``u_c = fx_c * ((u - cx) / fx - color_x / z) + cx_c``, ``v_c = fy_c * (v - cy) / fy + cy_c``
  (the row does not depend on z: the cameras differ by an x translation only);
* sample the colour image there bilinearly (``cv2.remap``);
* mask out pixels without depth, pixels whose colour position lies outside the colour image, and
  pixels occluded in the colour view. Since the cameras differ by an x translation, a colour
  ray meets the points of one left-IR row only, and a left-IR point is hidden exactly when a
  nearer point of its row lands on or beyond it in the colour image (the order along the row
  reverses; as :func:`hiss_gen.dataset.validate.occlusion_mask` for the right IR). A margin of
  half a colour pixel also drops the pixels whose bilinear sample would take in the occluder.

For a rig whose colour camera is the left IR camera (``hiss``: ``color_x = 0``, the same
intrinsics) the warp is the identity: ``color_ir == color`` wherever there is depth.
"""

from __future__ import annotations

import numpy as np

from hiss_gen.format.meta import color_is_left_ir, intrinsics_tuple as _k  # noqa: F401
from hiss_gen.spec import StereoRig

#: colour pixels: a left-IR point whose colour position a nearer point of its row reaches within
#: this is masked as occluded (its bilinear sample would mix in the occluder)
OCCLUSION_MARGIN = 0.5


def registration_maps(
    depth: np.ndarray, ir, color, color_x: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where every left-IR pixel lands in the colour image, and whether it is seen there.

    ``depth``: (H, W) GT planar depth in metres, left IR frame, 0 (or non-finite) = none; H, W the
    left IR size. ``ir``, ``color``: intrinsics (:class:`CameraIntrinsics` or meta dicts);
    ``color_x``: colour camera offset along the left IR camera's +x, metres.

    Returns ``map_x``, ``map_y`` (H, W) float32 colour-image pixel coordinates (pixel centres at
    integers, OpenCV convention) and ``valid`` (H, W) bool: depth present, inside the colour
    image and not occluded in the colour view."""
    fx, fy, cx, cy, w, h = _k(ir)
    fxc, fyc, cxc, cyc, wc, hc = _k(color)
    z = np.asarray(depth, np.float64)
    if z.shape != (h, w):
        raise ValueError(f"depth is {z.shape[1]}x{z.shape[0]}, the left IR camera {w}x{h}")
    has = np.isfinite(z) & (z > 0)
    inv_z = np.where(has, 1.0 / np.where(has, z, 1.0), 0.0)
    u = np.arange(w, dtype=np.float64)[None, :]
    v = np.arange(h, dtype=np.float64)[:, None]
    uc = fxc * ((u - cx) / fx - float(color_x) * inv_z) + cxc
    vc = np.broadcast_to(fyc * (v - cy) / fy + cyc, (h, w))
    valid = has & (uc >= -0.5) & (uc <= wc - 0.5) & (vc >= -0.5) & (vc <= hc - 0.5)
    if color_x < 0:  # nearer points move right: hidden if a point to the left lands at or past it
        reach = np.where(has, uc, -np.inf)
        prev = np.maximum.accumulate(reach, axis=1)
        prev = np.concatenate([np.full((h, 1), -np.inf), prev[:, :-1]], axis=1)
        valid &= ~(prev > uc - OCCLUSION_MARGIN)
    elif (
        color_x > 0
    ):  # nearer points move left: hidden if a point to the right lands at or before it
        reach = np.where(has, uc, np.inf)
        nxt = np.minimum.accumulate(reach[:, ::-1], axis=1)[:, ::-1]
        nxt = np.concatenate([nxt[:, 1:], np.full((h, 1), np.inf)], axis=1)
        valid &= ~(nxt < uc + OCCLUSION_MARGIN)
    return uc.astype(np.float32), np.ascontiguousarray(vc, np.float32), valid


def register_color(
    color: np.ndarray, depth: np.ndarray, ir, color_k, color_x: float
) -> tuple[np.ndarray, np.ndarray]:
    """The colour image warped into the left IR camera with the GT depth.

    ``color``: (Hc, Wc, 3) uint8 sRGB (or (Hc, Wc)) of the colour camera with intrinsics
    ``color_k``; ``depth``: (H, W) float32 GT planar depth, metres, left IR frame, 0 = none;
    ``ir``: left IR intrinsics (size W x H); ``color_x``: the colour camera's offset along the
    left IR +x, metres. Intrinsics as :class:`CameraIntrinsics` or meta.json dicts.

    Returns ``color_ir`` (H, W, 3) uint8 (bilinear samples, 0 where not valid) and ``mask``
    (H, W) uint8, 255 where the pixel has depth, lands inside the colour image and is not
    occluded in the colour view, else 0. Identity (``color_ir == color`` where there is depth)
    when the colour camera is the left IR camera."""
    import cv2

    img = np.asarray(color)
    fxc, fyc, cxc, cyc, wc, hc = _k(color_k)
    if img.shape[:2] != (hc, wc):
        raise ValueError(f"colour image is {img.shape[1]}x{img.shape[0]}, its camera {wc}x{hc}")
    mx, my, valid = registration_maps(depth, ir, color_k, color_x)
    out = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    out = out.reshape(valid.shape + img.shape[2:])
    out[~valid] = 0
    return out.astype(img.dtype, copy=False), np.where(valid, 255, 0).astype(np.uint8)


def register_rig_color(
    color: np.ndarray, depth: np.ndarray, rig: StereoRig
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`register_color` with a rig's left IR and colour cameras."""
    return register_color(color, depth, rig.ir, rig.color, rig.color_x)
