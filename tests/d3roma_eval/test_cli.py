"""d3roma-eval and d3roma-infer end to end on tiny checkpoints and synthetic data."""

import io
import json

import numpy as np
import pytest
import torch

from d3roma import synthetic
from d3roma.checkpoint import save_run
from d3roma.config import TrainConfig, model_preset
from d3roma.diffusion import make_scheduler
from d3roma.model import build_unet


def make_run(path, *, zero=False, cond="left+right+raw", prediction="sample"):
    cfg = TrainConfig(out=str(path), cond=cond)
    cfg.model = model_preset("tiny")
    cfg.diffusion.prediction_type = prediction
    torch.manual_seed(0)
    unet = build_unet(cfg.model, cfg.cond)
    if zero:  # x0-prediction 0 everywhere -> disparity exactly max_disp / 2 = 64 px
        torch.nn.init.zeros_(unet.conv_out.weight)
        torch.nn.init.zeros_(unet.conv_out.bias)
    save_run(path, unet, make_scheduler(cfg.diffusion), cfg, step=0)
    return path


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("eval")
    frames = synthetic.make_frames(np.random.default_rng(0), 2, 96, 64, split="test")
    synthetic.write_shards(root / "shards", frames, "test")
    synthetic.write_folders(root / "folders", frames, "test")
    return root, frames


def test_eval_end_to_end_writes_tables_with_raw_baseline(data, tmp_path, capsys):
    from d3roma.evaluate import main
    from d3roma.metrics import MetricTable, disparity_to_depth, region_masks, valid_mask

    root, frames = data
    run = make_run(tmp_path / "run")
    assert (
        main(
            [
                "--ckpt",
                str(run),
                "--data",
                str(root / "shards"),
                "--steps",
                "1",
                "--guidance",
                "none,stereo",
                "--quiet",
            ]
        )
        == 0
    )
    res = json.loads((run / "eval" / "metrics.json").read_text())
    md = (run / "eval" / "metrics.md").read_text()
    rows = res["rows"]
    assert (
        list(rows)[0] == "raw sensor (SGBM)" and len(rows) == 5
    )  # 2 guidance rows x (sample, fuse lr)
    assert any("stereo guidance" in r for r in rows)
    assert "excluded from EPE" in md and "counted as failures" in md
    # the raw row equals the metrics computed directly from the frames (cls from mask + meta)
    t = MetricTable()
    for fr in frames:
        fxb = fr["meta"]["camera"]["fx"] * fr["meta"]["camera"]["baseline"]
        valid = valid_mask(fr["depth"], 0.2, 5.0) & (fr["disp"] > 0)
        t.add(
            "raw",
            fr["raw_disp"],
            disparity_to_depth(fr["raw_disp"], fxb),
            fr["disp"],
            fr["depth"],
            region_masks(valid, fr["cls"]),
        )
    want = t.result()["raw"]
    for reg, m in want.items():
        got = rows["raw sensor (SGBM)"][reg]
        assert got["pixels"] == m["pixels"], reg
        for k in ("epe", "bad3", "mae", "d125", "density"):
            assert (got[k] is None and m[k] is None) or got[k] == pytest.approx(m[k], rel=1e-6), (
                reg,
                k,
            )
    assert rows["raw sensor (SGBM)"]["obj"]["pixels"] > 0
    assert "## object pixels" in capsys.readouterr().out
    # every figure has its interval over the frames, every model row its difference to the raw
    lo, hi = res["intervals"]["raw sensor (SGBM)"]["all"]["epe"]
    assert lo <= rows["raw sensor (SGBM)"]["all"]["epe"] <= hi
    assert set(res["vs_raw"]) == set(rows) - {"raw sensor (SGBM)"}
    d = next(iter(res["vs_raw"].values()))["all"]["epe"]
    assert d["lo"] <= d["diff"] <= d["hi"] and d["verdict"] in ("better", "worse", "not decided")
    assert "# Against raw sensor (SGBM)" in md and "95 % interval" in md


def test_eval_folders_and_bad_guidance(data, tmp_path, capsys):
    from d3roma.evaluate import main

    root, _ = data
    run = make_run(tmp_path / "run")
    out = tmp_path / "ev"
    assert (
        main(
            [
                "--ckpt",
                str(run),
                "--data",
                str(root / "folders"),
                "--steps",
                "1",
                "--guidance",
                "none",
                "--max-frames",
                "1",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    res = json.loads((out / "metrics.json").read_text())
    assert res["frames"] == 1 and {"all", "obj", "S", "T", "D"} >= set(
        res["rows"]["raw sensor (SGBM)"]
    )
    assert main(["--ckpt", str(run), "--data", str(root / "shards"), "--guidance", "stero"]) == 2
    assert "did you mean 'stereo'" in capsys.readouterr().err


def test_eval_monocular_variant_is_aligned(data, tmp_path):
    from d3roma.evaluate import main

    root, _ = data
    run = make_run(tmp_path / "mono", cond="rgb")
    assert (
        main(
            [
                "--ckpt",
                str(run),
                "--data",
                str(root / "shards"),
                "--steps",
                "1",
                "--guidance",
                "none",
                "--max-frames",
                "1",
                "--quiet",
            ]
        )
        == 0
    )
    res = json.loads((run / "eval" / "metrics.json").read_text())
    assert any("scale-and-shift aligned" in r for r in res["rows"])
    assert any("least-squares scale and shift" in n for n in res["notes"])


def write_capture(d, fr, rs_text):
    """A capture in RealSense conventions: 8-bit IR pair, 16-bit depth (mm), rs-enumerate text."""
    from hiss_gen.format import realsense as rs
    from hiss_gen.format import codecs

    cam = fr["meta"]["camera"]
    codecs.write_png(d / "ir_l.png", fr["ir_l"], level=None)
    codecs.write_png(d / "ir_r.png", fr["ir_r"], level=None)
    rs.write_depth_png(d / "depth.png", fr["raw_depth"])
    (d / "cam.txt").write_text(
        rs_text(
            [
                (
                    "Infrared 1",
                    (cam["width"], cam["height"]),
                    (cam["cx"], cam["cy"], cam["fx"], cam["fy"]),
                )
            ],
            baseline=cam["baseline"],
        )
    )
    return cam


def test_infer_end_to_end_realsense_capture(data, tmp_path, rs_text):
    import trimesh

    from hiss_gen.format import realsense as rs
    from d3roma import preview
    from hiss_gen.format import codecs
    from d3roma.infer import main

    _, frames = data
    cam = write_capture(tmp_path, frames[0], rs_text)
    run = make_run(tmp_path / "run", zero=True)
    out = tmp_path / "out"
    assert (
        main(
            [
                "--ckpt",
                str(run),
                "--left",
                str(tmp_path / "ir_l.png"),
                "--right",
                str(tmp_path / "ir_r.png"),
                "--raw",
                str(tmp_path / "depth.png"),
                "--intrinsics",
                str(tmp_path / "cam.txt"),
                "--out",
                str(out),
                "--size",
                "48x32",
                "--steps",
                "3",
                "--samples",
                "2",
                "--guidance",
                "none",
            ]
        )
        == 0
    )
    info = json.loads((out / "infer.json").read_text())
    depth = codecs.decode_exr_single(out / "depth.exr")
    assert depth.shape == (64, 96)
    # the zero model predicts 64 px at 48x32, i.e. 128 px at the native 96x64 -> z = fx b / 128
    fxb = cam["fx"] * cam["baseline"]
    assert np.allclose(depth, fxb / 128.0, rtol=1e-5)
    import cv2

    mm = cv2.imread(str(out / "depth.png"), cv2.IMREAD_UNCHANGED)
    assert mm.dtype == np.uint16 and np.all(mm == np.rint(fxb / 128.0 * 1000))
    ply = trimesh.load(io.BytesIO((out / "points.ply").read_bytes()), file_type="ply")
    assert len(ply.vertices) == info["points"] == 96 * 64
    k = rs.StereoIntrinsics(**{**info["intrinsics"]})
    pts, _ = preview.backproject(depth, k)
    assert np.allclose(ply.vertices, pts, atol=1e-6)
    x = ply.vertices[:, 0]
    assert x.max() - x.min() == pytest.approx(95 * (fxb / 128.0) / cam["fx"], rel=1e-4)  # metres
    assert (out / "uncertainty.exr").is_file() and (out / "depth_preview.png").is_file()
    assert codecs.decode_exr_single(out / "uncertainty.exr").min() >= 0


def test_infer_clear_errors(data, tmp_path, capsys, rs_text):
    import cv2

    from d3roma.infer import main

    _, frames = data
    write_capture(tmp_path, frames[0], rs_text)
    run = make_run(tmp_path / "run")
    base = [
        "--ckpt",
        str(run),
        "--left",
        str(tmp_path / "ir_l.png"),
        "--intrinsics",
        str(tmp_path / "cam.txt"),
        "--out",
        str(tmp_path / "o"),
        "--steps",
        "1",
    ]
    cv2.imwrite(str(tmp_path / "small.png"), frames[0]["ir_r"][:, :80])
    assert (
        main(base + ["--right", str(tmp_path / "small.png"), "--raw", str(tmp_path / "depth.png")])
        == 2
    )
    assert "80x64, but --left" in capsys.readouterr().err
    d8 = (cv2.imread(str(tmp_path / "depth.png"), cv2.IMREAD_UNCHANGED) // 256).astype(np.uint8)
    cv2.imwrite(str(tmp_path / "d8.png"), d8)
    assert (
        main(base + ["--right", str(tmp_path / "ir_r.png"), "--raw", str(tmp_path / "d8.png")]) == 2
    )
    assert "8-bit image; expected a 16-bit depth PNG" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text(json.dumps({"width": 96, "height": 64, "fx": 67.0}))
    args = base[:5] + [str(tmp_path / "bad.json")] + base[6:]
    assert (
        main(args + ["--right", str(tmp_path / "ir_r.png"), "--raw", str(tmp_path / "depth.png")])
        == 2
    )
    assert "missing intrinsics field(s) cx, cy, baseline" in capsys.readouterr().err


def test_infer_with_raw_disparity_and_guidance(data, tmp_path, rs_text):
    from hiss_gen.format import codecs
    from d3roma.infer import main

    _, frames = data
    write_capture(tmp_path, frames[0], rs_text)
    codecs.write_exr(tmp_path / "raw.exr", frames[0]["raw_disp"])
    run = make_run(tmp_path / "run")
    out = tmp_path / "out"
    out.mkdir()
    (out / "uncertainty.exr").write_bytes(
        b"from an earlier run with --samples 4"
    )  # must not survive
    assert (
        main(
            [
                "--ckpt",
                str(run),
                "--left",
                str(tmp_path / "ir_l.png"),
                "--right",
                str(tmp_path / "ir_r.png"),
                "--raw-disp",
                str(tmp_path / "raw.exr"),
                "--intrinsics",
                str(tmp_path / "cam.txt"),
                "--out",
                str(out),
                "--size",
                "96x64",
                "--steps",
                "2",
                "--max-depth",
                "5",
                "--guidance",
                "stereo",
            ]
        )
        == 0
    )
    info = json.loads((out / "infer.json").read_text())
    assert info["guidance"] == "stereo" and info["guidance_config"]["scale"] == 1.0
    assert not (out / "uncertainty.exr").exists()
    assert 0 < info["points"] <= 96 * 64


def make_scaled_run(path):
    """A run as trained on 48x32 frames with max_disp 6 (the frames here are 96x64: twice the
    training scale, with a fifth of frame 0's raw disparity above 6 px at the native size)."""
    cfg = TrainConfig(out=str(path))
    cfg.model = model_preset("tiny")
    cfg.data.frame_size = (48, 32)
    cfg.data.max_disp = 6.0
    torch.manual_seed(0)
    save_run(path, build_unet(cfg.model, cfg.cond), make_scheduler(cfg.diffusion), cfg, step=0)
    return path


def test_infer_samples_at_the_training_scale_and_warns_outside_the_trained_range(
    data, tmp_path, rs_text, capsys
):
    from d3roma.infer import main

    _, frames = data
    write_capture(tmp_path, frames[0], rs_text)
    run = make_scaled_run(tmp_path / "run")
    base = [
        "--ckpt",
        str(run),
        "--left",
        str(tmp_path / "ir_l.png"),
        "--right",
        str(tmp_path / "ir_r.png"),
        "--raw",
        str(tmp_path / "depth.png"),
        "--intrinsics",
        str(tmp_path / "cam.txt"),
        "--steps",
        "1",
        "--guidance",
        "none",
    ]
    assert main(base + ["--out", str(tmp_path / "a")]) == 0
    info = json.loads((tmp_path / "a" / "infer.json").read_text())
    assert info["model_size"] == [48, 32] and info["native_size"] == [96, 64]
    assert info["warnings"] == [] and "warning" not in capsys.readouterr().err
    # at the native size the raw disparity leaves the trained 0-6 px: said, and recorded
    assert main(base + ["--out", str(tmp_path / "b"), "--size", "96x64"]) == 0
    err = capsys.readouterr().err
    assert "of the raw disparity at 96x64 is above the model's trained range 0-6 px" in err, err
    assert "trained on 48x32 frames" in err
    info = json.loads((tmp_path / "b" / "infer.json").read_text())
    assert len(info["warnings"]) == 1 and "21.6%" in info["warnings"][0]


def test_eval_samples_at_the_training_scale_and_warns_outside_the_trained_range(
    data, tmp_path, capsys
):
    from d3roma.evaluate import main

    root, _ = data
    run = make_scaled_run(tmp_path / "run")
    args = [
        "--ckpt",
        str(run),
        "--data",
        str(root / "shards"),
        "--steps",
        "1",
        "--guidance",
        "none",
        "--quiet",
    ]
    assert main(args + ["--out", str(tmp_path / "a")]) == 0
    res = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert res["settings"]["sizes"] == [[48, 32]]
    assert any("sampled at 48x32 (the model's training scale)" in n for n in res["notes"])
    assert "beyond the trained range" not in capsys.readouterr().err
    assert main(args + ["--out", str(tmp_path / "b"), "--size", "96x64"]) == 0
    assert "1 of 2 frames: raw disparity beyond the trained range" in capsys.readouterr().err
    res = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert any("above the model's trained range 0-6 px" in n for n in res["notes"])
