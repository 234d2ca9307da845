"""Render benchmark and sensor-realism table (issue 3).

Renders ``--scenes`` scenes of the bundled recipes with the default settings (640x360, D415,
Mitsuba), then reports: seconds per frame by stage, peak memory, and raw-disparity EPE and valid
fraction per material class; writes bench/results/render_bench.json and a contact sheet PNG.

    python bench/render_bench.py --scenes 4 --views 3 [--out data/render_bench]
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--scenes", type=int, default=4)
    ap.add_argument("--views", type=int, default=3)
    ap.add_argument("--resolution", default="640x360")
    ap.add_argument("--spp-rgb", type=int, default=8)
    ap.add_argument("--spp-ir", type=int, default=8)
    ap.add_argument("--camera", default="d415")
    ap.add_argument("--out", default=str(HERE.parent / "data" / "render_bench"))  # ignored by git
    ap.add_argument("--keep", action="store_true", help="keep an existing output (resume)")
    ap.add_argument("--sheet", default=str(HERE / "contact_sheet.png"))
    ap.add_argument("--json", default=str(HERE / "results" / "render_bench.json"))
    a = ap.parse_args(argv)

    from hiss_gen.dataset.contact import contact_sheet
    from hiss_gen.format.codecs import write_png
    from hiss_gen.dataset.reader import iter_frames
    from hiss_gen.run.render import RenderJobConfig
    from hiss_gen.run.render_job import render_dataset
    from hiss_gen.dataset.validate.sensor_stats import accumulate, raw_stats, summarise

    out = Path(a.out)
    if out.exists() and not a.keep:
        shutil.rmtree(out)
    cfg = RenderJobConfig(
        scenes=a.scenes,
        out=out,
        views_per_scene=a.views,
        camera=a.camera,
        resolution=a.resolution,
        spp_rgb=a.spp_rgb,
        spp_ir=a.spp_ir,
    )
    t0 = time.perf_counter()
    summary = render_dataset(cfg, progress=False)
    wall = time.perf_counter() - t0
    n = max(summary.frames_done, 1)
    # peak of this process and of the (recycled) worker processes that rendered
    peak_mb = (
        max(
            resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
            resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss,
        )
        / 1024
    )
    stage_sum: dict[str, float] = {}
    log = json.loads((out / summary.log).read_text()) if summary.log else {"jobs": []}
    for job in log["jobs"]:
        for k, v in (job.get("timings") or {}).items():
            stage_sum[k] = stage_sum.get(k, 0.0) + v

    acc, sheet_frames = {}, []
    for i, (_, frame, meta) in enumerate(iter_frames(out)):
        cam = meta["camera"]
        band = meta.get("sgbm", {}).get("band", 0)
        accumulate(acc, raw_stats(frame, cam["min_depth"], cam["max_depth"], band))
        if i < 4:
            sheet_frames.append(frame)
    realism = summarise(acc)
    stages = {k: v / n for k, v in stage_sum.items()}
    result = {
        "config": cfg.model_dump(mode="json"),
        "frames": summary.frames_done,
        "failed": summary.failed,
        "wall_s_per_frame": wall / n,
        "stage_s_per_frame": stages,
        "peak_rss_mb": peak_mb,
        "raw_disparity": realism,
    }
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(result, indent=1))
    if sheet_frames:
        write_png(a.sheet, contact_sheet(sheet_frames))

    print(
        f"\n{summary.frames_done} frames at {a.resolution}, spp rgb/ir {a.spp_rgb}/{a.spp_ir}, "
        f"{wall / n:.2f} s wall per frame (all stages, incl. compose/physics), peak RSS {peak_mb:.0f} MB"
    )
    print("\n| stage | s per frame |\n|---|---|")
    for k, v in stages.items():
        print(f"| {k} | {v:.3f} |")
    print(
        "\n| class | GT pixels | raw valid | valid outside left band | EPE (px) | bad-1 |\n|---|---|---|---|---|---|"
    )
    for k, v in realism.items():
        print(
            f"| {k} | {v['pixels']} | {v['valid_frac']:.1%} | {v['valid_frac_outside_band']:.1%} | "
            f"{v['epe_px']:.2f} | {v['bad1_frac']:.1%} |"
        )
    print(f"\nwrote {a.json} and {a.sheet}")
    return 0 if summary.failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
