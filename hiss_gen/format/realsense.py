"""RealSense captures: stereo intrinsics from JSON / YAML or from the text that
``rs-enumerate-devices -c`` prints, and capture IO in the RealSense conventions.

Conventions (librealsense D400): the depth stream is registered to the left IR camera
("Infrared 1"); depth PNGs are 16-bit with ``depth_scale`` metres per unit (0.001: millimetres);
IR images are 8-bit grey (Y8); 0 means "no depth". The extrinsic "Infrared 1" -> "Infrared 2"
maps points from the left to the right IR frame, ``p2 = R p1 + t``; the right camera sits at
``+b`` along x, so ``t = (-b, 0, 0)`` and ``baseline = -t_x`` (metres).

``rs-enumerate-devices -c`` prints, per stream and resolution::

     Intrinsic of "Infrared 1" / 640x360 / {Y8}
      Width:      	640
      Height:     	360
      PPX:        	315.938415527344
      PPY:        	186.570373535156
      Fx:         	443.914611816406
      Fy:         	443.914611816406
      Distortion: 	Brown Conrady
      Coeffs:     	0  	0  	0  	0  	0
      FOV (deg):  	71.61 x 44.17
    ...
    Extrinsic from "Infrared 1"	  To	  "Infrared 2" :
     Rotation Matrix:
       1             0             0
       ...
     Translation Vector: -0.0547804273664951  0  0
"""

from __future__ import annotations

import json
import re
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from hiss_gen.errors import ConfigError
from hiss_gen.io import load_yaml, read_text_file
from hiss_gen.format.codecs import decode_exr, decode_pfm, write_png

#: librealsense's default depth unit for D400 cameras (metres per 16-bit count).
DEFAULT_DEPTH_SCALE = 0.001


@dataclass(frozen=True)
class StereoIntrinsics:
    """Pinhole intrinsics of the left IR (= depth) camera plus the stereo baseline.

    width, height : image size (px); fx, fy : focal lengths (px); cx, cy : principal point (px,
    pixel centres at integers, as librealsense's ppx/ppy); baseline : metres (> 0);
    depth_scale : metres per unit of a 16-bit depth PNG; source : where it was read from.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    baseline: float
    depth_scale: float = DEFAULT_DEPTH_SCALE
    source: str = ""

    @property
    def fxb(self) -> float:
        """fx * baseline (px * m): disparity = fxb / depth."""
        return self.fx * self.baseline

    def scaled(self, width: int, height: int) -> "StereoIntrinsics":
        """Intrinsics of the same camera resampled to ``width x height`` (per-axis scale;
        pixel-centre convention: ``c' = (c + 0.5) * s - 0.5``)."""
        sx, sy = width / self.width, height / self.height
        return replace(
            self,
            width=int(width),
            height=int(height),
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
        )

    def to_dict(self) -> dict:
        return asdict(self)


# ----------------------------------------------------------------- rs-enumerate-devices -c text
_SECTION = re.compile(r'Intrinsic of "(?P<stream>[^"]+)"\s*/\s*(?P<w>\d+)x(?P<h>\d+)')
_FIELD = re.compile(r"^\s*(Width|Height|PPX|PPY|Fx|Fy)\s*:\s*([-+0-9.eE]+)", re.M)
_EXTR = re.compile(
    r'Extrinsic from "(?P<a>[^"]+)"\s+To\s+"(?P<b>[^"]+)"\s*:(?P<body>.*?)'
    r"Translation Vector:\s*(?P<t>[-+0-9.eE]+\s+[-+0-9.eE]+\s+[-+0-9.eE]+)",
    re.S,
)


def parse_rs_enumerate(
    text: str,
    width: int | None = None,
    height: int | None = None,
    stream: str = "Infrared 1",
    source: str = "<text>",
    exact: bool = False,
) -> StereoIntrinsics:
    """Intrinsics of ``stream`` at ``width x height`` and the IR baseline from
    ``rs-enumerate-devices -c`` output.

    Resolution choice: the exact ``width x height`` if listed; else the largest listed
    resolution with the same aspect ratio, rescaled (:meth:`StereoIntrinsics.scaled`); with no
    size given, the largest listed. Falls back to the "Depth" stream (same camera on D400) when
    ``stream`` has no intrinsics. Raises ConfigError naming what is missing and what is there.
    """
    sections: dict[str, dict[tuple[int, int], dict[str, float]]] = {}
    starts = list(_SECTION.finditer(text))
    for i, m in enumerate(starts):
        end = starts[i + 1].start() if i + 1 < len(starts) else len(text)
        body = text[m.end() : end]
        body = body.split("Extrinsic from", 1)[0]
        fields = {k.lower(): float(v) for k, v in _FIELD.findall(body)}
        if {"ppx", "ppy", "fx", "fy"} <= set(fields):
            sections.setdefault(m["stream"], {})[(int(m["w"]), int(m["h"]))] = fields
    name = stream if stream in sections else ("Depth" if "Depth" in sections else None)
    if name is None:
        have = ", ".join(sorted(sections)) or "none"
        raise ConfigError(
            f"{source}: no 'Intrinsic of \"{stream}\"' section with PPX/PPY/Fx/Fy "
            f"(streams with intrinsics: {have}); expected the output of "
            "`rs-enumerate-devices -c`"
        )
    res = sections[name]
    if width is None or height is None:
        key = max(res, key=lambda r: r[0] * r[1])
    elif (width, height) in res:
        key = (width, height)
    elif exact:
        raise ConfigError(
            f"{source}: no intrinsics of {name!r} at {width}x{height} (the images' size); "
            f"listed: {', '.join(f'{a}x{b}' for a, b in sorted(res))}"
        )
    else:
        same = [r for r in res if r[0] * height == r[1] * width]
        if not same:
            raise ConfigError(
                f"{source}: no intrinsics of {name!r} at {width}x{height} or the same "
                f"aspect ratio; listed: {', '.join(f'{a}x{b}' for a, b in sorted(res))}"
            )
        key = max(same, key=lambda r: r[0] * r[1])
    f = res[key]
    baseline = None
    for m in _EXTR.finditer(text):
        if m["a"] in ("Infrared 1", "Depth") and m["b"] == "Infrared 2":
            t = [float(v) for v in m["t"].split()]
            baseline = -t[0]
            break
    if baseline is None:
        raise ConfigError(
            f'{source}: no \'Extrinsic from "Infrared 1" To "Infrared 2"\' '
            "translation, so no stereo baseline; pass it in a JSON/YAML file "
            "(baseline: metres) instead"
        )
    if not baseline > 0:
        raise ConfigError(
            f"{source}: Infrared 1 -> Infrared 2 translation x = {-baseline} m: "
            "expected a negative x (right camera at +x), got a non-positive baseline"
        )
    intr = StereoIntrinsics(
        width=key[0],
        height=key[1],
        fx=f["fx"],
        fy=f["fy"],
        cx=f["ppx"],
        cy=f["ppy"],
        baseline=float(baseline),
        source=f"{source} [{name} {key[0]}x{key[1]}]",
    )
    if width is not None and height is not None and key != (width, height):
        intr = intr.scaled(width, height)
    return intr


# ------------------------------------------------------------------------------- JSON / YAML
_ALIASES = {
    "cx": ("cx", "ppx"),
    "cy": ("cy", "ppy"),
    "fx": ("fx",),
    "fy": ("fy",),
    "width": ("width", "w"),
    "height": ("height", "h"),
}


def _get(d: dict, names) -> float | None:
    for n in names:
        for k in (n, n.upper(), n.capitalize()):
            if k in d and d[k] is not None:
                return d[k]
    return None


def _num(value, field: str, source: str) -> float:
    """``value`` as a finite float, else the error naming the file and the field."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{source}: field {field!r}: expected a number, got {value!r}") from None
    if not np.isfinite(v):
        raise ConfigError(f"{source}: field {field!r}: expected a finite number, got {value!r}")
    return v


def _rescale(intr: StereoIntrinsics, width: int, height: int, exact: bool) -> StereoIntrinsics:
    """``intr`` at the images' ``width x height``: refused when ``exact`` (a calibration needs
    the factory values of that stream mode) or when the aspect ratio differs (rescaling would
    give fx != fy: wrong geometry)."""
    have = f"{intr.width}x{intr.height}"
    if exact:
        raise ConfigError(
            f"{intr.source}: intrinsics are for {have}, the images are {width}x{height}; "
            f"give the intrinsics of the {width}x{height} stream (rs-enumerate-devices -c "
            "lists every resolution)"
        )
    if abs((width / height) / (intr.width / intr.height) - 1.0) > 0.01:
        raise ConfigError(
            f"{intr.source}: intrinsics are for {have} (aspect "
            f"{intr.width / intr.height:.3f}), the images are {width}x{height} (aspect "
            f"{width / height:.3f}); rescaling would make fx != fy. Give intrinsics of "
            "the images' resolution or the same aspect ratio"
        )
    return intr.scaled(width, height)


def intrinsics_from_dict(
    data: dict,
    source: str = "<dict>",
    width: int | None = None,
    height: int | None = None,
    exact: bool = False,
) -> StereoIntrinsics:
    """Read intrinsics from a mapping.

    Accepted (the first that fits): flat keys ``width, height, fx, fy, cx|ppx, cy|ppy`` with
    ``baseline`` (m) or ``baseline_mm``, optional ``depth_scale``; the same under ``intrinsics``
    / ``camera`` / ``infrared_1`` / ``left`` (our meta.json's ``camera`` works); or ``K`` (3x3
    row-major) for fx, fy, cx, cy; or ``translation`` ([tx, ty, tz] m, Infrared 1 -> 2) for the
    baseline. ``width``/``height`` arguments rescale when the file holds another size.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping of intrinsics, got {type(data).__name__}")
    flat = dict(data)
    for sub in ("intrinsics", "camera", "infrared_1", "left"):
        if isinstance(data.get(sub), dict):
            flat = {**data[sub], **{k: v for k, v in data.items() if not isinstance(v, dict)}}
            break
    vals = {k: _get(flat, names) for k, names in _ALIASES.items()}
    K = flat.get("K") or flat.get("camera_matrix")
    if K is not None:
        try:
            K = np.asarray(K, float).reshape(3, 3)
        except (TypeError, ValueError):
            raise ConfigError(
                f"{source}: field 'K': expected 3x3 numbers (row-major), got {K!r}"
            ) from None
        vals["fx"] = vals["fx"] if vals["fx"] is not None else K[0, 0]
        vals["fy"] = vals["fy"] if vals["fy"] is not None else K[1, 1]
        vals["cx"] = vals["cx"] if vals["cx"] is not None else K[0, 2]
        vals["cy"] = vals["cy"] if vals["cy"] is not None else K[1, 2]
    if vals["fy"] is None and vals["fx"] is not None:
        vals["fy"] = vals["fx"]
    base = flat.get("baseline")
    if base is None and flat.get("baseline_mm") is not None:
        base = _num(flat["baseline_mm"], "baseline_mm", source) / 1000.0
    if base is None and flat.get("translation") is not None:
        t = flat["translation"]
        base = -_num(t[0] if isinstance(t, (list, tuple)) and t else t, "translation", source)
    missing = [k for k in ("width", "height", "fx", "cx", "cy") if vals[k] is None]
    if base is None:
        missing.append("baseline (m) | baseline_mm | translation")
    if missing:
        raise ConfigError(
            f"{source}: missing intrinsics field(s) {', '.join(missing)}; have: "
            f"{', '.join(sorted(flat)) or 'nothing'}. Expected width, height, fx, fy, "
            "cx (or ppx), cy (or ppy), baseline (metres)"
        )
    base = _num(base, "baseline", source)
    num = {k: _num(vals[k], k, source) for k in ("width", "height", "fx", "fy", "cx", "cy")}
    for k in ("width", "height"):
        if num[k] != int(num[k]) or num[k] <= 0:
            raise ConfigError(
                f"{source}: field {k!r}: expected a positive whole number of pixels, got {vals[k]!r}"
            )
    for k in ("fx", "fy"):
        if num[k] <= 0:
            raise ConfigError(
                f"{source}: field {k!r}: focal length must be > 0 px, got {vals[k]!r}"
            )
    if not 0 < base < 1.0:
        hint = " (looks like millimetres: use baseline_mm)" if base >= 1.0 else ""
        raise ConfigError(f"{source}: baseline must be in metres, 0 < b < 1, got {base}{hint}")
    scale = _num(flat.get("depth_scale", DEFAULT_DEPTH_SCALE), "depth_scale", source)
    if not scale > 0:
        raise ConfigError(
            f"{source}: field 'depth_scale': metres per depth unit must be > 0, got {scale}"
        )
    intr = StereoIntrinsics(
        width=int(num["width"]),
        height=int(num["height"]),
        fx=num["fx"],
        fy=num["fy"],
        cx=num["cx"],
        cy=num["cy"],
        baseline=base,
        depth_scale=scale,
        source=source,
    )
    if width is not None and height is not None and (intr.width, intr.height) != (width, height):
        intr = _rescale(intr, width, height, exact)
    return intr


def load_intrinsics(
    path, width: int | None = None, height: int | None = None, exact: bool = False
) -> StereoIntrinsics:
    """Intrinsics from a ``.json``, ``.yaml``/``.yml`` file or saved ``rs-enumerate-devices -c``
    text (any other suffix, or detected by its ``Intrinsic of`` lines). ``width``/``height``
    (the capture size) pick the resolution; another size of the same aspect ratio is rescaled,
    unless ``exact`` (then refused), and another aspect ratio is always refused."""
    p = need_file(path, "--intrinsics")
    text = read_text_file(p, "intrinsics", max_bytes=4 << 20)
    if "Intrinsic of" in text:
        return parse_rs_enumerate(text, width, height, source=str(p), exact=exact)
    try:
        if p.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            data = load_yaml(text, f"--intrinsics: {p}")
    except ConfigError:
        raise
    except Exception as e:
        raise ConfigError(
            f"--intrinsics: {p} is neither JSON/YAML nor rs-enumerate-devices -c output ({e})"
        ) from e
    return intrinsics_from_dict(data, str(p), width, height, exact=exact)


# -------------------------------------------------------------------------------- capture IO
def need_file(path, what: str) -> Path:
    """``path`` as a Path; ConfigError naming ``what`` unless it is an existing file."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(
            f"{what}: {p} " + ("is a folder; expected a file" if p.is_dir() else "does not exist")
        )
    return p


def _cv_log_level(cv2):
    """``(get, set, silent)`` for OpenCV's log level, or None when this build offers neither:
    ``cv2.utils.logging`` (OpenCV 5.x) or ``cv2.getLogLevel``/``cv2.setLogLevel`` (4.x, e.g. the
    4.11 the blender extra pins, where ``cv2.utils`` has no ``logging``; level 0 is silent)."""
    log = getattr(getattr(cv2, "utils", None), "logging", None)
    if log is not None and hasattr(log, "getLogLevel") and hasattr(log, "setLogLevel"):
        return log.getLogLevel, log.setLogLevel, getattr(log, "LOG_LEVEL_SILENT", 0)
    if hasattr(cv2, "getLogLevel") and hasattr(cv2, "setLogLevel"):
        return cv2.getLogLevel, cv2.setLogLevel, 0
    return None


def _imread(path, what: str):
    import cv2

    p = need_file(path, what)
    level = _cv_log_level(cv2)
    if level is not None:  # a corrupt file gets our one message, not OpenCV's too
        get, set_, silent = level
        old = get()
        set_(silent)
    try:
        img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    finally:
        if level is not None:
            set_(old)
    if img is None or img.size == 0:
        raise ConfigError(f"{what}: {p} is not a readable image (corrupt or truncated)")
    return img


def read_ir(path, what: str = "--left") -> np.ndarray:
    """An 8-bit IR image -> (H, W) uint8. Grey PNGs saved as 3 equal channels are accepted."""
    img = _imread(path, what)
    if img.dtype != np.uint8:
        raise ConfigError(
            f"{what}: {path} is {img.dtype} ({8 * img.dtype.itemsize}-bit); expected an "
            "8-bit IR image (RealSense Y8). Convert Y16 IR with img >> 8"
        )
    if img.ndim == 3:
        if img.shape[2] >= 3 and not (
            np.array_equal(img[..., 0], img[..., 1]) and np.array_equal(img[..., 1], img[..., 2])
        ):
            raise ConfigError(f"{what}: {path} is a colour image; expected a grey 8-bit IR image")
        img = img[..., 0]
    return np.ascontiguousarray(img)


def read_npy_image(path, what: str) -> np.ndarray:
    """An ``(H, W)`` or ``(H, W, C)`` real-valued array from a ``.npy`` file (never unpickled);
    ConfigError naming ``what`` and the file for a missing, folder, truncated, pickled,
    non-numeric or not-2-D file. Returns the first channel of a 3-D array, as float32."""
    p = need_file(path, what)
    try:
        a = np.load(p, allow_pickle=False)
    except ValueError as e:  # pickled object arrays, a broken header, a truncated body
        why = (
            "holds pickled objects"
            if "pickle" in str(e)
            else f"is not a readable .npy file ({str(e)[:120]})"
        )
        raise ConfigError(f"{what}: {p} {why}; expected an (H, W) float array") from None
    except (OSError, EOFError) as e:
        raise ConfigError(
            f"{what}: {p} cannot be read ({getattr(e, 'strerror', None) or e})"
        ) from None
    if (
        not isinstance(a, np.ndarray)
        or a.dtype.kind not in "fiub"
        or a.ndim not in (2, 3)
        or 0 in a.shape
    ):
        shape = getattr(a, "shape", "?")
        kind = getattr(getattr(a, "dtype", None), "name", type(a).__name__)
        raise ConfigError(
            f"{what}: {p} holds a {kind} array of shape {shape}; expected an (H, W) float array"
        )
    return np.asarray(a[..., 0] if a.ndim == 3 else a, np.float32)


def read_depth(path, depth_scale: float = DEFAULT_DEPTH_SCALE, what: str = "--raw") -> np.ndarray:
    """Raw sensor depth -> (H, W) float32 metres (0 = hole).

    16-bit PNG: counts x ``depth_scale`` (RealSense: mm, 0.001); EXR / ``.npy``: metres. An 8-bit
    image is refused: depth in millimetres needs 16 bits.
    """
    p = Path(path)
    if p.suffix.lower() == ".exr":
        z = decode_exr(need_file(p, what))
    elif p.suffix.lower() == ".npy":
        z = read_npy_image(p, what)
    else:
        img = _imread(p, what)
        if img.dtype == np.uint8:
            raise ConfigError(
                f"{what}: {p} is an 8-bit image; expected a 16-bit depth PNG "
                f"(RealSense Z16, {depth_scale * 1000:g} mm per unit). Was the depth "
                "saved as a colourised preview?"
            )
        if img.ndim != 2 or img.dtype != np.uint16:
            raise ConfigError(
                f"{what}: {p} is {img.dtype} with shape {img.shape}; expected a "
                "single-channel 16-bit depth PNG"
            )
        z = img.astype(np.float32) * depth_scale
    z = np.asarray(z, np.float32)
    if z.ndim == 3:
        z = z[..., 0]
    return np.where(np.isfinite(z) & (z > 0), z, 0).astype(np.float32)


def read_disparity(path, what: str = "--raw-disp") -> np.ndarray:
    """Raw disparity (px, 0 = hole) from EXR / PFM / ``.npy`` -> (H, W) float32."""

    p = need_file(path, what)
    suf = p.suffix.lower()
    if suf == ".exr":
        d = decode_exr(p)
    elif suf == ".pfm":
        d = decode_pfm(p)
    elif suf == ".npy":
        d = read_npy_image(p, what)
    else:
        raise ConfigError(
            f"{what}: {p}: unsupported disparity file {suf!r}; allowed: .exr, .pfm, .npy"
        )
    d = np.asarray(d, np.float32)
    if d.ndim == 3:
        d = d[..., 0]
    return np.where(np.isfinite(d) & (d > 0), d, 0).astype(np.float32)


def write_depth_png(path, depth_m: np.ndarray, depth_scale: float = DEFAULT_DEPTH_SCALE) -> None:
    """(H, W) metres -> 16-bit PNG in ``depth_scale`` units (RealSense mm), 0 = no depth; values
    beyond 65535 units are written as 0 (out of range). Atomic."""

    q = np.rint(np.asarray(depth_m, np.float64) / depth_scale)
    q = np.where(np.isfinite(q) & (q > 0) & (q <= 65535), q, 0).astype(np.uint16)
    write_png(path, q)
