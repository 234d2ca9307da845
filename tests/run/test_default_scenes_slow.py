"""Default jobs render every scene (slow: real recipes, compose + physics + every pass).

Regression: ``hiss-gen render --scenes 8 --views-per-scene 3 --seed 5`` lost scene 6 (bedroom,
seed 913970131: two lamps off in its first view) on all three attempts with ``KeyError:
'light_02_lamp1.intensity.value'`` (see tests/render/test_lamp_params.py). Seed 5 keeps that
scene in the 60."""

import json

import pytest

pytestmark = pytest.mark.slow


def _failures(m: dict) -> list[str]:
    return [
        f"scene {s['index']} ({s.get('recipe')}, seed {s['seed']}): {s.get('error')} [{s.get('error_log')}]"
        for s in m["scenes"]
        if s["status"] != "done"
    ]


def test_failing_bedroom_scene(tmp_path):
    """The scene that failed, alone (its job from the same plan), at 160x90."""
    from hiss_gen.run.render import RenderJobConfig
    from hiss_gen.run.render_job import plan, render_scene_job

    cfg = RenderJobConfig(
        scenes=8, views_per_scene=3, seed=5, resolution="160x90", out=tmp_path / "ds"
    )
    job = plan(cfg)[6]
    assert (job["recipe"], job["seed"]) == ("bedroom", 913970131)
    rec = render_scene_job({**job, "out": str(tmp_path / "ds"), "threads": None})
    assert rec["status"] == "done" and len(rec["frames"]) == 3


def test_60_default_scenes_3_views(tmp_path):
    """60 default scenes x 3 views at 160x90: no scene fails."""
    from hiss_gen.run.dataset_run import RunOptions
    from hiss_gen.run.render import RenderJobConfig
    from hiss_gen.run.render_job import render_dataset

    out = tmp_path / "ds"
    cfg = RenderJobConfig(scenes=60, views_per_scene=3, seed=5, resolution="160x90", out=out)
    s = render_dataset(cfg, progress=False, opts=RunOptions(progress=False))
    m = json.loads((out / "manifest.json").read_text())
    assert s.failed == 0, _failures(m)
    assert m["counts"]["scenes"] == {"done": 60, "failed": 0} and m["counts"]["frames"] == 180
