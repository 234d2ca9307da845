"""Image codecs used by the dataset writer and readers.

EXR goes through the OpenEXR package (the opencv-python-headless wheel has no EXR codec). Depth,
disparity and raw depth are written as one float32 channel named ``Y``, which the official D3RoMa
loader (OpenCV 4 ``imread``) reads back exactly; 3-channel images as ``R``, ``G``, ``B``.
PNG goes through OpenCV (8-bit grey/RGB, 16-bit grey). All writers are atomic and byte-stable.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from hiss_gen.errors import HissError
from hiss_gen.io import atomic_write_bytes, atomic_write_with


class CodecError(HissError):
    """A file that does not decode (truncated, wrong format)."""


def encode_exr(arr: np.ndarray) -> bytes:
    """(H, W) or (H, W, 3) float array -> EXR bytes (float32, ZIP; channel ``Y`` or ``R,G,B``)."""
    import os
    import tempfile

    fd, path = tempfile.mkstemp(suffix=".exr")
    os.close(fd)
    try:
        _write_exr_file(path, arr)
        return Path(path).read_bytes()
    finally:
        if os.path.exists(path):
            os.unlink(path)


def _write_exr_file(path: str, arr: np.ndarray) -> None:
    import OpenEXR

    a = np.ascontiguousarray(arr, dtype=np.float32)
    if a.ndim == 2:
        channels = {"Y": a}
    elif a.ndim == 3 and a.shape[2] == 3:
        channels = {"R": a[..., 0].copy(), "G": a[..., 1].copy(), "B": a[..., 2].copy()}
    else:
        raise ValueError(f"EXR array must be (H, W) or (H, W, 3), got shape {a.shape}")
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    OpenEXR.File(header, channels).write(path)


def write_exr(path, arr: np.ndarray) -> None:
    """Write an EXR atomically (see module docstring for channel names)."""
    atomic_write_with(path, lambda tmp: _write_exr_file(tmp, arr))


def read_exr(path) -> np.ndarray:
    """Read an EXR: (H, W) float32 for one channel (any name), (H, W, 3) for R,G,B."""
    import OpenEXR

    try:
        with OpenEXR.File(str(path)) as f:
            ch = f.channels()
            if "RGB" in ch:
                return np.asarray(ch["RGB"].pixels, dtype=np.float32)
            if all(c in ch for c in ("R", "G", "B")):
                return np.stack([ch[c].pixels for c in "RGB"], -1).astype(np.float32)
            if len(ch) == 1:
                return np.asarray(next(iter(ch.values())).pixels, dtype=np.float32)
            raise CodecError(f"{path}: unexpected EXR channels {sorted(ch)}")
    except CodecError:
        raise
    except Exception as e:  # OpenEXR raises plain RuntimeError on truncated files
        raise CodecError(f"{path}: cannot decode EXR: {e}") from None


def decode_exr(data: bytes, name: str = "<bytes>") -> np.ndarray:
    """EXR bytes -> array (via a temp file: OpenEXR reads from paths)."""
    import os
    import tempfile

    fd, path = tempfile.mkstemp(suffix=".exr")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        try:
            return read_exr(path)
        except CodecError as e:
            raise CodecError(str(e).replace(path, name)) from None
    finally:
        os.unlink(path)


def encode_png(arr: np.ndarray) -> bytes:
    """uint8 (H, W) / (H, W, 3 RGB) or uint16 (H, W) -> PNG bytes (RGB is stored as RGB)."""
    import cv2

    a = np.asarray(arr)
    if a.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"PNG needs uint8 or uint16, got {a.dtype}")
    if a.ndim == 3:
        a = cv2.cvtColor(a, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", a, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    if not ok:
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


def write_png(path, arr: np.ndarray) -> None:
    """Write a PNG atomically."""
    atomic_write_bytes(path, encode_png(arr))


def decode_png(data: bytes, name: str = "<bytes>") -> np.ndarray:
    """PNG bytes -> uint8/uint16 array, RGB order for colour images."""
    import cv2

    a = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if a is None:
        raise CodecError(f"{name}: cannot decode PNG (truncated or not a PNG)")
    if a.ndim == 3:
        a = cv2.cvtColor(a, cv2.COLOR_BGR2RGB)
    return a


def read_png(path) -> np.ndarray:
    """Read a PNG (see decode_png)."""
    p = Path(path)
    if not p.is_file():
        raise CodecError(f"{p}: file not found")
    return decode_png(p.read_bytes(), str(p))


def _src_name(src) -> str:
    return "<bytes>" if isinstance(src, (bytes, bytearray, memoryview)) else str(src)


_PFM_HEADER = re.compile(rb"^(PF|Pf)\s+(\d+)\s+(\d+)\s+(-?[\d.eE+-]+)\s", re.S)


def read_pfm(src) -> np.ndarray:
    """A PFM (SceneFlow disparity) as ``(H, W) float32`` (or ``(H, W, 3)`` for colour PFM),
    top row first (PFM stores rows bottom-up). Negative scale means little endian."""
    data = bytes(src) if isinstance(src, (bytes, bytearray, memoryview)) else Path(src).read_bytes()
    m = _PFM_HEADER.match(data)
    if not m:
        raise CodecError(f"{_src_name(src)}: not a PFM file (bad header)")
    colour = m.group(1) == b"PF"
    w, h, scale = int(m.group(2)), int(m.group(3)), float(m.group(4))
    dtype = "<f4" if scale < 0 else ">f4"
    n = w * h * (3 if colour else 1)
    arr = np.frombuffer(data, dtype=dtype, count=n, offset=m.end())
    arr = arr.reshape((h, w, 3) if colour else (h, w))[::-1]
    return np.ascontiguousarray(arr, dtype=np.float32)
