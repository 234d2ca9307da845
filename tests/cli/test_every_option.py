"""A bad-input test generated from the command lines themselves: every numeric and every choice
option of every command, so an option is covered the day it is added.

The options are enumerated from each command's argparse parser, which ``hiss_gen.options``
generates from the config classes (pydantic models and dataclasses alike): each generated option
carries its field's row (``action.spec``: kind, choices, bounds), so a numeric option's kind and
bounds come from the config itself; the few hand-written options carry theirs on their
``hiss_gen.options.number`` type.
Every numeric option must declare both a lower and an upper bound. Each case appends one bad value
to an otherwise valid command line and runs the command in-process: it must exit 2 with a message
naming the option, no traceback, and leave nothing new behind. Values inside an option's bounds are
not run (they would start real work).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import typing

import pytest

from hiss_gen.cli.main import build_parser as hiss_parser
from hiss_gen.cli.main import main as hiss_main

#: the values every numeric option is given (0 and -1 only where its bounds exclude them)
INT_VALUES = ("0", "-1", "1" + "0" * 30, "nan", "inf", "many", "1\u00b2", "\u0661\u0662")
FLOAT_VALUES = ("0", "-1", "1e300", "nan", "inf", "many", "1\u00b2", "\u0661")
UNKNOWN_CHOICE = "no-such-choice"


def _subparsers(p: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            return dict(a.choices)
    return {}


def _d3roma():
    from d3roma import evaluate, infer, train

    return {
        "d3roma-train": (train.build_parser(), train.main),
        "d3roma-eval": (evaluate.build_parser(), evaluate.main),
        "d3roma-infer": (infer.build_parser(), infer.main),
    }


def parsers() -> dict[str, tuple[argparse.ArgumentParser, typing.Callable]]:
    """command -> (its parser, its entry point taking argv)."""
    out = {
        name: (p, lambda argv, _n=name: hiss_main([_n, *argv]))
        for name, p in _subparsers(hiss_parser()).items()
    }
    out.update(_d3roma())
    return out


def numeric(action: argparse.Action) -> tuple[str, dict | None] | None:
    """``(kind, bounds)`` of a numeric option (``bounds`` None: undeclared), or None. A generated
    option carries its config field's row (``action.spec``); a hand-written one its
    ``hiss_gen.options.number`` type."""
    spec = getattr(action, "spec", None)
    if spec is not None:
        return (spec.kind, spec.bounds) if spec.kind in ("int", "float") else None
    t = action.type
    if getattr(t, "kind", None) in ("int", "float"):
        return t.kind, getattr(t, "bounds", None)
    if t in (int, float):
        return t.__name__, None
    return None


def choices(action: argparse.Action) -> tuple | None:
    spec = getattr(action, "spec", None)
    if spec is not None:
        return spec.choices
    if action.choices and not isinstance(action.choices, dict):
        return tuple(action.choices)
    if getattr(action.type, "choices", None):
        return tuple(action.type.choices)
    return None


def _options():
    """(command, flag, kind, bounds) for every numeric / choice option."""
    rows = []
    for cmd, (p, _) in parsers().items():
        for a in p._actions:
            if not a.option_strings or isinstance(a, argparse._HelpAction):
                continue
            num = numeric(a)
            if num is not None:
                rows.append((cmd, a.option_strings[0], *num))
            elif choices(a) is not None:
                rows.append((cmd, a.option_strings[0], "choice", choices(a)))
    return rows


OPTIONS = _options()


def _outside(value: str, kind: str, bounds: dict) -> bool:
    """Whether a 0 / -1 ``value`` breaks ``bounds``."""
    v = float(value)
    return any(
        (k == "ge" and v < lim)
        or (k == "gt" and v <= lim)
        or (k == "le" and v > lim)
        or (k == "lt" and v >= lim)
        for k, lim in bounds.items()
    )


def _cases():
    out = []
    for cmd, flag, kind, extra in OPTIONS:
        if kind == "choice":
            out.append(pytest.param(cmd, flag, UNKNOWN_CHOICE, id=f"{cmd}{flag}={UNKNOWN_CHOICE}"))
            continue
        for v in INT_VALUES if kind == "int" else FLOAT_VALUES:
            if v in ("0", "-1") and not _outside(v, kind, extra or {}):
                continue  # allowed: it would run the command
            out.append(
                pytest.param(cmd, flag, v, id=f"{cmd}{flag}={v.encode('unicode_escape').decode()}")
            )
    return out


def test_every_numeric_option_declares_both_bounds():
    """A numeric option without a lower and an upper bound is a value nobody constrained."""
    missing = [
        f"{cmd} {flag}: {b}"
        for cmd, flag, kind, b in OPTIONS
        if kind != "choice"
        and (b is None or not {"ge", "gt"} & set(b) or not {"le", "lt"} & set(b))
    ]
    assert not missing, "numeric options without bounds:\n" + "\n".join(missing)


def test_the_config_options_are_generated():
    """Most options come from a config field (a regression to hand-written options shows here)."""
    generated = {
        cmd: sum(1 for a in p._actions if getattr(a, "spec", None) is not None)
        for cmd, (p, _) in parsers().items()
    }
    assert generated["render"] >= 30 and generated["d3roma-train"] >= 35, generated
    assert generated["d3roma-eval"] >= 20 and generated["d3roma-infer"] >= 15, generated
    assert generated["scene"] >= 7 and generated["validate"] == 5, generated


def test_the_enumeration_sees_every_command():
    """The generator found the options of each command (a renamed entry point would hide them)."""
    cmds = {cmd for cmd, *_ in OPTIONS}
    assert {
        "scene",
        "render",
        "validate",
        "pack",
        "calibrate",
        "realism",
        "d3roma-train",
        "d3roma-eval",
        "d3roma-infer",
    } <= cmds, cmds
    assert len(OPTIONS) >= 80


def _base_argv(cmd: str, env, tmp) -> list[str]:
    """A valid command line of ``cmd`` (its required inputs), the bad option appended to it."""
    ds, cap, calcap = env["ds"], env["cap"], env["calcap"]
    return [
        str(a)
        for a in {
            "scene": ["--recipe", "kitchen", "--out", tmp / "s.json"],
            "render": ["--scenes", "1", "--out", tmp / "o"],
            "validate": [ds],
            "info": [ds],
            "pack": [ds, "--out", tmp / "packed"],
            "calibrate": [calcap, "--intrinsics", calcap / "cam.json", "--out", tmp / "rig.yaml"],
            "realism": [ds, "--real", calcap, "--intrinsics", calcap / "cam.json"],
            "materials": [],
            "scenes": [],
            "cameras": [],
            "d3roma-train": [
                "--data",
                env["shards"],
                "--out",
                tmp / "run",
                "--preset",
                "tiny",
                "--crop",
                "32x24",
                "--max-steps",
                "1",
                "--no-progress",
            ],
            "d3roma-eval": [
                "--ckpt",
                env["run"],
                "--data",
                env["shards"],
                "--out",
                tmp / "ev",
                "--quiet",
            ],
            "d3roma-infer": [
                "--ckpt",
                env["run"],
                "--left",
                cap / "ir_l.png",
                "--right",
                cap / "ir_r.png",
                "--raw",
                cap / "depth.png",
                "--intrinsics",
                cap / "cam.json",
                "--out",
                tmp / "out",
            ],
        }.get(cmd, [])
    ]


def _tree(root) -> set:
    return {p.relative_to(root).as_posix() for p in root.rglob("*")}


@pytest.mark.parametrize("cmd, flag, value", _cases())
def test_bad_value_exits_2_naming_the_option(env, tmp_path, monkeypatch, cmd, flag, value):
    monkeypatch.chdir(tmp_path)
    entry = parsers()[cmd][1]
    argv = [*_base_argv(cmd, env, tmp_path), f"{flag}={value}"]
    before, inputs = _tree(tmp_path), _tree(env["root"])
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = entry(argv)  # argparse's exit comes back as the code
    msg = err.getvalue()
    assert rc == 2, (rc, msg[-2000:])
    assert "Traceback" not in msg, msg
    assert flag in msg, msg
    assert _tree(tmp_path) == before, "left behind: " + ", ".join(sorted(_tree(tmp_path) - before))
    assert _tree(env["root"]) == inputs


def test_outside_reads_the_bounds():
    assert _outside("0", "int", {"ge": 1}) and not _outside("0", "int", {"ge": 0})
    assert _outside("-1", "float", {"gt": -1}) and not _outside("-1", "float", {"ge": -1, "le": 0})


# -- every path option: a missing file, a folder, a binary file (inputs); a file where a folder
# is wanted (folders). Every other option with a value is placed in one of these sets, so a new
# option fails test_every_option_is_classified until it is.
INPUT_FILES = {  # option -> the file ending it takes
    ("scene", "--recipe"): ".yaml",
    ("scene", "--scene-file"): ".glb",
    ("scene", "--camera"): ".yaml",
    ("render", "--camera"): ".yaml",
    ("render", "--recipes"): ".yaml",
    ("calibrate", "--camera"): ".yaml",
    ("calibrate", "--intrinsics"): ".json",
    ("realism", "--intrinsics"): ".json",
    ("d3roma-train", "--config"): ".json",
    ("d3roma-infer", "--left"): ".png",
    ("d3roma-infer", "--right"): ".png",
    ("d3roma-infer", "--raw"): ".png",
    ("d3roma-infer", "--raw-disp"): ".exr",
    ("d3roma-infer", "--bag"): ".bag",
    ("d3roma-infer", "--color"): ".png",
    ("d3roma-infer", "--intrinsics"): ".json",
    ("d3roma-eval", "--intrinsics"): ".json",
}
INPUT_DIRS = {
    ("scene", "--objects-from"),
    ("render", "--objects-from"),
    ("validate", "dir"),
    ("info", "dir"),
    ("pack", "dir"),
    ("calibrate", "captures"),
    ("realism", "dataset"),
    ("realism", "--real"),
    ("d3roma-train", "--data"),
    ("d3roma-train", "--val-data"),
    ("d3roma-train", "--sceneflow-raw"),
    ("d3roma-train", "--pretrained"),
    ("d3roma-eval", "--ckpt"),
    ("d3roma-eval", "--data"),
    ("d3roma-eval", "--real"),
    ("d3roma-infer", "--ckpt"),
}
#: outputs (tests/cli/test_bad_inputs.py: read-only, under a file, onto an input)
OUTPUTS = {
    ("scene", "--out"),
    ("scene", "--usd"),
    ("scene", "--preview"),
    ("render", "--out"),
    ("render", "--blend-out"),
    ("validate", "--report"),
    ("pack", "--out"),
    ("calibrate", "--out"),
    ("calibrate", "--report"),
    ("calibrate", "--json-out"),
    ("calibrate", "--renders"),
    ("realism", "--report"),
    ("d3roma-train", "--out"),
    ("d3roma-eval", "--out"),
    ("d3roma-infer", "--out"),
}
#: text checked by its own parser (names, sizes, ranges), in the hand table
TEXT = {
    ("scene", "--resolution"),
    ("scene", "--view-profile"),
    ("scene", "--view-distance"),
    ("scene", "--view-elevation"),
    ("render", "--resolution"),
    ("render", "--view-profile"),
    ("render", "--view-distance"),
    ("render", "--view-elevation"),
    ("render", "--ray-address"),
    ("pack", "--max-size"),
    ("calibrate", "--name"),
    ("d3roma-train", "--preset"),
    ("d3roma-train", "--resume"),
    ("d3roma-train", "--split"),
    ("d3roma-train", "--val-split"),
    ("d3roma-train", "--crop"),
    ("d3roma-train", "--resize"),
    ("d3roma-train", "--skip-words"),
    ("d3roma-eval", "--kind"),
    ("d3roma-eval", "--split"),
    ("d3roma-eval", "--size"),
    ("d3roma-eval", "--scheduler"),
    ("d3roma-eval", "--device"),
    ("d3roma-eval", "--guidance"),
    ("d3roma-eval", "--fuse"),
    ("d3roma-infer", "--size"),
    ("d3roma-infer", "--scheduler"),
    ("d3roma-infer", "--device"),
    ("d3roma-infer", "--guidance"),
}


def _valued_options():
    """(command, option) of every option that takes a value and is neither numeric nor a choice
    (positionals by their name)."""
    rows = []
    for cmd, (p, _) in parsers().items():
        for a in p._actions:
            if isinstance(a, argparse._HelpAction) or a.nargs == 0 or numeric(a) or choices(a):
                continue
            rows.append((cmd, a.option_strings[0] if a.option_strings else a.dest))
    return rows


def test_every_option_is_classified():
    sets = (set(INPUT_FILES), INPUT_DIRS, OUTPUTS, TEXT)
    unplaced = [o for o in _valued_options() if sum(o in s for s in sets) != 1]
    assert not unplaced, "place each in one of INPUT_FILES, INPUT_DIRS, OUTPUTS, TEXT: " + repr(
        unplaced
    )
    assert not (set().union(*sets) - set(_valued_options())), "options that no longer exist"


def _path_cases():
    out = [
        pytest.param(cmd, flag, how, id=f"{cmd}{'' if flag.startswith('-') else ' '}{flag}={how}")
        for (cmd, flag) in INPUT_FILES
        for how in ("missing", "folder", "binary")
    ]
    out += [
        pytest.param(cmd, flag, how, id=f"{cmd}{'' if flag.startswith('-') else ' '}{flag}={how}")
        for (cmd, flag) in sorted(INPUT_DIRS)
        for how in ("missing_dir", "a_file")
    ]
    return out


def _bad_path(tmp, how: str, suffix: str):
    if how in ("missing", "missing_dir"):
        return tmp / ("missing" + (suffix if how == "missing" else "_dir"))
    if how == "folder":
        (tmp / ("afolder" + suffix)).mkdir()
        return tmp / ("afolder" + suffix)
    p = tmp / (("binary" + suffix) if how == "binary" else "a_file.txt")
    p.write_bytes(b"\x00\xff\xfe\x89garbage\x00" * 64 if how == "binary" else b"not a folder\n")
    return p


def _drop(argv: list[str], *flags: str) -> list[str]:
    """``argv`` without ``flags`` and their values."""
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a in flags:
            skip = True
        else:
            out.append(a)
    return out


@pytest.mark.parametrize("cmd, flag, how", _path_cases())
def test_bad_path_exits_2_naming_it(env, tmp_path, monkeypatch, cmd, flag, how):
    monkeypatch.chdir(tmp_path)
    work = tmp_path / "work"
    work.mkdir()
    bad = _bad_path(tmp_path, how, INPUT_FILES.get((cmd, flag), ""))
    argv = _base_argv(cmd, env, work)
    if cmd == "d3roma-infer" and flag in ("--raw-disp", "--bag"):  # one capture source at a time
        argv = _drop(
            argv, "--raw", *(("--left", "--right", "--intrinsics") if flag == "--bag" else ())
        )
    if flag.startswith("-"):
        argv += [flag, str(bad)]
    else:  # the positional: the command's first argument
        argv[0] = str(bad)
    before, inputs = _tree(work), _tree(env["root"])
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = entry_point(cmd)(argv)
    msg = err.getvalue()
    assert rc == 2, (rc, msg[-2000:])
    assert "Traceback" not in msg, msg
    assert bad.name in msg or flag in msg, msg
    assert _tree(work) == before, "left behind: " + ", ".join(sorted(_tree(work) - before))
    assert _tree(env["root"]) == inputs


def entry_point(cmd: str):
    return parsers()[cmd][1]
