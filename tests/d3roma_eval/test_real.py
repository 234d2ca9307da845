"""d3roma-eval --real: support plane, objects and photometric figures on a capture without
ground truth (a tilted table with a box on it, the right image the left one shifted by the
true disparity)."""

import json

import numpy as np
import pytest

from d3roma.real_eval import capture_figures, fit_support_plane, object_mask, warp_ncc
from hiss_gen.format.realsense import StereoIntrinsics

from .test_cli import make_run

W, H = 128, 96
INTR = StereoIntrinsics(
    width=W, height=H, fx=100.0, fy=100.0, cx=63.5, cy=47.5, baseline=0.05, depth_scale=0.001
)
#: the table plane n . P = 1 (tilted: the image's lower rows are nearer), 0.5 m ahead on the axis
NORMAL = np.array([0.0, -0.8, 1.0]) * 2.0


def table_capture():
    """(left, right, sensor depth, true depth, table depth, box mask): the box stands a few cm
    proud of the table; the sensor has a hole in the table (rows 70-79, cols 20-39) and one on
    the box."""
    import cv2

    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    table = 1.0 / (
        NORMAL[0] * (u - INTR.cx) / INTR.fx + NORMAL[1] * (v - INTR.cy) / INTR.fy + NORMAL[2]
    )
    box = (u >= 70) & (u < 95) & (v >= 30) & (v < 55)
    z = np.where(box, table - 0.04, table)  # 4 cm nearer along the ray: about 3 cm above the table
    disp = INTR.fxb / z
    tex = cv2.GaussianBlur(
        np.random.default_rng(0).uniform(40, 220, (H, W)).astype(np.float32), (0, 0), 0.8
    )
    left = tex
    right = np.zeros((H, W), np.float32)
    for r in range(H):  # right(x - d) = left(x), row by row (no occlusion in this scene)
        right[r] = np.interp(np.arange(W), u[r] - disp[r], left[r])
    sensor = z.copy()
    sensor[70:80, 20:40] = 0
    sensor[40:45, 75:80] = 0
    return left.astype(np.uint8), right.astype(np.uint8), sensor.astype(np.float32), z, table, box


def _disp(depth):
    return np.where(depth > 0, INTR.fxb / np.where(depth > 0, depth, 1), 0).astype(np.float32)


def test_plane_objects_and_figures_of_a_known_table():
    left, right, sensor, z, table, box = table_capture()
    raw = _disp(sensor)
    plane = fit_support_plane(raw, INTR.fx, INTR.fy, INTR.cx, INTR.cy, INTR.fxb)
    assert plane is not None
    unit = plane.normal / np.linalg.norm(plane.normal)
    true = NORMAL / np.linalg.norm(NORMAL)
    assert float(unit @ true) > np.cos(np.radians(1.0))
    assert 1 / np.linalg.norm(plane.normal) == pytest.approx(1 / np.linalg.norm(NORMAL), rel=0.01)
    assert not (plane.inliers & box).any() and plane.inliers.sum() > 0.8 * (~box).sum()
    objects = object_mask(plane, sensor > 0)
    assert (objects & box).sum() > 0.95 * box.sum() and (objects & ~box).sum() < 0.02 * box.sum()
    valid = sensor > 0
    f_raw = capture_figures(raw, plane, objects, valid, left, right, INTR)
    assert f_raw["plane_kept"] > 0.99 and f_raw["holes_filled"] == 0 and f_raw["impossible"] == 0
    assert f_raw["object_height_ok"] > 0.9 * (box & valid).sum() / box.sum()
    assert f_raw["ncc"] > 0.9
    # the true depth everywhere: the table's hole filled, the box given depth at its height
    f_true = capture_figures(_disp(z), plane, objects, valid, left, right, INTR)
    assert (
        f_true["holes_filled"] == 1.0
        and f_true["object_depth"] == 1.0
        and f_true["object_height_ok"] > 0.99
    )
    # a see-through answer (the box at the table's depth) and a depth 5 cm too far
    flat = _disp(np.where(box, table, z))
    f_flat = capture_figures(flat, plane, objects, valid, left, right, INTR)
    assert f_flat["object_height_ok"] < 0.1
    far = capture_figures(
        _disp(np.where(valid, sensor + 0.05, 0)), plane, objects, valid, left, right, INTR
    )
    assert far["plane_kept"] < 0.05 and far["impossible"] > 0.9
    assert warp_ncc(left, right, raw + 3.0, valid) < f_raw["ncc"] - 0.3


def test_no_plane_is_none():
    assert (
        fit_support_plane(
            np.zeros((H, W), np.float32), INTR.fx, INTR.fy, INTR.cx, INTR.cy, INTR.fxb
        )
        is None
    )


def test_eval_real_end_to_end(tmp_path, capsys):
    from d3roma.evaluate import main
    from hiss_gen.format.capture import write_capture

    left, right, sensor, _, table, _ = table_capture()
    write_capture(tmp_path / "cap", "0000", left, right, sensor, INTR)
    # a second, different capture: a see-through read 5 cm beyond the table, and a wider hole
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    cup = (u - 35) ** 2 + (v - 30) ** 2 <= 8**2
    other = np.where(cup, table + 0.05, sensor).astype(np.float32)
    other[10:20, 100:120] = 0
    write_capture(tmp_path / "cap", "0001", left, right, other, INTR)
    run = make_run(tmp_path / "run")
    out = tmp_path / "ev"
    assert (
        main(
            [
                "--ckpt",
                str(run),
                "--real",
                str(tmp_path / "cap"),
                "--steps",
                "1",
                "--guidance",
                "none",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    res = json.loads((out / "metrics.json").read_text())
    assert set(res["captures"]) == {"cap/0000", "cap/0001"} and res["frames"] == 2
    rows = res["pooled"]
    assert list(rows)[0] == "raw sensor" and len(rows) == 3  # raw, sample, sample + fuse lr
    assert rows["raw sensor"]["plane_kept"] > 0.99 and rows["raw sensor"]["holes_filled"] == 0
    assert all(0 <= r["plane_kept"] <= 1 and -1 <= r["ncc"] <= 1 for r in rows.values())
    lo, hi = res["intervals"]["raw sensor"]["impossible"]  # the captures differ: a real interval
    per = [res["captures"][c]["raw sensor"]["impossible"] for c in ("cap/0000", "cap/0001")]
    assert per[0] == 0 < per[1] and lo < hi and lo <= rows["raw sensor"]["impossible"] <= hi
    # each model row against the raw sensor, paired over captures
    assert set(res["vs_raw"]) == set(rows) - {"raw sensor"}
    sample = next(r for r in res["vs_raw"] if "fuse" not in r)
    d = res["vs_raw"][sample]["plane_kept"]
    assert d["diff"] == pytest.approx(rows[sample]["plane_kept"] - 1.0) and d["verdict"] == "worse"
    assert "against the raw sensor" in (out / "metrics.md").read_text()
    assert res["planes"]["cap/0000"]["distance_m"] == pytest.approx(
        1 / np.linalg.norm(NORMAL), rel=0.01
    )
    import cv2

    pan = cv2.imread(str(out / "panel_cap_0000.png"))
    assert pan.shape == (H, 4 * W, 3)
    md = (out / "metrics.md").read_text()
    assert "pooled over the captures" in md and "## cap/0000" in md and "plane kept" in md


def test_eval_real_bad_inputs(tmp_path, capsys):
    from d3roma.evaluate import main

    run = make_run(tmp_path / "run")
    assert (
        main(["--ckpt", str(run), "--real", str(tmp_path / "nocap"), "--out", str(tmp_path / "ev")])
        == 2
    )
    assert "nocap" in capsys.readouterr().err and not (tmp_path / "ev").exists()
    assert main(["--ckpt", str(run), "--data", str(tmp_path), "--real", str(tmp_path)]) == 2
    assert "not allowed with argument" in capsys.readouterr().err
    assert (
        main(
            [
                "--ckpt",
                str(run),
                "--data",
                str(tmp_path),
                "--intrinsics",
                str(tmp_path / "i.json"),
                "--out",
                str(tmp_path / "ev"),
            ]
        )
        == 2
    )
    assert "--intrinsics applies to --real captures only" in capsys.readouterr().err
    assert (
        main(
            [
                "--ckpt",
                str(run),
                "--real",
                str(tmp_path),
                "--max-frames",
                "3",
                "--out",
                str(tmp_path / "ev"),
            ]
        )
        == 2
    )
    assert (
        "--max-frames applies to --data only" in capsys.readouterr().err
        and not (tmp_path / "ev").exists()
    )
    # two captures of one name (the same stem in two folders) are refused, not merged
    from hiss_gen.format.capture import write_capture

    left, right, sensor, _, _, _ = table_capture()
    for sub in ("a", "b"):
        write_capture(tmp_path / sub / "cap", "0000", left, right, sensor, INTR)
    assert (
        main(
            [
                "--ckpt",
                str(run),
                "--real",
                str(tmp_path / "a" / "cap"),
                str(tmp_path / "b" / "cap"),
                "--out",
                str(tmp_path / "ev"),
            ]
        )
        == 2
    )
    assert "have the same name" in capsys.readouterr().err and not (tmp_path / "ev").exists()


def test_sensor_and_perfect_prediction_give_the_exact_figures_with_a_glass_cup():
    """The issue's case: a plane with a box and a glass cup; the sensor has holes, and reads
    through the cup 5 cm beyond the table (a see-through error)."""
    left, right, sensor, z, table, box = table_capture()
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    cup = (u - 35) ** 2 + (v - 30) ** 2 <= 8**2
    z = np.where(cup, table - 0.05, z)  # the cup stands about 4 cm tall
    sensor = np.where(cup, table + 0.05, sensor).astype(
        np.float32
    )  # seen through, beyond the table
    valid = sensor > 0
    plane = fit_support_plane(_disp(sensor), INTR.fx, INTR.fy, INTR.cx, INTR.cy, INTR.fxb)
    objects = object_mask(plane, valid)
    assert (objects & cup).sum() == cup.sum() and (objects & box).sum() == box.sum()
    holes = plane.region & ~valid & ~objects
    assert holes.sum() == 200  # the table's 10 x 20 hole
    raw = capture_figures(_disp(sensor), plane, objects, valid, left, right, INTR)
    assert raw["plane_kept"] == 1.0 and raw["holes_filled"] == 0.0
    assert raw["n_impossible"] == [int(cup.sum()), int((plane.region & valid).sum())]
    assert raw["object_height_ok"] == (box & valid).sum() / (objects.sum())
    perfect = capture_figures(_disp(z), plane, objects, valid, left, right, INTR)
    assert (
        perfect["plane_kept"] == 1.0
        and perfect["holes_filled"] == 1.0
        and perfect["impossible"] == 0.0
    )
    assert perfect["object_depth"] == 1.0 and perfect["object_height_ok"] == 1.0


@pytest.mark.parametrize("case", ["no_depth", "size_mismatch", "bad_intrinsics"])
def test_eval_real_bad_capture_exits_2_naming_the_file(tmp_path, capsys, case):
    import cv2

    from d3roma.evaluate import main
    from hiss_gen.format.capture import write_capture

    left, right, sensor, _, _, _ = table_capture()
    cap = tmp_path / "cap"
    write_capture(cap, "0000", left, right, sensor, INTR)
    if case == "no_depth":
        (cap / "0000_depth.png").unlink()
        needle = "0000"
    elif case == "size_mismatch":
        cv2.imwrite(str(cap / "0000_depth.png"), np.zeros((H // 2, W // 2), np.uint16))
        needle = "0000_depth.png"
    else:
        (cap / "intrinsics.json").write_bytes(b"\x00\xff{not json")
        needle = "intrinsics.json"
    run = make_run(tmp_path / "run")
    out = tmp_path / "ev"
    assert main(["--ckpt", str(run), "--real", str(cap), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and err.count("error:") == 1, err
    assert not out.exists()


def test_capture_versus_direction_and_undecided():
    from d3roma.real_eval import capture_versus

    def cap(kept, below, ncc):
        return {
            "plane_kept": kept / 100,
            "n_plane_kept": [kept, 100],
            "impossible": below / 100,
            "n_impossible": [below, 100],
            "ncc": ncc,
        }

    base = [cap(50, 10, 0.5), cap(52, 12, 0.5), cap(48, 11, 0.5)]
    better = [cap(80, 2, 0.7), cap(83, 3, 0.72), cap(79, 1, 0.69)]
    v = capture_versus(better, base)
    assert (
        v["plane_kept"]["verdict"] == "better" and v["impossible"]["verdict"] == "better"
    )  # fewer is better
    assert v["ncc"]["verdict"] == "better" and v["impossible"]["diff"] == pytest.approx(-0.09)
    assert capture_versus(base, better)["impossible"]["verdict"] == "worse"
    mixed = [cap(60, 10, 0.5), cap(40, 12, 0.5), cap(50, 11, 0.5)]
    assert capture_versus(mixed, base)["plane_kept"]["verdict"] == "not decided"
    assert (
        capture_versus(better[:1], base[:1])["plane_kept"]["verdict"] == "not decided"
    )  # one capture
