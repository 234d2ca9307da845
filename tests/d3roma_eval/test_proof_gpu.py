"""bench/proof_gpu.sh starts: its CPU dry run (PROOF_DRY=1: tiny synthetic shards, 2 training
steps, small sizes) runs the same commands end to end: train (bf16, channels-last), evaluate the
held-out test split (per-class table with the raw SGBM row), inference latency."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_gpu_proof_refuses_to_start_without_prerendered_shards(tmp_path):
    env = {**os.environ, "PYTHON": sys.executable, "PROOF_SHARDS": str(tmp_path / "none")}
    r = subprocess.run(
        ["bash", str(ROOT / "bench" / "proof_gpu.sh"), str(tmp_path / "out")],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "bench/proof_gpu.sh prerender" in r.stderr, r.stderr
    assert not (tmp_path / "out" / "run").exists()


@pytest.mark.slow
def test_gpu_proof_dry_run_on_cpu(tmp_path):
    env = {
        **os.environ,
        "PYTHON": sys.executable,
        "PROOF_DRY": "1",
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    r = subprocess.run(
        ["bash", str(ROOT / "bench" / "proof_gpu.sh"), str(tmp_path / "out")],
        env=env,
        capture_output=True,
        text=True,
        timeout=170,
    )
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-4000:]
    assert "s/step" in out and "ETA for --max-steps 2" in out
    saved = json.loads((tmp_path / "out" / "run" / "config.json").read_text())
    assert saved["mixed_precision"] == "bf16" and saved["channels_last"] is True
    assert saved["diffusion"]["noise"] == "pyramid"
    # the per-class table with the raw SGBM row, without and with stereo guidance
    res = json.loads((tmp_path / "out" / "eval_test" / "metrics.json").read_text())
    assert res["settings"]["split"] == "test" and res["frames"] == 2
    rows = res["rows"]
    assert list(rows)[0] == "raw sensor (SGBM)" and any("stereo guidance" in k for k in rows)
    assert {"all", "obj", "S", "T", "D"} <= set(rows["raw sensor (SGBM)"])
    assert "| raw sensor (SGBM) |" in r.stdout and "## diffuse (D)" in r.stdout
    lat = json.loads((tmp_path / "out" / "latency.json").read_text())
    assert set(lat["rows"]) == {"none", "stereo"} and lat["steps"] == 2
    assert all(v["median_ms"] > 0 for v in lat["rows"].values())
    assert "inference latency (64x36, 2 DDPM steps" in r.stdout
