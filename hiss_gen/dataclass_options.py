"""argparse options generated from plain config dataclasses: one source of help and defaults.

Used by the d3roma commands (:mod:`d3roma.config`, :class:`d3roma.guidance.StereoGuidanceConfig`,
the ``EvalOptions`` / ``InferOptions`` of their CLIs) and by ``hiss-gen validate``
(:class:`hiss_gen.dataset.validate.options.ValidateOptions`); standard library and
:mod:`hiss_gen.errors` only, so both halves may import it. The pydantic models of ``hiss-gen
render`` have their own generator (:mod:`hiss_gen.cli.options`). The dataclasses document each field with an attribute docstring,
a string literal right after it. :func:`field_docs` reads those from the class source with
``ast`` (Python keeps no runtime record of them); :func:`add_field_option` turns one field into
an option: the flag from the field name (or an override), the help from the docstring's first
sentence plus ``(default: X)`` from the dataclass default, the type from the annotation.

``parser_default`` is what argparse stores when the option is not given. The d3roma-train
options keep ``None`` there (an unset option keeps the preset or saved-config value); the
help shows the dataclass default all the same.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import re
import textwrap
import types
import typing

from hiss_gen.errors import ConfigError, closest

#: a sentence ends at ". " (or the text's end), not after these abbreviations
_ABBREV = ("e.g.", "i.e.", "etc.", "eq.", "eqs.", "vs.", "approx.")
_UNSET = object()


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
        if (isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name)
                and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant)
                and isinstance(b.value.value, str)):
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
    """The resolved annotation of field ``name``, ``X | None`` read as ``X``."""
    ann = typing.get_type_hints(cls)[name]
    if typing.get_origin(ann) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(ann) if a is not type(None)]
        ann = args[0] if len(args) == 1 else ann
    return ann


# -- bounds: declared on the field, checked on the command line and on every config object ----
def bounded(default=dataclasses.MISSING, *, default_factory=dataclasses.MISSING, ge=None, gt=None,
            le=None, lt=None, choices=None, check=None, flag: str | None = None):
    """A dataclass field whose value (each item, for a tuple) must satisfy the bounds
    (``ge``/``gt``/``le``/``lt``), be one of ``choices`` (names) and pass ``check`` (a function
    raising ValueError with the reason).
    :func:`check_fields` enforces them on a config object (a loaded ``config.json``, an API
    caller's); :func:`add_field_option` in the option's argparse type (exit 2 naming the flag).
    ``flag``: the command-line option, where it is not ``--field-name``."""
    meta = {"bounds": {k: v for k, v in (("ge", ge), ("gt", gt), ("le", le), ("lt", lt)) if v is not None},
            "choices": tuple(choices) if choices is not None else None, "check": check, "flag": flag}
    return dataclasses.field(default=default, default_factory=default_factory, metadata=meta)


def _num(x) -> str:
    """A bound or value as a message shows it: whole numbers in full (up to 24 digits)."""
    return str(x)[:24] if isinstance(x, int) else f"{x:g}"


def _bound_problem(value, meta) -> str | None:
    """Why ``value`` breaks the field's bounds (``meta``: its :func:`bounded` metadata), or None."""
    import math

    items = value if isinstance(value, (tuple, list)) else (value,)
    for v in items:
        if v is None:
            continue
        if isinstance(v, float) and not math.isfinite(v):
            return f"must be a finite number, got {v}"
        b = meta.get("bounds") or {}
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            for op, lim, text in (("ge", b.get("ge"), ">="), ("gt", b.get("gt"), ">"),
                                  ("le", b.get("le"), "<="), ("lt", b.get("lt"), "<")):
                if lim is None:
                    continue
                ok = {"ge": v >= lim, "gt": v > lim, "le": v <= lim, "lt": v < lim}[op]
                if not ok:
                    return f"must be {text} {_num(lim)}, got {_num(v)}"
    allowed = meta.get("choices")
    if allowed is not None and value not in allowed:
        return (f"unknown value {str(value)[:40]!r}{closest(value, map(str, allowed))}; allowed: "
                f"{', '.join(map(str, allowed))}")
    if meta.get("check") is not None:
        try:
            meta["check"](value)
        except ValueError as e:
            return str(e)
    return None


def check_fields(obj, where: str = "") -> None:
    """Enforce every :func:`bounded` field of config dataclass ``obj`` (nested dataclasses and
    lists of them included): ConfigError naming the field and its command-line option."""
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        name = f"{where}.{f.name}" if where else f.name
        items = v if isinstance(v, list) else [v]
        for i, item in enumerate(items):
            if dataclasses.is_dataclass(item):
                check_fields(item, f"{name}[{i}]" if isinstance(v, list) else name)
        if "bounds" in f.metadata:
            why = _bound_problem(v, f.metadata)
            if why:
                flag = f.metadata.get("flag") or "--" + f.name.replace("_", "-")
                raise ConfigError(f"{name} ({flag}): {why}")


def strict_int(text: str) -> int:
    """argparse type: a whole number in ASCII digits with an optional sign (``int`` alone takes
    ``1_000`` and other scripts' digits)."""
    if not re.fullmatch(r"[+-]?[0-9]+", text.strip(), flags=re.ASCII):
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
    return int(text)


def strict_float(text: str) -> float:
    """argparse type: a finite number (``nan`` and ``inf`` refused)."""
    import math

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
    ``kind`` (``int``/``float``, from ``typ``) and ``bounds`` (the declared ``ge``/``gt``/``le``/``lt``),
    so the generated bad-input test knows what each numeric option allows."""
    def parse(text):
        v = typ(text)
        why = _bound_problem(v, meta)
        if why:
            raise argparse.ArgumentTypeError(why)
        return v

    parse.__name__ = getattr(typ, "__name__", "value")
    parse.kind = getattr(typ, "kind", None)
    parse.bounds = dict(meta.get("bounds") or {})
    parse.choices = meta.get("choices")
    return parse


def number(kind: str = "int", *, ge=None, gt=None, le=None, lt=None, check=None):
    """An argparse type for a hand-written option: ``kind`` ``int`` (ASCII digits) or ``float``
    (finite) within the bounds, the same checks and messages as a :func:`bounded` field's."""
    meta = {"bounds": {k: v for k, v in (("ge", ge), ("gt", gt), ("le", le), ("lt", lt)) if v is not None},
            "check": check}
    return _with_bounds({"int": strict_int, "float": strict_float}[kind], meta)


def size(text: str) -> tuple[int, int]:
    """``WxH`` -> ``(W, H)`` px, both > 0, ASCII digits (argparse type: a bad value exits 2
    naming the option)."""
    m = re.fullmatch(r"\s*([0-9]+)\s*[xX]\s*([0-9]+)\s*", text, flags=re.ASCII)
    if not m or int(m[1]) <= 0 or int(m[2]) <= 0 or max(int(m[1]), int(m[2])) > 65536:
        raise argparse.ArgumentTypeError(f"expected WxH with positive sizes up to 65536 (e.g. "
                                         f"320x240), got {text!r}")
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


def _unoptional(ann):
    """``X | None`` -> X (an option that is not given keeps the default, None included)."""
    if typing.get_origin(ann) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(ann) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return ann


def _argparse_type(ann):
    """argparse ``type`` of an annotation (None: a boolean flag); ``X | None`` is X."""
    ann = _unoptional(ann)
    if ann is bool:
        return None
    if ann is int:
        return strict_int
    if ann is float:
        return strict_float
    if ann is str:
        return str
    if typing.get_origin(ann) is tuple:
        args = typing.get_args(ann)
        if len(args) == 2 and args[1] is Ellipsis:
            return words
        if args == (int, int):
            return size
    raise TypeError(f"no command-line type for annotation {ann!r}")


def field_help(cls: type, name: str, default=_UNSET) -> str:
    """The help of field ``name``: its docstring's first sentence and ``(default: X)`` (not
    added when the sentence already says its default)."""
    text = first_sentence(field_docs(cls).get(name, ""))
    value = field_default(cls, name) if default is _UNSET else default
    if "(default" in text:
        return text
    return f"{text} (default: {show_default(value)})".strip()


def add_field_option(parser, cls: type, name: str, *flags: str, dest: str | None = None,
                     parser_default=_UNSET, **kwargs) -> argparse.Action:
    """Add the option of field ``name`` of dataclass ``cls`` to ``parser`` (or a group).

    ``flags``: the option strings (default ``--field-name``; the first names the option in
    messages); ``dest``: the namespace attribute (default: the field name); ``parser_default``:
    what the namespace holds when the option is not given (default: the dataclass default;
    ``None`` for "unset keeps the preset / saved value"). A ``bool`` field is a ``store_true``
    flag; ``tuple[int, int]`` a ``WxH`` size, ``tuple[str, ...]`` a comma-separated list.
    ``kwargs`` override what is generated (``type``, ``choices``, ``metavar``, ``help``)."""
    default = field_default(cls, name)
    ann = field_type(cls, name)
    flags = flags or ("--" + name.replace("_", "-"),)
    opts: dict = {"dest": dest or name, "help": field_help(cls, name, default),
                  "default": default if parser_default is _UNSET else parser_default}
    typ = _argparse_type(ann) if "type" not in kwargs and "action" not in kwargs else None
    if _unoptional(ann) is bool and "type" not in kwargs and "action" not in kwargs:
        opts["action"] = "store_true"
    elif typ is not None:
        opts["type"] = typ
        if typ is size:
            opts["metavar"] = "WxH"
    opts.update(kwargs)
    meta = {f.name: f for f in dataclasses.fields(cls)}[name].metadata
    if opts.get("type") in (strict_int, strict_float) or ("bounds" in meta and opts.get("type") is not None):
        opts["type"] = _with_bounds(opts["type"], meta)  # the field's bounds at the flag
        if "bounds" not in meta:
            opts["type"].bounds = None  # undeclared: the bad-input test asks for bounds
    return parser.add_argument(*flags, **opts)


def parse_command_line(parser: argparse.ArgumentParser, argv) -> tuple[argparse.Namespace | None, int]:
    """``parser.parse_args(argv)`` for an entry point ``main(argv) -> exit code``: ``(args, 0)``,
    or ``(None, code)`` where argparse exits (a value refused at its flag: 2, having printed the
    message; ``--help``: 0), so API callers get the code the shell would, not SystemExit."""
    try:
        return parser.parse_args(argv), 0
    except SystemExit as e:
        return None, e.code if isinstance(e.code, int) else 2
