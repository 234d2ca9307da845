"""Recover a user's own projector pattern from real captures.

Every left IR pixel with a sensor depth sees a surface point ``P`` (left camera frame, OpenCV
axes: ``P = z ((u - cx) / fx, (v - cy) / fy, 1)``). The projector sits at ``(x, 0, 0)`` with the
left camera's orientation, so that point is lit by the pattern at tangent-space coordinates
``((P_x - x) / z, P_y / z)``; a pattern of ``(H_p, W_p)`` square pixels spread over the
horizontal field of view ``fov`` puts pixel ``(i, j)``'s centre at tangent
``((j + 0.5 - W_p / 2) t, (i + 0.5 - H_p / 2) t)`` with ``t = 2 tan(fov / 2) / W_p`` (the
convention of :func:`hiss_gen.sensor.patterns.projector_image` and of Mitsuba's ``projector``
emitter as :func:`hiss_gen.render.mitsuba.compile.projector_dict` places it). The left image's
grey level there is, on a diffuse surface,

    I = k * p(u_p, v_p) + c,     k = exposure * albedo * power * cos^n(theta) * g * vig,

with ``p`` the pattern, ``c`` the ambient (room) light and black level, ``theta`` the angle of the
projector ray off its axis, ``n`` the projector's radial fall-off, ``g = cos(incidence) /
(z^2 cos(theta))`` the point-light geometry of Mitsuba's projector (its texture is the irradiance
on a fronto-parallel plane at unit distance) and ``vig`` the camera's vignetting
(``rig.ir_model.vignetting``, cos^m of the camera ray angle; known, divided out).

:func:`recover_pattern` inverts that, pure numpy + OpenCV, per capture (left images only: the
right images are the held-out check, :func:`heldout_right_ncc`):

1. **Which pixels.** Depth > 0; columns right of ``exclude_left_band`` when given; the 5x5
   neighbourhood all with depth (2 px from any hole); not at a depth discontinuity: the
   disparity (``fx b / z``, 5x5 median: a sensor's depth noise and speckle are uniform in
   disparity, not in depth) has a second difference over 2 px, in any of four directions, above
   ``disc_px`` (1 px; the disparity of any plane is affine in the pixel coordinates, so slanted
   surfaces pass, steps and sharp creases do not), dilated by 2 px; in a connected surface
   segment of at least 200 px; not in a saturated *region* (over a quarter of a 2 x ``window``
   neighbourhood at >= 250: a specular highlight); not where the local dot amplitude is below
   ``min_amplitude`` grey levels (black: shadows, clear glass, far surfaces). A single clipped
   dot stays, at a twentieth of the weight (a lower bound where nothing else saw that pattern
   pixel). The projection uses the median-filtered disparity. Non-diffuse surfaces that pass
   these proxies (clear glass carrying the background's depth, a mirror) are caught only where
   another capture sees the same pattern pixels, by the consistency pass (step 4).
2. **Shading, albedo, ambient divided out** locally: ``lo`` = a Gaussian (``sigma``, 0.8 x the
   dot spacing) of a ``window`` x ``window`` minimum filter (about twice the dot spacing; the
   spacing is measured in each image from its local maxima), ``hi`` the same of a maximum
   filter (both of the image lightly blurred, sigma 0.5), and the relative intensity
   ``r = (I - lo) / (hi - lo)``: ~0 in the dark between dots, ~1 on the brightest dots of the
   neighbourhood. Assumed: within a window the albedo, shading and ambient are constant and
   every window holds a gap and a dot. The price: the pattern's own large-scale brightness
   variations (a brighter centre; all dots of one region dimmer than another's) are divided
   out too, and read as fall-off (step 3).
3. **Fall-off.** The extremes of min / max filters are biased by noise and by a gain gradient
   across the window (both grow towards the dim edges, and pull ``n`` down by ~0.5), so the
   amplitude for the fit is ``g_dot`` = the difference of two Gaussian-weighted local
   *quantiles* (:func:`local_quantiles`): the middle of the gap pixels and the upper third of the
   dot pixels (from the dot coverage the min / max normalisation gives). Then
   ``log g_dot - log(g) - log(vig) = const + n log cos(theta)`` is fitted by robust (Tukey)
   regression with one intercept per surface segment of each capture (so each object's albedo
   and each frame's exposure are their own and ``n`` comes from how the dot amplitude falls
   with the projector angle *within* surfaces), normals from the depth (Gaussian 3 px), leaving
   out grazing surfaces (cos(incidence) < 0.25) and windows with a clipped pixel. Assumed: a
   linear sensor response (IR imagers are), albedo independent of the projector angle within a
   segment, and the camera's vignetting as the rig says (the two are nearly degenerate: a cos^4
   vignetting left in would read as n + 4). ``falloff`` is that ``n`` clipped to [0, 12];
   ``falloff_stderr`` is the larger of the regression's standard error and a jackknife over 3x3
   image tiles of every capture (the errors that matter are spatially correlated: shading,
   albedo, clipped dots). Neither includes the estimator's bias: measured on renders of a
   hidden cos^2 projector, one to four captures at 320x180 to 1280x720, the fitted n was
   1.3 .. 2.3 (mostly 0.1 .. 0.5 low). The start rig's value is kept when ``fit`` is False or the
   captures span too little angle (rms log cos(theta) < 0.01). Step 2 already
   divided the fall-off out, so ``image`` is the pattern *without* it, as
   :class:`hiss_gen.spec.Projector` wants (the renderer multiplies ``cos^falloff`` back in,
   :func:`hiss_gen.sensor.projector_image`).
4. **Splat and merge.** Each sample's ``r`` goes into the pattern plane by bilinear weights,
   weighted by its signal-to-noise ratio ``(hi - lo)^2 / (I + 4)`` (shot noise); captures merge
   by that weighted mean. With two or more captures each capture's samples are then compared
   with the pattern the *other* captures give at the same projector coordinates (local NCC over
   9x9 camera pixels); where that NCC is below ``consistency_ncc`` while the others cover the
   pixel (refraction through glass, a wrong depth, something that moved) the samples are
   dropped and everything is splatted again. ``seen`` marks pattern pixels with at least
   ``min_samples`` bilinear samples (unweighted); ``image`` is 0 elsewhere.
5. **Levels.** The merged values map to [0, 1]: the gap level (the mode of the darkest 40 % of
   the seen values) plus ``floor`` (1) times the gap noise (robust spread below the mode) to 0, the 99.5th
   percentile to 1, clipped. The floor matters to a renderer: noise left in the gaps lowers
   the rendered dot contrast (measured: held-out right NCC 0.47-0.69 with it, 0.30-0.56 with
   the gaps at their noisy mean); a pattern whose dark really is grey loses that grey (it is
   indistinguishable from ambient light).

**Grid.** The tangent-space pixel size is ``1 / fx`` of the finest capture: one pattern pixel
is about one camera pixel on a fronto-parallel surface at any distance (the projector offset
only shifts the pattern), so the pattern is recovered at the resolution the captures resolve
and no finer (a real D415 pattern's pixels are about 0.47 camera pixels at 640x360: what lies
below a camera pixel is not in the images). ``fov``: given, or the smallest symmetric one that
covers every back-projected sample plus ``margin`` (5 %) and 2 pixels on each side; the height
covers the samples' vertical extent the same way. With ``shape`` (e.g. the start rig's
pattern's, ``load_pattern(rig.projector.pattern).shape``) the result is resampled to that many
pixels over the same field of view (area-averaged or bilinear; ``seen`` nearest).

The PNG (:func:`write_pattern`, :meth:`RecoveredPattern.filled`) fills unseen pattern pixels:
holes of up to ``max_hole`` (64) pixels by ``cv2.inpaint`` (Telea); larger unseen regions
(outside what the captures saw: typically the margin) by mirrored copies of the largest fully
seen rectangle (``fill="mirror"``, so that a rendered sensor still finds dots there), the
seen mean (``"mean"``) or 0 (``"zero"``). ``seen`` stays exact.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hiss_gen.errors import ConfigError
from hiss_gen.format.codecs import write_png

#: Grey level at or above which a pixel counts as saturated (specular highlight).
SATURATED = 250


@dataclass(frozen=True)
class CaptureInfo:
    """What one capture contributed: ``samples`` left pixels back-projected (after the
    consistency pass), ``dropped`` samples the consistency pass removed, ``used_fraction`` of the
    image's pixels, ``window`` / ``sigma`` of the local normalisation (camera px), ``amplitude``
    the median local dot amplitude (grey levels), ``left_ncc`` the NCC of its relative intensity
    with the merged pattern sampled back at its samples (self-consistency), ``right_ncc`` the
    held-out check (:func:`heldout_right_ncc`, None when not computed), ``seconds`` spent."""

    name: str
    samples: int
    dropped: int
    used_fraction: float
    window: int
    sigma: float
    amplitude: float
    left_ncc: float
    right_ncc: float | None = None
    seconds: float = 0.0


@dataclass(frozen=True, eq=False)
class RecoveredPattern:
    """A projector pattern recovered from captures (:func:`recover_pattern`).

    ``image`` (H_p, W_p) float32 in [0, 1], the pattern without fall-off, 0 where not seen;
    ``seen`` (H_p, W_p) bool; ``fov`` horizontal radians (the image spans 2 tan(fov / 2)
    horizontally in tangent space, square pixels, centred on the projector axis); ``falloff``
    the fitted exponent n of cos^n (``falloff_stderr`` its standard error, ``falloff_fitted``
    False when the start rig's value was kept); ``coverage`` the fraction of pattern pixels
    seen; ``x`` the projector offset used (m); ``captures`` per-capture :class:`CaptureInfo`;
    ``weight`` (H_p, W_p) float32 the bilinear sample count per pattern pixel."""

    image: np.ndarray
    seen: np.ndarray
    fov: float
    falloff: float
    coverage: float
    captures: tuple[CaptureInfo, ...] = ()
    falloff_stderr: float = float("nan")
    falloff_fitted: bool = True
    x: float = 0.0
    weight: np.ndarray | None = field(default=None, repr=False)
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.image.shape)  # type: ignore[return-value]

    @property
    def pixel_tan(self) -> float:
        """Tangent-space size of one pattern pixel, 2 tan(fov / 2) / W_p."""
        return 2.0 * math.tan(self.fov / 2.0) / self.image.shape[1]

    def filled(self, fill: str = "mirror", max_hole: int = 64) -> np.ndarray:
        """The image with unseen pixels filled (see the module docstring): (H_p, W_p) float32,
        computed once per setting (read-only)."""
        key = (fill, int(max_hole))
        if key not in self._cache:
            out = fill_unseen(self.image, self.seen, fill=fill, max_hole=max_hole)
            out.setflags(write=False)
            self._cache[key] = out
        return self._cache[key]

    def sample(self, tu, tv, filled: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """The pattern at tangent-space coordinates ``(tu, tv)`` (bilinear, of :meth:`filled`
        unless ``filled`` is False) and whether it was seen there (nearest pixel): two arrays
        shaped like ``tu``. Outside the pattern: 0, not seen."""
        tu = np.asarray(tu, np.float64)
        tv = np.asarray(tv, np.float64)
        img = self.filled() if filled else self.image
        h, w = img.shape
        t = self.pixel_tan
        val = _bilinear(img.astype(np.float64).ravel(), (h, w), tu.ravel(), tv.ravel(), t).reshape(
            tu.shape
        )
        col = np.floor(tu / t + w / 2)
        row = np.floor(tv / t + h / 2)
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        seen = np.zeros(tu.shape, bool)
        seen[inside] = self.seen[row[inside].astype(np.intp), col[inside].astype(np.intp)]
        return val.astype(np.float32), seen

    def projector(self, base, png_path):
        """``base`` (a :class:`hiss_gen.spec.Projector`, e.g. ``rig.projector``) with this pattern:
        ``pattern`` = ``png_path`` (written by :func:`write_pattern`), ``fov``, ``falloff``; the
        same ``x`` and ``power``."""
        return base.model_copy(
            update={
                "pattern": str(png_path),
                "fov": float(self.fov),
                "falloff": float(np.clip(self.falloff, 0.0, 12.0)),
            }
        )

    def summary(self) -> dict:
        """Plain figures for a report or JSON."""
        return {
            "shape": list(self.shape),
            "fov_deg": math.degrees(self.fov),
            "falloff": self.falloff,
            "falloff_stderr": self.falloff_stderr,
            "falloff_fitted": self.falloff_fitted,
            "coverage": self.coverage,
            "x": self.x,
            "captures": [{k: getattr(c, k) for k in c.__dataclass_fields__} for c in self.captures],
        }


# ---------------------------------------------------------------------------------------------
# small helpers


def pattern_ncc(a, b, mask=None) -> float:
    """Normalised cross-correlation of two equally shaped arrays over ``mask`` (all when None);
    nan when either is constant there."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    if a.shape != b.shape:
        raise ValueError(f"pattern_ncc: shapes differ, {a.shape} vs {b.shape}")
    if mask is not None:
        m = np.asarray(mask, bool)
        a, b = a[m], b[m]
    else:
        a, b = a.ravel(), b.ravel()
    if a.size < 2:
        return float("nan")
    a = a - a.mean()
    b = b - b.mean()
    d = math.sqrt(float((a * a).sum()) * float((b * b).sum()))
    return float((a * b).sum() / d) if d > 0 else float("nan")


def highpass(img: np.ndarray, sigma: float = 4.0) -> np.ndarray:
    """``img`` minus its Gaussian blur (float32): the dots without the shading."""
    import cv2

    x = np.asarray(img, np.float32)
    return x - cv2.GaussianBlur(x, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)


def resample_pattern(
    image: np.ndarray, fov: float, shape: tuple[int, int], to_fov: float
) -> np.ndarray:
    """A pattern ``image`` spread over horizontal ``fov`` resampled onto another pattern grid:
    ``shape`` (H, W) pixels over ``to_fov`` (both centred on the projector axis, square pixels),
    each target pixel the mean of the source over its footprint (box prefilter when the source is
    finer, bilinear otherwise). Outside the source: 0. For comparing a recovered pattern with a
    known one."""
    import cv2

    src = np.asarray(image, np.float32)
    hs, ws = src.shape
    h, w = shape
    ts = 2.0 * math.tan(fov / 2.0) / ws
    td = 2.0 * math.tan(to_fov / 2.0) / w
    k = td / ts  # source pixels per target pixel
    if k > 1.0:
        src = (
            cv2.blur(src, (max(1, int(round(k))),) * 2, borderType=cv2.BORDER_CONSTANT)
            if abs(k - round(k)) < 0.05
            else _box_blur(src, k)
        )
    jj, ii = np.meshgrid(np.arange(w), np.arange(h))
    col = ((jj + 0.5 - w / 2) * td / ts + ws / 2 - 0.5).astype(np.float32)
    row = ((ii + 0.5 - h / 2) * td / ts + hs / 2 - 0.5).astype(np.float32)
    return cv2.remap(src, col, row, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def _box_blur(src: np.ndarray, k: float) -> np.ndarray:
    """A box filter of non-integer width ``k`` (separable, fractional end taps)."""
    import cv2

    n = int(math.floor(k))
    taps = np.ones(n + 2, np.float32)
    frac = (k - n) / 2.0
    taps[0] = taps[-1] = frac
    taps = taps[taps > 0]
    taps /= taps.sum()
    return cv2.sepFilter2D(src, -1, taps, taps, borderType=cv2.BORDER_CONSTANT)


def local_quantiles(img: np.ndarray, qs, sigma: float, step: float = 1.0) -> list[np.ndarray]:
    """Gaussian-weighted local quantiles of ``img`` (H, W): for each q in ``qs`` the level t with
    a fraction 1 - q of the neighbourhood (Gaussian ``sigma``) above it, found on a ladder of
    levels ``step`` apart and interpolated linearly. (H, W) float32 each."""
    import cv2

    x = np.asarray(img, np.float32)
    lo_v, hi_v = float(x.min()), float(x.max())
    levels = np.arange(lo_v, hi_v + step, step, dtype=np.float64)
    targets = [1.0 - float(q) for q in qs]
    out = [np.full(x.shape, lo_v, np.float32) for _ in qs]
    done = [np.zeros(x.shape, bool) for _ in qs]
    prev_f = np.ones(x.shape, np.float32)
    prev_t = levels[0] - step
    for t in levels:
        f = cv2.GaussianBlur((x > t).astype(np.float32), (0, 0), sigma)
        for j, tgt in enumerate(targets):
            cross = ~done[j] & (f <= tgt)
            if cross.any():
                df = prev_f[cross] - f[cross]
                frac = np.where(df > 1e-6, (prev_f[cross] - tgt) / np.maximum(df, 1e-6), 1.0)
                out[j][cross] = prev_t + np.clip(frac, 0.0, 1.0) * (t - prev_t)
                done[j] |= cross
        if all(d.all() for d in done):
            break
        prev_f, prev_t = f, t
    for j in range(len(qs)):
        out[j][~done[j]] = hi_v
    return out


def _odd(x: float) -> int:
    n = int(round(x))
    return n if n % 2 else n + 1


def _masked_gauss(x: np.ndarray, m: np.ndarray, sigma: float) -> np.ndarray:
    import cv2

    mf = m.astype(np.float32)
    num = cv2.GaussianBlur(np.where(m, x, 0).astype(np.float32), (0, 0), sigma)
    den = cv2.GaussianBlur(mf, (0, 0), sigma)
    return num / np.maximum(den, 1e-6)


def _camera_of(capture):
    i = capture.intr
    return float(i.fx), float(i.fy), float(i.cx), float(i.cy), float(i.baseline)


def dot_spacing(ir: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Typical distance between projector dots in an IR image, px: 1 / sqrt(dots per pixel),
    dots counted as 3x3 local maxima (after a 0.7 px blur) standing out of their 5x5 minimum by
    a quarter of the median such contrast."""
    import cv2

    s = cv2.GaussianBlur(np.asarray(ir, np.float32), (0, 0), 0.7)
    c = s - cv2.erode(s, np.ones((5, 5), np.uint8))
    peak = (s >= cv2.dilate(s, np.ones((3, 3), np.uint8))) & (c > 1.0)
    if mask is not None:
        peak &= mask
        area = max(int(mask.sum()), 1)
    else:
        area = peak.size
    if peak.sum() < 10:
        return 4.0
    thr = 0.25 * float(np.median(c[peak]))
    n = int((peak & (c > thr)).sum())
    return float(1.0 / math.sqrt(max(n, 1) / area))


# ---------------------------------------------------------------------------------------------
# per capture


@dataclass
class _Samples:
    """One capture's usable left pixels and what the recovery knows about them."""

    name: str
    shape: tuple[int, int]
    pix: np.ndarray  # flat pixel index of each sample
    img: np.ndarray  # grey level
    tu: np.ndarray  # projector tangent coordinates
    tv: np.ndarray
    r: np.ndarray  # relative pattern intensity (current estimate)
    w: np.ndarray  # splat weight
    k: np.ndarray  # local dot gain (grey per pattern unit)
    keep: np.ndarray  # not dropped by the consistency pass
    # for the fall-off fit (a subset of samples)
    sel: np.ndarray
    log_cos: np.ndarray
    log_geo: np.ndarray  # log of the point-light geometry and the camera's vignetting
    seg: np.ndarray  # surface segment of each fall-off sample
    window: int
    sigma: float
    seconds: float


def _capture_samples(
    cap,
    rig,
    band: int | None,
    window: int | None,
    sigma: float | None,
    min_amplitude: float,
    disc_px: float,
    min_segment: int = 200,
) -> _Samples:
    import cv2

    t0 = time.perf_counter()
    ir = np.asarray(cap.ir_l)
    if ir.ndim == 3:
        ir = ir[..., 0]
    img = ir.astype(np.float32)
    z = np.asarray(cap.depth, np.float32)
    h, w = img.shape
    if z.shape != img.shape:
        raise ConfigError(
            f"capture {cap.name}: depth {z.shape} and left IR {img.shape} differ in size"
        )
    fx, fy, cx, cy, _ = _camera_of(cap)
    xp = float(rig.projector.x)

    valid = np.isfinite(z) & (z > 0)
    if band:
        valid[:, : int(band)] = False
    k3 = np.ones((3, 3), np.uint8)
    k5 = np.ones((5, 5), np.uint8)
    valid_e = cv2.erode(
        valid.astype(np.uint8), k5, borderType=cv2.BORDER_CONSTANT, borderValue=0
    ).astype(bool)
    # discontinuities and smoothing in disparity (px), where a sensor's depth noise is uniform
    fb = fx * float(cap.intr.baseline) if cap.intr.baseline else fx * float(rig.baseline)
    disp = np.where(valid, fb / np.where(valid, z, 1.0), 0.0).astype(np.float32)
    disp_m = cv2.medianBlur(disp, 5)  # sensor speckle: the median of the 5x5 (full windows only)
    # the disparity of a plane is affine in (u, v): second differences over 2 px in four
    # directions are ~0 on any smooth surface and large across an edge
    dd = np.pad(disp_m, 2, mode="edge")
    c0 = dd[2:-2, 2:-2]
    curv = np.zeros_like(disp_m)
    for (a0, a1), (b0, b1) in (
        ((0, 2), (4, 2)),
        ((2, 0), (2, 4)),
        ((0, 0), (4, 4)),
        ((0, 4), (4, 0)),
    ):
        cur = np.abs(dd[a0 : a0 + h, a1 : a1 + w] + dd[b0 : b0 + h, b1 : b1 + w] - 2 * c0)
        curv = np.maximum(curv, cur)
    disc = valid & (curv > disc_px)
    z = np.where(valid_e & (disp_m > 0), fb / np.maximum(disp_m, 1e-6), z).astype(np.float32)

    spacing = dot_spacing(img, valid_e if valid_e.any() else None)
    win = _odd(np.clip(2.0 * spacing + 1.0, 5, 41)) if window is None else _odd(window)
    sig = float(sigma) if sigma is not None else max(2.0, 0.8 * spacing)
    disc = cv2.dilate(disc.astype(np.uint8), k5).astype(bool)
    surf = (valid_e & ~disc).astype(np.uint8)
    nseg, seg_img, seg_stats, _ = cv2.connectedComponentsWithStats(surf, connectivity=4)
    big = np.zeros(nseg, bool)
    big[1:] = seg_stats[1:, cv2.CC_STAT_AREA] >= min_segment
    # saturation: a clipped dot is kept (at a twentieth of the weight: a lower bound where nothing
    # else saw that pattern pixel); a saturated *region* (over a quarter of a 2 x window
    # neighbourhood clipped) is a specular highlight and left out; the fall-off fit uses only
    # windows without a clipped pixel (a clipped maximum flattens the amplitude)
    clipped = ir >= SATURATED
    big_win = _odd(2 * win)
    sat_frac = cv2.blur(clipped.astype(np.float32), (big_win, big_win))
    sat = cv2.dilate((sat_frac > 0.25).astype(np.uint8), k5).astype(bool)
    near_clip = cv2.dilate(clipped.astype(np.uint8), np.ones((win, win), np.uint8)).astype(bool)

    # background and dot amplitude: local quantiles (Gaussian-weighted, sigma) of the image,
    # the middle of the gaps and the upper third of the dot pixels, from the dot coverage that
    # min / max filters first suggest. Quantiles, unlike extremes, are not biased by noise,
    # nor by dots clipped at full scale while fewer than a third of the dot pixels are.
    kw = np.ones((win, win), np.uint8)
    s = cv2.GaussianBlur(img, (0, 0), 0.5)
    lo0 = cv2.GaussianBlur(cv2.erode(s, kw), (0, 0), sig)
    hi0 = cv2.GaussianBlur(cv2.dilate(s, kw), (0, 0), sig)
    mid = valid_e & (hi0 - lo0 >= min_amplitude)
    cover = float(np.mean((s - lo0)[mid] > 0.5 * (hi0 - lo0)[mid])) if mid.any() else 0.1
    cover = float(np.clip(cover, 0.02, 0.5))
    q_lo, q_hi = local_quantiles(s, ((1.0 - cover) / 2.0, 1.0 - cover / 3.0), sig, step=2.0)
    gain = q_hi - q_lo  # the fall-off fit's dot amplitude
    amp = hi0 - lo0  # the normalisation's (smoother: measured 0.01 higher NCC with the pattern)
    lo = lo0
    use = big[seg_img] & ~sat & (amp >= min_amplitude) & (gain > 0)
    use &= ~(cv2.dilate((img <= 0).astype(np.uint8), k3).astype(bool) & (amp < 2 * min_amplitude))

    vv, uu = np.nonzero(use)
    pix = vv * w + uu
    zz = z[vv, uu].astype(np.float64)
    xn = (uu - cx) / fx
    yn = (vv - cy) / fy
    tu = xn - xp / zz
    tv = yn
    iv = img[vv, uu].astype(np.float64)
    a = amp[vv, uu].astype(np.float64)
    r = (iv - lo[vv, uu]) / a
    wgt = a * a / (iv + 4.0) * np.where(clipped[vv, uu], 0.05, 1.0)
    g_s = gain[vv, uu].astype(np.float64)

    # the fall-off fit's geometry: normals from the smoothed depth
    zs = _masked_gauss(z, valid_e & ~disc, 3.0)
    X = (np.arange(w)[None, :] - cx) / fx * zs
    Y = (np.arange(h)[:, None] - cy) / fy * zs
    P = np.stack([X, Y, zs], -1).astype(np.float64)
    du = np.zeros_like(P)
    dv = np.zeros_like(P)
    du[:, 2:-2] = P[:, 4:] - P[:, :-4]
    dv[2:-2] = P[4:] - P[:-4]
    step = max(1, int(len(vv) // 20000))
    sel = np.arange(0, len(vv), step)
    vs, us = vv[sel], uu[sel]
    n = np.cross(du[vs, us], dv[vs, us])
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    n[n[:, 2] > 0] *= -1  # face the camera
    q = P[vs, us]
    to_p = np.stack([xp - q[:, 0], -q[:, 1], -q[:, 2]], -1)
    dist = np.linalg.norm(to_p, axis=-1)
    cos_inc = np.einsum("ij,ij->i", n, to_p) / np.maximum(dist, 1e-12)
    cos_t = 1.0 / np.sqrt(1.0 + tu[sel] ** 2 + tv[sel] ** 2)
    zq = zz[sel]
    vig_pow = float(getattr(rig.ir_model, "vignetting", 0.0) or 0.0)
    log_vig = -0.5 * vig_pow * np.log1p(xn[sel] ** 2 + yn[sel] ** 2)
    ok = (cos_inc > 0.25) & ~near_clip[vs, us]
    log_geo = np.log(np.maximum(cos_inc, 1e-6)) - np.log(zq * zq * cos_t) + log_vig
    seg = seg_img
    sel = sel[ok]
    return _Samples(
        name=cap.name,
        shape=(h, w),
        pix=pix,
        img=iv,
        tu=tu,
        tv=tv,
        r=r,
        w=wgt,
        k=g_s,
        keep=np.ones(len(r), bool),
        sel=sel,
        log_cos=np.log(cos_t[ok]),
        log_geo=log_geo[ok],
        seg=seg[vs[ok], us[ok]].astype(np.int64),
        window=win,
        sigma=sig,
        seconds=time.perf_counter() - t0,
    )


# ---------------------------------------------------------------------------------------------
# fall-off


def fit_falloff(
    x: np.ndarray, y: np.ndarray, groups: np.ndarray, min_group: int = 200, iterations: int = 10
) -> tuple[float, float, float]:
    """Robust slope of ``y`` on ``x`` with one intercept per group: Tukey-biweight IRLS on the
    group-demeaned data. Returns (slope, standard error, spread of x used); nan when no group has
    ``min_group`` samples."""
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    g = np.asarray(groups)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y, g = x[ok], y[ok], g[ok]
    if x.size == 0:
        return float("nan"), float("nan"), 0.0
    _, gi, counts = np.unique(g, return_inverse=True, return_counts=True)
    keep = counts[gi] >= min_group
    x, y, gi = x[keep], y[keep], gi[keep]
    if x.size < min_group:
        return float("nan"), float("nan"), 0.0
    _, gi = np.unique(gi, return_inverse=True)
    ng = gi.max() + 1
    wts = np.ones_like(x)
    slope, se = 0.0, float("nan")
    xc = x
    for _ in range(iterations):
        sw = np.bincount(gi, wts, ng)
        mx = np.bincount(gi, wts * x, ng) / np.maximum(sw, 1e-12)
        my = np.bincount(gi, wts * y, ng) / np.maximum(sw, 1e-12)
        xc = x - mx[gi]
        yc = y - my[gi]
        sxx = float((wts * xc * xc).sum())
        if sxx <= 1e-12:
            return float("nan"), float("nan"), 0.0
        slope = float((wts * xc * yc).sum()) / sxx
        res = yc - slope * xc
        mad = float(np.median(np.abs(res[wts > 0]))) if (wts > 0).any() else 0.0
        c = 4.685 * max(1.4826 * mad, 1e-6)
        u = res / c
        wts = np.where(np.abs(u) < 1, (1 - u * u) ** 2, 0.0)
        dof = max(float((wts > 0).sum()) - ng - 1, 1.0)
        s2 = float((wts * res * res).sum()) / dof
        se = math.sqrt(s2 / max(float((wts * xc * xc).sum()), 1e-12))
    spread = float(np.sqrt(np.average(xc * xc, weights=np.maximum(wts, 1e-12))))
    return slope, se, spread


# ---------------------------------------------------------------------------------------------
# splatting


def _splat(s: _Samples, keep: np.ndarray | None, t: float, shape: tuple[int, int]):
    """Bilinear splat of one capture's samples: (sum of w r, sum of w, sample count) flat."""
    hp, wp = shape
    keep = (s.w > 0) if keep is None else (keep & (s.w > 0))
    tu, tv, r, w = s.tu[keep], s.tv[keep], s.r[keep], s.w[keep]
    col = tu / t + wp / 2 - 0.5
    row = tv / t + hp / 2 - 0.5
    c0 = np.floor(col)
    r0 = np.floor(row)
    fc = col - c0
    fr = row - r0
    c0 = c0.astype(np.int64)
    r0 = r0.astype(np.int64)
    n = hp * wp
    S = np.zeros(n)
    W = np.zeros(n)
    N = np.zeros(n)
    for dr, dc, bw in (
        (0, 0, (1 - fr) * (1 - fc)),
        (0, 1, (1 - fr) * fc),
        (1, 0, fr * (1 - fc)),
        (1, 1, fr * fc),
    ):
        rr, cc = r0 + dr, c0 + dc
        inside = (rr >= 0) & (rr < hp) & (cc >= 0) & (cc < wp) & (bw > 0)
        idx = rr[inside] * wp + cc[inside]
        b = bw[inside]
        S += np.bincount(idx, b * w[inside] * r[inside], n)
        W += np.bincount(idx, b * w[inside], n)
        N += np.bincount(idx, b, n)
    return S, W, N


def _bilinear(flat: np.ndarray, shape, tu, tv, t):
    """Bilinear lookup of a flat (H_p * W_p) pattern-plane array at tangent coordinates (0
    outside)."""
    hp, wp = shape
    col = np.asarray(tu, np.float64) / t + wp / 2 - 0.5
    row = np.asarray(tv, np.float64) / t + hp / 2 - 0.5
    c0 = np.floor(col)
    r0 = np.floor(row)
    fc = col - c0
    fr = row - r0
    c0 = c0.astype(np.int64)
    r0 = r0.astype(np.int64)
    out = np.zeros(col.shape)
    for dr, dc, bw in (
        (0, 0, (1 - fr) * (1 - fc)),
        (0, 1, (1 - fr) * fc),
        (1, 0, fr * (1 - fc)),
        (1, 1, fr * fc),
    ):
        rr, cc = r0 + dr, c0 + dc
        inside = (rr >= 0) & (rr < hp) & (cc >= 0) & (cc < wp)
        out[inside] += bw[inside] * flat[rr[inside] * wp + cc[inside]]
    return out


def _local_ncc(s: _Samples, a: np.ndarray, b: np.ndarray, m: np.ndarray, k: int = 9) -> np.ndarray:
    """Local NCC over k x k camera pixels of two per-sample signals, at each sample (nan where
    fewer than a third of the window has both)."""
    import cv2

    h, w = s.shape

    def img(v):
        out = np.zeros(h * w, np.float32)
        out[s.pix[m]] = v[m]
        return out.reshape(h, w)

    def box(x):
        return cv2.boxFilter(x, -1, (k, k), normalize=False, borderType=cv2.BORDER_CONSTANT)

    M = img(np.ones_like(a))
    A, B = img(a), img(b)
    n = box(M)
    sa, sb = box(A), box(B)
    saa, sbb, sab = box(A * A), box(B * B), box(A * B)
    nn = np.maximum(n, 1)
    cov = sab - sa * sb / nn
    va = saa - sa * sa / nn
    vb = sbb - sb * sb / nn
    ncc = cov / np.sqrt(np.maximum(va * vb, 1e-12))
    ncc[n < k * k / 3] = np.nan
    return ncc.ravel()[s.pix]


# ---------------------------------------------------------------------------------------------
# the recovery


def recover_pattern(
    captures,
    rig,
    *,
    fov: float | None = None,
    shape: tuple[int, int] | None = None,
    exclude_left_band: int | None = None,
    margin: float = 0.05,
    window: int | None = None,
    sigma: float | None = None,
    min_amplitude: float = 3.0,
    min_samples: float = 0.5,
    disc_px: float = 1.0,
    fit: bool = True,
    consistency_ncc: float = 0.3,
    floor: float = 1.0,
    check_right: bool = True,
) -> RecoveredPattern:
    """The projector pattern that lit ``captures`` (a list of :class:`hiss_gen.format.capture.Capture`),
    from their left IR images and sensor depth, for ``rig`` (a :class:`hiss_gen.spec.StereoRig`:
    its projector's ``x`` offset, its start ``falloff``, its camera's ``vignetting``; the camera
    intrinsics are each capture's own). See the module docstring for the method and its
    assumptions.

    ``fov``: the pattern's horizontal field of view (radians), or None to cover what the
    captures saw plus ``margin`` per side. ``shape``: (H_p, W_p) of the result (e.g. the start
    rig's pattern's), or None for one pattern pixel per camera pixel. ``exclude_left_band``:
    columns of every left image to ignore. ``window``/``sigma``: the local normalisation's
    minimum/maximum window and Gaussian (camera px; None: from the dot spacing).
    ``min_amplitude``: local dot amplitude (grey) below which a pixel is not used.
    ``min_samples``: bilinear samples a pattern pixel needs to be ``seen``. ``disc_px``: the
    second difference of the disparity over 2 px (px) that marks a depth discontinuity.
    ``fit``: fit the fall-off (else keep the rig's). ``consistency_ncc``: the consistency pass's
    threshold (0 disables it). ``floor``: gap noise (in its robust sigmas) mapped to 0.
    ``check_right``: compute each capture's held-out right-image NCC
    (:func:`heldout_right_ncc`) into ``captures``.

    Raises ConfigError when no capture is given or fewer than 100 left pixels are usable."""
    captures = list(captures)
    if not captures:
        raise ConfigError("recover_pattern: no capture given")
    samples = [
        _capture_samples(c, rig, exclude_left_band, window, sigma, min_amplitude, disc_px)
        for c in captures
    ]
    total = sum(len(s.r) for s in samples)
    if total < 100:
        raise ConfigError(
            f"recover_pattern: only {total} usable left-image pixels in {len(captures)} "
            "capture(s) (no depth, all dark or saturated?)"
        )

    # ---- grid: native pixel = 1 / fx of the finest capture
    fx_ref = max(float(c.intr.fx) for c in captures)
    t_nat = 1.0 / fx_ref
    umax = max(float(np.max(np.abs(s.tu))) for s in samples if len(s.tu))
    vmax = max(float(np.max(np.abs(s.tv))) for s in samples if len(s.tv))
    if fov is None:
        half = umax * (1.0 + margin) + 2 * t_nat
        fov_ = 2.0 * math.atan(half)
    else:
        fov_ = float(fov)
        if not 0 < fov_ < math.pi:
            raise ConfigError(f"recover_pattern: fov must be in (0, pi) radians, got {fov}")
        half = math.tan(fov_ / 2.0)
    wp = max(8, int(math.ceil(2.0 * half / t_nat)))
    t = 2.0 * half / wp
    if shape is not None:
        ho, wo = (int(v) for v in shape)
        v_half = ho * (2.0 * half / wo) / 2.0
    else:
        v_half = vmax * (1.0 + margin) + 2 * t
    hp = max(8, int(math.ceil(2.0 * v_half / t)))
    if shape is not None:  # the native grid covers the requested one (resampled at the end)
        hp = max(8, int(math.ceil(2.0 * v_half / t)) + 2)
    grid = (hp, wp)

    def merge():
        parts = [_splat(s, s.keep, t, grid) for s in samples]
        return parts, sum(p[0] for p in parts), sum(p[1] for p in parts), sum(p[2] for p in parts)

    # ---- first splat, then the consistency pass
    parts, S, W, N = merge()
    dropped = [0] * len(samples)
    if consistency_ncc > 0 and len(samples) > 1:
        for i, s in enumerate(samples):
            So, Wo, No = S - parts[i][0], W - parts[i][1], N - parts[i][2]
            other = np.where(Wo > 1e-9, So / np.maximum(Wo, 1e-9), 0.0)
            covered = _bilinear((No >= min_samples).astype(np.float64), grid, s.tu, s.tv, t) > 0.99
            pred = _bilinear(other, grid, s.tu, s.tv, t)
            ncc = _local_ncc(s, s.r, pred, covered)
            bad = covered & np.isfinite(ncc) & (ncc < consistency_ncc)
            s.keep &= ~bad
            dropped[i] = int(bad.sum())
        if any(dropped):
            parts, S, W, N = merge()
    seen = (N >= min_samples) & (W > 0)
    val = np.where(seen, S / np.maximum(W, 1e-12), 0.0)
    if seen.any():
        val, _, _ = _levels(val, seen, floor)
    image = np.where(seen, val, 0.0).reshape(grid).astype(np.float32)
    seen = seen.reshape(grid)
    count = N.reshape(grid).astype(np.float32)

    # ---- fall-off: log gain - log geometry against log cos(theta), one intercept per segment
    start = float(rig.projector.falloff)
    n_fit, n_se, fitted = start, float("nan"), False
    if fit:
        xs, ys, gs, bs = [], [], [], []
        for i, s in enumerate(samples):
            kk = s.k[s.sel]
            ok = (kk > 0) & s.keep[s.sel]
            xs.append(s.log_cos[ok])
            ys.append(np.log(kk[ok]) - s.log_geo[ok])
            gs.append(s.seg[ok] + (i << 32))
            rows, cols = np.divmod(s.pix[s.sel][ok], s.shape[1])
            bs.append(i * 9 + (rows * 3 // s.shape[0]) * 3 + cols * 3 // s.shape[1])
        x, y, g, b = (np.concatenate(v) for v in (xs, ys, gs, bs))
        slope, se, spread = fit_falloff(x, y, g)
        if np.isfinite(slope) and spread >= 0.01:
            # the error that counts is spatially correlated (shading, albedo, clipping): a
            # jackknife over 3x3 image tiles of every capture, not the per-sample figure
            sub = np.arange(0, len(x), max(1, len(x) // 30000))
            xj, yj, gj, bj = x[sub], y[sub], g[sub], b[sub]
            blocks = np.unique(bj)
            if len(blocks) >= 4:
                jk = np.array(
                    [
                        fit_falloff(xj[bj != k], yj[bj != k], gj[bj != k], iterations=6)[0]
                        for k in blocks
                    ]
                )
                jk = jk[np.isfinite(jk)]
                if len(jk) >= 4:
                    se = max(
                        se, float(np.sqrt((len(jk) - 1) / len(jk) * np.sum((jk - jk.mean()) ** 2)))
                    )
            n_fit, n_se, fitted = float(np.clip(slope, 0.0, 12.0)), float(se), True

    # ---- per-capture figures (on the native grid, before any resampling)
    rec = RecoveredPattern(
        image=image,
        seen=seen,
        fov=fov_,
        falloff=n_fit,
        coverage=float(seen.mean()),
        falloff_stderr=n_se,
        falloff_fitted=fitted,
        x=float(rig.projector.x),
        weight=count,
    )
    infos = []
    flat = image.ravel().astype(np.float64)
    for i, (s, cap) in enumerate(zip(samples, captures)):
        k = s.keep & (s.w > 0)
        back = _bilinear(flat, grid, s.tu[k], s.tv[k], t)
        lncc = pattern_ncc(s.r[k], back) if k.sum() > 1 else float("nan")
        rn = None
        if check_right:
            try:
                rn = heldout_right_ncc(rec, cap, rig, exclude_left_band=exclude_left_band)
            except ValueError:
                rn = None
        h, w = s.shape
        infos.append(
            CaptureInfo(
                name=s.name,
                samples=int(k.sum()),
                dropped=dropped[i],
                used_fraction=float(k.sum()) / (h * w),
                window=s.window,
                sigma=s.sigma,
                amplitude=float(np.median(s.k[k])) if k.any() else 0.0,
                left_ncc=lncc,
                right_ncc=rn,
                seconds=s.seconds,
            )
        )
    rec = RecoveredPattern(
        image=image,
        seen=seen,
        fov=fov_,
        falloff=n_fit,
        coverage=float(seen.mean()),
        captures=tuple(infos),
        falloff_stderr=n_se,
        falloff_fitted=fitted,
        x=float(rig.projector.x),
        weight=count,
    )
    if shape is not None and tuple(shape) != grid:
        rec = _resampled(rec, (int(shape[0]), int(shape[1])))
    return rec


def _levels(val: np.ndarray, seen: np.ndarray, floor: float) -> tuple[np.ndarray, float, float]:
    """Merged relative intensities -> [0, 1]: the gap level (the mode of the darkest 40 % of the
    seen values: the dark between the dots) to 0, less ``floor`` times the gap noise
    (robust spread of the values below the mode), and the 99.5th percentile to 1, clipped.
    Returns (image, gap level, gap noise) in the merged units."""
    v = val[seen]
    lo, top, hi = np.percentile(v, [0.5, 40.0, 99.5])
    # the mode among the darker 40 % (the gaps, also where dots cover more than half the pattern)
    hist, edges = np.histogram(v, bins=100, range=(lo, max(top, lo + 1e-9)))
    hist = np.convolve(hist, np.ones(5) / 5, mode="same")
    mode = float(0.5 * (edges[np.argmax(hist)] + edges[np.argmax(hist) + 1]))
    below = v[v < mode]
    noise = float(1.4826 * np.median(mode - below)) if below.size > 10 else 0.0
    zero = mode + floor * noise
    out = np.clip((val - zero) / max(hi - zero, 1e-9), 0.0, 1.0)
    return out, mode, noise


def _resampled(rec: RecoveredPattern, shape: tuple[int, int]) -> RecoveredPattern:
    """``rec`` on another grid over the same field of view (both centred on the projector axis):
    :func:`resample_pattern` for the image and the sample count, nearest for ``seen``."""
    import cv2

    h, w = shape
    hs, ws = rec.image.shape
    img = resample_pattern(rec.image, rec.fov, shape, rec.fov)
    t_in, t_out = rec.pixel_tan, 2.0 * math.tan(rec.fov / 2.0) / w
    jj, ii = np.meshgrid(np.arange(w), np.arange(h))
    col = np.round((jj + 0.5 - w / 2) * t_out / t_in + ws / 2 - 0.5).astype(np.float32)
    row = np.round((ii + 0.5 - h / 2) * t_out / t_in + hs / 2 - 0.5).astype(np.float32)
    seen = cv2.remap(
        rec.seen.astype(np.uint8),
        col,
        row,
        cv2.INTER_NEAREST,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0,
    ).astype(bool)
    wt = None
    if rec.weight is not None:
        wt = resample_pattern(rec.weight, rec.fov, shape, rec.fov) * (t_out / t_in) ** 2
    return RecoveredPattern(
        image=np.where(seen, np.clip(img, 0, 1), 0).astype(np.float32),
        seen=seen,
        fov=rec.fov,
        falloff=rec.falloff,
        coverage=float(seen.mean()),
        captures=rec.captures,
        falloff_stderr=rec.falloff_stderr,
        falloff_fitted=rec.falloff_fitted,
        x=rec.x,
        weight=wt,
    )


# ---------------------------------------------------------------------------------------------
# held-out check


def right_depth(depth: np.ndarray, fxb: float) -> np.ndarray:
    """The left camera's depth (H, W) forward-warped into the right camera (a rectified pair,
    right at +baseline: left (u, v) is right (u - fx b / z, v)), nearest surface wins; each left
    pixel fills the two right columns around its target so that stretched surfaces have no
    cracks. 0 = no depth."""
    z = np.asarray(depth, np.float64)
    h, w = z.shape
    vv, uu = np.nonzero(np.isfinite(z) & (z > 0))
    zz = z[vv, uu]
    ur = uu - fxb / zz
    out = np.full(h * w, np.inf)
    for c in (np.floor(ur), np.ceil(ur)):
        ci = c.astype(np.int64)
        ok = (ci >= 0) & (ci < w)
        np.minimum.at(out, vv[ok] * w + ci[ok], zz[ok])
    out[~np.isfinite(out)] = 0.0
    return out.reshape(h, w).astype(np.float32)


def predict_right(rec: RecoveredPattern, capture, rig=None) -> tuple[np.ndarray, np.ndarray]:
    """The recovered pattern as the capture's RIGHT camera sees it through the sensor's depth:
    (H, W) float32 pattern value (without shading) and a bool mask of where it is known (depth
    warped to the right camera, pattern seen there). ``rig`` is unused but for the projector
    offset when ``rec.x`` should be overridden."""
    fx, fy, cx, cy, b = _camera_of(capture)
    xp = float(rig.projector.x) if rig is not None else rec.x
    zr = right_depth(capture.depth, fx * b)
    h, w = zr.shape
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    ok = zr > 0
    zsafe = np.where(ok, zr, 1.0)
    tu = (uu - cx) / fx + (b - xp) / zsafe
    tv = (vv - cy) / fy
    val, seen = rec.sample(tu, tv)
    return val, ok & seen


def heldout_right_ncc(
    rec: RecoveredPattern,
    capture,
    rig=None,
    *,
    exclude_left_band: int | None = None,
    sigma: float = 4.0,
) -> float:
    """The held-out check: NCC of the high-passed (:func:`highpass`, sigma 4) capture's right IR
    image and the high-passed recovered pattern seen by the right camera
    (:func:`predict_right`), on pixels with depth, the pattern seen, not saturated, and right of
    ``exclude_left_band``. Raises ValueError when too few pixels are comparable."""
    import cv2

    pred, m = predict_right(rec, capture, rig)
    ir = np.asarray(capture.ir_r)
    if ir.ndim == 3:
        ir = ir[..., 0]
    m = m & (ir < SATURATED)
    if exclude_left_band:
        m[:, : int(exclude_left_band)] = False
    m = cv2.erode(m.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    if m.sum() < 100:
        raise ValueError(
            f"capture {capture.name}: too few pixels for the right-image check ({int(m.sum())})"
        )
    return pattern_ncc(highpass(ir, sigma), highpass(pred, sigma), m)


# ---------------------------------------------------------------------------------------------
# filling and writing


def _largest_rectangle(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """(row0, col0, height, width) of the largest all-True axis-aligned rectangle of ``mask``
    (histogram-stack method), None when mask has no True."""
    h, w = mask.shape
    heights = np.zeros(w, np.int64)
    best, best_rect = 0, None
    for i in range(h):
        heights = np.where(mask[i], heights + 1, 0)
        stack: list[int] = []
        hl = heights.tolist() + [0]
        for j, hj in enumerate(hl):
            while stack and hl[stack[-1]] >= hj:
                k = stack.pop()
                left = stack[-1] + 1 if stack else 0
                area = hl[k] * (j - left)
                if area > best:
                    best, best_rect = area, (i - hl[k] + 1, left, hl[k], j - left)
            stack.append(j)
    return best_rect


def fill_unseen(
    image: np.ndarray, seen: np.ndarray, fill: str = "mirror", max_hole: int = 64
) -> np.ndarray:
    """``image`` with unseen pixels filled: holes of up to ``max_hole`` pixels by
    ``cv2.inpaint`` (Telea); the rest by ``fill``: ``mirror`` (mirrored copies of the largest
    fully seen rectangle, anchored where it lies), ``mean`` (the seen mean) or ``zero``."""
    import cv2

    if fill not in ("mirror", "mean", "zero"):
        raise ConfigError(f"fill must be 'mirror', 'mean' or 'zero', got {fill!r}")
    img = np.asarray(image, np.float32).copy()
    seen = np.asarray(seen, bool)
    if seen.all():
        return img
    if not seen.any():
        return np.zeros_like(img)
    holes = (~seen).astype(np.uint8)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(holes, connectivity=8)
    small = np.zeros(n, bool)
    small[1:] = stats[1:, cv2.CC_STAT_AREA] <= max_hole
    small_mask = small[lab] & (holes > 0)
    big_mask = (holes > 0) & ~small_mask
    if small_mask.any():
        src = np.where(seen, img, 0).astype(np.float32)
        painted = cv2.inpaint(src, (small_mask | big_mask).astype(np.uint8), 3, cv2.INPAINT_TELEA)
        img[small_mask] = painted[small_mask]
    if big_mask.any():
        if fill == "zero":
            img[big_mask] = 0.0
        elif fill == "mean":
            img[big_mask] = float(img[seen].mean())
        else:
            f = 4
            good = ~big_mask
            hs, ws = good.shape[0] // f, good.shape[1] // f
            blocks = good[: hs * f, : ws * f].reshape(hs, f, ws, f).all(axis=(1, 3))
            rect = _largest_rectangle(blocks) if blocks.any() else None
            if rect is None or rect[2] < 2 or rect[3] < 2:
                img[big_mask] = float(img[seen].mean())
            else:
                r0, c0, rh, rw = (v * f for v in rect)
                ii, jj = np.nonzero(big_mask)
                img[ii, jj] = img[r0 + _reflect(ii - r0, rh), c0 + _reflect(jj - c0, rw)]
    return np.clip(img, 0.0, 1.0)


def _reflect(k: np.ndarray, n: int) -> np.ndarray:
    """Indices mirrored into [0, n): 0..n-1, n-1..0, 0..n-1, ... (numpy 'symmetric')."""
    m = np.mod(k, 2 * n)
    return np.where(m < n, m, 2 * n - 1 - m)


def write_pattern(rec: RecoveredPattern, path, *, fill: str = "mirror", max_hole: int = 64) -> Path:
    """Write the recovered pattern (unseen pixels filled, :meth:`RecoveredPattern.filled`) as an
    8-bit grey PNG, atomically; returns the path."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ConfigError(f"{path}: a projector pattern is a .png file")
    img = rec.filled(fill=fill, max_hole=max_hole)
    write_png(path, np.round(np.clip(img, 0, 1) * 255.0).astype(np.uint8))
    return path
