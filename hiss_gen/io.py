"""Atomic file writes: write to a temp file in the same folder, fsync, then rename, so readers
never see a half-written file and a killed process leaves only ``*.tmp*`` debris (ignored and
cleaned by resume)."""

from __future__ import annotations

import os
import re
import sys
import tempfile
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

from hiss_gen.errors import ConfigError, HissError

_UMASK = os.umask(0o022)
os.umask(_UMASK)  # read once at import (os.umask can only be read by setting it)


def file_mode() -> int:
    """The mode new shared files get: 0o666 less the process umask (``mkstemp`` makes 0600)."""
    return 0o666 & ~_UMASK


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
    os.chmod(tmp, file_mode())  # datasets are shared, so honour the umask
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


def prepare_out(out, option: str = "--out") -> list[Path]:
    """Create folder ``out`` and prove it is writable, before any long work; otherwise raise a
    HissError naming the ``option`` and the folder. Returns the folders it created (outermost
    first), for :func:`remove_created`."""
    out = Path(out)
    created = []
    p = out
    while not p.exists() and p != p.parent:
        created.append(p)
        p = p.parent
    created.reverse()
    if out.exists() and not out.is_dir():
        raise HissError(f"{option} {out}: exists and is not a folder; choose a folder") from None
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write_probe.{os.getpid()}"
        probe.write_bytes(b"x")
        probe.unlink()
    except OSError as e:
        remove_created(created)
        raise HissError(f"{option} {out}: output folder is not writable ({e.strerror or e}); "
                        "choose another folder or fix its permissions / free space") from None
    return created


def remove_created(created: list[Path]) -> None:
    """Remove the folders :func:`prepare_out` created, innermost first, where they are empty."""
    for d in reversed(created):
        try:
            d.rmdir()
        except OSError:
            return  # not empty (or gone): keep it and everything above it


@contextmanager
def output_folder(out, option: str = "--out"):
    """:func:`prepare_out` for a ``with`` block: on any error in the block the folders it created
    are removed again when empty (so a refused run leaves no empty output folder)."""
    created = prepare_out(out, option)
    try:
        yield Path(out)
    except BaseException:
        remove_created(created)
        raise


def check_out_file(path, option: str) -> Path:
    """Check, before any work, that file ``path`` can be written: not a folder, its folder exists
    or can be created and is writable. Creates nothing. Raises a HissError naming ``option``."""
    path = Path(path)
    if path.is_dir():
        raise HissError(f"{option} {path}: is a folder; give a file name (e.g. {path / 'out'}{path.suffix})")
    p = path.parent
    while not p.exists() and p != p.parent:
        p = p.parent
    if not p.is_dir():
        raise HissError(f"{option} {path}: {p} is not a folder")
    if not os.access(p, os.W_OK | os.X_OK) or _read_only_fs(p):
        raise HissError(f"{option} {path}: {p} is not writable; choose another path or fix its permissions")
    return path


def _read_only_fs(p: Path) -> bool:
    """True when a file cannot be created in folder ``p`` (read-only mount, or root on sysfs)."""
    try:
        fd, tmp = tempfile.mkstemp(dir=p, prefix=".write_probe.")
    except OSError:
        return True
    os.close(fd)
    os.unlink(tmp)
    return False


def parse_size(text: str) -> int:
    """``"1G"``, ``"500M"``, ``"64k"``, ``"123"`` -> bytes (binary units)."""
    m = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([kKmMgGtT]?)i?[bB]?\s*", str(text))
    if not m:
        raise ValueError(f"size {text!r}: expected a number with an optional unit k, M, G, T (e.g. 1G)")
    mult = {"": 1, "k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}[m[2].lower()]
    return int(float(m[1]) * mult)
def read_yaml_mapping(path, what: str) -> dict:
    """The mapping a YAML file holds (a recipe, a material preset, a rig file); ConfigError naming
    the file when it is missing, not YAML, or not a mapping. ``what`` names the kind of file."""
    import yaml

    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except (FileNotFoundError, IsADirectoryError):
        raise ConfigError(f"{p}: {what} file not found") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{p}: not valid YAML: {e}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: a {what} must be a YAML mapping of fields, got {type(data).__name__}")
    return data


def silence_stdout() -> None:
    """After a BrokenPipeError: point stdout at /dev/null so the interpreter's final flush does
    not print a second error (and exit 120)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


def safe_name(name: str) -> str:
    """``name`` with every character outside [A-Za-z0-9_] replaced by ``_`` (a renderer id)."""
    return re.sub(r"[^A-Za-z0-9_]", "_", name)
