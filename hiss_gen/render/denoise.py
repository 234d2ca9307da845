"""Colour-pass denoising: Intel Open Image Denoise (OIDN) through the ``pyoidn`` binding.

Used by the Mitsuba backend (Cycles has OIDN built in, see the Blender backend). Only ever on
the linear HDR colour image, before exposure and sRGB, with albedo and normal AOVs as guides;
never on the IR images, whose projector dots are the signal."""

from __future__ import annotations

import numpy as np

from hiss_gen.errors import ConfigError, unknown_name
from hiss_gen.render.settings import DENOISE_QUALITIES, DENOISERS

INSTALL_HINT = "pip install pyoidn (a dependency of hiss-gen; `make setup` installs it)"


def _import_pyoidn():
    """``import pyoidn`` without the PyTorch it imports eagerly when installed (for optional
    tensor inputs; we pass numpy arrays): in a render worker torch cost about 150 MB of RSS
    and seconds of start-up. Where torch is already imported nothing changes; otherwise it
    stays importable afterwards (only pyoidn's tensor path is off in this process)."""
    import sys

    if "pyoidn" in sys.modules or "torch" in sys.modules:
        import pyoidn

        return pyoidn
    sys.modules["torch"] = None  # makes pyoidn's `import torch` raise ImportError
    try:
        import pyoidn
    finally:
        if sys.modules.get("torch", 0) is None:
            del sys.modules["torch"]
    return pyoidn


def check_denoiser(name: str, renderer: str = "mitsuba", option: str = "--denoise") -> None:
    """Fail (ConfigError, exit 2) unless denoiser ``name`` can run with ``renderer``: an unknown
    name, or 'oidn' on Mitsuba without the pyoidn binding. Call it before anything is written.
    ``option``: the command-line option that asked for it (named in the message)."""

    if name not in DENOISERS:
        raise unknown_name("--denoise value", name, DENOISERS)
    if name == "oidn" and renderer != "blender":
        try:
            _import_pyoidn()
        except (ImportError, OSError) as e:  # absent, or its native library cannot be loaded
            what = "colour" if option == "--denoise" else "IR room light"
            raise ConfigError(
                f"{option} oidn needs Intel Open Image Denoise's Python binding, which "
                f"cannot be imported ({e}); {INSTALL_HINT}, or render noisy {what} with "
                f"{option} none"
            ) from None


_FILTERS: dict[int, tuple] = {}  # threads (0: OIDN's choice, all cores) -> (device, RT filter)


def _rt_filter(threads: int | None):
    """A committed CPU device with ``threads`` worker threads and its RT filter, made once per
    thread count (setting up the filter loads its weights: about 2 to 3 s the first time)."""
    pyoidn = _import_pyoidn()

    key = int(threads or 0)
    if key not in _FILTERS:
        dev = pyoidn.Device(pyoidn.OIDN_DEVICE_TYPE_CPU)
        if key:
            dev.set_int("numThreads", key)
        dev.commit()
        err = dev.get_error()
        if err:
            raise RuntimeError(f"OIDN device: {err}")
        _FILTERS[key] = (dev, pyoidn.Filter(dev, pyoidn.OIDN_FILTER_TYPE_RT))
    return _FILTERS[key]


def oidn_denoise(
    color: np.ndarray,
    albedo: np.ndarray,
    normal: np.ndarray,
    threads: int | None = None,
    quality: str = "high",
) -> np.ndarray:
    """OIDN's RT filter (hdr mode, ``quality`` one of ``DENOISE_QUALITIES``) on ``color`` (H, W, 3)
    linear radiance, guided by
    ``albedo`` (H, W, 3) in [0, 1] and ``normal`` (H, W, 3) in [-1, 1], on the CPU with
    ``threads`` threads (None: all cores; the render threads, so that workers do not
    oversubscribe). Returns a float64 (H, W, 3) image. Deterministic: same inputs, same bytes,
    for any thread count (tested)."""
    check_denoiser("oidn")
    pyoidn = _import_pyoidn()

    def f32(a, lo, hi):
        return np.ascontiguousarray(np.clip(np.nan_to_num(a), lo, hi), dtype=np.float32)

    imgs = {
        "color": f32(color, 0.0, np.finfo(np.float32).max),
        "albedo": f32(albedo, 0.0, 1.0),
        "normal": f32(normal, -1.0, 1.0),
    }
    imgs["output"] = np.empty_like(imgs["color"])
    dev, flt = _rt_filter(threads)
    for name, img in imgs.items():
        flt.set_image(name, img, pyoidn.OIDN_FORMAT_FLOAT3)
    flt.set_bool("hdr", True)
    if quality not in DENOISE_QUALITIES:
        raise unknown_name("denoise quality", quality, DENOISE_QUALITIES)
    flt.set_quality(getattr(pyoidn, f"OIDN_QUALITY_{quality.upper()}"))
    flt.commit()
    flt.execute()
    err = dev.get_error()
    if err:
        raise RuntimeError(f"OIDN denoise failed: {err}")
    return np.maximum(imgs["output"].astype(np.float64), 0.0)
