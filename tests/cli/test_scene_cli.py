"""`hiss-gen scene` end to end as a user runs it (subprocess), and its error contract:
exit code 2, a message naming the file/field/allowed values, and no output file."""

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest

from hiss_gen.spec import Scene

CLI = [sys.executable, "-m", "hiss_gen.cli.main"]


def run(*args, cwd=None):
    return subprocess.run(
        [*CLI, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=600
    )


@pytest.fixture(scope="module")
def kitchen(tmp_path_factory):
    d = tmp_path_factory.mktemp("scene")
    r = run(
        "scene",
        "--recipe",
        "kitchen",
        "--seed",
        7,
        "--out",
        d / "s.json",
        "--usd",
        d / "s.usda",
        "--preview",
        d / "p.png",
        "--views",
        2,
    )
    assert r.returncode == 0, r.stderr
    return d, r


def test_scene_writes_settled_scene_usd_and_preview(kitchen):
    d, r = kitchen
    s = Scene.load(d / "s.json")
    assert s.settled and s.recipe == "kitchen" and s.seed == 7
    assert len(s.objects) >= 1 and len(s.views) == 2
    assert "objects kept" in r.stdout
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(d / "s.usda"))
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    n_parts = len(s.room.shell) + sum(len(f.parts) for f in s.furniture) + len(s.objects)
    assert len(meshes) == n_parts
    import cv2

    img = cv2.imread(str(d / "p.png"))
    assert img is not None and img.shape[1] == 2 * img.shape[0] and img.std() > 10


def test_scene_is_byte_identical_across_processes(kitchen, tmp_path):
    d, _ = kitchen
    r = run("scene", "--recipe", "kitchen", "--seed", 7, "--out", tmp_path / "s.json", "--views", 2)
    assert r.returncode == 0, r.stderr
    h = lambda p: hashlib.sha256(Path(p).read_bytes()).hexdigest()  # noqa: E731
    assert h(tmp_path / "s.json") == h(d / "s.json")


def test_unknown_recipe_exits_2_with_closest_name(tmp_path):
    r = run("scene", "--recipe", "kitchn", "--out", tmp_path / "s.json")
    assert r.returncode == 2
    assert "kitchen" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "s.json").exists()


def test_malformed_recipe_file_names_file_and_field(tmp_path):
    from hiss_gen import SCENES_DIR

    bad = tmp_path / "bad.yaml"
    text = (SCENES_DIR / "office.yaml").read_text()
    bad.write_text(text + "\nnot_a_field: 3\n")
    r = run("scene", "--recipe", bad, "--out", tmp_path / "s.json")
    assert r.returncode == 2, r.stderr
    assert "bad.yaml" in r.stderr and "not_a_field" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "s.json").exists()


def test_unknown_material_in_recipe_names_closest(tmp_path):
    from hiss_gen import SCENES_DIR

    text = (SCENES_DIR / "office.yaml").read_text()
    assert "clear_glass" in text
    bad = tmp_path / "office_bad.yaml"
    bad.write_text(text.replace("clear_glass", "clear_glas", 1))
    r = run("scene", "--recipe", bad, "--out", tmp_path / "s.json")
    assert r.returncode == 2, r.stderr
    assert "office_bad.yaml" in r.stderr and "clear_glass" in r.stderr
    assert not (tmp_path / "s.json").exists()


def test_listing_commands():
    r = run("scenes")
    assert r.returncode == 0 and len(r.stdout.strip().splitlines()) >= 6
    r = run("materials")
    assert r.returncode == 0 and len(r.stdout.strip().splitlines()) >= 15
    r = run("materials", "--cls", "T")
    assert r.returncode == 0 and all(" T " in ln for ln in r.stdout.strip().splitlines())
    r = run("cameras")
    assert r.returncode == 0 and "d415" in r.stdout


def test_bad_cli_value_exits_2(tmp_path):
    r = run("scene", "--recipe", "kitchen", "--camera", "d999", "--out", tmp_path / "s.json")
    assert r.returncode == 2 and "d415" in r.stderr
    assert not (tmp_path / "s.json").exists()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--shard-size", "0"], "--shard-size 0 (field max_shard_bytes): must be >= 1048576"),
        (["--scene-timeout", "0"], "--scene-timeout 0 (field timeout_s): must be > 0"),
        (["--scene-timeout", "-5"], "--scene-timeout -5 (field timeout_s): must be > 0"),
        (
            ["--worker-max-scenes", "-1"],
            "--worker-max-scenes -1 (field max_scenes_per_worker): must be >= 0",
        ),
        (["--renderer", "mitsba"], "did you mean 'mitsuba'"),
    ],
)
def test_bad_render_run_option_exits_2_and_writes_nothing(tmp_path, args, needle):
    r = run("render", "--scenes", 1, "--out", tmp_path / "out", *args)
    assert r.returncode == 2 and needle in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


def test_non_square_pixels_exit_2_before_rendering(tmp_path):
    cam = tmp_path / "rect.yaml"
    cam.write_text(
        "name: rect\nir: {width: 320, height: 240, fx: 300.0, fy: 330.0}\nbaseline: 0.05\n"
    )
    r = run(
        "render",
        "--scenes",
        1,
        "--camera",
        cam,
        "--resolution",
        "320x240",
        "--out",
        tmp_path / "out",
    )
    assert r.returncode == 2 and "ir.fx = 300.0 and ir.fy = 330.0 differ" in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "args, option",
    [
        (["--view-distance", "0.05,0.5"], "--view-distance"),
        (["--view-distance", "12,13"], "--view-distance"),
        (["--view-distance", "1.0,0.5"], "--view-distance"),
        (["--view-distance", "abc"], "--view-distance"),
        (["--view-profile", "rooom"], "--view-profile"),
    ],
)
@pytest.mark.slow
def test_bad_view_options_exit_2(tmp_path, args, option):
    r = run("scene", "--recipe", "kitchen", "--out", tmp_path / "s.json", *args)
    assert r.returncode == 2
    assert option in r.stderr and "allowed:" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "s.json").exists()


def test_view_options_reach_the_scene(kitchen, tmp_path):
    import numpy as np

    d, _ = kitchen
    assert Scene.load(d / "s.json").view_distribution.distance == (0.5, 0.95)  # the default
    r = run(
        "scene",
        "--recipe",
        "kitchen",
        "--seed",
        7,
        "--out",
        tmp_path / "s.json",
        "--views",
        2,
        "--view-profile",
        "room",
        "--view-distance",
        "1.2,1.4",
        "--view-elevation",
        "40,50",
    )
    assert r.returncode == 0, r.stderr
    s = Scene.load(tmp_path / "s.json")
    vd = s.view_distribution
    assert (vd.distance, vd.elevation_deg, vd.roll_deg) == ((1.2, 1.4), (40.0, 50.0), (-5.0, 5.0))
    for v in s.views:
        m = np.array(v.cam_to_world)
        off = m[:3, 3] - np.array(v.target)
        assert 1.2 <= np.linalg.norm(off) <= 1.4
        assert 40 <= np.degrees(np.arcsin(off[2] / np.linalg.norm(off))) <= 50
