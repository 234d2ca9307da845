"""Synthetic rectified IR pairs with exactly known disparity, for testing and benchmarking the
matcher without a renderer.

The projector's dots (taken from a pattern PNG) are laid on a slanted background plane, with an
optional fronto-parallel foreground rectangle (which occludes part of the background in the right
view) and an optional textureless patch. Each dot's centre is moved by the exact disparity of its
surface point: right x = left x - d(x, y). Dots are drawn as anti-aliased discs
(:func:`hiss_gen.sensor.patterns.splat_dots`), so no image resampling blurs the ground truth.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from hiss_gen.sensor.patterns import load_pattern, splat_dots


@lru_cache(maxsize=4)
def pattern_dots(name: str = "d415") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Dots of a pattern PNG: centres (N, 2) x, y (splat convention, pixel (i, j) covers
    [j, j+1) x [i, i+1)), equivalent diameters (N,) and peak levels (N,) in pattern pixels."""
    import cv2

    img = load_pattern(name)
    n, lab, st, _ = cv2.connectedComponentsWithStats((img >= 0.25).astype(np.uint8), connectivity=8)
    ys, xs = np.nonzero(lab)
    ids = lab[ys, xs]
    wgt = img[ys, xs].astype(np.float64)
    sw = np.bincount(ids, wgt, n)[1:]
    cx = np.bincount(ids, wgt * (xs + 0.5), n)[1:] / sw
    cy = np.bincount(ids, wgt * (ys + 0.5), n)[1:] / sw
    area = st[1:, cv2.CC_STAT_AREA].astype(np.float64)
    peak = np.zeros(n)
    np.maximum.at(peak, ids, wgt)
    xy = np.stack([cx, cy], 1)
    for a in (xy, area, peak):
        a.setflags(write=False)
    return xy, 2.0 * np.sqrt(area / np.pi), peak[1:]


def _dots_in_view(
    name: str, scale: float, shape: tuple[int, int], rng: np.random.Generator, margin: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pattern dots scaled by ``scale`` (camera px per pattern px), randomly shifted, tiled to
    cover the (H, W) image plus ``margin`` px left and right."""
    xy, d, lv = pattern_dots(name)
    ph, pw = load_pattern(name).shape
    tw, th = pw * scale, ph * scale
    h, w = shape
    off = rng.uniform(0, [tw, th])
    out_xy, out_d, out_lv = [], [], []
    for i in range(int(np.floor((-margin - off[0]) / tw)), int(np.ceil((w + margin) / tw)) + 1):
        for j in range(int(np.floor(-off[1] / th)) - 1, int(np.ceil(h / th)) + 1):
            p = xy * scale + off + [i * tw, j * th]
            k = (p[:, 0] > -margin) & (p[:, 0] < w + margin) & (p[:, 1] > -4) & (p[:, 1] < h + 4)
            out_xy.append(p[k])
            out_d.append(d[k] * scale)
            out_lv.append(lv[k])
    return np.concatenate(out_xy), np.concatenate(out_d), np.concatenate(out_lv)


def synthetic_pair(
    width: int,
    height: int,
    rng: np.random.Generator,
    *,
    plane: tuple[float, float, float] = (0.0, 0.0, 30.0),
    foreground: tuple[int, int, int, int, float] | None = None,
    flat: tuple[int, int, int, int] | None = None,
    pattern: str = "d415",
    scale: float | None = None,
    ambient: float = 0.15,
    dot_gain: float = 0.6,
    noise: float = 1.0,
) -> dict[str, np.ndarray]:
    """A rectified pair and its ground truth.

    * ``plane`` (a, b, c): background disparity d = a*u + b*v + c px at left pixel (u, v).
    * ``foreground`` (u0, v0, u1, v1, d): a rectangle [u0, u1) x [v0, v1) of the left image at
      constant disparity d (larger than the background's, i.e. nearer).
    * ``flat`` (u0, v0, u1, v1): a textureless patch of the background (no dots).
    * ``scale``: camera px per pattern px; default 0.4656 * width / 640 (a D415 at the pattern's
      design FOV).
    * Intensity = ambient + dot_gain * dots, plus Gaussian noise of ``noise`` grey levels.

    Returns ``ir_l``, ``ir_r`` (H, W) uint8, ``disp`` (H, W) float32 ground-truth disparity of the
    left image, ``occluded`` and ``flat`` (H, W) bool masks (left pixels not visible in the
    right image; the textureless patch).
    """
    h, w = height, width
    s = scale if scale is not None else 0.4656 * w / 640.0
    a, b, c = plane
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    d_bg = a * uu + b * vv + c
    dmax = float(max(d_bg.max(), foreground[4] if foreground else 0.0)) + 8

    def plane_d(xy):  # disparity at continuous splat coords (pixel centre u -> x = u + 0.5)
        return a * (xy[:, 0] - 0.5) + b * (xy[:, 1] - 0.5) + c

    xy, dd, lv = _dots_in_view(pattern, s, (h, w), rng, dmax)
    flat_mask = np.zeros((h, w), bool)
    if flat is not None:
        u0, v0, u1, v1 = flat
        flat_mask[v0:v1, u0:u1] = True
        inside = (
            (xy[:, 0] > u0 - dd)
            & (xy[:, 0] < u1 + dd)
            & (xy[:, 1] > v0 - dd)
            & (xy[:, 1] < v1 + dd)
        )
        xy, dd, lv = xy[~inside], dd[~inside], lv[~inside]
    bg_l = splat_dots(xy, dd, lv, (h, w))
    bg_r = splat_dots(xy - np.stack([plane_d(xy), np.zeros(len(xy))], 1), dd, lv, (h, w))
    disp = d_bg.copy()
    occluded = np.zeros((h, w), bool)
    img_l, img_r = bg_l, bg_r
    if foreground is not None:
        u0, v0, u1, v1, dfg = foreground
        fxy, fd, flv = _dots_in_view(pattern, s, (h, w), rng, dmax)
        fg_l = splat_dots(fxy, fd, flv, (h, w))
        fg_r = splat_dots(fxy - [dfg, 0.0], fd, flv, (h, w))
        m_l = np.zeros((h, w), bool)
        m_l[v0:v1, u0:u1] = True
        m_r = np.zeros((h, w), bool)
        m_r[v0:v1, max(0, int(round(u0 - dfg))) : max(0, int(round(u1 - dfg)))] = True
        img_l = np.where(m_l, fg_l, bg_l)
        img_r = np.where(m_r, fg_r, bg_r)
        disp[m_l] = dfg
        # background pixels whose right-image position falls behind the foreground
        ur = np.round(uu - d_bg).astype(int)
        hit = (ur >= 0) & (ur < w)
        behind = np.zeros((h, w), bool)
        behind[hit] = m_r[vv[hit].astype(int), ur[hit]]
        occluded = behind & ~m_l

    def to_u8(img):
        x = (ambient + dot_gain * img) * 255.0 + rng.normal(0.0, noise, img.shape)
        return np.clip(np.round(x), 0, 255).astype(np.uint8)

    return {
        "ir_l": to_u8(img_l),
        "ir_r": to_u8(img_r),
        "disp": disp.astype(np.float32),
        "occluded": occluded,
        "flat": flat_mask,
    }
