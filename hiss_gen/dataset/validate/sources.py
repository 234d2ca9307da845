"""Where frames come from: folder-layout frames and shard samples, read (and hashed against
the manifest) and handed to :func:`hiss_gen.dataset.validate.frame.check_frame`. Each task
returns a small result dict per frame (problems, statistics, info, optional thumbnail), so the
parent's memory does not grow with the dataset."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np

from hiss_gen.dataset.contact import thumbnail_row
from hiss_gen.dataset.validate.frame import check_frame
from hiss_gen.dataset.validate.kinds import Problem
from hiss_gen.dataset.validate.options import ValidateOptions
from hiss_gen.format.codecs import CodecError, decode_file
from hiss_gen.format.schema import (
    FOLDER_FILES,
    META_MEMBER,
    MEMBER_KEYS,
    OBJECT_CLASSES,
    REQUIRED_KEYS,
    SHARD_MEMBERS,
)
from hiss_gen.format.shards import SHARD_RE, ShardError, ShardReader

#: the infix of every temp file of an atomic write (``x.tmp123.png``, ``train-000000.tar.tmpab``)
TMP_RE = re.compile(r"\.tmp")


def _thumb(frame: dict, meta: dict, opts: ValidateOptions) -> np.ndarray | None:
    try:
        return thumbnail_row(frame, meta, opts.thumb_width)
    except Exception:
        return None


def _frame_info(meta: dict, split_at: str) -> dict:
    objs = meta.get("objects", {}) if isinstance(meta.get("objects"), dict) else {}
    per = dict.fromkeys(OBJECT_CLASSES, 0)
    for o in objs.values():
        if isinstance(o, dict) and o.get("cls") in per:
            per[o["cls"]] += 1
    cam = meta.get("camera", {}) if isinstance(meta.get("camera"), dict) else {}
    return {
        "scene_id": meta.get("scene_id"),
        "view": meta.get("view"),
        "split": split_at,
        "meta_split": meta.get("split"),
        "recipe": meta.get("recipe", "?"),
        "objects": per,
        "scene_index": meta.get("scene_index"),
        "camera": {
            k: cam.get(k) for k in ("name", "width", "height", "fx", "fy", "cx", "cy", "baseline")
        },
    }


def check_folder_frame(
    root: str,
    prefix_rel: str,
    checksums: dict[str, str] | None,
    opts: ValidateOptions,
    want_thumb: bool,
) -> dict:
    """Check one folder-layout frame ``{root}/{prefix_rel}_*``. Returns a result dict with
    ``problems``, ``stats``, ``info`` and optionally ``thumb``."""
    rootp = Path(root)
    prefix = rootp / prefix_rel
    probs: list[Problem] = []
    names = {k: f"{prefix_rel}_{s}" for k, s in FOLDER_FILES.items()}
    names["meta"], names["mask_json"] = f"{prefix_rel}_meta.json", f"{prefix_rel}_mask.json"
    split_at = Path(prefix_rel).parts[0]
    listed = set(checksums or {})
    present = {
        p.name: p for p in prefix.parent.glob(f"{prefix.name}_*") if not TMP_RE.search(p.name)
    }

    unreadable: set[str] = set()

    def read(rel: str) -> bytes | None:
        p = rootp / rel
        if not p.is_file():
            return None
        try:
            data = p.read_bytes()
        except (
            OSError
        ) as e:  # permissions, a disk error: one problem naming the file, not a traceback
            probs.append(Problem("decode", rel, f"cannot be read ({e.strerror or e})"))
            unreadable.add(rel)
            return None
        if (
            checksums is not None
            and rel in checksums
            and hashlib.sha256(data).hexdigest() != checksums[rel]
        ):
            probs.append(Problem("checksum", rel, "sha256 differs from manifest.json"))
        return data

    meta_b = read(names["meta"])
    meta: dict = {}
    if meta_b is None and names["meta"] not in unreadable:
        probs.append(Problem("missing_file", names["meta"], "meta.json missing"))
    else:
        try:
            meta = json.loads(meta_b)
        except ValueError as e:
            probs.append(Problem("meta", names["meta"], f"not valid JSON: {e}"))
    mask_b = read(names["mask_json"])
    objects = None
    if mask_b is None and names["mask_json"] in unreadable:
        pass
    elif mask_b is None:
        probs.append(Problem("missing_file", names["mask_json"], "mask.json missing"))
    else:
        try:
            objects = json.loads(mask_b)
            if meta and objects != meta.get("objects"):
                probs.append(
                    Problem(
                        "mask_id", names["mask_json"], "mask.json differs from meta.json objects"
                    )
                )
        except ValueError as e:
            probs.append(Problem("decode", names["mask_json"], f"not valid JSON: {e}"))
    frame, failed = {}, []
    for k, suffix in FOLDER_FILES.items():
        rel = names[k]
        data = read(rel)
        if data is None:
            if (k in REQUIRED_KEYS or rel in listed) and rel not in unreadable:
                probs.append(Problem("missing_file", rel, f"{k} missing"))
            continue
        if k == "normal_png":
            continue
        try:
            frame[k] = decode_file(data, rel, dtype=None)
        except CodecError as e:
            probs.append(Problem("decode", rel, str(e)))
            failed.append(k)
    for rel in sorted(listed):
        if Path(rel).name not in present:
            if not any(p.where == rel for p in probs):
                probs.append(Problem("missing_file", rel, "listed in manifest.json but missing"))
    stats: dict = {}
    if meta:
        p2, stats = check_frame(frame, meta, objects, names, prefix_rel, opts, failed)
        probs += p2
        if meta.get("split") != split_at:
            probs.append(
                Problem(
                    "split",
                    names["meta"],
                    f"meta split {meta.get('split')!r} but stored under {split_at!r}/",
                )
            )
    res = {
        "where": prefix_rel,
        "problems": probs,
        "stats": stats,
        "info": _frame_info(meta, split_at),
        "layout": "hiss",
    }
    if want_thumb and meta and not failed:
        res["thumb"] = _thumb(frame, meta, opts)
    return res


def check_shard(
    root: str, shard_rel: str, sha256: str | None, opts: ValidateOptions, thumb_keys: set
) -> dict:
    """Check every sample of a shard (and its sha256). Returns {"frames": [frame results],
    "problems": [shard-level problems]}."""
    path = Path(root) / shard_rel
    m = SHARD_RE.match(path.name)
    split_at = m["split"] if m else "?"
    shard_probs: list[Problem] = []
    results = []

    def finish_sample(key: str, members: dict[str, bytes]) -> None:
        where = f"{shard_rel}:{key}"
        names = {k: f"{where}.{mem}" for k, mem in SHARD_MEMBERS.items()}
        names["meta"] = f"{where}.{META_MEMBER}"
        probs = []
        meta = {}
        if META_MEMBER not in members:
            probs.append(Problem("missing_file", names["meta"], "meta.json missing"))
        else:
            try:
                meta = json.loads(members[META_MEMBER])
            except ValueError as e:
                probs.append(Problem("meta", names["meta"], f"not valid JSON: {e}"))
        frame, failed = {}, []
        for k in REQUIRED_KEYS:
            if SHARD_MEMBERS[k] not in members:
                probs.append(Problem("missing_file", names[k], f"{k} missing"))
        for mem, data in members.items():
            k = MEMBER_KEYS.get(mem)
            if k is None:
                continue
            try:
                frame[k] = decode_file(data, names[k], dtype=None)
            except CodecError as e:
                probs.append(Problem("decode", names[k], str(e)))
                failed.append(k)
        stats = {}
        if meta:
            p2, stats = check_frame(frame, meta, None, names, where, opts, failed)
            probs += p2
            if meta.get("split") != split_at:
                probs.append(
                    Problem(
                        "split",
                        names["meta"],
                        f"meta split {meta.get('split')!r} but stored in a {split_at!r} shard",
                    )
                )
            sid = meta.get("scene_id")
            if sid is not None and f"{sid}/{int(meta.get('view', -1)):03d}" != key:
                probs.append(
                    Problem(
                        "meta",
                        names["meta"],
                        f"key {key!r} does not match scene_id/view {sid}/{meta.get('view')}",
                    )
                )
        res = {
            "where": where,
            "problems": probs,
            "stats": stats,
            "info": _frame_info(meta, split_at),
            "layout": "shards",
        }
        if key in thumb_keys and meta and not failed:
            res["thumb"] = _thumb(frame, meta, opts)
        results.append(res)

    if not path.is_file():
        return {"frames": [], "problems": [Problem("missing_file", shard_rel, "shard missing")]}
    reader = ShardReader(path, unsafe="skip")
    try:
        for key, members in reader:
            finish_sample(key, members)
    except ShardError as e:
        why = str(e).removeprefix(f"{path}: ")
        shard_probs.append(
            Problem("decode", shard_rel, f"broken tar after {len(results)} samples: {why}")
        )
    shard_probs += [
        Problem(
            "unsafe_name",
            f"{shard_rel}:{n}",
            "unsafe member name (absolute or with '..'): "
            "extracting it would write outside the target folder",
        )
        for n in reader.unsafe_names
    ]
    digest = reader.sha256
    if sha256 is not None and digest is not None and digest != sha256:
        shard_probs.append(Problem("checksum", shard_rel, "sha256 differs from manifest.json"))
    return {"frames": results, "problems": shard_probs}


def find_folder_frames(root: Path) -> list[str]:
    out = []
    for split_dir in sorted(
        p
        for p in root.iterdir()
        if p.is_dir() and not p.name.startswith(".") and p.name not in ("shards", "logs")
    ):
        for mp in split_dir.rglob("*_meta.json"):
            if not TMP_RE.search(mp.name):
                out.append(mp.relative_to(root).as_posix()[: -len("_meta.json")])
    return sorted(out)
