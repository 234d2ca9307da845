"""Bad options of the bench scripts this release added: exit 2, one message naming the option,
nothing written (they run for minutes, so they check everything first)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    "script, argv, needle",
    [
        ("throughput_bench.py", ["--rss-scenes", "-1"], "--rss-scenes must be >= 0"),
        ("throughput_bench.py", ["--size", "0x3"], "--size: resolution '0x3'"),
        ("throughput_bench.py", ["--ir-spp", "4,x"], "--ir-spp '4,x'"),
        ("throughput_bench.py", ["--skip", "jobs"], "allowed: job, quality, workers"),
        ("throughput_bench.py", ["--worker-scenes", "0"], "--worker-scenes must be >= 1, got 0"),
        (
            "throughput_bench.py",
            ["--worker-scenes", "six"],
            "--worker-scenes: invalid int value: 'six'",
        ),
        ("throughput_bench.py", ["--code", "{tmp}"], "not a checkout"),
        ("scene_setup_bench.py", ["--seeds", "5,x"], "--seeds '5,x'"),
        ("scene_setup_bench.py", ["--repeat", "0"], "--repeat must be >= 1"),
        (
            "scene_setup_bench.py",
            ["--recipe", "garage"],
            "--recipe 'garage': not a built-in recipe",
        ),
        (
            "ir_spp_bench.py",
            ["--spp", "ldsampler:8"],
            "Mitsuba's ldsampler takes a square power of two",
        ),
        ("ir_spp_bench.py", ["--spp", "sobol:4"], "SAMPLER one of auto, independent"),
        ("ir_spp_bench.py", ["--recipes", "garage"], "--recipes 'garage': unknown garage"),
        ("ir_spp_bench.py", ["--views", "0"], "--views must be >= 1, got 0"),
        ("gt_light_bench.py", ["--samples", "0,4"], "--samples '0,4'"),
        ("gt_light_bench.py", ["--ref", "0"], "--ref must be >= 1, got 0"),
        ("gt_light_bench.py", ["--size", "abc"], "--size:"),
        ("gt_light_bench.py", ["--recipes", "garage"], "--recipes 'garage': unknown garage"),
        ("gt_light_bench.py", ["--repeat", "0"], "--repeat must be >= 1, got 0"),
        ("gt_light_bench.py", ["--seed", "-1"], "--seed must be >= 0, got -1"),
        ("gt_light_bench.py", ["--scenes", "0"], "--scenes must be >= 1, got 0"),
        ("gt_light_bench.py", ["--threads", "0"], "--threads must be >= 1, got 0"),
        ("ir_spp_bench.py", ["--base", "ldsampler:2"], "would render 4"),
        ("ir_spp_bench.py", ["--seed", "-3"], "--seed must be >= 0, got -3"),
        ("ir_spp_bench.py", ["--scenes", "0"], "--scenes must be >= 1, got 0"),
        ("ir_spp_bench.py", ["--size", "12"], "--size:"),
        ("ir_spp_bench.py", ["--threads", "two"], "--threads: invalid int value"),
        ("families_sheet.py", ["--tile", "0"], "--tile: resolution '0'"),
        ("families_sheet.py", ["--spp", "0"], "--spp must be >= 1"),
        ("ir_noise_bench.py", ["--spp", "0"], "--spp must be >= 1, got 0"),
        (
            "fuse_bench.py",
            ["--ckpt", "{tmp}/none", "--data", "{tmp}", "--thresholds", "1,x"],
            "--thresholds",
        ),
        (
            "fuse_bench.py",
            ["--ckpt", "{tmp}/none", "--data", "{tmp}", "--steps", "0"],
            "--steps must be >= 1",
        ),
        (
            "fuse_bench.py",
            ["--ckpt", "{tmp}/none", "--data", "{tmp}", "--tie", "2"],
            "--tie must be in [0, 1)",
        ),
        (
            "fuse_bench.py",
            ["--ckpt", "{tmp}/none", "--data", "{tmp}", "--thresholds", "1,inf"],
            "finite number",
        ),
        (
            "fuse_bench.py",
            ["--ckpt", "{tmp}/none", "--data", "{tmp}", "--device", "toaster"],
            "--device",
        ),
        (
            "fuse_bench.py",
            ["--ckpt", "{tmp}/none", "--data", "{tmp}", "--max-frames", "-1"],
            "--max-frames must be >= 0",
        ),
        (
            "fuse_bench.py",
            ["--ckpt", "{tmp}/none", "--data", "{tmp}", "--seed", "-1"],
            "--seed must be >= 0",
        ),
        ("fuse_bench.py", ["--ckpt", "{tmp}/none", "--data", "{tmp}"], "--split test: --data: "),
        ("ir_noise_bench.py", ["--scenes", "100000"], "--scenes must be <= 64"),
        ("ir_noise_bench.py", ["--views", "0"], "--views must be >= 1"),
        ("ir_noise_bench.py", ["--sweep", "8:0.4"], "expected LO-HI:BLUR"),
        ("ir_noise_bench.py", ["--sweep", "10-8:0.4"], "0 < LO <= HI <= 100"),
        ("ir_noise_bench.py", ["--job-runs", "-1"], "--job-runs must be >= 0, got -1"),
        (
            "guidance_bench.py",
            ["--ckpt", "{tmp}/none", "--data", "{tmp}", "--alphas", "abc"],
            "--alphas",
        ),
    ],
)
@pytest.mark.slow
def test_bad_bench_option_exits_2_and_writes_nothing(tmp_path, script, argv, needle):
    out = tmp_path / "out"
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    extra = ["--json", str(out / "r.json")] + (
        ["--out", str(out / "s.png")] if script == "families_sheet.py" else []
    )
    if script == "guidance_bench.py":
        extra = ["--out", str(out)]
    r = subprocess.run(
        [sys.executable, str(ROOT / "bench" / script), *argv, *extra],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and needle in r.stderr, r.stderr
    assert not out.exists()


@pytest.mark.parametrize(
    "script",
    [
        "ir_spp_bench.py",
        "gt_light_bench.py",
        "scene_setup_bench.py",
        "throughput_bench.py",
        "ir_noise_bench.py",
    ],
)
@pytest.mark.parametrize("where", ["folder", "under_a_file"])
@pytest.mark.slow
def test_bad_json_target_exits_2_before_running(tmp_path, script, where):
    # a results path that cannot be written is refused up front, not after minutes of work
    if where == "folder":
        target, needle = tmp_path, "is a folder"
    else:
        (tmp_path / "f").write_text("x")
        target, needle = tmp_path / "f" / "r.json", "is not a writable folder"
    before = sorted(tmp_path.rglob("*"))
    r = subprocess.run(
        [sys.executable, str(ROOT / "bench" / script), "--json", str(target)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and f"--json {target}: " in r.stderr and needle in r.stderr, r.stderr
    assert sorted(tmp_path.rglob("*")) == before


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["{tmp}", "--split", "nosuch", "--out", "{tmp}/caps"], "no frames"),
        (["{tmp}", "--out", "{tmp}"], "no frames"),
    ],
)
def test_frames_to_captures_bad_input_exits_2_and_writes_nothing(tmp_path, argv, needle):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    before = sorted(tmp_path.rglob("*"))
    r = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "frames_to_captures.py"), *argv],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and needle in r.stderr, r.stderr
    assert sorted(tmp_path.rglob("*")) == before


@pytest.mark.parametrize(
    "extra, needle",
    [
        (
            ["--data", "{tmp}/nodir"],
            "--data {tmp}/nodir --split test: --data: {tmp}/nodir does not exist",
        ),
        (
            ["--data", "{tmp}/shards", "--split", "nosuch"],
            "--split nosuch: {tmp}/shards: no shards for split 'nosuch'",
        ),
        (["--data", "{tmp}/shards", "--split", "train,nosuch"], "--split nosuch:"),
        (
            ["--data", "{tmp}/shards", "--select-data", "{tmp}/nodir"],
            "--select-data {tmp}/nodir --split train",
        ),
        (
            ["--data", "{tmp}/shards", "--select-split", "val"],
            "--select-split val: {tmp}/shards: no shards for split 'val'",
        ),
        # the data are fine: the run goes on to the checkpoint, which is missing
        (["--data", "{tmp}/shards", "--split", "train"], "no d3roma checkpoint here"),
    ],
)
@pytest.mark.slow
def test_fuse_bench_bad_data_or_split_exits_2_before_sampling(tmp_path, extra, needle):
    """Both the selection's and the report's data are opened before any checkpoint is loaded
    or any frame sampled: a bad one exits 2 naming its options, and nothing is written."""
    import numpy as np

    from d3roma.synthetic import make_frames, write_shards

    write_shards(tmp_path / "shards", make_frames(np.random.default_rng(0), 2, 32, 24), "train")
    extra = [e.replace("{tmp}", str(tmp_path)) for e in extra]
    if "--split" not in extra:
        extra += (
            ["--split", "train"] if "--select-data" in extra or "--select-split" in extra else []
        )
    before = sorted(tmp_path.rglob("*"))
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "bench" / "fuse_bench.py"),
            "--ckpt",
            str(tmp_path / "none"),
            *extra,
            "--json",
            str(tmp_path / "fuse.json"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and needle.replace("{tmp}", str(tmp_path)) in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert sorted(tmp_path.rglob("*")) == before


def test_fuse_bench_bad_json_target_exits_2_before_sampling(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "bench" / "fuse_bench.py"),
            "--ckpt",
            str(tmp_path / "none"),
            "--data",
            str(tmp_path),
            "--json",
            str(tmp_path),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and f"--json {tmp_path}: is a folder" in r.stderr, r.stderr
    assert list(tmp_path.iterdir()) == []


def test_frames_to_captures_incomplete_frame_names_it_and_leaves_nothing(tmp_path):
    view = tmp_path / "ds" / "test" / "kit_000000" / "table0_top"
    view.mkdir(parents=True)
    (view / "0000_meta.json").write_text('{"camera": {"width": 4}}')  # no fx, no images
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "bench" / "frames_to_captures.py"),
            str(tmp_path / "ds"),
            "--out",
            str(tmp_path / "caps"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert (
        r.returncode == 2
        and "0000: not a complete frame" in r.stderr
        and "Traceback" not in r.stderr
    ), r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]
