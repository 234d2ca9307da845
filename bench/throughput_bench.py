"""Throughput of ``hiss-gen render`` (issue 12): seconds per pass and per frame, quality against
today's settings, Mitsuba against Blender, 1280x720 against 640x360, and worker layouts.

    python bench/throughput_bench.py [--quick] [--size 640x360] [--big 1280x720] [--views 3]
        [--job-scenes 2] [--recipe kitchen] [--seed 5] [--worker-scenes 6] [--rss-scenes 0]
        [--rss-size 160x90] [--ir-spp 2,4,8,16] [--rgb-spp 2,4,8] [--ref-spp 256] [--skip SECTIONS]
        [--blender-python PY] [--code DIR] [--json bench/results/throughput.json]

Sections (each a table on stdout, all of them in the JSON):

1. ``job``: the real CLI (``python -m hiss_gen.cli.main render``, defaults but ``--resolution``,
   and ``--workers 1`` so that the stages of a frame add up) in a subprocess on ``--job-scenes``
   scenes x ``--views`` views: wall and CPU seconds of the whole job per frame, and the per-stage
   seconds per frame from its run log (gt pass, colour,
   IR pair, SGBM, writing, compose + physics), for the whole job and for the scenes after the
   worker's first ("scenes 2+": start-up, first loads and OIDN's set-up excluded). Rows: Mitsuba at
   ``--size`` and at ``--big`` (their
   ratio), and Blender at ``--size`` when ``--blender-python`` names a Python that imports
   ``bpy`` (per-pass and whole-job ratio Mitsuba / Blender). ``--code DIR`` runs the CLI of
   another checkout (e.g. a ``git worktree`` of an older commit) for an A/B comparison.
2. ``quality`` (in this process, Mitsuba, one scene at ``--size``): SGBM end-point error
   (px, on the diffuse pixels: ground truth present, class D or room) of the IR pair against
   the IR spp, and colour MSE (8-bit sRGB units squared, the reference's exposure) against a
   ``--ref-spp`` reference, per colour spp, with and without the denoiser; the rows at today's
   8 spp are the bar.
3. ``workers``: frames/min of ``--worker-scenes`` scenes for 1 process x 2 threads, 2 processes
   x 1 thread and the default options (``--workers auto``), for the whole run and "steady"
   (after each worker's first scene: the rate a long run delivers), with the worker RSS.
4. ``rss`` (``--rss-scenes N`` > 0): the largest and the last worker RSS after a scene, and the
   largest peak (``ru_maxrss``, while rendering), over N scenes at ``--rss-size`` (the issue asks
   < 1 GB over 50).

``--quick``: 64x36 / 128x72, 2 scenes x 1 view per row, 4 worker scenes, spp ladders of 2 rungs, a 16-spp
reference: a smoke run of every code path (a few minutes here), figures meaningless. Timings
on a shared machine are noisy: compare rows of one run.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))  # _options, also when loaded as a module

STAGES = ("pass_one", "color", "ir_pair", "sgbm", "writing")


# -- 1. whole jobs through the CLI ---------------------------------------------------------------
def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def cli_run(
    python: str, code: Path, args: list[str], out: Path, allow_failed: bool = False
) -> dict:
    """One ``hiss-gen render`` run in a subprocess: wall/CPU seconds, frames, the run log's
    per-stage seconds (summed over scenes) and its largest worker RSS (MiB). ``allow_failed``:
    exit 1 (some scenes failed, e.g. no room for a required cabinet) still counts the others."""
    env = dict(os.environ, PYTHONPATH=str(code))
    cmd = [python, "-m", "hiss_gen.cli.main", "render", "--out", str(out), *args]
    cpu0, t0 = _children_cpu(), time.perf_counter()
    # run from the checkout: `python -m` puts the working directory first on sys.path, so from
    # another checkout's folder its hiss_gen (not the one of --code) would be imported
    p = subprocess.run(cmd, env=env, cwd=str(code), capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - cpu0
    if p.returncode != 0 and not (allow_failed and p.returncode == 1):
        raise RuntimeError(f"{' '.join(cmd)} failed ({p.returncode}): {p.stderr[-2000:]}")
    logs = sorted(glob.glob(str(out / "logs" / "render-*.json")))
    log = json.loads(Path(logs[-1]).read_text())
    stages: dict[str, float] = {}
    frames = 0
    for j in log["jobs"]:
        frames += int(j.get("frames_rendered") or 0)
        for k, v in (j.get("timings") or {}).items():
            stages[k] = stages.get(k, 0.0) + float(v)
    rss = [float(j["rss_mb"]) for j in log["jobs"] if j.get("rss_mb") is not None]
    # a worker's true peak (ru_maxrss, while rendering); rss_mb is the RSS after each scene
    peak = [float(j["rss_peak_mb"]) for j in log["jobs"] if j.get("rss_peak_mb") is not None]
    per_job = [
        {
            "frames": int(j.get("frames_rendered") or 0),
            "seconds": j.get("seconds"),
            "pid": j.get("pid"),
            "timings": j.get("timings") or {},
            "rss_mb": j.get("rss_mb"),
        }
        for j in log["jobs"]
    ]
    return {
        "wall_s": round(wall, 2),
        "cpu_s": round(cpu, 2),
        "frames": frames,
        "stages": stages,
        "rss_max_mb": max(rss, default=None),
        "rss_last_mb": rss[-1] if rss else None,
        "rss_peak_mb": max(peak, default=None),
        "run_wall_s": log.get("wall_s"),
        "jobs": per_job,
    }


def per_frame(run: dict) -> dict:
    """Seconds per frame: whole job (wall, CPU) and per stage; compose + physics included."""
    n = max(run["frames"], 1)
    st = run["stages"]
    row = {k: round(st.get(k, 0.0) / n, 3) for k in STAGES}
    row["compose_physics"] = round((st.get("compose", 0.0) + st.get("physics", 0.0)) / n, 3)
    row["frame_wall"] = round(run["wall_s"] / n, 3)
    row["frame_cpu"] = round(run["cpu_s"] / n, 3)
    return row


def _later_jobs(run: dict) -> list[dict]:
    """The jobs after each worker's first (grouped by worker pid, in the log's order)."""
    seen, later = set(), []
    for j in run["jobs"]:
        if j.get("pid") in seen:
            later.append(j)
        seen.add(j.get("pid"))
    return later


def steady_rate(run: dict) -> float | None:
    """Frames per minute of the whole run after each worker's first scene: the workers run side
    by side, so their rates (frames / seconds of their later scenes) add. What a long run of
    this layout delivers; None when no worker rendered a second scene."""
    by_pid: dict = {}
    for j in _later_jobs(run):
        f, t = by_pid.get(j.get("pid"), (0, 0.0))
        by_pid[j.get("pid")] = (f + j["frames"], t + float(j["seconds"] or 0.0))
    rate = sum(60.0 * f / t for f, t in by_pid.values() if t > 0)
    return round(rate, 2) if rate > 0 else None


def steady(run: dict) -> dict | None:
    """Seconds per frame of the scenes after a worker's first (start-up, first loads and OIDN's
    set-up excluded): what a long run pays per frame. None with one scene per worker."""
    later = _later_jobs(run)
    n = sum(j["frames"] for j in later)
    if not later or n == 0:
        return None
    row = {k: round(sum(float(j["timings"].get(k, 0.0)) for j in later) / n, 3) for k in STAGES}
    row["compose_physics"] = round(
        sum(
            float(j["timings"].get("compose", 0.0)) + float(j["timings"].get("physics", 0.0))
            for j in later
        )
        / n,
        3,
    )
    row["frame_wall"] = round(sum(float(j["seconds"] or 0.0) for j in later) / n, 3)
    row["frame_cpu"] = None
    return row


def has_bpy(python: str) -> bool:
    try:
        return (
            subprocess.run(
                [python, "-c", "import bpy"], capture_output=True, timeout=120
            ).returncode
            == 0
        )
    except (OSError, subprocess.TimeoutExpired):
        return False


# -- 2. quality ladders ----------------------------------------------------------------------------
def diffuse_epe(frame: dict, rig) -> tuple[float, float]:
    """SGBM end-point error (px) and valid fraction on the diffuse pixels of a frame (ground
    truth present, class D or the room's class 0)."""
    from hiss_gen.sensor import raw_depth

    disp, _ = raw_depth(frame["ir_l"], frame["ir_r"], rig)
    depth = frame["depth"]
    gt = np.where(depth > 0, rig.fxb / np.maximum(depth, 1e-12), 0.0)
    m = (depth > 0) & np.isin(frame["cls"], (0, 3))
    ok = m & (disp > 0)
    if not ok.any():
        return float("nan"), 0.0
    return float(np.abs(disp[ok] - gt[ok]).mean()), float(ok.sum() / max(m.sum(), 1))


def quality(scene, rig, ir_spps, rgb_spps, ref_spp, threads: int, seed: int) -> dict:
    """IR spp -> diffuse EPE; colour spp x denoiser -> MSE against the ref_spp reference."""
    from hiss_gen.render import RenderSettings, get_renderer
    from hiss_gen.render.lighting import frame_lighting

    r = get_renderer("mitsuba")
    out = {"ir": [], "color": []}
    for view in scene.views:
        st = RenderSettings(
            seed=seed + view.index, threads=threads, spp_rgb=ref_spp, denoise="none"
        )
        lighting = frame_lighting(scene, view, st, np.random.default_rng(0))
        gt = r.render(scene, view, ["gt"], st, np.random.default_rng(0), lighting)
        for spp in ir_spps:
            t0 = time.perf_counter()
            ir = r.render(
                scene,
                view,
                ["ir"],
                st.model_copy(update={"spp_ir": spp}),
                np.random.default_rng(1),
                lighting,
            )
            dt = time.perf_counter() - t0
            epe, valid = diffuse_epe({**gt, **ir}, rig)
            out["ir"].append(
                {
                    "view": view.index,
                    "spp": spp,
                    "epe_px": round(epe, 4),
                    "valid": round(valid, 4),
                    "ir_pair_s": round(dt, 3),
                }
            )
        ref = r.render(scene, view, ["color"], st, np.random.default_rng(2), lighting)["color"]
        exposure = r.last_color_exposure
        for spp in rgb_spps:
            # the default denoiser (OIDN "fast") and its "high" network
            for den, label in (("none", "none"), ("oidn", "oidn fast"), ("oidn", "oidn high")):
                s2 = st.model_copy(
                    update={
                        "spp_rgb": spp,
                        "denoise": den,
                        "color_exposure": exposure,
                        "denoise_quality": label.split()[-1] if den == "oidn" else "fast",
                    }
                )
                t0 = time.perf_counter()
                img = r.render(scene, view, ["color"], s2, np.random.default_rng(3), lighting)[
                    "color"
                ]
                dt = time.perf_counter() - t0
                mse = float(np.mean((img.astype(np.float64) - ref.astype(np.float64)) ** 2))
                out["color"].append(
                    {
                        "view": view.index,
                        "spp": spp,
                        "denoise": label,
                        "mse": round(mse, 2),
                        "color_s": round(dt, 3),
                    }
                )
    return out


def _mean_by(rows, keys, field):
    groups: dict = {}
    for row in rows:
        groups.setdefault(tuple(row[k] for k in keys), []).append(row[field])
    return {k: float(np.nanmean(v)) for k, v in groups.items()}


# -- printing ---------------------------------------------------------------------------------------
def table(title: str, header: list[str], rows: list[list]) -> str:
    cells = [header] + [
        [("" if c is None else f"{c:.3g}" if isinstance(c, float) else str(c)) for c in r]
        for r in rows
    ]
    w = [max(len(r[i]) for r in cells) for i in range(len(header))]
    lines = [
        f"\n{title}",
        "  ".join(h.ljust(w[i]) for i, h in enumerate(header)),
        "  ".join("-" * x for x in w),
    ]
    lines += ["  ".join(c.ljust(w[i]) for i, c in enumerate(r)) for r in cells[1:]]
    return "\n".join(lines)


def _check_args(ap: argparse.ArgumentParser, a) -> None:
    """Every bad value: one message naming the option, exit 2, before anything runs."""
    from hiss_gen.errors import HissError
    from hiss_gen.sensor import parse_resolution

    for opt in ("size", "big", "rss_size"):
        try:
            parse_resolution(getattr(a, opt))
        except HissError as e:
            ap.error(f"--{opt.replace('_', '-')}: {e}")
    for opt in ("ir_spp", "rgb_spp"):
        parts = getattr(a, opt).split(",")
        if not all(p.strip().isdigit() and int(p) > 0 for p in parts):
            ap.error(
                f"--{opt.replace('_', '-')} {getattr(a, opt)!r}: expected comma-separated counts >= 1, e.g. 2,4,8"
            )
    for opt, lo in (
        ("views", 1),
        ("job_scenes", 1),
        ("worker_scenes", 1),
        ("rss_scenes", 0),
        ("ref_spp", 1),
        ("threads", 1),
    ):
        if getattr(a, opt) < lo:
            ap.error(f"--{opt.replace('_', '-')} must be >= {lo}, got {getattr(a, opt)}")
    bad = {x for x in a.skip.split(",") if x} - {"job", "quality", "workers"}
    if bad:
        ap.error(
            f"--skip {a.skip!r}: unknown section(s) {', '.join(sorted(bad))}; allowed: job, quality, workers"
        )
    if not (Path(a.code) / "hiss_gen").is_dir():
        ap.error(f"--code {a.code}: not a checkout (no hiss_gen/ in it)")
    if a.blender_python and not Path(a.blender_python).is_file():
        ap.error(f"--blender-python {a.blender_python}: no such file")
    import _options

    _options.json_target(ap, a.json)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="tiny smoke run of every section")
    ap.add_argument("--size", default="640x360")
    ap.add_argument("--big", default="1280x720")
    ap.add_argument("--views", type=int, default=3, help="views per scene")
    ap.add_argument(
        "--job-scenes",
        type=int,
        default=2,
        help="scenes of each job row (the later ones give the steady per-frame cost)",
    )
    ap.add_argument("--recipe", default="kitchen")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--worker-scenes", type=int, default=6)
    ap.add_argument("--rss-scenes", type=int, default=0)
    ap.add_argument("--rss-size", default="160x90")
    ap.add_argument("--ir-spp", default="2,4,8,16")
    ap.add_argument("--rgb-spp", default="2,4,8")
    ap.add_argument("--ref-spp", type=int, default=256)
    ap.add_argument("--threads", type=int, default=2, help="render threads of the quality section")
    ap.add_argument(
        "--blender-python", default=None, help="a Python that imports bpy (Blender rows)"
    )
    ap.add_argument("--code", default=str(ROOT), help="checkout whose CLI the job/workers rows run")
    ap.add_argument(
        "--skip", default="", help="comma-separated sections to skip: job,quality,workers"
    )
    ap.add_argument("--json", default=str(HERE / "results" / "throughput.json"))
    a = ap.parse_args(argv)
    _check_args(ap, a)
    if a.quick:
        a.size, a.big, a.views, a.worker_scenes, a.job_scenes = "64x36", "128x72", 1, 4, 2
        a.ir_spp, a.rgb_spp, a.ref_spp = "4,8", "4,8", 16
        print(
            "--quick: --size 64x36 --big 128x72 --views 1 --worker-scenes 4 --job-scenes 2 --ir-spp 4,8 "
            "--rgb-spp 4,8 --ref-spp 16 (any of these given are overridden)",
            file=sys.stderr,
        )
    skip = {s for s in a.skip.split(",") if s}
    code, py = Path(a.code).resolve(), sys.executable
    common = ["--recipes", a.recipe, "--seed", str(a.seed)]

    # paths recorded relative to the repository (no machine paths in the results)
    def _rel(v):
        p = Path(v).resolve()
        return str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else p.name

    args = {
        k: (_rel(v) if k in ("code", "json", "blender_python") and v else v)
        for k, v in vars(a).items()
    }
    res: dict = {"args": args, "machine": {"cpus": os.cpu_count(), "load_avg": os.getloadavg()}}
    t_start = time.perf_counter()

    with tempfile.TemporaryDirectory(prefix="throughput_") as tmp:
        tmp = Path(tmp)
        if "job" not in skip:
            jobs = {}
            # one worker with every core: the stages of a frame one after another, so that the
            # per-stage seconds add up to the frame (the worker layouts are section 3)
            one = [
                "--scenes",
                str(a.job_scenes),
                "--views-per-scene",
                str(a.views),
                *common,
                "--workers",
                "1",
            ]
            # warm-up (untimed): Dr.Jit's kernel cache on disk, Blender's first start
            warm = ["--scenes", "1", "--views-per-scene", "1", *common, "--resolution", "32x18"]
            cli_run(py, code, warm, tmp / "warm")
            jobs[f"mitsuba {a.size}"] = cli_run(
                py, code, [*one, "--resolution", a.size], tmp / "m1"
            )
            jobs[f"mitsuba {a.big}"] = cli_run(py, code, [*one, "--resolution", a.big], tmp / "m2")
            if a.blender_python and has_bpy(a.blender_python):
                cli_run(a.blender_python, code, [*warm, "--renderer", "blender"], tmp / "bwarm")
                jobs[f"blender {a.size}"] = cli_run(
                    a.blender_python,
                    code,
                    [*one, "--resolution", a.size, "--renderer", "blender"],
                    tmp / "b1",
                )
            res["job"] = {
                k: {**v, "per_frame": per_frame(v), "steady": steady(v)} for k, v in jobs.items()
            }
            cols = (*STAGES, "compose_physics", "frame_wall", "frame_cpu")
            rows = []
            for k, v in res["job"].items():
                rows.append([f"{k} whole job", *[v["per_frame"][c] for c in cols], v["rss_max_mb"]])
                if v["steady"] is not None:
                    rows.append([f"{k} scenes 2+", *[v["steady"][c] for c in cols], None])
            print(
                table(
                    f"jobs of {a.job_scenes} scenes x {a.views} views, seconds per frame (compose + physics "
                    "per frame; 'scenes 2+': after the worker's first scene)",
                    [
                        "run",
                        "gt",
                        "colour",
                        "ir pair",
                        "sgbm",
                        "write",
                        "compose+phys",
                        "frame wall",
                        "frame cpu",
                        "rss MiB",
                    ],
                    rows,
                )
            )
            key = "steady" if res["job"][f"mitsuba {a.size}"]["steady"] is not None else "per_frame"
            m, big = res["job"][f"mitsuba {a.size}"][key], res["job"][f"mitsuba {a.big}"][key]
            res["ratios"] = {
                f"{a.big} / {a.size} frame wall ({key})": round(
                    big["frame_wall"] / m["frame_wall"], 2
                )
            }
            if f"blender {a.size}" in res["job"]:
                b = res["job"][f"blender {a.size}"][key]
                for k in ("pass_one", "color", "ir_pair", "frame_wall"):
                    res["ratios"][f"blender / mitsuba {k} ({key})"] = round(
                        b[k] / max(m[k], 1e-9), 2
                    )
                bw, mw = res["job"][f"blender {a.size}"], res["job"][f"mitsuba {a.size}"]
                res["ratios"]["blender / mitsuba whole job wall"] = round(
                    bw["wall_s"] / mw["wall_s"], 2
                )
                res["ratios"]["blender / mitsuba whole job cpu"] = round(
                    bw["cpu_s"] / mw["cpu_s"], 2
                )
            print(table("ratios", ["what", "ratio"], [[k, v] for k, v in res["ratios"].items()]))

        if "workers" not in skip:
            n = a.worker_scenes
            base = [
                "--scenes",
                str(n),
                "--views-per-scene",
                str(a.views),
                *common,
                "--resolution",
                a.size,
            ]
            layouts = {
                "1 proc x 2 threads": ["--workers", "1", "--threads", "2"],
                "2 procs x 1 thread": ["--workers", "2", "--threads", "1"],
                "default": [],
            }
            res["workers"] = {}
            # warm-up (untimed, one view per scene): these scenes' kernels into Dr.Jit's disk
            # cache, so that the first layout does not pay the LLVM compiles the later ones skip
            cli_run(
                py,
                code,
                ["--scenes", str(n), "--views-per-scene", "1", *common, "--resolution", a.size],
                tmp / "wwarm",
            )
            for i, (name, extra) in enumerate(layouts.items()):
                run = cli_run(py, code, [*base, *extra], tmp / f"w{i}")
                run["frames_per_min"] = round(60.0 * run["frames"] / run["wall_s"], 2)
                run["steady_frames_per_min"] = steady_rate(run)
                run["steady_s_per_frame"] = (
                    round(60.0 / run["steady_frames_per_min"], 3)
                    if run["steady_frames_per_min"]
                    else None
                )
                res["workers"][name] = run
            print(
                table(
                    f"workers, {n} scenes x {a.views} views at {a.size} ('steady': after each worker's "
                    "first scene)",
                    [
                        "layout",
                        "frames/min",
                        "wall s",
                        "cpu s",
                        "steady frames/min",
                        "steady s/frame",
                        "max worker RSS MiB",
                        "peak RSS MiB",
                    ],
                    [
                        [
                            k,
                            v["frames_per_min"],
                            v["wall_s"],
                            v["cpu_s"],
                            v["steady_frames_per_min"],
                            v["steady_s_per_frame"],
                            v["rss_max_mb"],
                            v["rss_peak_mb"],
                        ]
                        for k, v in res["workers"].items()
                    ],
                )
            )

        if a.rss_scenes > 0:
            run = cli_run(
                py,
                code,
                [
                    "--scenes",
                    str(a.rss_scenes),
                    "--views-per-scene",
                    "1",
                    "--seed",
                    str(a.seed),
                    "--resolution",
                    a.rss_size,
                ],
                tmp / "rss",
                allow_failed=True,
            )
            seq = [float(j["rss_mb"]) for j in run["jobs"] if j.get("rss_mb") is not None]
            k = max(1, min(10, len(seq) // 3))  # the first and last scenes: is it flat?
            first, last = (
                (round(sum(seq[:k]) / k, 1), round(sum(seq[-k:]) / k, 1)) if seq else (None, None)
            )
            res["rss"] = {
                "scenes": a.rss_scenes,
                "size": a.rss_size,
                "max_mb": run["rss_max_mb"],
                "last_mb": run["rss_last_mb"],
                "peak_mb": run["rss_peak_mb"],
                "first_k_mean_mb": first,
                "last_k_mean_mb": last,
                "k": k,
                "failed_scenes": a.rss_scenes - len(seq),
                "wall_s": run["wall_s"],
            }
            print(
                table(
                    "worker RSS (after each scene; peak: the largest ru_maxrss, while rendering)",
                    [
                        "scenes",
                        "size",
                        "max MiB",
                        "last MiB",
                        "peak MiB",
                        f"first {k} mean",
                        f"last {k} mean",
                    ],
                    [
                        [
                            a.rss_scenes,
                            a.rss_size,
                            run["rss_max_mb"],
                            run["rss_last_mb"],
                            run["rss_peak_mb"],
                            first,
                            last,
                        ]
                    ],
                )
            )

    if "quality" not in skip:
        from hiss_gen.run.scene_job import make_scene
        from hiss_gen.sensor import get_rig, parse_resolution

        rig = get_rig("d415", resolution=parse_resolution(a.size))
        scene, _ = make_scene(a.recipe, a.seed, rig, a.views)
        q = quality(
            scene,
            rig,
            [int(x) for x in a.ir_spp.split(",")],
            [int(x) for x in a.rgb_spp.split(",")],
            a.ref_spp,
            a.threads,
            a.seed,
        )
        epe = _mean_by(q["ir"], ["spp"], "epe_px")
        valid = _mean_by(q["ir"], ["spp"], "valid")
        t_ir = _mean_by(q["ir"], ["spp"], "ir_pair_s")
        mse = _mean_by(q["color"], ["spp", "denoise"], "mse")
        t_c = _mean_by(q["color"], ["spp", "denoise"], "color_s")
        q["summary"] = {
            "ir": {
                str(k[0]): {
                    "epe_px": round(epe[k], 4),
                    "valid": round(valid[k], 4),
                    "ir_pair_s": round(t_ir[k], 3),
                }
                for k in epe
            },
            "color": {
                f"{k[0]} {k[1]}": {"mse": round(mse[k], 2), "color_s": round(t_c[k], 3)}
                for k in mse
            },
        }
        res["quality"] = q
        print(
            table(
                f"IR pair: SGBM EPE on diffuse pixels, {a.size}, mean of {a.views} views",
                ["spp", "EPE px", "valid", "ir pair s"],
                [[k[0], epe[k], valid[k], t_ir[k]] for k in epe],
            )
        )
        print(
            table(
                f"colour: MSE against {a.ref_spp} spp (8-bit sRGB units^2), {a.size}",
                ["spp", "denoise", "MSE", "colour s"],
                [[k[0], k[1], mse[k], t_c[k]] for k in mse],
            )
        )

    res["bench_wall_s"] = round(time.perf_counter() - t_start, 1)
    out = Path(a.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmpf = out.with_suffix(".json.tmp")
    tmpf.write_text(json.dumps(res, indent=1, default=float) + "\n")
    os.replace(tmpf, out)
    print(f"\nwrote {out} ({res['bench_wall_s']} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
