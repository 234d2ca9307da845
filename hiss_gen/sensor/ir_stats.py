"""Dot statistics of an IR image: the measure of SENSORS.md ("Measured on real captures"), so
that real and simulated frames are compared by the same numbers.

On the central region (rows and columns 20 %..80 % by default) of an 8-bit IR image:

* background = Gaussian blur (sigma 4 px) of the whole image; top-hat = image - background;
* threshold = max(3 grey levels, 1 x the standard deviation of the top-hat in the region);
* dots = 8-connected components of top-hat > threshold with 1..60 px area;
* density = dots per 1000 px of the region; area = median dot area (px); contrast = median of
  (dot peak value) / (background at the peak); spacing = median distance from each dot's
  centroid to the nearest other one (px);
* background level = median background in the region (grey levels); background noise = the rms
  of the top-hat on pixels at least one pixel away from every detected dot (SENSORS.md's
  measure: real D415 7.2 grey).

Image-structure figures (SENSORS.md, "More figures of the same real captures"), on the whole
image, whatever the region:

* saturation = fraction of pixels at full scale (255);
* the spectral ring (:func:`ring_spectrum`): peak frequency (cycles/px), sharpness (peak over
  the median of the radial spectrum) and anisotropy (strongest 5-degree sector at the peak over
  the mean of the 36 sectors) of the high-passed, Hann-windowed central square;
* falloff (:func:`falloff`) = mean grey of the outer ring (beyond 80 % of the half-diagonal)
  over the central disk (within 20 %): vignetting of projector and lens.

Pure numpy/scipy/OpenCV on (H, W) uint8 arrays. Statistics of several images pool with
:func:`pool` (medians over all dots, density over all area).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

#: The dot figures (measured on the central region), their units and how a report names them.
STAT_KEYS: tuple[str, ...] = ("density", "area", "contrast", "spacing", "background", "noise")
#: The image-structure figures (measured on the whole image or its central square).
IMAGE_KEYS: tuple[str, ...] = (
    "saturation",
    "ring_freq",
    "ring_sharpness",
    "ring_anisotropy",
    "falloff",
)
#: Every figure, in report order.
ALL_KEYS: tuple[str, ...] = STAT_KEYS + IMAGE_KEYS
STAT_LABELS: dict[str, str] = {
    "density": "dots per 1000 px",
    "area": "median dot area (px)",
    "contrast": "median dot contrast (peak / background)",
    "spacing": "median nearest-dot spacing (px)",
    "background": "background level (grey)",
    "noise": "background noise (grey rms)",
    "saturation": "saturated pixels (fraction at 255)",
    "ring_freq": "spectral ring (cycles/px)",
    "ring_sharpness": "ring sharpness (peak / median)",
    "ring_anisotropy": "ring anisotropy (sector / mean)",
    "falloff": "falloff (outer ring / centre)",
}
#: Figures compared as differences, not ratios (a real figure near 0 makes a ratio meaningless):
#: key -> the absolute tolerance of "within".
ABS_TOLERANCE: dict[str, float] = {"saturation": 0.01}
#: A spectral ring this far above the radial spectrum's median is the pattern's lattice; below
#: it the peak is scene content or noise, and the ring's frequency and anisotropy are not compared.
RING_MIN_SHARPNESS: float = 8.0
#: The figures SENSORS.md gives for the real sensors (640x360); None where it gives none.
REAL_FIGURES: dict[str, dict[str, float | None]] = {
    "d415": {
        "density": 28.9,
        "area": 3.0,
        "contrast": 1.64,
        "spacing": 4.1,
        "background": 70.3,
        "noise": 7.2,
        "saturation": 0.00015,
        "ring_freq": 0.178,
        "ring_sharpness": 25.0,
        "ring_anisotropy": 5.3,
        "falloff": 0.41,
    },
    # D435(i) at 1280x720: 4.8 dots per 1000 px and 12 px spacing, i.e. about 19 and 6 px at 640x360
    "d435": {
        "density": 19.0,
        "area": None,
        "contrast": None,
        "spacing": 6.0,
        "background": None,
        "noise": None,
    },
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
    # image-structure figures (NaN where not measured)
    saturation: float = float("nan")
    ring_freq: float = float("nan")
    ring_sharpness: float = float("nan")
    ring_anisotropy: float = float("nan")
    falloff: float = float("nan")
    #: the mean of the top-hat where the noise is measured (grey, <= 0): how much of the noise
    #: figure (an rms) is the projector's mean light spread between the dots, not noise
    noise_offset: float = float("nan")
    # per-dot samples for pooling and histograms (not part of the figures)
    areas: tuple = ()
    contrasts: tuple = ()
    spacings: tuple = ()

    def figures(self) -> dict[str, float]:
        """Every figure of :data:`ALL_KEYS` as plain floats (NaN where not measurable, e.g. the
        dot figures of an image without dots)."""
        return {k: float(getattr(self, k)) for k in ALL_KEYS}

    @property
    def why_empty(self) -> str | None:
        """Why the dot figures are missing (None when dots were found)."""
        if self.n_dots:
            return None
        if self.saturation > 0.5:
            return f"{100 * self.saturation:.0f} % of the pixels are saturated (over-exposed IR)"
        if np.isfinite(self.background) and self.background < 3:
            return f"the image is black (background {self.background:.1f} grey)"
        return "no dot stands out of the background (projector off, too weak, or blurred away)"

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in ("areas", "contrasts", "spacings"):
            d.pop(k)
        return d


def central_region(
    shape: tuple[int, int], frac: tuple[float, float] = (0.2, 0.8)
) -> tuple[slice, slice]:
    """Row and column slices of the central region of an (H, W) image."""
    h, w = shape
    return (
        slice(int(round(h * frac[0])), int(round(h * frac[1]))),
        slice(int(round(w * frac[0])), int(round(w * frac[1]))),
    )


def dot_stats(
    ir: np.ndarray,
    *,
    sigma: float = 4.0,
    min_threshold: float = 3.0,
    std_k: float = 1.0,
    area_range: tuple[int, int] = (1, 60),
    frac: tuple[float, float] = (0.2, 0.8),
    mask: np.ndarray | None = None,
    region: tuple[slice, slice] | None = None,
) -> DotStats:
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
    image = image_figures(img)
    # peak of each component: its largest image value and where
    ys, xs = np.nonzero(lab)
    if ys.size == 0:  # no component at all (black, saturated or flat image)
        nan = float("nan")
        region = int(m_c.sum())
        quiet = top_c[m_c]
        return DotStats(
            density=0.0 if region else nan,
            area=nan,
            contrast=nan,
            spacing=nan,
            background=float(np.median(bg_c[m_c])) if region else nan,
            noise=float(np.sqrt(np.mean(quiet.astype(np.float64) ** 2)))
            if quiet.size > 16
            else nan,
            noise_offset=float(np.mean(quiet)) if quiet.size > 16 else nan,
            n_dots=0,
            region_px=region,
            **image,
        )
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
    # noise: rms of the top-hat at least one pixel away from every detected component
    near = cv2.dilate(on, np.ones((3, 3), np.uint8)) > 0
    quiet = top_c[~near & m_c].astype(np.float64)
    noise = float(np.sqrt(np.mean(quiet**2))) if quiet.size > 16 else float("nan")
    offset = float(np.mean(quiet)) if quiet.size > 16 else float("nan")
    nan = float("nan")
    return DotStats(
        density=1000.0 * len(a) / region if region else nan,
        area=float(np.median(a)) if len(a) else nan,
        contrast=float(np.median(c)) if len(c) else nan,
        spacing=float(np.median(sp)) if len(sp) else nan,
        background=float(np.median(bg_c[m_c])) if region else nan,
        noise=noise,
        noise_offset=offset,
        n_dots=int(len(a)),
        region_px=region,
        areas=tuple(a.tolist()),
        contrasts=tuple(c.tolist()),
        spacings=tuple(sp.tolist()),
        **image,
    )


def ring_spectrum(
    ir: np.ndarray,
    *,
    box: int = 9,
    f_range: tuple[float, float] = (0.05, 0.45),
    bins: int = 80,
    sectors: int = 36,
    half_width: float = 0.01,
) -> dict[str, float]:
    """The dot pattern's spectral ring of an (H, W) image (SENSORS.md's measure).

    The central square (side min(H, W)) minus its ``box`` px box blur, times a 2-D Hann window;
    its power spectrum averaged radially over ``f_range`` cycles/px in ``bins`` bins. Returns
    ``ring_freq`` (the peak bin's centre, cycles/px), ``ring_sharpness`` (peak over the median of
    the radial spectrum) and ``ring_anisotropy`` (the strongest of ``sectors`` angular sectors
    over 180 degrees, within +-``half_width`` cycles/px of the peak, over their mean). A real
    D415 at 640x360: 0.178, 25-62, 5.3-7.9; a uniform scatter of dots: about 2-3 anisotropy."""
    import cv2

    img = np.asarray(ir, np.float32)
    if img.ndim == 3:
        img = img[..., 0]
    h, w = img.shape
    n = min(h, w)
    nan = {
        "ring_freq": float("nan"),
        "ring_sharpness": float("nan"),
        "ring_anisotropy": float("nan"),
    }
    if n < 16:
        return nan
    y0, x0 = (h - n) // 2, (w - n) // 2
    sq = img[y0 : y0 + n, x0 : x0 + n]
    hp = sq - cv2.blur(sq, (box, box), borderType=cv2.BORDER_REFLECT)
    win = np.outer(np.hanning(n), np.hanning(n)).astype(np.float32)
    p = np.abs(np.fft.fftshift(np.fft.fft2(hp * win))) ** 2
    f = np.fft.fftshift(np.fft.fftfreq(n))
    fy, fx = np.meshgrid(f, f, indexing="ij")
    r = np.hypot(fx, fy)
    edges = np.linspace(f_range[0], f_range[1], bins + 1)
    idx = np.digitize(r, edges) - 1
    ok = (idx >= 0) & (idx < bins)
    cnt = np.bincount(idx[ok], minlength=bins)
    radial = np.bincount(idx[ok], weights=p[ok], minlength=bins) / np.maximum(cnt, 1)
    if not np.isfinite(radial).all() or radial.max() <= 0:
        return nan
    k = int(np.argmax(radial))
    f0 = 0.5 * (edges[k] + edges[k + 1])
    sharp = float(radial[k] / max(float(np.median(radial)), 1e-30))
    ang = np.mod(np.arctan2(fy, fx), np.pi)  # the power spectrum of a real image is symmetric
    band = np.abs(r - f0) <= half_width
    s_idx = np.minimum((ang[band] / np.pi * sectors).astype(int), sectors - 1)
    s_cnt = np.bincount(s_idx, minlength=sectors)
    s_pow = np.bincount(s_idx, weights=p[band], minlength=sectors) / np.maximum(s_cnt, 1)
    aniso = (
        float(s_pow.max() / max(float(s_pow[s_cnt > 0].mean()), 1e-30))
        if s_cnt.any()
        else float("nan")
    )
    return {"ring_freq": float(f0), "ring_sharpness": sharp, "ring_anisotropy": aniso}


def falloff(ir: np.ndarray, outer: float = 0.8, inner: float = 0.2) -> float:
    """Mean grey of the outer ring (normalised radius > ``outer`` of the half-diagonal) over the
    central disk (< ``inner``) of an (H, W) image: 1 = no vignetting; a real D415 on a white
    table at 0.4 m: 0.41 (left), 0.44 (right). NaN for a black centre."""
    img = np.asarray(ir, np.float64)
    if img.ndim == 3:
        img = img[..., 0]
    r = radius_map(img.shape)
    c = img[r < inner]
    o = img[r > outer]
    if c.size == 0 or o.size == 0 or c.mean() <= 0:
        return float("nan")
    return float(o.mean() / c.mean())


def radius_map(shape: tuple[int, int]) -> np.ndarray:
    """(H, W) float64 radius of each pixel centre from the image centre over the half-diagonal
    (0 at the centre, 1 at the corners)."""
    h, w = shape
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    return np.hypot(x - (w - 1) / 2, y - (h - 1) / 2) / (0.5 * math.hypot(w, h))


def image_figures(ir: np.ndarray) -> dict[str, float]:
    """:data:`IMAGE_KEYS` of one (H, W) uint8 image: saturation, spectral ring, falloff."""
    img = np.asarray(ir)
    if img.ndim == 3:
        img = img[..., 0]
    full = 255 if img.dtype == np.uint8 else float(img.max()) if img.size else 1.0
    return {
        "saturation": float(np.mean(img >= full)) if img.size else float("nan"),
        **ring_spectrum(img),
        "falloff": falloff(img),
    }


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
        area=float(np.median(a)) if len(a) else nan,
        contrast=float(np.median(c)) if len(c) else nan,
        spacing=float(np.median(sp)) if len(sp) else nan,
        background=_nanmedian([s.background for s in stats]),
        noise=_nanmedian([s.noise for s in stats]),
        noise_offset=_nanmedian([s.noise_offset for s in stats]),
        n_dots=n,
        region_px=region,
        areas=tuple(a.tolist()),
        contrasts=tuple(c.tolist()),
        spacings=tuple(sp.tolist()),
        **{k: _nanmedian([getattr(s, k) for s in stats]) for k in IMAGE_KEYS},
    )


def _nanmedian(v) -> float:
    v = np.asarray(v, np.float64)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else float("nan")


def compare(
    sim: dict[str, float], real: dict[str, float | None], tol: float = 0.2
) -> dict[str, dict]:
    """Figure by figure over :data:`ALL_KEYS`: ``{key: {sim, real, ratio, within}}``, ``within``
    when |sim / real - 1| <= ``tol`` (for :data:`ABS_TOLERANCE` figures: |sim - real| <= that
    tolerance); None where the real figure is unknown, and for the ring's frequency and
    anisotropy where the real image shows no ring (sharpness under :data:`RING_MIN_SHARPNESS`).
    A figure the simulation cannot measure (NaN: no dots) while the real one is known is not
    within."""
    out = {}
    rs = real.get("ring_sharpness")
    no_ring = rs is not None and np.isfinite(rs) and rs < RING_MIN_SHARPNESS
    for k in ALL_KEYS:
        s, r = sim.get(k), real.get(k)
        if r is None or not np.isfinite(r) or (no_ring and k in ("ring_freq", "ring_anisotropy")):
            out[k] = {"sim": s, "real": r, "ratio": None, "within": None}
            continue
        if s is None or not np.isfinite(s):
            out[k] = {"sim": s, "real": float(r), "ratio": None, "within": False}
            continue
        if k in ABS_TOLERANCE:
            out[k] = {
                "sim": float(s),
                "real": float(r),
                "ratio": float(s) / float(r) if r else None,
                "within": bool(abs(float(s) - float(r)) <= ABS_TOLERANCE[k]),
            }
            continue
        if not r:
            out[k] = {"sim": float(s), "real": float(r), "ratio": None, "within": None}
            continue
        ratio = float(s) / float(r)
        out[k] = {
            "sim": float(s),
            "real": float(r),
            "ratio": ratio,
            "within": bool(abs(ratio - 1) <= tol),
        }
    return out
