"""Option checks shared by the bench scripts. Each bad value goes to ``ap.error``: exit 2, one
message naming the option and what it allows, before anything runs or is written (the benches
run for minutes, so a bad ``--json`` must not surface at the end)."""

from __future__ import annotations

import argparse
from pathlib import Path


def resolution(ap: argparse.ArgumentParser, text: str, opt: str = "--size") -> tuple[int, int]:
    """``WxH`` -> (W, H), or the parser's error."""
    from hiss_gen.errors import HissError
    from hiss_gen.sensor import parse_resolution

    try:
        return parse_resolution(text)
    except HissError as e:
        ap.error(f"{opt}: {e}")


def recipes(ap: argparse.ArgumentParser, text: str, opt: str = "--recipes") -> list[str]:
    """Comma-separated built-in recipe names, at least one."""
    from hiss_gen.compose import list_recipes

    names = [r for r in text.split(",") if r]
    unknown = [r for r in names if r not in list_recipes()]
    if unknown or not names:
        ap.error(
            f"{opt} {text!r}: unknown {', '.join(unknown) or '(none given)'}; built-in: {', '.join(list_recipes())}"
        )
    return names


def counts(ap: argparse.ArgumentParser, text: str, opt: str, example: str = "1,4,16") -> list[int]:
    """Comma-separated integers >= 1."""
    parts = text.split(",")
    if not all(p.strip().isdigit() and int(p) > 0 for p in parts):
        ap.error(f"{opt} {text!r}: expected comma-separated counts >= 1, e.g. {example}")
    return [int(p) for p in parts]


def at_least(ap: argparse.ArgumentParser, a: argparse.Namespace, **bounds: int) -> None:
    """Each option ``name`` (underscores for dashes) of ``a`` must be >= its bound."""
    for name, lo in bounds.items():
        if getattr(a, name) < lo:
            ap.error(f"--{name.replace('_', '-')} must be >= {lo}, got {getattr(a, name)}")


def json_target(ap: argparse.ArgumentParser, path: str, opt: str = "--json") -> Path:
    """The results file: refused when it is a folder, or when its nearest existing folder is
    not writable (a file in the way included). Creates nothing."""
    p = Path(path)
    if p.is_dir():
        ap.error(f"{opt} {path}: is a folder; give a file name, e.g. {p / 'results.json'}")
    from hiss_gen.errors import HissError
    from hiss_gen.io import writable_folder

    try:
        writable_folder(p.parent, opt, target=path)
    except HissError as e:
        ap.error(str(e))
    return p


def write_json(path: Path, doc: dict) -> None:
    """``doc`` as indented JSON, written atomically (temp file + rename)."""
    import json

    from hiss_gen.io import atomic_write_text

    atomic_write_text(path, json.dumps(doc, indent=1, default=float) + "\n")
