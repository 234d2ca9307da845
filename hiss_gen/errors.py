"""Errors that teach: every user-facing error names the file, the field, the bad value and the
allowed values, and suggests the closest name. The CLI maps :class:`HissError` to exit code 2."""

from __future__ import annotations

import difflib
import re
import types
import typing
from collections.abc import Iterable
from typing import TYPE_CHECKING, Annotated

if TYPE_CHECKING:  # pydantic costs ~0.5 s to import; only the formatter needs it
    from pydantic import BaseModel, ValidationError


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


# -- pydantic validation errors ---------------------------------------------------------------
def format_validation(source, err: ValidationError, model: type[BaseModel], what: str) -> str:
    """A pydantic ``ValidationError`` of ``model`` read from ``source`` as one message:
    ``{source}: invalid {what}: field 'a.b[0]': {msg} (got {value})``, or with several errors a
    head line and one indented line per field. An unknown field lists the allowed fields of its
    section and the closest one; a missing one says so."""
    lines = []
    for e in err.errors():
        loc = e["loc"]
        where = _loc_str(loc)
        msg = e["msg"].removeprefix("Value error, ")
        m = re.match(r"^(\w+): (.*)$", msg, flags=re.S)
        if not where and m:  # a whole-model check that names its field first ("cls: ...")
            where, msg = m.group(1), m.group(2)
        if e["type"] == "extra_forbidden":
            allowed = _fields_at(model, loc[:-1])
            msg = f"unknown field{closest(str(loc[-1]), allowed)}; allowed: {', '.join(allowed)}"
        elif e["type"] == "missing":
            msg = "required field is missing"
        elif e["type"] == "literal_error":  # a Literal field: the names it allows, the closest
            allowed = re.findall(r"'([^']*)'", str((e.get("ctx") or {}).get("expected", "")))
            got = e.get("input")
            msg = (
                f"unknown value {_short(got, 40)}{closest(str(got), allowed) if isinstance(got, str) else ''}; "
                f"allowed: {', '.join(allowed)}"
            )
        elif e["type"] not in ("value_error", "assertion_error") and not isinstance(
            e.get("input"), dict
        ):
            msg += f" (got {_short(e.get('input'))})"
        lines.append(f"field {where or '(top level)'!r}: {msg}")
    if len(lines) == 1:
        return f"{source}: invalid {what}: {lines[0]}"
    return f"{source}: invalid {what} ({len(lines)} errors):\n  " + "\n  ".join(lines)


def _short(v, n: int = 80) -> str:
    """``repr(v)`` in at most ``n`` characters, bounded *before* it is built (a huge nested value,
    an alias bomb's, is never turned into text whole)."""
    import reprlib

    r = reprlib.Repr()
    r.maxlevel, r.maxlist, r.maxtuple, r.maxdict, r.maxset = 2, 4, 4, 4, 4
    r.maxstring = r.maxother = r.maxlong = n
    s = r.repr(v)
    return s if len(s) <= n else s[: n - 3] + "..."


def _loc_str(loc) -> str:
    """``("furniture", 0, "size")`` -> ``furniture[0].size``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _unwrap(tp):
    """The type inside ``Annotated[...]`` and ``X | None``."""
    while True:
        origin = typing.get_origin(tp)
        if origin is Annotated:
            tp = typing.get_args(tp)[0]
        elif origin in (typing.Union, types.UnionType):
            tp = [a for a in typing.get_args(tp) if a is not type(None)][0]
        else:
            return tp


def _fields_at(model: type[BaseModel], loc) -> list[str]:
    """Field names (sorted) of the model section at ``loc`` (for unknown-field errors)."""
    from pydantic import BaseModel

    tp = model
    for part in loc:
        tp = _unwrap(tp)
        origin = typing.get_origin(tp)
        if isinstance(tp, type) and issubclass(tp, BaseModel) and isinstance(part, str):
            if part not in tp.model_fields:
                return []
            tp = tp.model_fields[part].annotation
        elif origin is list:
            tp = typing.get_args(tp)[0]
        elif origin is tuple and isinstance(part, int):
            args = typing.get_args(tp)
            tp = args[0] if len(args) == 2 and args[1] is Ellipsis else args[part]
        elif origin is dict:
            tp = typing.get_args(tp)[1]
        else:
            return []
    tp = _unwrap(tp)
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return sorted(tp.model_fields)
    return []
