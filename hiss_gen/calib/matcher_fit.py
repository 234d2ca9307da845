"""Fit the rig's matcher (:class:`hiss_gen.spec.MatcherConfig`) to a real sensor: run it on the
real IR pairs and compare with the sensor's own depth.

Scores (per capture, pooled by pixel counts):

* ``agree_1px``: fraction of the pixels both call valid where |our disparity - the sensor's|
  <= 1 px;
* ``hole_iou``: intersection over union of the two hole masks (0 = no depth), on the columns
  right of the sensor's own left band (the band is fitted separately, and counting it would
  reward any matcher with a band);
* ``valid_ours`` / ``valid_sensor``: valid fractions right of the sensor's band.

The objective is ``agree_1px + hole_iou`` (both in [0, 1]). Search: the left band is measured
from the sensor's depth (the first column at least half valid), the disparity range from the
sensor's disparities; then a stated coordinate search: each parameter in turn over its candidate
list (:data:`CANDIDATES`), keeping a change only when it raises the objective, for
``rounds`` passes or until a pass changes nothing. Deterministic; every evaluation is logged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hiss_gen.sensor.stereo import raw_disparity, sgbm_params
from hiss_gen.spec import MatcherConfig, StereoRig

#: Candidate values per matcher field, in search order (the range fields are added per fit).
CANDIDATES: dict[str, tuple] = {
    "block_size": (3, 5, 7, 9, 11),
    "uniqueness_ratio": (0, 5, 10, 15, 20, 25, 30),
    "p1_factor": (2.0, 4.0, 8.0, 16.0),
    "p2_factor": (16.0, 32.0, 64.0, 128.0),
    "texture_threshold": (0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0),
    "disp12_max_diff": (-1, 0, 1, 2, 4),
    "speckle_window_size": (0, 25, 50, 100, 200, 400),
    "speckle_range": (1, 2, 4, 8),
    "median": (0, 3, 5),
    "mode": ("sgbm", "hh"),
}


@dataclass
class MatcherScores:
    agree_1px: float
    hole_iou: float
    valid_ours: float
    valid_sensor: float

    @property
    def objective(self) -> float:
        return self.agree_1px + self.hole_iou

    def to_dict(self) -> dict:
        return {
            "agree_1px": self.agree_1px,
            "hole_iou": self.hole_iou,
            "valid_ours": self.valid_ours,
            "valid_sensor": self.valid_sensor,
            "objective": self.objective,
        }


@dataclass
class MatcherFit:
    config: MatcherConfig
    before: MatcherScores
    after: MatcherScores
    plain_sgbm: MatcherScores
    sensor_band: int
    per_capture: list[dict] = field(default_factory=list)
    evaluations: int = 0
    trace: list[dict] = field(default_factory=list)


def sensor_band(disps, min_valid: float = 0.5) -> int:
    """Width (px) of the sensor's blank left band: the first column whose valid fraction, over
    all rows of all ``disps`` ((H, W) arrays, 0 = hole), reaches ``min_valid``."""
    frac = np.mean(np.concatenate([np.asarray(d) > 0 for d in disps], axis=0), axis=0)
    ok = np.nonzero(frac >= min_valid)[0]
    return int(ok[0]) if len(ok) else 0


def _counts(ours: np.ndarray, real: np.ndarray, band: int) -> np.ndarray:
    """[agree, both_valid, hole_and, hole_or, ours_valid, sensor_valid, pixels] right of band."""
    o, r = ours[:, band:], real[:, band:]
    ov, rv = o > 0, r > 0
    both = ov & rv
    agree = int((np.abs(o[both] - r[both]) <= 1.0).sum())
    return np.array(
        [
            agree,
            int(both.sum()),
            int((~ov & ~rv).sum()),
            int((~ov | ~rv).sum()),
            int(ov.sum()),
            int(rv.sum()),
            o.size,
        ],
        dtype=np.float64,
    )


def _scores(c: np.ndarray) -> MatcherScores:
    agree, both, h_and, h_or, ov, rv, n = c
    return MatcherScores(
        agree_1px=agree / both if both else 0.0,
        hole_iou=h_and / h_or if h_or else 1.0,
        valid_ours=ov / n if n else 0.0,
        valid_sensor=rv / n if n else 0.0,
    )


def score_matcher(
    pairs, rig: StereoRig, config: MatcherConfig, band: int
) -> tuple[MatcherScores, list[dict]]:
    """Pooled and per-capture scores of ``config`` on ``pairs`` (``(ir_l, ir_r, sensor_disp)``
    tuples of (H, W) arrays)."""
    total = np.zeros(7)
    per = []
    for ir_l, ir_r, real in pairs:
        c = _counts(raw_disparity(ir_l, ir_r, rig, config), real, band)
        total += c
        per.append(_scores(c).to_dict())
    return _scores(total), per


def plain_sgbm_config() -> MatcherConfig:
    """OpenCV SGBM as SENSORS.md's baseline: 96 disparities from 0, block 5, P1/P2 = 8/32 x
    block^2, uniqueness 10, speckle 100/2, left-right check 1, no texture threshold."""
    return MatcherConfig(
        num_disparities=96,
        min_disparity=0,
        block_size=5,
        uniqueness_ratio=10,
        speckle_window_size=100,
        speckle_range=2,
        texture_threshold=0.0,
    )


def _range_candidates(disps, fxb: float) -> dict[str, tuple]:
    """min_disparity and num_disparities candidates covering the sensor's disparities."""
    d = np.concatenate([np.asarray(x)[np.asarray(x) > 0] for x in disps])
    lo, hi = np.percentile(d, [0.5, 99.5]) if d.size else (1.0, 64.0)
    mins = sorted(
        {
            0,
            max(0, int(math.floor(lo)) - 8),
            max(0, int(math.floor(lo)) - 2),
            int(math.floor(fxb / 5.0)),
        }
    )
    nums = sorted(
        {n for n in (64, 96, 128, 160, 192, 256) if n >= min(256, hi - min(mins) + 2)} | {128}
    )
    return {"min_disparity": tuple(mins), "num_disparities": tuple(nums)}


def fit_matcher(
    pairs, rig: StereoRig, start: MatcherConfig | None = None, rounds: int = 2, progress=None
) -> MatcherFit:
    """Fit the matcher to ``pairs`` (``(ir_l, ir_r, sensor_disp)``) by the coordinate search of
    the module docstring, starting from ``start`` (default ``rig.matcher``). ``progress``: a
    callable(str) told of each accepted change."""
    pairs = list(pairs)
    start = start if start is not None else rig.matcher
    band = sensor_band([p[2] for p in pairs])
    before, _ = score_matcher(pairs, rig, start, band)
    plain, _ = score_matcher(pairs, rig, plain_sgbm_config(), band)
    cands = dict(_range_candidates([p[2] for p in pairs], rig.fxb))
    cands["left_band"] = tuple(sorted({max(0, band + k) for k in (-8, -4, -2, 0, 2, 4, 8)}))
    cands.update(CANDIDATES)
    # the band is a measurement: start from it
    best = start.model_copy(update={"left_band": band, "blank_left_band": True})
    best_s, _ = score_matcher(pairs, rig, best, band)
    trace = [{"step": "start", "config": _diff(best), "objective": best_s.objective}]
    n_eval = 3
    cache: dict[str, float] = {best.model_dump_json(): best_s.objective}
    for r in range(rounds):
        changed = False
        for name, values in cands.items():
            for v in values:
                if getattr(best, name) == v:
                    continue
                cand = best.model_copy(update={name: v})
                p = sgbm_params(rig, cand)
                if p["pad"] < 0 or p["numDisparities"] % 16:
                    continue
                key = cand.model_dump_json()
                if key in cache:
                    continue
                s, _ = score_matcher(pairs, rig, cand, band)
                cache[key] = s.objective
                n_eval += 1
                if s.objective > best_s.objective + 1e-6:
                    best, best_s, changed = cand, s, True
                    trace.append(
                        {
                            "step": f"round {r + 1}: {name} = {v}",
                            "objective": s.objective,
                            "agree_1px": s.agree_1px,
                            "hole_iou": s.hole_iou,
                        }
                    )
                    if progress:
                        progress(
                            f"matcher: {name} = {v} -> agree {s.agree_1px:.3f}, IoU {s.hole_iou:.3f}"
                        )
        if not changed:
            break
    after, per = score_matcher(pairs, rig, best, band)
    return MatcherFit(
        config=best,
        before=before,
        after=after,
        plain_sgbm=plain,
        sensor_band=band,
        per_capture=per,
        evaluations=n_eval,
        trace=trace,
    )


def _diff(cfg: MatcherConfig) -> dict:
    """The fields of ``cfg`` that differ from the defaults."""
    return cfg.model_dump(exclude_defaults=True)
