"""``--fuse lr`` measured (issue 23, item 3): a checkpoint's samples with and without the raw
disparity kept where it agrees, per material class, against the unfused sample and the raw
sensor, the threshold chosen on one split and reported on another.

    python bench/fuse_bench.py --ckpt runs/direct --data data/proof/heldout --split test \\
        --select-data data/proof/data --select-split val [--thresholds 0.5,1,2,4] [--max-frames 30]

Each split is one ``d3roma.evaluate.evaluate`` pass (what ``d3roma-eval`` runs: the model's
training scale, DDPM ``--steps``, no guidance, frame ``n`` seeded ``--seed + n``): the sample is
drawn once per frame and fused at every threshold, so the rows differ only by the fusion.
Per class (S / T / D, all): EPE (px), MAE (m), delta1.05 (%), and the verdicts of the paired 95 %
bootstrap intervals over frames against the raw sensor and against the unfused sample
(better / worse / not decided). Score of a row: the mean over the classes present of its EPE
over the raw sensor's (guidance_bench's). The pick is the best-scoring row of the select split,
rows within ``--tie`` of it tying toward the unfused sample, then the smaller threshold;
reported on the other split.
Prints a markdown table per split and writes ``--json`` (atomically).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import _options  # noqa: E402
from guidance_bench import CLASSES, eval_args, parse_grid, score  # noqa: E402

from d3roma.evaluate import RAW_ROW  # noqa: E402
from hiss_gen.errors import HissError  # noqa: E402

REGIONS = CLASSES + ("all",)


def run_split(
    ckpt: str,
    data: str,
    split: str,
    thresholds: list[float],
    *,
    steps: int,
    seed: int,
    device: str,
    max_frames: int,
) -> dict:
    """{"frames", "raw": {cls: metrics}, "rows": [{"setting", "threshold", "classes", "vs_raw",
    "vs_sample", "score"}]} of one split (the unfused sample first)."""
    from d3roma.evaluate import evaluate

    fuses = [("none", 0.0)] + [("lr", t) for t in thresholds]
    res = evaluate(
        ckpt,
        data,
        split=split,
        guidance=("none",),
        args=eval_args(steps, seed, device, {}),
        max_frames=max_frames,
        progress=False,
        fuses=fuses,
    )
    rows = res["rows"]
    names = [k for k in rows if k != RAW_ROW]  # the order of `fuses`
    raw = {c: rows[RAW_ROW].get(c) for c in REGIONS}
    out = {
        "split": split,
        "data": data,
        "frames": res["frames"],
        "raw": raw,
        "rows": [],
        "notes": [n for n in res["notes"] if n.startswith("fuse")],
    }
    for (mode, thr), name in zip(fuses, names):
        classes = {c: rows[name].get(c) for c in REGIONS}
        out["rows"].append(
            {
                "setting": "none" if mode == "none" else f"lr {thr:g} px",
                "threshold": thr if mode != "none" else None,
                "label": name,
                "classes": classes,
                "vs_raw": {
                    c: res["vs_raw"][name].get(c) for c in REGIONS if c in res["vs_raw"][name]
                },
                "vs_sample": {
                    c: res["vs_sample"][name].get(c)
                    for c in REGIONS
                    if name in res["vs_sample"] and c in res["vs_sample"][name]
                },
                "score": score(classes, raw),
            }
        )
    return out


def _cell(m, key, nd):
    return "-" if not m or m.get(key) is None else f"{m[key]:.{nd}f}"


def _verdict(d, key):
    v = (d or {}).get(key) or {}
    return v.get("verdict", "-")


def table(res: dict) -> str:
    lines = [
        f"### {res['split']} of {res['data']} ({res['frames']} frames)",
        "",
        "| class | row | EPE px | MAE m | δ1.05 % | EPE vs raw | δ1.05 vs raw | EPE vs sample | δ1.05 vs sample |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in REGIONS:
        m = res["raw"].get(c)
        if not m:
            continue
        lines.append(
            f"| {c} | raw sensor | {_cell(m, 'epe', 2)} | {_cell(m, 'mae', 3)} | {_cell(m, 'd105', 1)} "
            "| | | | |"
        )
        for r in res["rows"]:
            m = r["classes"].get(c)
            vr, vs = r["vs_raw"].get(c), r["vs_sample"].get(c)
            lines.append(
                f"| {c} | {r['setting']} | {_cell(m, 'epe', 2)} | {_cell(m, 'mae', 3)} | "
                f"{_cell(m, 'd105', 1)} | {_verdict(vr, 'epe')} | {_verdict(vr, 'd105')} | "
                f"{_verdict(vs, 'epe') if r['threshold'] else ''} | "
                f"{_verdict(vs, 'd105') if r['threshold'] else ''} |"
            )
    lines.append("")
    lines.append(
        "score (mean over classes of EPE / raw EPE): "
        + ", ".join(
            f"{r['setting']} {r['score']:.3f}" for r in res["rows"] if r["score"] is not None
        )
    )
    return "\n".join(lines)


def pick(res: dict, tie: float) -> dict:
    """The best-scoring row, ties (within ``tie`` of the lowest score) going to the first in
    row order: the unfused sample, then the smallest threshold (the raw has to agree closest)."""
    scored = [r for r in res["rows"] if r["score"] is not None]
    if not scored:
        return res["rows"][0]
    low = min(r["score"] for r in scored)
    return next(r for r in scored if r["score"] <= low * (1 + tie))


def check_data(ap, data: str, split: str, data_opt: str, split_opt: str) -> None:
    """Exit 2 (argparse's error, naming both options) unless every split of ``split``
    (comma-separated, as ``d3roma-eval --split``) opens in ``data``: checked for the selection
    and the report data before any sampling, so a bad ``--data`` does not fail after the
    selection's minutes of work."""
    from d3roma.data import open_source

    for sp in dict.fromkeys(x.strip() for x in split.split(",") if x.strip()) or [split]:
        try:
            open_source(data, "auto", sp)
        except HissError as e:
            ap.error(f"{data_opt} {data} {split_opt} {sp}: {e}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ckpt", required=True, help="run or checkpoint folder")
    ap.add_argument("--data", required=True, help="held-out data (shards or folders) to report on")
    ap.add_argument("--split", default="test")
    ap.add_argument(
        "--select-data", default=None, help="data to choose the threshold on (default --data)"
    )
    ap.add_argument("--select-split", default=None, help="split to choose on (default: --split)")
    ap.add_argument(
        "--thresholds", default="0.5,1,2,4", help="fusion thresholds (px), comma-separated"
    )
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--max-frames", type=int, default=30, help="frames per split, at most (0 = all)"
    )
    ap.add_argument("--device", default="cpu")
    ap.add_argument(
        "--tie", type=float, default=0.01, help="relative score margin a fusion must beat"
    )
    ap.add_argument("--json", default="bench/results/fuse.json", help="JSON to write")
    a = ap.parse_args(argv)
    _options.at_least(ap, a, steps=1, seed=0, max_frames=0)
    try:
        thresholds = sorted(set(parse_grid(a.thresholds, "--thresholds")))
    except HissError as e:
        ap.error(str(e).replace("strengths", "thresholds"))
    if not all(math.isfinite(t) and t <= 1000 for t in thresholds):
        ap.error(
            f"--thresholds: each must be a finite number of px up to 1000, got {a.thresholds!r}"
        )
    # --steps, --seed, --device as d3roma-eval checks them (its bounds, a device torch has),
    # before minutes of sampling
    try:
        eval_args(a.steps, a.seed, a.device, {})
    except SystemExit:
        return 2
    if not 0 <= a.tie < 1:
        ap.error(f"--tie must be in [0, 1), got {a.tie}")
    target = _options.json_target(ap, a.json)
    sel_data, sel_split = a.select_data or a.data, a.select_split or a.split
    check_data(
        ap,
        sel_data,
        sel_split,
        "--select-data" if a.select_data else "--data",
        "--select-split" if a.select_split else "--split",
    )
    check_data(ap, a.data, a.split, "--data", "--split")
    same = (sel_data, sel_split) == (a.data, a.split)
    kw = dict(steps=a.steps, seed=a.seed, device=a.device, max_frames=a.max_frames)
    try:
        select = run_split(a.ckpt, sel_data, sel_split, thresholds, **kw)
        report = select if same else run_split(a.ckpt, a.data, a.split, thresholds, **kw)
    except HissError as e:
        print(f"fuse_bench: error: {e}", file=sys.stderr)
        return 2
    chosen = pick(select, a.tie)
    for res in [select] if same else [select, report]:
        print(table(res) + "\n")
    print(f"picked on {sel_split}: {chosen['setting']}")
    doc = {
        "args": vars(a),
        "select": "report" if same else select,
        "report": report,
        "best": chosen["setting"],
    }
    _options.write_json(target, doc)
    print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
