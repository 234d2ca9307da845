"""Real captures in RealSense conventions: find them in folders or by file stem, load and check
them, with one clear error naming the file for anything wrong.

A capture is one frame of a real active-stereo camera:

* ``{stem}_ir_l.png``, ``{stem}_ir_r.png``: the left and right IR images, 8-bit grey (1 channel,
  or 3 equal channels as the D3RoMa authors save them). ``_ir_left``/``_ir_right``,
  ``_infrared_1``/``_infrared_2`` and ``_left``/``_right`` are accepted too.
* ``{stem}_depth.png``: the sensor's own depth, 16-bit, registered to the left IR camera, in
  depth units of ``depth_scale`` metres (the intrinsics' ``depth_scale``, ``--depth-scale``, or
  millimetres).
* optional ``{stem}_rgb.png`` (or ``_color.png``) and ``{stem}_raw_disparity.png``; unused by
  the calibration but recorded.
* intrinsics: ``{stem}_intrinsics.{json,yaml,yml,txt}``, else one ``intrinsics.{txt,json,yaml,yml}``
  (or ``camera.*``) in the folder, else ``--intrinsics FILE``. Text is the saved output of
  ``rs-enumerate-devices -c`` (every resolution listed: the IR stream at the image size is
  taken); JSON/YAML as ``hiss_gen.format.realsense.intrinsics_from_dict`` reads.

The D3RoMa authors' layout for real captures (one folder of ``NNNN_ir_l.png``, ``NNNN_ir_r.png``,
``NNNN_depth.png``, optional ``NNNN_rgb.png`` / ``NNNN_raw_disparity.png`` and one
``intrinsics.txt``) works as it is: each ``NNNN`` is a capture.

A CAPTURE argument ending in ``.bag`` is a RealSense recording (realsense-viewer / ``rs-record``;
read by :mod:`hiss_gen.format.bag`, the optional ``bag`` extra): up to ``bag_frames``
(:data:`hiss_gen.format.bag.DEFAULT_MAX_FRAMES`, 10) of its frames with a left IR, right IR and
depth image, evenly spaced over the recording, each a capture named ``{bag stem}_{index}``
(index: the frame's place among the recording's matched frames, from 0). Intrinsics, baseline and
depth units are the recorded ones; ``--intrinsics`` replaces the intrinsics and baseline,
``--depth-scale`` the depth units. Frames whose depth has no valid pixel are left out.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from hiss_gen.format.realsense import (
    StereoIntrinsics,
    load_intrinsics,
    read_depth,
    read_ir,
    write_depth_png,
)
from hiss_gen.options import add_options, bounded
from hiss_gen.errors import ConfigError
from hiss_gen.format.bag import DEFAULT_MAX_FRAMES, RealSenseBag, is_bag
from hiss_gen.format.codecs import write_png
from hiss_gen.io import atomic_write_text

#: Accepted suffixes per role, in order of preference.
ROLE_SUFFIXES: dict[str, tuple[str, ...]] = {
    "ir_l": ("_ir_l", "_ir_left", "_infrared_1", "_left"),
    "ir_r": ("_ir_r", "_ir_right", "_infrared_2", "_right"),
    "depth": ("_depth",),
    "rgb": ("_rgb", "_color"),
    "raw_disparity": ("_raw_disparity",),
}
_INTR_NAMES = ("intrinsics", "camera")
_INTR_EXT = (".txt", ".json", ".yaml", ".yml")


@dataclass(frozen=True)
class Capture:
    """One real frame.

    ``ir_l``, ``ir_r``: (H, W) uint8; ``depth``: (H, W) float32 metres in the left IR camera, 0 =
    no depth; ``intr``: the left IR intrinsics and baseline at (W, H); ``files``: role -> path;
    ``sha256``: file name -> hex digest of every file used (so a calibration names its inputs)."""

    name: str
    ir_l: np.ndarray
    ir_r: np.ndarray
    depth: np.ndarray
    intr: StereoIntrinsics
    files: dict[str, Path] = field(default_factory=dict)
    sha256: dict[str, str] = field(default_factory=dict)

    @property
    def disparity(self) -> np.ndarray:
        """(H, W) float32 disparity of the sensor's depth, px: fx * b / z (0 = no depth)."""
        z = self.depth.astype(np.float64)
        return np.where(z > 0, self.intr.fxb / np.where(z > 0, z, 1.0), 0.0).astype(np.float32)


def _role_of(path: Path) -> tuple[str, str] | None:
    """(stem, role) of a capture file name, or None."""
    if path.suffix.lower() != ".png":
        return None
    base = path.stem
    for role, sufs in ROLE_SUFFIXES.items():
        for suf in sufs:
            if base.lower().endswith(suf) and len(base) > len(suf):
                return base[: -len(suf)], role
    return None


def _files_of_stem(folder: Path, stem: str) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for role, sufs in ROLE_SUFFIXES.items():
        for suf in sufs:
            p = folder / f"{stem}{suf}.png"
            if p.is_file():
                out[role] = p
                break
    return out


def _intrinsics_file(folder: Path, stem: str) -> Path | None:
    for ext in _INTR_EXT:
        p = folder / f"{stem}_intrinsics{ext}"
        if p.is_file():
            return p
    for name in _INTR_NAMES:
        for ext in _INTR_EXT:
            p = folder / f"{name}{ext}"
            if p.is_file():
                return p
    return None


def find_captures(paths, intrinsics=None) -> list[tuple[str, dict[str, Path], Path | None]]:
    """Resolve CAPTURE arguments (folders or file stems) to ``(name, files, intrinsics_path)``
    per capture, sorted by name within a folder. Raises ConfigError naming the path when a
    folder holds no capture, a stem matches no file, or a capture lacks a required file."""
    found: list[tuple[str, dict[str, Path], Path | None]] = []
    for arg in paths:
        p = Path(arg)
        if is_bag(p) and not p.is_dir():
            raise ConfigError(
                f"{p}: a RealSense recording (.bag) holds many frames; load it with "
                "load_captures (or hiss_gen.format.bag.RealSenseBag)"
            )
        if p.is_dir():
            stems = sorted({r[0] for f in p.iterdir() if f.is_file() and (r := _role_of(f))})
            if not stems:
                have = sorted(f.name for f in p.iterdir())[:6]
                raise ConfigError(
                    f"{p}: no capture found (expected STEM_ir_l.png, STEM_ir_r.png and "
                    f"STEM_depth.png; the folder holds {', '.join(have) or 'nothing'})"
                )
            items = [(p, s) for s in stems]
        else:
            # a stem: "dir/0001" (or one of its files, "dir/0001_ir_l.png")
            role = _role_of(p)
            stem = role[0] if role else p.name
            if not p.parent.is_dir():
                raise ConfigError(f"{p}: no such capture folder or file stem")
            items = [(p.parent, stem)]
        for folder, stem in items:
            files = _files_of_stem(folder, stem)
            if not files:
                raise ConfigError(
                    f"{p}: neither a capture folder nor the stem of capture files "
                    f"(expected {folder / stem}_ir_l.png, _ir_r.png and _depth.png)"
                )
            for role in ("ir_l", "ir_r", "depth"):
                if role not in files:
                    want = " or ".join(f"{stem}{s}.png" for s in ROLE_SUFFIXES[role])
                    raise ConfigError(
                        f"{folder / stem}: capture has no {role.replace('_', ' ')} image "
                        f"(looked for {want} in {folder})"
                    )
            intr = Path(intrinsics) if intrinsics is not None else _intrinsics_file(folder, stem)
            if intr is None:
                raise ConfigError(
                    f"{folder / stem}: no intrinsics (looked for {stem}_intrinsics.* and "
                    f"intrinsics.{{txt,json,yaml}} in {folder}); pass --intrinsics FILE "
                    "(JSON/YAML or the saved output of `rs-enumerate-devices -c`)"
                )
            name = f"{folder.name}/{stem}" if len(items) > 1 or p.is_dir() else stem
            found.append((name, files, intr))
    return found


def _sha(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:  # in pieces: a recording can be gigabytes
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def load_capture(
    name: str, files: dict[str, Path], intrinsics: Path, depth_scale: float | None = None
) -> Capture:
    """Read and check one capture (see the module docstring). Errors name the file: an
    unreadable or corrupt PNG, a colour IR image, an 8-bit depth image, left and right (or
    depth) sizes that differ, intrinsics of another resolution."""
    ir_l = read_ir(files["ir_l"], "left IR")
    ir_r = read_ir(files["ir_r"], "right IR")
    if ir_r.shape != ir_l.shape:
        raise ConfigError(
            f"{files['ir_r']}: right IR is {ir_r.shape[1]}x{ir_r.shape[0]} but the left "
            f"IR {files['ir_l'].name} is {ir_l.shape[1]}x{ir_l.shape[0]}; a rectified "
            "pair has one size"
        )
    h, w = ir_l.shape
    intr = load_intrinsics(intrinsics, w, h, exact=True)
    scale = depth_scale if depth_scale is not None else intr.depth_scale
    if not scale > 0:
        raise ConfigError(f"--depth-scale must be > 0 (metres per depth unit), got {scale}")
    depth = read_depth(files["depth"], scale, "sensor depth")
    if depth.shape != ir_l.shape:
        raise ConfigError(
            f"{files['depth']}: depth is {depth.shape[1]}x{depth.shape[0]} but the IR "
            f"images are {w}x{h}; the depth must be registered to the left IR camera "
            "at its resolution (rs2::align to infrared 1, or the depth stream as is)"
        )
    if not (depth > 0).any():
        raise ConfigError(f"{files['depth']}: the depth image has no valid pixel (all 0)")
    used = dict(files)
    used["intrinsics"] = intrinsics
    sha = {str(p.name): _sha(p) for p in used.values()}
    return Capture(name=name, ir_l=ir_l, ir_r=ir_r, depth=depth, intr=intr, files=used, sha256=sha)


def load_bag_captures(
    path,
    intrinsics=None,
    depth_scale: float | None = None,
    max_frames: int | None = DEFAULT_MAX_FRAMES,
) -> list[Capture]:
    """The captures of one RealSense recording (see the module docstring): up to ``max_frames``
    evenly spaced frames, named ``{stem}_{index}``. Errors name the file."""
    path = Path(path)
    with RealSenseBag(path, intrinsics=intrinsics, depth_scale=depth_scale) as bag:
        frames = [bag.frame(i) for i in bag.select(max_frames)]
        intr = bag.intr
    kept = [f for f in frames if (f.depth > 0).any()]
    if not kept:
        raise ConfigError(
            f"{path}: the depth of the {len(frames)} selected frame(s) has no valid pixel "
            "(all 0); was the depth stream (or the emitter) off?"
        )
    files = {"bag": path}
    if intrinsics is not None:
        files["intrinsics"] = Path(intrinsics)
    sha = {p.name: _sha(p) for p in files.values()}
    return [
        Capture(
            name=f"{bag.name}_{f.index}",
            ir_l=f.ir_l,
            ir_r=f.ir_r,
            depth=f.depth,
            intr=replace(intr, depth_scale=f.depth_scale),
            files=dict(files),
            sha256=dict(sha),
        )
        for f in kept
    ]


def load_captures(
    paths,
    intrinsics=None,
    depth_scale: float | None = None,
    bag_frames: int | None = DEFAULT_MAX_FRAMES,
) -> list[Capture]:
    """All captures named by ``paths`` (folders, stems or ``.bag`` recordings), loaded and
    checked, in the order given; at least one. Every argument is resolved before any is read."""
    paths = list(paths)
    plan: list[tuple[str, object]] = []
    for arg in paths:
        if is_bag(arg) and not Path(arg).is_dir():
            if not Path(arg).is_file():
                raise ConfigError(f"{arg}: no such RealSense recording (.bag file)")
            plan.append(("bag", Path(arg)))
        else:
            plan.extend(("files", x) for x in find_captures([arg], intrinsics))
    if not plan:
        raise ConfigError(
            "no capture given (pass folders or file stems of real captures, or "
            "RealSense recordings (.bag))"
        )
    if depth_scale is not None and not depth_scale > 0:
        raise ConfigError(f"--depth-scale must be > 0 (metres per depth unit), got {depth_scale}")
    out: list[Capture] = []
    for kind, item in plan:
        if kind == "bag":
            out.extend(load_bag_captures(item, intrinsics, depth_scale, bag_frames))
        else:
            out.append(load_capture(*item, depth_scale))
    return out


def write_capture(
    folder,
    stem: str,
    ir_l: np.ndarray,
    ir_r: np.ndarray,
    depth_m: np.ndarray,
    intr: StereoIntrinsics,
    three_channel: bool = True,
) -> None:
    """Write a capture in the D3RoMa authors' real-capture layout (3-channel grey IR PNGs,
    16-bit mm depth) and an ``intrinsics.json`` beside it: how tests and benches make
    captures from renders. Atomic writes."""
    import json

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for suf, img in (("_ir_l", ir_l), ("_ir_r", ir_r)):
        write_png(folder / f"{stem}{suf}.png", np.dstack([img] * 3) if three_channel else img)
    write_depth_png(folder / f"{stem}_depth.png", depth_m, intr.depth_scale)
    d = {
        k: getattr(intr, k)
        for k in ("width", "height", "fx", "fy", "cx", "cy", "baseline", "depth_scale")
    }
    atomic_write_text(folder / "intrinsics.json", json.dumps(d, indent=1) + "\n")


@dataclass
class CaptureOptions:
    """How the capture reader reads every capture of a command (``hiss-gen calibrate`` and
    ``realism``, ``d3roma-eval --real``): one definition of ``--intrinsics`` and
    ``--depth-scale``."""

    intrinsics: str | None = None
    """Intrinsics file for every capture (JSON/YAML or saved `rs-enumerate-devices -c` output)
    (default: found beside the captures)."""
    depth_scale: float | None = bounded(None, gt=0, le=1)
    """Metres per depth unit (default: the intrinsics' depth_scale, else 0.001 = mm)."""


def add_capture_args(parser) -> None:
    """Add the :class:`CaptureOptions` (``--intrinsics``, ``--depth-scale``) to ``parser``."""
    add_options(parser, CaptureOptions)
