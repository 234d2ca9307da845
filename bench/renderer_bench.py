"""Renderer backend comparison: Mitsuba against Blender Cycles on the same scenes and views.

    .venv/bin/python bench/renderer_bench.py [--recipes kitchen] [--scenes 1] [--views 1]
        [--sizes 640x360,1280x720] [--spp 16] [--ladder "2,4,8,16;4,16"] [--ref-spp "32;32"]
        [--ladder-passes "ir,color;ir"] [--target-spp "8;4"] [--repeat 1] [--quick]

Composes scenes (compose + MuJoCo settle, not timed) once at the first size; every size renders
the same views (the rig rescaled). First an untimed warm-up (every pass at 160x90, 1 spp) takes
the one-off start-up costs out of the timings. Dr.Jit still compiles a kernel (about 2 s) the
first time it meets a new image size and spp (measured; then cached on disk across runs, so a
rerun or a long dataset job does not pay it): every timing records its ``jit`` seconds, and the
reported seconds exclude them. Then per size and view, the backends interleaved step by step so
that a change of load on this shared machine hits both:

1. ``gt`` of both backends (timed; its arrays give the agreement and the EPE ground truth);
2. quality ladders for the linear IR pair (``render_ir_linear``, the pass SGBM sees; clipped to
   the sensor's full scale, see ``mse``) and the colour image (uint8 sRGB / 255, at the exposure
   Mitsuba's reference picks, ``last_color_exposure``): a reference at ``--ref-spp``, then
   each rung of ``--ladder``, each with its own sample seed. MSE(N) against the backend's own
   reference is corrected for the reference's noise (unbiased renderers, independent seeds:
   E[MSE] = v/N + v/R, so v/N = MSE * R / (N + R)). The target is Mitsuba's MSE at
   ``--target-spp``; each backend's spp for it is interpolated in log-log along its ladder
   (extrapolated from the end segment when outside, marked *) and its seconds at that spp from
   a least-squares ``a + b * spp`` fit of the rung and reference times. SGBM diffuse EPE
   (``diffuse_epe``) at every rung and of the reference;
3. seconds per view at equal spp (``--spp`` for colour and IR): ``gt``, ``color``, ``ir`` (the
   pair) and their total, wall and CPU (all threads) seconds. A ladder rung at ``--spp`` is that
   very render and is reused; passes without one are rendered (best of ``--repeat``);
4. agreement of the two backends' ground truth: depth (valid in both, |dz| < 1 mm), instance
   and class masks; and the SGBM diffuse EPE of each backend's ``ir`` pass at ``--spp``.

Same lighting on both backends (``settings.seed`` set), ``--threads`` render threads, no IR
sensor noise. The defaults (1 kitchen view; IR and colour ladders at 640x360, IR only at
1280x720) take about 9 minutes on 2 cores; ``--quick`` is a smoke run at 160x90 (under a
minute). Writes bench/results/renderer.json (after each size, too) and renderer.md (the printed
tables).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

BACKENDS = ("mitsuba", "blender")
PASSES = ("gt", "color", "ir")


# -- timing ----------------------------------------------------------------------------------
def _jit_seconds() -> float:
    """Dr.Jit kernel compile seconds since the last call (0 when Dr.Jit is not loaded)."""
    if "drjit" not in sys.modules:
        return 0.0
    import drjit as dr

    return sum(k.get("backend_time", 0.0) for k in dr.kernel_history()) / 1000.0


def timed(fn) -> tuple[object, dict]:
    """Run ``fn()``; returns (its result, {"wall", "cpu", "jit"} seconds). ``cpu`` counts all
    threads of this process (both backends render in it); ``jit`` is Mitsuba's kernel compile."""
    _jit_seconds()
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, {
        "wall": time.perf_counter() - w,
        "cpu": time.process_time() - c,
        "jit": _jit_seconds(),
    }


# -- metrics ---------------------------------------------------------------------------------
def mse(
    a: dict[str, np.ndarray], b: dict[str, np.ndarray], scale: float = 1.0, clip: bool = False
) -> float:
    """Mean squared error over all keys of ``a`` (same shapes in ``b``), after dividing both by
    ``scale`` (255 for uint8 images, so every MSE is in units of full scale squared).

    ``clip``: clip both to [0, 1] first, as the 8-bit sensor does. Why: unclipped, the MSE of the
    linear IR images is dominated by a few fireflies (measured: the top 10 pixels carry 20 to 97 %
    of it at 160x90) and does not fall as 1/spp; clipped, it measures what SGBM sees."""
    f = (
        (lambda x: np.clip(x.astype(np.float64) / scale, 0.0, 1.0))
        if clip
        else (lambda x: x.astype(np.float64) / scale)
    )
    return sum(float(np.sum((f(a[k]) - f(b[k])) ** 2)) for k in a) / sum(a[k].size for k in a)


def diffuse_mask(gt: dict[str, np.ndarray]) -> np.ndarray:
    """(H, W) bool: diffuse objects (cls 3) and the room/furniture (instance 0 with a surface)."""
    return (gt["cls"] == 3) | ((gt["instance"] == 0) & (gt["depth"] > 0))


def diffuse_epe(ir_l: np.ndarray, ir_r: np.ndarray, gt: dict[str, np.ndarray], rig) -> dict:
    """SGBM on a uint8 (H, W) IR pair -> {"epe" px, "valid" fraction, "pixels"} over the diffuse
    pixels outside the blank left band (minDisparity + numDisparities columns); EPE over those
    with a raw disparity, against fx*b/depth of ``gt``'s depth."""
    from hiss_gen.sensor import raw_depth, sgbm_params

    raw_disp, _ = raw_depth(ir_l, ir_r, rig)
    depth = gt["depth"]
    gt_disp = np.where(depth > 0, rig.fxb / np.maximum(depth, 1e-12), 0.0)
    m = diffuse_mask(gt)
    m[:, : sgbm_params(rig)["band"]] = False
    ok = m & (raw_disp > 0)
    epe = float(np.abs(raw_disp[ok] - gt_disp[ok]).mean()) if ok.any() else float("nan")
    return {"epe": epe, "valid": float(ok.sum() / max(m.sum(), 1)), "pixels": int(m.sum())}


def gt_agreement(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> dict:
    """Agreement of two backends' ``gt`` passes (fractions): depth within 1 mm where both have a
    surface, surface in exactly one, instance and class equal over all pixels and over object
    pixels (instance > 0 in either), plus the median |dz| (m) where both have a surface."""
    both = (a["depth"] > 0) & (b["depth"] > 0)
    dz = np.abs(a["depth"].astype(np.float64) - b["depth"])[both]
    obj = (a["instance"] > 0) | (b["instance"] > 0)
    same_inst = a["instance"] == b["instance"]
    return {
        "depth_within_1mm": float((dz < 1e-3).mean()) if dz.size else float("nan"),
        "depth_median_abs_m": float(np.median(dz)) if dz.size else float("nan"),
        "surface_in_one_only": float(((a["depth"] > 0) != (b["depth"] > 0)).mean()),
        "instance_equal": float(same_inst.mean()),
        "instance_equal_objects": float(same_inst[obj].mean()) if obj.any() else float("nan"),
        "cls_equal": float((a["cls"] == b["cls"]).mean()),
    }


def spp_at_mse(spps: list[int], mses: list[float], target: float) -> tuple[float, bool]:
    """spp at which MSE(spp) reaches ``target``: piecewise-linear in log-log along the ladder
    (``spps`` increasing), extrapolated from the nearest end segment. Returns (spp, extrapolated)."""
    ls, lm = np.log(np.asarray(spps, float)), np.log(np.maximum(np.asarray(mses, float), 1e-30))
    lt = np.log(max(target, 1e-30))
    if len(ls) == 1:  # assume MSE ~ 1/spp
        return float(np.exp(ls[0] + lm[0] - lt)), True
    for i in range(len(ls) - 1):
        lo, hi = sorted((lm[i], lm[i + 1]))
        if lo <= lt <= hi and lm[i] != lm[i + 1]:
            return float(np.exp(np.interp(lt, [lm[i + 1], lm[i]], [ls[i + 1], ls[i]]))), False
    i = 0 if lt > lm[0] else len(ls) - 2  # above the first rung's MSE: fewer spp than the ladder
    slope = (lm[i + 1] - lm[i]) / (ls[i + 1] - ls[i])
    if slope >= 0:  # noise not falling (bias-dominated): no spp reaches it
        return float("inf"), True
    j = 0 if i == 0 else len(ls) - 1
    return float(np.exp(ls[j] + (lt - lm[j]) / slope)), True


def seconds_at_spp(spps: list[int], secs: list[float], spp: float) -> float:
    """Seconds at ``spp`` from a least-squares fit secs = a + b * spp (fixed + per-sample cost)."""
    if not np.isfinite(spp):
        return float("inf")
    if len(set(spps)) < 2:
        return float(secs[0] * spp / spps[0])
    b, a = np.polyfit(np.asarray(spps, float), np.asarray(secs, float), 1)
    return float(max(a, 0.0) + max(b, 0.0) * spp)


# -- rendering -------------------------------------------------------------------------------
def render_ladder_image(r, kind: str, scene, view, settings, spp: int, seed: int, lighting):
    """One ladder image at ``spp``: kind "ir" -> {"ir_l", "ir_r"} (H, W) float32 linear
    (1 = full scale); "color" -> {"color"} (Hc, Wc, 3) uint8. ``seed`` seeds the sample rng."""
    rng = np.random.default_rng(seed)
    if kind == "ir":
        st = settings.model_copy(update={"spp_ir": spp})
        return r.render_ir_linear(scene, view, st, rng, lighting)
    st = settings.model_copy(update={"spp_rgb": spp})
    return r.render(scene, view, ["color"], st, rng, lighting=lighting)


def ir_uint8(lin: dict[str, np.ndarray], settings) -> dict[str, np.ndarray]:
    """Linear IR pair -> the uint8 sensor pair exactly as ``render(["ir"])`` makes it."""
    from hiss_gen.render.post import ir_sensor

    return ir_sensor(lin, settings, np.random.default_rng(0))


def ladder(
    renderers: dict,
    kind: str,
    scene,
    view,
    settings,
    rungs: list[int],
    ref_spp: int,
    lighting,
    gts: dict,
    rig,
    seed: int,
) -> dict:
    """Reference then rungs for ``kind`` ("ir" or "color"), the backends interleaved per image.
    Returns {backend: {"ref": {spp, wall, cpu, jit, mean}, "rungs": [{spp, wall, cpu, jit, mse_raw,
    mse, [epe, valid]}]}}; mse is corrected for the reference's noise (module doc)."""
    out: dict = {name: {"rungs": []} for name in renderers}
    scale, clip = (255.0, False) if kind == "color" else (1.0, True)
    refs = {}
    for name, r in renderers.items():
        refs[name], t = timed(
            partial(render_ladder_image, r, kind, scene, view, settings, ref_spp, seed, lighting)
        )
        if kind == "color" and settings.color_exposure is None:
            # auto exposure of a noisy image is biased (the log-average luminance falls with
            # noise; measured +0.12 of full scale at 2 spp), which would swamp the noise in the
            # MSE: Mitsuba's reference exposure is fixed for every other colour image
            settings = settings.model_copy(update={"color_exposure": r.last_color_exposure})
            out["color_exposure"] = r.last_color_exposure
        out[name]["ref"] = {
            "spp": ref_spp,
            **t,
            "mean": float(np.mean([v.mean() for v in refs[name].values()])) / scale,
        }
    for i, spp in enumerate(rungs):
        for name, r in renderers.items():
            img, t = timed(
                partial(
                    render_ladder_image, r, kind, scene, view, settings, spp, seed + 1 + i, lighting
                )
            )
            raw = mse(img, refs[name], scale, clip)
            row = {
                "spp": spp,
                **t,
                "mse_raw": raw,
                "mse": raw * ref_spp / (spp + ref_spp),
                "mean_diff": float(np.mean([img[k].mean() - refs[name][k].mean() for k in img]))
                / scale,
            }
            if clip:
                row["mse_raw_unclipped"] = mse(img, refs[name], scale)
            if kind == "ir":
                u8 = ir_uint8(img, settings)
                row.update(diffuse_epe(u8["ir_l"], u8["ir_r"], gts[name], rig))
            out[name]["rungs"].append(row)
    if kind == "ir":  # EPE of the references too: the converged-image limit
        for name in renderers:
            u8 = ir_uint8(refs[name], settings)
            out[name]["ref"].update(diffuse_epe(u8["ir_l"], u8["ir_r"], gts[name], rig))
    # how far apart the two converged images are (the backends should agree up to noise)
    names = list(renderers)
    if len(names) == 2:
        a, b = refs[names[0]], refs[names[1]]
        out["cross_ref_mse"] = mse(a, b, scale, clip)
    return out


def noise_per_sample(rungs: list[dict]) -> float:
    """Per-sample variance v (full scale squared) of a ladder, from MSE(N) = v / N: the geometric
    mean of MSE * N over the rungs. Why: one rung's MSE is itself noisy (rare bright paths; the
    clipped IR MSE of a single image can stay flat from one rung to the next), a fit over all
    rungs is not."""
    return float(np.exp(np.mean([np.log(max(r["mse"] * r["spp"], 1e-30)) for r in rungs])))


def equal_quality(lad: dict, target_spp: int, settings_spp: int) -> dict:
    """From a ``ladder`` result: the target MSE (Mitsuba's at ``target_spp``, or its rung nearest
    to it) and, per backend, the spp reaching it and the seconds at that spp. ``fit``: the same
    from :func:`noise_per_sample` (spp ratio Blender / Mitsuba = v_B / v_M at any target)."""
    m = lad["mitsuba"]["rungs"]
    tgt_row = min(m, key=lambda row: abs(np.log(row["spp"] / target_spp)))
    res = {"target_spp": tgt_row["spp"], "target_mse": tgt_row["mse"]}
    for name in BACKENDS:
        if name not in lad:
            continue
        rows = lad[name]["rungs"] + [lad[name]["ref"]]  # the reference's time helps the fit
        spps = [row["spp"] for row in lad[name]["rungs"]]
        spp, extra = spp_at_mse(spps, [row["mse"] for row in lad[name]["rungs"]], tgt_row["mse"])
        # kernel compilation is a once-per-(size, spp) cost, not a per-view one: left out of the fit
        x, wall = [row["spp"] for row in rows], [row["wall"] - row["jit"] for row in rows]
        res[name] = {
            "spp": spp,
            "extrapolated": extra,
            "seconds": seconds_at_spp(x, wall, spp),
            "cpu_seconds": seconds_at_spp(x, [row["cpu"] - row["jit"] for row in rows], spp),
            "seconds_at_equal_spp": seconds_at_spp(x, wall, settings_spp),
        }
        res[name]["v"] = noise_per_sample(lad[name]["rungs"])
        res[name]["time_fit"] = (x, wall, [row["cpu"] - row["jit"] for row in rows])
    if "blender" in res and "mitsuba" in res:
        res["ratio_m_over_b"] = res["mitsuba"]["seconds"] / res["blender"]["seconds"]
        res["cpu_ratio_m_over_b"] = res["mitsuba"]["cpu_seconds"] / res["blender"]["cpu_seconds"]
        fit = {"target_mse": res["mitsuba"]["v"] / tgt_row["spp"]}
        for name in BACKENDS:
            x, wall, cpu = res[name].pop("time_fit")
            spp = res[name]["v"] / fit["target_mse"]
            fit[name] = {
                "spp": spp,
                "seconds": seconds_at_spp(x, wall, spp),
                "cpu_seconds": seconds_at_spp(x, cpu, spp),
            }
        fit["ratio_m_over_b"] = fit["mitsuba"]["seconds"] / fit["blender"]["seconds"]
        fit["cpu_ratio_m_over_b"] = fit["mitsuba"]["cpu_seconds"] / fit["blender"]["cpu_seconds"]
        res["fit"] = fit
    return res


def warm_up(renderers: dict, scene, settings) -> None:
    """Untimed: every backend renders every pass (and the linear IR pair) of ``scene``'s first
    view once at 160x90 and 1 spp, so that one-off costs (Dr.Jit kernel compilation, Blender's
    first-render start-up) stay out of the timings. ``jit`` in the timings shows what is left."""
    from hiss_gen.sensor import get_rig

    small = scene.model_copy(update={"rig": get_rig("d415", resolution=(160, 90))})
    st = settings.model_copy(update={"spp_rgb": 1, "spp_ir": 1, "seed": 0})
    for r in renderers.values():
        r.render(small, small.views[0], list(PASSES), st, np.random.default_rng(0))
        r.render_ir_linear(
            small, small.views[0], st, np.random.default_rng(1)
        )  # lighting from st.seed


def equal_spp(
    renderers: dict,
    scene,
    view,
    st,
    lighting,
    gts: dict,
    gt_times: dict,
    ladders: dict,
    rig,
    seed: int,
    repeat: int,
) -> tuple[dict, dict]:
    """Seconds per view of each pass at the settings' spp -> ({backend: {pass: {wall, cpu, jit}}},
    {backend: EPE of the ir pass}). A ladder rung at that spp is the same render (the linear IR
    pair is the ir pass before its 8-bit conversion), so it is reused rather than rendered again
    (unless ``repeat`` > 1, which renders each pass ``repeat`` times and keeps the fastest)."""
    times: dict = {name: {"gt": dict(gt_times[name])} for name in renderers}
    epe: dict = {}
    for p in PASSES:
        spp = {"gt": None, "color": st.spp_rgb, "ir": st.spp_ir}[p]
        for name, r in renderers.items():
            rung = next(
                (x for x in ladders.get(p, {}).get(name, {}).get("rungs", []) if x["spp"] == spp),
                None,
            )
            if p == "ir" and rung is not None:
                epe[name] = {k: rung[k] for k in ("epe", "valid", "pixels")}
            if repeat == 1 and (p == "gt" or rung is not None):
                if rung is not None:
                    times[name][p] = {k: rung[k] for k in ("wall", "cpu", "jit")}
                continue
            for k in range(repeat - (p == "gt")):
                out, t = timed(
                    partial(
                        r.render,
                        scene,
                        view,
                        [p],
                        st,
                        np.random.default_rng(seed + 7 + k),
                        lighting=lighting,
                    )
                )
                if p not in times[name] or t["wall"] < times[name][p]["wall"]:
                    times[name][p] = t
                if p == "ir" and name not in epe:
                    epe[name] = diffuse_epe(out["ir_l"], out["ir_r"], gts[name], rig)
    for name in renderers:
        times[name]["total"] = {
            k: sum(times[name][p][k] for p in PASSES) for k in ("wall", "cpu", "jit")
        }
    return times, epe


def bench_view(
    renderers: dict,
    scene,
    view,
    rig,
    settings,
    rungs: list[int],
    ref_spp: int,
    kinds: list[str],
    target_spp: int,
    seed: int,
    repeat: int = 1,
) -> dict:
    """Everything measured on one view at one size (see the module doc, steps 1-4)."""
    st = settings.model_copy(update={"seed": seed})
    row: dict = {"view": view.index, "gt_time": {}}
    from hiss_gen.render.lighting import frame_lighting

    gts = {}
    lighting = frame_lighting(
        scene, view, st, np.random.default_rng(seed)
    )  # one lighting for both backends
    for name, r in renderers.items():
        gts[name], row["gt_time"][name] = timed(
            partial(r.render, scene, view, ["gt"], st, np.random.default_rng(seed), lighting)
        )
    row["agreement"] = gt_agreement(gts["mitsuba"], gts["blender"]) if len(gts) == 2 else {}
    row["ladders"], row["equal_quality"] = {}, {}
    for kind in kinds:
        t0 = time.perf_counter()
        lad = ladder(
            renderers, kind, scene, view, st, rungs, ref_spp, lighting, gts, rig, seed + 100
        )
        row["ladders"][kind] = lad
        row["equal_quality"][kind] = equal_quality(
            lad, target_spp, st.spp_ir if kind == "ir" else st.spp_rgb
        )
        print(
            f"  {kind} ladder {rungs} + ref {ref_spp}: {time.perf_counter() - t0:.0f} s", flush=True
        )
    row["equal_spp"], row["epe_ir_pass"] = equal_spp(
        renderers, scene, view, st, lighting, gts, row["gt_time"], row["ladders"], rig, seed, repeat
    )
    return row


# -- summary ---------------------------------------------------------------------------------
def _mean(xs) -> float:
    """Mean of the finite values of ``xs`` (nan when there are none)."""
    xs = [x for x in xs if x is not None and np.isfinite(x)]
    return float(np.mean(xs)) if xs else float("nan")


def _rung_means(views: list[dict], kind: str, n_rungs: int) -> list[dict]:
    """Per rung (then the reference, ``mse`` None) the mean over views of MSE, seconds (wall and
    CPU, without kernel compilation), EPE."""
    out = []
    for key in [*range(n_rungs), "ref"]:
        row: dict = {}
        for name in BACKENDS:
            rows = [v["ladders"][kind][name]["ref" if key == "ref" else "rungs"] for v in views]
            rows = rows if key == "ref" else [r[key] for r in rows]
            row["spp"] = rows[0]["spp"]
            row[name] = {f: _mean(r.get(f) for r in rows) for f in ("mse", "epe", "valid", "jit")}
            row[name].update({u: _mean(r[u] - r["jit"] for r in rows) for u in ("wall", "cpu")})
        out.append(row)
    return out


def summarise(views: list[dict], kinds: list[str], n_rungs: int) -> dict:
    """Mean over the views of one size of the headline numbers (seconds, ratios Mitsuba / Blender)."""
    s: dict = {
        "equal_spp": {},
        "equal_quality": {},
        "rungs": {},
        "agreement": {},
        "epe_ir_pass": {},
    }
    es, q = s["equal_spp"], s["equal_quality"]
    for name in BACKENDS:  # without Mitsuba's kernel compilation (module doc)
        for unit in ("wall", "cpu"):
            es[f"{name}_{unit}"] = {
                p: _mean(
                    v["equal_spp"][name][p][unit] - v["equal_spp"][name][p]["jit"] for v in views
                )
                for p in (*PASSES, "total")
            }
        es[f"{name}_jit"] = {
            p: _mean(v["equal_spp"][name][p]["jit"] for v in views) for p in (*PASSES, "total")
        }
        s["epe_ir_pass"][name] = _mean(v["epe_ir_pass"][name]["epe"] for v in views)
    for unit in ("wall", "cpu"):
        es[f"ratio_{unit}"] = {
            p: es[f"mitsuba_{unit}"][p] / es[f"blender_{unit}"][p] for p in (*PASSES, "total")
        }
    for kind in kinds:
        eq = [v["equal_quality"][kind] for v in views]
        q[kind] = {
            "target_mse": _mean(e["target_mse"] for e in eq),
            "target_spp": eq[0]["target_spp"],
            **{
                name: {
                    "spp": _mean(e[name]["spp"] for e in eq),
                    "wall": _mean(e[name]["seconds"] for e in eq),
                    "cpu": _mean(e[name]["cpu_seconds"] for e in eq),
                    "extrapolated": any(e[name]["extrapolated"] for e in eq),
                }
                for name in BACKENDS
            },
            "ratio_wall": _mean(e["ratio_m_over_b"] for e in eq),
            "ratio_cpu": _mean(e["cpu_ratio_m_over_b"] for e in eq),
            "fit": {
                **{
                    name: {
                        u: _mean(e["fit"][name][k] for e in eq)
                        for u, k in (("spp", "spp"), ("wall", "seconds"), ("cpu", "cpu_seconds"))
                    }
                    for name in BACKENDS
                },
                "v": {name: _mean(e[name]["v"] for e in eq) for name in BACKENDS},
                "ratio_wall": _mean(e["fit"]["ratio_m_over_b"] for e in eq),
                "ratio_cpu": _mean(e["fit"]["cpu_ratio_m_over_b"] for e in eq),
            },
            "cross_ref_mse": _mean(v["ladders"][kind]["cross_ref_mse"] for v in views),
            "ref_mean": {
                name: _mean(v["ladders"][kind][name]["ref"]["mean"] for v in views)
                for name in BACKENDS
            },
        }
        s["rungs"][kind] = _rung_means(views, kind, n_rungs)
    if {"ir", "color"} <= set(kinds):  # a whole view at equal quality: gt as timed + colour and IR

        def view_total(get):
            tot = {
                f"{n}_{u}": es[f"{n}_{u}"]["gt"] + get("ir")[n][u] + get("color")[n][u]
                for n in BACKENDS
                for u in ("wall", "cpu")
            }
            return {
                **tot,
                **{
                    f"ratio_{u}": tot[f"mitsuba_{u}"] / tot[f"blender_{u}"] for u in ("wall", "cpu")
                },
            }

        q["total"] = {**view_total(lambda k: q[k]), "fit": view_total(lambda k: q[k]["fit"])}
    for k in views[0]["agreement"]:
        s["agreement"][k] = _mean(v["agreement"][k] for v in views)
    return s


def _md(header: list[str], rows: list[list]) -> list[str]:
    """A markdown table as lines."""
    return [
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
        *("| " + " | ".join(str(c) for c in r) + " |" for r in rows),
    ]


def _size_tables(size: str, s: dict, c: dict, gt_samples: int) -> list[str]:
    """Markdown lines of one size: equal spp, equal quality, per rung, agreement."""
    es, q = s["equal_spp"], s["equal_quality"]
    L = [
        f"### {size}: seconds per view at equal spp ({c['spp']} colour and IR; gt: {gt_samples} light samples)",
        "",
    ]
    L += _md(
        [
            "pass",
            "Mitsuba s",
            "Blender s",
            "**Mitsuba / Blender**",
            "Mitsuba CPU s",
            "Blender CPU s",
            "CPU ratio",
            "Mitsuba JIT s (excluded)",
        ],
        [
            [
                p,
                f"{es['mitsuba_wall'][p]:.2f}",
                f"{es['blender_wall'][p]:.2f}",
                f"**{es['ratio_wall'][p]:.2f}**",
                f"{es['mitsuba_cpu'][p]:.2f}",
                f"{es['blender_cpu'][p]:.2f}",
                f"{es['ratio_cpu'][p]:.2f}",
                f"{es['mitsuba_jit'][p]:.2f}",
            ]
            for p in (*PASSES, "total")
        ],
    )
    L += [
        "",
        (
            f"### {size}: equal quality (MSE against own {c['ref_spp']}-spp reference, its noise removed; "
            f"target: Mitsuba's MSE at {q[c['kinds'][0]]['target_spp']} spp)"
        ),
        "",
    ]

    def spp(kind, name):
        return f"{q[kind][name]['spp']:.1f}" + ("*" if q[kind][name]["extrapolated"] else "")

    rows = [
        [
            kind,
            f"{q[kind]['target_mse']:.3g}",
            spp(kind, "mitsuba"),
            spp(kind, "blender"),
            f"{q[kind]['mitsuba']['wall']:.2f}",
            f"{q[kind]['blender']['wall']:.2f}",
            f"**{q[kind]['ratio_wall']:.2f}**",
            f"{q[kind]['ratio_cpu']:.2f}",
            f"{q[kind]['fit']['blender']['spp'] / q[kind]['fit']['mitsuba']['spp']:.2f}",
            f"{q[kind]['fit']['ratio_wall']:.2f}",
            f"{q[kind]['ref_mean']['mitsuba']:.4f} / {q[kind]['ref_mean']['blender']:.4f}",
            f"{q[kind]['cross_ref_mse']:.3g}",
        ]
        for kind in c["kinds"]
    ]
    if "total" in q:
        t = q["total"]
        rows.append(
            [
                "gt + color + ir",
                "",
                "",
                "",
                f"{t['mitsuba_wall']:.2f}",
                f"{t['blender_wall']:.2f}",
                f"**{t['ratio_wall']:.2f}**",
                f"{t['ratio_cpu']:.2f}",
                "",
                f"{t['fit']['ratio_wall']:.2f}",
                "",
                "",
            ]
        )
    L += _md(
        [
            "image",
            "target MSE",
            "Mitsuba spp",
            "Blender spp",
            "Mitsuba s",
            "Blender s",
            "**Mitsuba / Blender**",
            "CPU ratio",
            "spp B / M (1/N fit)",
            "Mitsuba / Blender (1/N fit)",
            "ref mean M / B",
            "MSE between refs",
        ],
        rows,
    )
    L += [
        "",
        (
            "(* extrapolated beyond the ladder. IR MSE on the linear pair clipped to full scale, colour on "
            "uint8 / 255 at one fixed exposure. 1/N fit: each backend's per-sample variance v from all rungs "
            "(MSE = v / N), so spp B / M = v_B / v_M; robust to one noisy rung)"
        ),
        "",
        f"### {size}: per rung: MSE (reference noise removed), seconds, SGBM diffuse EPE px (valid fraction)",
        "",
    ]
    rows = []
    for kind in c["kinds"]:
        for r in s["rungs"][kind]:
            m, b = r["mitsuba"], r["blender"]
            ref = r is s["rungs"][kind][-1]
            epe = (
                (lambda x: f"{x['epe']:.3f} ({x['valid']:.0%})") if kind == "ir" else (lambda x: "")
            )
            rows.append(
                [
                    kind,
                    f"{r['spp']}" + (" (ref)" if ref else ""),
                    "" if ref else f"{m['mse']:.3g}",
                    "" if ref else f"{b['mse']:.3g}",
                    f"{m['wall']:.2f}",
                    f"{b['wall']:.2f}",
                    epe(m),
                    epe(b),
                ]
            )
    L += _md(
        [
            "image",
            "spp",
            "Mitsuba MSE",
            "Blender MSE",
            "Mitsuba s",
            "Blender s",
            "Mitsuba EPE",
            "Blender EPE",
        ],
        rows,
    )
    a = s["agreement"]
    L += [
        "",
        f"### {size}: ground-truth agreement, and SGBM diffuse EPE of the ir pass ({c['spp']} spp, no sensor noise)",
        "",
    ]
    L += _md(
        [
            "depth within 1 mm",
            "median abs dz mm",
            "surface in one only",
            "instance equal",
            "instance equal (objects)",
            "class equal",
            "EPE Mitsuba px",
            "EPE Blender px",
        ],
        [
            [
                f"{a['depth_within_1mm']:.2%}",
                f"{a['depth_median_abs_m'] * 1e3:.3f}",
                f"{a['surface_in_one_only']:.2%}",
                f"{a['instance_equal']:.2%}",
                f"{a['instance_equal_objects']:.2%}",
                f"{a['cls_equal']:.2%}",
                f"{s['epe_ir_pass']['mitsuba']:.3f}",
                f"{s['epe_ir_pass']['blender']:.3f}",
            ]
        ],
    )
    return [*L, ""]


def tables(result: dict) -> str:
    """The markdown report of ``result``: a header line, then the tables of each size."""
    v, m = result["versions"], result["machine"]
    head = (
        f"Mitsuba {v['mitsuba']['version']} ({v['mitsuba']['variant']}) vs Blender {v['blender']['version']} "
        f"({v['blender']['variant']}); {m['cpus']} CPUs, {result['settings']['threads']} render threads, load average "
        f"{m['loadavg_before'][0]:.2f} before / {m['loadavg_after'][0]:.2f} after; {result['n_views']} view(s) of "
        f"{', '.join(result['config']['recipes'])}; bench wall {result['wall_s']:.0f} s"
    )
    L = [head, ""]
    for size, s in result["summary"].items():
        L += _size_tables(size, s, result["sizes"][size], result["settings"]["gt_light_samples"])
    return "\n".join(L)


def resummarise(src: Path, json_out: Path, md_out: Path) -> int:
    """Recompute equal quality, summaries and tables of a saved run (no rendering); write both."""
    result = json.loads(src.read_text())
    for size, c in result["sizes"].items():
        for v in c["views"]:
            v["equal_quality"] = {
                kind: equal_quality(v["ladders"][kind], c["target_spp"], c["spp"])
                for kind in c["kinds"]
            }
        result["summary"][size] = summarise(c["views"], c["kinds"], len(c["ladder"]))
    md = tables(result)
    json_out.write_text(json.dumps(result, indent=1))
    md_out.write_text(md + "\n")
    print(md)
    return 0


def _per_size(spec: str, n: int, cast=str) -> list:
    """'a;b' -> [a, b, b, ...] of length ``n`` (the last entry repeats for later sizes)."""
    parts = [cast(p) for p in spec.split(";") if p.strip()]
    return (parts + [parts[-1]] * n)[:n]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--recipes", default="kitchen")
    ap.add_argument("--scenes", type=int, default=1, help="scenes (cycling through --recipes)")
    ap.add_argument("--views", type=int, default=1, help="views per scene")
    ap.add_argument("--sizes", default="640x360,1280x720")
    ap.add_argument("--spp", type=int, default=16, help="colour and IR spp of the equal-spp timing")
    ap.add_argument(
        "--ladder", default="2,4,8,16;4,16", help="spp rungs per size, ';' between sizes"
    )
    ap.add_argument("--ref-spp", default="32;32", help="reference spp per size, ';' between sizes")
    ap.add_argument(
        "--ladder-passes",
        default="ir,color;ir",
        help="images with a quality ladder (ir, color), ';' between sizes",
    )
    ap.add_argument(
        "--target-spp",
        default="8;4",
        help="target MSE = Mitsuba's at this rung (the nearest), ';' between sizes; mid-ladder, so "
        "Blender's spp is interpolated rather than extrapolated",
    )
    ap.add_argument(
        "--repeat", type=int, default=1, help="equal-spp timings: best of this many renders"
    )
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--quick", action="store_true", help="smoke run: 160x90, ladder 2,8, reference 32"
    )
    ap.add_argument(
        "--from-json",
        metavar="PATH",
        help="render nothing: recompute the summary and tables from a saved run's per-view measurements",
    )
    ap.add_argument("--json", default=str(HERE / "results" / "renderer.json"))
    ap.add_argument("--md", default=str(HERE / "results" / "renderer.md"))
    a = ap.parse_args(argv)
    if a.from_json:
        return resummarise(Path(a.from_json), Path(a.json), Path(a.md))
    if a.quick:
        a.sizes, a.ladder, a.ref_spp, a.ladder_passes, a.spp, a.target_spp = (
            "160x90",
            "2,8",
            "32",
            "ir,color",
            8,
            "8",
        )

    from hiss_gen.render import RenderSettings, get_renderer
    from hiss_gen.run.scene_job import make_scene
    from hiss_gen.sensor import get_rig, parse_resolution

    t_start = time.perf_counter()
    load_before = os.getloadavg()
    sizes = a.sizes.split(",")
    ladders = _per_size(a.ladder, len(sizes), lambda s: [int(x) for x in s.split(",")])
    refs = _per_size(a.ref_spp, len(sizes), int)
    kinds = _per_size(a.ladder_passes, len(sizes), lambda s: s.split(","))
    targets = _per_size(a.target_spp, len(sizes), int)
    renderers = {name: get_renderer(name) for name in BACKENDS}
    from hiss_gen.render.mitsuba import load_mitsuba

    load_mitsuba()  # imports Dr.Jit (and picks the variant) before the first timed call
    import drjit as dr

    dr.set_flag(dr.JitFlag.KernelHistory, True)  # to report Mitsuba's compile time
    settings = RenderSettings(spp_rgb=a.spp, spp_ir=a.spp, threads=a.threads, ir_noise=False)
    rig0 = get_rig("d415", resolution=parse_resolution(sizes[0]))
    recipes = a.recipes.split(",")
    scenes = [
        make_scene(recipes[i % len(recipes)], a.seed + i, rig0, a.views)[0] for i in range(a.scenes)
    ]
    print(f"composed {len(scenes)} scene(s) in {time.perf_counter() - t_start:.1f} s", flush=True)
    warm_up(renderers, scenes[0], settings)
    print(f"warmed up at {time.perf_counter() - t_start:.1f} s", flush=True)

    result: dict = {
        "config": {**vars(a), "recipes": recipes},
        "settings": settings.model_dump(mode="json"),
        "sizes": {},
        "summary": {},
    }
    for si, size in enumerate(sizes):
        rig = get_rig("d415", resolution=parse_resolution(size))
        views = []
        for sc_i, scene0 in enumerate(scenes):
            scene = scene0.model_copy(update={"rig": rig})  # same views, this resolution
            for view in scene.views:
                t0 = time.perf_counter()
                row = bench_view(
                    renderers,
                    scene,
                    view,
                    rig,
                    settings,
                    ladders[si],
                    refs[si],
                    kinds[si],
                    targets[si],
                    seed=1000 * (a.seed + sc_i) + view.index,
                    repeat=a.repeat,
                )
                row.update(scene=sc_i, recipe=scene.recipe, objects=len(scene.objects))
                views.append(row)
                e = row["equal_spp"]
                print(
                    f"{size} scene {sc_i} ({scene.recipe}) view {view.index}: {time.perf_counter() - t0:.0f} s; "
                    f"equal spp total M {e['mitsuba']['total']['wall'] - e['mitsuba']['total']['jit']:.2f} s / "
                    f"B {e['blender']['total']['wall']:.2f} s"
                    + "".join(
                        f"; {k} eq. quality M/B {q['ratio_m_over_b']:.2f}"
                        for k, q in row["equal_quality"].items()
                    ),
                    flush=True,
                )
        result["sizes"][size] = {
            "ladder": ladders[si],
            "ref_spp": refs[si],
            "kinds": kinds[si],
            "spp": a.spp,
            "target_spp": targets[si],
            "views": views,
        }
        result["summary"][size] = summarise(views, kinds[si], len(ladders[si]))
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(
            json.dumps(result, indent=1)
        )  # partial: a long run keeps what it has
    result["n_views"] = len(scenes) * a.views
    result["versions"] = {
        name: {"version": r.version, "variant": r.variant} for name, r in renderers.items()
    }
    result["machine"] = {
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "loadavg_before": load_before,
        "loadavg_after": os.getloadavg(),
    }
    result["wall_s"] = time.perf_counter() - t_start
    md = tables(result)
    for path, text in ((a.json, json.dumps(result, indent=1)), (a.md, md + "\n")):
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text)
    print("\n" + md)
    print(f"wrote {a.json} and {a.md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
