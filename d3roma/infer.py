"""``d3roma-infer``: restore depth for one RealSense capture.

    d3roma-infer --ckpt runs/exp --left ir_l.png --right ir_r.png --raw depth.png \\
                 --intrinsics cam.json --out out/ [--samples 10] [--guidance stereo]
    d3roma-infer --ckpt runs/exp --bag recording.bag [--frame 0] --out out/

Inputs in the RealSense conventions (:mod:`hiss_gen.format.realsense`): 8-bit IR pair, 16-bit raw depth
PNG in ``depth_scale`` units (mm) or a raw disparity (``--raw-disp``, px), intrinsics and
baseline from JSON / YAML or saved ``rs-enumerate-devices -c`` text; or ``--bag``, a RealSense
recording (realsense-viewer / ``rs-record``, read by :mod:`hiss_gen.format.bag`; the optional
``bag`` extra), of which one frame is restored: ``--frame N`` (default 0, the first frame with a
left IR, right IR and depth image; indices count those frames), with the recorded intrinsics,
baseline and depth units (``--intrinsics`` / ``--depth-scale`` replace them). The capture is resized to
the model resolution (``--size``; default the run's training scale, :func:`d3roma.scale.training_size`,
or 640x360, the HISS / D415 resolution the paper samples at, for runs that recorded none; a raw
disparity beyond the trained range is warned about), sampled, and the disparity resized back (nearest, so no
flying pixels across depth edges) and converted to depth with the capture's ``fx * b``.

Outputs in ``--out``: ``depth.png`` (16-bit, depth_scale units), ``depth.exr`` (m),
``disparity.exr`` (px), ``depth_preview.png``, ``points.ply`` (left IR camera frame, m),
``uncertainty.exr`` / ``uncertainty_preview.png`` (per-pixel disparity variance, px^2, when
``--samples`` > 1) and ``infer.json`` (settings, intrinsics, timings). All writes are atomic.

``--color`` (models conditioned on rgb) must be the colour image *registered to the left IR
camera*: the same size as the IR images and pixel-aligned with them, as the ``*_color_ir.png``
that ``hiss-gen render`` writes for training. A RealSense colour stream is not (another
position and field of view): align it to the left IR first (e.g. librealsense's
``rs2::align`` to the depth stream, whose frame is the left IR camera's). Only the size is
checked here.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hiss_gen.errors import ConfigError, HissError
from hiss_gen.format import realsense as rs
from d3roma import preview
from hiss_gen.options import add_options, bounded, number, parse_command_line, size
from d3roma.conditioning import cond_keys
from hiss_gen.format import codecs
from d3roma.fuse import DEFAULT_THRESHOLD, FUSE_MODES, fuse
from d3roma.guidance import RawGuidanceConfig, StereoGuidanceConfig
from d3roma.metrics import align_scale_shift
from d3roma.pipeline import TIMESTEP_SPACINGS, D3RoMaPipeline
from d3roma.scale import range_warning, training_size
from hiss_gen.format.bag import RealSenseBag
from hiss_gen.io import atomic_write_text, check_out_file, check_outputs_apart, quiet_closed_pipes

DEFAULT_SIZE = (640, 360)


_size = size  # the WxH option type (kept under its old name: bench/proof_gpu.py imports it)


def check_device(name: str) -> None:
    """ValueError unless ``name`` is a torch device this machine has (cpu, cuda, cuda:N, mps)."""
    import torch

    try:
        dev = torch.device(name)
    except (RuntimeError, TypeError, ValueError):
        raise ValueError(
            f"unknown torch device {str(name)[:40]!r}; allowed: cpu, cuda, cuda:N, mps"
        ) from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(
                f"{name}: this torch ({torch.__version__}) sees no CUDA device; use cpu"
            )
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise ValueError(f"{name}: only {torch.cuda.device_count()} CUDA device(s) here")
    elif dev.type == "mps":
        if not torch.backends.mps.is_available():
            raise ValueError(f"{name}: no Apple MPS device here; use cpu")
    elif dev.type != "cpu":
        raise ValueError(f"device {name!r}: allowed: cpu, cuda, cuda:N, mps")


def check_depth_range(min_depth: float, max_depth: float) -> None:
    """ConfigError when both depth bounds are set and the lower is not below the upper."""
    if max_depth > 0 and min_depth >= max_depth:
        raise ConfigError(
            f"--min-depth {min_depth:g} must be below --max-depth {max_depth:g} (0 = no bound)"
        )


@dataclass
class SamplingOptions:
    """Sampler options shared by ``d3roma-infer`` and ``d3roma-eval``; the guidance strengths
    are the fields of :class:`StereoGuidanceConfig` and :class:`RawGuidanceConfig`."""

    steps: int = bounded(10, ge=1, le=10_000)
    """Denoising steps (paper: 10)."""
    scheduler: str = "ddpm"
    """Sampler (ddpm, ddim, euler, dpm++, unipc or a diffusers class name)."""
    timestep_spacing: str | None = bounded(None, choices=TIMESTEP_SPACINGS)
    """Override the scheduler's timestep spacing (default: the scheduler's own)."""
    samples: int = bounded(1, ge=1, le=1000)
    """K samples per frame; K > 1 writes the per-pixel mean and variance."""
    seed: int = bounded(0, ge=0, le=2**63 - 1)
    """Seed of the sampler noise."""
    device: str = bounded("cpu", check=lambda v: check_device(v))
    """Torch device (cpu, cuda, cuda:1, mps)."""
    guidance: str = "none"
    """Guidance: none, stereo (eqs. 9-10) or raw (appendix E); the default is what
    bench/guidance_bench.py measured best (bench/RESULTS.md)."""


@dataclass
class InferOptions(SamplingOptions):
    """The ``d3roma-infer`` options with a default (the capture files and ``--out`` are
    required options)."""

    depth_scale: float | None = bounded(None, gt=0, le=1)
    """Metres per unit of the depth PNG (default: from --intrinsics, else 0.001)."""
    size: tuple[int, int] | None = None
    """Model resolution WxH (default: the run's training scale: its --resize, or its training
    frames' width at the capture's aspect ratio; else 640x360)."""
    min_depth: float = bounded(0.0, ge=0, le=1e4)
    """Drop depth below this (m) in the outputs."""
    max_depth: float = bounded(0.0, ge=0, le=1e4)
    """Drop depth beyond this (m); 0 = keep."""
    fuse: str = bounded("lr", choices=FUSE_MODES)
    """Keep the raw disparity where it is right: ``lr`` keeps it where the sensor reports a
    value (its left-right check passed) and the sample agrees within --fuse-threshold px, and
    takes the sample elsewhere; ``none``: the sample alone (d3roma/fuse.py; ``lr`` is the
    default because it measured better than ``none`` on every class, bench/RESULTS.md)."""
    fuse_threshold: float = bounded(DEFAULT_THRESHOLD, ge=0, le=1000)
    """--fuse lr: agreement threshold (disparity px at the sampling resolution, --size; the
    uncertainty outputs stay the samples' variance)."""


#: the sampler options of SamplingOptions, then the guidance strengths (their own configs' fields)
SAMPLING_FIELDS = (
    "steps",
    "scheduler",
    "timestep_spacing",
    "samples",
    "seed",
    "device",
    "guidance",
)
STEREO_FIELDS = ("scale", "gamma", "levels", "window", "guide_at", "form")
RAW_FIELDS = ("alpha",)


def add_sampling_args(p: argparse.ArgumentParser, options: type = SamplingOptions) -> None:
    """Add the sampler / guidance options to ``p``: ``SAMPLING_FIELDS`` of ``options`` (the
    dataclass whose sampling fields give help and defaults; d3roma-eval's ``--guidance`` is a
    comma-separated list of rows), ``STEREO_FIELDS`` of :class:`StereoGuidanceConfig` and
    ``RAW_FIELDS`` of :class:`RawGuidanceConfig`."""
    g = p.add_argument_group("sampling")
    add_options(g, options, SAMPLING_FIELDS)
    add_options(g, StereoGuidanceConfig, STEREO_FIELDS)
    add_options(g, RawGuidanceConfig, RAW_FIELDS)


def guidance_config(args, kind: str):
    """The guidance config of ``kind`` from parsed CLI args (None for ``none``)."""

    if kind == "stereo":
        return StereoGuidanceConfig(
            scale=args.scale,
            gamma=args.gamma,
            levels=args.levels,
            window=args.window,
            guide_at=args.guide_at,
            form=args.guidance_form,
        )
    if kind == "raw":
        return RawGuidanceConfig(alpha=args.alpha, guide_at=args.guide_at, form=args.guidance_form)
    return None


def model_size(cfg, override=None, native=None) -> tuple[int, int]:
    """Model resolution (W, H): ``--size``, else the run's training scale
    (:func:`d3roma.scale.training_size` of the ``native`` capture size: the run's ``data.resize``,
    or its training frames' width at the capture's aspect ratio), else 640x360."""

    if override is not None:
        return tuple(override)
    size = (
        training_size(cfg, native)
        if native is not None
        else (tuple(cfg.data.resize) if cfg is not None and cfg.data.resize else None)
    )
    return size or DEFAULT_SIZE


def resize_inputs(left, right, raw_disp, size, rgb=None):
    """Resize a capture to ``size`` (W, H): IR area/linear, raw disparity nearest x (W'/W)."""
    import cv2

    w, h = size
    h0, w0 = left.shape[:2]
    if (w, h) == (w0, h0):
        return left, right, raw_disp, rgb
    interp = cv2.INTER_AREA if w < w0 else cv2.INTER_LINEAR
    r = lambda a: cv2.resize(a, (w, h), interpolation=interp)  # noqa: E731
    raw = cv2.resize(raw_disp, (w, h), interpolation=cv2.INTER_NEAREST) * (w / w0)
    return r(left), r(right), raw.astype(np.float32), (r(rgb) if rgb is not None else None)


def resize_back(disp, var, native_hw):
    """Model-resolution disparity (px) and variance (px^2) -> native size (nearest)."""
    import cv2

    H, W = native_hw
    h, w = disp.shape
    if (h, w) == (H, W):
        return disp, var
    s = W / w
    d = cv2.resize(disp, (W, H), interpolation=cv2.INTER_NEAREST) * s
    v = (
        cv2.resize(var, (W, H), interpolation=cv2.INTER_NEAREST) * s * s
        if var is not None
        else None
    )
    return d.astype(np.float32), v


def build_parser() -> argparse.ArgumentParser:
    """The ``d3roma-infer`` parser; the options with a default come from :class:`InferOptions`."""
    p = argparse.ArgumentParser(
        prog="d3roma-infer",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--ckpt", required=True, help="run or checkpoint folder (d3roma-train --out)")
    p.add_argument(
        "--left", help="left IR image (8-bit PNG, RealSense 'Infrared 1'); required unless --bag"
    )
    p.add_argument(
        "--right", help="right IR image (8-bit PNG, 'Infrared 2'); required unless --bag"
    )
    raw = p.add_mutually_exclusive_group()
    raw.add_argument(
        "--raw", help="raw sensor depth: 16-bit PNG (depth_scale units, mm), EXR or .npy (m)"
    )
    raw.add_argument("--raw-disp", help="raw disparity (px, 0 = hole): EXR, PFM or .npy")
    p.add_argument(
        "--bag",
        help="a RealSense recording (.bag from realsense-viewer / rs-record) in "
        "place of --left, --right, --raw and --intrinsics: one frame of it (--frame)",
    )
    p.add_argument(
        "--frame",
        type=number("int", ge=0, le=10_000_000),
        default=0,
        metavar="N",
        help="the frame of --bag to restore: N-th frame with both IR images and depth, "
        "from 0 (default 0)",
    )
    p.add_argument(
        "--color",
        help="colour image registered to the left IR camera: pixel-aligned "
        "with --left, the same size (only for rgb models; not the raw colour stream)",
    )
    p.add_argument(
        "--intrinsics",
        help="JSON/YAML (width, height, fx, fy, cx, cy, baseline [m], depth_scale) or "
        "the saved output of `rs-enumerate-devices -c`; required unless --bag "
        "(then it replaces the recorded intrinsics)",
    )
    add_options(
        p, InferOptions, ("depth_scale", "size", "min_depth", "max_depth", "fuse", "fuse_threshold")
    )
    p.add_argument("--out", required=True, help="output folder")
    # guidance off by default: no strength of stereo or raw guidance changed EPE by more than
    # 0.01 px on held-out scenes (bench/guidance_bench.py, bench/RESULTS.md), at 0.04-0.15 s a step
    add_sampling_args(p, InferOptions)
    return p


def read_capture(args):
    """The capture the args name -> ``(left, right, raw_disp, intr, depth_scale)``: the IR pair
    (H, W) uint8, the raw disparity (px, 0 = hole), the intrinsics at (W, H) and the depth
    scale; from ``--left/--right/--raw|--raw-disp/--intrinsics`` or one frame of ``--bag``."""
    if getattr(args, "bag", None):
        given = [
            f
            for f, v in (
                ("--left", args.left),
                ("--right", args.right),
                ("--raw", args.raw),
                ("--raw-disp", args.raw_disp),
            )
            if v
        ]
        if given:
            raise ConfigError(
                f"--bag {args.bag} holds the IR pair and the depth; drop {', '.join(given)}"
            )
        with RealSenseBag(
            args.bag, intrinsics=args.intrinsics, depth_scale=args.depth_scale
        ) as bag:
            fr = bag.frame(args.frame)
            intr = bag.intr
        left, right, scale = fr.ir_l, fr.ir_r, fr.depth_scale
        raw_disp = np.where(fr.depth > 0, intr.fxb / np.maximum(fr.depth, 1e-9), 0).astype(
            np.float32
        )
        return left, right, raw_disp, intr, scale
    missing = [
        f
        for f, v in (
            ("--left", args.left),
            ("--right", args.right),
            ("--raw or --raw-disp", args.raw or args.raw_disp),
            ("--intrinsics", args.intrinsics),
        )
        if not v
    ]
    if missing:
        raise ConfigError(f"the capture needs {', '.join(missing)} (or --bag RECORDING.bag)")
    left = rs.read_ir(args.left, "--left")
    right = rs.read_ir(args.right, "--right")
    H, W = left.shape
    if right.shape != left.shape:
        raise ConfigError(
            f"--right: {args.right} is {right.shape[1]}x{right.shape[0]}, but --left "
            f"{args.left} is {W}x{H}; the IR pair must have the same size"
        )
    intr = rs.load_intrinsics(args.intrinsics, W, H)
    scale = args.depth_scale if args.depth_scale is not None else intr.depth_scale
    if args.raw:
        raw_depth = rs.read_depth(args.raw, scale, "--raw")
        src_name, src_shape = args.raw, raw_depth.shape
        raw_disp = np.where(raw_depth > 0, intr.fxb / np.maximum(raw_depth, 1e-9), 0).astype(
            np.float32
        )
    else:
        raw_disp = rs.read_disparity(args.raw_disp)
        src_name, src_shape = args.raw_disp, raw_disp.shape
    if src_shape != left.shape:
        raise ConfigError(
            f"{'--raw' if args.raw else '--raw-disp'}: {src_name} is "
            f"{src_shape[1]}x{src_shape[0]}, but the IR images are {W}x{H}; depth must "
            "be registered to the left IR camera at the same resolution"
        )
    return left, right, raw_disp, intr, scale


#: Every file ``d3roma-infer`` writes into ``--out``.
OUTPUT_FILES = (
    "depth.png",
    "depth.exr",
    "disparity.exr",
    "depth_preview.png",
    "points.ply",
    "uncertainty.exr",
    "uncertainty_preview.png",
    "infer.json",
)


def run(args) -> dict:
    """Execute one inference from parsed args; returns the info dict written to infer.json."""
    import torch

    check_out_file(Path(args.out) / "infer.json", "--out")  # before any work; created at the end
    # the files it writes never replace a capture file (--raw CAP/depth.png --out CAP)
    check_outputs_apart(
        [("--out", Path(args.out) / n) for n in OUTPUT_FILES],
        [
            (f"--{k.replace('_', '-')}", getattr(args, k, None))
            for k in ("left", "right", "raw", "raw_disp", "bag", "color", "intrinsics")
        ]
        + [("--ckpt", Path(args.ckpt))],
        inside_ok=("--ckpt",),
    )
    check_depth_range(args.min_depth, args.max_depth)
    left, right, raw_disp, intr, scale = read_capture(args)
    H, W = left.shape
    rgb = None
    if args.color:
        rgb = codecs.decode_png(args.color)
        if rgb.shape[:2] != left.shape:
            raise ConfigError(
                f"--color: {args.color} is {rgb.shape[1]}x{rgb.shape[0]}, the IR "
                f"images are {W}x{H}; register the colour image to the left IR first"
            )

    pipe = D3RoMaPipeline.from_run(args.ckpt, device=args.device)
    size = model_size(getattr(pipe, "train_config", None), args.size, native=(W, H))
    l2, r2, raw2, rgb2 = resize_inputs(left, right, raw_disp, size, rgb)

    warn = range_warning(raw2, getattr(pipe, "train_config", None), size)
    if warn:
        print(f"d3roma-infer: {warn}", file=sys.stderr)

    if "rgb" in cond_keys(pipe.cond_mode) and rgb2 is None:
        raise ConfigError(
            f"--color: the model ({args.ckpt}) is conditioned on {pipe.cond_mode!r} "
            "and needs a colour image registered to the left IR"
        )
    kind = args.guidance
    gen = torch.Generator(device=args.device).manual_seed(args.seed)
    t0 = time.perf_counter()
    out = pipe(
        left=l2,
        right=r2,
        raw=raw2,
        rgb=rgb2 if "rgb" in cond_keys(pipe.cond_mode) else None,
        num_inference_steps=args.steps,
        scheduler=args.scheduler,
        guidance=kind,
        guidance_config=guidance_config(args, kind),
        num_samples=args.samples,
        generator=gen,
        timestep_spacing=args.timestep_spacing,
    )
    seconds = time.perf_counter() - t0
    disp_m = out.disparity[0, 0].cpu().numpy()
    var_m = out.variance[0, 0].cpu().numpy() if out.variance is not None else None
    if out.needs_alignment:
        ok = raw2 > 0
        if ok.sum() < 2:
            raise ConfigError(
                "monocular model: scale-and-shift alignment needs raw disparity "
                "pixels, but the raw input has none"
            )
        disp_m, a, _ = align_scale_shift(disp_m, raw2, ok)
        var_m = var_m * a * a if var_m is not None else None
    # fused at the sampling resolution, as d3roma-eval and bench/fuse_bench.py measure it
    disp_m, kept = fuse(args.fuse, disp_m, raw2, args.fuse_threshold)
    disp, var = resize_back(np.asarray(disp_m, np.float32), var_m, (H, W))
    depth = np.where(disp > 0, intr.fxb / np.maximum(disp, 1e-9), 0).astype(np.float32)
    keep = depth > 0
    if args.min_depth > 0:
        keep &= depth >= args.min_depth
    if args.max_depth > 0:
        keep &= depth <= args.max_depth
    depth = np.where(keep, depth, 0).astype(np.float32)

    outdir = Path(args.out)
    outdir.mkdir(parents=True, exist_ok=True)
    rs.write_depth_png(outdir / "depth.png", depth, scale)
    codecs.write_exr(outdir / "depth.exr", depth)
    codecs.write_exr(outdir / "disparity.exr", np.where(keep, disp, 0).astype(np.float32))
    codecs.write_png(
        outdir / "depth_preview.png", preview.colorize(depth, keep, invert=True), level=None
    )
    pts, vu = preview.backproject(depth, intr, keep)
    grey = left[vu[:, 0], vu[:, 1]]
    preview.write_ply(outdir / "points.ply", pts, np.repeat(grey[:, None], 3, axis=1))
    files = ["depth.png", "depth.exr", "disparity.exr", "depth_preview.png", "points.ply"]
    if var is not None:
        codecs.write_exr(outdir / "uncertainty.exr", var.astype(np.float32))
        codecs.write_png(
            outdir / "uncertainty_preview.png", preview.colorize(var, np.isfinite(var)), level=None
        )
        files += ["uncertainty.exr", "uncertainty_preview.png"]
    else:  # a rerun with --samples 1 into the same folder: no stale uncertainty of an earlier run
        for name in ("uncertainty.exr", "uncertainty_preview.png"):
            (outdir / name).unlink(missing_ok=True)
    bag_input = {"bag": args.bag, "frame": args.frame} if getattr(args, "bag", None) else {}
    info = {
        "ckpt": str(args.ckpt),
        "inputs": {
            "left": args.left,
            "right": args.right,
            "raw": args.raw,
            "raw_disp": args.raw_disp,
            **bag_input,
        },
        "intrinsics": intr.to_dict(),
        "depth_scale": scale,
        "native_size": [W, H],
        "model_size": list(size),
        "cond": pipe.cond_mode,
        "steps": args.steps,
        "scheduler": args.scheduler,
        "guidance": kind,
        "guidance_config": (vars(guidance_config(args, kind)) if kind != "none" else None),
        "samples": args.samples,
        "seed": args.seed,
        "sampling_seconds": seconds,
        "fuse": args.fuse,
        "fuse_threshold": args.fuse_threshold,
        "raw_kept": float(kept.mean()),
        "points": int(len(pts)),
        "scale_shift_aligned": bool(out.needs_alignment),
        "files": files,
        "warnings": [warn] if warn else [],
    }
    atomic_write_text(outdir / "infer.json", json.dumps(info, indent=2, default=str) + "\n")
    return info


def main(argv=None) -> int:
    quiet_closed_pipes()
    args, code = parse_command_line(build_parser(), argv)
    if args is None:
        return code
    try:
        info = run(args)
    except HissError as e:
        print(f"d3roma-infer: error: {e}", file=sys.stderr)
        return 2
    print(
        f"d3roma-infer: {info['points']} points, {info['sampling_seconds']:.2f} s sampling "
        f"({info['steps']} steps, {info['scheduler']}, guidance {info['guidance']}, "
        f"K={info['samples']}) -> {args.out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
