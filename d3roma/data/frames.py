"""Frame readers. A *frame* is a dict of numpy arrays in native resolution:

=============  ====================  =============================================================
key            type / shape          meaning
=============  ====================  =============================================================
``left``       uint8 (H, W)          left IR (or grey left image for SceneFlow)
``right``      uint8 (H, W)          right IR
``rgb``        uint8 (H, W, 3)       colour image registered to the left IR (only if requested):
                                     ``color_ir.png``, or ``color.png`` where the colour camera
                                     is the left IR camera (see :func:`registered_color_name`)
``disp``       float32 (H, W)        GT disparity, px; 0 where no GT
``raw``        float32 (H, W)        raw sensor / SGM disparity, px; 0 = hole
``valid``      bool (H, W)           GT usable: depth within [min_depth, max_depth], disp finite > 0
``depth``      float32 (H, W)        GT depth, m (absent for SceneFlow)
``fxb``        float                 fx * baseline (px * m); depth = fxb / disp
``min_depth``  float                 camera range used for ``valid`` (m)
``max_depth``  float
``key``        str                   unique frame id within its source
``source``     str                   source path
``meta``       dict                  meta.json (or {} )
=============  ====================  =============================================================

Three on-disk layouts are read (see :mod:`hiss_gen.format.schema`): webdataset shards
(``{split}-NNNNNN.tar``, member names ``ir_l.png`` ...), our folder layout, and the published
HISS folder layout (``{root}/{split}/**/*depth.exr`` with sibling names), plus SceneFlow
(``frames_*pass/.../left/*.png``, ``disparity/.../left/*.pfm``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hiss_gen.errors import HissError, unknown_name
from hiss_gen.format.codecs import decode_exr_single, decode_grey, decode_pfm, decode_png
from hiss_gen.format.schema import FOLDER_FILES, META_FILE, META_MEMBER, SHARD_MEMBERS
from hiss_gen.format.shards import ShardError, ShardReader
from d3roma.data.raw import sgbm_disparity
from hiss_gen.format.meta import color_is_left_ir

#: The published HISS camera (used when a frame has no meta.json).
HISS_FX, HISS_BASELINE = 446.31, 0.055
HISS_MIN_DEPTH, HISS_MAX_DEPTH = 0.2, 5.0
#: FlyingThings3D / SceneFlow nominal focal length and baseline ("1 unit").
SCENEFLOW_FXB = 1050.0 * 1.0

#: Shard members a training frame needs: each entry is a tuple of alternatives.
REQUIRED_MEMBERS = ((SHARD_MEMBERS["ir_l"],), (SHARD_MEMBERS["ir_r"],),
                    (SHARD_MEMBERS["depth"], SHARD_MEMBERS["disp"]),
                    (SHARD_MEMBERS["raw_disp"], SHARD_MEMBERS["raw_depth"]), (META_MEMBER,))


class DataError(HissError, ValueError):
    """Unreadable or incomplete data (names the file / shard, the frame key and what is wrong)."""


#: The colour image registered to the left IR camera (hiss-gen writes it beside ``color.png``).
REGISTERED_COLOR = SHARD_MEMBERS["color_ir"]
UNREGISTERED_COLOR = SHARD_MEMBERS["color"]


def registered_color_name(present, meta: dict | None, *, where: str) -> str:
    """Which colour file an RGB-conditioned mode reads: ``color_ir.png`` (the colour image warped
    into the left IR camera by hiss-gen) when ``present(name)`` says it is there, else
    ``color.png`` when it is registered already: the frame's meta.json says the colour camera is
    the left IR camera (``color_x`` 0, same intrinsics; the ``hiss`` rig), or there is no
    meta.json (the published HISS layout, whose colour camera is the left one).

    Raises DataError naming the file ``where + name`` otherwise: a ``color.png`` of a colour camera
    beside the IR camera (another position and field of view) would feed the model colour that
    does not line up with the IR and the depth."""
    if present(REGISTERED_COLOR):
        return REGISTERED_COLOR
    if not present(UNREGISTERED_COLOR):
        raise DataError(f"{where}{REGISTERED_COLOR}: missing (and no {UNREGISTERED_COLOR}); rgb "
                        "conditioning needs the colour image registered to the left IR camera")
    cam = (meta or {}).get("camera") if meta else None
    if not meta or not isinstance(cam, dict) or "color" not in cam:
        return UNREGISTERED_COLOR  # published HISS frames: colour camera = left IR camera

    try:
        same = color_is_left_ir(cam, cam["color"], float(cam.get("color_x", 0.0)))
    except (KeyError, TypeError, ValueError):
        same = False
    if same:
        return UNREGISTERED_COLOR
    col = cam.get("color") or {}
    raise DataError(
        f"{where}{UNREGISTERED_COLOR}: not registered to the left IR camera (camera "
        f"{cam.get('name', '?')!r}: colour camera at color_x = {cam.get('color_x')} m, "
        f"{col.get('width')}x{col.get('height')} fx {col.get('fx')}, left IR {cam.get('width')}x"
        f"{cam.get('height')} fx {cam.get('fx')}), and {where}{REGISTERED_COLOR} is missing. rgb "
        f"conditioning needs the registered image: re-render the dataset with this hiss-gen "
        f"(`hiss-gen render` writes *_{REGISTERED_COLOR}, the colour image warped into the left IR "
        f"camera, and *_color_ir_mask.png), or render with `--camera hiss` (colour camera at the "
        f"left IR camera)")


def _safe_div(num: float, den: np.ndarray) -> np.ndarray:
    out = np.zeros_like(den, dtype=np.float32)
    ok = np.isfinite(den) & (den > 0)
    out[ok] = num / den[ok]
    return out


def _clean(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, np.float32)
    return np.where(np.isfinite(a) & (a > 0), a, 0.0).astype(np.float32)


def camera_from_meta(meta: dict, *, fxb: float = 0.0, min_depth: float = 0.0,
                     max_depth: float = 0.0) -> tuple[float, float, float]:
    """``(fxb, min_depth, max_depth)`` from meta.json's ``camera`` (HISS defaults when absent);
    non-zero arguments override."""
    cam = meta.get("camera", {}) if meta else {}
    f = fxb or float(cam.get("fx", HISS_FX)) * float(cam.get("baseline", HISS_BASELINE))
    lo = min_depth or float(cam.get("min_depth", HISS_MIN_DEPTH))
    hi = max_depth or float(cam.get("max_depth", HISS_MAX_DEPTH))
    return f, lo, hi


def assemble_frame(*, left, right, rgb=None, depth=None, disp=None, raw_disp=None, raw_depth=None,
                   meta=None, key="", source="", fxb=0.0, min_depth=0.0, max_depth=0.0) -> dict:
    """Build a frame dict (see module doc) from decoded arrays; derives disparity from depth (or
    depth from disparity), raw disparity from raw depth, and the validity mask."""
    meta = meta or {}
    f, lo, hi = camera_from_meta(meta, fxb=fxb, min_depth=min_depth, max_depth=max_depth)
    if depth is None and disp is None:
        raise DataError(f"{source}: frame {key!r} has neither depth nor disparity")
    if disp is None:
        depth = _clean(depth)
        disp = _safe_div(f, depth)
    else:
        disp = _clean(disp)
        depth = _clean(depth) if depth is not None else _safe_div(f, disp)
    if raw_disp is None:
        if raw_depth is None:
            raise DataError(f"{source}: frame {key!r} has neither raw disparity nor raw depth")
        raw_disp = _safe_div(f, _clean(raw_depth))
    raw = _clean(raw_disp)
    valid = (disp > 0) & (depth >= lo) & (depth <= hi)
    frame = {"left": left, "right": right, "disp": disp, "raw": raw, "valid": valid,
             "depth": depth, "fxb": float(f), "min_depth": float(lo), "max_depth": float(hi),
             "key": key, "source": str(source), "meta": meta}
    if rgb is not None:
        frame["rgb"] = rgb
    h, w = left.shape[:2]
    for k in ("right", "disp", "raw", "rgb"):
        if k in frame and frame[k].shape[:2] != (h, w):
            raise DataError(f"{source}: frame {key!r}: {k} is {frame[k].shape[:2]}, left is {(h, w)}")
    return frame


# --------------------------------------------------------------------------------- shard frames
def check_members(members: dict, *, where: str, key: str, need_rgb: bool = False) -> None:
    """Raise DataError naming the shard, frame key and missing member(s) of an incomplete sample."""
    missing = [" or ".join(alts) for alts in REQUIRED_MEMBERS if not any(a in members for a in alts)]
    if need_rgb and REGISTERED_COLOR not in members and UNREGISTERED_COLOR not in members:
        missing.append(f"{REGISTERED_COLOR} (needed by rgb conditioning)")
    if missing:
        have = sorted(k for k in members if not k.startswith("__"))
        raise DataError(f"{where}: sample {key!r} lacks required member(s) {', '.join(missing)} "
                        f"(has: {', '.join(have)})")
    if need_rgb:
        _shard_color_member(members, where=where, key=key)


def _shard_color_member(members: dict, *, where: str, key: str) -> str:
    """The colour member rgb conditioning reads (:func:`registered_color_name`)."""
    try:
        meta = json.loads(members[META_MEMBER]) if META_MEMBER in members else {}
    except ValueError:
        meta = {}
    return registered_color_name(lambda n: n in members, meta, where=f"{where}: {key}.")


def decode_shard_sample(members: dict, *, where: str = "", need_rgb: bool = False,
                        fxb: float = 0.0, min_depth: float = 0.0, max_depth: float = 0.0) -> dict:
    """Decode one webdataset sample (``{"__key__": str, "ir_l.png": bytes, ...}``) to a frame.
    Only members needed for training are decoded (colour only if ``need_rgb``)."""
    key = members.get("__key__", "?")
    check_members(members, where=where, key=key, need_rgb=need_rgb)

    def dec(name, fn):
        if name not in members:
            return None
        try:
            return fn(members[name])
        except Exception as e:
            raise DataError(f"{where}: sample {key!r}: member {name} does not decode: {e}") from e

    meta = dec(META_MEMBER, json.loads)
    arrays = {k: dec(SHARD_MEMBERS[k], decode_exr_single) for k in ("depth", "disp", "raw_disp", "raw_depth")}
    left, right = dec(SHARD_MEMBERS["ir_l"], decode_grey), dec(SHARD_MEMBERS["ir_r"], decode_grey)
    rgb = dec(_shard_color_member(members, where=where, key=key), decode_png) if need_rgb else None
    try:
        return assemble_frame(left=left, right=right, rgb=rgb, **arrays, meta=meta, key=key, source=where,
                              fxb=fxb, min_depth=min_depth, max_depth=max_depth)
    except DataError:
        raise
    except Exception as e:
        raise DataError(f"{where}: sample {key!r} does not decode: {e}") from e


def iter_shard_members(path):
    """Raw samples of one tar shard, in file order: dicts ``{"__key__", member: bytes}`` (read by
    :class:`hiss_gen.format.shards.ShardReader`; a broken tar or an unsafe member name is a
    DataError naming the shard)."""
    try:
        for key, members in ShardReader(path):
            yield {"__key__": key, **members}
    except ShardError as e:
        raise DataError(str(e)) from None


# -------------------------------------------------------------------------------- folder frames
class FolderFrames:
    """Our folder layout and the published HISS layout: frames found by globbing
    ``{root}/{split}/**/*depth.exr``; siblings by replacing ``depth.exr`` with ``ir_l.png``,
    ``ir_r.png``, ``color.png``, ``disp.exr``, ``rawDisp.exr`` (ours) or ``simDepthImage.exr``
    (raw depth, m), ``meta.json`` (ours; HISS camera defaults otherwise).

    ``keys[i]`` is the frame prefix relative to the split folder, e.g. ``"scene/table/0003"``.
    RGB conditioning reads ``color_ir.png`` (``color.png`` only where it is registered already,
    see :func:`registered_color_name`).
    """

    kind = "folders"

    def __init__(self, root, split: str = "train", *, skip_words=(), fxb: float = 0.0,
                 min_depth: float = 0.0, max_depth: float = 0.0):
        self.root = Path(root)
        self.split = split
        self.base = self.root / split
        if not self.base.is_dir():
            raise DataError(f"{self.root}: no split folder {split!r} (have: "
                            f"{', '.join(sorted(p.name for p in self.root.iterdir() if p.is_dir())) or 'nothing'})")
        files = sorted(p for p in self.base.rglob("*depth.exr")
                       if not p.name.endswith(("raw_depth.exr", "simDepthImage.exr")))
        if skip_words:
            files = [p for p in files if not any(w in str(p) for w in skip_words)]
        self.prefixes = [str(p)[: -len("depth.exr")] for p in files]
        self.keys = [str(Path(p).relative_to(self.base)).rstrip("_") for p in self.prefixes]
        self.fxb, self.min_depth, self.max_depth = fxb, min_depth, max_depth

    def __len__(self) -> int:
        return len(self.prefixes)

    def load(self, i: int, *, need_rgb: bool = False) -> dict:
        """Decode frame ``i`` (see module doc)."""
        pre = self.prefixes[i]
        f = {k: Path(pre + FOLDER_FILES[k]) for k in ("ir_l", "ir_r", "depth", "disp", "raw_disp", "raw_depth")}
        meta_p = Path(pre + META_FILE)
        missing = [FOLDER_FILES[k] for k in ("ir_l", "ir_r") if not f[k].is_file()]
        if not (f["raw_disp"].is_file() or f["raw_depth"].is_file()):
            missing.append(f"{FOLDER_FILES['raw_disp']} or {FOLDER_FILES['raw_depth']}")
        if missing:
            raise DataError(f"{pre}depth.exr: frame lacks sibling(s) {', '.join(missing)}")
        try:
            meta = json.loads(meta_p.read_text()) if meta_p.is_file() else {}
        except ValueError as e:
            raise DataError(f"{meta_p}: not valid JSON: {e}") from e
        color = registered_color_name(lambda n: Path(pre + n).is_file(), meta, where=pre) if need_rgb else None
        has_raw_disp = f["raw_disp"].is_file()
        try:
            return assemble_frame(
                left=decode_grey(f["ir_l"]), right=decode_grey(f["ir_r"]),
                rgb=decode_png(pre + color) if need_rgb else None,
                depth=decode_exr_single(f["depth"]),
                disp=decode_exr_single(f["disp"]) if f["disp"].is_file() else None,
                raw_disp=decode_exr_single(f["raw_disp"]) if has_raw_disp else None,
                raw_depth=decode_exr_single(f["raw_depth"]) if not has_raw_disp else None,
                meta=meta, key=self.keys[i], source=str(self.root), fxb=self.fxb,
                min_depth=self.min_depth, max_depth=self.max_depth)
        except DataError:
            raise
        except Exception as e:
            raise DataError(f"{pre}depth.exr: frame does not decode: {e}") from e


# ----------------------------------------------------------------------------------- SceneFlow
class SceneFlowFrames:
    """SceneFlow-format stereo pairs: ``{root}/frames_{clean|final}pass/**/left/NNNN.png`` with
    ``right/`` beside it and GT ``{root}/disparity/**/left/NNNN.pfm``. Raw disparity comes from
    ``raw_dir`` (PFMs mirroring ``disparity/``) or is computed with OpenCV SGBM. Images are
    converted to grey for the IR channels; ``rgb`` is the left colour image. ``split`` selects a
    path component (``TRAIN`` / ``TEST``, case-insensitive) when the tree has one."""

    kind = "sceneflow"

    def __init__(self, root, split: str = "train", *, raw_dir: str = "", fxb: float = 0.0,
                 max_disp: float = 256.0, skip_words=()):
        self.root = Path(root)
        lefts = sorted(p for p in self.root.glob("frames_*pass/**/left/*.png"))
        if not lefts:
            raise DataError(f"{self.root}: no SceneFlow frames (frames_*pass/**/left/*.png)")
        sp = split.lower()
        with_split = [p for p in lefts if sp in (c.lower() for c in p.parts)]
        if with_split or any(c.lower() in ("train", "test") for p in lefts[:1] for c in p.parts):
            lefts = with_split
        if skip_words:
            lefts = [p for p in lefts if not any(w in str(p) for w in skip_words)]
        self.lefts = lefts
        self.keys = [str(p.relative_to(self.root).with_suffix("")) for p in lefts]
        self.raw_dir = Path(raw_dir) if raw_dir else None
        self.fxb = fxb or SCENEFLOW_FXB
        self.max_disp = max_disp

    def __len__(self) -> int:
        return len(self.lefts)

    def _disp_path(self, left: Path, root: Path) -> Path:
        rel = left.relative_to(self.root)
        return root.joinpath("disparity", *rel.parts[1:]).with_suffix(".pfm") if root == self.root \
            else root.joinpath(*rel.parts[1:]).with_suffix(".pfm")

    def load(self, i: int, *, need_rgb: bool = False) -> dict:
        """Decode pair ``i``; ``valid`` = finite GT disparity in (0, max_disp]."""
        import cv2


        lp = self.lefts[i]
        rp = lp.parent.parent / "right" / lp.name
        dp = self._disp_path(lp, self.root)
        for p in (rp, dp):
            if not p.is_file():
                raise DataError(f"{lp}: SceneFlow pair lacks {p}")
        rgb = decode_png(lp)
        rgb_r = decode_png(rp)
        left = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY) if rgb.ndim == 3 else rgb
        right = cv2.cvtColor(rgb_r, cv2.COLOR_RGB2GRAY) if rgb_r.ndim == 3 else rgb_r
        disp = np.abs(decode_pfm(dp))
        if self.raw_dir is not None:
            rawp = self._disp_path(lp, self.raw_dir)
            if not rawp.is_file():
                raise DataError(f"{lp}: raw disparity {rawp} is missing (--data ...:raw_dir)")
            raw = decode_pfm(rawp)
        else:
            raw = sgbm_disparity(left, right, num_disp=int(self.max_disp))
        disp = _clean(disp)
        frame = {"left": left, "right": right, "disp": disp, "raw": _clean(raw),
                 "valid": (disp > 0) & (disp <= self.max_disp), "fxb": float(self.fxb),
                 "min_depth": 0.0, "max_depth": float("inf"), "key": self.keys[i],
                 "source": str(self.root), "meta": {}}
        frame["depth"] = _safe_div(self.fxb, disp)
        if need_rgb:
            frame["rgb"] = rgb if rgb.ndim == 3 else np.repeat(rgb[..., None], 3, -1)
        return frame


# ------------------------------------------------------------------------------------- shards
class ShardFrames:
    """WebDataset shards ``{root}/{split}-NNNNNN.tar`` (``root`` may also be the dataset root
    containing ``shards/``). ``shards`` lists the tar paths in name order."""

    kind = "shards"

    def __init__(self, root, split: str = "train", *, fxb: float = 0.0, min_depth: float = 0.0,
                 max_depth: float = 0.0, skip_words=()):
        root = Path(root)
        if (root / "shards").is_dir() and not list(root.glob("*.tar")):
            root = root / "shards"
        self.root = root
        self.split = split
        self.shards = sorted(str(p) for p in root.glob(f"{split}-*.tar"))
        if not self.shards:
            have = sorted({p.name.rsplit("-", 1)[0] for p in root.glob("*.tar")})
            raise DataError(f"{root}: no shards for split {split!r} ({split}-*.tar); "
                            f"splits present: {', '.join(have) or 'none'}")
        self.fxb, self.min_depth, self.max_depth = fxb, min_depth, max_depth
        self.skip_words = tuple(skip_words)

    def iter_members(self, shard: str):
        """Raw samples of one shard (skip_words applied to the key)."""
        for s in iter_shard_members(shard):
            if self.skip_words and any(w in s["__key__"] for w in self.skip_words):
                continue
            yield s

    def decode(self, members: dict, shard: str = "", *, need_rgb: bool = False) -> dict:
        """Decode one raw sample of ``shard`` (see :func:`decode_shard_sample`)."""
        return decode_shard_sample(members, where=shard or str(self.root), need_rgb=need_rgb,
                                   fxb=self.fxb, min_depth=self.min_depth, max_depth=self.max_depth)

    def iter_frames(self, *, need_rgb: bool = False):
        """All frames of the split in shard / file order (deterministic)."""
        for sh in self.shards:
            for s in self.iter_members(sh):
                yield self.decode(s, sh, need_rgb=need_rgb)


# ------------------------------------------------------------------------------------ discovery
def detect_kind(path) -> str:
    """``shards`` | ``folders`` | ``sceneflow`` for a data directory (DataError if none fits)."""
    p = Path(path)
    if not p.exists():
        raise DataError(f"--data: {p} does not exist")
    if not p.is_dir():
        raise DataError(f"--data: {p} is not a directory")
    if list(p.glob("*.tar")) or list(p.glob("shards/*.tar")):
        return "shards"
    if list(p.glob("frames_*pass")):
        return "sceneflow"
    if any(p.glob("*/**/*depth.exr")):
        return "folders"
    raise DataError(f"--data: {p} holds no shards (*.tar), no HISS/our folder frames "
                    "(*/**/*depth.exr) and no SceneFlow tree (frames_*pass/)")


def open_source(path, kind: str = "auto", split: str = "train", **kw):
    """Open a data source: :class:`ShardFrames`, :class:`FolderFrames` or :class:`SceneFlowFrames`.

    ``kind``: ``auto`` | ``shards`` | ``folders`` | ``hiss`` (same reader as folders) |
    ``sceneflow``. ``kw``: ``fxb``, ``min_depth``, ``max_depth``, ``skip_words``, ``raw_dir``
    (SceneFlow), passed on where they apply.
    """
    if kind == "auto":
        kind = detect_kind(path)
    elif not Path(path).is_dir():
        raise DataError(f"--data: {path} does not exist or is not a directory")
    kw = {k: v for k, v in kw.items() if v not in (None, "")}
    if kw.get("raw_dir") and kind != "sceneflow":  # given for nothing: say so, do not ignore it
        raise DataError(f"--sceneflow-raw {kw['raw_dir']}: only for SceneFlow sources; --data {path} is {kind}")
    if kw.get("raw_dir") and not Path(kw["raw_dir"]).is_dir():
        raise DataError(f"--sceneflow-raw: {kw['raw_dir']} does not exist or is not a directory")
    if kind == "shards":
        return ShardFrames(path, split, **kw)
    if kind in ("folders", "hiss"):
        return FolderFrames(path, split, **kw)
    if kind == "sceneflow":
        kw.pop("min_depth", None)
        kw.pop("max_depth", None)
        return SceneFlowFrames(path, split, **kw)

    raise unknown_name("data kind", kind, ("auto", "shards", "folders", "hiss", "sceneflow"), "--data")


def iter_frames(source, *, need_rgb: bool = False):
    """All frames of an opened source in deterministic order (numpy frame dicts)."""
    if isinstance(source, ShardFrames):
        yield from source.iter_frames(need_rgb=need_rgb)
    else:
        for i in range(len(source)):
            yield source.load(i, need_rgb=need_rgb)
