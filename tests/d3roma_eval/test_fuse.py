"""--fuse lr: the raw disparity kept where the sensor reports one and the sample agrees."""

import json

import numpy as np
import pytest

from d3roma.fuse import fuse, fuse_lr

from .test_cli import data, make_run, write_capture  # noqa: F401  (fixture)


def test_fuse_lr_keeps_raw_only_where_valid_and_agreeing():
    pred = np.array([[10.0, 10.0, 10.0, 10.0, 10.0]])
    raw = np.array([[10.4, 11.5, 0.0, np.nan, 9.0]])
    out, kept = fuse_lr(pred, raw, threshold=1.0)
    assert kept.tolist() == [[True, False, False, False, True]]
    assert out[0].tolist() == pytest.approx([10.4, 10.0, 10.0, 10.0, 9.0])
    # threshold 0 keeps only exact agreement; a wider one keeps the far raw value too
    assert fuse_lr(pred, raw, 0.0)[1].sum() == 0
    assert fuse_lr(pred, raw, 2.0)[1].tolist() == [[True, True, False, False, True]]
    # none is the sample itself
    out, kept = fuse("none", pred, raw)
    assert np.array_equal(out, pred.astype(np.float32)) and not kept.any()
    with pytest.raises(ValueError, match="differ in shape"):
        fuse_lr(pred, raw[:, :3])
    with pytest.raises(ValueError, match="allowed: none, lr"):
        fuse("both", pred, raw)


def test_eval_fused_row_is_the_fusion_of_the_sample(data, tmp_path):  # noqa: F811
    from d3roma.evaluate import main
    from d3roma.metrics import MetricTable, disparity_to_depth, region_masks, valid_mask

    root, frames = data
    run = make_run(tmp_path / "run", zero=True)  # predicts exactly 64 px everywhere
    # the raw disparities are 3-9 px: 58 px keeps those above 6 and not the others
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
                "none,none",
                "--fuse",
                "none,lr,lr",
                "--fuse-threshold",
                "58",
                "--quiet",
            ]
        )
        == 0
    )  # repeats count once
    res = json.loads((run / "eval" / "metrics.json").read_text())
    fused = [r for r in res["rows"] if "fuse lr" in r]
    assert len(res["rows"]) == 3 and len(fused) == 1 and "within 58 px" in fused[0]
    t = MetricTable()
    kept_any = False
    for fr in frames:
        fxb = fr["meta"]["camera"]["fx"] * fr["meta"]["camera"]["baseline"]
        valid = valid_mask(fr["depth"], 0.2, 5.0) & (fr["disp"] > 0)
        out, kept = fuse_lr(np.full(fr["raw_disp"].shape, 64.0), fr["raw_disp"], 58.0)
        kept_any |= bool(kept[valid].any() and (~kept[valid]).any())
        t.add(
            "x",
            out.astype(np.float64),
            disparity_to_depth(out, fxb),
            fr["disp"],
            fr["depth"],
            region_masks(valid, fr["cls"]),
        )
    assert kept_any  # the case is not trivial: raw kept on some pixels, the sample on others
    want = t.result()["x"]["all"]
    got = res["rows"][fused[0]]["all"]
    assert got["epe"] == pytest.approx(want["epe"], rel=1e-5)
    assert got["epe"] != pytest.approx(
        res["rows"][next(r for r in res["rows"] if "d3roma (" in r and "fuse" not in r)]["all"][
            "epe"
        ]
    )
    assert fused[0] in res["vs_raw"] and res["settings"]["fuse"] == [["none", None], ["lr", 58.0]]
    assert any(n.startswith("fuse lr: the raw disparity kept") for n in res["notes"])
    # and against its own unfused sample, with the paired interval
    d = res["vs_sample"][fused[0]]["all"]["epe"]
    assert d["diff"] == pytest.approx(
        got["epe"] - res["rows"][fused[0].split(" + fuse")[0]]["all"]["epe"], abs=1e-6
    )
    assert d["lo"] <= d["diff"] <= d["hi"]
    assert "# Against the unfused sample" in (run / "eval" / "metrics.md").read_text()


def test_eval_bad_fuse_exits_2_naming_the_choices(data, tmp_path, capsys):  # noqa: F811
    from d3roma.evaluate import main

    root, _ = data
    run = make_run(tmp_path / "run")
    for value, needle in (
        ("lr,both", "unknown fuse 'both'; allowed: lr, none"),
        (",", "--fuse: empty"),
    ):
        assert main(["--ckpt", str(run), "--data", str(root / "shards"), "--fuse", value]) == 2
        assert needle in capsys.readouterr().err
    assert not (run / "eval").exists()


def test_infer_fuse_lr_keeps_the_agreeing_raw(data, tmp_path, rs_text):  # noqa: F811
    from hiss_gen.format import codecs
    from d3roma.infer import main

    _, frames = data
    write_capture(tmp_path, frames[0], rs_text)
    run = make_run(tmp_path / "run", zero=True)  # 64 px at 96x64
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
    ]
    assert main([*base, "--out", str(tmp_path / "plain"), "--fuse", "none"]) == 0
    assert (
        main([*base, "--out", str(tmp_path / "fused"), "--fuse-threshold", "58"]) == 0
    )  # lr: the default
    plain = codecs.decode_exr_single(tmp_path / "plain" / "disparity.exr")
    fused = codecs.decode_exr_single(tmp_path / "fused" / "disparity.exr")
    info = json.loads((tmp_path / "fused" / "infer.json").read_text())
    assert json.loads((tmp_path / "plain" / "infer.json").read_text())["fuse"] == "none"
    assert info["fuse"] == "lr" and 0 < info["raw_kept"] < 1
    changed = ~np.isclose(plain, fused)
    # where it changed, the value is the raw one, within 58 px of the sample
    assert changed.mean() == pytest.approx(info["raw_kept"], abs=0.02)
    assert np.all(np.abs(fused[changed] - plain[changed]) <= 58.0 + 1e-3)


def test_eval_several_splits_in_turn(tmp_path):
    from d3roma import synthetic
    from d3roma.evaluate import main

    root = tmp_path / "shards"
    synthetic.write_shards(
        root, synthetic.make_frames(np.random.default_rng(1), 2, 96, 64, split="test"), "test"
    )
    synthetic.write_shards(
        root, synthetic.make_frames(np.random.default_rng(2), 1, 96, 64, split="val"), "val"
    )
    run = make_run(tmp_path / "run")
    common = [
        "--ckpt",
        str(run),
        "--data",
        str(root),
        "--steps",
        "1",
        "--guidance",
        "none",
        "--fuse",
        "none",
        "--quiet",
    ]
    assert main([*common, "--split", "val,test", "--out", str(tmp_path / "both")]) == 0
    assert main([*common, "--split", "test", "--out", str(tmp_path / "test")]) == 0
    both = json.loads((tmp_path / "both" / "metrics.json").read_text())
    one = json.loads((tmp_path / "test" / "metrics.json").read_text())
    assert both["frames"] == 3 and one["frames"] == 2
    assert (
        both["rows"]["raw sensor (SGBM)"]["all"]["pixels"]
        > one["rows"]["raw sensor (SGBM)"]["all"]["pixels"]
    )
    assert main([*common, "--split", "val,nosuch", "--out", str(tmp_path / "bad")]) == 2
    assert not (tmp_path / "bad").exists()
