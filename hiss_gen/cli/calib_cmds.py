"""``hiss-gen calibrate`` and ``hiss-gen realism``: hold the simulated sensor against real
captures. Every output path is checked before any work; on a user error nothing is written."""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from pathlib import Path

from dataclasses import dataclass
from typing import Literal

from hiss_gen.options import add_options, bounded
from hiss_gen.errors import ConfigError
from hiss_gen.calib.calibrate import (
    calibrate,
    calibration_record,
    figures_table,
    write_verification_renders,
)
from hiss_gen.format.capture import add_capture_args, load_captures
from hiss_gen.calib.realism import realism, realism_table
from hiss_gen.calib.report import write_report
from hiss_gen.io import atomic_write_bytes, atomic_write_text, check_out_file, check_outputs_apart
from hiss_gen.render import get_renderer
from hiss_gen.sensor import get_rig
from hiss_gen.sensor.cameras import rig_to_dict


def _check_out(path: str | None, option: str, suffixes: tuple[str, ...]) -> Path | None:
    """An output file path (:func:`hiss_gen.io.check_out_file`: not a folder, writable) whose
    folder exists and whose suffix is one of ``suffixes``. Checked before the work starts."""

    if path is None:
        return None
    p = check_out_file(path, option)
    if p.suffix.lower() not in suffixes:
        raise ConfigError(f"{option} {p}: expected a {' or '.join(suffixes)} file")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise ConfigError(f"{option} {p}: folder {parent} does not exist")
    return p


def _plain(x):
    """Nested dicts/lists of numpy scalars -> plain Python values (for YAML)."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if hasattr(x, "item") and not isinstance(x, (str, bytes)):
        return x.item()
    return x


#: argparse types of the numeric options (bounds checked at the flag, as the config fields')
@dataclass
class CalibrateOptions:
    """The ``hiss-gen calibrate`` options with a default (the captures and ``--out`` are
    required; the capture reader's options are :class:`~hiss_gen.format.capture.CaptureOptions`)."""

    camera: str = "d415"
    """Start rig: d415 | d435 | hiss | FILE.yaml (default: d415)."""
    name: str | None = None
    """Rig name (default: the --out file's stem)."""
    report: str | None = None
    """Also write an HTML report (crops, table, histograms, hole maps)."""
    json: bool = False
    """Print the full record as JSON instead of the table."""
    json_out: str | None = None
    """Also write the full record to this JSON file."""
    spp: int = bounded(16, ge=1, le=4096)
    """IR samples per pixel of the calibration renders."""
    threads: int | None = bounded(None, ge=1, le=1024)
    """Render threads (default: all cores)."""
    quiet: bool = False
    """No progress lines."""
    exposure: Literal["auto", "manual", "keep"] = "auto"
    """How the captures were exposed: auto (the D4xx default: the fitted rig meters every frame to
    the captures' setpoint), manual (a fixed exposure was recorded: the dot level is fitted) or
    keep (the start rig's mode)."""
    pattern: Literal["recover", "keep"] = "recover"
    """recover: the projector pattern, its field of view and fall-off from the captures' left IR
    images (written beside the rig file as NAME_pattern.png, with NAME_pattern_seen.png; the right
    images stay out as the held-out check); keep: the start rig's pattern, its scale fitted."""
    renders: str | None = bounded(None, metavar="DIR")
    """Also write the fitted rig's simulated NAME_ir_l.png, NAME_ir_r.png and raw NAME_depth.png on
    each capture's geometry into this new folder."""
    strict: bool = False
    """Exit 3 and write nothing when the fitted rig matches any figure worse than the start rig."""


@dataclass
class RealismOptions:
    """The ``hiss-gen realism`` options with a default (the dataset and ``--real`` are required)."""

    max_frames: int = bounded(50, ge=1, le=1_000_000)
    """Frames of the dataset to measure."""
    report: str | None = None
    """Also write an HTML page of the table."""
    json: bool = False
    """Print JSON instead of the table."""
    tolerance: float = bounded(0.2, gt=0, lt=1)
    """A figure is 'within' when |dataset / real - 1| <= this (saturation: within 1 percentage
    point)."""
    strict: bool = False
    """Exit 1 unless every figure is within the tolerance."""


def cmd_calibrate(args) -> int:
    out = _check_out(args.out, "--out", (".yaml", ".yml"))
    report = _check_out(args.report, "--report", (".html", ".htm"))
    json_out = _check_out(args.json_out, "--json-out", (".json",))
    renders = _check_out_dir(args.renders, "--renders")
    start = get_rig(args.camera)
    caps = load_captures(args.captures, intrinsics=args.intrinsics, depth_scale=args.depth_scale)
    check_outputs_apart(
        [
            ("--out", out),
            ("--out", out.with_name(f"{out.stem}_pattern.png")),
            ("--out", out.with_name(f"{out.stem}_pattern_seen.png")),
            ("--report", report),
            ("--json-out", json_out),
            ("--renders", renders),
        ],
        _capture_inputs(args.captures, caps, args.intrinsics)
        + [("--camera", args.camera if Path(args.camera).is_file() else None)],
    )
    name = args.name or out.stem
    t0 = time.perf_counter()

    def say(s):
        if not args.quiet:
            print(f"[calibrate {time.perf_counter() - t0:6.1f} s] {s}", file=sys.stderr, flush=True)

    say(f"{len(caps)} capture(s): {', '.join(c.name for c in caps)}")
    cal = calibrate(
        caps,
        start,
        get_renderer("mitsuba"),
        name=name,
        spp=args.spp,
        threads=args.threads,
        progress=say,
        exposure=args.exposure,
        pattern=args.pattern,
    )
    try:
        return _write_calibration(args, cal, caps, start, out, report, json_out, renders, name)
    finally:
        if cal.pattern_files is not None:
            shutil.rmtree(cal.pattern_files[0].parent, ignore_errors=True)


def _write_calibration(args, cal, caps, start, out, report, json_out, renders, name) -> int:
    import yaml

    worse = cal.worse()
    if worse and args.strict:
        print(
            f"hiss-gen calibrate: the fitted rig matches {', '.join(worse)} worse than the start rig "
            f"{start.name!r} (--strict): nothing written",
            file=sys.stderr,
        )
        print(
            figures_table(
                {"real": cal.real.figures(), "start rig": cal.start_verify, "fitted": cal.verify}
            ),
            file=sys.stderr,
        )
        return 3
    rig = cal.rig
    if cal.pattern_files is not None:
        # the recovered pattern beside the rig file, referenced by its name (rig files look for a
        # relative pattern beside themselves)
        png, seen = (
            out.with_name(f"{out.stem}_pattern.png"),
            out.with_name(f"{out.stem}_pattern_seen.png"),
        )
        atomic_write_bytes(png, cal.pattern_files[0].read_bytes())
        atomic_write_bytes(seen, cal.pattern_files[1].read_bytes())
        rig = rig.model_copy(
            update={"projector": rig.projector.model_copy(update={"pattern": png.name})}
        )
    data = _plain(rig_to_dict(rig, calibration=calibration_record(cal)))
    header = (
        f"# Rig fitted by `hiss-gen calibrate` to {len(caps)} real capture(s) from start rig "
        f"{start.name!r}.\n# Use it wherever a camera preset is accepted: --camera {out.name}\n"
    )
    atomic_write_text(out, header + yaml.safe_dump(data, sort_keys=False, width=100))
    get_rig(str(out))  # the written file must load back (it is validated like any rig file)
    if report is not None:
        write_report(report, cal, caps, rig_path=str(out))
    summary = cal.summary()
    if json_out is not None:
        atomic_write_text(json_out, json.dumps(summary, indent=1, default=float) + "\n")
    if renders is not None:
        write_verification_renders(cal, caps, renders)
    if args.json:
        print(json.dumps(summary, indent=1, default=float))
    else:
        m = summary["matcher"]
        print(f"{out}: rig {name!r} from {len(caps)} capture(s) in {summary['seconds']} s")
        print(
            f"matcher (right of the sensor's {m['sensor_left_band_px']} px band): agree within 1 px "
            f"{m['before']['agree_1px']:.3f} -> {m['after']['agree_1px']:.3f}, hole IoU "
            f"{m['before']['hole_iou']:.3f} -> {m['after']['hole_iou']:.3f} "
            f"(plain SGBM {m['plain_sgbm']['agree_1px']:.3f} / {m['plain_sgbm']['hole_iou']:.3f})"
        )
        print(
            figures_table(
                {
                    "real": summary["ir"]["real"],
                    "start rig": summary["ir"]["before"],
                    "fitted": summary["ir"]["verify"],
                }
            )
        )
        ncc = summary["ir"]["ncc"]
        print(
            f"pixel agreement (high-passed NCC on the sensor's valid depth): left {ncc['left']:.3f}, "
            f"held-out right {ncc['right_held_out']:.3f}"
        )
        if report is not None:
            print(f"report: {report}")
        if renders is not None:
            print(f"verification renders: {renders}")
        if summary.get("pattern"):
            pt = summary["pattern"]
            print(
                f"projector pattern recovered: {out.stem}_pattern.png ({pt['shape'][1]}x{pt['shape'][0]}, "
                f"{pt['fov_deg']:.1f} deg, {100 * pt['coverage']:.0f} % seen: {out.stem}_pattern_seen.png; "
                f"fall-off cos^{pt['falloff']:.2f})"
            )
    if worse:
        print(
            f"hiss-gen calibrate: warning: the fitted rig matches {', '.join(worse)} worse than the start "
            f"rig {start.name!r} (see the table; --strict refuses such a fit)",
            file=sys.stderr,
        )
    return 0


def _check_out_dir(path: str | None, option: str) -> Path | None:
    """An output folder: absent (created after the work) or an empty folder; its parent must
    exist and be writable. Checked before the work starts."""
    if path is None:
        return None
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{option} {p}: exists and is not a folder")
    if p.is_dir() and any(p.iterdir()):
        raise ConfigError(f"{option} {p}: folder is not empty (give a new or empty folder)")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise ConfigError(f"{option} {p}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise ConfigError(f"{option} {p}: folder {parent} is not writable")
    return p


def _capture_inputs(args_captures, captures, intrinsics=None) -> list[tuple[str, Path]]:
    """The files and folders the captures were read from, as ``(option, path)`` inputs of
    :func:`hiss_gen.io.check_outputs_apart` (a capture folder holds the real images: the
    verification renders carry the same names)."""
    ins = [("CAPTURE", Path(a)) for a in args_captures if Path(a).is_dir()]
    ins += [
        ("CAPTURE", Path(f)) for c in captures for f in (getattr(c, "files", None) or {}).values()
    ]
    return ins + [("--intrinsics", intrinsics)]


def cmd_realism(args) -> int:

    report = _check_out(args.report, "--report", (".html", ".htm"))
    caps = load_captures(args.real, intrinsics=args.intrinsics, depth_scale=args.depth_scale)
    check_outputs_apart(
        [("--report", report)],
        [("DATASET", Path(args.dataset))]
        + [
            (o.replace("CAPTURE", "--real"), p)
            for o, p in _capture_inputs(args.real, caps, args.intrinsics)
        ],
    )
    res = realism(args.dataset, caps, max_frames=args.max_frames, tol=args.tolerance)
    for w in res["warnings"]:
        print(f"hiss-gen realism: warning: {w}", file=sys.stderr)
    if report is not None:
        import html

        atomic_write_text(
            report,
            "<!doctype html><html><head><meta charset='utf-8'><title>hiss-gen realism"
            f"</title></head><body><h1>Realism: {html.escape(str(args.dataset))}</h1>"
            f"<pre>{html.escape(realism_table(res, args.tolerance))}</pre></body></html>\n",
        )
    if args.json:
        print(json.dumps(res, indent=1, default=float))
    else:
        print(f"{args.dataset}: {res['frames']} frame(s) against {len(caps)} real capture(s)")
        print(realism_table(res, args.tolerance))
    if args.strict and not res["all_within"]:
        print(
            f"hiss-gen realism: some figures are not within {100 * args.tolerance:g} % of the real ones "
            "(--strict)",
            file=sys.stderr,
        )
        return 1
    return 0


def register(sub) -> None:
    """Add ``calibrate`` and ``realism`` to the ``hiss-gen`` subparsers."""
    s = sub.add_parser(
        "calibrate",
        help="fit a rig's sensor model (matcher, IR appearance) to real captures",
        description="Fit the simulated sensor to real RealSense captures: the matcher against the "
        "sensor's own depth, the IR appearance (pattern scale, blur, ambient, exposure, noise) against "
        "the real dot statistics; writes a rig YAML that --camera accepts.",
    )
    s.add_argument(
        "captures",
        nargs="+",
        metavar="CAPTURE",
        help="capture folder (NNNN_ir_l.png, NNNN_ir_r.png, NNNN_depth.png, intrinsics.txt) or file stem",
    )
    s.add_argument("--out", required=True, help="rig YAML to write (e.g. my_sensor.yaml)")
    add_options(s, CalibrateOptions)
    add_capture_args(s)
    s.set_defaults(func=cmd_calibrate)

    s = sub.add_parser(
        "realism",
        help="a dataset's sensor figures beside real captures'",
        description="The dot statistics and raw-depth figures of a generated dataset "
        "(folder layout or shards) beside real captures', each marked within 20 %% or not.",
    )
    s.add_argument("dataset", help="dataset folder (hiss-gen render --out)")
    s.add_argument(
        "--real", nargs="+", required=True, metavar="CAPTURE", help="real capture folders or stems"
    )
    add_capture_args(s)
    add_options(s, RealismOptions)
    s.set_defaults(func=cmd_realism)
