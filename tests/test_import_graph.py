"""The package order is enforced: imports between our own modules sit at module top (so the
order is visible and a cycle is an import error), there are no cycles, and no module imports a
package above its own (spec < assets < compose/physics < render/sensor < dataset < run < cli;
d3roma uses hiss_gen only for errors, io and the frame format). Read from the source with ast:
nothing is imported to check it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("hiss_gen", "d3roma")

#: hiss_gen subpackage (or module) -> layer; a module may import its own layer or lower ones
LAYERS = {
    "hiss_gen": 0,
    "hiss_gen.errors": 0,
    "hiss_gen.io": 0,
    "hiss_gen.options": 0,
    "hiss_gen.format": 1,
    "hiss_gen.spec": 1,
    "hiss_gen.assets": 2,
    "hiss_gen.compose": 3,
    "hiss_gen.physics": 3,
    "hiss_gen.geometry": 3,
    "hiss_gen.render": 4,
    "hiss_gen.sensor": 4,
    "hiss_gen.dataset": 5,
    "hiss_gen.export": 5,
    "hiss_gen.calib": 6,
    "hiss_gen.run": 7,
    "hiss_gen.cli": 8,
}
#: what d3roma may import from hiss_gen
D3ROMA_MAY_USE = ("hiss_gen.errors", "hiss_gen.io", "hiss_gen.format", "hiss_gen.options")
#: optional heavy backends: imported lazily, at first use
HEAVY = ("mitsuba", "drjit", "bpy", "ray")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(p.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = p
    return out


MODULES = _modules()


def _target(node: ast.ImportFrom | ast.Import, mod: str, is_pkg: bool) -> list[str]:
    """The project modules an import statement names."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        base = node.module or ""
        if node.level:
            pkg = mod.split(".") if is_pkg else mod.split(".")[:-1]
            pkg = pkg[: len(pkg) - (node.level - 1)]
            base = ".".join(pkg + ([base] if base else []))
        names = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
    out = []
    for n in names:
        if n.split(".")[0] not in PACKAGES:
            continue
        while n not in MODULES and "." in n:
            n = n.rsplit(".", 1)[0]
        out.append(n)
    return out


def _imports():
    """(module, target, lineno, at_top) for every project import."""
    rows = []
    for mod, path in MODULES.items():
        tree = ast.parse(path.read_text(), str(path))
        top = set()
        for n in tree.body:  # module level, also under `if TYPE_CHECKING:` / try
            top.add(n)
            if isinstance(n, (ast.If, ast.Try)):
                top.update(ast.walk(n))
        for n in ast.walk(tree):
            if isinstance(n, (ast.Import, ast.ImportFrom)):
                for t in _target(n, mod, path.name == "__init__.py"):
                    if t != mod:
                        rows.append((mod, t, n.lineno, n in top))
    return rows


IMPORTS = _imports()


def _heavy_modules() -> set[str]:
    """Our modules that import a heavy backend at module top (e.g. the Mitsuba integrators,
    which subclass mitsuba's classes): importing them is itself lazy."""
    out = set()
    for mod, path in MODULES.items():
        for n in ast.parse(path.read_text()).body:
            names = (
                [a.name for a in n.names]
                if isinstance(n, ast.Import)
                else [n.module or ""]
                if isinstance(n, ast.ImportFrom) and not n.level
                else []
            )
            if any(x.split(".")[0] in HEAVY for x in names):
                out.add(mod)
    return out


HEAVY_MODULES = _heavy_modules()


def _layer(mod: str) -> int | None:
    parts = mod.split(".")
    for k in range(len(parts), 0, -1):
        if ".".join(parts[:k]) in LAYERS:
            return LAYERS[".".join(parts[:k])]
    return None


def test_every_module_has_a_layer():
    missing = sorted(m for m in MODULES if m.startswith("hiss_gen") and _layer(m) is None)
    assert not missing, f"add these to LAYERS: {missing}"


def test_project_imports_are_at_module_top():
    local = [
        f"{MODULES[m].relative_to(ROOT)}:{line} imports {t}"
        for m, t, line, top in IMPORTS
        if not top and t not in HEAVY_MODULES
    ]
    assert not local, "imports of our own modules inside functions hide the order:\n" + "\n".join(
        local
    )


def test_no_upward_imports():
    bad = []
    for m, t, line, _ in IMPORTS:
        where = f"{MODULES[m].relative_to(ROOT)}:{line} imports {t}"
        if m.startswith("d3roma"):
            if t.startswith("hiss_gen") and not t.startswith(D3ROMA_MAY_USE):
                bad.append(where)
        elif t.startswith("d3roma"):
            bad.append(where)  # the generator never depends on the trainer
        elif _layer(t) > _layer(m) and not (m == "hiss_gen" or t.startswith("hiss_gen.errors")):
            bad.append(f"{where} (layer {_layer(m)} -> {_layer(t)})")
    assert not bad, "imports against the package order:\n" + "\n".join(bad)


def test_no_import_cycles():
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for m, t, _, top in IMPORTS:
        if top:  # the lazy imports of heavy modules run after every module top has run
            graph[m].add(t)
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for t in sorted(graph[n]):
            if state.get(t) == 1:
                cycles.append(stack[stack.index(t) :] + [t])
            elif t not in state:
                visit(t)
        stack.pop()
        state[n] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


@pytest.mark.parametrize("mod", ["hiss_gen", "hiss_gen.cli.main", "d3roma"])
def test_heavy_backends_stay_lazy(mod):
    """``import hiss_gen`` (and the CLI) never loads mitsuba, bpy, torch or ray."""
    import subprocess
    import sys

    code = (
        f"import sys, {mod}; bad = [m for m in {HEAVY!r} if m in sys.modules]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
