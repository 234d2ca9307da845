"""Film post-processing shared by every backend: exposure and sRGB encoding, ground-truth normals
in the camera frame, the ground-truth rgb, and the IR sensor model (noise + 8 bits). Pure numpy.

Units: linear radiance in, uint8 images out; normals unit (OpenCV camera axes).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from hiss_gen.render.settings import RenderSettings
from hiss_gen.sensor import add_ir_noise, to_uint8
from hiss_gen.spec import IRModel

LUMA = np.array([0.2126, 0.7152, 0.0722])
_LIGHTING_STREAM = 0x11647


def srgb_encode(x: np.ndarray) -> np.ndarray:
    """Linear [0, 1] -> sRGB-encoded [0, 1] (IEC 61966-2-1), float64."""
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def auto_exposure(rgb: np.ndarray, key: float, mask: np.ndarray | None = None) -> float:
    """Exposure mapping the log-average luminance of ``rgb`` (H, W, 3) linear to ``key``."""
    lum = np.asarray(rgb, dtype=np.float64) @ LUMA
    if mask is not None and mask.any():
        lum = lum[mask]
    log_avg = float(np.exp(np.mean(np.log(1e-4 + np.maximum(lum, 0.0)))))
    return key / max(log_avg, 1e-6)


def to_srgb8(rgb: np.ndarray, exposure: float) -> np.ndarray:
    """Linear RGB x exposure -> (H, W, 3) uint8 sRGB."""
    return np.round(srgb_encode(np.asarray(rgb, dtype=np.float64) * exposure) * 255.0).astype(
        np.uint8
    )


def lighting_rng(settings: RenderSettings, rng: np.random.Generator) -> np.random.Generator:
    """The generator lighting is drawn from: ``settings.seed``'s own stream when set, else ``rng``
    (so separate render calls for the passes of one frame, on any backend, share the lighting)."""
    if settings.seed is None:
        return rng
    return np.random.default_rng(np.random.SeedSequence([settings.seed, _LIGHTING_STREAM]))


def render_seed(rng: np.random.Generator) -> int:
    """A renderer seed in [0, 2**31 - 1) drawn from ``rng``."""
    return int(rng.integers(0, 2**31 - 1))


def pixel_rays(k) -> np.ndarray:
    """(H, W, 3) float64 OpenCV camera-frame ray directions with z = 1 through the pixel centres
    of intrinsics ``k`` (so a hit at parameter t has planar depth t)."""
    u, v = np.meshgrid(np.arange(k.width, dtype=np.float64), np.arange(k.height, dtype=np.float64))
    return np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1)


def camera_normals(
    n_world: np.ndarray, view_dirs: np.ndarray, r_cv: np.ndarray, valid: np.ndarray
) -> np.ndarray:
    """World normals (H, W, 3) -> (H, W, 3) float32 unit normals in the camera frame (OpenCV axes),
    flipped to face the camera, 0 where not ``valid``.

    ``view_dirs``: (H, W, 3) camera-frame vectors from the camera to the surface (any length);
    ``r_cv``: (3, 3) camera->world rotation."""
    n_cam = np.asarray(n_world, dtype=np.float64) @ r_cv
    n_cam[np.sum(n_cam * view_dirs, axis=-1) > 0] *= -1.0
    n_cam /= np.maximum(np.linalg.norm(n_cam, axis=-1, keepdims=True), 1e-12)
    return np.where(valid[..., None], n_cam, 0.0).astype(np.float32)


def gt_rgb(
    direct: np.ndarray, albedo: np.ndarray, valid: np.ndarray, settings: RenderSettings
) -> np.ndarray:
    """The ground-truth rgb (H, W, 3) uint8: direct diffuse shading (H, W, 3) linear plus an
    ambient term ``gt_ambient x mean brightness`` on the albedo (H, W, 3), auto-exposed on the
    ``valid`` pixels unless ``settings.color_exposure`` is set."""
    mean_lum = float((direct @ LUMA)[valid].mean()) if valid.any() else 0.0
    mean_alb = float((albedo @ LUMA)[valid].mean()) if valid.any() else 1.0
    rgb_lin = direct + settings.gt_ambient * mean_lum / max(mean_alb, 1e-3) * albedo
    exposure = settings.color_exposure or auto_exposure(rgb_lin, settings.color_key, valid)
    return to_srgb8(rgb_lin, exposure)


def smooth_room_light(
    room: np.ndarray, albedo: np.ndarray, sigma_at_640: float = 3.0
) -> np.ndarray:
    """The room light's IR component ``room`` (H, W) without its Monte Carlo noise: its
    irradiance (``room / albedo``, ``albedo`` (H, W) the first hit's, in [0, 1]) smoothed by a
    Gaussian of ``sigma_at_640`` px at 640 px width (scaled with ``W``), times the albedo again.
    Room light is smooth at the pixel scale; its texture is the albedo's, which stays sharp; only
    shading edges (a shadow's, a crease's) soften over a few pixels. Where the albedo is below
    0.02 (black, or the ray missed) the pixel keeps its value. Returns (H, W) float64. Against
    OIDN and no smoothing: bench/RESULTS.md, "Where the IR noise came from"."""
    import cv2

    room = np.asarray(room, np.float64)
    a = np.asarray(albedo, np.float64)
    ok = a >= 0.02
    sigma = sigma_at_640 * room.shape[1] / 640.0
    # normalised convolution: only pixels with an albedo enter the average
    irr = np.where(ok, room / np.where(ok, a, 1.0), 0.0).astype(np.float32)
    num = cv2.GaussianBlur(irr, (0, 0), sigma)
    den = cv2.GaussianBlur(ok.astype(np.float32), (0, 0), sigma)
    smooth = num / np.maximum(den, 1e-6)
    return np.where(ok, a * smooth, room)


def mix_ir(
    dots: dict[str, np.ndarray],
    room: dict[str, np.ndarray],
    ratio: float | None,
    roi: tuple[float, float] = (0.2, 0.8),
) -> dict[str, np.ndarray]:
    """The linear IR pair from its two light components, ``dots`` (projector only) and ``room``
    (room light and daylight only), each ``{"ir_l", "ir_r"}`` (H, W) float32 at the nominal
    exposure: ``dots + s * room`` with one ``s`` for both cameras, chosen so that the room light's
    mean over the left image's central ``roi`` (rows and columns lo..hi as fractions) is
    ``ratio`` x the projector's there. This is what makes the rig's ``ambient`` mean the same in
    any room: the contrast of the dots depends on it, not on the lamps. ``ratio`` None, or a
    region the projector or the room does not light, keeps the components as rendered."""
    s = 1.0
    if ratio is not None:
        h, w = dots["ir_l"].shape[:2]
        rs = slice(int(round(h * roi[0])), max(int(round(h * roi[1])), int(round(h * roi[0])) + 1))
        cs = slice(int(round(w * roi[0])), max(int(round(w * roi[1])), int(round(w * roi[0])) + 1))
        md = float(np.mean(dots["ir_l"][rs, cs], dtype=np.float64))
        mr = float(np.mean(room["ir_l"][rs, cs], dtype=np.float64))
        if md > 1e-12 and mr > 1e-12 and np.isfinite(md) and np.isfinite(mr):
            s = float(ratio) * md / mr
    return {k: (dots[k] + np.float32(s) * room[k]).astype(np.float32) for k in ("ir_l", "ir_r")}


def ir_sensor(
    lin: dict[str, np.ndarray],
    settings: RenderSettings,
    rng: np.random.Generator,
    model=None,
    intrinsics=None,
    nominal_exposure: float | None = None,
) -> dict[str, np.ndarray]:
    """Linear IR images (``ir_l``, ``ir_r`` (H, W) float, 1 = full scale at the nominal exposure)
    -> uint8 sensor images through the IR imager ``model`` (an :class:`hiss_gen.spec.IRModel`;
    default: the settings' overrides on the default model): lens vignetting (needs the IR
    ``intrinsics``), the exposure (auto: metered on the left image and shared by both cameras,
    see :func:`auto_exposure_state`), the lens PSF (Gaussian ``blur_sigma`` px), shot + read
    noise drawn from ``rng`` when ``settings.ir_noise`` (amplified by the gain), the black level,
    8 bits. ``nominal_exposure``: the nominal exposure in the model's ``exposure_range`` units
    (:func:`nominal_exposure`); None meters without limits. Pure numpy plus OpenCV's blur; the
    same on every backend."""

    if model is None:
        model = IRModel()
    upd = {
        k: v
        for k, v in (
            ("full_scale_e", settings.ir_full_scale_e),
            ("read_noise_e", settings.ir_read_noise_e),
        )
        if v is not None
    }
    model = model.model_copy(update=upd) if upd else model
    vig = vignetting_map(intrinsics, model.vignetting) if intrinsics is not None else None
    lin = {k: (lin[k] * vig if vig is not None else lin[k]) for k in ("ir_l", "ir_r")}
    state = auto_exposure_state(lin["ir_l"], model, nominal_exposure)
    return {
        key: ir_image(lin[key], model, rng if settings.ir_noise else None, state=state)
        for key in ("ir_l", "ir_r")
    }


class ExposureState(tuple):
    """(scale, gain): the factor the camera applies to the nominal-exposure linear image (exposure
    x gain) and the analog gain part of it (noise grows with it)."""

    __slots__ = ()

    def __new__(cls, scale: float, gain: float):
        return super().__new__(cls, (float(scale), float(gain)))

    @property
    def scale(self) -> float:
        return self[0]

    @property
    def gain(self) -> float:
        return self[1]


def nominal_exposure(ir_exposure: float, projector_power: float) -> float:
    """A renderer's IR exposure (image value per unit radiance, ``FrameLighting.ir_exposure``) in
    :attr:`IRModel.exposure_range` units: the image value of a full-intensity dot of a projector
    of ``projector_power`` (the nominal power) on an albedo-0.5 surface 1 m away
    (radiance 0.5 * P / 1 m^2)."""
    return float(ir_exposure) * 0.5 * float(projector_power)


def auto_exposure_state(lin_left: np.ndarray, model, nominal: float | None = None) -> ExposureState:
    """The exposure the camera picks for a frame whose left linear image (H, W) at the nominal
    exposure is ``lin_left``. Manual: (1, 1). Auto: the scale that brings the mean over
    ``model.ae_roi`` to ``model.ae_setpoint``, lowered where more than ``model.ae_max_saturated`` of
    the image would clip; with ``nominal`` (the nominal exposure in
    ``exposure_range`` units) the exposure is clipped to ``model.exposure_range`` and the rest
    is made up by gain within ``model.gain_range`` (a frame too dark for both stays dark, one
    too bright for the shortest exposure stays bright)."""
    if model.exposure != "auto":
        return ExposureState(1.0, 1.0)
    h, w = lin_left.shape[:2]
    lo, hi = model.ae_roi
    roi = lin_left[
        int(round(h * lo)) : max(int(round(h * hi)), int(round(h * lo)) + 1),
        int(round(w * lo)) : max(int(round(w * hi)), int(round(w * lo)) + 1),
    ]
    m = float(np.mean(roi, dtype=np.float64)) if roi.size else 0.0
    if not np.isfinite(m) or m <= 1e-12:  # nothing lit: the camera opens up fully
        need = float("inf")
    else:
        need = model.ae_setpoint / m
    if model.ae_max_saturated < 1:  # highlight guard: at most that share of the image clips
        q = float(np.quantile(lin_left, 1.0 - model.ae_max_saturated))
        if np.isfinite(q) and q > 1e-12:
            need = min(need, 1.0 / q)
    if nominal is None or not np.isfinite(nominal) or nominal <= 0:
        return ExposureState(need if np.isfinite(need) else 1.0, 1.0)
    x_need = need * nominal
    e_lo, e_hi = model.exposure_range
    g_lo, g_hi = model.gain_range
    x = float(np.clip(x_need, e_lo, e_hi))
    gain = float(np.clip(x_need / x, g_lo, g_hi)) if np.isfinite(x_need) else g_hi
    return ExposureState(x * gain / nominal, gain)


def vignetting_map(intrinsics, power: float) -> np.ndarray | None:
    """(H, W) float32 relative illumination cos(theta)^power of intrinsics ``intrinsics``
    (theta the angle of each pixel centre's ray off the optical axis); None when power is 0."""
    if not power:
        return None
    return _vignetting(
        intrinsics.width,
        intrinsics.height,
        float(intrinsics.fx),
        float(intrinsics.fy),
        float(intrinsics.cx),
        float(intrinsics.cy),
        float(power),
    )


@lru_cache(maxsize=8)
def _vignetting(
    w: int, h: int, fx: float, fy: float, cx: float, cy: float, power: float
) -> np.ndarray:
    u, v = np.meshgrid((np.arange(w) - cx) / fx, (np.arange(h) - cy) / fy)
    out = (1.0 / np.sqrt(1.0 + u * u + v * v)) ** power
    out = out.astype(np.float32)
    out.setflags(write=False)
    return out


def ir_image(
    lin: np.ndarray, model, rng: np.random.Generator | None, state: ExposureState | None = None
) -> np.ndarray:
    """One linear IR image (H, W) float (1 = full scale at the nominal exposure) -> (H, W) uint8
    through ``model`` (an :class:`hiss_gen.spec.IRModel`): the exposure ``state`` (None: metered
    on this image without limits, :func:`auto_exposure_state`), blur, noise (skipped when
    ``rng`` is None; its electrons divided by the gain), black level. Vignetting is the
    caller's (:func:`ir_sensor`), as it needs the intrinsics."""

    if state is None:
        state = auto_exposure_state(np.asarray(lin), model)
    ir = np.asarray(lin, dtype=np.float32)
    if state.scale != 1.0:
        ir = ir * np.float32(state.scale)
    if model.blur_sigma > 0:
        import cv2

        ir = cv2.GaussianBlur(ir, (0, 0), float(model.blur_sigma), borderType=cv2.BORDER_REFLECT)
    if rng is not None:
        ir = add_ir_noise(
            ir,
            rng,
            full_scale_e=model.full_scale_e,
            read_noise_e=model.read_noise_e,
            gain=state.gain,
        )
    if model.black_level > 0:
        ir = ir + np.float32(model.black_level)
    return to_uint8(ir)
