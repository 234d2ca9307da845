"""Raw disparity from a stereo pair with OpenCV semi-global matching (the paper pre-computes raw
disparity with libSGM; SGBM is the CPU equivalent). Used for SceneFlow pairs without supplied raw
disparity and for the synthetic test frames."""

from __future__ import annotations

import numpy as np


def sgbm_disparity(left: np.ndarray, right: np.ndarray, *, num_disp: int = 128,
                   block: int = 5, uniqueness: int = 10) -> np.ndarray:
    """Left-view disparity ``(H, W) float32`` px from uint8 grey ``(H, W)`` images; 0 = invalid
    (SGBM's unmatched / occluded / left-border pixels). ``num_disp`` is rounded up to 16 and
    capped to what the image width allows."""
    import cv2

    nd = max(16, int(np.ceil(num_disp / 16)) * 16)
    fit = (left.shape[1] - block // 2 - 1) // 16 * 16  # OpenCV needs width - nd > block / 2
    if fit < 16:
        raise ValueError(f"sgbm_disparity: image width {left.shape[1]} too small for SGBM")
    nd = min(nd, fit)
    sgbm = cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=nd, blockSize=block,
        P1=8 * block * block, P2=32 * block * block, disp12MaxDiff=1,
        uniquenessRatio=uniqueness, speckleWindowSize=50, speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM)
    d = sgbm.compute(np.ascontiguousarray(left), np.ascontiguousarray(right)).astype(np.float32) / 16.0
    d[d <= 0] = 0.0
    return d
