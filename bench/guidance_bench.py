"""Guidance ablation (issue 14 part 5): one or more checkpoints on a generated split, sampled
without guidance, with stereo guidance at several strengths and with raw-disparity guidance at
several strengths, per material class (S / T / D): EPE (px), MAE (m), delta1.05 (%), next to the
raw SGBM row.

    python bench/guidance_bench.py --ckpt direct=runs/direct --ckpt residual=runs/residual \\
        --data data/proof/heldout --split test --select-data data/proof/data --select-split val

Every row samples through ``d3roma.evaluate.evaluate`` (what ``d3roma-eval`` runs: the model's
training scale, DDPM 10 steps, frame ``n`` seeded ``--seed + n``, so the rows of one checkpoint
share their initial noise and differ only by the guidance). ``--select-split`` (of
``--select-data``, default ``--data``) evaluates the same grid on a second split and ranks the
settings there, so the setting picked as best is not chosen on the frames it is reported on.
Score of a setting: the mean over the classes present of the class EPE relative to the raw
sensor's EPE of that class (lower is better; each class weighs the same, whatever its pixel
count). Settings within ``--tie`` (1 %) of the lowest score tie, and the cheapest of them is
picked (no guidance before stereo before raw): a difference inside the noise of a few frames
does not buy the guidance's cost.

Prints one markdown table per split and writes ``--out`` (JSON, atomically): ``report`` and
``select`` (``"report"`` when the same) hold ``raw`` (per-class metrics of the raw sensor) and
``rows`` (per checkpoint and setting: per-class metrics and the score); ``best`` names the
setting picked per checkpoint.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from d3roma.evaluate import RAW_ROW  # noqa: E402
from hiss_gen.errors import ConfigError, HissError  # noqa: E402

CLASSES = ("S", "T", "D")
COLUMNS = (("epe", "EPE px", 2), ("mae", "MAE m", 3), ("d105", "δ1.05 %", 1))


def parse_grid(text: str, option: str) -> list[float]:
    """``"0.3,1,3"`` -> [0.3, 1.0, 3.0]; ConfigError naming the option on a bad or non-positive value."""
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ConfigError(f"{option}: expected comma-separated numbers, got {text!r}") from None
    if any(not v > 0 for v in vals):
        raise ConfigError(f"{option}: strengths must be > 0, got {text!r}")
    return vals


def settings(scales: list[float], alphas: list[float]) -> list[tuple[str, str, dict]]:
    """(name, guidance kind, CLI overrides) of every row: none, stereo s=..., raw alpha=..."""
    rows = [("none", "none", {})]
    rows += [(f"stereo s={s:g}", "stereo", {"scale": s}) for s in scales]
    rows += [(f"raw alpha={a:g}", "raw", {"alpha": a}) for a in alphas]
    return rows


def eval_args(steps: int, seed: int, device: str, overrides: dict) -> argparse.Namespace:
    """The parsed sampling options of ``d3roma-eval`` (its defaults) with ``overrides``."""
    from d3roma.evaluate import build_parser

    ns = build_parser().parse_args(
        [
            "--ckpt",
            "-",
            "--data",
            "-",
            "--steps",
            str(steps),
            "--seed",
            str(seed),
            "--device",
            device,
        ]
    )
    for k, v in overrides.items():
        setattr(ns, k, v)
    return ns


def run_split(
    ckpts: list[str],
    data: str,
    split: str,
    grid,
    *,
    steps: int,
    seed: int,
    device: str,
    max_frames: int,
    on_row=None,
) -> dict:
    """{"raw": {cls: metrics}, "rows": [{"ckpt", "setting", "classes": {cls: metrics},
    "seconds"}], "frames": n} for one split; ``on_row(result_so_far)`` after every row."""
    from d3roma.evaluate import evaluate

    out = {"split": split, "rows": [], "raw": None, "frames": None}
    for ck in ckpts:
        for name, kind, over in grid:
            t0 = time.perf_counter()
            res = evaluate(
                ck,
                data,
                split=split,
                guidance=(kind,),
                args=eval_args(steps, seed, device, over),
                max_frames=max_frames,
                progress=False,
            )
            rows = res["rows"]
            model = next(k for k in rows if k != RAW_ROW)
            if out["raw"] is None:
                out["raw"] = {c: rows[RAW_ROW].get(c) for c in CLASSES + ("obj", "all")}
                out["frames"] = res["frames"]
            out["rows"].append(
                {
                    "ckpt": ck,
                    "setting": name,
                    "guidance": kind,
                    **over,
                    "label": model,
                    "classes": {c: rows[model].get(c) for c in CLASSES + ("obj", "all")},
                    "vs_raw": {
                        c: res["vs_raw"][model].get(c)
                        for c in CLASSES + ("obj", "all")
                        if c in res["vs_raw"][model]
                    },
                    "seconds": time.perf_counter() - t0,
                }
            )
            if on_row is not None:
                on_row(out)
            print(
                f"  {split}: {ck} {name}: "
                + ", ".join(
                    f"{c} EPE {rows[model][c]['epe']:.3f}"
                    for c in CLASSES
                    if rows[model].get(c) and rows[model][c]["epe"] is not None
                ),
                file=sys.stderr,
            )
    for r in out["rows"]:
        r["score"] = score(r["classes"], out["raw"])
    return out


def score(classes: dict, raw: dict) -> float | None:
    """Mean over the classes present of (class EPE / raw EPE of that class); None if none."""
    rel = [
        classes[c]["epe"] / raw[c]["epe"]
        for c in CLASSES
        if classes.get(c) and raw.get(c) and classes[c]["epe"] is not None and raw[c]["epe"]
    ]
    return sum(rel) / len(rel) if rel else None


def verdicts(row: dict) -> dict[str, str]:
    """The issue's questions, decided by the 95 % paired bootstrap interval over frames of the
    difference to the raw sensor (``d3roma-eval``'s ``vs_raw``): per class, the EPE and
    delta1.05 verdicts (better / worse / not decided); ``beats_raw_T``: both better on T;
    ``no_worse_D``: neither worse on D. "not decided" where an interval holds 0."""
    out: dict[str, str] = {}
    for c in CLASSES:
        d = (row.get("vs_raw") or {}).get(c) or {}
        for k in ("epe", "d105"):
            out[f"{c}_{k}"] = (d.get(k) or {}).get("verdict", "-")
    t = (out["T_epe"], out["T_d105"])
    out["beats_raw_T"] = (
        "yes"
        if t == ("better", "better")
        else "no"
        if "worse" in t
        else "-"
        if "-" in t
        else "not decided"
    )
    dd = (out["D_epe"], out["D_d105"])
    out["no_worse_D"] = "-" if "-" in dd else ("no" if "worse" in dd else "yes")
    return out


def _cell(m: dict | None, key: str, nd: int) -> str:
    if not m or m.get(key) is None:
        return "-"
    return f"{m[key]:.{nd}f}"


def table(res: dict, names: dict[str, str]) -> str:
    """Markdown: one row per (checkpoint, setting) and the raw row; S/T/D column groups."""
    head = (
        "| model | guidance | "
        + " | ".join(f"{c} {label}" for c in CLASSES for _, label, _ in COLUMNS)
        + " | score | beats raw on T | no worse on D |"
    )
    lines = [head, "|---" * (2 + len(CLASSES) * len(COLUMNS) + 3) + "|"]
    raw = res["raw"]
    lines.append(
        "| raw SGBM | - | "
        + " | ".join(_cell(raw.get(c), k, nd) for c in CLASSES for k, _, nd in COLUMNS)
        + " | 1 | - | - |"
    )
    for r in res["rows"]:
        sc = "-" if r["score"] is None else f"{r['score']:.3f}"
        v = verdicts(r)
        lines.append(
            f"| {names[r['ckpt']]} | {r['setting']} | "
            + " | ".join(_cell(r["classes"].get(c), k, nd) for c in CLASSES for k, _, nd in COLUMNS)
            + f" | {sc} | {v['beats_raw_T']} | {v['no_worse_D']} |"
        )
    px = {c: (raw.get(c) or {}).get("pixels", 0) for c in CLASSES}
    lines.append("")
    lines.append(
        f"{res['frames']} frames of split {res['split']!r}; pixels per class: "
        + ", ".join(f"{c} {px[c]}" for c in CLASSES)
        + ". Score: mean over classes of EPE / raw EPE (lower is better). Verdicts: the 95 % "
        "paired bootstrap interval over frames of the difference to the raw sensor, EPE and "
        "δ1.05 (beats raw on T: both better; no worse on D: neither worse; not decided where "
        "an interval holds 0)."
    )
    return "\n".join(lines)


def best(res: dict, tie: float = 0.0) -> dict[str, dict]:
    """Per checkpoint, the setting to use: the first row in grid order (none, stereo by
    strength, raw by strength: cheapest first) whose score is within a factor ``1 + tie`` of the
    lowest score. ``tie = 0``: the lowest score."""
    low: dict[str, float] = {}
    for r in res["rows"]:
        if r["score"] is not None:
            low[r["ckpt"]] = min(low.get(r["ckpt"], r["score"]), r["score"])
    out = {}
    for r in res["rows"]:
        if (
            r["score"] is not None
            and r["ckpt"] not in out
            and r["score"] <= low[r["ckpt"]] * (1 + tie)
        ):
            out[r["ckpt"]] = r
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--ckpt",
        action="append",
        required=True,
        help="run or checkpoint folder, repeatable (NAME=PATH names its rows)",
    )
    p.add_argument(
        "--data", required=True, help="generated data (folders or shards) with the split"
    )
    p.add_argument("--split", default="test", help="split the table reports (default test)")
    p.add_argument(
        "--select-split",
        default="",
        help="split the best setting is chosen on (e.g. val); empty = rank on --split",
    )
    p.add_argument("--select-data", default="", help="data holding --select-split (default --data)")
    p.add_argument("--scales", default="0.3,1,3,10", help="stereo guidance strengths s")
    p.add_argument("--alphas", default="0.25,1,4", help="raw-disparity guidance strengths (px)")
    p.add_argument("--steps", type=int, default=10, help="DDPM steps (paper: 10)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu")
    p.add_argument(
        "--tie",
        type=float,
        default=0.01,
        help="settings within this fraction of the lowest score tie; the cheapest "
        "(first in grid order: none, stereo, raw) of them is picked (default 0.01)",
    )
    p.add_argument("--max-frames", type=int, default=0, help="at most N frames per split (0 = all)")
    p.add_argument("--out", default="bench/results/guidance.json", help="JSON output")
    args = p.parse_args(argv)
    # rows so far, for a long run on a loaded machine (removed once --out is written)
    partial = Path(args.out).with_suffix(".partial.json")
    try:
        from hiss_gen.io import atomic_write_text, check_out_file

        check_out_file(Path(args.out), "--out")
        if args.steps < 1:
            raise ConfigError(f"--steps: must be >= 1, got {args.steps}")
        if not args.tie >= 0:
            raise ConfigError(f"--tie: must be >= 0, got {args.tie}")
        grid = settings(parse_grid(args.scales, "--scales"), parse_grid(args.alphas, "--alphas"))
        names, ckpts = {}, []
        for spec in args.ckpt:
            name, sep, path = spec.partition("=")
            path = path if sep else spec
            if not Path(path).exists():
                raise ConfigError(f"--ckpt {spec}: {path} does not exist")
            names[path] = name if sep else Path(path).name
            ckpts.append(path)
        t0 = time.perf_counter()
        sel_data = args.select_data or args.data
        if args.select_data and not Path(args.select_data).exists():
            raise ConfigError(f"--select-data {args.select_data}: does not exist")
        runs = {"report": (args.data, args.split)}
        if args.select_split and (args.select_split, sel_data) != (args.split, args.data):
            runs["select"] = (sel_data, args.select_split)
        results = {}

        def save_partial(role, res):
            results[role] = res
            atomic_write_text(partial, json.dumps(results, indent=1, default=str) + "\n")

        for role, (data, split) in runs.items():
            results[role] = run_split(
                ckpts,
                data,
                split,
                grid,
                steps=args.steps,
                seed=args.seed,
                device=args.device,
                max_frames=args.max_frames,
                on_row=lambda res, role=role: save_partial(role, res),
            )
            results[role]["data"] = data
        results.setdefault("select", results["report"])
    except HissError as e:
        partial.unlink(missing_ok=True)
        print(f"guidance_bench: error: {e}", file=sys.stderr)
        return 2
    sel = results["select"]
    picked = best(sel, args.tie)
    lowest = best(sel)
    shown = [("report", results["report"])] + (
        [("select", sel)] if sel is not results["report"] else []
    )
    for role, res in shown:
        print(f"\n## {res['data']} split {res['split']}{' (selection)' if res is sel else ''}\n")
        print(table(res, names))
    where = f"{sel['data']} split {sel['split']!r}"
    print(f"\nbest setting per checkpoint, chosen on {where}:")
    for ck, r in picked.items():
        lo = lowest[ck]
        print(
            f"  {names[ck]}: {r['setting']} (score {r['score']:.4f}; lowest {lo['setting']} "
            f"{lo['score']:.4f}; ties within {args.tie:g} go to the cheapest)"
        )
    payload = {
        "settings": {k: v for k, v in vars(args).items()},
        "names": names,
        "report": results["report"],
        "select": sel if sel is not results["report"] else "report",
        "selected_on": where,
        "best": {names[ck]: r["setting"] for ck, r in picked.items()},
        "lowest": {names[ck]: r["setting"] for ck, r in lowest.items()},
        "seconds": time.perf_counter() - t0,
    }
    atomic_write_text(Path(args.out), json.dumps(payload, indent=1, default=str) + "\n")
    partial.unlink(missing_ok=True)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
