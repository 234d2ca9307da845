"""Rendered frames as real captures: each frame of a dataset split written in the real-capture
layout (``NNNN_ir_l.png``, ``NNNN_ir_r.png``, 16-bit ``NNNN_depth.png`` of the simulated
sensor's raw depth, ``intrinsics.json``), so that ``d3roma-eval --real`` and ``hiss-gen
calibrate`` can be checked on frames whose ground truth is known.

    python bench/frames_to_captures.py DATASET --split test --out CAPTURES

Capture names: ``<scene>_<view>_<frame>``. Frames of one split share one camera (the
dataset's rig); the last frame's intrinsics are written.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from hiss_gen.format.capture import write_capture  # noqa: E402
from hiss_gen.format.codecs import decode_exr_single, decode_grey  # noqa: E402
from hiss_gen.errors import HissError  # noqa: E402
from hiss_gen.format.realsense import StereoIntrinsics  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset", help="a rendered dataset folder (hiss-gen render --out)")
    ap.add_argument("--split", default="test")
    ap.add_argument(
        "--out", required=True, help="folder to write the captures into (must not exist)"
    )
    a = ap.parse_args(argv)
    src, out = Path(a.dataset) / a.split, Path(a.out)
    metas = sorted(src.glob("*/*/*_meta.json"))
    if not metas:
        ap.error(f"{src}: no frames (*_meta.json under {a.split}/<scene>/<view>/)")
    if out.exists():
        ap.error(f"--out {out}: exists; give a new folder")
    # into a sibling folder renamed at the end: a bad frame leaves nothing behind
    part = out.with_name(out.name + ".partial")
    shutil.rmtree(part, ignore_errors=True)
    try:
        for p in metas:
            stem, d = p.name[: -len("_meta.json")], p.parent
            try:
                c = json.loads(p.read_text())["camera"]
                intr = StereoIntrinsics(
                    width=c["width"],
                    height=c["height"],
                    fx=c["fx"],
                    fy=c["fy"],
                    cx=c["cx"],
                    cy=c["cy"],
                    baseline=c["baseline"],
                    depth_scale=0.0001,
                )
                raw = decode_exr_single(str(d / f"{stem}_simDepthImage.exr"))
                left = decode_grey(str(d / f"{stem}_ir_l.png"))
                right = decode_grey(str(d / f"{stem}_ir_r.png"))
            except (OSError, ValueError, KeyError, TypeError, HissError) as e:
                raise HissError(
                    f"{d / stem}: not a complete frame ({type(e).__name__}: {e})"
                ) from None
            write_capture(
                part,
                f"{d.parent.name}_{d.name}_{stem}",
                left,
                right,
                np.where(np.isfinite(raw), raw, 0).astype(np.float32),
                intr,
            )
        part.rename(out)
    except HissError as e:
        shutil.rmtree(part, ignore_errors=True)
        print(f"frames_to_captures: error: {e}", file=sys.stderr)
        return 2
    except BaseException:
        shutil.rmtree(part, ignore_errors=True)
        raise
    print(f"wrote {len(metas)} captures into {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
