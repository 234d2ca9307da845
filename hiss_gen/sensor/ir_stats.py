"""Dot statistics of an IR image: the measure of SENSORS.md ("Measured on real captures"), so
that real and simulated frames are compared by the same numbers.

On the central region (rows and columns 20 %..80 % by default) of an 8-bit IR image:

* background = Gaussian blur (sigma 4 px) of the whole image; top-hat = image - background;
* threshold = max(3 grey levels, 1 x the standard deviation of the top-hat in the region);
* dots = 8-connected components of top-hat > threshold with 1..60 px area;
* density = dots per 1000 px of the region; area = median dot area (px); contrast = median of
  (dot peak value) / (background at the peak); spacing = median distance from each dot's
  centroid to the nearest other one (px);
* background level = median background in the region (grey levels); background noise = robust
  (1.4826 x MAD) standard deviation of the top-hat on pixels at least 2 px from any dot.

Pure numpy/scipy/OpenCV on (H, W) uint8 arrays. Statistics of several images pool with
:func:`pool` (medians over all dots, density over all area).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

#: The figures, their units and how a report names them.
STAT_KEYS: tuple[str, ...] = ("density", "area", "contrast", "spacing", "background", "noise")
STAT_LABELS: dict[str, str] = {
    "density": "dots per 1000 px", "area": "median dot area (px)",
    "contrast": "median dot contrast (peak / background)", "spacing": "median nearest-dot spacing (px)",
    "background": "background level (grey)", "noise": "background noise (grey rms)",
}
#: The figures SENSORS.md gives for the real sensors (640x360); None where it gives none.
REAL_FIGURES: dict[str, dict[str, float | None]] = {
    "d415": {"density": 28.9, "area": 3.0, "contrast": 1.64, "spacing": 4.1, "background": None, "noise": None},
    # D435(i) at 1280x720: 4.8 dots per 1000 px and 12 px spacing, i.e. about 19 and 6 px at 640x360
    "d435": {"density": 19.0, "area": None, "contrast": None, "spacing": 6.0, "background": None, "noise": None},
}


@dataclass(frozen=True)
class DotStats:
    """Statistics of one image (or pooled). Counts are kept so that pooling is exact."""

    density: float
    area: float
    contrast: float
    spacing: float
    background: float
    noise: float
    n_dots: int
    region_px: int
    # per-dot samples for pooling and histograms (not part of the figures)
    areas: tuple = ()
    contrasts: tuple = ()
    spacings: tuple = ()

    def figures(self) -> dict[str, float]:
        """The six figures of :data:`STAT_KEYS` as plain floats."""
        return {k: float(getattr(self, k)) for k in STAT_KEYS}

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in ("areas", "contrasts", "spacings"):
            d.pop(k)
        return d


def central_region(shape: tuple[int, int], frac: tuple[float, float] = (0.2, 0.8)) -> tuple[slice, slice]:
    """Row and column slices of the central region of an (H, W) image."""
    h, w = shape
    return (slice(int(round(h * frac[0])), int(round(h * frac[1]))),
            slice(int(round(w * frac[0])), int(round(w * frac[1]))))


def dot_stats(ir: np.ndarray, *, sigma: float = 4.0, min_threshold: float = 3.0, std_k: float = 1.0,
              area_range: tuple[int, int] = (1, 60), frac: tuple[float, float] = (0.2, 0.8),
              mask: np.ndarray | None = None, region: tuple[slice, slice] | None = None) -> DotStats:
    """The dot statistics of one (H, W) uint8 IR image (see the module docstring).

    ``mask`` (H, W) bool, optional: only dots whose peak lies in it count, and the density is
    over its pixels in the region (e.g. to leave out a part of the image). ``region``: explicit
    (rows, cols) slices instead of the central ``frac`` (for a crop of a larger image)."""
    import cv2
    from scipy.spatial import cKDTree

    img = np.asarray(ir)
    if img.ndim == 3:
        img = img[..., 0]
    if img.ndim != 2:
        raise ValueError(f"dot_stats needs an (H, W) image, got shape {img.shape}")
    f = img.astype(np.float32)
    bg = cv2.GaussianBlur(f, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    top = f - bg
    rs, cs = region if region is not None else central_region(img.shape, frac)
    f_c, bg_c, top_c = f[rs, cs], bg[rs, cs], top[rs, cs]
    m_c = np.ones(top_c.shape, bool) if mask is None else np.asarray(mask, bool)[rs, cs]
    thr = max(min_threshold, std_k * float(top_c[m_c].std()) if m_c.any() else min_threshold)
    on = (top_c > thr).astype(np.uint8)
    n, lab, st, cen = cv2.connectedComponentsWithStats(on, connectivity=8)
    areas = st[1:, cv2.CC_STAT_AREA]
    # peak of each component: its largest image value and where
    ys, xs = np.nonzero(lab)
    ids = lab[ys, xs]
    vals = f_c[ys, xs]
    order = np.lexsort((-vals, ids))  # by id, then brightest first
    first = np.r_[True, ids[order][1:] != ids[order][:-1]]
    pk = order[first]
    peak_id = ids[pk]
    peak_val = np.zeros(n, np.float64)
    peak_bg = np.ones(n, np.float64)
    peak_in = np.zeros(n, bool)
    peak_val[peak_id] = vals[pk]
    peak_bg[peak_id] = bg_c[ys[pk], xs[pk]]
    peak_in[peak_id] = m_c[ys[pk], xs[pk]]
    keep = (areas >= area_range[0]) & (areas <= area_range[1]) & peak_in[1:]
    k_idx = np.nonzero(keep)[0] + 1
    region = int(m_c.sum())
    a = areas[keep].astype(np.float64)
    c = peak_val[k_idx] / np.maximum(peak_bg[k_idx], 1.0)
    xy = cen[k_idx]
    if len(xy) >= 2:
        d, _ = cKDTree(xy).query(xy, k=2)
        sp = d[:, 1]
    else:
        sp = np.zeros(0)
    # noise: the top-hat away from every detected component (2 px margin)
    near = cv2.dilate(on, np.ones((5, 5), np.uint8)) > 0
    quiet = top_c[~near & m_c]
    noise = float(1.4826 * np.median(np.abs(quiet - np.median(quiet)))) if quiet.size > 16 else float("nan")
    nan = float("nan")
    return DotStats(
        density=1000.0 * len(a) / region if region else nan,
        area=float(np.median(a)) if len(a) else nan,
        contrast=float(np.median(c)) if len(c) else nan,
        spacing=float(np.median(sp)) if len(sp) else nan,
        background=float(np.median(bg_c[m_c])) if region else nan,
        noise=noise, n_dots=int(len(a)), region_px=region,
        areas=tuple(a.tolist()), contrasts=tuple(c.tolist()), spacings=tuple(sp.tolist()),
    )


def pool(stats) -> DotStats:
    """Pool several images' statistics: medians over all their dots, density over all their
    region pixels, background and noise as the median of the images'."""
    stats = list(stats)
    if not stats:
        raise ValueError("pool() needs at least one DotStats")
    a = np.concatenate([np.asarray(s.areas, float) for s in stats])
    c = np.concatenate([np.asarray(s.contrasts, float) for s in stats])
    sp = np.concatenate([np.asarray(s.spacings, float) for s in stats])
    n = sum(s.n_dots for s in stats)
    region = sum(s.region_px for s in stats)
    nan = float("nan")
    return DotStats(
        density=1000.0 * n / region if region else nan,
        area=float(np.median(a)) if len(a) else nan, contrast=float(np.median(c)) if len(c) else nan,
        spacing=float(np.median(sp)) if len(sp) else nan,
        background=float(np.nanmedian([s.background for s in stats])),
        noise=float(np.nanmedian([s.noise for s in stats])), n_dots=n, region_px=region,
        areas=tuple(a.tolist()), contrasts=tuple(c.tolist()), spacings=tuple(sp.tolist()),
    )


def compare(sim: dict[str, float], real: dict[str, float | None], tol: float = 0.2) -> dict[str, dict]:
    """Figure by figure: ``{key: {sim, real, ratio, within}}``, ``within`` when |sim / real - 1|
    <= ``tol`` (None where the real figure is unknown)."""
    out = {}
    for k in STAT_KEYS:
        s, r = sim.get(k), real.get(k)
        if r is None or s is None or not np.isfinite(s) or not r:
            out[k] = {"sim": s, "real": r, "ratio": None, "within": None}
            continue
        ratio = float(s) / float(r)
        out[k] = {"sim": float(s), "real": float(r), "ratio": ratio, "within": bool(abs(ratio - 1) <= tol)}
    return out
