"""Dataset-level checks and :func:`validate`: what the manifest promises (files, shards,
checksums, completeness), the frames' tasks run in worker processes, and the checks across
frames (a scene in two splits, a frame twice, a broken sensor, raw-depth failure rates per
class)."""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

import numpy as np

from hiss_gen.dataset import manifest as mf
from hiss_gen.dataset.validate.frame import DEPTH_BINS
from hiss_gen.dataset.validate.kinds import Problem, ValidationResult
from hiss_gen.dataset.validate.options import ValidateOptions
from hiss_gen.dataset.validate.sensor import SensorHealth
from hiss_gen.dataset.validate.sources import (
    TMP_RE,
    check_folder_frame,
    check_shard,
    find_folder_frames,
)
from hiss_gen.errors import HissError
from hiss_gen.format.schema import CLASS_CODES, OBJECT_CLASSES
from hiss_gen.format.shards import list_shards
from hiss_gen.dataset.validate.sensor_stats import accumulate, failure_rates, summarise


def _folder_task(root, items, opts):
    return [check_folder_frame(root, rel, sums, opts, thumb) for rel, sums, thumb in items]


def _shard_task(root, rel, sha, opts, thumb_keys):
    return check_shard(root, rel, sha, opts, thumb_keys)


def _bounded_map(pool, tasks: Iterator[tuple], limit: int) -> Iterator:
    """Submit ``(fn, *args)`` tasks with at most ``limit`` in flight; yield results as done."""
    pending = set()
    for t in tasks:
        pending.add(pool.submit(*t))
        if len(pending) >= limit:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                yield fut.result()
    while pending:
        done, pending = wait(pending, return_when=FIRST_COMPLETED)
        for fut in done:
            yield fut.result()


class _Stats:
    """Streaming accumulator of the per-frame statistics."""

    def __init__(self, opts: ValidateOptions | None = None):
        self.sensor = SensorHealth(opts or ValidateOptions())
        self.fail_healthy = np.zeros((4, 3), np.int64)
        """``fail`` over the frames whose IR is neither saturated nor black ([hole_rate] judges these)"""
        self.depth_hist = np.zeros(len(DEPTH_BINS) - 1, np.int64)
        self.class_pixels = np.zeros(4, np.int64)
        self.holes = np.zeros((4, 2), np.int64)
        self.fail = np.zeros((4, 3), np.int64)
        self.raw: dict = {}
        self.recipes: dict[str, int] = {}
        self.splits: dict[str, dict] = {}
        self.classes = {c: {"objects": 0, "frames": 0} for c in OBJECT_CLASSES}
        self.mad: list[float] = []
        self.ncc: list[float] = []
        self.photo_skipped = 0
        self.depth_oor = self.depth_valid = 0
        self.cameras: dict[str, dict] = {}
        self.scene_splits: dict[str, set] = {}
        self.frame_keys: dict[tuple, list[str]] = {}
        self.scenes_counted: set = set()
        self.seen: set = set()

    def add(self, r: dict) -> bool:
        """Record a checked frame; statistics count each (scene, view) once even when both
        layouts hold it. Returns True when the frame was new."""
        s, info = r["stats"], r["info"]
        sid = info.get("scene_id")
        if sid is not None:
            self.frame_keys.setdefault((r["layout"], sid, info.get("view")), []).append(r["where"])
            self.scene_splits.setdefault(sid, set()).add(info["split"])
            if (sid, info.get("view")) in self.seen:
                return False
            self.seen.add((sid, info.get("view")))
        if "depth_hist" in s:
            self.depth_hist += np.asarray(s["depth_hist"], np.int64)
            self.depth_oor += s["depth_out_of_range"]
            self.depth_valid += s["depth_valid"]
        if "class_pixels" in s:
            self.class_pixels += np.asarray(s["class_pixels"], np.int64)
        if "holes" in s:
            self.holes += np.asarray(s["holes"], np.int64)
        broken_ir = self.sensor.add(r["where"], s)
        if "fail" in s:
            self.fail += np.asarray(s["fail"], np.int64)
            if not broken_ir:
                self.fail_healthy += np.asarray(s["fail"], np.int64)
        if "raw" in s:
            accumulate(self.raw, s["raw"])
        if "photometric_mad" in s:
            self.mad.append(float(s["photometric_mad"]))
            self.ncc.append(float(s["photometric_ncc"]))
        self.photo_skipped += int(s.get("photometric_skipped", 0))
        if sid is None:
            return True
        self.recipes[info["recipe"]] = self.recipes.get(info["recipe"], 0) + 1
        sp = self.splits.setdefault(info["split"], {"frames": 0, "scenes": set()})
        sp["frames"] += 1
        sp["scenes"].add(sid)
        for c, n in info["objects"].items():
            self.classes[c]["frames"] += int(n > 0)
            if sid not in self.scenes_counted:
                self.classes[c]["objects"] += n
        self.scenes_counted.add(sid)
        cam = info.get("camera") or {}
        ck = json.dumps(cam, sort_keys=True)
        if ck not in self.cameras:
            self.cameras[ck] = {**cam, "frames": 0}
        self.cameras[ck]["frames"] += 1
        return True

    def to_json(self) -> dict:
        names = tuple(CLASS_CODES)
        tot = max(1, int(self.class_pixels.sum()))
        return {
            "depth_hist": {"edges_m": DEPTH_BINS.tolist(), "counts": self.depth_hist.tolist()},
            "depth_outside_camera_range_frac": self.depth_oor / self.depth_valid
            if self.depth_valid
            else 0.0,
            "class_pixel_frac": {n: int(self.class_pixels[i]) / tot for i, n in enumerate(names)},
            "raw_hole_rate": {
                n: (int(self.holes[i, 1]) / int(self.holes[i, 0]) if self.holes[i, 0] else None)
                for i, n in enumerate(names)
            },
            # hole, or raw depth off the GT by more than failure_rel of it, right of the left band
            "raw_failure_rate": failure_rates(self.fail.tolist()),
            "raw_failure_pixels": {n: int(self.fail[i, 0]) for i, n in enumerate(names)},
            "raw": {
                k: {
                    kk: (None if isinstance(vv, float) and np.isnan(vv) else vv)
                    for kk, vv in v.items()
                }
                for k, v in summarise(self.raw).items()
            },
            "recipes": dict(sorted(self.recipes.items())),
            "splits": {
                k: {"frames": v["frames"], "scenes": len(v["scenes"])}
                for k, v in sorted(self.splits.items())
            },
            "classes": self.classes,
            "photometric_mad": {
                "median": float(np.median(self.mad)) if self.mad else None,
                "max": float(np.max(self.mad)) if self.mad else None,
                "frames": len(self.mad),
            },
            "photometric_ncc": {
                "median": float(np.median(self.ncc)) if self.ncc else None,
                "min": float(np.min(self.ncc)) if self.ncc else None,
                "frames": len(self.ncc),
                "skipped": self.photo_skipped,
            },
            "cameras": list(self.cameras.values()),
            "sensor": self.sensor.to_json(),
        }


def failure_rate_problems(rates: dict, pixels, opts: ValidateOptions) -> list[Problem]:
    """[hole_rate] warnings: T or S raw depth not failing clearly more often than D (failure =
    hole or more than ``opts.failure_rel`` off; ``rates`` per class name, ``pixels`` judged per
    class code). On a real D415 at tabletop range glass and metal fail several times as often as
    diffuse surfaces."""
    d = rates.get("D")
    if d is None or pixels[CLASS_CODES["D"]] < opts.failure_min_pixels:
        return []
    need = max(opts.failure_ratio * d, d + opts.failure_margin)
    out = []
    for c, name in (("T", "transparent"), ("S", "specular")):
        r = rates.get(c)
        if r is not None and pixels[CLASS_CODES[c]] >= opts.failure_min_pixels and r < need:
            out.append(
                Problem(
                    "hole_rate",
                    c,
                    f"raw-depth failure rate (hole or > {opts.failure_rel:.0%} off) of "
                    f"{name} ({r:.3f}) is not clearly above diffuse ({d:.3f}; want >= {need:.3f}, "
                    f"{opts.failure_ratio:g}x); views too far for see-through/mirror errors to "
                    f"exceed {opts.failure_rel:.0%}? (try --view-profile tabletop)",
                )
            )
    return out


class _Promises:
    """What ``manifest.json`` promises: checksums per folder frame and per shard, failed scenes."""

    def __init__(self):
        self.frame_sums: dict[str, dict[str, str]] = {}
        self.shard_sums: dict[str, str] = {}
        self.failed_idx: set = set()


def manifest_problems(
    man, root: Path, folder_frames: list[str], shard_files: list[str], opts: ValidateOptions
) -> tuple[list[Problem], _Promises]:
    """[failed_scene], [missing_file], [unlisted] and [incomplete] from the manifest ``man`` (a
    :class:`hiss_gen.dataset.manifest.Manifest`) against what is on disk; and the checksums the
    frame and shard tasks compare with."""
    problems: list[Problem] = []
    pr = _Promises()
    layout = man.data.get("layout", "hiss")
    for s in man.failed_scenes():
        pr.failed_idx.add(s["index"])
        problems.append(
            Problem(
                "failed_scene",
                f"scene {s['index']}",
                f"{s.get('recipe')} seed {s.get('seed')}: {s.get('error')}",
            )
        )
    if layout in ("hiss", "both"):
        for _, f in man.frames():
            for rel, sha in f.get("files", {}).items():
                pre = rel.rsplit("/", 1)
                pr.frame_sums.setdefault(f"{pre[0]}/{pre[1].split('_', 1)[0]}", {})[rel] = sha
    for sh in man.data.get("shards", []):
        pr.shard_sums[sh["path"]] = sh["sha256"]
    for rel in sorted(set(pr.frame_sums) - set(folder_frames)):
        missing = sorted(r for r in pr.frame_sums[rel] if not (root / r).is_file())
        if missing:
            problems.append(
                Problem(
                    "missing_file",
                    f"{rel}_meta.json" if f"{rel}_meta.json" in missing else missing[0],
                    f"frame listed in manifest.json is missing {len(missing)} files: "
                    + ", ".join(Path(m).name for m in missing[:4]),
                )
            )
    for rel in sorted(set(pr.shard_sums) - set(shard_files)):
        problems.append(Problem("missing_file", rel, "shard listed in manifest.json is missing"))
    for rel in shard_files:
        if rel not in pr.shard_sums:
            problems.append(Problem("unlisted", rel, "shard not in manifest.json"))
    planned = int(man.data.get("planned_scenes") or 0)
    expected = max(planned, 1 + max(man.scenes, default=-1))
    missing_scenes = [i for i in range(expected) if i not in man.scenes]
    if missing_scenes:
        problems.append(
            Problem(
                "incomplete",
                str(root / mf.MANIFEST),
                f"incomplete: {len(missing_scenes)} scenes missing of {expected} "
                f"(e.g. index {missing_scenes[0]}); resume the run with the same command",
                strict=opts.strict,
            )
        )
    return problems, pr


def _thumbnail_picks(
    man, folder_frames: list[str], shard_files: list[str], n: int
) -> tuple[set, dict]:
    """The frames of the contact sheet, ``n`` spread evenly: folder frame indices, or per shard
    the sample keys (the manifest lists them; without one, the first sample of the first shards)."""
    if folder_frames:
        return set(
            np.linspace(0, len(folder_frames) - 1, min(n, len(folder_frames))).astype(int).tolist()
        ), {}
    if not shard_files:
        return set(), {}
    if man is None:
        return set(), {rel: None for rel in shard_files[:n]}
    keys = [k for sh in man.data.get("shards", []) for k in sh.get("keys", [])]
    pick = (
        set(np.linspace(0, len(keys) - 1, min(n, len(keys))).astype(int).tolist())
        if keys
        else set()
    )
    return set(), {
        sh["path"]: {k for k in sh.get("keys", []) if keys.index(k) in pick}
        for sh in man.data.get("shards", [])
    }


def cross_frame_problems(stats: _Stats, st: dict, opts: ValidateOptions) -> list[Problem]:
    """[split_overlap], [duplicate], the broken-sensor errors ([ir_saturated], [ir_black],
    [raw_holes]) and [hole_rate] over all checked frames.

    [hole_rate] compares the classes over the frames with working IR only, and not at all when
    [raw_holes] fires: with diffuse raw depth failing on most pixels no class can fail "clearly
    more often", and its hint (views too far) would mislead."""
    problems = []
    for sid, splits in sorted(stats.scene_splits.items()):
        if len(splits) > 1:
            problems.append(
                Problem("split_overlap", sid, f"scene {sid} is in splits {sorted(splits)}")
            )
    for (layout, sid, view), wheres in sorted(stats.frame_keys.items(), key=lambda kv: str(kv[0])):
        if len(wheres) > 1:
            problems.append(
                Problem(
                    "duplicate",
                    wheres[1],
                    f"frame {sid}/{view} stored {len(wheres)} times: {', '.join(wheres[:3])}",
                )
            )
    problems += stats.sensor.problems()
    if stats.sensor.raw_holes_broken:
        return problems
    return problems + failure_rate_problems(
        failure_rates(stats.fail_healthy.tolist()), stats.fail_healthy[:, 0], opts
    )


def _run_tasks(tasks: Iterator[tuple], n_items: int, workers: int, consume, progress: bool) -> None:
    """Run ``(fn, *args)`` tasks in this process (``workers`` <= 1) or a spawn pool, handing each
    result to ``consume``; a transient progress bar over ``n_items`` when ``progress``."""
    bar = task = None
    if progress:
        from rich.progress import Progress

        bar = Progress(transient=True)
        bar.start()
        task = bar.add_task("validating", total=n_items)

    def done(out):
        consume(out)
        if bar:
            bar.advance(task, len(out) if isinstance(out, list) else 1)

    try:
        if workers <= 1 or n_items <= 2:
            for t in tasks:
                done(t[0](*t[1:]))
        else:
            import multiprocessing as mp

            with ProcessPoolExecutor(
                max_workers=workers, mp_context=mp.get_context("spawn")
            ) as pool:
                for out in _bounded_map(pool, tasks, 2 * workers):
                    done(out)
    finally:
        if bar:
            bar.stop()


def validate(root, opts: ValidateOptions | None = None, progress: bool = False) -> ValidationResult:
    """Validate the dataset at ``root`` (folder layout, shards, or both, with or without a
    manifest). Returns a :class:`ValidationResult`; ``result.ok`` is True when there are no errors."""
    opts = opts or ValidateOptions()
    root = Path(root)
    if not root.is_dir():
        raise HissError(f"{root}: not a folder")
    problems: list[Problem] = []
    man = None
    try:
        man = mf.load(root)
    except mf.ManifestUnreadable as e:  # as if missing: a warning that says what is not verified
        problems.append(
            Problem(
                "no_manifest",
                str(root / mf.MANIFEST),
                f"{e}: checksums not verified (and whether scenes are missing is unknown)",
                strict=opts.strict,
            )
        )
    except mf.ManifestError as e:
        problems.append(Problem("manifest", str(root / mf.MANIFEST), str(e)))
    shards_dir = root / "shards" if (root / "shards").is_dir() else root
    shard_files = [p.relative_to(root).as_posix() for p in list_shards(shards_dir)]
    folder_frames = find_folder_frames(root) if shards_dir != root or not shard_files else []
    layouts = (["hiss"] if folder_frames else []) + (["shards"] if shard_files else [])
    res = ValidationResult(str(root), layouts)

    # what the manifest promises
    promised = _Promises()
    if man is not None:
        mp_, promised = manifest_problems(man, root, folder_frames, shard_files, opts)
        problems += mp_
        forced = man.data.get("forced")
        if forced:
            n = forced.get("errors", "?") if isinstance(forced, dict) else "?"
            first = forced.get("first", "") if isinstance(forced, dict) else ""
            problems.append(
                Problem(
                    "forced",
                    str(root / mf.MANIFEST),
                    f"packed with --force past {n} validation errors (first: {first}); "
                    "the checksums were recorded after them, so they do not vouch for "
                    "these frames: re-render the damaged frames, then pack again",
                )
            )
    elif (folder_frames or shard_files) and not any(
        p.kind in ("manifest", "no_manifest") for p in problems
    ):
        problems.append(
            Problem(
                "no_manifest",
                str(root / mf.MANIFEST),
                "no manifest: checksums not verified (and whether scenes are missing is unknown)",
                strict=opts.strict,
            )
        )
    for p in sorted(root.rglob("*")):
        if p.is_file() and TMP_RE.search(p.name):
            problems.append(
                Problem(
                    "temp_file", p.relative_to(root).as_posix(), "leftover of an interrupted write"
                )
            )

    # the frames, in worker tasks
    thumbs_at, shard_thumb_keys = _thumbnail_picks(man, folder_frames, shard_files, opts.thumbnails)

    def tasks():
        items = []
        for i, rel in enumerate(folder_frames):
            sums = promised.frame_sums.get(rel) if man is not None and promised.frame_sums else None
            items.append((rel, sums, i in thumbs_at))
            if len(items) >= opts.chunk:
                yield (_folder_task, str(root), items, opts)
                items = []
        if items:
            yield (_folder_task, str(root), items, opts)
        for rel in shard_files:
            tk = shard_thumb_keys.get(rel, set())
            yield (
                _shard_task,
                str(root),
                rel,
                promised.shard_sums.get(rel),
                opts,
                tk if tk is not None else _FirstKey(),
            )

    stats = _Stats(opts)
    thumbs: list[tuple[str, np.ndarray]] = []
    listed_layout = man is not None and man.data.get("layout") in ("hiss", "both")
    unlisted_frames = set(folder_frames) - set(promised.frame_sums) if listed_layout else set()

    def consume(out):
        frames = out if isinstance(out, list) else out["frames"]
        if isinstance(out, dict):
            problems.extend(out["problems"])
        for r in frames:
            si = r["info"].get("scene_index")
            if si in promised.failed_idx and r["layout"] == "hiss":
                continue  # partial frames of a failed scene: reported as failed_scene
            problems.extend(r["problems"])
            if r["where"] in unlisted_frames:
                problems.append(
                    Problem("unlisted", f"{r['where']}_meta.json", "frame not in manifest.json")
                )
            res.frames += int(stats.add(r))
            res.checked += 1
            if r.get("thumb") is not None and len(thumbs) < opts.thumbnails:
                thumbs.append((r["where"], r["thumb"]))

    n_items = len(folder_frames) + len(shard_files)
    workers = opts.workers or os.cpu_count() or 1
    # a reader process costs ~1 s to start: only worth it for ~100 frames (or a few shards) each
    workers = max(
        1, min(workers, (len(folder_frames) + 50 * len(shard_files)) // opts.min_frames_per_worker)
    )
    _run_tasks(tasks(), n_items, workers, consume, progress)

    # across frames
    st = stats.to_json()
    problems += cross_frame_problems(stats, st, opts)
    if not folder_frames and not shard_files:
        problems.append(
            Problem("missing_file", str(root), "no frames (*_meta.json) and no shards found")
        )
    res.problems = sorted(problems, key=lambda p: (p.severity != "error", p.kind, p.where))
    res.stats = st
    res.thumbnails = sorted(thumbs)
    if man is not None:
        res.stats["manifest"] = {
            "layout": man.data.get("layout"),
            "counts": man.recount(),
            "config_hash": man.data.get("config_hash"),
        }
    return res


class _FirstKey:
    """Thumbnail selector for shards without a manifest: the first sample of the shard."""

    def __init__(self):
        self.used = False

    def __contains__(self, key) -> bool:
        if self.used:
            return False
        self.used = True
        return True
