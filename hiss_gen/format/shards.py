"""WebDataset tar shards: names, the bounded writer, the hashing reader and sample decoding.

Conventions (what ``webdataset.WebDataset`` and d3roma-train expect):

* ``{shards_dir}/{split}-{index:06d}.tar``, one split per shard, so no scene is in two splits.
* sample key ``{scene_id}/{view:03d}``; members ``{key}.{member}`` with member names from
  :data:`hiss_gen.format.schema.SHARD_MEMBERS` plus ``meta.json``. webdataset splits a member
  name at the first dot of its *basename* (``base_plus_ext``), so ``kitchen_000123/000.ir_l.png``
  is key ``kitchen_000123/000``, member ``ir_l.png``; scene ids therefore must not contain dots.
* members of one sample are consecutive and sorted by name; every tar header has mtime 0,
  uid/gid 0, user/group ``hiss``, mode 0444 (USTAR), so the same samples give the same bytes.
* a shard is closed when it holds ``max_samples`` samples or the next sample would push it past
  ``max_bytes``; it is written to ``{name}.tmp*`` and renamed when complete (readers and globs
  never see a partial shard), and its sha256 is computed while writing.
* a reader hashes the bytes as it streams them (:class:`ShardReader`), so checking a shard's
  sha256 and decoding it read the file once; member names that are absolute or climb out with
  ``..`` are refused or reported, never used.
"""

from __future__ import annotations

import errno
import hashlib
import io
import json
import os
import re
import tarfile
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from hiss_gen.errors import HissError
from hiss_gen.format.codecs import decode_file
from hiss_gen.format.schema import MEMBER_KEYS, META_MEMBER, class_map
from hiss_gen.io import file_mode

SHARD_RE = re.compile(r"^(?P<split>[A-Za-z0-9_]+)-(?P<index>\d{6})\.tar$")
_ID_RE = re.compile(r"^[A-Za-z0-9_\-]+$")
TAR_MTIME = 0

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


def list_shards(shards_dir) -> list[Path]:
    """Shard files ``{split}-{index:06d}.tar`` in a folder, sorted (temp files excluded)."""
    d = Path(shards_dir)
    return sorted(p for p in d.glob("*.tar") if SHARD_RE.match(p.name)) if d.is_dir() else []


def tar_size(member_sizes: Iterable[int]) -> int:
    """Bytes a sample adds to a USTAR tar: one 512-byte header + data padded to 512 per member."""
    return sum(512 + (s + 511) // 512 * 512 for s in member_sizes)


def sha256_file(path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while b := f.read(chunk):
            h.update(b)
    return h.hexdigest()


def fsync_dir(path: Path) -> None:
    """fsync a folder so a rename in it survives a crash (best effort: not every FS allows it)."""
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


def disk_error(path: Path, e: OSError) -> ShardError:
    """A ShardError saying in words why writing ``path`` failed."""
    why = {
        errno.ENOSPC: "disk full",
        errno.EDQUOT: "disk quota exceeded",
        errno.EACCES: "permission denied",
        errno.EROFS: "read-only file system",
        errno.EPERM: "permission denied",
        errno.EFBIG: "file too large",
    }.get(e.errno, e.strerror or str(e))
    return ShardError(f"cannot write shard {path}: {why} ({e}); no partial shard was left behind")


# -- writing ----------------------------------------------------------------------------------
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


class ShardWriter:
    """Write samples of one split into bounded shards ``{split}-{index:06d}.tar`` in ``out_dir``.

    ``rel_to``: paths in the returned :class:`ShardInfo` are relative to this folder (the dataset
    root; default ``out_dir.parent``). Use as a context manager; on an exception the shard being
    written is deleted and the finished ones are kept (they are complete)."""

    def __init__(
        self,
        out_dir,
        split: str,
        *,
        max_samples: int = DEFAULT_MAX_SAMPLES,
        max_bytes: int = DEFAULT_MAX_BYTES,
        start_index: int = 0,
        rel_to=None,
        name_dir: str | None = None,
    ):
        if max_samples < 1 or max_bytes < 1:
            raise ValueError(
                f"max_samples and max_bytes must be >= 1, got {max_samples}, {max_bytes}"
            )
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
            raise disk_error(self.out_dir, e) from None

    # -- one shard -----------------------------------------------------------------------------
    def _open(self) -> None:
        final = self.out_dir / shard_name(self.split, self.index)
        try:
            fd, tmp = tempfile.mkstemp(dir=self.out_dir, prefix=final.name + ".tmp")
        except OSError as e:
            raise disk_error(final, e) from None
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
            os.chmod(self._tmp, file_mode())  # mkstemp makes 0600; shards are shared data
            os.replace(self._tmp, final)
        except OSError as e:
            self._abort()
            raise disk_error(final, e) from None
        fsync_dir(self.out_dir)
        rel = (
            f"{self.name_dir}/{final.name}"
            if self.name_dir
            else os.path.relpath(final, self.rel_to)
        )
        self.shards.append(
            ShardInfo(
                rel,
                self.split,
                self.index,
                len(self._keys),
                self._hf.n,
                self._hf.h.hexdigest(),
                list(self._keys),
            )
        )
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
        if self._tar is not None and (
            len(self._keys) >= self.max_samples or self._bytes + size + 1024 > self.max_bytes
        ):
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
            raise disk_error(path, e) from None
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
def unsafe_member_name(name: str) -> bool:
    """True for a tar member name that is absolute or climbs out with ``..`` (extracting it would
    write outside the target folder)."""
    return name.startswith("/") or ".." in name.replace("\\", "/").split("/")


class _HashReader:
    """Read-through sha256 of a file streamed by tarfile."""

    def __init__(self, f):
        self.f, self.h = f, hashlib.sha256()

    def read(self, n=-1):
        b = self.f.read(n)
        self.h.update(b)
        return b

    def finish(self) -> str:
        while b := self.f.read(1 << 20):
            self.h.update(b)
        return self.h.hexdigest()


#: The largest tar member a reader loads into memory (one frame file; 1280x720 float EXRs are 4 MB)
MAX_MEMBER_BYTES = 256 << 20


def _finish_or_none(hr: _HashReader) -> str | None:
    try:
        return hr.finish()
    except OSError:
        return None


class ShardReader:
    """The samples of one shard, read once: iterate for ``(key, {member: bytes})``, grouping
    consecutive members by webdataset's own key rule (member names lower-cased).

    ``unsafe``: ``"raise"`` a :class:`ShardError` on an absolute or ``..`` member name, or
    ``"skip"`` it and list it in :attr:`unsafe_names`. A broken or truncated tar raises a
    ShardError naming the shard; :attr:`samples` says how many samples came before it.
    After the iteration ends (or fails), :attr:`sha256` is the digest of the whole file (None
    when the caller stopped early)."""

    def __init__(self, path, *, unsafe: str = "raise"):
        if unsafe not in ("raise", "skip"):
            raise ValueError(f"unsafe must be 'raise' or 'skip', got {unsafe!r}")
        self.path = Path(path)
        self.unsafe = unsafe
        self.unsafe_names: list[str] = []
        self.samples = 0
        self.sha256: str | None = None

    def __iter__(self) -> Iterator[tuple[str, dict[str, bytes]]]:
        from webdataset.tariterators import base_plus_ext

        try:
            f = open(self.path, "rb")
        except OSError as e:
            raise ShardError(f"{self.path}: cannot open shard ({e.strerror or e})") from None
        with f:
            hr = _HashReader(f)
            cur_key, cur = None, {}
            try:
                with tarfile.open(fileobj=hr, mode="r|") as tar:
                    for ti in tar:
                        if unsafe_member_name(ti.name):
                            if self.unsafe == "raise":
                                raise ShardError(
                                    f"{self.path}: unsafe member name {ti.name!r} (absolute or "
                                    "with '..'): extracting it would write outside the target folder"
                                )
                            self.unsafe_names.append(ti.name)
                            continue
                        if not ti.isfile():
                            continue
                        key, ext = base_plus_ext(ti.name)
                        if key is None:
                            raise ShardError(f"{self.path}: member {ti.name!r} has no extension")
                        if ti.size > MAX_MEMBER_BYTES:  # refused from its header, before reading it
                            raise ShardError(
                                f"{self.path}: member {ti.name[:80]!r} declares {ti.size >> 20} MiB, "
                                f"over the {MAX_MEMBER_BYTES >> 20} MiB any frame file needs "
                                "(a 4096x4096 float EXR is 64 MiB): not a frame shard"
                            )
                        data = tar.extractfile(ti).read()
                        if len(data) != ti.size:
                            raise tarfile.ReadError(
                                f"member {ti.name} truncated ({len(data)} of {ti.size} bytes)"
                            )
                        if key != cur_key:
                            if cur_key is not None:
                                self.samples += 1
                                yield cur_key, cur
                            cur_key, cur = key, {}
                        cur[ext.lower()] = data
                if cur_key is not None:
                    self.samples += 1
                    yield cur_key, cur
            except GeneratorExit:  # the reader stopped early: no digest (and no reading the rest)
                raise
            except ShardError:
                self.sha256 = _finish_or_none(hr)
                raise
            except (tarfile.TarError, EOFError, OSError) as e:
                self.sha256 = _finish_or_none(hr)
                raise ShardError(f"{self.path}: broken tar ({type(e).__name__}: {e})") from None
            self.sha256 = _finish_or_none(hr)


def iter_shard(path) -> Iterator[tuple[str, dict[str, bytes]]]:
    """Yield ``(key, {member: bytes})`` per sample of a shard (:class:`ShardReader`; unsafe member
    names and a broken tar raise :class:`ShardError` naming the shard)."""
    return iter(ShardReader(path))


def decode_sample(
    members: dict[str, bytes], name: str = "", keys=None
) -> tuple[dict[str, np.ndarray], dict]:
    """Shard members -> (frame arrays keyed as in the schema, meta dict); adds ``cls`` from the
    instance mask and ``meta.objects``. ``keys``: only decode these frame keys. Raises
    :class:`hiss_gen.format.codecs.CodecError` naming ``{name}.{member}`` on bytes that do not
    decode."""
    meta = json.loads(members[META_MEMBER]) if META_MEMBER in members else {}
    frame = {}
    for member, data in members.items():
        k = MEMBER_KEYS.get(member)
        if k is None or (keys is not None and k not in keys):
            continue
        frame[k] = decode_file(data, f"{name}.{member}" if name else member)
    if "instance" in frame:
        frame["cls"] = class_map(frame["instance"], meta.get("objects", {}))
    return frame, meta


def iter_shard_samples(path, keys=None) -> Iterator[tuple[str, dict[str, np.ndarray], dict]]:
    """Yield ``(key, frame arrays, meta)`` for every sample of a shard (decoded)."""
    for key, members in iter_shard(path):
        frame, meta = decode_sample(members, f"{Path(path).name}:{key}", keys)
        yield key, frame, meta
