"""Colour-pass denoising: Intel Open Image Denoise (OIDN) through the ``pyoidn`` binding.

Used by the Mitsuba backend (Cycles has OIDN built in, see the Blender backend). Only ever on
the linear HDR colour image, before exposure and sRGB, with albedo and normal AOVs as guides;
never on the IR images, whose projector dots are the signal."""

from __future__ import annotations

import numpy as np

from hiss_gen.errors import ConfigError

INSTALL_HINT = "pip install pyoidn (a dependency of hiss-gen; `make setup` installs it)"


def check_denoiser(name: str, renderer: str = "mitsuba") -> None:
    """Fail (ConfigError, exit 2) unless denoiser ``name`` can run with ``renderer``: an unknown
    name, or 'oidn' on Mitsuba without the pyoidn binding. Call it before anything is written."""
    from hiss_gen.render.settings import DENOISERS

    if name not in DENOISERS:
        from hiss_gen.errors import unknown_name

        raise unknown_name("--denoise value", name, DENOISERS)
    if name == "oidn" and renderer != "blender":
        try:
            import pyoidn  # noqa: F401
        except Exception as e:  # ImportError, or a broken native library
            raise ConfigError(f"--denoise oidn needs Intel Open Image Denoise's Python binding, which "
                              f"cannot be imported ({e}); {INSTALL_HINT}, or render noisy colour with "
                              f"--denoise none") from None


def oidn_denoise(color: np.ndarray, albedo: np.ndarray | None, normal: np.ndarray | None) -> np.ndarray:
    """OIDN's RT filter (hdr mode, high quality) on ``color`` (H, W, 3) linear radiance, guided by
    ``albedo`` (H, W, 3) in [0, 1] and ``normal`` (H, W, 3) in [-1, 1] (both optional). Returns a
    float64 (H, W, 3) image. Deterministic on the CPU device (same inputs, same bytes)."""
    check_denoiser("oidn")
    import pyoidn

    c = np.ascontiguousarray(np.nan_to_num(np.maximum(color, 0.0)), dtype=np.float32)
    guides = {}
    if albedo is not None:
        guides["albedo"] = np.ascontiguousarray(np.clip(np.nan_to_num(albedo), 0.0, 1.0), dtype=np.float32)
        if normal is not None:  # OIDN takes a normal only with an albedo
            guides["normal"] = np.ascontiguousarray(np.clip(np.nan_to_num(normal), -1.0, 1.0), dtype=np.float32)
    out = pyoidn.denoise(c, hdr=True, quality="high", **guides)
    return np.maximum(np.asarray(out, dtype=np.float64), 0.0)
