"""The photometric check: the right IR sampled at (u - d, v), d = fx*b/depth the GT disparity,
must match the left IR at (u, v) on diffuse, non-occluded, non-edge pixels, better than with a
swapped, zero or doubled baseline (the geometric mistakes a renderer or rig can make)."""

from __future__ import annotations

import numpy as np

from hiss_gen.dataset.validate.kinds import Problem
from hiss_gen.dataset.validate.options import ValidateOptions


def occlusion_mask(xr: np.ndarray, margin: float = 0.5) -> np.ndarray:
    """(H, W) right-image x of every left pixel -> True where the left pixel is hidden in the
    right view: a pixel further right in the row lands at or left of it (order reversal)."""
    rmin = np.minimum.accumulate(xr[:, ::-1], axis=1)[:, ::-1]
    nxt = np.concatenate([rmin[:, 1:], np.full((xr.shape[0], 1), np.inf)], axis=1)
    return xr > nxt - margin


def noise_sigma(img: np.ndarray) -> float:
    """Per-pixel noise standard deviation of an image (grey levels), Immerkaer's estimator: the
    mean absolute response to a Laplacian-difference kernel that cancels smooth content."""
    import cv2

    k = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
    r = cv2.filter2D(img.astype(np.float32), -1, k)[1:-1, 1:-1]
    return float(np.sqrt(np.pi / 2) * np.abs(r).mean() / 6.0) if r.size else 0.0


def photometric_consistency(
    ir_l: np.ndarray,
    ir_r: np.ndarray,
    disp: np.ndarray,
    eligible: np.ndarray,
    sigma: float = 1.0,
    min_disp: float = 3.0,
) -> dict:
    """How well the right IR sampled at (u - s*d, v) matches the left IR at (u, v), for the
    ground-truth disparity d (s = 1) and for the geometric mistakes s = -1 (images swapped or
    the right camera on the wrong side), s = 0 (no baseline) and s = 2 (baseline doubled).

    Over eligible, non-occluded pixels with d >= ``min_disp`` px (so every alternative is at
    least that far from the truth) away from disparity edges and image borders, both images
    blurred by a Gaussian of ``sigma`` px (renders at low spp are noisy per pixel). Returns
    ``ncc`` the normalised cross-correlation at s = 1, ``ncc_alt`` the best at s in {-1, 0, 2},
    ``mad`` the median |left - warped right| at s = 1 (grey levels, unblurred), ``std`` the left
    image's blurred standard deviation, ``ncc_max`` the correlation perfectly aligned images
    would reach given the images' noise (signal / (signal + blurred noise) variance, noise by
    :func:`noise_sigma`), ``n`` pixels."""
    import cv2

    h, w = disp.shape
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    scales = (1.0, -1.0, 0.0, 2.0)
    # where d < min_disp the alternatives are within a pixel or two of the truth: not telling
    m = eligible & (disp >= min_disp) & ~occlusion_mask(uu - disp)
    for sc in scales:
        x = uu - sc * disp
        m &= (x >= 1) & (x <= w - 2)
    gx = np.abs(np.diff(disp, axis=1, prepend=disp[:, :1])) + np.abs(
        np.diff(disp, axis=1, append=disp[:, -1:])
    )
    gy = np.abs(np.diff(disp, axis=0, prepend=disp[:1])) + np.abs(
        np.diff(disp, axis=0, append=disp[-1:])
    )
    edge = cv2.dilate(((gx + gy) > 0.5).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    m &= ~edge
    n = int(m.sum())
    out = {
        "n": n,
        "ncc": float("nan"),
        "ncc_alt": float("nan"),
        "mad": float("nan"),
        "std": 0.0,
        "ncc_max": 0.0,
    }
    if n < 2:
        return out
    left, right = ir_l.astype(np.float32), ir_r.astype(np.float32)
    lb, rb = cv2.GaussianBlur(left, (0, 0), sigma), cv2.GaussianBlur(right, (0, 0), sigma)
    a = lb[m] - lb[m].mean()

    def ncc(sc: float) -> float:
        b = cv2.remap(rb, uu - np.float32(sc) * disp, vv, cv2.INTER_LINEAR)[m]
        b = b - b.mean()
        den = float(np.sqrt((a * a).sum() * (b * b).sum()))
        return float((a * b).sum() / den) if den > 0 else 0.0

    out["ncc"] = ncc(1.0)
    out["ncc_alt"] = max(ncc(sc) for sc in scales[1:])
    out["mad"] = float(
        np.median(np.abs(left - cv2.remap(right, uu - disp, vv, cv2.INTER_LINEAR))[m])
    )
    out["std"] = float(lb[m].std())
    # white noise of variance s2 keeps s2 / (4 pi sigma^2) of it after a Gaussian blur of sigma
    noise_b = 0.5 * (noise_sigma(left) ** 2 + noise_sigma(right) ** 2) / (4 * np.pi * sigma**2)
    signal = max(out["std"] ** 2 - noise_b, 0.0)
    out["ncc_max"] = signal / (signal + noise_b) if signal + noise_b > 0 else 0.0
    return out


def check_photometric(
    ir_l: np.ndarray,
    ir_r: np.ndarray,
    depth: np.ndarray,
    cls: np.ndarray,
    fxb: float,
    where: str,
    opts: ValidateOptions,
) -> tuple[list[Problem], dict]:
    """[photometric] of one frame: (H, W) uint8 IR pair, (H, W) GT depth (m), (H, W) class codes,
    fx*b (px m); ``where`` names the right IR in the message. Returns (problems, statistics:
    ``photometric_ncc`` / ``photometric_mad``, or ``photometric_skipped`` when the frame has too
    few eligible pixels or too little structure)."""
    z = depth.astype(np.float64)
    d = np.where(z > 0, fxb / np.where(z > 0, z, 1.0), 0.0).astype(np.float32)
    bg = opts.photometric_background
    if bg is None:  # auto: tiny renders do not resolve the dots; glossy furniture then misleads
        bg = ir_l.shape[1] >= opts.photometric_background_min_width
    classes = (0, 3) if bg else (3,)
    pc = photometric_consistency(
        ir_l, ir_r, d, np.isin(cls, classes), min_disp=opts.photometric_min_disp
    )
    if pc["n"] < opts.photometric_min_pixels or pc["std"] < opts.photometric_min_std:
        return [], {"photometric_skipped": 1}
    stats = {"photometric_ncc": pc["ncc"], "photometric_mad": pc["mad"]}
    why = None
    if pc["ncc"] < pc["ncc_alt"] - opts.photometric_tol:
        why = (
            f"the images line up better with a swapped, zero or doubled baseline "
            f"(correlation {pc['ncc_alt']:.3f}) than with the GT disparity ({pc['ncc']:.3f})"
        )
    elif pc["ncc_max"] >= opts.photometric_clean and pc["ncc"] < opts.photometric_min_ncc:
        why = (
            f"correlation {pc['ncc']:.3f} at the GT disparity although the images' noise allows "
            f"{pc['ncc_max']:.3f} (need >= {opts.photometric_min_ncc})"
        )
    if not why:
        return [], stats
    return [
        Problem(
            "photometric",
            where,
            f"right IR at (u - d, v) does not match left IR: {why}; {pc['n']} diffuse pixels",
        )
    ], stats
