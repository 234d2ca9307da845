"""Real renders (Mitsuba, 64x36, spp 1/2, one view per scene) through ``hiss-gen render``'s run
options: identical bytes with 1 and 2 workers and with the Ray executor; a kill -9 mid-run
followed by the same command gives the uninterrupted run's bytes; the result validates.

The commands run ``hiss-gen render`` (as ``python -m hiss_gen.cli.main render``)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from test_run import tree  # noqa: E402

from hiss_gen.dataset.validate import ValidateOptions, validate  # noqa: E402

pytestmark = pytest.mark.slow
ROOT = HERE.parents[1]
TINY = [
    "--resolution",
    "64x36",
    "--spp-rgb",
    "1",
    "--spp-ir",
    "2",
    "--views-per-scene",
    "1",
    "--layout",
    "both",
    "--shard-samples",
    "2",
]
N = 3


def _entry() -> list[str]:
    return ["-m", "hiss_gen.cli.main", "render"]


def render_cmd(out, *extra):
    return [sys.executable, *_entry(), "--scenes", str(N), "--out", str(out), *TINY, *extra]


def run(out, *extra, timeout=900):
    r = subprocess.run(
        render_cmd(out, *extra), cwd=ROOT, capture_output=True, text=True, timeout=timeout
    )
    assert r.returncode == 0, r.stdout + r.stderr
    return r


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("render") / "w1"
    run(out, "--workers", "1")
    return out


def test_reference_validates(reference):
    res = validate(reference, ValidateOptions(workers=1))
    assert res.ok, [(p.kind, p.where, p.message) for p in res.errors]
    m = json.loads((reference / "manifest.json").read_text())
    assert m["counts"]["scenes"]["done"] == N and m["counts"]["frames"] == N


def test_two_workers_identical(reference, tmp_path):
    out = tmp_path / "w2"
    run(out, "--workers", "2")
    assert tree(out) == tree(reference)


def test_ray_identical(reference, tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "ray"
    run(out, "--executor", "ray", "--workers", "2")
    assert tree(out) == tree(reference)


def test_kill9_then_rerun(reference, tmp_path):
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        render_cmd(out, "--workers", "2"),
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 600
    while time.time() < deadline and proc.poll() is None:  # kill once a scene's frame exists
        if list(out.glob("*/*/*/*_meta.json")):
            break
        time.sleep(0.2)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    # no pause: the re-run waits for the orphaned workers itself
    r = run(out, "--workers", "2")
    assert "rendered" in r.stdout
    assert tree(out) == tree(reference)
    assert not list(out.rglob("*.tmp*"))
    assert validate(out, ValidateOptions(workers=1)).ok
