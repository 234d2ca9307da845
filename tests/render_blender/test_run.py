"""The Blender backend as users run it: same seed same bytes, ``hiss-gen render --renderer
blender`` writing the same files and metadata keys as Mitsuba, ``--blend-out``, and bad options."""

import hashlib
import json
import subprocess
import sys

import numpy as np
import pytest

from hiss_gen.render import RenderSettings
from hiss_gen.render.testscenes import glass_on_table_scene

pytestmark = pytest.mark.blender


def _digest(out):
    return {
        k: hashlib.sha256(np.ascontiguousarray(v).tobytes()).hexdigest() for k, v in out.items()
    }


def test_same_seed_same_bytes_any_thread_count(blender, rig64):
    scene, view = glass_on_table_scene(rig64)
    outs = [
        blender.render(
            scene,
            view,
            ["gt", "color", "ir"],
            RenderSettings(seed=11, spp_rgb=4, spp_ir=4, threads=t),
            np.random.default_rng(11),
        )
        for t in (2, 2, 1)
    ]
    assert set(outs[0]) == {"depth", "normal", "instance", "cls", "rgb_gt", "color", "ir_l", "ir_r"}
    assert _digest(outs[0]) == _digest(outs[1]) == _digest(outs[2])
    c = blender.render(
        scene, view, ["ir"], RenderSettings(seed=12, spp_ir=4, threads=2), np.random.default_rng(12)
    )
    assert _digest(c)["ir_l"] != _digest(outs[0])["ir_l"]


def test_variant_names_the_device(blender):
    assert blender.name == "blender"
    assert blender.variant.startswith("cycles-")
    assert blender.version.startswith("5.")


def _hiss(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "hiss_gen.cli.main", *args], capture_output=True, text=True, cwd=cwd
    )


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """One tiny scene (1 view, 64x36) rendered by each backend through the CLI."""
    root = tmp_path_factory.mktemp("runs")
    out = {}
    for name in ("mitsuba", "blender"):
        extra = ["--blend-out", str(root / "frame.blend")] if name == "blender" else []
        r = _hiss(
            "render",
            "--scenes",
            "1",
            "--views-per-scene",
            "1",
            "--resolution",
            "64x36",
            "--recipes",
            "office",
            "--spp-rgb",
            "2",
            "--spp-ir",
            "4",
            "--renderer",
            name,
            "--out",
            str(root / name),
            *extra,
        )
        assert r.returncode == 0, r.stderr
        out[name] = root / name
    return root, out


def test_cli_writes_the_same_layout_and_metadata(runs):
    root, out = runs
    rel = {
        name: sorted(
            p.relative_to(d).as_posix()
            for p in d.rglob("*")
            if p.is_file()
            and "manifest" not in p.name
            and p.parent.name != "logs"
            and not p.name.startswith(".")
        )
        for name, d in out.items()
    }
    assert rel["mitsuba"] == rel["blender"] and any(
        p.endswith("_depth.exr") for p in rel["blender"]
    )
    metas = {name: json.loads(next(d.rglob("*_meta.json")).read_text()) for name, d in out.items()}

    def keys(d, prefix=""):
        return {prefix + k for k in d} | {
            x
            for k, v in d.items()
            if isinstance(v, dict) and k != "objects"
            for x in keys(v, prefix + k + ".")
        }

    assert keys(metas["mitsuba"]) == keys(metas["blender"])
    assert metas["blender"]["renderer"]["name"] == "blender"
    assert metas["blender"]["renderer"]["variant"].startswith("cycles-")
    assert (
        metas["mitsuba"]["lighting"] == metas["blender"]["lighting"]
    )  # one lighting draw per frame
    r = _hiss("validate", str(out["blender"]))
    assert r.returncode == 0, r.stdout + r.stderr


def test_blend_out_is_a_loadable_scene(runs):
    import bpy

    root, _ = runs
    path = root / "frame.blend"
    assert path.is_file() and not list(root.glob(".frame.tmp*"))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    names = {o.name for o in bpy.data.objects}
    assert {"ir_left", "ir_right", "color", "projector"} <= names
    assert any(n.startswith("obj_") for n in names)
    assert bpy.data.images["projector_pattern"].packed_file is not None
    bpy.ops.wm.read_factory_settings(use_empty=True)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--blend-out", "x.blend"], "--blend-out needs --renderer blender"),
        (["--renderer", "blender", "--blend-out", "x.png"], "must name a .blend"),
        (["--renderer", "blender", "--blender-device", "tpu"], "allowed: auto, cpu, gpu"),
        pytest.param(
            ["--renderer", "blender", "--blender-device", "gpu"],
            "finds no GPU",
            marks=pytest.mark.skipif(
                __import__("shutil").which("nvidia-smi") is not None,
                reason="this machine may have a GPU",
            ),
        ),
        (["--ir-integrator", "mnee"], "needs --renderer blender"),
        (["--renderer", "blender", "--blend-out", "{tmp}/a_file/x.blend"], "cannot write there"),
        (["--renderer", "blender", "--ir-integrator", "mne"], "allowed: hiss_ir, path, mnee"),
    ],
)
def test_bad_options_exit_2_and_write_nothing(tmp_path, args, needle):
    (tmp_path / "a_file").write_text("not a folder")
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    r = _hiss("render", "--scenes", "1", "--out", str(tmp_path / "out"), *args)
    assert r.returncode == 2 and needle in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


def test_blend_path_templates():
    from pathlib import Path

    from hiss_gen.run.render import RenderJobConfig

    def saved(path):
        cfg = RenderJobConfig(renderer="blender", blend_out=Path(path))
        return [
            (i, v) for i in range(2) for v in range(2) if cfg.blend_path(f"s{i}", i, v) is not None
        ]

    assert saved("/x/f.blend") == [(0, 0)]
    assert saved("/x/{scene}.blend") == [(0, 0), (1, 0)]
    assert saved("/x/v{view}.blend") == [(0, 0), (0, 1)]
    assert saved("/x/{scene}_{view}.blend") == [(0, 0), (0, 1), (1, 0), (1, 1)]
    cfg = RenderJobConfig(renderer="blender", blend_out=Path("/x/{scene}_{view}.blend"))
    assert cfg.blend_path("kitchen_000001", 1, 2) == Path("/x/kitchen_000001_2.blend")
