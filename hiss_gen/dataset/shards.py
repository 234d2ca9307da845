"""Packing a dataset into shards: sample sources (folder frames, existing shards), ``pack`` and
the crash-safe replacement of a whole shard set. The shard format itself (names, writer, reader)
is :mod:`hiss_gen.format.shards`.

Replacing a whole shard set (``commit_shards``) is two-phase: the new set is written into
``{out}/.shards-new/`` and committed by a listing file; only then are the shards moved into
place, so a crash at any point either rolls back (no listing) or forward (listing present).
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from hiss_gen.dataset import manifest as mf
from hiss_gen.dataset.reader import find_frames
from hiss_gen.errors import ConfigError, HissError
from hiss_gen.io import read_input_bytes
from hiss_gen.format.schema import FOLDER_TO_MEMBER, META_MEMBER
from hiss_gen.format.shards import (
    DEFAULT_MAX_BYTES,
    DEFAULT_MAX_SAMPLES,
    SHARD_RE,
    ShardError,
    ShardInfo,
    ShardWriter,
    disk_error,
    fsync_dir,
    iter_shard,
    list_shards,
    parse_key,
    sample_key,
)

NEW_DIR = ".shards-new"
COMMIT_FILE = "COMMITTED.json"


# -- sources of samples -----------------------------------------------------------------------
@dataclass(order=True)
class SampleRef:
    """A sample to pack, ordered by (scene index, scene id, view); ``load()`` gives its members."""

    order: tuple
    key: str = field(compare=False)
    split: str = field(compare=False)
    load: Callable[[], dict[str, bytes]] = field(compare=False, repr=False)


def folder_frame_members(prefix) -> dict[str, bytes]:
    """The shard members of one folder-layout frame (files copied byte for byte)."""
    prefix = Path(prefix)
    out = {}
    for suffix, member in FOLDER_TO_MEMBER.items():
        p = prefix.parent / f"{prefix.name}_{suffix}"
        if p.is_file():
            out[member] = read_input_bytes(p, "frame")
    return out


def folder_samples(folder_root, prefixes=None) -> list[SampleRef]:
    """SampleRefs of the complete frames of a folder layout (``meta.json`` gives split, scene id,
    view and scene index)."""
    refs = []
    for prefix in prefixes if prefixes is not None else find_frames(folder_root):
        mp = prefix.parent / f"{prefix.name}_meta.json"
        try:
            meta = json.loads(read_input_bytes(mp, "frame metadata"))
            sid, view = meta["scene_id"], int(meta["view"])
        except (ValueError, KeyError, TypeError) as e:  # reached only past validate (pack --force)
            raise ConfigError(
                f"{mp}: not a frame's meta.json ({type(e).__name__}: {str(e)[:80]})"
            ) from None
        order = (int(meta.get("scene_index", 1 << 62)), sid, view)
        refs.append(
            SampleRef(
                order,
                sample_key(sid, view),
                meta["split"],
                lambda p=prefix: folder_frame_members(p),
            )
        )
    return refs


def shard_samples(paths) -> list[SampleRef]:
    """SampleRefs of the samples already in shards (read once for their order; loaded again
    lazily when packed, so memory stays bounded by one shard's sample)."""
    refs = []
    for path in paths:
        split = SHARD_RE.match(Path(path).name)["split"]
        for key, members in iter_shard(path):
            meta = json.loads(members[META_MEMBER])
            order = (int(meta.get("scene_index", 1 << 62)), meta["scene_id"], int(meta["view"]))
            refs.append(SampleRef(order, key, split, _ShardLoader(Path(path), key)))
    return refs


class _ShardLoader:
    """Loads one sample back from a shard; consecutive calls on one shard stream it once."""

    _cache: dict = {}

    def __init__(self, path: Path, key: str):
        self.path, self.key = path, key

    def __call__(self) -> dict[str, bytes]:
        it = _ShardLoader._cache.get(self.path)
        if it is None:
            it = _ShardLoader._cache[self.path] = iter_shard(self.path)
        for key, members in it:
            if key == self.key:
                return members
        _ShardLoader._cache.pop(self.path, None)  # out of order: restart the stream
        for key, members in iter_shard(self.path):
            if key == self.key:
                return members
        raise ShardError(f"{self.path}: sample {self.key} not found")


def write_shards(
    refs: list[SampleRef],
    out_dir,
    *,
    max_samples=DEFAULT_MAX_SAMPLES,
    max_bytes=DEFAULT_MAX_BYTES,
    name_dir="shards",
) -> list[ShardInfo]:
    """Pack samples into shards, per split, in (scene index, scene id, view) order.

    Duplicated keys (the same frame from two sources) keep the first in ``refs``. Returns the
    shards' infos in (split, index) order. The split list is sorted, so output is deterministic."""
    by_split: dict[str, list[SampleRef]] = {}
    seen: set[str] = set()
    for r in refs:
        if r.key in seen:
            continue
        seen.add(r.key)
        by_split.setdefault(r.split, []).append(r)
    scene_split: dict[str, str] = {}
    for split, rs in by_split.items():
        for r in rs:
            sid = parse_key(r.key)[0]
            if scene_split.setdefault(sid, split) != split:
                raise ShardError(
                    f"scene {sid} has frames in splits {scene_split[sid]!r} and {split!r}"
                )
    infos = []
    for split in sorted(by_split):
        with ShardWriter(
            out_dir, split, max_samples=max_samples, max_bytes=max_bytes, name_dir=name_dir
        ) as w:
            for r in sorted(by_split[split]):
                w.write(r.key, r.load())
        infos.extend(w.shards)
    _ShardLoader._cache.clear()
    return infos


# -- replacing a shard set atomically ---------------------------------------------------------
def recover_shards(root) -> None:
    """Finish or undo an interrupted :func:`commit_shards` (call before reading ``shards/``)."""
    root = Path(root)
    new = root / NEW_DIR
    if not new.is_dir():
        return
    if (new / COMMIT_FILE).is_file():
        _move_into_place(root, json.loads((new / COMMIT_FILE).read_text()))
    shutil.rmtree(new, ignore_errors=True)


def _move_into_place(root: Path, listing: dict) -> None:
    new, dest = root / NEW_DIR, root / "shards"
    dest.mkdir(parents=True, exist_ok=True)
    for name in listing["names"]:
        if (new / name).is_file():
            os.replace(new / name, dest / name)
    keep = set(listing["names"])
    for p in list_shards(dest):
        if p.name not in keep:
            p.unlink()
    fsync_dir(dest)


def commit_shards(
    root, refs: list[SampleRef], *, max_samples=DEFAULT_MAX_SAMPLES, max_bytes=DEFAULT_MAX_BYTES
) -> list[ShardInfo]:
    """Replace ``{root}/shards/`` by shards of ``refs`` (two-phase, crash safe; see module doc).

    ``refs`` may read from the current ``shards/`` (they are only replaced after all new shards
    are written). On any error (disk full) nothing in ``shards/`` changes and the partial new set
    is deleted."""
    root = Path(root)
    recover_shards(root)
    new = root / NEW_DIR
    try:
        new.mkdir(parents=True, exist_ok=True)
        infos = write_shards(refs, new, max_samples=max_samples, max_bytes=max_bytes)
        listing = {"names": [Path(i.path).name for i in infos]}
        tmp = new / (COMMIT_FILE + ".tmp")
        tmp.write_text(json.dumps(listing))
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, new / COMMIT_FILE)  # the commit point
    except BaseException as e:
        shutil.rmtree(new, ignore_errors=True)
        if isinstance(e, OSError):
            raise disk_error(new, e) from None
        raise
    _move_into_place(root, listing)
    shutil.rmtree(new, ignore_errors=True)
    return infos


def pack(
    folder_root,
    out_root=None,
    *,
    max_samples=DEFAULT_MAX_SAMPLES,
    max_bytes=DEFAULT_MAX_BYTES,
    forced: dict | None = None,
) -> list[ShardInfo]:
    """Turn a folder layout into shards at ``{out_root}/shards`` (default: beside the folders)
    and record them in ``{out_root}/manifest.json`` (``hiss-gen pack DIR``). ``forced``: the
    validation errors ``pack --force`` packed past, kept in the manifest as ``forced`` (which
    ``hiss-gen validate`` reports as an error); None drops an earlier record only when clean.

    The shards are a pure function of the frames: same folders -> same bytes."""
    folder_root = Path(folder_root)
    out_root = Path(out_root) if out_root is not None else folder_root
    m = mf.load(folder_root)  # first: a broken manifest.json is refused before any shard is written
    refs = folder_samples(folder_root)
    if not refs:
        raise HissError(f"{folder_root}: no frames found (no *_meta.json under it)")
    m = m or mf.from_folder(folder_root)
    infos = commit_shards(out_root, refs, max_samples=max_samples, max_bytes=max_bytes)
    if out_root.resolve() == folder_root.resolve():
        m.data["layout"] = "both"
    else:  # shards only at out_root: the folder files are not part of that dataset
        m.data["layout"] = "shards"
        for _, f in m.frames():
            f.pop("files", None)
    m.set_shards(infos)
    m.data["shard_limits"] = [max_samples, max_bytes]
    if forced:
        m.data["forced"] = forced
    else:
        m.data.pop("forced", None)
    m.save(out_root)
    return infos
