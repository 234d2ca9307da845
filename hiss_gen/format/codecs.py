"""The one image codec of both halves: EXR, PNG and PFM, encoded to and decoded from memory.

Every decoder takes a path or the file's bytes (a shard member) and raises :class:`CodecError`
naming the file; every ``write_*`` is atomic (:mod:`hiss_gen.io`) and byte-stable.

* EXR goes through the OpenEXR package (the opencv-python-headless wheel has no EXR codec).
  ``(H, W)`` arrays are written as one float32 channel ``Y``, which the official D3RoMa loader
  (OpenCV 4 ``imread``) reads back exactly; ``(H, W, 3)`` as ``R``, ``G``, ``B``; ZIP compressed.
* PNG goes through OpenCV: 8-bit grey / RGB, 16-bit grey; colour arrays are RGB in memory.
* PFM (SceneFlow disparity): little-endian greyscale, rows top first in memory.
"""

from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np

from hiss_gen.errors import HissError
from hiss_gen.io import atomic_write_bytes

#: the zlib level of the generator's PNGs (``None``: OpenCV's default, d3roma's writers). 1, not
#: 3: a 640x360 frame's eight PNGs encode in 0.080 s instead of 0.126 s and are 5 % larger
#: (789 against 748 kB; issue 12)
PNG_LEVEL = 1


class CodecError(HissError, ValueError):
    """A file that does not decode (truncated, wrong format), named in the message."""


def _is_bytes(src) -> bool:
    return isinstance(src, (bytes, bytearray, memoryview))


def _name(src, name: str | None) -> str:
    return name if name is not None else ("<bytes>" if _is_bytes(src) else str(src))


def _read(src, name: str | None) -> bytes:
    """The bytes of ``src`` (bytes or a path); CodecError when the path is not a file."""
    if _is_bytes(src):
        return bytes(src)
    p = Path(src)
    if not p.is_file():
        raise CodecError(f"{_name(src, name)}: file not found")
    try:
        return p.read_bytes()
    except OSError as e:  # unreadable (permissions), an I/O error of the disk
        raise CodecError(f"{_name(src, name)}: cannot be read ({e.strerror or e})") from None


# ----------------------------------------------------------------------------------------- EXR
def encode_exr(arr: np.ndarray) -> bytes:
    """(H, W) or (H, W, 3) float array -> EXR bytes (float32, ZIP; channel ``Y`` or ``R,G,B``)."""
    import OpenEXR

    a = np.ascontiguousarray(arr, dtype=np.float32)
    if a.ndim == 2:
        channels = {"Y": a}
    elif a.ndim == 3 and a.shape[2] == 3:
        channels = {c: np.ascontiguousarray(a[..., i]) for i, c in enumerate("RGB")}
    else:
        raise ValueError(f"EXR array must be (H, W) or (H, W, 3), got shape {a.shape}")
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    buf = io.BytesIO()
    OpenEXR.File(header, channels).write(buf)
    return buf.getvalue()


def write_exr(path, arr: np.ndarray) -> None:
    """Write :func:`encode_exr` of ``arr`` to ``path`` atomically."""
    atomic_write_bytes(path, encode_exr(arr))


def decode_exr_channels(src, name: str | None = None) -> dict[str, np.ndarray]:
    """All channels of the first part of an EXR: ``{channel: (H, W)}`` in the stored dtype
    (float32, or float16 for half files)."""
    import OpenEXR

    data = _read(src, name)
    try:
        with OpenEXR.File(io.BytesIO(data), separate_channels=True) as f:
            return {k: np.asarray(c.pixels) for k, c in f.parts[0].channels.items()}
    except Exception as e:  # OpenEXR raises RuntimeError / ValueError with terse messages
        raise CodecError(
            f"{_name(src, name)}: not a readable EXR file (truncated or not an EXR: {e})"
        ) from None


def decode_exr(src, name: str | None = None, *, dtype=np.float32) -> np.ndarray:
    """An EXR as written by :func:`encode_exr`: ``(H, W)`` for one channel (any name), ``(H, W, 3)``
    for R, G, B. ``dtype=None`` keeps the stored dtype (the validator reports a wrong one)."""
    ch = decode_exr_channels(src, name)
    if all(c in ch for c in "RGB"):
        a = np.stack([ch[c] for c in "RGB"], -1)
    elif len(ch) == 1:
        a = next(iter(ch.values()))
    else:
        raise CodecError(f"{_name(src, name)}: unexpected EXR channels {sorted(ch)}")
    return a if dtype is None else a.astype(dtype, copy=False)


def decode_exr_single(src, name: str | None = None) -> np.ndarray:
    """Any EXR as one ``(H, W) float32`` map, the channel the official D3RoMa loader uses:
    ``Y``; for R,G,B files (published HISS, OpenCV writers) ``B`` (OpenCV returns BGR and the
    loader takes channel 0; the three channels are equal there); else ``R``, ``Z`` or the
    alphabetically first."""
    ch = decode_exr_channels(src, name)
    for k in ("Y", "B", "R", "Z"):
        if k in ch:
            return ch[k].astype(np.float32, copy=False)
    return ch[sorted(ch)[0]].astype(np.float32, copy=False)


def decode_exr_rgb(src, name: str | None = None) -> np.ndarray:
    """A 3-channel EXR (``normal.exr``) as ``(H, W, 3) float32`` in R, G, B order (a ``Y`` file
    repeated three times)."""
    ch = decode_exr_channels(src, name)
    if all(k in ch for k in "RGB"):
        return np.stack([ch[c] for c in "RGB"], -1).astype(np.float32, copy=False)
    if "Y" in ch:
        return np.repeat(ch["Y"].astype(np.float32)[..., None], 3, axis=-1)
    raise CodecError(f"{_name(src, name)}: EXR has channels {sorted(ch)}, expected R,G,B")


# ----------------------------------------------------------------------------------------- PNG
def encode_png(arr: np.ndarray, level: int | None = PNG_LEVEL) -> bytes:
    """uint8 (H, W) / (H, W, 3 RGB) or uint16 (H, W) -> PNG bytes (RGB is stored as RGB).

    ``level``: zlib level 0-9, ``None`` for OpenCV's default (other bytes, same pixels)."""
    import cv2

    a = np.asarray(arr)
    if a.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"PNG needs uint8 or uint16, got {a.dtype}")
    if a.ndim == 3:
        a = np.ascontiguousarray(a[..., ::-1])  # OpenCV stores BGR
    params = [cv2.IMWRITE_PNG_COMPRESSION, int(level)] if level is not None else []
    ok, buf = cv2.imencode(".png", a, params)
    if not ok:
        raise ValueError(f"PNG encoding failed for an array {a.shape} {a.dtype}")
    return buf.tobytes()


def write_png(path, arr: np.ndarray, level: int | None = PNG_LEVEL) -> None:
    """Write :func:`encode_png` of ``arr`` to ``path`` atomically."""
    atomic_write_bytes(path, encode_png(arr, level))


def decode_png(src, name: str | None = None, *, rgb: bool = True) -> np.ndarray:
    """A PNG (or JPEG) keeping its bit depth: ``(H, W)`` grey or ``(H, W, 3)``, uint8 / uint16.

    ``rgb=True`` gives colour in RGB order (``False``: OpenCV's BGR); an alpha channel is dropped."""
    import cv2

    a = cv2.imdecode(np.frombuffer(_read(src, name), np.uint8), cv2.IMREAD_UNCHANGED)
    if a is None:
        raise CodecError(f"{_name(src, name)}: not a readable image (truncated or not a PNG)")
    if a.ndim == 3:
        a = a[..., :3]
        if rgb:
            a = a[..., ::-1]
    return np.ascontiguousarray(a)


def decode_grey(src, name: str | None = None) -> np.ndarray:
    """An image as ``(H, W) uint8`` grey (colour converted with OpenCV's BT.601 weights, 16-bit
    shifted to 8)."""
    import cv2

    img = decode_png(src, name, rgb=False)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    return img


# ----------------------------------------------------------------------------------------- PFM
_PFM_HEADER = re.compile(rb"^(PF|Pf)\s+(\d+)\s+(\d+)\s+(-?[\d.eE+-]+)\s", re.S)


def decode_pfm(src, name: str | None = None) -> np.ndarray:
    """A PFM (SceneFlow disparity) as ``(H, W) float32`` (``(H, W, 3)`` for colour PFM), top row
    first (PFM stores rows bottom-up). A negative scale means little endian."""
    data = _read(src, name)
    m = _PFM_HEADER.match(data)
    if not m:
        raise CodecError(f"{_name(src, name)}: not a PFM file (bad header)")
    colour = m.group(1) == b"PF"
    w, h = int(m.group(2)), int(m.group(3))
    try:
        scale = float(m.group(4))
    except ValueError:
        scale = float("nan")
    if not (np.isfinite(scale) and scale != 0):  # its sign is the byte order: 0 says nothing
        raise CodecError(
            f"{_name(src, name)}: PFM scale {m.group(4)[:20].decode(errors='replace')!r} "
            "is not a non-zero number"
        )
    if not (0 < w <= 65536 and 0 < h <= 65536):
        raise CodecError(f"{_name(src, name)}: PFM size {w}x{h} is not 1-65536 px per side")
    n = w * h * (3 if colour else 1)
    try:
        arr = np.frombuffer(data, dtype="<f4" if scale < 0 else ">f4", count=n, offset=m.end())
    except ValueError:
        raise CodecError(f"{_name(src, name)}: PFM truncated (needs {w}x{h} floats)") from None
    arr = arr.reshape((h, w, 3) if colour else (h, w))[::-1]
    return np.ascontiguousarray(arr, dtype=np.float32)


def encode_pfm(arr: np.ndarray) -> bytes:
    """``(H, W)`` float -> little-endian greyscale PFM bytes."""
    a = np.asarray(arr, dtype="<f4")
    if a.ndim != 2:
        raise ValueError(f"encode_pfm: expected (H, W), got {a.shape}")
    h, w = a.shape
    return f"Pf\n{w} {h}\n-1.0\n".encode() + np.ascontiguousarray(a[::-1]).tobytes()


def write_pfm(path, arr: np.ndarray) -> None:
    """Write :func:`encode_pfm` of ``arr`` to ``path`` atomically."""
    atomic_write_bytes(path, encode_pfm(arr))


# ------------------------------------------------------------------------------- by file name
def decode_file(src, name: str, *, dtype=np.float32) -> np.ndarray:
    """Decode by the ending of ``name`` (``.exr`` | ``.pfm`` | image): a frame file or shard
    member as its schema array (see :func:`decode_exr` for ``dtype``)."""
    if name.endswith(".exr"):
        return decode_exr(src, name, dtype=dtype)
    if name.endswith(".pfm"):
        return decode_pfm(src, name)
    return decode_png(src, name)
