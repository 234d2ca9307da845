"""`hiss-gen render` end to end on tiny real renders: the D3RoMa file set, EXR channel names,
disparity = fx*b/depth, metadata, resume (a re-run skips complete frames and leaves the same
bytes) and determinism across runs."""

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import OpenEXR
import pytest

CLI = [sys.executable, "-m", "hiss_gen.cli.main"]
TINY = [
    "--scenes",
    "1",
    "--views-per-scene",
    "2",
    "--resolution",
    "64x36",
    "--spp-rgb",
    "2",
    "--spp-ir",
    "4",
    "--recipes",
    "office",
    "--seed",
    "3",
]
SUFFIXES = [
    "color.png",
    "color_ir.png",
    "color_ir_mask.png",
    "ir_l.png",
    "ir_r.png",
    "depth.exr",
    "disp.exr",
    "simDepthImage.exr",
    "rawDisp.exr",
    "mask.png",
    "mask.json",
    "normal.exr",
    "normal.png",
    "meta.json",
]


def render(out, *extra):
    r = subprocess.run(
        [*CLI, "render", "--out", str(out), *TINY, *extra],
        capture_output=True,
        text=True,
        timeout=900,
    )
    return r


def tree_hashes(root: Path) -> dict:
    # run logs (logs/render-<time>.json) and the run lock (holds the pid) differ by design
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.relative_to(root).parts[0] not in ("logs", ".hiss-gen.lock")
    }


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("render") / "data"
    r = render(out)
    assert r.returncode == 0, r.stdout + r.stderr
    return out


def test_file_set_and_meta(dataset):
    metas = sorted(dataset.rglob("*_meta.json"))
    assert len(metas) == 2
    for m in metas:
        prefix = str(m)[: -len("meta.json")]
        for suf in SUFFIXES:
            assert Path(prefix + suf).is_file(), prefix + suf
        meta = json.loads(m.read_text())
        cam = meta["camera"]
        assert (cam["width"], cam["height"]) == (64, 36)
        assert set(meta["poses"]) >= {"ir_left", "ir_right", "color", "projector"}
        assert meta["renderer"]["name"] == "mitsuba" and meta["config_hash"]
        assert meta["renderer"]["denoise"] == "oidn"  # the default
        for bad in ("glass", "mirror", "bed"):
            assert bad not in str(m.relative_to(dataset))
    assert list(dataset.rglob("scene.json"))
    assert not list(dataset.rglob("*.tmp*"))


def test_registered_colour_is_written(dataset):
    """_color_ir.png / _color_ir_mask.png: the colour image warped into the left IR camera with
    the frame's own GT depth and rig (d415: colour camera 15 mm to the left)."""
    from hiss_gen.format.codecs import decode_exr, decode_png
    from hiss_gen.sensor import get_rig, register_rig_color

    rig = get_rig("d415", resolution=(64, 36))
    for m in sorted(dataset.rglob("*_meta.json")):
        prefix = str(m)[: -len("meta.json")]
        reg, mask = decode_png(prefix + "color_ir.png"), decode_png(prefix + "color_ir_mask.png")
        assert reg.shape == (36, 64, 3) and mask.shape == (36, 64) and mask.dtype == np.uint8
        want, want_mask = register_rig_color(
            decode_png(prefix + "color.png"), decode_exr(prefix + "depth.exr"), rig
        )
        assert np.array_equal(reg, want) and np.array_equal(mask, want_mask)
        assert 0.5 < (mask > 0).mean() < 1.0  # the colour camera's narrower view clips the border


def test_exr_channels_and_disparity(dataset):
    from hiss_gen.format.codecs import decode_exr

    meta_p = sorted(dataset.rglob("*_meta.json"))[0]
    meta = json.loads(meta_p.read_text())
    prefix = str(meta_p)[: -len("meta.json")]
    for suf in ("depth.exr", "disp.exr", "simDepthImage.exr", "rawDisp.exr"):
        with OpenEXR.File(prefix + suf) as f:
            assert list(f.channels()) == ["Y"], suf
    depth, disp = decode_exr(prefix + "depth.exr"), decode_exr(prefix + "disp.exr")
    cam = meta["camera"]
    ok = depth > 0
    assert ok.mean() > 0.9
    np.testing.assert_allclose(disp[ok], cam["fx"] * cam["baseline"] / depth[ok], rtol=1e-5)
    assert np.all(disp[~ok] == 0)


def test_resume_skips_and_keeps_bytes(dataset):
    before = tree_hashes(dataset)
    r = render(dataset)
    assert r.returncode == 0, r.stderr
    assert "0 rendered, 1 already complete, 0 failed" in r.stdout
    assert tree_hashes(dataset) == before


@pytest.mark.slow
def test_same_seed_same_bytes_after_partial_loss(dataset, tmp_path):
    # Delete one frame's meta (as a killed run would leave it): the re-run re-renders it only,
    # and the result equals the uninterrupted run byte for byte.
    import shutil

    copy = tmp_path / "data"
    shutil.copytree(dataset, copy)
    sorted(copy.rglob("*_meta.json"))[1].unlink()
    r = render(copy)
    assert r.returncode == 0, r.stderr
    assert "1 rendered, 0 already complete, 0 failed" in r.stdout
    assert tree_hashes(copy) == tree_hashes(dataset)


def test_bad_values_exit_2(tmp_path):
    for args, needle in (
        (["--camera", "d41"], "d415"),
        (["--resolution", "640by360"], "640x360"),
        (["--recipes", "kitchn"], "kitchen"),
        (["--renderer", "povray"], "mitsuba"),
    ):
        r = subprocess.run(
            [*CLI, "render", "--scenes", "1", "--out", str(tmp_path / "o"), *args],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert r.returncode == 2, (args, r.stderr)
        assert needle in r.stderr and "Traceback" not in r.stderr
        assert not list((tmp_path).rglob("*_meta.json"))


@pytest.mark.parametrize(
    "value, needle",
    [("oidm", "did you mean 'oidn'"), ("OIDN", "allowed: oidn, none"), ("", "allowed: oidn, none")],
)
def test_unknown_denoise_exits_2_before_writing(tmp_path, value, needle):
    out = tmp_path / "o"
    r = subprocess.run(
        [*CLI, "render", "--scenes", "1", "--out", str(out), "--denoise", value],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "--denoise" in lines[0] and needle in lines[0], r.stderr
    assert not out.exists()


@pytest.mark.slow
def test_missing_denoiser_exits_2_before_writing(tmp_path):
    """Without the pyoidn binding (here: shadowed by one that fails to import) the default
    --denoise oidn is refused with the way out; --denoise none still renders."""
    import os

    fake = tmp_path / "fake" / "pyoidn"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text(
        "raise ImportError('libOpenImageDenoise.so.2: cannot open shared object file')\n"
    )
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(fake.parent), os.environ.get("PYTHONPATH", "")]),
    }
    out = tmp_path / "o"
    r = subprocess.run(
        [*CLI, "render", "--out", str(out), *TINY],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "pip install pyoidn" in lines[0] and "--denoise none" in lines[0], (
        r.stderr
    )
    assert "Traceback" not in r.stderr
    assert not out.exists()
    r = subprocess.run(
        [
            *CLI,
            "render",
            "--out",
            str(out),
            *TINY,
            "--views-per-scene",
            "1",
            "--denoise",
            "none",
            "--ir-room-denoise",
            "none",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    metas = list(out.rglob("*_meta.json"))
    assert len(metas) == 1 and json.loads(metas[0].read_text())["renderer"]["denoise"] == "none"
    assert json.loads(metas[0].read_text())["renderer"]["ir_room_denoise"] == "none"


def test_denoise_enters_the_frame_hash():
    """A resume never mixes denoised and noisy frames; 'none' keeps the hash of the frames of
    releases before the denoiser (which were noisy)."""
    from hiss_gen.run.render import RenderJobConfig

    on, off = RenderJobConfig(), RenderJobConfig(denoise="none")
    assert on.denoise == "oidn" and on.frame_hash() != off.frame_hash()
    assert "denoise" not in off.hashed_fields() and on.hashed_fields()["denoise"] == "oidn"


def test_missing_file_is_rendered_again(dataset, tmp_path):
    # A frame whose meta survived but one of whose images was lost (a user's rm, a bad copy)
    # is re-rendered on resume, giving back the same bytes.
    import shutil

    copy = tmp_path / "data"
    shutil.copytree(dataset, copy)
    victim = sorted(copy.rglob("*_ir_r.png"))[0]
    victim.unlink()
    r = render(copy)
    assert r.returncode == 0, r.stdout + r.stderr
    assert victim.is_file()
    assert tree_hashes(copy) == tree_hashes(dataset)


def test_frames_record_their_view_distribution(dataset):
    from hiss_gen.spec import VIEW_PROFILES

    tab = VIEW_PROFILES["tabletop"].model_dump(mode="json")
    for m in sorted(dataset.rglob("*_meta.json")):
        assert json.loads(m.read_text())["view_distribution"] == tab
    man = json.loads((dataset / "manifest.json").read_text())
    assert man["config"]["views"] == tab  # part of the hash: a resume with other views is refused


@pytest.mark.parametrize(
    "args, option",
    [
        (["--view-distance", "0.05,0.5"], "--view-distance"),
        (["--view-distance", "12,13"], "--view-distance"),
        (["--view-distance", "1.0,0.5"], "--view-distance"),
        (["--view-distance", "abc"], "--view-distance"),
        (["--view-elevation", "10,95"], "--view-elevation"),
        (["--view-profile", "tabletp"], "--view-profile"),
    ],
)
@pytest.mark.slow
def test_bad_view_options_exit_2_before_writing(tmp_path, args, option):
    out = tmp_path / "o"
    r = subprocess.run(
        [*CLI, "render", "--scenes", "1", "--out", str(out), *args],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 2, (args, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and option in lines[0] and "allowed:" in lines[0], r.stderr
    assert ("tabletop" in lines[0]) if option == "--view-profile" else ("LO,HI" in lines[0])
    assert not out.exists()


def test_resume_with_other_views_is_refused(dataset, tmp_path):
    import shutil

    copy = tmp_path / "data"
    shutil.copytree(dataset, copy)
    before = tree_hashes(copy)
    r = render(copy, "--view-distance", "0.6,0.8")
    assert r.returncode == 2 and "views" in r.stderr and "Traceback" not in r.stderr
    assert tree_hashes(copy) == before
