"""The built distributions carry the bundled data: an sdist built from a copy of the checkout,
a wheel built from that sdist, installed (not editable) into a fresh virtualenv that borrows
this environment's dependencies (nothing is downloaded), lists the recipes and materials,
composes a scene and renders one small frame with the bundled defaults, outside the checkout."""

import os
import shutil
import site
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DATA = {"scenes": "*.yaml", "materials": "*.yaml", "projector_patterns": "*.png"}
SKIP = shutil.ignore_patterns(
    ".git",
    ".venv",
    "build",
    "dist",
    "*.egg-info",
    "__pycache__",
    ".pytest_cache",
    "data",
    "runs",
    "tests",
    "bench",
    ".cache",
)


def sh(*cmd, cwd, env=None, timeout=600):
    r = subprocess.run(
        [str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )
    assert r.returncode == 0, (cmd, r.stdout[-3000:], r.stderr[-3000:])
    return r.stdout


@pytest.mark.slow
def test_wheel_from_sdist_carries_the_data_and_renders_outside_the_checkout(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=SKIP)
    dist = tmp_path / "dist"
    name = (
        sh(
            sys.executable,
            "-c",
            f"from setuptools import build_meta as b; print(b.build_sdist({str(dist)!r}))",
            cwd=src,
        )
        .strip()
        .splitlines()[-1]
    )
    with tarfile.open(dist / name) as t:
        names = t.getnames()
    for folder, pattern in DATA.items():
        want = {p.name for p in (ROOT / folder).glob(pattern)}
        have = {
            Path(n).name for n in names if Path(n).parent.name == folder and Path(n).match(pattern)
        }
        assert want and want <= have, (folder, want - have)
    sh(
        sys.executable,
        "-m",
        "pip",
        "wheel",
        "--no-deps",
        "--no-build-isolation",
        "--no-index",
        "-q",
        "-w",
        dist,
        dist / name,
        cwd=tmp_path,
    )
    (whl,) = dist.glob("*.whl")
    members = zipfile.ZipFile(whl).namelist()
    for folder, pattern in DATA.items():
        want = {p.name for p in (ROOT / folder).glob(pattern)}
        have = {Path(n).name for n in members if n.startswith(f"hiss_gen/data/{folder}/")}
        assert want <= have, (folder, want - have)

    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["OMP_NUM_THREADS"] = "1"
    venv = tmp_path / "venv"
    sh(sys.executable, "-m", "venv", venv, cwd=tmp_path, env=env)
    py = venv / "bin" / "python"
    sp = Path(
        sh(
            py,
            "-c",
            "import sysconfig; print(sysconfig.get_paths()['purelib'])",
            cwd=tmp_path,
            env=env,
        ).strip()
    )
    sh(py, "-m", "pip", "install", "--no-deps", "--no-index", "-q", whl, cwd=tmp_path, env=env)
    # then this environment's dependencies, after the new venv's own packages (where the wheel
    # went; pip would otherwise see this environment's hiss-gen and skip the install)
    (sp / "zz_borrowed_deps.pth").write_text("\n".join(site.getsitepackages()) + "\n")

    work = tmp_path / "work"
    work.mkdir()
    where = sh(
        py,
        "-c",
        "import hiss_gen; print(hiss_gen.__file__); print(hiss_gen.SCENES_DIR)",
        cwd=work,
        env=env,
    )
    assert str(sp) in where and str(ROOT) not in where, where
    cli = venv / "bin" / "hiss-gen"
    assert "kitchen" in sh(cli, "scenes", cwd=work, env=env)
    assert "clear_glass" in sh(cli, "materials", cwd=work, env=env)
    assert "d415" in sh(cli, "cameras", cwd=work, env=env)
    sh(
        cli,
        "scene",
        "--recipe",
        "kitchen",
        "--views",
        "1",
        "--resolution",
        "64x36",
        "--out",
        work / "s.json",
        cwd=work,
        env=env,
    )
    assert (work / "s.json").is_file()
    sh(
        cli,
        "render",
        "--scenes",
        "1",
        "--views-per-scene",
        "1",
        "--resolution",
        "64x36",
        "--spp-rgb",
        "1",
        "--spp-ir",
        "1",
        "--out",
        work / "ds",
        cwd=work,
        env=env,
    )
    assert sorted((work / "ds").rglob("*_ir_l.png")) and (work / "ds" / "manifest.json").is_file()
