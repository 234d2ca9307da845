"""Command-line options generated from the config models: one source of names, defaults, help
and checks.

A field ``views_per_scene`` becomes ``--views-per-scene`` (or the ``flag`` of its
``json_schema_extra={"cli": {...}}``), its description the help and the model's default the
default shown. argparse only collects strings (its default is SUPPRESS, so an option not given is
not passed at all and the model's default applies); pydantic converts and checks them, and a bad
value becomes one :class:`~hiss_gen.errors.ConfigError` (exit 2) naming the option, the field,
the value and what it allows.

Per-field ``cli`` keys: ``flag`` (the option string), ``metavar``, ``hidden`` (not an option),
``required``, ``group`` (an argparse group title), ``default`` (the default as shown in the help),
``allowed`` (what a bad value's message says is allowed; a ``Literal`` field lists its values). Booleans that default to True become
``--no-NAME``, those that default to False ``--NAME``; ``list[...]`` fields repeat (``append``).
"""

from __future__ import annotations

import argparse
import types
import typing
from collections.abc import Iterable
from pathlib import Path

from pydantic import ValidationError
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from hiss_gen.errors import ConfigError, closest


def model_fields(model) -> dict[str, FieldInfo]:
    """name -> FieldInfo of a pydantic model class or pydantic dataclass."""
    fields = getattr(model, "model_fields", None)
    return dict(fields if fields is not None else model.__pydantic_fields__)


def _cli(f: FieldInfo) -> dict:
    extra = f.json_schema_extra if isinstance(f.json_schema_extra, dict) else {}
    return dict(extra.get("cli", {}))


def _default(f: FieldInfo):
    if f.default is not PydanticUndefined:
        return f.default
    return f.default_factory() if f.default_factory is not None else PydanticUndefined


def _base_type(ann):
    """``X | None`` -> X; ``Annotated[X, ...]`` -> X."""
    if typing.get_origin(ann) is typing.Annotated:
        ann = typing.get_args(ann)[0]
    if typing.get_origin(ann) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(ann) if a is not type(None)]
        ann = args[0] if len(args) == 1 else ann
    return ann


def flag_of(name: str, f: FieldInfo) -> str:
    """The option string of field ``name``."""
    flag = _cli(f).get("flag")
    if flag:
        return flag
    if _base_type(f.annotation) is bool and _default(f) is True:
        return "--no-" + name.replace("_", "-")
    return "--" + name.replace("_", "-")


def cli_fields(model, only: Iterable[str] | None = None) -> dict[str, FieldInfo]:
    """The fields of ``model`` that are command-line options (``only``: just these)."""
    fields = {n: f for n, f in model_fields(model).items() if not _cli(f).get("hidden")}
    if only is not None:
        keep = list(only)
        fields = {n: fields[n] for n in keep}
    return fields


def _choices(f: FieldInfo) -> tuple | None:
    base = _base_type(f.annotation)
    return typing.get_args(base) if typing.get_origin(base) is typing.Literal else None


def _help(f: FieldInfo, required: bool) -> str:
    text = (f.description or "").strip()
    d = _cli(f).get("default", _default(f))
    if not required and d is not PydanticUndefined and d is not None and not isinstance(d, bool):
        if not isinstance(d, list | dict) or d:
            shown = d if isinstance(d, str | int | float | Path) else ", ".join(map(str, d))
            text += f" (default: {shown})"
    return text.replace("%", "%%")


def add_model_options(parser, model, *, only: Iterable[str] | None = None) -> None:
    """Add one option per CLI field of ``model`` to ``parser`` (an ArgumentParser or group),
    in field order; fields naming a ``group`` go to that argparse group."""
    groups: dict[str, object] = {}
    for name, f in cli_fields(model, only).items():
        cli = _cli(f)
        target = parser
        if cli.get("group"):
            if cli["group"] not in groups:
                groups[cli["group"]] = parser.add_argument_group(cli["group"])
            target = groups[cli["group"]]
        required = bool(cli.get("required"))
        kw: dict = {"dest": name, "default": argparse.SUPPRESS, "help": _help(f, required)}
        base = _base_type(f.annotation)
        if base is bool:
            kw.update(action="store_const", const=not bool(_default(f)))
        else:
            kw["required"] = required
            if typing.get_origin(base) is list:
                kw["action"] = "append"
            choices = _choices(f)
            kw["metavar"] = cli.get("metavar") or (
                "{" + ",".join(map(str, choices)) + "}" if choices else
                flag_of(name, f).lstrip("-").upper().replace("-", "_"))
        target.add_argument(flag_of(name, f), **kw)


def options_given(model, args: argparse.Namespace, only: Iterable[str] | None = None) -> dict:
    """field -> the value given on the command line, for the CLI fields of ``model`` in ``args``."""
    return {n: getattr(args, n) for n in cli_fields(model, only) if hasattr(args, n)}


#: pydantic error type -> our wording (the limit from the error's context)
_REASONS = {"greater_than": "must be > {gt}", "greater_than_equal": "must be >= {ge}",
            "less_than": "must be < {lt}", "less_than_equal": "must be <= {le}",
            "int_parsing": "must be an integer", "int_from_float": "must be an integer",
            "float_parsing": "must be a number", "finite_number": "must be a finite number",
            "bool_parsing": "must be true or false"}


def _reason(err: dict, choices: tuple | None = None) -> str:
    if err["type"] == "literal_error" and choices:
        return f"unknown value{closest(str(err.get('input')), [str(c) for c in choices])}"
    text = _REASONS.get(err["type"])
    if text:
        try:
            return text.format(**err.get("ctx", {}))
        except (KeyError, IndexError):
            pass
    return err["msg"].removeprefix("Value error, ")


def build(model, values: dict, extra: dict | None = None):
    """``model(**values, **extra)``; a ValidationError becomes one ConfigError naming, per bad
    field, its option (when given on the command line), the field, the value and the reason."""
    try:
        return model(**values, **(extra or {}))
    except ValidationError as e:
        fields = model_fields(model)
        msgs = []
        for err in e.errors():
            loc = err["loc"][0] if err["loc"] else None
            choices = _choices(fields[loc]) if loc in fields else None
            reason = _reason(err, choices)
            allowed = ""
            if loc in fields and "allowed:" not in reason:
                allowed = _cli(fields[loc]).get("allowed") or (", ".join(map(str, choices)) if choices else "")
                allowed = f"; allowed: {allowed}" if allowed else ""
            if loc in fields and loc in values:
                val = values[loc]
                shown = ",".join(map(str, val)) if isinstance(val, list) else val
                msgs.append(f"{flag_of(loc, fields[loc])} {shown!s} (field {loc}): {reason}{allowed}")
            elif loc in fields:
                msgs.append(f"{loc}: {reason}{allowed}")
            else:
                msgs.append(reason)
        raise ConfigError("; ".join(msgs)) from None
