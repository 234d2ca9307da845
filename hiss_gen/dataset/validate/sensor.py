"""Broken-sensor checks of ``hiss-gen validate`` (errors): an over-exposed IR image
[ir_saturated], a black one [ir_black], and raw depth that is a hole on most diffuse pixels
[raw_holes].

A working sensor's IR shows the projector's dots over a dim ambient-lit background: renders
of this toolkit measured a mean of 10-36 grey levels (64x36 to 160x90; auto exposure aims at
71) with at most 1.3 % of the pixels at 255 (dot cores on near, bright surfaces), and raw depth
holes on 19-24 % of the diffuse pixels right of the band. A frame far outside that is a
sensor (rig) problem, not a property of the scene or the view, and a dataset of them is
unusable however the views are placed.

Per frame only two reductions per IR image (:func:`ir_figures`); the raw-depth figure is the
diffuse (D) row of :func:`hiss_gen.dataset.validate.sensor_stats.failure_counts` (GT depth in the camera's range,
right of the matcher's blank left band ``meta["sgbm"]["band"]``, so the band alone never counts).
:class:`SensorHealth` sums them over the frames, keeping only the few worst frames per kind, and
turns them into one problem per kind naming those frames, the measured figure and the threshold.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from hiss_gen.dataset.validate.kinds import Problem
from hiss_gen.dataset.validate.options import ValidateOptions
from hiss_gen.format.schema import CLASS_CODES

IR_KEYS = ("ir_l", "ir_r")

SATURATED_CAUSE = (
    "likely cause: IR exposure too high, or ambient IR too bright for the sensor's exposure "
    "setpoint (rig ir_model: dot_level, or ae_setpoint / exposure_range with exposure: auto; "
    "ambient), or projector power too high; the matcher finds no dots where the image is 255"
)
BLACK_CAUSE = (
    "likely cause: IR exposure too low (rig ir_model: dot_level, or ae_setpoint / exposure_range "
    "with exposure: auto), or the projector off or at ~0 power (projector.power) with no ambient IR"
)
HOLES_CAUSE = (
    "likely cause: the sensor, not the view distance: IR exposure (over-exposed or black IR), "
    "projector power, or the matcher's settings (rig matcher: texture_threshold, uniqueness_ratio, "
    "num_disparities)"
)


def ir_figures(img: np.ndarray) -> list[float]:
    """(H, W) uint8 IR image -> [fraction of pixels at 255, mean grey level]."""
    n = max(1, img.size)
    return [float(np.count_nonzero(img == 255)) / n, float(img.mean()) if img.size else 0.0]


def ir_verdict(fig: list[float], opts: ValidateOptions) -> str | None:
    """``"saturated"``, ``"black"`` or None for one image's :func:`ir_figures`."""
    if fig[0] > opts.ir_saturated_frac:
        return "saturated"
    if fig[1] < opts.ir_black_mean:
        return "black"
    return None


class _Worst:
    """The ``k`` items of largest key offered, and how many were offered."""

    def __init__(self, k: int):
        self.k = max(1, int(k))
        self.n = 0
        self._heap: list = []

    def add(self, key, item) -> None:
        self.n += 1
        entry = (key, -self.n, item)  # ties: the earlier frame ranks first
        if len(self._heap) < self.k:
            heapq.heappush(self._heap, entry)
        elif entry > self._heap[0]:
            heapq.heapreplace(self._heap, entry)

    def items(self) -> list:
        return [e[2] for e in sorted(self._heap, reverse=True)]


def _listing(items: list[tuple[str, str]], n: int) -> str:
    """``where (figure), ...`` of the worst frames, and how many more there are."""
    more = n - len(items)
    return ", ".join(f"{w} ({t})" for w, t in items) + (f" (+{more} more)" if more > 0 else "")


def _pct(x: float) -> str:
    return f"{100 * x:.1f}%"


class SensorHealth:
    """Streaming accumulator of the broken-sensor figures over distinct frames."""

    def __init__(self, opts: ValidateOptions):
        self.opts = opts
        self.ir_frames = 0
        self.saturated = _Worst(opts.list_frames)
        self.black = _Worst(opts.list_frames)
        self.sat_range = [math.inf, -math.inf]
        self.black_range = [math.inf, -math.inf]
        self.sat_max = 0.0
        self.mean_min = math.inf
        self.d_frames = 0
        self.d_pixels = 0
        self.d_holes = 0
        self.hole_frames = _Worst(opts.list_frames)
        self.hole_frames_bad_ir = 0

    def add(self, where: str, stats: dict) -> bool:
        """Record one frame's statistics (``stats["ir"]`` from :func:`ir_figures` per image,
        ``stats["fail"]`` from :func:`failure_counts`). Returns True when its IR is broken."""
        o = self.opts
        ir = stats.get("ir") or {}
        sat, black = {}, {}
        for k, fig in ir.items():
            self.sat_max = max(self.sat_max, fig[0])
            self.mean_min = min(self.mean_min, fig[1])
            v = ir_verdict(fig, o)
            if v == "saturated":
                sat[k] = fig[0]
            elif v == "black":
                black[k] = fig[1]
        if ir:
            self.ir_frames += 1
        if sat:
            worst = max(sat.values())
            self.sat_range = [
                min(self.sat_range[0], min(sat.values())),
                max(self.sat_range[1], worst),
            ]
            self.saturated.add(worst, (where, ", ".join(f"{k} {_pct(v)}" for k, v in sat.items())))
        if black:
            worst = min(black.values())
            self.black_range = [
                min(self.black_range[0], worst),
                max(self.black_range[1], max(black.values())),
            ]
            self.black.add(
                -worst, (where, ", ".join(f"{k} mean {v:.2f}" for k, v in black.items()))
            )
        fail = stats.get("fail")
        if fail is not None:
            n, holes = int(fail[CLASS_CODES["D"]][0]), int(fail[CLASS_CODES["D"]][2])
            if n > 0:
                self.d_frames += 1
                self.d_pixels += n
                self.d_holes += holes
                if holes > o.raw_hole_max * n:
                    self.hole_frames.add(
                        (round(holes / n, 3), n), (where, f"{_pct(holes / n)} of {n} px")
                    )
                    self.hole_frames_bad_ir += int(bool(sat or black))
        return bool(sat or black)

    @property
    def d_hole_rate(self) -> float | None:
        return self.d_holes / self.d_pixels if self.d_pixels else None

    @property
    def raw_holes_broken(self) -> bool:
        """True when [raw_holes] fires: diffuse raw depth a hole on more than ``raw_hole_max``."""
        r = self.d_hole_rate
        return (
            r is not None
            and self.d_pixels >= self.opts.raw_hole_min_pixels
            and r > self.opts.raw_hole_max
        )

    def problems(self) -> list[Problem]:
        o = self.opts
        out = []
        if self.saturated.n:
            items = self.saturated.items()
            lo, hi = self.sat_range
            rng = _pct(hi) if lo == hi else f"{_pct(lo)}-{_pct(hi)}"
            out.append(
                Problem(
                    "ir_saturated",
                    items[0][0],
                    f"IR over-exposed in {self.saturated.n} of {self.ir_frames} frames: {rng} of the pixels at "
                    f"255 (threshold {_pct(o.ir_saturated_frac)}); worst: {_listing(items, self.saturated.n)}; "
                    f"{SATURATED_CAUSE}",
                )
            )
        if self.black.n:
            items = self.black.items()
            lo, hi = self.black_range
            rng = f"{lo:.2f}" if lo == hi else f"{lo:.2f}-{hi:.2f}"
            out.append(
                Problem(
                    "ir_black",
                    items[0][0],
                    f"IR black in {self.black.n} of {self.ir_frames} frames: mean grey level {rng} (threshold: "
                    f"below {o.ir_black_mean:g}); darkest: {_listing(items, self.black.n)}; {BLACK_CAUSE}",
                )
            )
        if self.raw_holes_broken:
            items = self.hole_frames.items()
            also = ""
            if self.hole_frames_bad_ir:
                also = (
                    f"; {self.hole_frames_bad_ir} of these frames have over-exposed or black IR "
                    f"(see ir_saturated / ir_black)"
                )
            out.append(
                Problem(
                    "raw_holes",
                    items[0][0] if items else "D",
                    f"raw depth is a hole on {_pct(self.d_hole_rate)} of the diffuse (class D) pixels "
                    f"(threshold {_pct(o.raw_hole_max)}; {self.d_pixels} pixels with GT depth in the camera's range, "
                    f"right of the matcher's left band, in {self.d_frames} frames); {self.hole_frames.n} frames above "
                    f"{_pct(o.raw_hole_max)}, worst: {_listing(items, self.hole_frames.n)}{also}; {HOLES_CAUSE}",
                )
            )
        return out

    def to_json(self) -> dict:
        return {
            "ir_frames": self.ir_frames,
            "ir_saturated_frames": self.saturated.n,
            "ir_black_frames": self.black.n,
            "ir_saturated_frac_max": self.sat_max if self.ir_frames else None,
            "ir_mean_min": self.mean_min if self.ir_frames else None,
            # right of the matcher's left band, GT depth in the camera's range
            "raw_hole_rate_D": self.d_hole_rate,
            "raw_hole_pixels_D": self.d_pixels,
        }
