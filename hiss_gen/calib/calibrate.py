"""``hiss-gen calibrate``: fit a rig's sensor model to real captures and write it as a rig YAML.

Reading order of :func:`calibrate`: load and check the captures (one resolution) -> the start
rig (a preset or rig file) with the captures' own intrinsics and baseline -> real IR statistics
per capture and pooled -> matcher fit on the real pairs against the sensor's depth -> IR
appearance fit on relief renders of the captures' geometry -> a verification render of every
relief with the fitted rig through the ordinary render path, at the nominal per-frame lighting
(:func:`verification_settings`) -> the rig YAML (fitted values, the captures' checksums, the
scores) and, optionally, the HTML report and JSON.
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hiss_gen.calib.appearance_fit import (
    AppearanceFit,
    fit_appearance,
    relief_scene,
    target_figures,
)
from hiss_gen.format.capture import Capture
from hiss_gen.calib.matcher_fit import MatcherFit, fit_matcher
from hiss_gen.calib.pattern_recovery import RecoveredPattern, recover_pattern, write_pattern
from hiss_gen.errors import ConfigError
from hiss_gen.format.codecs import write_png
from hiss_gen.format.realsense import write_depth_png
from hiss_gen.render.settings import RenderSettings
from hiss_gen.sensor.cameras import rescale_rig
from hiss_gen.sensor import raw_depth
from hiss_gen.sensor.ir_stats import (
    ABS_TOLERANCE,
    ALL_KEYS,
    DotStats,
    STAT_LABELS,
    compare,
    dot_stats,
    pool,
)
from hiss_gen.spec import CameraIntrinsics, StereoRig


@dataclass
class Calibration:
    """Everything a calibration measured and fitted (the YAML, report and JSON come from it)."""

    rig: StereoRig
    start_rig: StereoRig
    real: DotStats
    real_per_capture: list[dict]
    matcher: MatcherFit
    appearance: AppearanceFit
    verify: dict[str, float]  # statistics of verification renders with the fitted rig
    verify_images: list[np.ndarray] = field(default_factory=list)
    captures: list[dict] = field(default_factory=list)
    seconds: float = 0.0
    start_verify: dict[str, float] = field(
        default_factory=dict
    )  # the start rig's, rendered the same way
    verify_right: list[np.ndarray] = field(default_factory=list)
    verify_raw_depth: list[np.ndarray] = field(default_factory=list)
    ncc: dict[str, float] = field(default_factory=dict)  # pixel agreement, left and held-out right
    pattern: RecoveredPattern | None = None  # the projector pattern recovered from the captures
    pattern_files: tuple[Path, Path] | None = None  # (pattern PNG, seen mask PNG) in a temp folder

    def worse(self, tol: float = 0.02) -> list[str]:
        """Figures the fitted rig matches worse than the start rig (by more than ``tol`` in
        |log(sim / real)|; saturation by more than half a percentage point)."""
        real = self.real.figures()
        out = []
        known = {k for k, v in compare(self.verify, real).items() if v["within"] is not None}
        for k, r in real.items():
            if k not in known:
                continue
            a, b = self.verify.get(k), self.start_verify.get(k)
            if r is None or a is None or b is None or not all(np.isfinite(v) for v in (r, a, b)):
                continue
            if k in ABS_TOLERANCE:
                if abs(a - r) > abs(b - r) + 0.005:
                    out.append(k)
                continue
            if r <= 0 or a <= 0 or b <= 0:
                continue
            if abs(math.log(a / r)) > abs(math.log(b / r)) + tol:
                out.append(k)
        return out

    def summary(self) -> dict:
        """The JSON/YAML record: inputs, scores before/after, figures real/before/after."""
        real = self.real.figures()
        return {
            "captures": self.captures,
            "start_rig": self.start_rig.name,
            "matcher": {
                "sensor_left_band_px": self.matcher.sensor_band,
                "plain_sgbm": self.matcher.plain_sgbm.to_dict(),
                "before": self.matcher.before.to_dict(),
                "after": self.matcher.after.to_dict(),
                "evaluations": self.matcher.evaluations,
                "search": self.matcher.trace,
            },
            "ir": {
                "real": real,
                "real_per_capture": self.real_per_capture,
                "before": self.start_verify or self.appearance.before,
                "fit": self.appearance.after,
                "verify": self.verify,
                "within_20pct_before": _within(self.start_verify or self.appearance.before, real),
                "within_20pct_after": _within(self.verify, real),
                "worse_than_start": self.worse(),
                "ncc": self.ncc,
                "exposure": self.rig.ir_model.exposure,
                "renders": self.appearance.renders,
                "evaluations": self.appearance.evaluations,
                "search": self.appearance.trace,
            },
            "pattern": None if self.pattern is None else self.pattern.summary(),
            "seconds": round(self.seconds, 1),
        }


def _within(sim: dict, real: dict) -> dict:
    return {k: v["within"] for k, v in compare(sim, real).items()}


def rig_for_captures(start: StereoRig, cap: Capture, name: str) -> StereoRig:
    """``start`` with the capture's left IR intrinsics and baseline (the user's own unit) and its
    colour camera scaled uniformly by the width ratio (square pixels kept, for any aspect).

    The renderers need square pixels: a unit whose fx and fy differ by under 1 % (factory
    calibrations often do, by a fraction of a pixel) renders with fy = fx; more is refused."""
    i = cap.intr
    if abs(i.fy / i.fx - 1.0) > 0.01:
        raise ConfigError(
            f"{i.source}: fx = {i.fx:g} and fy = {i.fy:g} differ by more than 1 %; the "
            "renderers model square pixels, so this camera cannot be simulated as it is"
        )
    ir = CameraIntrinsics(width=i.width, height=i.height, fx=i.fx, fy=i.fx, cx=i.cx, cy=i.cy)
    c = start.color
    s = i.width / start.ir.width
    color = CameraIntrinsics(
        width=max(1, round(c.width * s)),
        height=max(1, round(c.height * s)),
        fx=c.fx * s,
        fy=c.fx * s,
        cx=(c.cx + 0.5) * s - 0.5,
        cy=(c.cy + 0.5) * s - 0.5,
    )
    return start.model_copy(
        update={"name": name, "ir": ir, "baseline": float(i.baseline), "color": color}
    )


def verification_settings(settings: RenderSettings, ir_model) -> RenderSettings:
    """``settings`` with the per-frame lighting draws at their centre: projector at its rated
    power, lamps where the scene puts them (no placement jitter), the ambient ratio at the middle
    of ``ir_model``'s (the fitted) range. The appearance fit matches the real figures under these
    conditions, so the verification renders check the fitted sensor, not the draws.

    Why: the dataset's per-frame variations scale a frame's IR background (projector power x0.7
    to x1.3, ambient +-15 %, lamp placement a few %); with one frame per capture the median of
    three such draws decided whether the background came within 20 % of the real one. Measured
    on the hidden-sensor captures of ``tests/calib`` (capture and verification seeds shifted by
    0 to 5): with the draws, verification / real background 1.07 to 1.26 (4 of 6 over 1.2) with
    lamps jittered per frame and 0.71 to 1.08 with lamps placed per scene; at the centre 0.998
    to 1.004 (6 runs: 5 with lamps per scene, 1 per frame)."""
    amb = float(np.mean(ir_model.ambient))
    return settings.model_copy(
        update={
            "projector_power": (1.0, 1.0),
            "light_position_jitter": 0.0,
            "ir_ambient": (amb, amb),
        }
    )


class _Stages:
    """Progress by stage with an estimate of the time left: each stage's share of a calibration's
    time (:data:`STAGE_SHARE`, measured on 640x360 and 1280x720 captures) scales the time taken
    so far."""

    def __init__(self, say):
        self.say, self.t0, self.done = say, time.perf_counter(), 0.0
        self.current: str | None = None

    def __call__(self, name: str, text: str) -> None:
        if self.current is not None:
            self.done += STAGE_SHARE.get(self.current, 0.0)
        self.current = name
        spent = time.perf_counter() - self.t0
        eta = (
            f", about {spent * (1 - self.done) / self.done:.0f} s left"
            if self.done >= 0.05 and spent > 1
            else ""
        )
        self.say(f"{name}: {text}{eta}")


#: Each stage's share of a calibration's time.
STAGE_SHARE: dict[str, float] = {
    "real IR statistics": 0.01,
    "matcher": 0.3,
    "pattern": 0.04,
    "appearance": 0.4,
    "verification": 0.25,
}


#: Median nearest-dot spacing (px) below which the captures cannot show the pattern dot by dot:
#: recovery then keeps the start pattern (at 2.5 px the recovered pattern's NCC with the true one
#: is 0.74 and the fitted dot density half the real one; at 4 px, a D415 at 640x360, 0.92).
MIN_RECOVER_SPACING = 3.0


def metered_mean(ir: np.ndarray, roi: tuple[float, float]) -> float:
    """Mean grey of an (H, W) image over the auto exposure's central ``roi`` (fractions)."""
    h, w = ir.shape[:2]
    return float(
        np.mean(
            ir[
                int(round(h * roi[0])) : int(round(h * roi[1])),
                int(round(w * roi[0])) : int(round(w * roi[1])),
            ],
            dtype=np.float64,
        )
    )


def highpass_ncc(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    """NCC of two (H, W) images on ``mask`` after subtracting a sigma-4 Gaussian blur from each:
    the dots' agreement, not the shading's (SENSORS.md: the real D415's own left image warped to
    its right camera reaches 0.65)."""
    import cv2

    def hp(x):
        x = np.asarray(x, np.float32)
        return x - cv2.GaussianBlur(x, (0, 0), 4.0, borderType=cv2.BORDER_REFLECT)

    m = np.asarray(mask, bool)
    if m.sum() < 16:
        return float("nan")
    x, y = hp(a)[m].astype(np.float64), hp(b)[m].astype(np.float64)
    x -= x.mean()
    y -= y.mean()
    den = math.sqrt(float((x * x).sum() * (y * y).sum()))
    return float((x * y).sum() / den) if den > 0 else float("nan")


def _agreement_mask(cap: Capture, band: int) -> np.ndarray:
    """Pixels where a render of the capture's geometry should match the real image: the
    sensor's valid depth right of the band, away from depth edges (2 px)."""
    import cv2

    z = np.asarray(cap.depth, np.float32)
    valid = (z > 0) & np.isfinite(z)
    gy, gx = np.gradient(np.where(valid, z, 0.0))
    edge = (np.hypot(gx, gy) > 0.01) | ~valid
    keep = ~(cv2.dilate(edge.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0)
    keep[:, :band] = False
    return keep


def calibrate(
    captures: list[Capture],
    start: StereoRig,
    renderer,
    *,
    name: str = "my_sensor",
    spp: int = 16,
    threads: int | None = None,
    progress=None,
    exposure: str = "auto",
    pattern: str = "recover",
) -> Calibration:
    """Fit ``start``'s sensor model to ``captures`` (see the module docstring). ``renderer``: a
    backend from :func:`hiss_gen.render.get_renderer`; ``spp``: IR samples per pixel of the
    calibration renders (keep the dataset's, so render noise is accounted for); ``exposure``:
    ``auto`` (the captures were taken with the camera's auto exposure, its default: the fitted rig
    meters every frame to the captures' setpoint), ``manual`` (a fixed exposure was recorded:
    the dot level is fitted) or ``keep`` (the start rig's mode); ``pattern``: ``recover`` (the
    projector pattern, its field of view and fall-off recovered from the captures' left images,
    :func:`hiss_gen.calib.pattern_recovery.recover_pattern`, written to a temporary folder named in
    ``Calibration.pattern_files`` for the caller to keep) or ``keep`` (the start rig's pattern,
    its scale fitted). The right images are never used for the pattern: they are the held-out
    check (``Calibration.ncc``)."""
    if exposure not in ("auto", "manual", "keep"):
        raise ConfigError(f"exposure {exposure!r}: allowed auto, manual, keep")
    if pattern not in ("recover", "keep"):
        raise ConfigError(f"pattern {pattern!r}: allowed recover, keep")
    t0 = time.perf_counter()
    say = progress or (lambda s: None)
    sizes = {(c.ir_l.shape[1], c.ir_l.shape[0]) for c in captures}
    if len(sizes) != 1:
        raise ConfigError(
            "captures have different sizes ("
            + ", ".join(f"{w}x{h}" for w, h in sorted(sizes))
            + "); calibrate one stream resolution at a time"
        )
    w, h = next(iter(sizes))
    try:  # the start rig's pixel-sized settings (band, blur) at the captures' size
        start_px = rescale_rig(start, w, h)
    except ConfigError:  # another aspect ratio: keep them as they are
        start_px = start
    rig0 = rig_for_captures(start_px, captures[0], name)
    fxbs = [c.intr.fxb for c in captures]
    if max(fxbs) / min(fxbs) > 1.01:
        raise ConfigError(
            "captures come from different intrinsics (fx * baseline differs by more than 1 %); "
            "calibrate one camera at a time"
        )

    stage = _Stages(say)
    stage("real IR statistics", f"{len(captures)} capture(s)")
    per = [dot_stats(c.ir_l) for c in captures]
    real = pool(per)

    stage("matcher", "coordinate search against the sensor's depth")
    mfit = fit_matcher([(c.ir_l, c.ir_r, c.disparity) for c in captures], rig0, progress=say)
    rig1 = rig0.model_copy(update={"matcher": mfit.config})

    rec, files = None, None
    if pattern == "recover" and not (
        np.isfinite(real.spacing) and real.spacing >= MIN_RECOVER_SPACING
    ):
        say(
            f"pattern: kept the start rig's: the captures' dots are {real.spacing:.1f} px apart, under the "
            f"{MIN_RECOVER_SPACING:g} px a pattern can be recovered from (capture at a higher resolution)"
        )
        pattern = "keep"
    if pattern == "recover":
        stage("pattern", "the left IR images back-projected into the projector")
        # at least the start projector's field, and the camera's with a margin, so that the
        # pattern (unseen parts filled) still covers the image at other distances
        cam_fov = 2 * math.atan((rig1.ir.width / 2) / rig1.ir.fx)
        rec = recover_pattern(
            captures,
            rig1,
            fov=max(rig1.projector.fov, cam_fov + math.radians(8)),
            exclude_left_band=mfit.sensor_band,
        )
        folder = Path(tempfile.mkdtemp(prefix="hiss-gen-pattern-"))
        files = (folder / "pattern.png", folder / "pattern_seen.png")
        write_pattern(rec, files[0])
        write_png(files[1], (rec.seen * 255).astype(np.uint8))
        rig1 = rig1.model_copy(update={"projector": rec.projector(rig1.projector, files[0])})
        say(
            f"pattern: {rec.shape[1]}x{rec.shape[0]} over {math.degrees(rec.fov):.1f} deg, {100 * rec.coverage:.0f} % "
            f"seen, fall-off cos^{rec.falloff:.2f}"
        )

    stage("appearance", "relief renders of the captures' geometry")
    settings = RenderSettings(spp_ir=spp, threads=threads, seed=0)
    targets = [relief_scene(c.depth, rig1) for c in captures]
    start_model = (
        rig1.ir_model
        if exposure == "keep"
        else rig1.ir_model.model_copy(update={"exposure": exposure})
    )
    ae_mean = float(np.mean([metered_mean(c.ir_l, start_model.ae_roi) for c in captures]))
    # a recovered pattern carries its own scale: no FOV search
    afit = fit_appearance(
        targets,
        target_figures(real, ae_mean),
        rig1,
        renderer,
        settings=settings,
        start=start_model,
        progress=say,
        iterations=0 if rec is not None else 3,
    )
    proj = rig1.projector.model_copy(update={"fov": afit.fov})
    rig2 = rig1.model_copy(update={"projector": proj, "ir_model": afit.ir_model})

    stage("verification", "renders with the start and the fitted rig")
    band = mfit.sensor_band

    def verify_rig(rig, model):
        vset = verification_settings(settings, model)
        stats, left, right, raw = [], [], [], []
        for i, (scene, view) in enumerate(targets):
            out = renderer.render(
                scene.model_copy(update={"rig": rig}),
                view,
                ["ir"],
                vset.model_copy(update={"seed": 1000 + i}),
                np.random.default_rng(i),
            )
            stats.append(dot_stats(out["ir_l"]))
            left.append(out["ir_l"])
            right.append(out["ir_r"])
            raw.append(raw_depth(out["ir_l"], out["ir_r"], rig)[1])
        return pool(stats).figures(), left, right, raw

    start_fig, _, _, _ = verify_rig(
        rig0, rig0.ir_model
    )  # the start rig as given, on the captures' camera
    verify, vimgs, vright, vraw = verify_rig(rig2, afit.ir_model)
    masks = [_agreement_mask(c, band) for c in captures]
    ncc = {
        "left": float(
            np.nanmedian([highpass_ncc(v, c.ir_l, m) for v, c, m in zip(vimgs, captures, masks)])
        ),
        "right_held_out": float(
            np.nanmedian([highpass_ncc(v, c.ir_r, m) for v, c, m in zip(vright, captures, masks)])
        ),
    }
    caps = [
        {
            "name": c.name,
            "size": [c.ir_l.shape[1], c.ir_l.shape[0]],
            "sha256": c.sha256,
            "intrinsics": c.intr.source,
        }
        for c in captures
    ]
    return Calibration(
        rig=rig2,
        start_rig=start,
        real=real,
        real_per_capture=[p.to_dict() for p in per],
        matcher=mfit,
        appearance=afit,
        verify=verify,
        verify_images=vimgs,
        captures=caps,
        seconds=time.perf_counter() - t0,
        start_verify=start_fig,
        verify_right=vright,
        verify_raw_depth=vraw,
        ncc=ncc,
        pattern=rec,
        pattern_files=files,
    )


def write_verification_renders(cal: Calibration, captures: list[Capture], folder) -> list:
    """Write, per capture, the fitted rig's simulated ``{name}_ir_l.png``, ``{name}_ir_r.png`` and
    raw ``{name}_depth.png`` (16-bit millimetres, 0 = hole, as the sensor writes it) on the
    capture's geometry into ``folder`` (created), so they can be set beside the real images.
    Atomic writes; returns the paths."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for c, l_img, r_img, z in zip(
        captures, cal.verify_images, cal.verify_right, cal.verify_raw_depth
    ):
        stem = c.name.replace("/", "_").replace("\\", "_")  # "folder/NNNN" -> one flat folder
        for suffix, img in (("_ir_l.png", l_img), ("_ir_r.png", r_img)):
            write_png(out / f"{stem}{suffix}", img)
            paths.append(out / f"{stem}{suffix}")
        write_depth_png(out / f"{stem}_depth.png", z)
        paths.append(out / f"{stem}_depth.png")
    return paths


def calibration_record(cal: Calibration) -> dict:
    """The ``calibration:`` section of the written rig YAML: inputs and scores, compact."""
    s = cal.summary()
    r = lambda d: {k: (round(v, 4) if isinstance(v, float) else v) for k, v in d.items()}  # noqa: E731
    return {
        "tool": "hiss-gen calibrate",
        "start_rig": s["start_rig"],
        "captures": [{"name": c["name"], "sha256": c["sha256"]} for c in s["captures"]],
        "matcher": {
            "sensor_left_band_px": s["matcher"]["sensor_left_band_px"],
            "before": r(s["matcher"]["before"]),
            "after": r(s["matcher"]["after"]),
            "plain_sgbm": r(s["matcher"]["plain_sgbm"]),
        },
        "ir_stats": {
            "real": r(s["ir"]["real"]),
            "before": r(s["ir"]["before"]),
            "after": r(s["ir"]["verify"]),
            "worse_than_start": s["ir"]["worse_than_start"],
            "ncc": r(s["ir"]["ncc"]),
        },
    }


def format_figure(key: str, v: float) -> str:
    """A figure as a report prints it (saturation in percent, the ring frequency to 3 places)."""
    if key == "saturation":
        return f"{100 * v:.3f}%"
    if key == "ring_freq":
        return f"{v:.3f}"
    return f"{v:.2f}"


def figures_table(rows: dict[str, dict], real_key: str = "real") -> str:
    """A plain-text table of the statistics: one column per entry of ``rows``, the real figures
    first, and a within-20 % mark for every other column."""
    names = list(rows)
    lines = [f"{'figure':<40}" + "".join(f"{n:>16}" for n in names)]
    real = rows.get(real_key, {})

    for k in ALL_KEYS:
        cells = []
        for n in names:
            v = rows[n].get(k)
            txt = (
                "-"
                if v is None or (isinstance(v, float) and not math.isfinite(v))
                else format_figure(k, v)
            )
            if n != real_key and real.get(k) is not None and v is not None and math.isfinite(v):
                w = compare({k: v}, {k: real[k]})[k]["within"]
                txt += "" if w is None else " ok" if w else " !!"
            cells.append(f"{txt:>16}")
        lines.append(f"{STAT_LABELS[k]:<40}" + "".join(cells))
    return "\n".join(lines)
