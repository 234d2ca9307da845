"""Image IO shared by the d3roma readers and writers: EXR (OpenEXR package; the installed cv2 has
no EXR codec), PFM (SceneFlow disparity) and PNG (cv2).

Every reader takes a path or the file's bytes (as found in a webdataset shard) and returns a
numpy array; every writer is atomic (temp file + rename, :mod:`hiss_gen.io`).
"""

from __future__ import annotations

import io

import numpy as np

# one PFM reader for both halves: hiss_gen's codecs
from hiss_gen.dataset.codecs import read_pfm  # noqa: F401


def _stream(src):
    if isinstance(src, (bytes, bytearray, memoryview)):
        return io.BytesIO(bytes(src))
    return str(src)


def _name(src) -> str:
    return "<bytes>" if isinstance(src, (bytes, bytearray, memoryview)) else str(src)


# ----------------------------------------------------------------------------------------- EXR
def read_exr_channels(src) -> dict[str, np.ndarray]:
    """All channels of the first part of an EXR, ``{name: (H, W) float32}``."""
    import OpenEXR

    try:
        f = OpenEXR.File(_stream(src), separate_channels=True)
    except Exception as e:  # OpenEXR raises RuntimeError / OSError with terse messages
        raise ValueError(f"{_name(src)}: not a readable EXR file ({e})") from e
    return {k: np.asarray(c.pixels, dtype=np.float32) for k, c in f.parts[0].channels.items()}


def read_exr(src) -> np.ndarray:
    """A single-channel EXR as ``(H, W) float32``.

    Reads channel ``Y`` when present. For R,G,B files (published HISS, OpenCV writers) it reads
    ``B``: OpenCV returns BGR and the official D3RoMa loader takes channel 0 of that (the three
    channels are equal in those files). Any other layout: the alphabetically first channel.
    """
    ch = read_exr_channels(src)
    for k in ("Y", "B", "R", "Z"):
        if k in ch:
            return ch[k]
    return ch[sorted(ch)[0]]


def read_exr_rgb(src) -> np.ndarray:
    """A 3-channel EXR (e.g. ``normal.exr``) as ``(H, W, 3) float32`` in R, G, B order."""
    ch = read_exr_channels(src)
    if all(k in ch for k in "RGB"):
        return np.stack([ch["R"], ch["G"], ch["B"]], axis=-1)
    if "Y" in ch:
        return np.repeat(ch["Y"][..., None], 3, axis=-1)
    raise ValueError(f"{_name(src)}: EXR has channels {sorted(ch)}, expected R,G,B")


def encode_exr(arr: np.ndarray) -> bytes:
    """Encode ``(H, W)`` as one float32 channel ``Y`` or ``(H, W, 3)`` as R,G,B; ZIP compressed."""
    import OpenEXR

    arr = np.ascontiguousarray(arr, dtype=np.float32)
    if arr.ndim == 2:
        channels = {"Y": arr}
    elif arr.ndim == 3 and arr.shape[2] == 3:
        channels = {c: np.ascontiguousarray(arr[..., i]) for i, c in enumerate("RGB")}
    else:
        raise ValueError(f"encode_exr: expected (H, W) or (H, W, 3), got {arr.shape}")
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    buf = io.BytesIO()
    OpenEXR.File(header, channels).write(buf)
    return buf.getvalue()


def write_exr(path, arr: np.ndarray) -> None:
    """Atomically write :func:`encode_exr` of ``arr`` to ``path``."""
    from hiss_gen.io import atomic_write_bytes

    atomic_write_bytes(path, encode_exr(arr))


# ----------------------------------------------------------------------------------------- PNG
def read_png(src, *, rgb: bool = True) -> np.ndarray:
    """Decode a PNG/JPEG keeping its bit depth: ``(H, W)`` grey or ``(H, W, 3)`` RGB (uint8/16).

    ``rgb=True`` converts OpenCV's BGR order to RGB; an alpha channel is dropped.
    """
    import cv2

    if isinstance(src, (bytes, bytearray, memoryview)):
        img = cv2.imdecode(np.frombuffer(bytes(src), np.uint8), cv2.IMREAD_UNCHANGED)
    else:
        img = cv2.imread(str(src), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"{_name(src)}: not a readable image")
    if img.ndim == 3:
        img = img[..., :3]
        if rgb:
            img = img[..., ::-1]
    return np.ascontiguousarray(img)


def read_grey(src) -> np.ndarray:
    """An image as ``(H, W) uint8`` grey (colour images converted with OpenCV's BT.601 weights)."""
    import cv2

    img = read_png(src, rgb=False)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    return img


def encode_png(arr: np.ndarray) -> bytes:
    """Encode ``(H, W)`` uint8/uint16 or ``(H, W, 3)`` RGB uint8 as PNG bytes."""
    import cv2

    a = np.asarray(arr)
    if a.ndim == 3:
        a = np.ascontiguousarray(a[..., ::-1])
    ok, buf = cv2.imencode(".png", a)
    if not ok:
        raise ValueError(f"encode_png: cannot encode array {a.shape} {a.dtype}")
    return buf.tobytes()


def write_png(path, arr: np.ndarray) -> None:
    """Atomically write :func:`encode_png` of ``arr``."""
    from hiss_gen.io import atomic_write_bytes

    atomic_write_bytes(path, encode_png(arr))


# ----------------------------------------------------------------------------------------- PFM
def encode_pfm(arr: np.ndarray) -> bytes:
    """Encode ``(H, W)`` float32 as a little-endian greyscale PFM."""
    a = np.asarray(arr, dtype="<f4")
    if a.ndim != 2:
        raise ValueError(f"encode_pfm: expected (H, W), got {a.shape}")
    h, w = a.shape
    return f"Pf\n{w} {h}\n-1.0\n".encode() + np.ascontiguousarray(a[::-1]).tobytes()


def write_pfm(path, arr: np.ndarray) -> None:
    """Atomically write :func:`encode_pfm` of ``arr``."""
    from hiss_gen.io import atomic_write_bytes

    atomic_write_bytes(path, encode_pfm(arr))
