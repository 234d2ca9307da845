"""bench/guidance_bench.py on a tiny checkpoint and synthetic frames: every guidance setting is a
row with per-class metrics next to the raw SGBM row, the best setting is chosen on the selection
split, and bad input exits 2 writing nothing."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from d3roma import synthetic
from d3roma.checkpoint import save_run
from d3roma.config import TrainConfig, model_preset
from d3roma.diffusion import make_scheduler
from d3roma.model import build_unet

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "bench" / "guidance_bench.py"


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("gbench")
    rng = np.random.default_rng(0)
    synthetic.write_folders(
        root / "data", synthetic.make_frames(rng, 2, 48, 32, split="test"), "test"
    )
    synthetic.write_folders(
        root / "data", synthetic.make_frames(rng, 1, 48, 32, split="val"), "val"
    )
    cfg = TrainConfig(out=str(root / "run"))
    cfg.model = model_preset("tiny")
    cfg.data.max_disp = 32.0
    torch.manual_seed(0)
    save_run(
        root / "run", build_unet(cfg.model, cfg.cond), make_scheduler(cfg.diffusion), cfg, step=0
    )
    return root, root / "run"


def bench():
    spec = importlib.util.spec_from_file_location("guidance_bench", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_guidance_bench_rows_per_class_and_selection(setup, tmp_path, capsys):
    root, ck = setup
    out = tmp_path / "g.json"
    rc = bench().main(
        [
            "--ckpt",
            f"tiny={ck}",
            "--data",
            str(root / "data"),
            "--split",
            "test",
            "--select-split",
            "val",
            "--scales",
            "1,3",
            "--alphas",
            "1",
            "--steps",
            "2",
            "--out",
            str(out),
        ]
    )
    printed = capsys.readouterr().out
    assert rc == 0
    res = json.loads(out.read_text())
    assert not out.with_suffix(".partial.json").exists()
    test, val = res["report"], res["select"]
    assert (test["split"], val["split"]) == ("test", "val")
    assert test["frames"] == 2 and val["frames"] == 1
    assert [x["setting"] for x in test["rows"]] == [
        "none",
        "stereo s=1",
        "stereo s=3",
        "raw alpha=1",
    ]
    assert {"S", "T", "D"} & {c for c, m in test["raw"].items() if m and m["pixels"]}
    for x in test["rows"]:
        present = [c for c in ("S", "T", "D") if test["raw"].get(c) and test["raw"][c]["pixels"]]
        assert all(x["classes"][c]["epe"] is not None for c in present)
        assert x["score"] > 0
    # guidance changes the numbers (the rows are not copies of one evaluation)
    epes = {x["setting"]: x["classes"]["all"]["epe"] for x in test["rows"]}
    assert len(set(np.round(list(epes.values()), 6))) > 1
    # the lowest score of the selection split; the pick is the cheapest setting within 1 % of it
    low = min(val["rows"], key=lambda x: x["score"])
    assert res["lowest"] == {"tiny": low["setting"]} and res["selected_on"].endswith("split 'val'")
    pick = next(x for x in val["rows"] if x["score"] <= low["score"] * 1.01)
    assert res["best"] == {"tiny": pick["setting"]}
    assert "| raw SGBM |" in printed and "stereo s=3" in printed
    # the verdicts come from the paired intervals over frames
    assert "beats raw on T" in printed
    for x in test["rows"]:
        d = x["vs_raw"]["all"]["epe"]
        assert d["lo"] <= d["hi"] and d["verdict"] in ("better", "worse", "not decided")
    v = bench().verdicts(test["rows"][0])
    assert v["beats_raw_T"] in ("yes", "no", "not decided", "-") and v["no_worse_D"] in (
        "yes",
        "no",
        "-",
    )


@pytest.mark.parametrize(
    "argv, msg",
    [
        (["--scales", "1,x"], "--scales: expected comma-separated numbers"),
        (["--alphas", "0"], "--alphas: strengths must be > 0"),
        (["--tie", "-1"], "--tie: must be >= 0"),
        (["--split", "nope"], "nope"),
    ],
)
def test_guidance_bench_bad_input_exits_2_and_writes_nothing(setup, tmp_path, capsys, argv, msg):
    root, ck = setup
    out = tmp_path / "g.json"
    rc = bench().main(
        ["--ckpt", str(ck), "--data", str(root / "data"), "--steps", "1", "--out", str(out), *argv]
    )
    assert rc == 2 and msg in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []  # neither --out nor the partial rows


def test_verdicts_need_both_figures_and_say_when_undecided():
    def row(t_epe, t_d, d_epe, d_d):
        return {
            "vs_raw": {
                "T": {"epe": {"verdict": t_epe}, "d105": {"verdict": t_d}},
                "D": {"epe": {"verdict": d_epe}, "d105": {"verdict": d_d}},
            }
        }

    v = bench().verdicts
    assert v(row("better", "better", "not decided", "better"))["beats_raw_T"] == "yes"
    assert v(row("better", "not decided", "better", "better"))["beats_raw_T"] == "not decided"
    assert v(row("better", "worse", "better", "better"))["beats_raw_T"] == "no"
    assert v(row("better", "better", "not decided", "not decided"))["no_worse_D"] == "yes"
    assert v(row("better", "better", "worse", "better"))["no_worse_D"] == "no"
    assert v({"vs_raw": {}})["beats_raw_T"] == "-"
