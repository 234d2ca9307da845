"""`hiss-gen validate` errors on a broken sensor: over-exposed IR [ir_saturated], black IR
[ir_black], raw depth a hole on most diffuse pixels [raw_holes]; a working one gives none.

The datasets are small synthetic runs (64x36 or 128x72, through :func:`run_dataset`, so the
manifest, checksums and shards are real). A broken frame is the synthetic frame seen by a
sensor with the wrong exposure: its IR pair scaled by a gain and clipped to 8 bits as the
camera would, and its raw depth recomputed by the real matcher from that pair."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hiss_gen.dataset.folder import frame_prefix, write_frame
from hiss_gen.dataset.manifest import frame_record, objects_per_class
from hiss_gen.dataset.validate import ValidateOptions, failure_rate_problems, validate
from hiss_gen.format.schema import OBJECT_CLASSES
from hiss_gen.run.dataset_run import RunOptions, run_dataset
from hiss_gen.run.seeds import assign_split, frame_seed, scene_seed, view_rng
from hiss_gen.run.synthetic_job import synthetic_frame, synthetic_meta
from hiss_gen.sensor import get_rig
from hiss_gen.sensor.stereo import raw_depth, sgbm_params

SPLITS = {"train": 0.6, "val": 0.2, "test": 0.2}
OPTS = ValidateOptions(workers=1, thumbnails=0, photometric_background=True)
SENSOR_KINDS = {"ir_saturated", "ir_black", "raw_holes"}
GAIN = {"saturated": 4.0, "black": 0.01}  # exposure x4: the dots and the brightest background clip


def sensor_job(job: dict) -> dict:
    """Job function (the synthetic job's contract) with a sensor fault on the frames
    ``job["faulty"]`` lists as [scene index, view] (all frames when absent):

    * ``saturated`` / ``black``: IR pair x ``GAIN`` (or ``job["gain"]``), rounded and clipped to uint8; raw depth
      from the real matcher on that pair;
    * ``holes``: IR as it is, the raw depth a hole on a random 70 % of the pixels;
    * ``band``: the raw depth a hole on every column left of a band recorded in
      ``meta["sgbm"]["band"]`` that covers 60 % of the object's columns (so 60 % of the diffuse
      pixels over the whole width), elsewhere as it is.

    meta.json carries the rig's matcher parameters (``sgbm``) as a render's does."""
    rig = get_rig("d415", resolution=tuple(job.get("resolution", (64, 36))))
    idx, base = int(job["index"]), int(job["base_seed"])
    scene_id = f"synthetic_{idx:06d}"
    obj_cls = OBJECT_CLASSES[idx % 3]
    out = Path(job["out"])
    fault, faulty = job.get("fault"), job.get("faulty")
    frames, meta = [], None
    for view in range(int(job["views"])):
        prefix = frame_prefix(out, job["split"], scene_id, "plane", view)
        meta = synthetic_meta(
            rig,
            scene_id=scene_id,
            view=view,
            split=job["split"],
            seed=frame_seed(base, idx, view),
            scene_index=idx,
            scene_seed=int(job["seed"]),
            obj_cls=obj_cls,
            config_hash=job["config_hash"],
        )
        meta["sgbm"] = sgbm_params(rig)
        f = synthetic_frame(rig, view_rng(base, idx, view), obj_cls)
        if fault and (faulty is None or [idx, view] in faulty):
            if fault in GAIN:
                for k in ("ir_l", "ir_r"):
                    f[k] = np.clip(np.rint(f[k] * job.get("gain", GAIN[fault])), 0, 255).astype(
                        np.uint8
                    )
                f["raw_disp"], f["raw_depth"] = raw_depth(f["ir_l"], f["ir_r"], rig)
            elif fault == "holes":
                hole = np.random.default_rng(idx * 100 + view).random(f["depth"].shape) < 0.7
                f["raw_disp"][hole] = 0
                f["raw_depth"][hole] = 0
            elif fault == "band":
                cols = np.flatnonzero((f["instance"] > 0).any(axis=0))
                band = int(cols[0] + round(0.6 * len(cols)))
                meta["sgbm"]["band"] = band
                f["raw_disp"][:, :band] = 0
                f["raw_depth"][:, :band] = 0
        cls = f.pop("cls")
        write_frame(prefix, f, meta)
        frames.append(frame_record(out, prefix, meta, cls))
    return {
        "index": idx,
        "scene_id": scene_id,
        "recipe": "synthetic",
        "seed": int(job["seed"]),
        "split": job["split"],
        "status": "done",
        "error": None,
        "objects": objects_per_class(meta["objects"]) if meta else {},
        "frames": frames,
    }


def build(out: Path, n=3, views=2, layout="hiss", **extra) -> Path:
    """n scenes (a S, T and D box in turn) of ``views`` frames; ``extra`` into every job."""
    jobs = [
        {
            "index": i,
            "recipe": "synthetic",
            "seed": scene_seed(0, i),
            "split": assign_split(0, i, SPLITS),
            "views": views,
            "base_seed": 0,
            "config_hash": "cfg1",
            **extra,
        }
        for i in range(n)
    ]
    opts = RunOptions(
        layout=layout, workers=1, executor="inline", progress=False, max_shard_samples=4
    )
    run_dataset(
        out,
        jobs,
        sensor_job,
        config={"synthetic": True, "views": views},
        config_hash="cfg1",
        base_seed=0,
        opts=opts,
        log=lambda s: None,
    )
    return out


def where_of(root: Path, layout: str, index: int, view: int) -> str:
    """How validate names frame (index, view): its folder prefix, or shard:key."""
    sid = f"synthetic_{index:06d}"
    split = assign_split(0, index, SPLITS)
    if layout == "hiss":
        return f"{split}/{sid}/plane/{view:04d}"
    from hiss_gen.format.shards import iter_shard

    for sh in sorted((root / "shards").glob(f"{split}-*.tar")):
        if any(k == f"{sid}/{view:03d}" for k, _ in iter_shard(sh)):
            return f"{sh.relative_to(root).as_posix()}:{sid}/{view:03d}"
    raise AssertionError("frame not in any shard")


def sensor_problems(res):
    return {p.kind: p for p in res.problems if p.kind in SENSOR_KINDS}


@pytest.mark.parametrize("layout", ["hiss", "shards"])
def test_saturated_ir_is_an_error_naming_the_frame(tmp_path, layout):
    root = build(tmp_path / "ds", layout=layout, fault="saturated", faulty=[[1, 1]])
    res = validate(root, OPTS)
    assert not res.ok
    sp = sensor_problems(res)
    p = sp["ir_saturated"]
    assert p.severity == "error" and "ir_black" not in sp
    where = where_of(root, layout, 1, 1)
    assert p.where == where
    assert "IR over-exposed in 1 of 6 frames" in p.message and where in p.message
    assert (
        "threshold 5.0%" in p.message and "exposure" in p.message and "projector power" in p.message
    )
    # the measured fraction, per image, as percentages
    frac = res.stats["sensor"]["ir_saturated_frac_max"]
    assert 0.1 < frac < 1.0 and f"{100 * frac:.1f}%" in p.message
    assert res.stats["sensor"]["ir_saturated_frames"] == 1
    # one frame of six: not a dataset whose diffuse raw depth is mostly holes
    assert "raw_holes" not in sp and "blank_image" not in res.by_kind()


@pytest.mark.parametrize("layout", ["hiss", "shards"])
def test_black_ir_is_an_error_naming_the_frames(tmp_path, layout):
    root = build(tmp_path / "ds", layout=layout, fault="black", faulty=[[0, 0], [2, 1]])
    res = validate(root, OPTS)
    sp = sensor_problems(res)
    p = sp["ir_black"]
    assert p.severity == "error" and not res.ok and "ir_saturated" not in sp
    wheres = [where_of(root, layout, 0, 0), where_of(root, layout, 2, 1)]
    assert p.where in wheres and all(w in p.message for w in wheres)
    assert "IR black in 2 of 6 frames" in p.message and "below 2" in p.message
    assert "exposure too low" in p.message and "projector off" in p.message
    assert res.stats["sensor"]["ir_mean_min"] < 1.0


def test_broken_sensor_dataset_errors_instead_of_view_distance_hint(tmp_path):
    """The reported case: every frame over-exposed, the matcher finds nothing; enough diffuse
    pixels (128x72) for the [hole_rate] comparison, whose 'views too far' hint used to be the
    only message. Now: errors, and no such hint."""
    root = build(
        tmp_path / "ds", n=6, layout="both", fault="saturated", gain=12.0, resolution=[128, 72]
    )
    res = validate(root, OPTS)
    st = res.stats
    # the fault as reported: IR nearly all 255, raw depth all holes
    assert st["sensor"]["ir_saturated_frac_max"] > 0.9 and st["raw_hole_rate"]["D"] == 1.0
    # ... on which the class comparison alone warns twice, blaming the views
    old = failure_rate_problems(
        st["raw_failure_rate"], list(st["raw_failure_pixels"].values()), OPTS
    )
    assert [p.kind for p in old] == ["hole_rate"] * 2 and all("too far" in p.message for p in old)
    kinds = res.by_kind()
    assert {"ir_saturated", "raw_holes"} <= set(kinds) and "hole_rate" not in kinds, kinds
    assert kinds["ir_saturated"] == 1  # one problem per kind, frames listed in it
    p = sensor_problems(res)["ir_saturated"]
    assert "in 12 of 12 frames" in p.message and "(+7 more)" in p.message
    h = sensor_problems(res)["raw_holes"]
    assert "100.0% of the diffuse (class D) pixels" in h.message and "threshold 50.0%" in h.message
    assert "4 of these frames have over-exposed or black IR" in h.message
    assert "too far" not in " ".join(p.message for p in res.problems)


def test_raw_holes_on_most_diffuse_pixels_is_an_error(tmp_path):
    root = build(tmp_path / "ds", fault="holes")
    res = validate(root, OPTS)
    sp = sensor_problems(res)
    assert set(sp) == {"raw_holes"} and not res.ok
    p = sp["raw_holes"]
    rate = res.stats["sensor"]["raw_hole_rate_D"]
    assert 0.6 < rate < 0.8 and f"{100 * rate:.1f}% of the diffuse (class D) pixels" in p.message
    # the worst frames: the two of scene 2 (the D box), with their own figures
    d_frames = [where_of(root, "hiss", 2, v) for v in (0, 1)]
    assert p.where in d_frames and all(w in p.message for w in d_frames)
    assert (
        "2 frames above 50.0%" in p.message
        and "matcher" in p.message
        and "projector power" in p.message
    )


def test_the_matcher_band_alone_never_triggers_raw_holes(tmp_path):
    root = build(tmp_path / "ds", fault="band", resolution=[128, 72])
    res = validate(root, OPTS)
    # over the whole width most diffuse pixels are holes; right of the recorded band few are
    assert res.stats["raw_hole_rate"]["D"] > 0.55
    assert (
        res.stats["sensor"]["raw_hole_rate_D"] < 0.1
        and res.stats["sensor"]["raw_hole_pixels_D"] >= 200
    )
    assert sensor_problems(res) == {} and res.ok, [(p.kind, p.message) for p in res.problems]


def test_working_sensor_gives_no_sensor_problem(tmp_path):
    root = build(tmp_path / "ds", layout="both")
    res = validate(root, OPTS)
    assert res.ok and res.problems == [], [(p.kind, p.message) for p in res.problems]
    s = res.stats["sensor"]
    assert s["ir_frames"] == 6 and s["ir_saturated_frames"] == s["ir_black_frames"] == 0
    assert (
        s["ir_saturated_frac_max"] < 0.05 and s["ir_mean_min"] > 10 and s["raw_hole_rate_D"] < 0.1
    )


def test_cli_fails_and_prints_the_saturation_error(tmp_path):
    root = build(tmp_path / "ds", layout="both", fault="saturated", faulty=[[0, 1]])
    r = subprocess.run(
        [sys.executable, "-m", "hiss_gen.cli.main", "validate", str(root), "--workers", "1"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 1, r.stdout + r.stderr
    text = " ".join(r.stdout.split())  # rich wraps long lines
    assert "ir_saturated" in text and where_of(root, "hiss", 0, 1) in text
    assert "threshold 5.0%" in text and "FAILED: 1 errors" in text
