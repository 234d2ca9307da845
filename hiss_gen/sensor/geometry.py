"""Rig geometry: the camera-to-world poses of every device of a :class:`StereoRig`.

All poses are (4, 4) float64 camera->world matrices with OpenCV axes (+x right, +y down,
+z forward). Every device shares the left IR camera's orientation (the rig is rectified) and sits
on its +x axis: ``device = left @ translate(offset, 0, 0)``, so its origin in the world is
``left[:3, 3] + offset * left[:3, 0]``.
"""

from __future__ import annotations

import numpy as np

from hiss_gen.spec import StereoRig

POSE_KEYS: tuple[str, ...] = ("ir_left", "ir_right", "color", "projector")


def rig_offsets(rig: StereoRig) -> dict[str, float]:
    """Offset in metres along the left IR camera's +x of each device (keys ``POSE_KEYS``)."""
    return {
        "ir_left": 0.0,
        "ir_right": float(rig.baseline),
        "color": float(rig.color_x),
        "projector": float(rig.projector.x),
    }


def translate_x(x: float) -> np.ndarray:
    """(4, 4) float64 translation by ``x`` metres along +x."""
    t = np.eye(4)
    t[0, 3] = x
    return t


def rig_poses(rig: StereoRig, cam_to_world) -> dict[str, np.ndarray]:
    """Camera->world poses of ``ir_left``, ``ir_right``, ``color`` and ``projector``.

    ``cam_to_world``: (4, 4) pose of the left IR camera (``View.cam_to_world``), OpenCV axes.
    Returns fresh (4, 4) float64 arrays (OpenCV axes)."""
    left = np.asarray(cam_to_world, dtype=np.float64)
    if left.shape != (4, 4):
        raise ValueError(f"cam_to_world must be (4, 4), got {left.shape}")
    return {k: left @ translate_x(x) for k, x in rig_offsets(rig).items()}
