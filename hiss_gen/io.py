"""Atomic file writes: write to a temp file in the same folder, fsync, then rename, so readers
never see a half-written file and a killed process leaves only ``*.tmp*`` debris (ignored and
cleaned by resume)."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

_UMASK = os.umask(0o022)
os.umask(_UMASK)  # read once at import (os.umask can only be read by setting it)


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    atomic_write_with(path, lambda tmp: Path(tmp).write_bytes(data))


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_with(path, writer: Callable[[str], object]) -> None:
    """Call ``writer(tmp_path)`` to produce the file, then rename it onto ``path``.

    The temp name keeps the real suffix (``x.tmp123.png``) so writers that pick a codec by
    extension (OpenCV, OpenEXR) work. On any error the temp file is removed and the error raised.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem + ".tmp", suffix=path.suffix)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; datasets are shared, so honour the umask
    try:
        writer(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def prepare_out(out, option: str = "--out") -> None:
    """Create folder ``out`` and prove it is writable, before any long work; otherwise raise a
    HissError naming the ``option`` and the folder."""
    from hiss_gen.errors import HissError

    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write_probe.{os.getpid()}"
        probe.write_bytes(b"x")
        probe.unlink()
    except OSError as e:
        raise HissError(f"{option} {out}: output folder is not writable ({e.strerror or e}); "
                        "choose another folder or fix its permissions / free space") from None
