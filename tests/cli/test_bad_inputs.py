"""Bad inputs to every CLI, as a user types them (subprocess): each must exit 2 with one clear
message naming the file or field (no traceback), and leave nothing new behind (no output folder,
no lock, no temp file, no partial shard).

The inputs live in module-scoped fixtures (a tiny synthetic dataset, tiny d3roma shards, a tiny
d3roma run and a capture); each case works in its own ``tmp_path``, whose whole tree is compared
before and after the command.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HISS = [sys.executable, "-m", "hiss_gen.cli.main"]
TRAIN = [sys.executable, "-m", "d3roma.train"]
EVAL = [sys.executable, "-m", "d3roma.evaluate"]
INFER = [sys.executable, "-m", "d3roma.infer"]
RO = Path("/sys/hiss-gen-read-only-test")  # sysfs: creating anything there fails, even for root
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


# -- helpers (the shared inputs: the ``env`` fixture of conftest.py) ---------------------------
def _copy_ds(env, tmp):
    dst = tmp / "ds"
    shutil.copytree(env["ds"], dst)
    return dst


def _frame_file(ds, suffix):
    return sorted(ds.rglob(f"*{suffix}"))[0]


def _recipe(tmp, **lights):
    import yaml

    data = yaml.safe_load(
        (Path(__file__).resolve().parents[2] / "scenes" / "kitchen.yaml").read_text()
    )
    data.setdefault("lights", {}).update(lights)
    p = tmp / "bad_recipe.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def _recipe_objects(tmp, **objects):
    import yaml

    data = yaml.safe_load(
        (Path(__file__).resolve().parents[2] / "scenes" / "kitchen.yaml").read_text()
    )
    data["objects"].update(objects)
    p = tmp / "big_recipe.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def _rig(tmp, cx, extra=""):
    p = tmp / "rig.yaml"
    p.write_text(
        f"name: my_rig\nir: {{width: 64, height: 36, fx: 44.39, {cx}, cy: 18.6}}\nbaseline: 0.0548\n{extra}\n"
    )
    return p


def _infer(env, tmp, *extra, intr=None, out=None):
    cap = env["cap"]
    cam = cap / "cam.json"
    if intr is not None:
        cam = tmp / "cam.json"
        cam.write_text(intr if isinstance(intr, str) else json.dumps(intr))
    return [
        *INFER,
        "--ckpt",
        env["run"],
        "--left",
        cap / "ir_l.png",
        "--right",
        cap / "ir_r.png",
        "--raw",
        cap / "depth.png",
        "--intrinsics",
        cam,
        "--out",
        out or tmp / "out",
        "--steps",
        "1",
        *extra,
    ]


def _eval(env, tmp, *extra, data=None):
    return [
        *EVAL,
        "--ckpt",
        env["run"],
        "--data",
        data or env["shards"],
        "--out",
        tmp / "ev",
        "--steps",
        "1",
        "--quiet",
        *extra,
    ]


def _write_bytes(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _train(env, tmp, *extra, data=None, out=None):
    return [
        *TRAIN,
        "--data",
        data or env["shards"],
        "--out",
        out or tmp / "run",
        "--preset",
        "tiny",
        "--crop",
        "32x24",
        "--batch-size",
        "1",
        "--num-workers",
        "0",
        "--max-steps",
        "1",
        "--val-every",
        "0",
        "--no-progress",
        *extra,
    ]


def _bad_pixel(env, tmp):
    ds = _copy_ds(env, tmp)
    import cv2

    p = _frame_file(ds, "_ir_l.png")
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    img[0, 0] ^= 1
    cv2.imwrite(str(p), img)
    return ds


def _truncated_png(env, tmp):
    ds = _copy_ds(env, tmp)
    p = _frame_file(ds, "_ir_r.png")
    p.write_bytes(p.read_bytes()[:100])
    return ds


def _random_exr(env, tmp):
    ds = _copy_ds(env, tmp)
    p = _frame_file(ds, "_depth.exr")
    p.write_bytes(np.random.default_rng(1).bytes(p.stat().st_size))
    return ds


def _bad_manifest(env, tmp):
    ds = _copy_ds(env, tmp)
    (ds / "manifest.json").write_text('{"format": "hiss-gen-dataset", "scenes": [')
    return ds


def _empty(tmp):
    d = tmp / "empty"
    d.mkdir()
    return d


def _a_file(tmp, name="afile"):
    p = tmp / name
    p.write_text("not a folder\n")
    return p


def _bad_member_shards(env, tmp):
    """Training shards where one sample's disparity member is random bytes."""
    import io
    import tarfile

    src = sorted(env["shards"].glob("train-*.tar"))[0]
    d = tmp / "badshards"
    d.mkdir()
    with tarfile.open(src) as tin, tarfile.open(d / src.name, "w") as tout:
        for ti in tin:
            data = tin.extractfile(ti).read()
            if ti.name.endswith(("disp.exr", "disparity.exr")) or ".disp" in ti.name:
                data = b"\x00garbage" * 10
                ti.size = len(data)
            tout.addfile(ti, io.BytesIO(data))
    return d


#: A 9-level YAML alias bomb in 370 bytes (9^7 strings once expanded).
BOMB = "".join(
    f"{c}: &{c} [{', '.join([f'*{p}'] * 9)}]\n" for p, c in zip("abcdef", "bcdefg")
).join(['a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n', "name: *g\n"])


def _damaged_run(env, tmp, how: str) -> Path:
    """A copy of the tiny run with one part damaged as a disk, a copy or a hand edit does."""
    run = tmp / "run_copy"
    shutil.copytree(env["run"], run)
    w = run / "unet" / "diffusion_pytorch_model.safetensors"
    if how == "truncated":
        w.write_bytes(w.read_bytes()[:1000])
    elif how == "shapes":
        c = json.loads((run / "unet" / "config.json").read_text())
        c["in_channels"] = 7
        (run / "unet" / "config.json").write_text(json.dumps(c))
    elif how == "bad_json":
        (run / "d3roma_config.json").write_text('{"format": 1, "config": {')
    elif how == "max_disp_0":
        m = json.loads((run / "d3roma_config.json").read_text())
        m["config"]["data"]["max_disp"] = 0
        (run / "d3roma_config.json").write_text(json.dumps(m))
    elif how == "no_scheduler":
        shutil.rmtree(run / "scheduler")
    return run


def _npy(tmp, arr, cut=None) -> Path:
    """``arr`` saved as ``tmp/d.npy`` (pickled when it holds objects), cut to ``cut`` bytes."""
    p = tmp / "d.npy"
    np.save(p, arr, allow_pickle=True)
    if cut is not None:
        p.write_bytes(p.read_bytes()[:cut])
    return p


def _binary(path: Path) -> Path:
    path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe" * 8)
    return path


def test_alias_bomb_refused_in_under_a_second(tmp_path):
    import time

    from hiss_gen.compose import load_recipe
    from hiss_gen.errors import ConfigError

    p = _write(tmp_path / "bomb.yaml", BOMB)
    assert len(BOMB) < 400
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match="alias"):
        load_recipe(p)
    assert time.perf_counter() - t0 < 1.0


def _train_config(tmp, **optim):
    from d3roma.config import TrainConfig, to_dict

    data = to_dict(TrainConfig())
    data["optim"].update(optim)
    p = tmp / "config.json"
    p.write_text(json.dumps(data).replace('"NAN"', "NaN"))
    return p


# -- the table --------------------------------------------------------------------------------
# id -> (build(env, tmp) -> argv, words the error message must contain)
CASES = {
    # hiss-gen scene
    "scene_out_is_dir": (
        lambda e, t: [*HISS, "scene", "--recipe", "kitchen", "--out", _empty(t)],
        ["--out", "folder"],
    ),
    "scene_out_read_only": (
        lambda e, t: [*HISS, "scene", "--recipe", "kitchen", "--out", RO / "s.json"],
        ["--out"],
    ),
    "scene_out_under_file": (
        lambda e, t: [*HISS, "scene", "--recipe", "kitchen", "--out", _a_file(t) / "s.json"],
        ["--out"],
    ),
    "scene_seed_negative": (
        lambda e, t: [*HISS, "scene", "--recipe", "kitchen", "--seed", "-5", "--out", t / "s.json"],
        ["--seed", ">= 0"],
    ),
    "scene_views_0": (
        lambda e, t: [*HISS, "scene", "--recipe", "kitchen", "--views", "0", "--out", t / "s.json"],
        ["--views", ">= 1"],
    ),
    "scene_file_missing": (
        lambda e, t: [*HISS, "scene", "--scene-file", t / "nope.glb", "--out", t / "s.json"],
        ["--scene-file", "not found"],
    ),
    "scene_file_not_a_mesh": (
        lambda e, t: [*HISS, "scene", "--scene-file", _a_file(t), "--out", t / "s.json"],
        ["unsupported format", "allowed: .obj"],
    ),
    "scene_file_scale_inf": (
        lambda e, t: [
            *HISS,
            "scene",
            "--scene-file",
            _a_file(t, "r.glb"),
            "--scale",
            "inf",
            "--out",
            t / "s.json",
        ],
        ["--scale", "finite number"],
    ),
    "scene_file_up_axis_q": (
        lambda e, t: [
            *HISS,
            "scene",
            "--scene-file",
            _a_file(t, "r.glb"),
            "--up-axis",
            "q",
            "--out",
            t / "s.json",
        ],
        ["--up-axis", "allowed: z, y"],
    ),
    "scene_objects_from_missing": (
        lambda e, t: [
            *HISS,
            "scene",
            "--recipe",
            "kitchen",
            "--objects-from",
            t / "nodir",
            "--out",
            t / "s.json",
        ],
        ["nodir", "objects_from folder not found"],
    ),
    "render_objects_from_missing": (
        lambda e, t: [
            *HISS,
            "render",
            "--scenes",
            "1",
            "--objects-from",
            t / "nodir",
            "--out",
            t / "o",
        ],
        ["nodir", "objects_from folder not found"],
    ),
    "scene_views_negative": (
        lambda e, t: [
            *HISS,
            "scene",
            "--recipe",
            "kitchen",
            "--views",
            "-2",
            "--out",
            t / "s.json",
        ],
        ["--views", ">= 1"],
    ),
    "scene_unknown_recipe": (
        lambda e, t: [*HISS, "scene", "--recipe", "kitchn", "--out", t / "s.json"],
        ["kitchen"],
    ),
    "scene_unknown_camera": (
        lambda e, t: [
            *HISS,
            "scene",
            "--recipe",
            "kitchen",
            "--camera",
            "d999",
            "--out",
            t / "s.json",
        ],
        ["d415"],
    ),
    "scene_bad_resolution": (
        lambda e, t: [
            *HISS,
            "scene",
            "--recipe",
            "kitchen",
            "--resolution",
            "abc",
            "--out",
            t / "s.json",
        ],
        ["abc"],
    ),
    "scene_recipe_nan": (
        lambda e, t: [
            *HISS,
            "scene",
            "--recipe",
            _recipe(t, ceiling_power=float("nan")),
            "--out",
            t / "s.json",
        ],
        ["ceiling_power", "finite"],
    ),
    "scene_recipe_inf": (
        lambda e, t: [
            *HISS,
            "scene",
            "--recipe",
            _recipe(t, lamp_power=[1.0, float("inf")]),
            "--out",
            t / "s.json",
        ],
        ["lamp_power", "finite"],
    ),
    "scene_rig_nan": (
        lambda e, t: [
            *HISS,
            "scene",
            "--recipe",
            "kitchen",
            "--camera",
            _rig(t, "cx: .nan"),
            "--out",
            t / "s.json",
        ],
        ["rig.yaml", "cx", "finite"],
    ),
    "scene_rig_inf": (
        lambda e, t: [
            *HISS,
            "scene",
            "--recipe",
            "kitchen",
            "--camera",
            _rig(t, "cx: 31.0", "max_depth: .inf"),
            "--out",
            t / "s.json",
        ],
        ["rig.yaml", "max_depth", "finite"],
    ),
    "scene_usd_read_only": (
        lambda e, t: [
            *HISS,
            "scene",
            "--recipe",
            "kitchen",
            "--out",
            t / "s.json",
            "--usd",
            RO / "s.usda",
        ],
        ["--usd"],
    ),
    "scene_preview_is_dir": (
        lambda e, t: [
            *HISS,
            "scene",
            "--recipe",
            "kitchen",
            "--out",
            t / "s.json",
            "--preview",
            _empty(t),
        ],
        ["--preview"],
    ),
    # hiss-gen render
    "render_views_0": (
        lambda e, t: [*HISS, "render", "--scenes", "1", "--views-per-scene", "0", "--out", t / "o"],
        ["views_per_scene"],
    ),
    "render_denoise_quality": (
        lambda e, t: [
            *HISS,
            "render",
            "--scenes",
            "1",
            "--denoise-quality",
            "ultra",
            "--out",
            t / "o",
        ],
        ["--denoise-quality", "fast, balanced, high"],
    ),
    "render_ir_sampler_unknown": (
        lambda e, t: [*HISS, "render", "--scenes", "1", "--ir-sampler", "sobol", "--out", t / "o"],
        ["--ir-sampler", "sobol", "ldsampler", "multijitter"],
    ),
    "render_ir_sampler_rounds": (
        lambda e, t: [
            *HISS,
            "render",
            "--scenes",
            "1",
            "--ir-sampler",
            "ldsampler",
            "--spp-ir",
            "8",
            "--out",
            t / "o",
        ],
        ["--spp-ir 8", "ldsampler", "would render 16"],
    ),
    "render_ir_sampler_blender": (
        lambda e, t: [
            *HISS,
            "render",
            "--scenes",
            "1",
            "--renderer",
            "blender",
            "--ir-sampler",
            "independent",
            "--out",
            t / "o",
        ],
        ["--ir-sampler", "Cycles"],
    ),
    "render_scenes_0": (
        lambda e, t: [*HISS, "render", "--scenes", "0", "--out", t / "o"],
        ["scenes"],
    ),
    "render_out_read_only": (
        lambda e, t: [*HISS, "render", "--scenes", "1", "--out", RO / "o"],
        ["--out"],
    ),
    "render_out_is_file": (
        lambda e, t: [*HISS, "render", "--scenes", "1", "--out", _a_file(t)],
        ["--out"],
    ),
    "render_workers_0": (
        lambda e, t: [*HISS, "render", "--scenes", "1", "--workers", "0", "--out", t / "o"],
        ["--workers"],
    ),
    "render_workers_word": (
        lambda e, t: [*HISS, "render", "--scenes", "1", "--workers", "many", "--out", t / "o"],
        ["--workers", "auto or an integer 1-1024"],
    ),
    "render_shard_size_abc": (
        lambda e, t: [*HISS, "render", "--scenes", "1", "--shard-size", "abc", "--out", t / "o"],
        ["abc"],
    ),
    "render_seed_negative": (
        lambda e, t: [*HISS, "render", "--scenes", "1", "--seed", "-1", "--out", t / "o"],
        ["seed"],
    ),
    # hiss-gen validate
    "validate_missing_dir": (lambda e, t: [*HISS, "validate", t / "nope"], ["nope"]),
    "validate_report_read_only": (
        lambda e, t: [*HISS, "validate", e["ds"], "--report", RO / "r.html"],
        ["--report"],
    ),
    "validate_report_under_file": (
        lambda e, t: [*HISS, "validate", e["ds"], "--report", _a_file(t) / "r.html"],
        ["--report"],
    ),
    "validate_report_is_dir": (
        lambda e, t: [*HISS, "validate", e["ds"], "--report", _empty(t)],
        ["--report"],
    ),
    "validate_thumbnails_negative": (
        lambda e, t: [*HISS, "validate", e["ds"], "--thumbnails", "-3"],
        ["--thumbnails", ">= 0"],
    ),
    "validate_workers_0": (
        lambda e, t: [*HISS, "validate", e["ds"], "--workers", "0"],
        ["--workers", ">= 1"],
    ),
    # hiss-gen pack
    "pack_empty_dir": (lambda e, t: [*HISS, "pack", _empty(t)], ["no frames"]),
    "pack_max_size_abc": (
        lambda e, t: [*HISS, "pack", _copy_ds(e, t), "--max-size", "abc"],
        ["--max-size", "abc"],
    ),
    "pack_max_samples_0": (
        lambda e, t: [*HISS, "pack", _copy_ds(e, t), "--max-samples", "0"],
        ["--max-samples", ">= 1"],
    ),
    "pack_bad_manifest": (lambda e, t: [*HISS, "pack", _bad_manifest(e, t)], ["manifest.json"]),
    "pack_changed_pixel": (lambda e, t: [*HISS, "pack", _bad_pixel(e, t)], ["checksum", "--force"]),
    "pack_truncated_png": (
        lambda e, t: [*HISS, "pack", _truncated_png(e, t)],
        ["_ir_r.png", "--force"],
    ),
    "pack_random_exr": (lambda e, t: [*HISS, "pack", _random_exr(e, t)], ["_depth.exr", "--force"]),
    "pack_out_read_only": (lambda e, t: [*HISS, "pack", e["ds"], "--out", RO / "o"], ["--out"]),
    "pack_new_out_bad_pixel": (
        lambda e, t: [*HISS, "pack", _bad_pixel(e, t), "--out", t / "packed"],
        ["checksum"],
    ),
    "pack_not_a_dir": (lambda e, t: [*HISS, "pack", t / "nope"], ["nope"]),
    # hiss-gen info / listings
    "info_missing_dir": (lambda e, t: [*HISS, "info", t / "nope"], ["nope"]),
    "info_bad_manifest": (lambda e, t: [*HISS, "info", _bad_manifest(e, t)], ["manifest.json"]),
    "materials_bad_class": (lambda e, t: [*HISS, "materials", "--cls", "X"], ["--cls"]),
    # d3roma-infer
    "infer_other_aspect": (
        lambda e, t: _infer(
            e,
            t,
            intr={
                **e["cam"],
                "width": 640,
                "height": 360,
                "fx": 600.0,
                "fy": 600.0,
                "cx": 320.0,
                "cy": 180.0,
            },
        ),
        ["640x360", "aspect"],
    ),
    "infer_fx_not_a_number": (
        lambda e, t: _infer(e, t, intr={**e["cam"], "fx": "abc"}),
        ["fx", "abc"],
    ),
    "infer_fx_nan": (
        lambda e, t: _infer(
            e, t, intr=json.dumps({**e["cam"], "fx": "NAN"}).replace('"NAN"', "NaN")
        ),
        ["fx", "finite"],
    ),
    "infer_intrinsics_not_mapping": (lambda e, t: _infer(e, t, intr="[1, 2, 3]"), ["cam.json"]),
    "infer_out_is_file": (lambda e, t: _infer(e, t, out=_a_file(t)), ["--out"]),
    "infer_out_read_only": (lambda e, t: _infer(e, t, out=RO / "o"), ["--out"]),
    "infer_missing_left": (
        lambda e, t: [
            *INFER,
            "--ckpt",
            e["run"],
            "--left",
            t / "no.png",
            "--right",
            e["cap"] / "ir_r.png",
            "--raw",
            e["cap"] / "depth.png",
            "--intrinsics",
            e["cap"] / "cam.json",
            "--out",
            t / "out",
        ],
        ["--left", "no.png"],
    ),
    "infer_missing_ckpt": (
        lambda e, t: [
            *INFER,
            "--ckpt",
            t / "norun",
            "--left",
            e["cap"] / "ir_l.png",
            "--right",
            e["cap"] / "ir_r.png",
            "--raw",
            e["cap"] / "depth.png",
            "--intrinsics",
            e["cap"] / "cam.json",
            "--out",
            t / "out",
        ],
        ["norun"],
    ),
    "infer_steps_0": (lambda e, t: _infer(e, t, "--steps", "0"), ["--steps", ">= 1"]),
    # d3roma-eval
    "eval_bad_guidance": (lambda e, t: _eval(e, t, "--guidance", "stero"), ["stereo"]),
    "eval_bad_fuse": (
        lambda e, t: _eval(e, t, "--fuse", "none,lrr"),
        ["--fuse", "'lrr'", "allowed: lr, none"],
    ),
    "eval_missing_data": (lambda e, t: _eval(e, t, data=t / "nodata"), ["nodata"]),
    "eval_empty_split": (lambda e, t: _eval(e, t, "--split", "val"), ["val"]),
    "eval_other_aspect": (lambda e, t: _eval(e, t, "--size", "64x64"), ["--size", "aspect"]),
    "eval_out_read_only": (
        lambda e, t: [*EVAL, "--ckpt", e["run"], "--data", e["shards"], "--out", RO / "ev"],
        ["--out"],
    ),
    "eval_missing_ckpt": (
        lambda e, t: [*EVAL, "--ckpt", t / "norun", "--data", e["shards"], "--out", t / "ev"],
        ["norun"],
    ),
    # d3roma-train
    "train_out_read_only": (lambda e, t: _train(e, t, out=RO / "run"), ["--out"]),
    "train_flip_prob_without_hflip": (
        lambda e, t: _train(e, t, "--flip-prob", "0.3"),
        ["--flip-prob 0.3", "--hflip auto, swap or plain"],
    ),
    "train_out_is_file": (lambda e, t: _train(e, t, out=_a_file(t)), ["--out"]),
    "train_bad_shard_member": (lambda e, t: _train(e, t, data=_bad_member_shards(e, t)), ["disp"]),
    "train_lr_nan": (lambda e, t: _train(e, t, "--lr", "nan"), ["--lr"]),
    "train_max_disp_inf": (lambda e, t: _train(e, t, "--max-disp", "inf"), ["--max-disp"]),
    "train_config_nan": (
        lambda e, t: [
            *TRAIN,
            "--config",
            _train_config(t, weight_decay="NAN"),
            "--data",
            e["shards"],
            "--out",
            t / "run",
            "--no-progress",
        ],
        ["weight_decay", "finite"],
    ),
    "train_missing_data": (lambda e, t: _train(e, t, data=t / "nodata"), ["nodata"]),
    "train_unknown_preset": (
        lambda e, t: _train(e, t, "--preset", "tinny"),
        ["--preset", "tiny"],
    ),  # the last --preset wins
    "train_config_missing": (lambda e, t: _train(e, t, "--config", t / "no.json"), ["no.json"]),
    "train_config_malformed": (
        lambda e, t: _train(e, t, "--config", _write(t / "bad.json", "{bad")),
        ["bad.json"],
    ),
    "train_resume_nothing": (
        lambda e, t: _train(e, t, "--resume"),
        ["--resume", "nothing to resume"],
    ),
    "train_no_progress_value": (lambda e, t: [*_train(e, t), "--no-progress=3"], ["--no-progress"]),
    # hostile files: refused by the one reader, quickly, naming the file
    "scene_recipe_alias_bomb": (
        lambda e, t: [
            *HISS,
            "scene",
            "--recipe",
            _write(t / "bomb.yaml", BOMB),
            "--out",
            t / "s.json",
        ],
        ["bomb.yaml", "alias"],
    ),
    "scene_recipe_binary": (
        lambda e, t: [*HISS, "scene", "--recipe", _binary(t / "r.yaml"), "--out", t / "s.json"],
        ["r.yaml", "not a text recipe"],
    ),
    "render_camera_binary": (
        lambda e, t: [
            *HISS,
            "render",
            "--scenes",
            "1",
            "--camera",
            _binary(t / "rig.yaml"),
            "--out",
            t / "o",
        ],
        ["rig.yaml", "not a text rig"],
    ),
    "render_camera_alias_bomb": (
        lambda e, t: [
            *HISS,
            "render",
            "--scenes",
            "1",
            "--camera",
            _write(t / "rig.yaml", BOMB),
            "--out",
            t / "o",
        ],
        ["rig.yaml", "alias"],
    ),
    "train_config_binary": (
        lambda e, t: _train(e, t, "--config", _binary(t / "c.json")),
        ["c.json", "not a text"],
    ),
    "train_config_is_a_folder": (
        lambda e, t: _train(e, t, "--config", _empty(t)),
        ["empty", "is a folder"],
    ),
    # an output onto an input: refused before any work, the input intact
    "validate_report_onto_manifest": (
        lambda e, t: [*HISS, "validate", _copy_ds(e, t), "--report", t / "ds" / "manifest.json"],
        ["--report", "inside the input"],
    ),
    "validate_report_into_dataset": (
        lambda e, t: [*HISS, "validate", e["ds"], "--report", e["ds"] / "r.html"],
        ["--report", "inside"],
    ),
    "pack_onto_another_dataset": (
        lambda e, t: [*HISS, "pack", e["ds"], "--out", _copy_ds(e, t)],
        ["--out", "a dataset"],
    ),
    "scene_out_onto_its_recipe": (
        lambda e, t: [*HISS, "scene", "--recipe", _recipe(t), "--out", t / "bad_recipe.yaml"],
        ["--out", "is also the input --recipe"],
    ),
    "scene_preview_onto_out": (
        lambda e, t: [
            *HISS,
            "scene",
            "--recipe",
            "kitchen",
            "--out",
            t / "s.json",
            "--preview",
            t / "s.json",
        ],
        ["--preview", "is also the output --out"],
    ),
    "infer_out_onto_raw_depth": (
        lambda e, t: _infer(e, t, out=e["cap"]),
        ["--out", "is also the input --raw"],
    ),
    "train_out_into_a_dataset": (
        lambda e, t: _train(e, t, out=_copy_ds(e, t) / "run"),
        ["--out", "dataset"],
    ),
    "eval_out_into_its_data": (
        lambda e, t: _eval(e, t, "--out", e["shards"] / "ev"),
        ["--out", "inside the input --data"],
    ),
    "realism_report_into_dataset": (
        lambda e, t: [
            *HISS,
            "realism",
            e["ds"],
            "--real",
            e["calcap"],
            "--intrinsics",
            e["calcap"] / "cam.json",
            "--report",
            e["ds"] / "realism.html",
        ],
        ["--report", "inside"],
    ),
    "calibrate_renders_onto_capture": (
        lambda e, t: [
            *HISS,
            "calibrate",
            e["calcap"],
            "--intrinsics",
            e["calcap"] / "cam.json",
            "--out",
            t / "rig.yaml",
            "--renders",
            e["calcap"],
        ],
        ["--renders", "not empty"],
    ),
    # bad numbers: each field's declared bounds, at the flag
    "train_log_every_0": (lambda e, t: _train(e, t, "--log-every", "0"), ["--log-every", ">= 1"]),
    "train_num_workers_negative": (
        lambda e, t: _train(e, t, "--num-workers", "-1"),
        ["--num-workers", ">= 0"],
    ),
    "train_weight_decay_negative": (
        lambda e, t: _train(e, t, "--weight-decay", "-1"),
        ["--weight-decay", ">= 0"],
    ),
    "train_seed_negative": (lambda e, t: _train(e, t, "--seed", "-1"), ["--seed", ">= 0"]),
    "train_seed_huge": (
        lambda e, t: _train(e, t, "--seed", "99999999999999999999"),
        ["--seed", "<= 9223372036854775807"],
    ),
    "train_ema_decay_2": (lambda e, t: _train(e, t, "--ema-decay", "2"), ["--ema-decay", "< 1"]),
    "train_val_every_negative": (
        lambda e, t: _train(e, t, "--val-every", "-1"),
        ["--val-every", ">= 0"],
    ),
    "train_max_grad_norm_negative": (
        lambda e, t: _train(e, t, "--max-grad-norm", "-1"),
        ["--max-grad-norm", ">= 0"],
    ),
    "train_timesteps_1": (lambda e, t: _train(e, t, "--timesteps", "1"), ["--timesteps", ">= 2"]),
    "train_superscript_digits": (
        lambda e, t: _train(e, t, "--max-steps", "1\u00b2"),
        ["--max-steps", "whole number"],
    ),
    "train_min_depth_above_max": (
        lambda e, t: _train(e, t, "--min-depth", "2", "--max-depth", "1"),
        ["--min-depth", "--max-depth"],
    ),
    "eval_device_toaster": (
        lambda e, t: _eval(e, t, "--device", "toaster"),
        ["--device", "cpu, cuda"],
    ),
    "eval_device_cuda_on_cpu_torch": (
        lambda e, t: _eval(e, t, "--device", "cuda:7"),
        ["--device", "cuda"],
    ),
    "eval_window_even": (lambda e, t: _eval(e, t, "--window", "4"), ["--window", "odd"]),
    "eval_scale_nan": (lambda e, t: _eval(e, t, "--scale", "nan"), ["--scale", "finite"]),
    "eval_min_depth_above_max": (
        lambda e, t: _eval(e, t, "--min-depth", "2", "--max-depth", "1"),
        ["--min-depth", "--max-depth"],
    ),
    # d3roma-infer: a .npy raw depth that cannot be one
    "infer_npy_missing": (lambda e, t: [*_infer(e, t), "--raw", t / "no.npy"], ["--raw", "no.npy"]),
    "infer_npy_folder": (lambda e, t: [*_infer(e, t), "--raw", _empty(t)], ["--raw", "folder"]),
    "infer_npy_pickled": (
        lambda e, t: [*_infer(e, t), "--raw", _npy(t, np.array([{"a": 1}], dtype=object))],
        ["--raw", "pickled"],
    ),
    "infer_npy_truncated": (
        lambda e, t: [*_infer(e, t), "--raw", _npy(t, np.ones((48, 64), np.float32), cut=200)],
        ["--raw", "d.npy"],
    ),
    "infer_npy_1d": (
        lambda e, t: [*_infer(e, t), "--raw", _npy(t, np.ones(64, np.float32))],
        ["--raw", "shape (64,)"],
    ),
    "infer_npy_strings": (
        lambda e, t: [*_infer(e, t), "--raw", _npy(t, np.array([["a", "b"]]))],
        ["--raw", "(H, W) float"],
    ),
    "infer_pfm_bad_scale": (
        lambda e, t: (
            [a for a in _infer(e, t) if str(a) != str(e["cap"] / "depth.png") and a != "--raw"]
            + ["--raw-disp", _write_bytes(t / "d.pfm", b"Pf\n64 48\n1.2.3\n" + bytes(64 * 48 * 4))]
        ),
        ["d.pfm", "scale"],
    ),
    "infer_intrinsics_folder": (
        lambda e, t: [*_infer(e, t), "--intrinsics", _empty(t)],
        ["--intrinsics", "folder"],
    ),
    # damaged checkpoints: one message naming the part, never the libraries' tracebacks
    "infer_ckpt_truncated_weights": (
        lambda e, t: [*_infer(e, t), "--ckpt", _damaged_run(e, t, "truncated")],
        ["unet", "does not load"],
    ),
    "infer_ckpt_wrong_shapes": (
        lambda e, t: [*_infer(e, t), "--ckpt", _damaged_run(e, t, "shapes")],
        ["unet", "shape"],
    ),
    "infer_ckpt_bad_json": (
        lambda e, t: [*_infer(e, t), "--ckpt", _damaged_run(e, t, "bad_json")],
        ["d3roma_config.json", "json"],
    ),
    "infer_ckpt_max_disp_0": (
        lambda e, t: [*_infer(e, t), "--ckpt", _damaged_run(e, t, "max_disp_0")],
        ["d3roma_config.json", "max_disp"],
    ),
    "eval_ckpt_no_scheduler": (
        lambda e, t: _eval(e, t, "--ckpt", _damaged_run(e, t, "no_scheduler")),
        ["scheduler_config.json", "missing"],
    ),
    "infer_min_depth_above_max": (
        lambda e, t: _infer(e, t, "--min-depth", "2", "--max-depth", "1"),
        ["--min-depth", "--max-depth"],
    ),
    # bounded work, refused up front
    "render_views_huge": (
        lambda e, t: [
            *HISS,
            "render",
            "--scenes",
            "1",
            "--views-per-scene",
            "100000",
            "--out",
            t / "o",
        ],
        ["--views-per-scene", "<= 1000"],
    ),
    "render_spp_huge": (
        lambda e, t: [*HISS, "render", "--scenes", "1", "--spp-rgb", "10000000", "--out", t / "o"],
        ["--spp-rgb", "<= 4096"],
    ),
    "render_recipes_empty": (
        lambda e, t: [*HISS, "render", "--scenes", "1", "--recipes", ",", "--out", t / "o"],
        ["--recipes", "no recipe names"],
    ),
    "render_resolution_superscript": (
        lambda e, t: [
            *HISS,
            "render",
            "--scenes",
            "1",
            "--resolution",
            "1\u00b20x90",
            "--out",
            t / "o",
        ],
        ["--resolution", "WIDTHxHEIGHT"],
    ),
    "scene_objects_count_huge": (
        lambda e, t: [
            *HISS,
            "scene",
            "--recipe",
            _recipe_objects(t, count=1000000),
            "--out",
            t / "s.json",
        ],
        ["big_recipe.yaml", "objects.count", "<= 256"],
    ),
    "pack_max_size_one_byte": (
        lambda e, t: [*HISS, "pack", e["ds"], "--out", t / "p", "--max-size", "1"],
        ["--max-size", "1M"],
    ),
    "calibrate_out_onto_start_rig": (
        lambda e, t: [
            *HISS,
            "calibrate",
            e["calcap"],
            "--intrinsics",
            e["calcap"] / "cam.json",
            "--camera",
            _rig(t, "cx: 31.6"),
            "--out",
            t / "rig.yaml",
        ],
        ["--out", "--camera"],
    ),
}


def _tree(root: Path) -> dict:
    return {
        p.relative_to(root).as_posix(): (
            p.is_dir() or p.stat().st_size,
            p.is_dir() or p.stat().st_mtime_ns,
        )
        for p in root.rglob("*")
    }


def run_case(argv, cwd) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(a) for a in argv], capture_output=True, text=True, cwd=cwd, env=ENV, timeout=300
    )


def _case_params():
    """Every case; the first two of each command run in the default suite, the rest under the
    slow marker (each is a subprocess of about 2 s: the whole table is 4 minutes, CI runs it)."""
    seen: dict[str, int] = {}
    out = []
    for case in CASES:
        cmd = case.split("_")[0]
        seen[cmd] = seen.get(cmd, 0) + 1
        out.append(pytest.param(case, marks=() if seen[cmd] <= 2 else pytest.mark.slow))
    return out


@pytest.mark.parametrize("case", _case_params())
def test_bad_input_exits_2_with_one_message_and_nothing_left(env, tmp_path, case):
    build, words = CASES[case]
    work = tmp_path / "work"
    work.mkdir()
    argv = build(env, work)
    before, inputs = _tree(work), _tree(env["root"])
    r = run_case(argv, cwd=work)
    err = r.stderr.strip()
    assert r.returncode == 2, (r.returncode, r.stdout[-2000:], err[-3000:])
    assert "Traceback" not in err, err
    lines = err.splitlines()
    first = next((i for i, ln in enumerate(lines) if "error:" in ln), None)
    assert first is not None, err
    msg = "\n".join(lines[first:])  # the message (argparse prints its usage before it)
    assert len(lines) - first <= 6, err  # one message (a recipe lists each bad field below it)
    for w in words:
        assert w.lower() in msg.lower(), (w, err)
    assert _tree(work) == before, "left behind: " + ", ".join(
        sorted(set(_tree(work)) ^ set(before))
    )
    assert _tree(env["root"]) == inputs, "the shared inputs changed"
    assert not RO.exists()


def test_table_has_at_least_40_bad_inputs():
    assert len(CASES) >= 40


# -- closed pipes -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "cmd", [["materials"], ["scenes"], ["cameras"], ["info", "DS"], ["validate", "DS"]]
)
@pytest.mark.slow
def test_closed_pipe_is_quiet_and_exits_0(env, cmd):
    """`hiss-gen materials | head -1`: the reader stops early; no BrokenPipeError traceback, exit 0
    (validate: its verdict, 0 on this valid dataset)."""
    argv = [
        *HISS,
        *[str(env["ds"]) if a == "DS" else a for a in cmd],
        *(["--no-photometric"] if "validate" in cmd else []),
    ]
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV)
    p.stdout.close()  # the reader is gone before the first line is written
    err = p.stderr.read().decode()
    assert p.wait(timeout=300) == 0, err
    assert "Traceback" not in err and "BrokenPipe" not in err, err


def _closed_pipe_run(argv, cwd, which=("stdout",)):
    """Run ``argv`` with its stdout (and/or stderr) a pipe whose reader has gone; returns
    (exit code, what stderr said, or '' when stderr was the closed one)."""
    out = subprocess.PIPE
    p = subprocess.Popen(
        [str(a) for a in argv], stdout=out, stderr=subprocess.PIPE, cwd=cwd, env=ENV
    )
    for name in which:
        getattr(p, name).close()  # the reader is gone before the first line is written
    err = "" if "stderr" in which else p.stderr.read().decode()
    return p.wait(timeout=600), err


@pytest.mark.parametrize(
    "which", [("stdout", "stderr"), pytest.param(("stdout",), marks=pytest.mark.slow)]
)
@pytest.mark.slow
def test_render_to_a_closed_pipe_finishes_every_scene(tmp_path, which):
    """`hiss-gen render --scenes 3 ... | head -c 1` (and a terminal gone for stderr too): all
    scenes rendered, exit 0, no lock left."""
    out = tmp_path / "o"
    rc, err = _closed_pipe_run(
        [
            *HISS,
            "render",
            "--scenes",
            "3",
            "--views-per-scene",
            "1",
            "--resolution",
            "64x36",
            "--spp-ir",
            "1",
            "--spp-rgb",
            "1",
            "--denoise",
            "none",
            "--out",
            out,
            "--seed",
            "1",
            "--workers",
            "1",
        ],
        tmp_path,
        which,
    )
    assert rc == 0 and "Traceback" not in err, err
    m = json.loads((out / "manifest.json").read_text())
    assert [s["status"] for s in m["scenes"]] == ["done"] * 3
    assert not list(out.glob(".hiss-gen*.lock")), list(out.iterdir())


@pytest.mark.slow
def test_d3roma_commands_to_a_closed_pipe_finish(env, tmp_path):
    """`d3roma-train | head -1`, `d3roma-eval | head -1`, `d3roma-infer` with stdout closed:
    exit 0 and every output written."""
    rc, err = _closed_pipe_run(_train(env, tmp_path), tmp_path)
    assert rc == 0 and "Traceback" not in err, err
    assert (tmp_path / "run" / "config.json").is_file()
    rc, err = _closed_pipe_run(_eval(env, tmp_path, "--max-frames", "1"), tmp_path)
    assert rc == 0 and "Traceback" not in err, err
    assert (tmp_path / "ev" / "metrics.json").is_file()
    rc, err = _closed_pipe_run(_infer(env, tmp_path), tmp_path, ("stdout", "stderr"))
    assert rc == 0
    assert (tmp_path / "out" / "infer.json").is_file()


# -- NaN / inf in config models -------------------------------------------------------------
@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_nan_and_inf_refused_in_every_config_model(tmp_path, value):
    """One mechanism (pydantic allow_inf_nan=False in the model configs, hiss_gen.options.check_fields
    for the d3roma dataclasses, on construction and in validate): presets, render settings,
    render job, scene spec, train config."""
    import dataclasses

    import yaml
    from pydantic import ValidationError

    from d3roma.config import TrainConfig, validate
    from hiss_gen.assets import load_preset
    from hiss_gen.errors import ConfigError
    from hiss_gen.render.settings import RenderSettings
    from hiss_gen.run.render import RenderJobConfig
    from hiss_gen.spec.scene import Light, Pose

    preset = yaml.safe_load(
        (Path(__file__).resolve().parents[2] / "materials" / "clear_glass.yaml").read_text()
    )
    preset["roughness"] = value
    p = tmp_path / "glass.yaml"
    p.write_text(yaml.safe_dump(preset))
    with pytest.raises(ConfigError, match="roughness"):
        load_preset(p)
    with pytest.raises(ValidationError, match="finite"):
        RenderSettings(ir_dot_level=value)
    with pytest.raises(ValidationError, match="finite"):
        RenderJobConfig(splits={"train": value, "val": 0.2})
    with pytest.raises(ValidationError, match="finite"):
        Light(name="l", kind="point", pose=Pose(), power=value)
    cfg = TrainConfig()
    with pytest.raises(ConfigError, match="weight_decay.*finite"):
        dataclasses.replace(cfg.optim, weight_decay=value)  # on construction
    cfg.optim.weight_decay = value  # set afterwards: validate catches it
    with pytest.raises(ConfigError, match="weight_decay.*finite"):
        validate(cfg)


# -- material hints ---------------------------------------------------------------------------
def test_unknown_material_hint_only_from_the_same_class(tmp_path):
    import yaml

    from hiss_gen.compose import load_recipe
    from hiss_gen.errors import ConfigError

    data = yaml.safe_load(
        (Path(__file__).resolve().parents[2] / "scenes" / "kitchen.yaml").read_text()
    )
    data["objects"]["materials"]["T"] = {"polished_stel": 1.0}  # close to an S preset, not a T one
    p = tmp_path / "r.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as e:
        load_recipe(p)
    msg = str(e.value)
    assert "polished_stel" in msg and "clear_glass" in msg  # the allowed T presets are listed
    assert "did you mean 'polished_steel'" not in msg, msg
    data["objects"]["materials"]["T"] = {"clear_glas": 1.0}
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="did you mean 'clear_glass'"):
        load_recipe(p)


# -- pack integrity ---------------------------------------------------------------------------
def test_pack_clean_dataset_leaves_no_lock_and_force_packs_a_bad_one(env, tmp_path):
    from hiss_gen.dataset.validate import ValidateOptions, validate

    ds = _copy_ds(env, tmp_path)
    r = run_case([*HISS, "pack", ds, "--max-samples", "2"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert sorted(ds.glob("shards/*.tar")) and not list(ds.rglob(".hiss-gen*.lock"))
    assert validate(ds, ValidateOptions(workers=1)).ok
    bad = _bad_pixel(env, tmp_path / "b")
    r = run_case([*HISS, "pack", bad, "--out", tmp_path / "forced", "--force"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "--force: packing past 1 validation errors" in r.stderr, r.stderr
    assert sorted((tmp_path / "forced").glob("shards/*.tar"))
    assert not list((tmp_path / "forced").rglob(".hiss-gen*.lock"))
    # what it forced past is recorded, and validate says so: the fresh checksums vouch for nothing
    rec = json.loads((tmp_path / "forced" / "manifest.json").read_text())["forced"]
    assert rec["errors"] == 1 and rec["kinds"] == {"checksum": 1}, rec
    res = validate(tmp_path / "forced", ValidateOptions(workers=1))
    assert not res.ok and [p.kind for p in res.errors] == ["forced"], res.problems
    assert "checksum" in res.errors[0].message
    # a re-pack into its own earlier output is not "another dataset"; it keeps the record
    r = run_case([*HISS, "pack", bad, "--out", tmp_path / "forced", "--force"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "forced" / "manifest.json").read_text())["forced"] == rec


def test_unreadable_manifest_is_a_warning_naming_what_is_not_verified(env, tmp_path, monkeypatch):
    """A manifest the OS will not let us read (EACCES; simulated, since root reads mode 000):
    a warning that says what is not verified, an error under --strict."""
    from hiss_gen.dataset.validate import ValidateOptions, validate

    ds = _copy_ds(env, tmp_path)
    real_read = Path.read_text

    def read_text(self, *a, **k):
        if self.name == "manifest.json":
            raise PermissionError(13, "Permission denied", str(self))
        return real_read(self, *a, **k)

    monkeypatch.setattr(Path, "read_text", read_text)
    res = validate(ds, ValidateOptions(workers=1, photometric=False))
    (p,) = [p for p in res.problems if p.kind == "no_manifest"]
    assert (
        res.ok
        and "cannot be read (Permission denied)" in p.message
        and "checksums not verified" in p.message
    )
    res = validate(ds, ValidateOptions(workers=1, photometric=False, strict=True))
    assert not res.ok and [q.kind for q in res.errors] == ["no_manifest"]


def test_unreadable_frame_file_is_named_by_validate_and_pack(env, tmp_path, monkeypatch, capsys):
    """A frame file the OS will not let us read (simulated EACCES): validate reports it as one
    problem naming the file (not a traceback, not also "missing"); pack --force, which gets past
    validate, exits 2 naming it and leaves no output."""
    from hiss_gen.cli.main import main
    from hiss_gen.dataset.validate import ValidateOptions, validate

    import builtins
    import io

    ds = _copy_ds(env, tmp_path)
    bad = _frame_file(ds, "_ir_l.png")
    real_open = io.open

    def refusing_open(file, *a, **k):  # what the OS says for a mode-000 file to a normal user
        if isinstance(file, (str, os.PathLike)) and Path(file).resolve() == bad.resolve():
            raise PermissionError(13, "Permission denied", str(file))
        return real_open(file, *a, **k)

    monkeypatch.setattr(io, "open", refusing_open)  # pathlib's reads
    monkeypatch.setattr(builtins, "open", refusing_open)
    res = validate(ds, ValidateOptions(workers=1, photometric=False))
    named = [p for p in res.problems if (ds / p.where).resolve() == bad.resolve()]
    assert (
        not res.ok and len(named) == 1 and "cannot be read (Permission denied)" in named[0].message
    ), named
    out = tmp_path / "packed"
    assert main(["pack", str(ds), "--out", str(out), "--force"]) == 2
    err = capsys.readouterr().err
    assert (
        str(bad.relative_to(ds)) in err
        and "cannot read the frame file (Permission denied)" in err
        and "Traceback" not in err
    ), err
    assert not out.exists()


# -- locks ------------------------------------------------------------------------------------
def test_render_run_leaves_no_locks(tmp_path):
    from hiss_gen.run.synthetic_job import synthetic_scene_job
    from hiss_gen.run.dataset_run import RunOptions, run_dataset

    job = {
        "index": 0,
        "recipe": "synthetic",
        "seed": 1,
        "split": "train",
        "views": 1,
        "base_seed": 0,
        "frame_seeds": [2],
        "config_hash": "c",
    }
    for executor in ("inline", "local"):
        out = tmp_path / executor
        run_dataset(
            out,
            [job],
            synthetic_scene_job,
            config={"s": 1},
            config_hash="c",
            base_seed=0,
            opts=RunOptions(executor=executor, progress=False),
            log=lambda s: None,
        )
        assert (out / "manifest.json").is_file()
        assert not list(out.glob(".hiss-gen*")), list(out.glob(".hiss-gen*"))


def test_run_lock_still_excludes_a_second_run(tmp_path):
    from hiss_gen.errors import HissError
    from hiss_gen.run.dataset_run import LOCK, RunLock

    with RunLock(tmp_path):
        with pytest.raises(HissError, match="another hiss-gen run"):
            with RunLock(tmp_path):
                pass
        assert (tmp_path / LOCK).is_file()
    assert not (tmp_path / LOCK).exists()
    with RunLock(tmp_path):  # taken again after release
        pass


# -- incomplete / unchecked datasets ----------------------------------------------------------
def _validate(ds, *extra):
    r = run_case(
        [*HISS, "validate", ds, "--no-photometric", "--workers", "1", *extra], cwd=ds.parent
    )
    return r.returncode, r.stdout + r.stderr


def test_validate_says_incomplete_when_scenes_are_missing(env, tmp_path):
    ds = _copy_ds(env, tmp_path)
    m = json.loads((ds / "manifest.json").read_text())
    assert m["planned_scenes"] == 3
    m["scenes"] = m["scenes"][:1]  # what a run killed after its first scene recorded
    (ds / "manifest.json").write_text(json.dumps(m))
    for sc in ("synthetic_000001", "synthetic_000002"):
        for d in ds.glob(f"*/{sc}"):
            shutil.rmtree(d)
    rc, out = _validate(ds)
    assert rc == 0 and "incomplete: 2 scenes missing" in out, out
    rc, out = _validate(ds, "--strict")
    assert rc == 1 and "incomplete: 2 scenes missing" in out, out
    # an older manifest without planned_scenes: a gap in the scene indices still shows
    del m["planned_scenes"]
    m["scenes"] = [dict(s, index=2) for s in m["scenes"]]
    (ds / "manifest.json").write_text(json.dumps(m))
    rc, out = _validate(ds, "--json")
    assert (
        rc == 0
        and json.loads(out[: out.rindex("}") + 1])["problems_by_kind"].get("incomplete") == 1
    ), out


def test_validate_says_no_manifest_checksums_not_verified(env, tmp_path):
    ds = _copy_ds(env, tmp_path)
    rc, out = _validate(ds)
    assert rc == 0 and "incomplete" not in out and "no manifest" not in out, out
    (ds / "manifest.json").unlink()
    rc, out = _validate(ds)
    assert rc == 0 and "no manifest: checksums not verified" in out, out
    rc, out = _validate(ds, "--strict")
    assert rc == 1 and "no manifest: checksums not verified" in out, out


def test_validate_reports_unsafe_tar_member_names(env, tmp_path):
    import io
    import tarfile

    from hiss_gen.dataset.validate import validate

    ds = tmp_path / "sh"
    (ds / "shards").mkdir(parents=True)
    with tarfile.open(ds / "shards" / "train-000000.tar", "w") as tar:
        for name in ("../evil/000.ir_l.png", "/abs/000.ir_r.png"):
            ti = tarfile.TarInfo(name)
            ti.size = 3
            tar.addfile(ti, io.BytesIO(b"abc"))
    res = validate(ds)
    unsafe = [p for p in res.problems if p.kind == "unsafe_name"]
    assert len(unsafe) == 2 and all("unsafe" in p.message for p in unsafe), res.problems
    assert not res.ok


# -- doctored resume state --------------------------------------------------------------------
@pytest.fixture(scope="module")
def trained(env, tmp_path_factory):
    """A tiny run trained 1 step with a checkpoint (to doctor its state files)."""
    from d3roma.train import main

    out = tmp_path_factory.mktemp("trained") / "run"
    argv = _train(env, out.parent, "--save-every", "1", out=out)[len(TRAIN) :]
    assert main([str(a) for a in argv]) == 0
    return out


@pytest.mark.slow
def test_resume_refuses_a_path_that_is_no_checkpoint(trained, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    before = _tree(run)
    r = run_case(
        [*TRAIN, "--out", run, "--resume", tmp_path / "nock", "--max-steps", "2", "--no-progress"],
        cwd=tmp_path,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-3000:]
    assert (
        "--resume" in r.stderr and "nock" in r.stderr and "not a training checkpoint" in r.stderr
    ), r.stderr
    assert _tree(run) == before


@pytest.mark.slow
@pytest.mark.parametrize(
    "victim,content,words",
    [
        ("random_states_0.pkl", "TENSOR", "does not hold the random states"),
        ("random_states_0.pkl", "GARBAGE", "not a safe checkpoint"),
        ("optimizer.bin", "PICKLE", "not a safe checkpoint"),
        ("optimizer.bin", "GARBAGE", "not a safe checkpoint"),
    ],
)
def test_resume_refuses_doctored_state(trained, tmp_path, victim, content, words):
    import pickle

    import torch

    run = tmp_path / "run"
    shutil.copytree(trained, run)
    (f,) = run.glob(f"checkpoints/step-*/state/{victim}")
    if content == "TENSOR":
        torch.save({"step": 1}, f)
    elif content == "PICKLE":  # a pickle that would run code when loaded without weights_only
        f.write_bytes(pickle.dumps(os.system, protocol=2))
    else:
        f.write_bytes(b"\x00not a torch file" * 8)
    before = _tree(run)
    r = run_case(
        [*TRAIN, "--out", run, "--resume", "--max-steps", "2", "--no-progress"], cwd=tmp_path
    )
    assert r.returncode == 2, r.stderr[-3000:]
    assert "Traceback" not in r.stderr and words in r.stderr and victim in r.stderr, r.stderr
    assert _tree(run) == before
