"""Errors that teach: every user-facing error names the file, the field, the bad value and the
allowed values, and suggests the closest name. The CLI maps :class:`HissError` to exit code 2."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class HissError(Exception):
    """A user-facing error (bad input). The CLI prints it without a traceback and exits 2."""

    exit_code = 2


class ConfigError(HissError, ValueError):
    """A malformed recipe, preset, camera file or CLI value."""


class AssetError(HissError, ValueError):
    """A missing or broken mesh, or an unknown asset family."""


def closest(name: str, allowed: Iterable[str]) -> str:
    """`" (did you mean 'x'?)"` for the closest allowed name, or an empty string."""
    m = difflib.get_close_matches(str(name), list(allowed), n=1, cutoff=0.5)
    return f" (did you mean {m[0]!r}?)" if m else ""


def unknown_name(kind: str, name: str, allowed: Iterable[str], where: str = "") -> ConfigError:
    """Build the standard "unknown X" error: names the bad value, the allowed values, the closest."""
    allowed = sorted(allowed)
    loc = f"{where}: " if where else ""
    return ConfigError(
        f"{loc}unknown {kind} {name!r}{closest(name, allowed)}; allowed: {', '.join(allowed)}"
    )
