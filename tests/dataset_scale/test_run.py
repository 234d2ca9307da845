"""Dataset runs on synthetic scenes: the output does not depend on the worker count or the
executor; kill -9 + re-run equals an uninterrupted run; failures are recorded, retried with
retry_failed; unwritable / full disks give clear errors and no partial shard."""

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import dscale_jobs  # noqa: E402
from conftest import build  # noqa: E402

from hiss_gen.dataset.validate import ValidateOptions, validate  # noqa: E402
from hiss_gen.errors import HissError  # noqa: E402

ROOT = HERE.parents[1]


def tree(root: Path) -> dict[str, str]:
    """relative path -> sha256 of every file except run logs and the lock file."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if p.is_file() and not rel.startswith("logs/") and not p.name.startswith(".hiss-gen."):
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@pytest.mark.parametrize("layout", ["both", pytest.param("shards", marks=pytest.mark.slow)])
def test_workers_1_and_2_give_identical_bytes(tmp_path, layout):
    a, b = tmp_path / "w1", tmp_path / "w2"
    sa = build(a, n=7, layout=layout, workers=1, executor="local")
    sb = build(b, n=7, layout=layout, workers=2, executor="local")
    assert sa.exit_code == sb.exit_code == 0
    ta, tb = tree(a), tree(b)
    assert ta == tb
    assert "manifest.json" in ta and any(k.startswith("shards/") for k in ta)
    if layout == "shards":  # no staged folders left, scene JSONs are not in the way
        assert not (a / ".staging").exists() or not any((a / ".staging").rglob("*_meta.json"))
        assert not any(k.endswith("_meta.json") for k in ta)
    res = validate(a, ValidateOptions(workers=1))
    assert res.ok, res.problems
    # inline executor: same bytes too
    c = tmp_path / "inline"
    build(c, n=7, layout=layout, executor="inline")
    assert tree(c) == ta


def test_manifest_content(tmp_path):
    out = tmp_path / "ds"
    build(out, n=5, layout="both")
    m = json.loads((out / "manifest.json").read_text())
    assert (
        m["format"] == "hiss-gen-dataset" and m["layout"] == "both" and m["config_hash"] == "cfg1"
    )
    assert [s["index"] for s in m["scenes"]] == list(range(5))
    assert m["counts"]["scenes"] == {"done": 5, "failed": 0} and m["counts"]["frames"] == 10
    assert sum(v["frames"] for v in m["counts"]["splits"].values()) == 10
    assert sum(c["objects"] for c in m["counts"]["classes"].values()) == 5
    for s in m["scenes"]:
        for f in s["frames"]:
            assert f["status"] == "done" and f["shard"].startswith("shards/")
            for rel, sha in f["files"].items():
                assert hashlib.sha256((out / rel).read_bytes()).hexdigest() == sha
    for sh in m["shards"]:
        assert hashlib.sha256((out / sh["path"]).read_bytes()).hexdigest() == sh["sha256"]
        assert sh["samples"] <= 4 and sh["path"].startswith(f"shards/{sh['split']}-")
    # shards split by scene: no scene in two splits
    scene_split = {}
    for sh in m["shards"]:
        for k in sh["keys"]:
            assert scene_split.setdefault(k.split("/")[0], sh["split"]) == sh["split"]
    # a re-run changes nothing
    before = tree(out)
    s = build(out, n=5, layout="both")
    assert s.rendered == 0 and s.skipped == 5 and tree(out) == before


def test_other_config_refused(tmp_path):
    out = tmp_path / "ds"
    build(out, n=2, layout="hiss")
    from hiss_gen.run.dataset_run import RunOptions, run_dataset

    with pytest.raises(HissError, match="other frame-affecting options"):
        run_dataset(
            out,
            dscale_jobs.make_jobs(2),
            dscale_jobs.synthetic_scene_job,
            config={"x": 1},
            config_hash="other",
            base_seed=0,
            opts=RunOptions(progress=False),
            log=lambda s: None,
        )
    with pytest.raises(HissError, match="--layout hiss"):
        build(out, n=2, layout="shards")


def test_failures_recorded_then_retry_failed(tmp_path):
    out, marks = tmp_path / "ds", tmp_path / "marks"
    marks.mkdir()
    extra = {"marks": str(marks), "bad": {"1": "raise", "3": "exit"}}
    s = build(
        out,
        n=5,
        layout="both",
        executor="local",
        workers=2,
        retries=1,
        job=dscale_jobs.misbehaving_job,
        job_extra=extra,
    )
    assert s.exit_code == 1 and [f["index"] for f in s.failed_scenes] == [1, 3]
    m = json.loads((out / "manifest.json").read_text())
    f1, f3 = m["scenes"][1], m["scenes"][3]
    assert (
        f1["status"] == "failed"
        and f1["attempts"] == 2
        and f1["error"].startswith("ValueError: synthetic failure")
    )
    assert f1["seed"] == dscale_jobs.make_jobs(5)[1]["seed"]
    assert [fr["seed"] for fr in f1["frames"]] == dscale_jobs.make_jobs(5)[1]["frame_seeds"]
    assert "worker process died (exit code 7" in f3["error"]
    assert m["counts"]["scenes"] == {"done": 3, "failed": 2}
    res = validate(out, ValidateOptions(workers=1))
    assert res.ok and {p.kind for p in res.problems} == {"failed_scene"}
    # the same command again keeps them failed; --retry-failed renders them (now healthy)
    s2 = build(out, n=5, layout="both", job=dscale_jobs.misbehaving_job, job_extra=extra)
    assert s2.rendered == 0 and s2.failed == 2
    s3 = build(
        out,
        n=5,
        layout="both",
        retry_failed=True,
        job=dscale_jobs.misbehaving_job,
        job_extra={"marks": str(marks), "bad": {}},
    )
    assert s3.rendered == 2 and s3.failed == 0 and s3.exit_code == 0
    clean = tmp_path / "clean"
    build(clean, n=5, layout="both")
    assert tree(out) == tree(clean)


RUNNER = textwrap.dedent("""
    import sys
    sys.path.insert(0, {here!r})
    import dscale_jobs
    from hiss_gen.run.dataset_run import RunOptions, run_dataset
    if __name__ == "__main__":
        jobs = dscale_jobs.make_jobs({n}, 2, delay_s={delay})
        run_dataset(sys.argv[1], jobs, dscale_jobs.slow_job, config={{"synthetic": True, "views": 2}},
                    config_hash="cfg1", base_seed=0,
                    opts=RunOptions(layout={layout!r}, workers=2, progress=False, max_shard_samples=4,
                                    save_every_s=0.0))
""")


@pytest.mark.parametrize("layout", ["shards", pytest.param("both", marks=pytest.mark.slow)])
def test_kill9_then_rerun_equals_uninterrupted(tmp_path, layout):
    n = 8
    script = tmp_path / "runner.py"
    script.write_text(RUNNER.format(here=str(HERE), n=n, delay=0.6, layout=layout))
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, str(script), str(out)],
        env=env,
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 120
    while time.time() < deadline:  # kill once some, not all, scenes are recorded
        mp = out / "manifest.json"
        if mp.is_file():
            try:
                done = json.loads(mp.read_text())["counts"]["scenes"]["done"]
            except (ValueError, KeyError):
                done = 0
            if done >= 2:
                break
        time.sleep(0.1)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = json.loads((out / "manifest.json").read_text())["counts"]["scenes"]["done"]
    assert 2 <= partial < n
    # no pause: the re-run itself waits for the orphaned workers (workers lock) before cleaning up
    r = subprocess.run(
        [sys.executable, str(script), str(out)],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert "already complete" in r.stdout
    ref = tmp_path / "ref"
    r2 = subprocess.run(
        [sys.executable, str(script), str(ref)],
        env={**env},
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r2.returncode == 0, r2.stderr
    assert tree(out) == tree(ref)
    assert not [p for p in out.rglob("*.tmp*")]
    assert validate(out, ValidateOptions(workers=1)).ok


def test_unwritable_out(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    with pytest.raises(HissError, match="not writable"):
        build(f / "sub", n=1)


def _have_unshare() -> bool:
    if shutil.which("unshare") is None:
        return False
    return subprocess.run(["unshare", "-rm", "true"], capture_output=True).returncode == 0


NS_SCRIPT = textwrap.dedent("""
    set -e
    mount -t tmpfs -o {opts} tmpfs {mnt}
    cd {root}
    set +e
    {py} -m hiss_gen.cli.main {cmd} > {mnt_log}/out.txt 2>&1
    echo "rc=$?" >> {mnt_log}/out.txt
    find {mnt} -type f >> {mnt_log}/out.txt
""")


@pytest.mark.skipif(
    not _have_unshare(), reason="needs unprivileged user+mount namespaces (unshare -rm)"
)
@pytest.mark.parametrize("case", ["disk_full", "read_only"])
@pytest.mark.slow
def test_disk_full_and_read_only(tmp_path, base_dataset, case):
    """``hiss-gen pack`` into a 128 KiB tmpfs (the shards need ~1 MiB) and into a read-only one:
    a clear error, exit 2, and no shard (complete or partial) left behind."""
    mnt, logs = tmp_path / "mnt", tmp_path / "logs"
    mnt.mkdir()
    logs.mkdir()
    opts = "size=128k" if case == "disk_full" else "ro,size=1m"
    script = NS_SCRIPT.format(
        opts=opts,
        mnt=mnt,
        root=ROOT,
        py=sys.executable,
        mnt_log=logs,
        cmd=f"pack {base_dataset} --out {mnt} --max-samples 2",
    )
    subprocess.run(["unshare", "-rm", "sh", "-c", script], check=True, timeout=120)
    text = (logs / "out.txt").read_text()
    assert "rc=2" in text, text
    if case == "disk_full":
        assert "disk full" in text and "no partial shard" in text, text
    else:
        assert "not writable" in text or "read-only" in text, text
    files = [ln for ln in text.splitlines() if ln.startswith(str(mnt))]
    assert not [f for f in files if ".tar" in f], files
