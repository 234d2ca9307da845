"""WebDataset tar shards (layout ``shards``): writer, reader and ``pack`` from the folder layout.

Conventions (what ``webdataset.WebDataset`` and d3roma-train expect):

* ``{shards_dir}/{split}-{index:06d}.tar``, one split per shard, so no scene is in two splits.
* sample key ``{scene_id}/{view:03d}``; members ``{key}.{member}`` with member names from
  :data:`hiss_gen.dataset.schema.SHARD_MEMBERS` plus ``meta.json``. webdataset splits a member
  name at the first dot of its *basename* (``base_plus_ext``), so ``kitchen_000123/000.ir_l.png``
  is key ``kitchen_000123/000``, member ``ir_l.png``; scene ids therefore must not contain dots.
* members of one sample are consecutive and sorted by name; every tar header has mtime 0,
  uid/gid 0, user/group ``hiss``, mode 0444 (USTAR), so the same samples give the same bytes.
* a shard is closed when it holds ``max_samples`` samples or the next sample would push it past
  ``max_bytes``; it is written to ``{name}.tmp*`` and renamed when complete (readers and globs
  never see a partial shard), and its sha256 is computed while writing.

Replacing a whole shard set (``commit_shards``) is two-phase: the new set is written into
``{out}/.shards-new/`` and committed by a listing file; only then are the shards moved into
place, so a crash at any point either rolls back (no listing) or forward (listing present).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import shutil
import tarfile
import tempfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from hiss_gen.dataset.schema import FOLDER_FILES, SHARD_MEMBERS
from hiss_gen.errors import HissError

#: shard member -> frame key (inverse of SHARD_MEMBERS) ; ``meta.json`` holds the metadata
MEMBER_KEYS = {v: k for k, v in SHARD_MEMBERS.items()}
META_MEMBER = "meta.json"
#: folder-layout file suffix -> shard member name (files copied byte for byte by ``pack``)
FOLDER_TO_MEMBER = {FOLDER_FILES[k]: m for k, m in SHARD_MEMBERS.items()} | {"meta.json": META_MEMBER}
SHARD_RE = re.compile(r"^(?P<split>[A-Za-z0-9_]+)-(?P<index>\d{6})\.tar$")
_ID_RE = re.compile(r"^[A-Za-z0-9_\-]+$")
TAR_MTIME = 0
NEW_DIR = ".shards-new"
COMMIT_FILE = "COMMITTED.json"

DEFAULT_MAX_SAMPLES = 1000
DEFAULT_MAX_BYTES = 1 << 30


class ShardError(HissError):
    """A shard that cannot be written (disk full, unwritable folder) or read."""


def sample_key(scene_id: str, view: int) -> str:
    """``{scene_id}/{view:03d}``; refuses scene ids webdataset would split wrongly."""
    if not _ID_RE.match(scene_id):
        raise ShardError(
            f"scene id {scene_id!r} cannot be a shard key: allowed characters are letters, "
            "digits, '_' and '-' (a '.' or '/' would split the webdataset key)"
        )
    return f"{scene_id}/{int(view):03d}"


def parse_key(key: str) -> tuple[str, int]:
    """Inverse of :func:`sample_key`: ``"kitchen_000001/002"`` -> ``("kitchen_000001", 2)``."""
    scene_id, _, view = key.rpartition("/")
    return scene_id, int(view)


def shard_name(split: str, index: int) -> str:
    return f"{split}-{index:06d}.tar"


def tar_size(member_sizes: Iterable[int]) -> int:
    """Bytes a sample adds to a USTAR tar: one 512-byte header + data padded to 512 per member."""
    return sum(512 + (s + 511) // 512 * 512 for s in member_sizes)


@dataclass
class ShardInfo:
    """One finished shard: ``path`` relative to the dataset root (``shards/train-000000.tar``)."""

    path: str
    split: str
    index: int
    samples: int
    bytes: int
    sha256: str
    keys: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return asdict(self)


class _HashingFile:
    """File wrapper that hashes and counts what tarfile writes (no re-read for the sha256)."""

    def __init__(self, f):
        self.f, self.h, self.n = f, hashlib.sha256(), 0

    def write(self, b):
        self.h.update(b)
        self.n += len(b)
        return self.f.write(b)

    def flush(self):
        self.f.flush()


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _umask() -> int:
    m = os.umask(0o022)
    os.umask(m)
    return m


def _disk_error(path: Path, e: OSError) -> ShardError:
    import errno

    why = {errno.ENOSPC: "disk full", errno.EDQUOT: "disk quota exceeded", errno.EACCES: "permission denied",
           errno.EROFS: "read-only file system", errno.EPERM: "permission denied",
           errno.EFBIG: "file too large"}.get(e.errno, e.strerror or str(e))
    return ShardError(f"cannot write shard {path}: {why} ({e}); no partial shard was left behind")


class ShardWriter:
    """Write samples of one split into bounded shards ``{split}-{index:06d}.tar`` in ``out_dir``.

    ``rel_to``: paths in the returned :class:`ShardInfo` are relative to this folder (the dataset
    root; default ``out_dir.parent``). Use as a context manager; on an exception the shard being
    written is deleted and the finished ones are kept (they are complete)."""

    def __init__(self, out_dir, split: str, *, max_samples: int = DEFAULT_MAX_SAMPLES,
                 max_bytes: int = DEFAULT_MAX_BYTES, start_index: int = 0, rel_to=None,
                 name_dir: str | None = None):
        if max_samples < 1 or max_bytes < 1:
            raise ValueError(f"max_samples and max_bytes must be >= 1, got {max_samples}, {max_bytes}")
        self.out_dir = Path(out_dir)
        self.split = split
        self.max_samples, self.max_bytes = int(max_samples), int(max_bytes)
        self.index = start_index
        self.rel_to = Path(rel_to) if rel_to is not None else self.out_dir.parent
        self.name_dir = name_dir  # folder name recorded in ShardInfo.path (default out_dir's)
        self.shards: list[ShardInfo] = []
        self._tmp: Path | None = None
        self._file = self._hf = self._tar = None
        self._keys: list[str] = []
        self._bytes = 0
        self._seen: set[str] = set()
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise _disk_error(self.out_dir, e) from None

    # -- one shard -----------------------------------------------------------------------------
    def _open(self) -> None:
        final = self.out_dir / shard_name(self.split, self.index)
        try:
            fd, tmp = tempfile.mkstemp(dir=self.out_dir, prefix=final.name + ".tmp")
        except OSError as e:
            raise _disk_error(final, e) from None
        self._tmp = Path(tmp)
        self._file = os.fdopen(fd, "wb")
        self._hf = _HashingFile(self._file)
        self._tar = tarfile.open(fileobj=self._hf, mode="w|", format=tarfile.USTAR_FORMAT)
        self._keys, self._bytes = [], 0

    def _finish(self) -> None:
        final = self.out_dir / shard_name(self.split, self.index)
        try:
            self._tar.close()  # writes the end-of-archive blocks and record padding
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            os.chmod(self._tmp, 0o666 & ~_umask())  # mkstemp makes 0600; shards are shared data
            os.replace(self._tmp, final)
        except OSError as e:
            self._abort()
            raise _disk_error(final, e) from None
        _fsync_dir(self.out_dir)
        rel = f"{self.name_dir}/{final.name}" if self.name_dir else os.path.relpath(final, self.rel_to)
        self.shards.append(ShardInfo(rel, self.split, self.index, len(self._keys), self._hf.n,
                                     self._hf.h.hexdigest(), list(self._keys)))
        self._tmp = self._file = self._hf = self._tar = None
        self.index += 1

    def _abort(self) -> None:
        if self._tar is not None:  # drop the tar stream without writing its end blocks
            self._tar.closed = True
            stream = getattr(self._tar, "fileobj", None)
            if stream is not None and hasattr(stream, "closed"):
                stream.closed = True
        if self._file is not None:
            try:
                self._file.close()
            except OSError:
                pass
        if self._tmp is not None and self._tmp.exists():
            self._tmp.unlink()
        self._tmp = self._file = self._hf = self._tar = None

    # -- public --------------------------------------------------------------------------------
    def write(self, key: str, members: dict[str, bytes]) -> None:
        """Add one sample: ``members`` maps member names (``ir_l.png``, ``meta.json``) to bytes."""
        if key in self._seen:
            raise ShardError(f"duplicate sample key {key!r} in split {self.split!r}")
        self._seen.add(key)
        size = tar_size(len(v) for v in members.values())
        if self._tar is not None and (len(self._keys) >= self.max_samples or self._bytes + size + 1024 > self.max_bytes):
            self._finish()
        if self._tar is None:
            self._open()
        try:
            for name in sorted(members):
                data = members[name]
                ti = tarfile.TarInfo(f"{key}.{name}")
                ti.size, ti.mtime, ti.mode = len(data), TAR_MTIME, 0o444
                ti.uid = ti.gid = 0
                ti.uname = ti.gname = "hiss"
                self._tar.addfile(ti, io.BytesIO(data))
        except OSError as e:
            path = self.out_dir / shard_name(self.split, self.index)
            self._abort()
            raise _disk_error(path, e) from None
        self._keys.append(key)
        self._bytes += size

    def close(self) -> list[ShardInfo]:
        """Finish the open shard; returns every shard written."""
        if self._tar is not None:
            self._finish()
        return self.shards

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self._abort()


# -- reading ----------------------------------------------------------------------------------
def iter_shard(path) -> Iterator[tuple[str, dict[str, bytes]]]:
    """Yield ``(key, {member: bytes})`` per sample of a shard, grouping consecutive members by
    webdataset's own key rule. Raises :class:`ShardError` naming the shard if the tar is broken."""
    from webdataset.tariterators import base_plus_ext

    path = Path(path)
    cur_key, cur = None, {}
    try:
        with tarfile.open(path, "r|") as tar:
            for ti in tar:
                if not ti.isfile():
                    continue
                key, ext = base_plus_ext(ti.name)
                if key is None:
                    raise ShardError(f"{path}: member {ti.name!r} has no extension")
                data = tar.extractfile(ti).read()
                if len(data) != ti.size:
                    raise ShardError(f"{path}: member {ti.name} truncated ({len(data)} of {ti.size} bytes)")
                if key != cur_key:
                    if cur_key is not None:
                        yield cur_key, cur
                    cur_key, cur = key, {}
                cur[ext.lower()] = data
    except (tarfile.TarError, EOFError, OSError) as e:
        raise ShardError(f"{path}: broken tar ({type(e).__name__}: {e})") from None
    if cur_key is not None:
        yield cur_key, cur


def decode_member(data: bytes, name: str) -> np.ndarray:
    """One member's bytes -> array: EXR (read from memory: no temp file) as (H, W) float32 for
    one channel or (H, W, 3) for R, G, B; PNG via OpenCV (RGB order). Raises CodecError naming
    ``name`` when the bytes do not decode."""
    from hiss_gen.dataset.codecs import CodecError, decode_png

    if not name.endswith(".exr"):
        return decode_png(data, name)
    import OpenEXR

    try:
        with OpenEXR.File(io.BytesIO(data), separate_channels=True) as f:
            ch = f.channels()
            if all(c in ch for c in "RGB"):
                return np.stack([ch[c].pixels for c in "RGB"], -1).astype(np.float32, copy=False)
            if len(ch) == 1:
                return np.asarray(next(iter(ch.values())).pixels)
            raise CodecError(f"{name}: unexpected EXR channels {sorted(ch)}")
    except CodecError:
        raise
    except Exception as e:  # OpenEXR raises RuntimeError / ValueError on truncated data
        raise CodecError(f"{name}: cannot decode EXR: {e}") from None


def decode_sample(members: dict[str, bytes], name: str = "", keys=None) -> tuple[dict[str, np.ndarray], dict]:
    """Shard members -> (frame arrays keyed as in the schema, meta dict); adds ``cls`` from the
    instance mask and ``meta.objects``. ``keys``: only decode these frame keys."""
    from hiss_gen.dataset.reader import class_map

    meta = json.loads(members[META_MEMBER]) if META_MEMBER in members else {}
    frame = {}
    for member, data in members.items():
        k = MEMBER_KEYS.get(member)
        if k is None or (keys is not None and k not in keys):
            continue
        frame[k] = decode_member(data, f"{name}.{member}" if name else member)
    if "instance" in frame:
        frame["cls"] = class_map(frame["instance"], meta.get("objects", {}))
    return frame, meta


def iter_shard_samples(path, keys=None) -> Iterator[tuple[str, dict[str, np.ndarray], dict]]:
    """Yield ``(key, frame arrays, meta)`` for every sample of a shard (decoded)."""
    for key, members in iter_shard(path):
        frame, meta = decode_sample(members, f"{Path(path).name}:{key}", keys)
        yield key, frame, meta


def list_shards(shards_dir) -> list[Path]:
    """Shard files ``{split}-{index:06d}.tar`` in a folder, sorted (temp files excluded)."""
    d = Path(shards_dir)
    return sorted(p for p in d.glob("*.tar") if SHARD_RE.match(p.name)) if d.is_dir() else []


def sha256_file(path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while b := f.read(chunk):
            h.update(b)
    return h.hexdigest()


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
            out[member] = p.read_bytes()
    return out


def folder_samples(folder_root, prefixes=None) -> list[SampleRef]:
    """SampleRefs of the complete frames of a folder layout (``meta.json`` gives split, scene id,
    view and scene index)."""
    from hiss_gen.dataset.reader import find_frames

    refs = []
    for prefix in prefixes if prefixes is not None else find_frames(folder_root):
        meta = json.loads((prefix.parent / f"{prefix.name}_meta.json").read_text())
        sid, view = meta["scene_id"], int(meta["view"])
        order = (int(meta.get("scene_index", 1 << 62)), sid, view)
        refs.append(SampleRef(order, sample_key(sid, view), meta["split"],
                              lambda p=prefix: folder_frame_members(p)))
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


def write_shards(refs: list[SampleRef], out_dir, *, max_samples=DEFAULT_MAX_SAMPLES,
                 max_bytes=DEFAULT_MAX_BYTES, name_dir="shards") -> list[ShardInfo]:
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
                raise ShardError(f"scene {sid} has frames in splits {scene_split[sid]!r} and {split!r}")
    infos = []
    for split in sorted(by_split):
        with ShardWriter(out_dir, split, max_samples=max_samples, max_bytes=max_bytes, name_dir=name_dir) as w:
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
    _fsync_dir(dest)


def commit_shards(root, refs: list[SampleRef], *, max_samples=DEFAULT_MAX_SAMPLES,
                  max_bytes=DEFAULT_MAX_BYTES) -> list[ShardInfo]:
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
            raise _disk_error(new, e) from None
        raise
    _move_into_place(root, listing)
    shutil.rmtree(new, ignore_errors=True)
    return infos


def pack(folder_root, out_root=None, *, max_samples=DEFAULT_MAX_SAMPLES, max_bytes=DEFAULT_MAX_BYTES) -> list[ShardInfo]:
    """Turn a folder layout into shards at ``{out_root}/shards`` (default: beside the folders)
    and record them in ``{out_root}/manifest.json`` (``hiss-gen pack DIR``).

    The shards are a pure function of the frames: same folders -> same bytes."""
    from hiss_gen.dataset import manifest as mf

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
    m.save(out_root)
    return infos
