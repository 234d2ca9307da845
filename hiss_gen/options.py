"""Command-line options generated from config classes: the one source of every option's name,
default, help, choices and bounds, for both halves of the toolkit.

A config is either a pydantic model (``hiss-gen render``'s :class:`~hiss_gen.run.render.RenderJobConfig`
and :class:`~hiss_gen.run.dataset_run.RunOptions`) or a plain dataclass (the d3roma configs,
``hiss-gen validate``'s options). :func:`option_specs` reads either into :class:`OptionSpec`
rows, and :func:`add_options` turns those rows into argparse options; one set of rules:

- the flag is ``--field-name``, or the field's declared ``flag``; a boolean that defaults to
  True is ``--no-field-name`` (store False), any other boolean ``--field-name`` (store True);
- the help is the field's description (a pydantic ``description``, or the first sentence of a
  dataclass field's attribute docstring) plus ``(default: X)``;
- a ``Literal`` annotation or declared ``choices`` are the allowed names; ``ge``/``gt``/``le``/
  ``lt`` the bounds (pydantic constraints, or :func:`bounded` metadata).

Where values are converted differs by kind, and nothing else does: a dataclass field's value
is converted and checked by its argparse ``type`` (exit 2 naming the flag) and again on every
config object by :func:`check_fields`; a pydantic field's string is collected (argparse default
SUPPRESS, so an option not given is not passed) and converted by the model in :func:`build`,
which names the option of each bad field. Every generated argparse action carries its
:class:`OptionSpec` as ``action.spec``, so the generated bad-input test
(``tests/cli/test_every_option.py``) enumerates options from the configs.

Per-field settings: a dataclass field declares them with :func:`bounded`; a pydantic field in
``json_schema_extra={"cli": {...}}`` (keys ``flag``, ``metavar``, ``hidden``, ``required``,
``group``, ``default`` (as shown), ``allowed`` (what a bad value's message says is allowed)).

Standard library and :mod:`hiss_gen.errors` at import (pydantic only where a pydantic model is
given), so d3roma may import it.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import math
import re
import textwrap
import types
import typing
from collections.abc import Iterable

from hiss_gen.errors import ConfigError, closest

#: a sentence ends at ". " (or the text's end), not after these abbreviations
_ABBREV = ("e.g.", "i.e.", "etc.", "eq.", "eqs.", "vs.", "approx.")
_UNSET = object()
_BOUND_KEYS = ("ge", "gt", "le", "lt")


# -- dataclass field docs ------------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def _own_docs(cls: type) -> dict[str, str]:
    """field -> attribute docstring of the fields ``cls`` itself declares (its source, by ast)."""
    try:
        src = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):  # no source (built in a REPL, frozen): the help has no text
        return {}
    node = ast.parse(src).body[0]
    docs, body = {}, getattr(node, "body", [])
    for a, b in zip(body, body[1:]):
        if (
            isinstance(a, ast.AnnAssign)
            and isinstance(a.target, ast.Name)
            and isinstance(b, ast.Expr)
            and isinstance(b.value, ast.Constant)
            and isinstance(b.value.value, str)
        ):
            docs[a.target.id] = inspect.cleandoc(b.value.value)
    return docs


def field_docs(cls: type) -> dict[str, str]:
    """field -> attribute docstring of dataclass ``cls``, inherited ones included (a subclass
    that redeclares a field without a docstring keeps its base class's)."""
    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if dataclasses.is_dataclass(klass):
            out.update(_own_docs(klass))
    return out


def first_sentence(text: str) -> str:
    """The first sentence of a docstring on one line, rST ````literal```` marks dropped."""
    text = " ".join(text.replace("``", "").split())
    for m in re.finditer(r"\.(\s|$)", text):
        head = text[: m.start() + 1]
        if not head.endswith(_ABBREV):
            return head
    return text


def field_default(cls: type, name: str):
    """The dataclass default of field ``name`` (``default_factory`` called)."""
    f = {f.name: f for f in dataclasses.fields(cls)}[name]
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    raise KeyError(f"{cls.__name__}.{name} has no default")


def field_type(cls: type, name: str):
    """The resolved annotation of dataclass field ``name``, ``X | None`` read as ``X``."""
    return _unoptional(typing.get_type_hints(cls)[name])


def _unoptional(ann):
    """``X | None`` -> X; ``Annotated[X, ...]`` -> X."""
    if typing.get_origin(ann) is typing.Annotated:
        ann = typing.get_args(ann)[0]
    if typing.get_origin(ann) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(ann) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return ann


# -- bounds: declared on the field, checked on the command line and on every config object ------
def bounded(
    default=dataclasses.MISSING,
    *,
    default_factory=dataclasses.MISSING,
    ge=None,
    gt=None,
    le=None,
    lt=None,
    choices=None,
    check=None,
    flag: str | None = None,
    option: bool = True,
    metavar: str | None = None,
    dest: str | None = None,
):
    """A dataclass field whose value (each item, for a tuple) must satisfy the bounds
    (``ge``/``gt``/``le``/``lt``), be one of ``choices`` (names) and pass ``check`` (a function
    raising ValueError with the reason). :func:`check_fields` enforces them on a config object
    (a loaded ``config.json``, an API caller's); :func:`add_options` in the option's argparse
    type (exit 2 naming the flag).

    Command line: ``flag`` the option string where it is not ``--field-name`` (it also names
    the field in messages, e.g. ``"--data PATH@WEIGHT"`` for a field set inside another
    option); ``option=False``: not a command-line option; ``metavar``/``dest``: argparse's."""
    meta = {
        "bounds": {k: v for k, v in zip(_BOUND_KEYS, (ge, gt, le, lt)) if v is not None},
        "choices": tuple(choices) if choices is not None else None,
        "check": check,
        "flag": flag,
        "option": option,
        "metavar": metavar,
        "dest": dest,
    }
    return dataclasses.field(default=default, default_factory=default_factory, metadata=meta)


def _num(x) -> str:
    """A bound or value as a message shows it: whole numbers in full (up to 24 digits)."""
    return str(x)[:24] if isinstance(x, int) else f"{x:g}"


def _bound_problem(value, meta) -> str | None:
    """Why ``value`` breaks the field's bounds (``meta``: its :func:`bounded` metadata), or None."""
    items = value if isinstance(value, (tuple, list)) else (value,)
    for v in items:
        if v is None:
            continue
        if isinstance(v, float) and not math.isfinite(v):
            return f"must be a finite number, got {v}"
        b = meta.get("bounds") or {}
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            for op, text in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
                lim = b.get(op)
                if lim is None:
                    continue
                ok = {"ge": v >= lim, "gt": v > lim, "le": v <= lim, "lt": v < lim}[op]
                if not ok:
                    return f"must be {text} {_num(lim)}, got {_num(v)}"
    allowed = meta.get("choices")
    if allowed is not None and value is not None and value not in allowed:  # None: unset
        return (
            f"unknown value {str(value)[:40]!r}{closest(value, map(str, allowed))}; allowed: "
            f"{', '.join(map(str, allowed))}"
        )
    if meta.get("check") is not None:
        try:
            meta["check"](value)
        except ValueError as e:
            return str(e)
    return None


@functools.lru_cache(maxsize=None)
def _field_checks(cls: type) -> dict[str, dict]:
    """field -> what is checked on it: its :func:`bounded` metadata, with a ``Literal``
    annotation's names as ``choices`` where none are declared."""
    hints = typing.get_type_hints(cls)
    out = {}
    for f in dataclasses.fields(cls):
        meta = dict(f.metadata)
        lit = _literal(hints[f.name])
        if lit and not meta.get("choices"):
            meta["choices"] = lit
            meta.setdefault("bounds", {})
        out[f.name] = meta
    return out


def flag_for(cls: type, name: str) -> str:
    """The command-line option that sets dataclass field ``name`` (its declared ``flag``, else
    ``--field-name``): what messages about the field name."""
    f = {f.name: f for f in dataclasses.fields(cls)}[name]
    return f.metadata.get("flag") or "--" + name.replace("_", "-")


def check_fields(obj, where: str = "") -> None:
    """Enforce every :func:`bounded` field of config dataclass ``obj`` (nested dataclasses and
    lists of them included) and refuse NaN / inf in every float field: ConfigError naming the
    field and its command-line option."""
    checks = _field_checks(type(obj))
    for f in dataclasses.fields(obj):
        v, meta = getattr(obj, f.name), checks[f.name]
        name = f"{where}.{f.name}" if where else f.name
        items = v if isinstance(v, (list, tuple)) else [v]
        for i, item in enumerate(items):
            if dataclasses.is_dataclass(item):
                check_fields(item, f"{name}[{i}]" if isinstance(v, list) else name)
        why = (
            _bound_problem(v, meta)
            if "bounds" in meta
            else next(
                (
                    f"must be a finite number, got {x}"
                    for x in items
                    if isinstance(x, float) and not math.isfinite(x)
                ),
                None,
            )
        )
        if why:
            flag = meta.get("flag") or "--" + f.name.replace("_", "-")
            raise ConfigError(f"{name} ({flag}): {why}")


# -- argparse types ----------------------------------------------------------------------------
def strict_int(text: str) -> int:
    """argparse type: a whole number in ASCII digits with an optional sign (``int`` alone takes
    ``1_000`` and other scripts' digits)."""
    if not re.fullmatch(r"[+-]?[0-9]+", text.strip(), flags=re.ASCII):
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
    return int(text)


def strict_float(text: str) -> float:
    """argparse type: a finite number (``nan`` and ``inf`` refused)."""
    try:
        if not text.isascii():  # float() takes other scripts' digits too
            raise ValueError
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


strict_int.kind = "int"
strict_float.kind = "float"


def _with_bounds(typ, meta):
    """``typ`` followed by the field's bounds check, as one argparse type. The result carries
    ``kind`` (``int``/``float``, from ``typ``), ``bounds`` and ``choices`` (declared), so the
    generated bad-input test knows what a hand-written numeric option allows."""

    def parse(text):
        v = typ(text)
        why = _bound_problem(v, meta)
        if why:
            raise argparse.ArgumentTypeError(why)
        return v

    parse.__name__ = getattr(typ, "__name__", "value")
    parse.kind = getattr(typ, "kind", None)
    parse.bounds = dict(meta.get("bounds") or {}) if meta.get("bounds") is not None else None
    parse.choices = meta.get("choices")
    return parse


def number(kind: str = "int", *, ge=None, gt=None, le=None, lt=None, check=None):
    """An argparse type for a hand-written option: ``kind`` ``int`` (ASCII digits) or ``float``
    (finite) within the bounds, the same checks and messages as a :func:`bounded` field's."""
    meta = {
        "bounds": {k: v for k, v in zip(_BOUND_KEYS, (ge, gt, le, lt)) if v is not None},
        "check": check,
    }
    return _with_bounds({"int": strict_int, "float": strict_float}[kind], meta)


def size(text: str) -> tuple[int, int]:
    """``WxH`` -> ``(W, H)`` px, both > 0, ASCII digits (argparse type: a bad value exits 2
    naming the option)."""
    m = re.fullmatch(r"\s*([0-9]+)\s*[xX]\s*([0-9]+)\s*", text, flags=re.ASCII)
    if not m or int(m[1]) <= 0 or int(m[2]) <= 0 or max(int(m[1]), int(m[2])) > 65536:
        raise argparse.ArgumentTypeError(
            f"expected WxH with positive sizes up to 65536 (e.g. 320x240), got {text!r}"
        )
    return int(m[1]), int(m[2])


def words(text: str) -> tuple[str, ...]:
    """``a,b,c`` -> ``("a", "b", "c")`` (empty items dropped)."""
    return tuple(w for w in text.split(",") if w)


def show_default(value) -> str:
    """A default as the help shows it: sizes ``WxH``, booleans on/off, empty values ``none``."""
    if value is None or value == "" or value == ():
        return "none"
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, tuple) and len(value) == 2 and all(isinstance(v, int) for v in value):
        return f"{value[0]}x{value[1]}"
    if isinstance(value, tuple):
        return ",".join(str(v) for v in value)
    return f"{value:g}" if isinstance(value, float) else str(value)


# -- the field rows ------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class OptionSpec:
    """One command-line option of a config field (what :func:`add_options` generates)."""

    name: str
    """The config field."""
    flag: str
    """The option string (``--views-per-scene``; ``--no-ir-noise`` for a default-True bool)."""
    dest: str
    """The argparse namespace attribute (the field name unless declared)."""
    kind: str
    """``bool``, ``int``, ``float``, ``str``, ``size`` (WxH), ``words`` (a,b,c), ``list``
    (repeated) or ``other`` (text the config parses)."""
    default: typing.Any
    """The config's default (the help shows it)."""
    help: str
    choices: tuple | None
    """The allowed names (a ``Literal`` or declared choices), or None."""
    bounds: dict | None
    """The declared ``ge``/``gt``/``le``/``lt`` of a numeric field (None: undeclared)."""
    metavar: str | None
    group: str | None
    """The argparse group title (pydantic ``cli.group``), or None."""
    required: bool
    typed: bool
    """True: argparse converts and checks the value (dataclasses); False: the string goes to
    the model, which converts and checks it in :func:`build` (pydantic)."""
    meta: dict = dataclasses.field(default_factory=dict, compare=False, repr=False)
    """The dataclass field's :func:`bounded` metadata (its argparse type checks it)."""


def _kind(ann) -> str:
    """The command-line kind of an annotation; a union (``int | Sequence[int]``) is read as its
    first member."""
    ann = _unoptional(ann)
    if typing.get_origin(ann) in (typing.Union, types.UnionType):
        ann = typing.get_args(ann)[0]
    if ann is bool:
        return "bool"
    if ann in (int, float, str):
        return ann.__name__
    if typing.get_origin(ann) is typing.Literal:
        return "str"
    if typing.get_origin(ann) is tuple:
        args = typing.get_args(ann)
        if len(args) == 2 and args[1] is Ellipsis:
            return "words"
        if args == (int, int):
            return "size"
    if typing.get_origin(ann) is list:
        return "list"
    return "other"


def _literal(ann) -> tuple | None:
    ann = _unoptional(ann)
    return typing.get_args(ann) if typing.get_origin(ann) is typing.Literal else None


def _flag(name: str, kind: str, default, declared: str | None) -> str:
    if declared:
        return declared
    if kind == "bool" and default is True:
        return "--no-" + name.replace("_", "-")
    return "--" + name.replace("_", "-")


def _help(text: str, default, required: bool) -> str:
    """``text (default: X)``; nothing added where the text says its default already, for a
    required option, a flag, or a default of None, "" or an empty list (nothing to show)."""
    text = " ".join(text.split())
    if (
        "(default" in text
        or required
        or default is None
        or isinstance(default, bool)
        or default == ""
    ):
        return text
    if isinstance(default, (list, dict, tuple)) and not default:
        return text
    return f"{text} (default: {show_default(tuple(default) if isinstance(default, list) else default)})".strip()


def _is_pydantic(cls) -> bool:
    return hasattr(cls, "model_fields") or hasattr(cls, "__pydantic_fields__")


def model_fields(model) -> dict:
    """name -> pydantic FieldInfo of a pydantic model class or pydantic dataclass."""
    fields = getattr(model, "model_fields", None)
    return dict(fields if fields is not None else model.__pydantic_fields__)


def _pydantic_cli(f) -> dict:
    extra = f.json_schema_extra if isinstance(f.json_schema_extra, dict) else {}
    return dict(extra.get("cli", {}))


def _pydantic_default(f):
    from pydantic_core import PydanticUndefined

    if f.default is not PydanticUndefined:
        return f.default
    return f.default_factory() if f.default_factory is not None else None


def _pydantic_specs(model) -> dict[str, OptionSpec]:
    out = {}
    for name, f in model_fields(model).items():
        cli = _pydantic_cli(f)
        if cli.get("hidden"):
            continue
        kind, default = _kind(f.annotation), _pydantic_default(f)
        bounds = (
            {
                k: getattr(m, k)
                for m in f.metadata
                for k in _BOUND_KEYS
                if getattr(m, k, None) is not None
            }
            if kind in ("int", "float")
            else None
        )
        choices = _literal(f.annotation)
        flag = _flag(name, kind, default, cli.get("flag"))
        required = bool(cli.get("required"))
        shown = cli.get("default", default)
        metavar = cli.get("metavar") or (
            "{" + ",".join(map(str, choices)) + "}"
            if choices
            else flag.lstrip("-").upper().replace("-", "_")
        )
        out[name] = OptionSpec(
            name=name,
            flag=flag,
            dest=name,
            kind=kind,
            default=default,
            help=_help((f.description or "").strip(), shown, required),
            choices=choices,
            bounds=bounds or None,
            metavar=metavar,
            group=cli.get("group"),
            required=required,
            typed=False,
            meta={"allowed": cli.get("allowed")},
        )
    return out


def _dataclass_specs(cls) -> dict[str, OptionSpec]:
    out, docs, hints, checks = {}, field_docs(cls), typing.get_type_hints(cls), _field_checks(cls)
    for f in dataclasses.fields(cls):
        meta = checks[f.name]
        ann = hints[f.name]
        if (
            meta.get("option") is False
            or dataclasses.is_dataclass(_unoptional(ann))
            or typing.get_origin(_unoptional(ann)) is list
        ):
            continue  # not an option, or a nested section / list of them
        kind, default = _kind(ann), field_default(cls, f.name)
        choices = meta.get("choices")
        flag = _flag(f.name, kind, default, meta.get("flag"))
        out[f.name] = OptionSpec(
            name=f.name,
            flag=flag,
            dest=meta.get("dest") or f.name,
            kind=kind,
            default=default,
            help=_help(first_sentence(docs.get(f.name, "")), default, False),
            choices=choices,
            bounds=dict(meta["bounds"]) if kind in ("int", "float") and "bounds" in meta else None,
            metavar=meta.get("metavar") or ("WxH" if kind == "size" else None),
            group=None,
            required=False,
            typed=True,
            meta=meta,
        )
    return out


def option_specs(cls, only: Iterable[str] | None = None) -> dict[str, OptionSpec]:
    """field -> :class:`OptionSpec` of every command-line field of config class ``cls`` (a
    pydantic model or a dataclass), in field order (``only``: just these, in that order)."""
    specs = _pydantic_specs(cls) if _is_pydantic(cls) else _dataclass_specs(cls)
    if only is not None:
        specs = {n: specs[n] for n in only}
    return specs


_TYPES = {"int": strict_int, "float": strict_float, "str": str, "size": size, "words": words}


def add_options(
    parser,
    cls,
    only: Iterable[str] | None = None,
    *,
    parser_default=_UNSET,
    groups: dict | None = None,
) -> list[argparse.Action]:
    """Add one option per command-line field of config class ``cls`` to ``parser`` (an
    ArgumentParser or group), in field order (``only``: just these). Each action carries its
    :class:`OptionSpec` as ``action.spec``.

    ``parser_default`` (dataclasses): what the namespace holds when an option is not given
    (default: the field's default; ``None`` for "unset keeps the preset / saved value"; the
    help shows the field's default either way). Pydantic options are absent from the namespace
    when not given, so the model's default applies. ``groups``: title -> argparse group, shared
    between calls (fields naming a ``group`` go there)."""
    groups = {} if groups is None else groups
    actions = []
    for spec in option_specs(cls, only).values():
        target = parser
        if spec.group:
            if spec.group not in groups:
                groups[spec.group] = parser.add_argument_group(spec.group)
            target = groups[spec.group]
        kw: dict = {"dest": spec.dest, "help": spec.help.replace("%", "%%")}
        if not spec.typed:
            kw["default"] = argparse.SUPPRESS
            if spec.kind == "bool":
                kw.update(action="store_const", const=not bool(spec.default))
            else:
                kw.update(required=spec.required, metavar=spec.metavar)
                if spec.kind == "list":
                    kw["action"] = "append"
        else:
            kw["default"] = spec.default if parser_default is _UNSET else parser_default
            if spec.kind == "bool":
                kw["action"] = "store_false" if spec.default is True else "store_true"
            elif spec.kind in _TYPES:
                meta = {**spec.meta, "choices": spec.choices}  # declared, or a Literal's names
                typ = _TYPES[spec.kind]
                if spec.kind in ("int", "float") or meta.get("bounds") is not None or spec.choices:
                    typ = _with_bounds(typ, meta)
                    if spec.kind in ("int", "float") and spec.bounds is None:
                        typ.bounds = None  # undeclared: the bad-input test asks for bounds
                kw["type"] = typ
                metavar = spec.metavar or (
                    "{" + ",".join(map(str, spec.choices)) + "}"
                    if spec.choices
                    else spec.flag.lstrip("-").upper().replace("-", "_")
                )
                if metavar:
                    kw["metavar"] = metavar
            else:
                raise TypeError(
                    f"{cls.__name__}.{spec.name}: no command-line type for {spec.kind!r}"
                )
        action = target.add_argument(spec.flag, **kw)
        action.spec = spec
        actions.append(action)
    return actions


def options_given(model, args: argparse.Namespace, only: Iterable[str] | None = None) -> dict:
    """field -> the value given on the command line, for the options of pydantic ``model`` in
    ``args`` (those not given are absent)."""
    return {n: getattr(args, n) for n in option_specs(model, only) if hasattr(args, n)}


def parse_command_line(
    parser: argparse.ArgumentParser, argv
) -> tuple[argparse.Namespace | None, int]:
    """``parser.parse_args(argv)`` for an entry point ``main(argv) -> exit code``: ``(args, 0)``,
    or ``(None, code)`` where argparse exits (a value refused at its flag: 2, having printed the
    message; ``--help``: 0), so API callers get the code the shell would, not SystemExit."""
    try:
        return parser.parse_args(argv), 0
    except SystemExit as e:
        return None, e.code if isinstance(e.code, int) else 2


# -- pydantic: the model converts; its errors name the option ----------------------------------
#: pydantic error type -> our wording (the limit from the error's context)
_REASONS = {
    "greater_than": "must be > {gt}",
    "greater_than_equal": "must be >= {ge}",
    "less_than": "must be < {lt}",
    "less_than_equal": "must be <= {le}",
    "int_parsing": "must be an integer",
    "int_from_float": "must be an integer",
    "float_parsing": "must be a number",
    "finite_number": "must be a finite number",
    "bool_parsing": "must be true or false",
}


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
    """``model(**values, **extra)`` for a pydantic model; a ValidationError becomes one
    ConfigError naming, per bad field, its option (when given on the command line), the field,
    the value and the reason."""
    from pydantic import ValidationError

    try:
        return model(**values, **(extra or {}))
    except ValidationError as e:
        specs = _pydantic_specs(model)
        msgs = []
        for err in e.errors():
            loc = err["loc"][0] if err["loc"] else None
            spec = specs.get(loc)
            reason = _reason(err, spec.choices if spec else None)
            allowed = ""
            if spec and "allowed:" not in reason:
                allowed = spec.meta.get("allowed") or (
                    ", ".join(map(str, spec.choices)) if spec.choices else ""
                )
                allowed = f"; allowed: {allowed}" if allowed else ""
            if spec and loc in values:
                val = values[loc]
                shown = ",".join(map(str, val)) if isinstance(val, list) else val
                msgs.append(f"{spec.flag} {str(shown)[:200]} (field {loc}): {reason}{allowed}")
            elif loc is not None:
                msgs.append(f"{loc}: {reason}{allowed}")
            else:
                msgs.append(reason)
        raise ConfigError("; ".join(msgs)) from None


__all__ = [
    "OptionSpec",
    "add_options",
    "bounded",
    "build",
    "check_fields",
    "field_default",
    "field_docs",
    "field_type",
    "first_sentence",
    "flag_for",
    "model_fields",
    "number",
    "option_specs",
    "options_given",
    "parse_command_line",
    "show_default",
    "size",
    "strict_float",
    "strict_int",
    "words",
]
