"""d3roma data readers, transforms, normalisation and conditioning on real synthetic files."""

import json

import numpy as np
import pytest
import torch

from hiss_gen.format import codecs
from d3roma.conditioning import COND_MODES, build_condition, cond_channels, num_cond_channels
from d3roma.data import (
    DataError,
    SampleSpec,
    frame_to_sample,
    iter_frames,
    open_source,
    warp_to_right,
)
from d3roma.data.frames import HISS_BASELINE, HISS_FX
from d3roma.data.stream import FrameStream, batches_per_source, choose_source, worker_share
from d3roma.normalize import denormalize_disp, disp_range, normalize_disp
from d3roma.synthetic import make_frames, write_folders, write_sceneflow, write_shards


@pytest.fixture(scope="module")
def frames():
    return make_frames(np.random.default_rng(0), 5, 64, 48)


@pytest.fixture(scope="module")
def layouts(tmp_path_factory, frames):
    root = tmp_path_factory.mktemp("data")
    write_shards(root / "shards", frames, "train", per_shard=2)
    write_folders(root / "folders", frames, "train")
    write_folders(root / "hiss", frames, "train", hiss_only=True)
    write_sceneflow(root / "sf", frames, "TRAIN", with_raw=True)
    return root


def test_exr_pfm_png_roundtrip(tmp_path):
    rng = np.random.default_rng(1)
    a = rng.random((7, 9), dtype=np.float32)
    n = rng.random((7, 9, 3), dtype=np.float32)
    assert np.array_equal(codecs.decode_exr_single(codecs.encode_exr(a)), a)
    assert np.array_equal(codecs.decode_exr_rgb(codecs.encode_exr(n)), n)
    codecs.write_pfm(tmp_path / "d.pfm", a)
    assert np.array_equal(codecs.decode_pfm(tmp_path / "d.pfm"), a)
    img = rng.integers(0, 255, (7, 9, 3), dtype=np.uint8)
    assert np.array_equal(codecs.decode_png(codecs.encode_png(img, level=None)), img)
    m16 = rng.integers(0, 60000, (7, 9), dtype=np.uint16)
    assert np.array_equal(codecs.decode_png(codecs.encode_png(m16, level=None)), m16)
    with pytest.raises(ValueError, match="not a readable EXR"):
        codecs.decode_exr_single(b"garbage")


def test_synthetic_right_view_is_consistent(frames):
    import cv2

    f = frames[0]
    h, w = f["disp"].shape
    mx = (np.arange(w, dtype=np.float32)[None] - f["disp"]).astype(np.float32)
    my = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, 1)
    warped = cv2.remap(f["ir_r"].astype(np.float32), mx, my, cv2.INTER_LINEAR)
    ok = mx >= 1
    err = np.abs(warped - f["ir_l"])[ok]
    # most pixels agree to the sensor noise level; occlusions make the rest
    assert np.median(err) < 6.0
    assert (f["raw_disp"] > 0).mean() > 0.3
    v = f["raw_disp"] > 0
    assert np.abs(f["raw_disp"] - f["disp"])[v].mean() < 1.0


@pytest.mark.parametrize("layout", ["shards", "folders", "sf"])
def test_readers_agree_with_the_written_frames(layouts, frames, layout):
    src = open_source(
        layouts / layout,
        split="TRAIN" if layout == "sf" else "train",
        raw_dir=str(layouts / "sf" / "raw") if layout == "sf" else "",
    )
    got = list(iter_frames(src, need_rgb=True))
    assert len(got) == len(frames)
    by_key = {g["key"]: g for g in got}
    assert len(by_key) == len(frames)
    # frames are written in order; SceneFlow keys are file names
    for g, f in zip(sorted(got, key=lambda g: g["key"]), frames):
        np.testing.assert_allclose(g["disp"], f["disp"], rtol=1e-6)
        np.testing.assert_allclose(g["raw"], f["raw_disp"], rtol=1e-6)
        assert g["left"].dtype == np.uint8 and g["left"].shape == (48, 64)
        assert g["rgb"].shape == (48, 64, 3)
        assert g["valid"].all()
        if layout != "sf":
            assert np.array_equal(g["left"], f["ir_l"]) and np.array_equal(g["right"], f["ir_r"])
            assert g["fxb"] == pytest.approx(f["meta"]["camera"]["fx"] * HISS_BASELINE)


def test_published_hiss_layout_uses_raw_depth_and_default_camera(layouts, frames):
    src = open_source(layouts / "hiss", "hiss", "train")
    f0 = src.load(0)
    assert f0["fxb"] == pytest.approx(HISS_FX * HISS_BASELINE)
    # disparity from the HISS camera: fx*b/depth
    np.testing.assert_allclose(f0["disp"], HISS_FX * HISS_BASELINE / frames[0]["depth"], rtol=1e-5)
    # raw disparity from simDepthImage.exr
    rd = frames[0]["raw_depth"]
    np.testing.assert_allclose(f0["raw"][rd > 0], HISS_FX * HISS_BASELINE / rd[rd > 0], rtol=1e-5)
    assert (f0["raw"][rd == 0] == 0).all()
    # the valid mask follows the camera range (depth in [0.2, 5] m)
    src2 = open_source(layouts / "hiss", "hiss", "train", min_depth=1.0)
    assert not src2.load(0)["valid"].all()


def test_sceneflow_without_raw_runs_sgbm(layouts):
    src = open_source(layouts / "sf", "sceneflow", "TRAIN")
    f = src.load(0)
    assert (f["raw"] > 0).mean() > 0.2 and f["fxb"] == 1050.0


def test_shard_missing_member_is_named(tmp_path, frames):
    write_shards(tmp_path, frames[:2], "train", drop=("raw_disp.exr", "raw_depth.exr"))
    src = open_source(tmp_path)
    with pytest.raises(
        DataError,
        match=r"train-000000.tar: sample 'train000/000' lacks required "
        r"member\(s\) raw_disp.exr or raw_depth.exr",
    ):
        next(iter_frames(src))


def test_missing_dir_and_split_errors(tmp_path, layouts):
    with pytest.raises(DataError, match="does not exist"):
        open_source(tmp_path / "nope")
    with pytest.raises(DataError, match="no shards for split 'val'.*splits present: train"):
        open_source(layouts / "shards", split="val")


def test_crop_resize_and_errors(layouts):
    src = open_source(layouts / "shards")
    f = next(iter_frames(src))
    s = frame_to_sample(
        f, SampleSpec(crop=(32, 24), norm="fixed", max_disp=16), np.random.default_rng(0)
    )
    assert s["left"].shape == (1, 24, 32) and s["disp"].shape == (1, 24, 32)
    assert s["left"].min() >= -1 and s["left"].max() <= 1
    # resize halves disparity and fxb
    r = frame_to_sample(f, SampleSpec(crop=None, resize=(32, 24)))
    assert r["fxb"].item() == pytest.approx(f["fxb"] / 2)
    assert r["disp_px"].max().item() == pytest.approx(f["disp"].max() / 2, rel=0.05)
    with pytest.raises(DataError, match=r"--crop 320x240 is larger than the 64x48 image"):
        frame_to_sample(f, SampleSpec(crop=(320, 240)), np.random.default_rng(0))


def test_swap_flip_keeps_stereo_geometry(layouts):
    import cv2

    from d3roma.data.transforms import flip_frame

    f = next(iter_frames(open_source(layouts / "shards")))
    g = flip_frame(f, "swap")
    h, w = g["disp"].shape

    def photometric(fr):
        mx = (np.arange(w, dtype=np.float32)[None] - fr["disp"]).astype(np.float32)
        my = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, 1)
        warped = cv2.remap(fr["right"].astype(np.float32), mx, my, cv2.INTER_LINEAR)
        ok = fr["valid"] & (mx >= 1)
        return float(np.median(np.abs(warped - fr["left"])[ok]))

    assert photometric(g) < 6.0 and photometric(f) < 6.0
    # a plain mirror breaks it (disparity now points the wrong way)
    bad = flip_frame(f, "plain")
    assert photometric(bad) > 2 * photometric(g)
    assert g["valid"].mean() > 0.8  # only occlusions / cracks lost


def test_warp_to_right_zbuffer():
    d = np.zeros((1, 8), np.float32)
    d[0, 2:4] = 1.0  # background at 1 px
    d[0, 4:6] = 3.0  # foreground at 3 px lands on columns 1, 2
    out, valid = warp_to_right(d, d > 0)
    assert out[0, 1] == 3.0 and out[0, 2] == 3.0  # foreground wins where they overlap
    assert not valid[0, 5:].any()


@pytest.mark.parametrize("mode", ["fixed", "minmax"])
def test_normalize_roundtrip(mode):
    d = torch.tensor([[[[0.0, 10.0, 50.0, 127.0]]]])
    lo, hi = disp_range(d) if mode == "minmax" else (None, None)
    x = normalize_disp(d, mode, max_disp=128.0, lo=lo, hi=hi)
    assert x.min() >= -1 and x.max() <= 1
    back = denormalize_disp(x, mode, max_disp=128.0, lo=lo, hi=hi)
    v = d > 0 if mode == "minmax" else torch.ones_like(d, dtype=bool)
    torch.testing.assert_close(back[v], d[v])
    # numpy too, and fixed clamps at max_disp
    assert normalize_disp(np.array([200.0]), "fixed", max_disp=128)[0] == 1.0


@pytest.mark.parametrize("mode", list(COND_MODES))
def test_build_condition_channels(mode):
    b = {
        "left": torch.zeros(2, 1, 6, 8),
        "right": torch.ones(2, 1, 6, 8),
        "raw": torch.full((2, 1, 6, 8), 2.0),
        "rgb": torch.full((2, 3, 6, 8), 3.0),
    }
    c = build_condition(b, mode)
    assert c.shape == (2, num_cond_channels(mode), 6, 8) == (2, len(cond_channels(mode)), 6, 8)
    if mode == "left+right+raw":
        assert c[:, 0].eq(0).all() and c[:, 1].eq(1).all() and c[:, 2].eq(2).all()
    unbatched = build_condition({k: v[0] for k, v in b.items()}, mode)
    torch.testing.assert_close(unbatched, c[:1])
    with pytest.raises(KeyError, match="needs sample key"):
        build_condition({}, mode)


def test_stream_order_is_deterministic_and_resumable(layouts):
    src = open_source(layouts / "folders")
    spec = SampleSpec(crop=(32, 24))
    keys = lambda s, n: [x["key"] for _, x in zip(range(n), s)]  # noqa: E731
    a = keys(FrameStream(src, spec, seed=3, batch_size=2), 12)
    assert keys(FrameStream(src, spec, seed=3, batch_size=2), 12) == a
    assert keys(FrameStream(src, spec, seed=4, batch_size=2), 12) != a
    assert sorted(a[:5]) == sorted(src.keys)  # an epoch visits every frame once
    assert keys(FrameStream(src, spec, seed=3, batch_size=2, start_batches=2), 8) == a[4:]
    # crops of the same element are identical whether produced directly or after a skip
    x = list(zip(range(5), FrameStream(src, spec, seed=3, batch_size=1)))[4][1]
    y = next(iter(FrameStream(src, spec, seed=3, batch_size=1, start_batches=4)))
    assert torch.equal(x["disp"], y["disp"])
    # shards: same for the resampled / shuffle-buffer stream
    sh = open_source(layouts / "shards")
    b = keys(FrameStream(sh, spec, seed=3, batch_size=2, shuffle_buffer=3), 10)
    assert (
        keys(FrameStream(sh, spec, seed=3, batch_size=2, shuffle_buffer=3, start_batches=3), 4)
        == b[6:]
    )


def test_worker_share_and_mixing():
    assert [worker_share(5, r, 2) for r in (0, 1)] == [3, 2]
    assert sum(batches_per_source(0, 1000, [3, 1])) == 1000
    c = batches_per_source(0, 2000, [3, 1])
    assert 0.7 < c[0] / 2000 < 0.8
    assert choose_source(0, 17, [1]) == 0


def test_holdout_hides_frames_from_training(layouts):
    from d3roma.data.stream import holdout_score

    src = open_source(layouts / "folders")
    held = {k for k in src.keys if holdout_score(k) < 0.5}
    s = FrameStream(src, SampleSpec(crop=None), batch_size=1, holdout=0.5)
    seen = {x["key"] for _, x in zip(range(20), s)}
    assert seen and not (seen & held)


def test_meta_json_is_read(layouts):
    src = open_source(layouts / "shards")
    f = next(iter_frames(src))
    assert f["meta"]["camera"]["width"] == 64
    assert json.dumps(f["meta"])  # JSON-serialisable
