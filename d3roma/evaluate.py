"""``d3roma-eval``: the paper's metrics for a trained run on a dataset split.

    d3roma-eval --ckpt runs/exp --data data/shards --split test [--guidance none,stereo]

For every frame (at the model's training scale, see :func:`d3roma.scale.training_size`; native
for runs that recorded none; or ``--size``) it samples disparity with each requested
guidance mode (default: without and with stereo guidance), converts to depth with the frame's
``fx * b``, and pools the metrics of :mod:`d3roma.metrics` over all valid pixels, object pixels
and each material class (S, T, D; from ``mask.png`` + ``meta.json`` objects when the data has
them). The raw sensor disparity (SGBM) is a baseline row. Valid pixels: GT depth within the
camera's [min_depth, max_depth] (meta.json; HISS 0.2-5 m; ``--min-depth`` / ``--max-depth``
override). Monocular (``rgb``) models are scale-and-shift aligned per frame in disparity
(least squares on the valid pixels) and labelled so.

Each model row is reported unfused and fused with the raw disparity (``--fuse none,lr``,
:mod:`d3roma.fuse`), with 95 % bootstrap intervals over frames against the raw sensor and,
for fused rows, against their own unfused sample.

Writes ``metrics.md`` and ``metrics.json`` to ``--out`` (default ``RUN/eval/``), atomically.

    d3roma-eval --ckpt runs/exp --real CAPTURE [CAPTURE ...] [--intrinsics F] [--depth-scale S]

Real captures without ground truth instead (:mod:`d3roma.real_eval`): support-plane, object
and photometric figures per capture and pooled, and a panel PNG per capture, into ``--out``
(default ``RUN/eval_real/``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hiss_gen.errors import ConfigError, HissError, unknown_name
from hiss_gen.format import codecs
from hiss_gen.options import add_options, bounded, parse_command_line
from d3roma.conditioning import cond_keys
from d3roma.data import FolderFrames, ShardFrames, iter_frames, open_source
from d3roma.data.transforms import resize_frame
from d3roma.fuse import DEFAULT_THRESHOLD, FUSE_MODES, fuse
from d3roma.guidance import GUIDANCE_KINDS
from d3roma.infer import SamplingOptions, add_sampling_args, check_depth_range, guidance_config
from hiss_gen.format.capture import add_capture_args, load_captures
from d3roma.intervals import paired_differences, table_intervals, table_versus
from d3roma.metrics import (
    HOLE_POLICY,
    MetricTable,
    align_scale_shift,
    disparity_to_depth,
    format_markdown,
    format_versus_markdown,
    region_masks,
    valid_mask,
)
from d3roma.pipeline import D3RoMaPipeline
from d3roma.real_eval import evaluate_real, format_real_markdown
from d3roma.scale import range_warning, training_size
from hiss_gen.format.schema import OBJECT_CLASS_CODES as codes
from hiss_gen.io import (
    atomic_write_text,
    check_out_file,
    check_outputs_apart,
    prepare_out,
    quiet_closed_pipes,
)

RAW_ROW = "raw sensor (SGBM)"


def cls_map_from(mask: np.ndarray | None, meta: dict | None) -> np.ndarray | None:
    """(H, W) uint8 class map (0 bg, 1 S, 2 T, 3 D) from an instance mask and meta.objects."""
    if mask is None or not meta or "objects" not in meta:
        return None

    lut = np.zeros(int(mask.max()) + 1, np.uint8)
    for oid, obj in meta["objects"].items():
        i = int(oid)
        if 0 < i < len(lut):
            lut[i] = codes.get(str(obj.get("cls", "")).upper(), 0)
    return lut[mask]


def iter_eval_frames(src, *, need_rgb: bool = False):
    """Frames of an opened :mod:`d3roma.data` source with an extra ``cls`` map (or None)."""

    if isinstance(src, ShardFrames):
        for sh in src.shards:
            for members in src.iter_members(sh):
                fr = src.decode(members, sh, need_rgb=need_rgb)
                mask = (
                    codecs.decode_png(members["mask.png"], rgb=False)
                    if "mask.png" in members
                    else None
                )
                fr["cls"] = cls_map_from(mask, fr.get("meta"))
                yield fr
    elif isinstance(src, FolderFrames):
        for i, pre in enumerate(src.prefixes):
            fr = src.load(i, need_rgb=need_rgb)
            mp = Path(pre + "mask.png")
            mask = codecs.decode_png(mp, rgb=False) if mp.is_file() else None
            fr["cls"] = cls_map_from(mask, fr.get("meta"))
            yield fr
    else:
        for fr in iter_frames(src, need_rgb=need_rgb):
            fr["cls"] = None
            yield fr


def _resize(fr: dict, size) -> dict:
    import cv2

    out = resize_frame(fr, size)
    if fr.get("cls") is not None and out is not fr:
        out["cls"] = cv2.resize(fr["cls"], tuple(size), interpolation=cv2.INTER_NEAREST)
    return out


def evaluate(
    ckpt,
    data,
    *,
    split="test",
    kind="auto",
    guidance=("none", "stereo"),
    args=None,
    size=None,
    max_frames=0,
    min_depth=0.0,
    max_depth=0.0,
    progress=True,
    fuses=("none",),
    fuse_threshold=DEFAULT_THRESHOLD,
) -> dict:
    """Evaluate a run on a data split; returns the result dict written to metrics.json.

    ``guidance``: the model rows to run (``none``, ``stereo``, ``raw``); ``args``: parsed CLI
    namespace for sampler / guidance settings (see :func:`d3roma.infer.add_sampling_args`);
    ``fuses``: the fusions of each model row with the raw disparity to report, each a row:
    ``none`` (the sample itself), ``lr`` (:func:`d3roma.fuse.fuse_lr` at ``fuse_threshold``
    px) or a ``(mode, threshold)`` pair (several thresholds from one sampling pass).
    """
    import torch

    guidance = tuple(dict.fromkeys(guidance))  # a row given twice would pair a frame with itself
    pipe = D3RoMaPipeline.from_run(ckpt, device=args.device)

    need_rgb = "rgb" in cond_keys(pipe.cond_mode)
    # "val,test": the frames of several splits in turn (e.g. every split of a held-out render)
    splits = list(dict.fromkeys(x.strip() for x in str(split).split(",") if x.strip())) or [
        str(split)
    ]
    srcs = [
        open_source(str(data), kind, sp, min_depth=min_depth or None, max_depth=max_depth or None)
        for sp in splits
    ]
    table = MetricTable()
    label = {
        "none": f"d3roma ({args.steps} steps, {args.scheduler})",
        "stereo": f"d3roma + stereo guidance (s={args.scale:g}, gamma={args.gamma:g}, "
        f"{args.levels} levels)",
        "raw": f"d3roma + raw-disparity guidance (alpha={args.alpha:g} px)",
    }
    aligned = pipe.cond_mode == "rgb" or (pipe.norm == "minmax" and pipe.minmax_source == "gt")
    if aligned:
        label = {k: v + " [scale-and-shift aligned]" for k, v in label.items()}
    # (mode, threshold) pairs, each once (a row given twice would pair a frame with itself)
    fuses = list(
        dict.fromkeys(
            (f, None if f == "none" else float(fuse_threshold))
            if isinstance(f, str)
            else (f[0], None if f[0] == "none" else float(f[1]))
            for f in fuses
        )
    )
    kept_px = {f: [0, 0] for f in fuses}

    def fused_label(g, m, t):
        return label[g] if m == "none" else f"{label[g]} + fuse {m} (raw kept within {t:g} px)"

    per_frame, n, t_model = [], 0, {g: 0.0 for g in guidance}

    sizes, warned = set(), []
    t_start = time.perf_counter()
    for fr in (f for src in srcs for f in iter_eval_frames(src, need_rgb=need_rgb)):
        if max_frames and n >= max_frames:
            break
        if size is not None:
            h0, w0 = fr["left"].shape[:2]
            if abs(w0 * size[1] - h0 * size[0]) > 0.01 * w0 * size[1]:
                raise ConfigError(
                    f"--size {size[0]}x{size[1]}: the frames of --data {data} are {w0}x{h0}, "
                    f"another aspect ratio ({w0 / h0:.3f} vs {size[0] / size[1]:.3f}); resizing "
                    "would distort the geometry (fx != fy). Use a size of the same aspect ratio"
                )
        native = (fr["left"].shape[1], fr["left"].shape[0])
        fsize = tuple(size) if size is not None else training_size(pipe.train_config, native)
        if fsize is not None and fsize != native:
            fr = _resize(fr, fsize)
        sizes.add(fsize if fsize is not None else native)
        warn = range_warning(fr["raw"], pipe.train_config, fsize)
        if warn:
            warned.append((fr["key"], warn))
        fxb, lo, hi = fr["fxb"], fr["min_depth"], fr["max_depth"]
        gt_d = fr["disp"]
        gt_z = fr["depth"]
        valid = valid_mask(gt_z, lo, hi) & fr["valid"]
        regions = region_masks(valid, fr.get("cls"))
        raw = fr["raw"]
        table.add(RAW_ROW, raw, disparity_to_depth(raw, fxb), gt_d, gt_z, regions)
        rec = {"key": fr["key"], "pixels": int(valid.sum())}
        for g in guidance:
            gen = torch.Generator(device=args.device).manual_seed(args.seed + n)
            t0 = time.perf_counter()
            out = pipe(
                left=fr["left"],
                right=fr["right"],
                raw=raw,
                rgb=fr.get("rgb") if need_rgb else None,
                num_inference_steps=args.steps,
                scheduler=args.scheduler,
                guidance=g,
                guidance_config=guidance_config(args, g),
                num_samples=args.samples,
                generator=gen,
                timestep_spacing=args.timestep_spacing,
            )
            t_model[g] += time.perf_counter() - t0
            pred = out.disparity[0, 0].cpu().numpy().astype(np.float64)
            if aligned:
                if valid.sum() >= 2:
                    pred, _, _ = align_scale_shift(pred, gt_d, valid)
            for m, thr in fuses:
                row, kept = fuse(m, pred, raw, thr)
                kept_px[m, thr][0] += int(kept[valid].sum())
                kept_px[m, thr][1] += int(valid.sum())
                row = row.astype(np.float64)
                table.add(
                    fused_label(g, m, thr), row, disparity_to_depth(row, fxb), gt_d, gt_z, regions
                )
            err = np.abs(pred - gt_d)[valid]
            rec[g] = {"epe": float(err.mean()) if err.size else None}
            if out.variance is not None:
                rec[g]["mean_variance_px2"] = (
                    float(out.variance[0, 0].cpu().numpy()[valid].mean()) if valid.any() else None
                )
        per_frame.append(rec)
        n += 1
        if progress:
            print(
                f"  frame {n}: {fr['key']} "
                + " ".join(
                    f"{g}={rec[g]['epe']:.3f}px" for g in guidance if rec[g]["epe"] is not None
                ),
                file=sys.stderr,
            )
    if n == 0:
        raise ConfigError(f"--data {data}: split {split!r} has no frames")
    notes = [
        f"checkpoint: {ckpt}; data: {data} (split {split}, {n} frames); cond {pipe.cond_mode}; "
        f"sampler {args.scheduler}, {args.steps} steps, K={args.samples} sample(s) (mean), seed {args.seed}",
        "evaluated pixels: GT depth within the camera range [min_depth, max_depth] of each frame "
        "(meta.json; HISS 0.2-5 m); sampled at "
        + ", ".join(f"{w}x{h}" for w, h in sorted(sizes))
        + (
            " (--size)"
            if size
            else " (native)"
            if training_size(pipe.train_config, (1, 1)) is None
            else " (the model's training scale)"
        ),
        HOLE_POLICY + " (raw holes are the sensor's 0-disparity pixels; model rows have none)",
        "metrics are pixel-pooled over all frames; disparity in px, depth errors in metres",
    ]
    if warned:
        msg = (
            f"{len(warned)} of {n} frames: raw disparity beyond the trained range; first, "
            f"{warned[0][0]}: {warned[0][1]}"
        )
        print(f"d3roma-eval: {msg}", file=sys.stderr)
        notes.append(msg)
    if aligned:
        notes.append(
            "monocular variant: per-frame least-squares scale and shift in disparity "
            "(on the evaluated pixels) before the metrics"
        )
    for m, thr in fuses:
        if m != "none":
            k, tot = kept_px[m, thr]
            notes.append(
                f"fuse {m}: the raw disparity kept where the sensor reports one and the sample "
                f"agrees within {thr:g} px ({k / max(tot, 1):.1%} of the evaluated "
                "pixels, all model rows), the sample elsewhere"
            )
    result = table.result()
    notes.append(
        "intervals: 95 % bootstrap over frames (1000 draws), paired against the raw sensor; "
        "a verdict needs the interval to exclude 0"
    )
    # each fused row against its own unfused sample (same frames, same noise): what fusing buys
    vs_sample = {}
    for g in guidance:
        base = table.frames.get(label[g]) if any(m == "none" for m, _ in fuses) else None
        for m, thr in fuses:
            if m != "none" and base is not None:
                vs_sample[fused_label(g, m, thr)] = {
                    reg: paired_differences(fr, base[reg], seed=args.seed)
                    for reg, fr in table.frames[fused_label(g, m, thr)].items()
                    if reg in base
                }
    return {
        "rows": result,
        "intervals": table_intervals(table, seed=args.seed),
        "vs_raw": table_versus(table, RAW_ROW, seed=args.seed),
        "vs_sample": vs_sample,
        "notes": notes,
        "frames": n,
        "per_frame": per_frame,
        "seconds": {
            "total": time.perf_counter() - t_start,
            **{f"sampling_{g}": t for g, t in t_model.items()},
        },
        "settings": {
            "ckpt": str(ckpt),
            "data": str(data),
            "split": split,
            "cond": pipe.cond_mode,
            "steps": args.steps,
            "scheduler": args.scheduler,
            "samples": args.samples,
            "seed": args.seed,
            "guidance": list(guidance),
            "fuse": [[m, t] for m, t in fuses],
            "stereo": vars(guidance_config(args, "stereo")),
            "raw": vars(guidance_config(args, "raw")),
            "size": list(size) if size else None,
            "sizes": sorted(list(s) for s in sizes),
            "aligned": aligned,
        },
    }


@dataclass
class EvalOptions(SamplingOptions):
    """The ``d3roma-eval`` options with a default (``--ckpt`` and ``--data`` are required)."""

    kind: str = "auto"
    """Data kind: auto, shards, folders, hiss or sceneflow (``d3roma.config.SOURCE_KINDS``)."""
    split: str = "test"
    """Split to evaluate; comma-separated for several in turn (e.g. train,val,test of a
    held-out render: every frame of scenes no run trained on)."""
    size: tuple[int, int] | None = None
    """Resize frames to WxH (default: the model's training scale, the frames' aspect ratio
    kept; native for runs without one)."""
    max_frames: int = bounded(0, ge=0, le=10**9)
    """Evaluate at most N frames (0 = all)."""
    min_depth: float = bounded(0.0, ge=0, le=1e4)
    """Override the lower end of the valid depth range (m); 0 = each frame's camera range."""
    max_depth: float = bounded(0.0, ge=0, le=1e4)
    """Override the upper end of the valid depth range (m); 0 = each frame's camera range."""
    out: str | None = None
    """Output folder (default: CKPT/eval)."""
    quiet: bool = False
    """No per-frame progress lines."""
    guidance: str = "none,stereo"
    """The model rows to evaluate, comma-separated: none, stereo (eqs. 9-10), raw (appendix E)."""
    fuse: str = "none,lr"
    """The fusions of each model row with the raw disparity, comma-separated, each a row: none
    (the sample), lr (raw kept where the sensor reports a value and the sample agrees within
    --fuse-threshold px; d3roma/fuse.py)."""
    fuse_threshold: float = bounded(DEFAULT_THRESHOLD, ge=0, le=1000)
    """--fuse lr: agreement threshold (disparity px at the sampling resolution)."""


def build_parser() -> argparse.ArgumentParser:
    """The ``d3roma-eval`` parser; the options with a default come from :class:`EvalOptions`."""
    p = argparse.ArgumentParser(
        prog="d3roma-eval",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--ckpt", "--model", dest="ckpt", required=True, help="run or checkpoint folder")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", help="shards folder, our/HISS folder layout or SceneFlow root")
    src.add_argument(
        "--real",
        nargs="+",
        metavar="CAPTURE",
        help="real captures without ground truth instead (the layouts of `hiss-gen calibrate`: "
        "folders, file stems or RealSense .bag recordings): support-plane, object and "
        "photometric figures of the sensor and each model row, a panel PNG per capture",
    )
    add_options(
        p,
        EvalOptions,
        (
            "kind",
            "split",
            "size",
            "max_frames",
            "min_depth",
            "max_depth",
            "out",
            "quiet",
            "fuse",
            "fuse_threshold",
        ),
    )
    add_sampling_args(p, EvalOptions)
    add_capture_args(p.add_argument_group("--real captures"))
    return p


def choice_list(text: str, name: str, allowed) -> tuple[str, ...]:
    """``"none,lr"`` -> ("none", "lr"): a comma-separated list of ``allowed`` names for option
    ``--name``, each once, in order; ConfigError naming the option and the allowed names for
    an unknown or an empty list."""
    items = tuple(dict.fromkeys(k.strip() for k in text.split(",") if k.strip()))
    for k in items:
        if k not in allowed:
            raise unknown_name(name, k, allowed, f"--{name}")
    if not items:
        raise ConfigError(f"--{name}: empty; allowed: {', '.join(allowed)} (comma-separated)")
    return items


def main(argv=None) -> int:
    quiet_closed_pipes()  # `d3roma-eval ... | head -1`: the metrics are still written
    args, code = parse_command_line(build_parser(), argv)
    if args is None:
        return code
    try:
        kinds = choice_list(args.guidance, "guidance", GUIDANCE_KINDS)
        fuses = choice_list(args.fuse, "fuse", FUSE_MODES)
        # options of the one source that the other does not read are refused, not ignored
        data_only = {
            "kind": "auto",
            "split": "test",
            "max_frames": 0,
            "min_depth": 0.0,
            "max_depth": 0.0,
        }
        for opt, default in data_only.items():
            if args.real and getattr(args, opt) != default:
                raise ConfigError(
                    f"--{opt.replace('_', '-')} applies to --data only (--real captures are "
                    "judged on every pixel of each capture given)"
                )
        for opt in ("intrinsics", "depth_scale"):
            if not args.real and getattr(args, opt) is not None:
                raise ConfigError(
                    f"--{opt.replace('_', '-')} applies to --real captures only "
                    "(--data frames carry their own camera in meta.json)"
                )
        check_depth_range(args.min_depth, args.max_depth)
        out = (
            Path(args.out) if args.out else Path(args.ckpt) / ("eval_real" if args.real else "eval")
        )
        # before the (long) evaluation, not after it; the folder is created only with the results
        check_out_file(out / "metrics.json", "--out")
        inputs = (
            [("--real", Path(c)) for c in args.real] if args.real else [("--data", Path(args.data))]
        )
        check_outputs_apart(
            [("--out", out)], [("--ckpt", Path(args.ckpt)), *inputs], inside_ok=("--ckpt",)
        )
        if args.real:
            return _main_real(args, out, kinds, fuses)
        res = evaluate(
            args.ckpt,
            args.data,
            split=args.split,
            kind=args.kind,
            guidance=kinds,
            args=args,
            size=args.size,
            max_frames=args.max_frames,
            min_depth=args.min_depth,
            max_depth=args.max_depth,
            progress=not args.quiet,
            fuses=fuses,
            fuse_threshold=args.fuse_threshold,
        )
    except HissError as e:
        print(f"d3roma-eval: error: {e}", file=sys.stderr)
        return 2
    md = format_markdown(res["rows"], title="D3RoMa evaluation", notes=res["notes"])
    md += "\n" + format_versus_markdown(res["vs_raw"], RAW_ROW, res["frames"])
    if res["vs_sample"]:
        md += "\n" + format_versus_markdown(res["vs_sample"], "the unfused sample", res["frames"])
    try:
        prepare_out(out)
    except HissError as e:
        print(f"d3roma-eval: error: {e}", file=sys.stderr)
        return 2
    atomic_write_text(out / "metrics.md", md + "\n")
    atomic_write_text(out / "metrics.json", json.dumps(res, indent=2, default=str) + "\n")
    print(md)
    print(f"\nwrote {out / 'metrics.md'} and {out / 'metrics.json'}")
    return 0


def _no_nan(x):
    """``x`` with every non-finite float as None: strict JSON (a figure without pixels)."""
    if isinstance(x, dict):
        return {k: _no_nan(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_no_nan(v) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def _main_real(args, out: Path, kinds, fuses) -> int:
    """``d3roma-eval --real``: :func:`d3roma.real_eval.evaluate_real`, then metrics.md,
    metrics.json and ``panel_<capture>.png`` into ``out``. HissErrors propagate to main."""
    caps = load_captures(args.real, intrinsics=args.intrinsics, depth_scale=args.depth_scale)
    seen: dict[str, str] = {}
    for c in caps:  # names key the tables and the panels: two captures must not share one
        safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in c.name)
        src = str(c.files.get("ir_l", c.name))
        if safe in seen:
            raise ConfigError(
                f"--real: captures {seen[safe]} and {src} have the same name {c.name!r}; "
                "pass each capture once, from folders whose names differ"
            )
        seen[safe] = src
    pairs = [(m, None if m == "none" else float(args.fuse_threshold)) for m in fuses]
    res, panels = evaluate_real(
        args.ckpt, caps, args, guidance=kinds, fuses=pairs, progress=not args.quiet
    )
    md = format_real_markdown(res)
    prepare_out(out)
    for name, img in panels.items():
        safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)
        codecs.write_png(out / f"panel_{safe}.png", img, level=None)
    atomic_write_text(out / "metrics.md", md + "\n")
    atomic_write_text(out / "metrics.json", json.dumps(_no_nan(res), indent=2, default=str) + "\n")
    print(md)
    print(f"\nwrote {out / 'metrics.md'}, {out / 'metrics.json'} and {len(panels)} panel(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
