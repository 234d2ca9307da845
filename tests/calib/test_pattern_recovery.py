"""Recovering a user's projector pattern: captures of a hidden pattern (random dots, its own FOV
and fall-off) are rendered with Mitsuba and written in the real-capture layout; the pattern
recovered from their left images must match the hidden one, and rendering the same views with
it must reproduce the held-out right images."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

#: The hidden projector: its pattern PNG is made in the fixture (random dots).
HIDDEN_FOV = math.radians(90.0)
HIDDEN_FALLOFF = 2.0
RES = (320, 180)


def _hidden_png(path) -> str:
    from hiss_gen.sensor import splat_dots

    rng = np.random.default_rng(5)
    h, w = 400, 700  # 1.6 pattern px per camera px at 320x180: dots of 1.3..2.2 camera px
    n = h * w // 40
    xy = rng.uniform(0, 1, (n, 2)) * [w, h]
    img = splat_dots(xy, rng.uniform(2.0, 3.5, n), rng.uniform(0.6, 1.0, n), (h, w))
    cv2.imwrite(str(path), np.round(np.clip(img, 0, 1) * 255).astype(np.uint8))
    return str(path)


def _rig(pattern: str):
    """The d415 preset at 320x180 with the hidden projector and a sensor model fixed here (auto
    exposure, cos^4 vignetting, room light 1-1.5 x the dots, the preset's lens blur scaled), so
    that the test does not move when the preset is recalibrated."""
    from hiss_gen.sensor import get_rig
    from hiss_gen.spec import IRModel, MatcherConfig

    rig = get_rig("d415", resolution=RES)
    return rig.model_copy(
        update={
            "projector": rig.projector.model_copy(
                update={"pattern": pattern, "fov": HIDDEN_FOV, "falloff": HIDDEN_FALLOFF}
            ),
            "ir_model": IRModel(
                ambient=(1.0, 1.5), blur_sigma=0.35, exposure="auto", vignetting=4.0
            ),
            "matcher": MatcherConfig(left_band=32, texture_threshold=1.0),
        }
    )


def _scenes(rig):
    from hiss_gen.render.testscenes import glass_on_table_scene, plane_scene

    return {
        "p1": plane_scene(rig, distance=0.8, tilt=math.radians(25))[:2],
        "p2": plane_scene(rig, distance=1.1, tilt=math.radians(-20))[:2],
        "t1": glass_on_table_scene(rig, camera_distance=0.45),
        "t2": glass_on_table_scene(rig, camera_distance=0.6),
    }


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """Hidden pattern, rig, scenes and two folders of the same 4 captures (2 slanted planes, 2
    glass-on-table views): the sensor's depth from the hidden rig's matcher (``raw``) and the
    ground truth (``gt``)."""
    from hiss_gen.format.capture import write_capture
    from hiss_gen.format.realsense import StereoIntrinsics
    from hiss_gen.render import get_renderer
    from hiss_gen.render.settings import RenderSettings
    from hiss_gen.sensor import raw_depth

    base = tmp_path_factory.mktemp("pattern_recovery")
    rig = _rig(_hidden_png(base / "hidden.png"))
    scenes = _scenes(rig)
    k = rig.ir
    intr = StereoIntrinsics(
        width=k.width, height=k.height, fx=k.fx, fy=k.fy, cx=k.cx, cy=k.cy, baseline=rig.baseline
    )
    r = get_renderer("mitsuba")
    for i, (name, (scene, view)) in enumerate(scenes.items()):
        o = r.render(
            scene,
            view,
            ["ir", "gt"],
            RenderSettings(seed=10 + i, spp_ir=8),
            np.random.default_rng(i),
        )
        _, z = raw_depth(o["ir_l"], o["ir_r"], rig)
        write_capture(base / "raw", name, o["ir_l"], o["ir_r"], z, intr)
        write_capture(base / "gt", name, o["ir_l"], o["ir_r"], o["depth"], intr)
    return {"base": base, "rig": rig, "scenes": scenes, "pattern": str(base / "hidden.png")}


def _start_rig(rig):
    """What the user starts from: the hidden rig with the preset's pattern, FOV and no fall-off."""
    return rig.model_copy(
        update={
            "projector": rig.projector.model_copy(
                update={"pattern": "d415", "fov": math.radians(85.2), "falloff": 0.0}
            )
        }
    )


@pytest.fixture(scope="module")
def recovered(world):
    from hiss_gen.format.capture import load_captures
    from hiss_gen.calib.pattern_recovery import recover_pattern

    out = {}
    for kind in ("raw", "gt"):
        caps = load_captures([world["base"] / kind])
        out[kind] = (
            caps,
            recover_pattern(
                caps, _start_rig(world["rig"]), exclude_left_band=world["rig"].matcher.left_band
            ),
        )
    return out


def _hidden_on(rec, world):
    from hiss_gen.calib.pattern_recovery import resample_pattern
    from hiss_gen.sensor import load_pattern

    return resample_pattern(load_pattern(world["pattern"]), HIDDEN_FOV, rec.shape, rec.fov)


@pytest.mark.parametrize("kind", ["raw", "gt"])
def test_recovered_pattern_matches_the_hidden_one(recovered, world, kind):
    from hiss_gen.calib.pattern_recovery import pattern_ncc

    caps, rec = recovered[kind]
    rig = world["rig"]
    assert rec.image.dtype == np.float32 and rec.image.shape == rec.seen.shape
    assert 0.0 <= rec.image.min() and rec.image.max() <= 1.0
    assert not rec.image[~rec.seen].any()  # unseen stays 0 (only the PNG is filled)
    # grid: one pattern pixel per camera pixel; FOV covering the camera's plus the margin
    assert rec.pixel_tan * rig.ir.fx == pytest.approx(1.0, rel=0.02)
    cam_hfov = 2 * math.atan(rig.ir.width / 2 / rig.ir.fx)
    assert cam_hfov < rec.fov < cam_hfov + math.radians(12)
    # the target: NCC >= 0.9 with the hidden pattern where seen
    ncc = pattern_ncc(rec.image, _hidden_on(rec, world), rec.seen)
    print(
        f"{kind}: NCC {ncc:.3f}, falloff {rec.falloff:.2f} +- {rec.falloff_stderr:.2f}, "
        f"coverage {rec.coverage:.2f}, fov {math.degrees(rec.fov):.1f} deg, {rec.shape}"
    )
    assert ncc >= 0.9
    assert abs(rec.falloff - HIDDEN_FALLOFF) <= 1.0 and rec.falloff_fitted
    # coverage: most of the grid, and nearly all of the pattern's central part the captures saw
    assert rec.coverage >= 0.6
    h, w = rec.shape
    assert rec.seen[h // 4 : 3 * h // 4, w // 4 : 3 * w // 4].mean() >= 0.95
    assert len(rec.captures) == 4 and all(c.samples > 0.3 * 320 * 180 for c in rec.captures)


def test_held_out_right_images(recovered, world, tmp_path):
    """Render every capture's view with the recovered pattern as the rig's projector and compare
    the RIGHT image with the capture's (never used for the recovery): high-passed NCC on pixels
    with depth right of the band >= 0.6; the module's own prediction agrees."""
    from hiss_gen.calib.pattern_recovery import (
        heldout_right_ncc,
        highpass,
        pattern_ncc,
        right_depth,
        write_pattern,
    )
    from hiss_gen.render import get_renderer
    from hiss_gen.render.settings import RenderSettings

    caps, rec = recovered["raw"]
    rig = world["rig"]
    png = write_pattern(rec, tmp_path / "recovered.png")
    proj = rec.projector(rig.projector, png)
    assert (
        proj.pattern == str(png)
        and proj.fov == rec.fov
        and proj.falloff == pytest.approx(rec.falloff)
    )
    assert proj.x == rig.projector.x and proj.power == rig.projector.power
    rig_rec = rig.model_copy(update={"projector": proj})
    r = get_renderer("mitsuba")
    band = rig.matcher.left_band
    figures = []
    for i, cap in enumerate(caps):
        scene, view = world["scenes"][cap.name.split("/")[-1]]
        o = r.render(
            scene.model_copy(update={"rig": rig_rec}),
            view,
            ["ir"],
            RenderSettings(seed=99 + i, spp_ir=8),
            np.random.default_rng(50 + i),
        )
        m = right_depth(cap.depth, cap.intr.fx * cap.intr.baseline) > 0
        m[:, :band] = False
        m = cv2.erode(m.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        rendered = pattern_ncc(highpass(o["ir_r"]), highpass(cap.ir_r), m)
        predicted = heldout_right_ncc(rec, cap, rig, exclude_left_band=band)
        figures.append((cap.name, rendered, predicted))
    print(
        "held-out right NCC (rendered, predicted):",
        [(n, round(a, 3), round(b, 3)) for n, a, b in figures],
    )
    assert all(f[1] >= 0.6 for f in figures), figures
    assert all(f[2] >= 0.5 for f in figures), figures
    assert [c.right_ncc for c in rec.captures] == pytest.approx([f[2] for f in figures], abs=1e-6)


def test_written_png_and_resampled_grid(recovered, world, tmp_path):
    from hiss_gen.calib.pattern_recovery import pattern_ncc, recover_pattern, write_pattern
    from hiss_gen.sensor import load_pattern

    caps, rec = recovered["raw"]
    path = write_pattern(rec, tmp_path / "sub" / "mine.png")
    assert path.is_file() and not list(path.parent.glob("*.tmp*"))
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert img.dtype == np.uint8 and img.shape == rec.shape
    # seen pixels as recovered; the unseen margin filled with dots (mirrored), not left black
    assert np.abs(img[rec.seen].astype(int) - np.round(rec.image[rec.seen] * 255)).max() <= 1
    unseen = ~rec.seen
    assert unseen.any() and img[unseen].std() > 0.5 * img[rec.seen].std()
    assert load_pattern(str(path)).shape == rec.shape

    # the caller's grid: the hidden pattern's own FOV and resolution
    hidden = load_pattern(world["pattern"])
    rec2 = recover_pattern(
        caps,
        _start_rig(world["rig"]),
        fov=HIDDEN_FOV,
        shape=hidden.shape,
        exclude_left_band=world["rig"].matcher.left_band,
        check_right=False,
    )
    assert rec2.shape == hidden.shape and rec2.fov == HIDDEN_FOV
    blurred = cv2.GaussianBlur(hidden, (0, 0), 0.8)  # finer than a camera pixel: not in the images
    ncc2 = pattern_ncc(rec2.image, blurred, rec2.seen)
    print(f"on the hidden grid: NCC {ncc2:.3f} with the hidden pattern blurred by 0.8 px")
    assert ncc2 >= 0.85


def test_small_helpers():
    from hiss_gen.calib.pattern_recovery import RecoveredPattern, fill_unseen, pattern_ncc

    rng = np.random.default_rng(0)
    a = rng.random((40, 60))
    assert pattern_ncc(a, 2 * a + 1) == pytest.approx(1.0)
    assert pattern_ncc(a, -a) == pytest.approx(-1.0)
    m = np.zeros_like(a, bool)
    m[:10] = True
    assert pattern_ncc(a, np.where(m, a, 0.3), m) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        pattern_ncc(a, a[:, :10])
    # fill: a small hole is inpainted, a big unseen region mirrored; seen pixels untouched
    img = (rng.random((64, 96)) > 0.8).astype(np.float32)
    seen = np.ones_like(img, bool)
    seen[30:33, 40:43] = False
    seen[:, 80:] = False
    out = fill_unseen(np.where(seen, img, 0), seen)
    assert np.array_equal(out[seen], img[seen])
    assert np.array_equal(out[:, 80:], out[:, 79:63:-1])  # mirrored about the seen edge
    rec = RecoveredPattern(
        image=np.where(seen, img, 0).astype(np.float32),
        seen=seen,
        fov=1.0,
        falloff=13.0,
        coverage=float(seen.mean()),
    )
    val, s = rec.sample(np.array([0.0, 10.0]), np.array([0.0, 0.0]))
    assert s.tolist() == [True, False] and val[1] == 0
    from hiss_gen.spec import Projector

    assert rec.projector(Projector(), "x.png").falloff == 12.0  # the spec's range


def test_refuses_captures_without_usable_pixels(world):
    from hiss_gen.format.capture import load_captures
    from hiss_gen.calib.pattern_recovery import recover_pattern
    from hiss_gen.errors import ConfigError

    cap = load_captures([world["base"] / "raw" / "p1"])[0]
    dark = cap.__class__(
        name="dark", ir_l=np.zeros_like(cap.ir_l), ir_r=cap.ir_r, depth=cap.depth, intr=cap.intr
    )
    with pytest.raises(ConfigError, match="usable"):
        recover_pattern([dark], world["rig"])
    with pytest.raises(ConfigError):
        recover_pattern([], world["rig"])


@pytest.mark.slow
@pytest.mark.parametrize("res, limit", [((640, 360), 10.0), ((1280, 720), 30.0)])
def test_speed(tmp_path, res, limit):
    """One capture at 640x360 in well under 10 s, 1280x720 under 30 s (the recovery alone)."""
    import time

    from hiss_gen.format.capture import Capture
    from hiss_gen.calib.pattern_recovery import recover_pattern
    from hiss_gen.format.realsense import StereoIntrinsics
    from hiss_gen.render import get_renderer
    from hiss_gen.render.settings import RenderSettings
    from hiss_gen.sensor import raw_depth, rescale_rig

    rig = rescale_rig(_rig(_hidden_png(tmp_path / "hidden.png")), *res)
    scene, view = _scenes(rig)["t1"]
    o = get_renderer("mitsuba").render(
        scene, view, ["ir"], RenderSettings(seed=1, spp_ir=4), np.random.default_rng(0)
    )
    _, z = raw_depth(o["ir_l"], o["ir_r"], rig)
    k = rig.ir
    cap = Capture(
        name="t1",
        ir_l=o["ir_l"],
        ir_r=o["ir_r"],
        depth=z,
        intr=StereoIntrinsics(
            width=k.width,
            height=k.height,
            fx=k.fx,
            fy=k.fy,
            cx=k.cx,
            cy=k.cy,
            baseline=rig.baseline,
        ),
    )
    t0 = time.perf_counter()
    rec = recover_pattern([cap], _start_rig(rig), exclude_left_band=rig.matcher.left_band)
    seconds = time.perf_counter() - t0
    print(f"{res}: {seconds:.2f} s, {rec.shape}, falloff {rec.falloff:.2f}")
    assert seconds < limit


@pytest.mark.slow
def test_calibrate_writes_the_recovered_pattern_beside_the_rig(world, tmp_path):
    """hiss-gen calibrate (--pattern recover, the default) on the raw captures: the rig file
    names NAME_pattern.png beside it (and the seen mask), loads back with it, and its verification
    renders reproduce the held-out right images; --renders writes them; the rig renders a bundled
    room with under 1 % of the pixels saturated in the median frame."""
    import json
    import subprocess
    import sys

    from hiss_gen.calib.pattern_recovery import pattern_ncc, resample_pattern
    from hiss_gen.sensor import get_rig, load_pattern

    out = tmp_path / "cam.yaml"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "hiss_gen.cli.main",
            "calibrate",
            str(world["base"] / "raw"),
            "--out",
            str(out),
            "--spp",
            "8",
            "--json-out",
            str(tmp_path / "c.json"),
            "--renders",
            str(tmp_path / "renders"),
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr
    assert "projector pattern recovered: cam_pattern.png" in r.stdout, r.stdout
    rig = get_rig(str(out))
    assert rig.projector.pattern == str(tmp_path / "cam_pattern.png")
    seen = load_pattern(str(tmp_path / "cam_pattern_seen.png")) > 0.5
    got = load_pattern(rig.projector.pattern)
    want = resample_pattern(
        load_pattern(world["pattern"]), HIDDEN_FOV, got.shape, rig.projector.fov
    )
    assert pattern_ncc(got, want, seen) >= 0.85
    rec = json.loads((tmp_path / "c.json").read_text())
    assert rec["pattern"]["coverage"] > 0.3
    assert rec["ir"]["ncc"]["right_held_out"] >= 0.6, rec["ir"]["ncc"]
    names = sorted(p.name for p in (tmp_path / "renders").iterdir())
    assert len(names) == 3 * 4 and all(
        n.endswith(("_ir_l.png", "_ir_r.png", "_depth.png")) for n in names
    )
    # the fitted rig in a bundled room: metered, so no over-exposed frames
    ds = tmp_path / "ds"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "hiss_gen.cli.main",
            "render",
            "--scenes",
            "1",
            "--views-per-scene",
            "3",
            "--recipes",
            "kitchen",
            "--camera",
            str(out),
            "--resolution",
            "160x90",
            "--out",
            str(ds),
            "--seed",
            "2",
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr
    sat = [
        float(np.mean(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) == 255))
        for p in sorted(ds.rglob("*_ir_l.png"))
    ]
    assert len(sat) == 3 and np.median(sat) < 0.01 and max(sat) < 0.05, sat
