"""Mitsuba variant selection: find a libLLVM >= 16 for the fast ``llvm_ad_rgb`` variant, else
fall back to ``scalar_rgb`` with one clear warning.

Why: Dr.Jit's LLVM backend aborts the whole process ("LLVM ERROR: Cannot select ... fminimum")
when it loads an LLVM older than 16, and by default it loads whatever ``libLLVM.so`` it finds
first. So the library is chosen here, by version, and handed to Dr.Jit through
``DRJIT_LIBLLVM_PATH`` *before* the variant is set. Order of preference:

1. ``$DRJIT_LIBLLVM_PATH`` when it names an existing file (a file whose name shows a version
   below 16 is rejected with a warning instead of crashing later);
2. the newest libLLVM >= 16 found by :data:`SEARCH_GLOBS` (Debian/Ubuntu multiarch folders,
   ``/usr/lib/llvm-N``, ``/usr/lib64``, ``/usr/local``, Homebrew, ``$CONDA_PREFIX``).

``mitsuba`` is imported only inside the functions (never at module import).
"""

from __future__ import annotations

import glob
import os
import re
import warnings
from collections.abc import Iterable, Mapping
from hiss_gen.errors import ConfigError, HissError, unknown_name

ENV_VAR = "DRJIT_LIBLLVM_PATH"
MIN_LLVM = 16
FAST_VARIANT = "llvm_ad_rgb"
FALLBACK_VARIANT = "scalar_rgb"
CUDA_VARIANT = "cuda_ad_rgb"
#: ``hiss-gen render --variant`` choices -> Mitsuba variant (``auto``: :func:`variant_for`)
VARIANT_CHOICES: dict[str, str | None] = {
    "auto": None,
    "cuda": CUDA_VARIANT,
    "llvm": FAST_VARIANT,
    "scalar": FALLBACK_VARIANT,
}

#: Where libLLVM usually lives. ``{conda}`` is replaced by ``$CONDA_PREFIX`` when set.
SEARCH_GLOBS: tuple[str, ...] = (
    "/usr/lib/x86_64-linux-gnu/libLLVM*.so*",
    "/usr/lib/aarch64-linux-gnu/libLLVM*.so*",
    "/usr/lib/llvm-*/lib/libLLVM*.so*",
    "/usr/lib64/libLLVM*.so*",
    "/usr/lib64/llvm*/lib/libLLVM*.so*",
    "/usr/lib/libLLVM*.so*",
    "/usr/local/lib/libLLVM*.so*",
    "/usr/local/opt/llvm*/lib/libLLVM*.dylib",
    "/opt/homebrew/opt/llvm*/lib/libLLVM*.dylib",
    "{conda}/lib/libLLVM*.so*",
    "{conda}/lib/libLLVM*.dylib",
)

_NAME_PATTERNS = (
    re.compile(r"^libLLVM-(\d+)"),  # libLLVM-19.so, libLLVM-14.0.6.so.1, libLLVM-17git.so
    re.compile(r"^libLLVM\.so\.(\d+)"),  # libLLVM.so.19.1
    re.compile(r"^libLLVM\.(\d+)\.dylib"),  # libLLVM.18.dylib
)
_DIR_PATTERN = re.compile(
    r"llvm[-@]?(\d+)(?:[./]|$)", re.IGNORECASE
)  # /usr/lib/llvm-18/lib, llvm@17

_warned: set[str] = set()


class RenderWarning(UserWarning):
    """Rendering works but slower or less faithfully than it could (e.g. scalar fallback)."""


def llvm_version(path: str) -> int | None:
    """Major LLVM version of a library path, read from its file name, the name it links to, or an
    ``llvm-N`` folder in the path; ``None`` when no version shows."""
    names = [os.path.basename(path)]
    try:
        real = os.path.realpath(path)
        names.append(os.path.basename(real))
    except OSError:
        real = path
    for name in names:
        for pat in _NAME_PATTERNS:
            m = pat.match(name)
            if m:
                return int(m.group(1))
    for p in (path, real):
        m = _DIR_PATTERN.search(os.path.dirname(p))
        if m:
            return int(m.group(1))
    return None


def candidate_paths(
    globs: Iterable[str] = SEARCH_GLOBS, env: Mapping[str, str] | None = None
) -> list[str]:
    """Existing files matching ``globs`` (sorted, de-duplicated)."""
    env = os.environ if env is None else env
    conda = env.get("CONDA_PREFIX", "")
    out: set[str] = set()
    for g in globs:
        if "{conda}" in g:
            if not conda:
                continue
            g = g.replace("{conda}", conda)
        out.update(p for p in glob.glob(g) if os.path.isfile(p))
    return sorted(out)


def find_libllvm(
    env: Mapping[str, str] | None = None,
    candidates: Iterable[str] | None = None,
    min_version: int = MIN_LLVM,
) -> tuple[str | None, list[str]]:
    """Choose the libLLVM for Dr.Jit.

    ``env``: environment (default ``os.environ``); ``candidates``: library paths to consider
    (default: :func:`candidate_paths`). Returns ``(path or None, notes)`` where ``notes`` explain
    rejected choices (for the warning)."""
    env = os.environ if env is None else env
    notes: list[str] = []
    forced = env.get(ENV_VAR, "").strip()
    if forced:
        if not os.path.isfile(forced):
            notes.append(f"${ENV_VAR}={forced!r} does not exist")
        else:
            v = llvm_version(forced)
            if v is not None and v < min_version:
                notes.append(f"${ENV_VAR}={forced!r} is LLVM {v}, Mitsuba needs >= {min_version}")
            else:
                return forced, notes
    paths = list(candidate_paths(env=env) if candidates is None else candidates)
    good = []
    for p in paths:
        v = llvm_version(p)
        if v is not None and v >= min_version and os.path.isfile(p):
            good.append((v, p))
    if good:
        # newest version; among equal versions prefer the shortest (canonical) name
        good.sort(key=lambda vp: (-vp[0], len(vp[1]), vp[1]))
        return good[0][1], notes
    older = sorted({llvm_version(p) for p in paths} - {None})
    if older:
        notes.append(f"only LLVM {', '.join(map(str, older))} found (need >= {min_version})")
    else:
        notes.append("no libLLVM found")
    return None, notes


def cuda_available() -> bool:
    """Whether Dr.Jit finds a CUDA device. Without an NVIDIA driver library (``libcuda``) it is
    False at once, without importing Dr.Jit (whose CUDA probe costs a start-up)."""
    import ctypes.util

    if ctypes.util.find_library("cuda") is None:
        return False
    try:
        import drjit as dr

        return bool(dr.has_backend(dr.JitBackend.CUDA))
    except Exception:  # a driver without a device, or a Dr.Jit built without CUDA
        return False


def variant_for(choice: str, cuda: bool | None = None) -> str | None:
    """The Mitsuba variant of a ``--variant`` choice (:data:`VARIANT_CHOICES`): ``auto`` is
    ``cuda_ad_rgb`` when Dr.Jit finds a CUDA device (``cuda``: that answer, None to probe with
    :func:`cuda_available`), else None (``llvm_ad_rgb`` when a libLLVM >= 16 is found, else
    ``scalar_rgb``, by :func:`select_variant`); ``cuda`` without a device and ``llvm`` without a
    libLLVM >= 16 are a ConfigError naming the option. The same integrators run on each."""
    if choice not in VARIANT_CHOICES:
        raise unknown_name("--variant value", choice, VARIANT_CHOICES)
    if choice in ("auto", "cuda"):
        has = cuda_available() if cuda is None else cuda
        if has:
            return CUDA_VARIANT
        if choice == "cuda":
            raise ConfigError(
                "--variant cuda: Dr.Jit finds no CUDA device here (no NVIDIA GPU or driver); "
                "use --variant auto (llvm on this machine) or llvm"
            )
        return None
    if choice == "llvm":
        try:
            select_variant(FAST_VARIANT)
        except HissError as e:
            raise ConfigError(f"--variant llvm: {e}") from None
    return VARIANT_CHOICES[choice]


def select_variant(
    requested: str | None = None,
    env: Mapping[str, str] | None = None,
    candidates: Iterable[str] | None = None,
) -> tuple[str, str | None, str | None]:
    """Decide the variant without importing Mitsuba.

    Returns ``(variant, libllvm_path or None, warning text or None)``. ``requested`` names a
    variant explicitly (``llvm_*`` then requires a suitable libLLVM: HissError otherwise);
    ``None`` means auto: ``llvm_ad_rgb`` when a libLLVM >= 16 is found, else ``scalar_rgb``."""

    needs_llvm = requested is None or requested.startswith("llvm_")
    path, notes = find_libllvm(env, candidates) if needs_llvm else (None, [])
    if requested is not None:
        if requested.startswith("llvm_") and path is None:
            raise HissError(
                f"Mitsuba variant {requested!r} needs libLLVM >= {MIN_LLVM} ({'; '.join(notes)}); "
                f"install it (Debian/Ubuntu: apt-get install libllvm19) or set {ENV_VAR}, or use "
                f"variant {FALLBACK_VARIANT!r}"
            )
        return requested, path, None
    if path is not None:
        return FAST_VARIANT, path, None
    msg = (
        f"Mitsuba falls back to the slow '{FALLBACK_VARIANT}' variant (about 2.6x slower, and the "
        f"IR pass then uses the plain path tracer: no projector dots through glass) because "
        f"{'; '.join(notes)}. Install libLLVM >= {MIN_LLVM} (Debian/Ubuntu: apt-get install "
        f"libllvm19) or point {ENV_VAR} at it."
    )
    return FALLBACK_VARIANT, None, msg


def ensure_variant(requested: str | None = None):
    """Import Mitsuba with the chosen variant set and return the ``mitsuba`` module.

    ``requested``: a variant name, or ``None`` for the automatic choice (made once per process).
    Sets ``DRJIT_LIBLLVM_PATH`` before the LLVM backend starts; warns once per process (category
    :class:`RenderWarning`) on the scalar fallback. Cheap when the variant is already set."""
    import mitsuba as mi

    if requested not in _choices:
        _choices[requested] = select_variant(requested)
    variant, path, msg = _choices[requested]
    if mi.variant() != variant:
        if path is not None:
            os.environ[ENV_VAR] = path
        if variant not in mi.variants():
            raise HissError(
                f"Mitsuba variant {variant!r} is not available; available: {', '.join(mi.variants())}"
            )
        mi.set_variant(variant)
        if variant.startswith("llvm_"):
            import drjit as dr

            if not dr.has_backend(dr.JitBackend.LLVM):
                if requested is not None:
                    raise HissError(f"Dr.Jit could not start its LLVM backend with {path!r}")
                msg = f"Dr.Jit could not start its LLVM backend with {path!r}; using {FALLBACK_VARIANT!r}"
                variant = FALLBACK_VARIANT
                _choices[requested] = (variant, None, msg)
                mi.set_variant(variant)
    if msg:
        warn_once(msg)
    return mi


def warn_once(msg: str) -> None:
    """Emit ``msg`` as a :class:`RenderWarning` once per process."""
    if msg not in _warned:
        _warned.add(msg)
        warnings.warn(msg, RenderWarning, stacklevel=3)


#: Variant decisions made in this process, by requested name (the library search runs once).
_choices: dict[str | None, tuple[str, str | None, str | None]] = {}


def set_threads(threads: int | None) -> None:
    """Render threads for both scalar and LLVM variants (``None``: all cores)."""
    import drjit as dr

    n = threads if threads is not None else (os.cpu_count() or 1)
    if dr.thread_count() != n:
        dr.set_thread_count(int(n))
