"""Dataset-at-scale benchmark (issue 4).

* render throughput: frames/min with 1 and 2 local workers (and the ratio), same scenes;
* validate throughput: frames/s of ``hiss-gen validate`` (all checks, parallel readers), and the
  validating process's peak RSS on a large synthetic dataset (``--validate-frames``);
* shard read throughput: samples/s through ``webdataset.WebDataset`` + decoding every member;
* RSS of one worker over a ``--rss-scenes`` run: mean of the first vs the last 10 scenes.

``--job render`` renders real scenes (Mitsuba, tiny settings by default); ``--job synthetic``
uses :mod:`hiss_gen.run.synthetic_job` frames (no renderer: measures the dataset machinery).

    python bench/dataset_bench.py --job render --scenes 4 --rss-scenes 50
    python bench/dataset_bench.py --job synthetic --scenes 40 --validate-frames 10000
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))


def _synthetic_jobs(n, views, res):
    from hiss_gen.run.seeds import assign_split, frame_seed, scene_seed

    return [
        {
            "index": i,
            "recipe": "synthetic",
            "seed": scene_seed(0, i),
            "split": assign_split(0, i, {"train": 0.8, "val": 0.1, "test": 0.1}),
            "views": views,
            "base_seed": 0,
            "frame_seeds": [frame_seed(0, i, v) for v in range(views)],
            "config_hash": "bench",
            "resolution": list(res),
        }
        for i in range(n)
    ]


def _run(
    out: Path, a, n_scenes: int, workers: int, layout: str = "hiss", recycle: int | None = None
):
    """Render (or synthesise) n_scenes into out; returns (summary, wall seconds, jobs log)."""
    from hiss_gen.run.dataset_run import RunOptions, run_dataset

    if out.exists():
        shutil.rmtree(out)
    opts = RunOptions(
        layout=layout,
        workers=workers,
        progress=False,
        max_shard_samples=200,
        max_scenes_per_worker=recycle,
    )
    t0 = time.perf_counter()
    if a.job == "render":
        from hiss_gen.run.render import RenderJobConfig
        from hiss_gen.run.render_job import render_run

        cfg = RenderJobConfig(
            scenes=n_scenes,
            out=out,
            views_per_scene=a.views,
            resolution=a.resolution,
            spp_rgb=a.spp_rgb,
            spp_ir=a.spp_ir,
            recipes=a.recipes,
        )
        s = render_run(cfg, opts, progress=False)
    else:
        from hiss_gen.run.synthetic_job import synthetic_scene_job
        from hiss_gen.sensor import parse_resolution

        jobs = _synthetic_jobs(n_scenes, a.views, parse_resolution(a.resolution))
        s = run_dataset(
            out,
            jobs,
            synthetic_scene_job,
            config={"bench": True},
            config_hash="bench",
            base_seed=0,
            opts=opts,
            log=lambda x: None,
        )
    wall = time.perf_counter() - t0
    log = json.loads((out / s.log).read_text())["jobs"]
    return s, wall, log


def _clone_frames(src: Path, dst: Path, n_frames: int) -> int:
    """A large dataset from a small one: copy frames under new scene ids (meta rewritten), no
    manifest (so no checksums are compared). Returns frames written."""
    from hiss_gen.dataset.reader import find_frames

    frames = find_frames(src)
    if dst.exists():
        shutil.rmtree(dst)
    k = 0
    while k < n_frames:
        for prefix in frames:
            if k >= n_frames:
                break
            meta = json.loads((prefix.parent / f"{prefix.name}_meta.json").read_text())
            sid = f"clone_{k:06d}"
            meta["scene_id"], meta["view"], meta["scene_index"] = sid, 0, k
            d = dst / meta["split"] / sid / "plane"
            d.mkdir(parents=True, exist_ok=True)
            for p in prefix.parent.glob(f"{prefix.name}_*"):
                suffix = p.name.split("_", 1)[1]
                if suffix == "meta.json":
                    (d / f"0000_{suffix}").write_text(json.dumps(meta, indent=1, sort_keys=True))
                else:
                    os.link(p, d / f"0000_{suffix}")  # hard links: fast, no extra disk
            k += 1
    return k


def _shard_read(out: Path) -> tuple[int, float]:
    import webdataset as wds

    from hiss_gen.format.shards import decode_sample, list_shards

    urls = [str(p) for p in list_shards(out / "shards")]
    t0 = time.perf_counter()
    n = 0
    for s in wds.WebDataset(urls, shardshuffle=False):
        members = {k: v for k, v in s.items() if not k.startswith("__")}
        frame, meta = decode_sample(members)
        assert frame["depth"].ndim == 2 and meta["scene_id"]
        n += 1
    return n, time.perf_counter() - t0


def _validate(root: Path, workers: int):
    """Validate in a child process; returns (frames, seconds, ok, child peak RSS MiB)."""
    import subprocess

    code = (
        "import json,resource,sys,time\nfrom hiss_gen.dataset.validate import validate, ValidateOptions\n"
        "if __name__ == '__main__':\n t=time.perf_counter(); r=validate(sys.argv[1], "
        "ValidateOptions(workers=int(sys.argv[2])))\n"
        " print(json.dumps({'frames': r.checked, 's': time.perf_counter()-t, 'ok': r.ok,"
        " 'kinds': r.by_kind(), 'rss': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss/1024}))\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code, str(root), str(workers)],
        capture_output=True,
        text=True,
        cwd=HERE.parent,
        check=True,
    )
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--job", choices=("render", "synthetic"), default="render")
    ap.add_argument("--scenes", type=int, default=4, help="scenes of the 1- vs 2-worker runs")
    ap.add_argument("--views", type=int, default=1)
    ap.add_argument("--resolution", default="64x36")
    ap.add_argument("--spp-rgb", type=int, default=1)
    ap.add_argument("--spp-ir", type=int, default=2)
    ap.add_argument("--recipes", action="append", default=[])
    ap.add_argument(
        "--rss-scenes", type=int, default=50, help="scenes of the one-worker RSS run (0: skip)"
    )
    ap.add_argument(
        "--rss-recycle",
        type=int,
        default=0,
        help="also run the RSS test with a fresh worker process every N scenes (0: skip)",
    )
    ap.add_argument("--only-rss", action="store_true", help="skip the throughput parts")
    ap.add_argument(
        "--validate-frames", type=int, default=0, help="also validate a cloned dataset this big"
    )
    ap.add_argument("--out", default=str(HERE.parent / "data" / "dataset_bench"))  # ignored by git
    ap.add_argument("--json", default=str(HERE / "results" / "dataset.json"))
    a = ap.parse_args(argv)
    root = Path(a.out)
    root.mkdir(parents=True, exist_ok=True)
    res: dict = {
        "job": a.job,
        "resolution": a.resolution,
        "views": a.views,
        "spp": [a.spp_rgb, a.spp_ir],
        "cpus": os.cpu_count(),
    }

    if a.only_rss:
        return _rss_only(a, root, res)

    # 1. frames/min, 1 vs 2 workers (layout both: rendering + packing + manifest)
    for k in (1, 2):
        s, wall, _ = _run(root / f"w{k}", a, a.scenes, k, layout="both")
        res[f"workers_{k}"] = {
            "frames": s.frames,
            "failed": s.failed,
            "wall_s": round(wall, 2),
            "frames_per_min": round(60 * s.frames / wall, 2),
        }
    res["ratio_2_over_1"] = round(
        res["workers_2"]["frames_per_min"] / res["workers_1"]["frames_per_min"], 3
    )
    same = _tree(root / "w1") == _tree(root / "w2")
    res["workers_identical_bytes"] = same

    # 2. validate throughput (the 2-worker dataset, both layouts), 1 and 2 reader processes
    for k in (1, 2):
        v = _validate(root / "w2", k)
        res[f"validate_{k}_proc"] = {
            "frames": v["frames"],
            "s": round(v["s"], 2),
            "ok": v["ok"],
            "frames_per_s": round(v["frames"] / v["s"], 1),
            "problems": v["kinds"],
        }
    if a.validate_frames:
        n = _clone_frames(root / "w2", root / "big", a.validate_frames)
        v = _validate(root / "big", os.cpu_count() or 1)
        res["validate_big"] = {
            "frames": v["frames"],
            "s": round(v["s"], 1),
            "frames_per_s": round(v["frames"] / v["s"], 1),
            "parent_peak_rss_mb": round(v["rss"], 1),
            "ok": v["ok"],
            "problems": v["kinds"],
        }
        shutil.rmtree(root / "big")

    # 3. shard read throughput
    n, secs = _shard_read(root / "w2")
    res["shard_read"] = {"samples": n, "s": round(secs, 3), "samples_per_s": round(n / secs, 1)}

    # 4. RSS over a long run in one worker
    _rss(a, root, res)
    res["parent_peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)

    rows = [
        ("frames/min, 1 worker", res["workers_1"]["frames_per_min"]),
        ("frames/min, 2 workers", res["workers_2"]["frames_per_min"]),
        ("ratio 2/1", res["ratio_2_over_1"]),
        ("1 vs 2 workers identical bytes", same),
    ]
    for k in (1, 2):
        rows.append((f"validate frames/s ({k} proc)", res[f"validate_{k}_proc"]["frames_per_s"]))
    if "validate_big" in res:
        vb = res["validate_big"]
        rows.append((f"validate {vb['frames']} frames: frames/s", vb["frames_per_s"]))
        rows.append(("  validating process peak RSS MiB", vb["parent_peak_rss_mb"]))
    rows.append(("shard read samples/s (decoded)", res["shard_read"]["samples_per_s"]))
    rows += _rss_rows(res)
    w = max(len(r[0]) for r in rows)
    print(
        f"dataset bench ({a.job}, {a.resolution}, {a.views} view(s)/scene, {os.cpu_count()} CPUs)"
    )
    for name, val in rows:
        print(f"  {name:<{w}}  {val}")
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(res, indent=1) + "\n")
    print(f"-> {a.json}")
    return 0


def _rss(a, root: Path, res: dict) -> None:
    runs = [("rss_one_worker", None)] if a.rss_scenes else []
    if a.rss_scenes and a.rss_recycle:
        runs.append(("rss_recycled", a.rss_recycle))
    for name, recycle in runs:
        s, wall, log = _run(root / "rss", a, a.rss_scenes, 1, layout="hiss", recycle=recycle)
        jobs = sorted(log, key=lambda j: j["index"])
        rss = [j["rss_mb"] for j in jobs if j.get("rss_mb")]
        first, last = rss[:10], rss[-10:]
        res[name] = {
            "scenes": len(rss),
            "recycle_every": recycle,
            "rss_mb": rss,
            "first10_mean_mb": round(sum(first) / len(first), 1),
            "last10_mean_mb": round(sum(last) / len(last), 1),
            "max_mb": round(max(rss), 1),
            "processes": len({j["pid"] for j in jobs}),
            "growth_mb": round(sum(last) / len(last) - sum(first) / len(first), 1),
            "frames_per_min": round(60 * s.frames / wall, 2),
        }


def _rss_rows(res: dict) -> list:
    rows = []
    for name in ("rss_one_worker", "rss_recycled"):
        if name in res:
            r = res[name]
            tag = f" (fresh process every {r['recycle_every']})" if r["recycle_every"] else ""
            rows.append(
                (f"worker RSS first 10 of {r['scenes']} scenes MiB{tag}", r["first10_mean_mb"])
            )
            rows.append((f"worker RSS last 10 scenes MiB{tag}", r["last10_mean_mb"]))
            rows.append((f"  frames/min of that run{tag}", r["frames_per_min"]))
    return rows


def _rss_only(a, root: Path, res: dict) -> int:
    _rss(a, root, res)
    for name, val in _rss_rows(res):
        print(f"  {name}  {val}")
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(res, indent=1) + "\n")
    print(f"-> {a.json}")
    return 0


def _tree(root: Path) -> dict:
    import hashlib

    return {
        p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
        and not p.relative_to(root).as_posix().startswith("logs/")
        and not p.name.startswith(".hiss-gen.")
    }


if __name__ == "__main__":
    sys.exit(main())
