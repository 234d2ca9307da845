"""bench/throughput_bench.py --quick runs every section on tiny data and writes its JSON."""

import importlib.util
import json
import math
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench" / "throughput_bench.py"


@pytest.mark.slow
def test_throughput_bench_quick(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("throughput_bench", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "t.json"
    assert mod.main(["--quick", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    for title in ("jobs of 2 scenes", "workers", "IR pair: SGBM EPE", "colour: MSE"):
        assert title in printed
    res = json.loads(out.read_text())
    for name in ("mitsuba 64x36", "mitsuba 128x72"):
        run = res["job"][name]
        assert run["frames"] == 2 and len(run["jobs"]) == 2
        for pf in (run["per_frame"], run["steady"]):
            assert (
                pf["pass_one"] > 0
                and pf["color"] > 0
                and pf["ir_pair"] > 0
                and pf["frame_wall"] >= pf["ir_pair"]
            )
    assert res["ratios"]["128x72 / 64x36 frame wall (steady)"] > 0
    assert set(res["workers"]) == {"1 proc x 2 threads", "2 procs x 1 thread", "default"}
    for run in res["workers"].values():
        assert run["frames"] == 4 and run["frames_per_min"] > 0 and run["rss_max_mb"] > 0
        assert run["rss_peak_mb"] >= 0.9 * run["rss_max_mb"]  # the peak is taken before the trim
    one = res["workers"]["1 proc x 2 threads"]  # one worker, 4 scenes: 3 after its first
    assert one["steady_frames_per_min"] > 0 and one["steady_s_per_frame"] == round(
        60 / one["steady_frames_per_min"], 3
    )
    q = res["quality"]["summary"]
    assert set(q["ir"]) == {"4", "8"} and all(
        math.isfinite(r["epe_px"]) and r["valid"] > 0 for r in q["ir"].values()
    )
    assert set(q["color"]) == {
        f"{n} {d}" for n in (4, 8) for d in ("none", "oidn fast", "oidn high")
    }
    for d in ("oidn fast", "oidn high"):  # denoised is closer to the reference
        assert q["color"][f"8 {d}"]["mse"] < q["color"]["8 none"]["mse"], d
