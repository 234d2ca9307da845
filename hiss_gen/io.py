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
        raise HissError(
            f"{option} {out}: output folder is not writable ({e.strerror or e}); "
            "choose another folder or fix its permissions / free space"
        ) from None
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


def writable_folder(folder, option: str, target=None) -> Path:
    """The nearest existing folder at or above ``folder``, checked writable: a folder, writable
    by this user and on a writable mount (a file is created and removed to know). The one
    writability check of every output (files and folders, the benches' results included).
    Creates nothing. HissError naming ``option`` and ``target`` (default: ``folder``)."""
    probe = Path(folder)
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK) or _read_only_fs(probe):
        raise HissError(
            f"{option} {target if target is not None else folder}: cannot write there "
            f"({probe} is not a writable folder)"
        )
    return probe


def check_out_file(path, option: str) -> Path:
    """Check, before any work, that file ``path`` can be written: not a folder, its folder exists
    or can be created and is writable. Creates nothing. Raises a HissError naming ``option``."""
    path = Path(path)
    if path.is_dir():
        raise HissError(
            f"{option} {path}: is a folder; give a file name (e.g. {path / 'out'}{path.suffix})"
        )
    writable_folder(path.parent, option, target=path)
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
        raise ValueError(
            f"size {text!r}: expected a number with an optional unit k, M, G, T (e.g. 1G)"
        )
    mult = {"": 1, "k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}[m[2].lower()]
    return int(float(m[1]) * mult)


#: Largest YAML file read (a recipe, preset, rig or sidecar is a few kB).
MAX_YAML_BYTES = 16 << 20
#: Most values a YAML document may expand to, aliases followed (a 371-byte alias bomb expands to
#: millions; the largest bundled recipe holds under a thousand).
MAX_YAML_VALUES = 200_000


def load_yaml(text: str, source) -> object:
    """Parse YAML ``text`` (safe types only) read from ``source``. An alias bomb is refused
    before anything is built: the document's size with every alias expanded is counted on the
    parsed node graph (each node once), and a ConfigError names ``source`` when it is over
    :data:`MAX_YAML_VALUES`. Syntax errors are ConfigErrors naming ``source`` too."""
    import yaml

    loader = yaml.SafeLoader(text)
    try:
        try:
            node = loader.get_single_node()
        except yaml.YAMLError as e:
            raise ConfigError(f"{source}: not valid YAML: {str(e)[:500]}") from None
        if node is None:
            return None
        sizes: dict[int, int] = {}

        def size(n) -> int:  # values under n, aliases expanded; memoised per node
            if id(n) in sizes:
                return sizes[id(n)]
            sizes[id(n)] = 1  # a recursive alias counts once (the constructor refuses it anyway)
            if isinstance(n, yaml.SequenceNode):
                total = 1 + sum(size(c) for c in n.value)
            elif isinstance(n, yaml.MappingNode):
                total = 1 + sum(size(k) + size(v) for k, v in n.value)
            else:
                total = 1
            sizes[id(n)] = min(total, MAX_YAML_VALUES + 1)
            return sizes[id(n)]

        if size(node) > MAX_YAML_VALUES:
            raise ConfigError(
                f"{source}: YAML expands to more than {MAX_YAML_VALUES} values once its "
                "aliases (*name) are followed; refused (an alias bomb?)"
            )
        try:
            return loader.construct_document(node)
        except yaml.YAMLError as e:
            raise ConfigError(f"{source}: not valid YAML: {str(e)[:500]}") from None
        except RecursionError:
            raise ConfigError(f"{source}: YAML nests too deep") from None
    finally:
        loader.dispose()


def read_input_bytes(path, what: str, max_bytes: int | None = None) -> bytes:
    """The bytes of a user-supplied file: the one reader of input files. ConfigError naming it
    (and ``what`` it should be) when it is missing, a folder, refused by the operating system
    (permissions, a disk error) or over ``max_bytes`` (None: no limit)."""
    p = Path(path)
    try:
        with open(p, "rb") as f:
            raw = f.read() if max_bytes is None else f.read(max_bytes + 1)
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a folder; give the {what} file") from None
    except (FileNotFoundError, NotADirectoryError):
        raise ConfigError(f"{p}: {what} file not found") from None
    except OSError as e:
        raise ConfigError(f"{p}: cannot read the {what} file ({e.strerror or e})") from None
    if max_bytes is not None and len(raw) > max_bytes:
        raise ConfigError(f"{p}: {what} file is over {max_bytes >> 20} MiB; not a {what}?")
    return raw


def read_text_file(path, what: str, max_bytes: int = MAX_YAML_BYTES) -> str:
    """The UTF-8 text of a user-supplied file (:func:`read_input_bytes`); ConfigError naming it
    also when it is not text."""
    raw = read_input_bytes(path, what, max_bytes)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(
            f"{path}: not a text {what} file (byte {e.start} is not UTF-8); binary?"
        ) from None


def read_yaml_mapping(path, what: str) -> dict:
    """The mapping a YAML file holds (a recipe, a material preset, a rig file); ConfigError naming
    the file when it is missing, unreadable, binary, not YAML, an alias bomb, or not a mapping.
    ``what`` names the kind of file."""
    p = Path(path)
    data = load_yaml(read_text_file(p, what), p)
    if not isinstance(data, dict):
        raise ConfigError(
            f"{p}: a {what} must be a YAML mapping of fields, got {type(data).__name__}"
        )
    return data


def _to_devnull(stream) -> None:
    """Point ``stream``'s file descriptor at /dev/null (later writes, and processes started
    afterwards, go nowhere); quiet where the stream has no descriptor."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, stream.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


def silence_stdout() -> None:
    """After a BrokenPipeError: point stdout at /dev/null so the interpreter's final flush does
    not print a second error (and exit 120)."""
    _to_devnull(sys.stdout)


class _PipeSafe:
    """A text stream (stdout or stderr) that a closed reader cannot stop: the first write or
    flush that meets a closed pipe points the file descriptor at /dev/null (so later writes,
    rich's and tqdm's included, and processes started afterwards, write there) and the work goes
    on. Everything else is the wrapped stream's."""

    def __init__(self, stream):
        self._stream = stream
        self.pipe_closed = False

    def _closed(self) -> None:
        self.pipe_closed = True
        _to_devnull(self._stream)

    def write(self, text):
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._closed()
            return len(text)

    def writelines(self, lines):
        for line in lines:
            self.write(line)

    def flush(self):
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._closed()
            try:  # the buffered text goes to /dev/null now
                self._stream.flush()
            except OSError:
                pass

    def __getattr__(self, name):
        return getattr(self._stream, name)


def quiet_closed_pipes() -> None:
    """Make stdout and stderr survive a closed reader (``hiss-gen render ... | head -1``, a
    terminal gone): progress and tables go nowhere and the job finishes. Called by every
    command's entry point and in worker processes; idempotent."""
    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        if stream is not None and not isinstance(stream, _PipeSafe):
            setattr(sys, name, _PipeSafe(stream))


def safe_name(name: str) -> str:
    """``name`` with every character outside [A-Za-z0-9_] replaced by ``_`` (a renderer id)."""
    return re.sub(r"[^A-Za-z0-9_]", "_", name)


# -- outputs never destroy inputs ---------------------------------------------------------------
def _real(p) -> Path:
    return Path(p).expanduser().resolve()


def dataset_root_of(path) -> Path | None:
    """The dataset folder (one holding ``manifest.json``) that ``path`` is or lies in, else None.
    A ``shards/`` folder belongs to the dataset above it."""
    p = _real(path)
    for d in (p, *p.parents):
        if (d / "manifest.json").is_file():
            return d
    return None


def check_outputs_apart(outputs, inputs, own_dataset=None, inside_ok=()) -> None:
    """Refuse, before any work, outputs that would overwrite what the command reads.

    ``outputs`` and ``inputs`` are ``(option, path)`` pairs (None paths skipped); an output is a
    file the command writes or a folder it writes into. Raises a HissError (exit 2) naming both
    options when an output
    - is one of the inputs (the same file or folder, symlinks followed), or another output;
    - lies inside an input folder (a dataset, a capture folder, a mesh library), except the
      input options listed in ``inside_ok`` (a checkpoint folder that may hold its evaluation);
    - is, or lies inside, a dataset (a folder with ``manifest.json``) other than ``own_dataset``,
      the folder the command itself writes as a dataset (``render --out`` resuming)."""
    outs = [(o, _real(p), p) for o, p in outputs if p is not None]
    ins = [(o, _real(p), p) for o, p in inputs if p is not None]
    own = _real(own_dataset) if own_dataset is not None else None
    for i, (opt, out, shown) in enumerate(outs):
        for opt2, out2, _ in outs[:i]:
            if out == out2:
                raise HissError(
                    f"{opt} {shown}: is also the output {opt2}; give each output its own path"
                )
        for iopt, src, src_shown in ins:
            folder_ok = iopt in inside_ok and src.is_dir()
            if out == src and not folder_ok:
                raise HissError(
                    f"{opt} {shown}: is also the input {iopt} ({src_shown}); writing it "
                    "would destroy that input; choose another path"
                ) from None
            if src.is_dir() and src in out.parents and not folder_ok:
                raise HissError(
                    f"{opt} {shown}: lies inside the input {iopt} ({src_shown}); write "
                    "outputs outside it so that its files stay as they are"
                ) from None
        ds = dataset_root_of(out)
        if (
            ds is not None
            and ds != own
            and not any(ds == src and iopt in inside_ok for iopt, src, _ in ins)
        ):
            raise HissError(
                f"{opt} {shown}: {'is' if ds == out else 'lies inside'} a dataset ({ds} holds "
                "manifest.json); choose a new or empty folder outside it"
            ) from None
