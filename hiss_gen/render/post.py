"""Film post-processing shared by every backend: exposure and sRGB encoding, ground-truth normals
in the camera frame, the ground-truth rgb, and the IR sensor model (noise + 8 bits). Pure numpy.

Units: linear radiance in, uint8 images out; normals unit (OpenCV camera axes).
"""

from __future__ import annotations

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
    return np.round(srgb_encode(np.asarray(rgb, dtype=np.float64) * exposure) * 255.0).astype(np.uint8)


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


def camera_normals(n_world: np.ndarray, view_dirs: np.ndarray, r_cv: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """World normals (H, W, 3) -> (H, W, 3) float32 unit normals in the camera frame (OpenCV axes),
    flipped to face the camera, 0 where not ``valid``.

    ``view_dirs``: (H, W, 3) camera-frame vectors from the camera to the surface (any length);
    ``r_cv``: (3, 3) camera->world rotation."""
    n_cam = np.asarray(n_world, dtype=np.float64) @ r_cv
    n_cam[np.sum(n_cam * view_dirs, axis=-1) > 0] *= -1.0
    n_cam /= np.maximum(np.linalg.norm(n_cam, axis=-1, keepdims=True), 1e-12)
    return np.where(valid[..., None], n_cam, 0.0).astype(np.float32)


def gt_rgb(direct: np.ndarray, albedo: np.ndarray, valid: np.ndarray, settings: RenderSettings) -> np.ndarray:
    """The ground-truth rgb (H, W, 3) uint8: direct diffuse shading (H, W, 3) linear plus an
    ambient term ``gt_ambient x mean brightness`` on the albedo (H, W, 3), auto-exposed on the
    ``valid`` pixels unless ``settings.color_exposure`` is set."""
    mean_lum = float((direct @ LUMA)[valid].mean()) if valid.any() else 0.0
    mean_alb = float((albedo @ LUMA)[valid].mean()) if valid.any() else 1.0
    rgb_lin = direct + settings.gt_ambient * mean_lum / max(mean_alb, 1e-3) * albedo
    exposure = settings.color_exposure or auto_exposure(rgb_lin, settings.color_key, valid)
    return to_srgb8(rgb_lin, exposure)


def ir_sensor(lin: dict[str, np.ndarray], settings: RenderSettings, rng: np.random.Generator,
              model=None) -> dict[str, np.ndarray]:
    """Linear IR images (``ir_l``, ``ir_r`` (H, W) float, 1 = full scale) -> uint8 sensor images
    through the IR imager ``model`` (an :class:`hiss_gen.spec.IRModel`; default: the settings'
    overrides on the default model): the lens PSF (Gaussian ``blur_sigma`` px), shot + read
    noise drawn from ``rng`` when ``settings.ir_noise``, the black level, 8 bits. Pure numpy
    plus OpenCV's blur; the same on every backend."""

    if model is None:
        model = IRModel()
    upd = {k: v for k, v in (("full_scale_e", settings.ir_full_scale_e),
                             ("read_noise_e", settings.ir_read_noise_e)) if v is not None}
    model = model.model_copy(update=upd) if upd else model
    out = {}
    for key in ("ir_l", "ir_r"):
        out[key] = ir_image(lin[key], model, rng if settings.ir_noise else None)
    return out


def ir_image(lin: np.ndarray, model, rng: np.random.Generator | None) -> np.ndarray:
    """One linear IR image (H, W) float (1 = full scale) -> (H, W) uint8 through ``model`` (an
    :class:`hiss_gen.spec.IRModel`): blur, noise (skipped when ``rng`` is None), black level."""

    ir = np.asarray(lin, dtype=np.float32)
    if model.blur_sigma > 0:
        import cv2

        ir = cv2.GaussianBlur(ir, (0, 0), float(model.blur_sigma), borderType=cv2.BORDER_REFLECT)
    if rng is not None:
        ir = add_ir_noise(ir, rng, full_scale_e=model.full_scale_e, read_noise_e=model.read_noise_e)
    if model.black_level > 0:
        ir = ir + np.float32(model.black_level)
    return to_uint8(ir)
