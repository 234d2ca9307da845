"""The render job: one scene (compose + settle + views + every pass + SGBM) per call, as a
module-level function the executors can pickle. Also the planner turning a
:class:`hiss_gen.run.render.RenderJobConfig` into job dicts, and :func:`render_run`, the
``hiss-gen render`` entry with layouts, workers, Ray, resume and failure records, behind
:func:`render_dataset`, which checks the whole config before anything is written.

A worker process keeps its rig and renderer between jobs (``_STATE``, keyed by the config), so
the renderer starts once per worker, not once per scene.
"""

from __future__ import annotations

import importlib.util
import time
from pathlib import Path

from hiss_gen.assets.library import load_library
from hiss_gen.compose import list_recipes, load_recipe
from hiss_gen.dataset.folder import frame_prefix, is_complete, write_frame
from hiss_gen.dataset.manifest import frame_record, objects_per_class
from hiss_gen.errors import ConfigError
from hiss_gen.io import check_outputs_apart, writable_folder
from hiss_gen.render import RenderSettings, get_renderer
from hiss_gen.render.blender.backend import probe_variant
from hiss_gen.render.mitsuba.variant import variant_for
from hiss_gen.render.denoise import check_denoiser
from hiss_gen.render.lighting import FrameLighting, frame_lighting
from hiss_gen.run.dataset_run import RunOptions, run_dataset, usable_cores
from hiss_gen.run.render import RenderJobConfig, SceneJob, build_meta, plan_jobs, render_view
from hiss_gen.run.scene_job import make_scene
from hiss_gen.run.seeds import frame_seed, view_rng
from hiss_gen.sensor import get_rig, parse_resolution

_STATE: dict = {}


def plan(cfg) -> list[dict]:
    """Job dicts (index, recipe, seed, split, scene_id, frame_seeds, config, threads) of a run.

    Scene ids are ``{recipe slug}_{scene index:06d}``: unique within a run whatever the seeds."""

    slugs = {}
    jobs = []
    for j in plan_jobs(cfg):
        if j.recipe not in slugs:
            slugs[j.recipe] = load_recipe(j.recipe).slug
        jobs.append(
            {
                "index": j.index,
                "recipe": j.recipe,
                "seed": j.seed,
                "split": j.split,
                "scene_id": f"{slugs[j.recipe]}_{j.index:06d}",
                "frame_seeds": [
                    frame_seed(cfg.seed, j.index, v) for v in range(cfg.views_per_scene)
                ],
                "config": cfg.model_dump(mode="json"),
            }
        )
    return jobs


def _state(config: dict, threads: int | None):

    key = (repr(sorted(config.items())), threads)
    if key not in _STATE:
        _STATE.clear()
        cfg = RenderJobConfig(**config)
        res = parse_resolution(cfg.resolution) if cfg.resolution else None
        rig = get_rig(cfg.camera, resolution=res)
        renderer = get_renderer(cfg.renderer, **cfg.renderer_options())
        settings = RenderSettings(
            spp_rgb=cfg.spp_rgb,
            spp_ir=cfg.spp_ir,
            ir_sampler=cfg.ir_sampler,
            threads=threads or cfg.threads,
            ir_noise=cfg.ir_noise,
            ir_integrator=cfg.ir_integrator,
            denoise=cfg.denoise,
            denoise_quality=cfg.denoise_quality,
            ir_room_denoise=cfg.room_denoiser(),
            variant=variant_for(cfg.variant) if cfg.renderer != "blender" else None,
        )
        _STATE[key] = (cfg, rig, renderer, settings)
    return _STATE[key]


def render_scene_job(job: dict) -> dict:
    """Render scene ``job["index"]`` into the folder layout under ``job["out"]`` (frames already
    complete with the same config hash are kept, only hashed) and return its manifest record."""

    cfg, rig, renderer, settings_base = _state(job["config"], job.get("threads"))
    out = Path(job["out"])
    sj = SceneJob(int(job["index"]), job["recipe"], int(job["seed"]), job["split"])
    timings: dict[str, float] = {}
    scene, t = make_scene(
        sj.recipe,
        sj.seed,
        rig,
        cfg.views_per_scene,
        scene_id=job.get("scene_id"),
        views=cfg.view_distributions()[sj.recipe],
        objects_from=str(cfg.objects_from) if cfg.objects_from else None,
    )
    timings.update(compose=t.compose, physics=t.physics + t.views)
    h = cfg.frame_hash()
    frames = []
    meta = None
    rendered = 0
    for view in scene.views:
        prefix = frame_prefix(out, sj.split, scene.scene_id, view.support, view.index)
        settings = settings_base.model_copy(
            update={"seed": frame_seed(cfg.seed, sj.index, view.index)}
        )
        blend = cfg.blend_path(scene.scene_id, sj.index, view.index)
        if is_complete(prefix, h):
            import json

            meta = json.loads((prefix.parent / f"{prefix.name}_meta.json").read_text())
            frames.append(frame_record(out, prefix, meta))
            if blend is not None and not blend.is_file() and "lighting" in meta:
                # resumed after the frame but before its .blend: the frame's own lighting

                renderer.save_blend(scene, view, settings, FrameLighting(**meta["lighting"]), blend)
            continue
        rng = view_rng(cfg.seed, sj.index, view.index)
        # the frame's lighting, drawn once (from the frame seed) and passed to every pass
        lighting = frame_lighting(scene, view, settings, rng)
        frame = render_view(scene, view, rig, renderer, settings, rng, timings, lighting)
        extra = {"lighting": lighting.model_dump(mode="json")}
        meta = build_meta(scene, view, rig, sj, cfg, renderer, settings, extra)
        cls = frame.pop("cls", None)
        t0 = time.perf_counter()
        write_frame(prefix, frame, meta)
        timings["writing"] = timings.get("writing", 0.0) + time.perf_counter() - t0
        frames.append(frame_record(out, prefix, meta, cls))
        rendered += 1
        if blend is not None:
            renderer.save_blend(scene, view, settings, lighting, blend)
    # the scene JSON re-renders every frame; written after them, atomically
    scene.save(out / sj.split / scene.scene_id / "scene.json")
    renderer.release()  # the next job is another scene: free this one's renderer state
    objs = {str(o.id): {"cls": o.material.cls} for o in scene.objects}
    objs.update({str(p.id): {"cls": p.material.cls} for o in scene.objects for p in o.parts})
    return {
        "index": sj.index,
        "scene_id": scene.scene_id,
        "recipe": scene.recipe,
        "seed": sj.seed,
        "split": sj.split,
        "status": "done",
        "error": None,
        "objects": objects_per_class(objs),
        "frames": frames,
        "_timings": {k: round(v, 3) for k, v in timings.items()},
        "_frames_rendered": rendered,
    }


def render_run(cfg, opts, progress: bool = True):
    """``hiss-gen render`` with :class:`hiss_gen.run.dataset_run.RunOptions` ``opts``: plan, then
    :func:`hiss_gen.run.dataset_run.run_dataset` with :func:`render_scene_job`."""

    jobs = plan(cfg)  # validates recipes before anything is written
    threads = cfg.threads
    busy = min(opts.workers, len(jobs))  # the local executor starts no more workers than jobs
    if threads is None and opts.executor == "local" and busy > 1:
        threads = max(1, usable_cores() // busy)  # K renderers share the cores
    for j in jobs:
        j["threads"] = threads
    config = cfg.hashed_fields()
    opts.progress = progress
    return run_dataset(
        cfg.out,
        jobs,
        render_scene_job,
        config=config,
        config_hash=cfg.frame_hash(),
        base_seed=cfg.seed,
        opts=opts,
    )


def render_dataset(cfg: RenderJobConfig, progress: bool = True, opts=None):
    """Render (or resume) the run described by ``cfg`` with run options ``opts``
    (:class:`hiss_gen.run.dataset_run.RunOptions`: layout, workers, executor, retries).
    Returns the :class:`hiss_gen.run.dataset_run.RunSummary`."""

    # Bad camera / resolution / renderer / denoiser values fail here, before anything is written.
    check_denoiser(cfg.denoise, cfg.renderer)
    if cfg.renderer != "blender":
        variant_for(cfg.variant)  # --variant cuda without a CUDA device, llvm without libLLVM
    if cfg.room_denoiser() == "oidn":
        check_denoiser("oidn", cfg.renderer, "--ir-room-denoise")
    # the dataset folder is this run's own (a resume); it must not hold or be inside an input
    check_outputs_apart(
        [("--out", cfg.out), ("--blend-out", cfg.blend_out)],
        [
            ("--camera", cfg.camera if Path(cfg.camera).expanduser().is_file() else None),
            ("--objects-from", cfg.objects_from),
            *[("--recipes", r) for r in cfg.recipes if Path(r).expanduser().is_file()],
        ],
        own_dataset=cfg.out,
    )

    if cfg.objects_from is not None:  # every library mesh read and checked
        load_library(cfg.objects_from)
    else:  # the recipes' own object libraries
        for name in cfg.recipes or list_recipes():
            r = load_recipe(name)
            if r.objects_from:
                load_library(r.resolve(r.objects_from))
    rig = get_rig(
        cfg.camera, resolution=parse_resolution(cfg.resolution) if cfg.resolution else None
    )
    for cam, k in (("ir", rig.ir), ("color", rig.color)):
        if abs(k.fy - k.fx) > 1e-3 * k.fx:  # both backends render square pixels only
            raise ConfigError(
                f"--camera {cfg.camera}: {cam}.fx = {k.fx} and {cam}.fy = {k.fy} differ; "
                f"the renderers need square pixels (fx == fy)"
            )
    if cfg.renderer == "blender":
        # resolve --blender-device auto here, once: the device enters the frame hash, so a
        # resume on a machine that would pick the other device does not mix CPU and GPU frames
        # (and 'gpu' without a GPU fails before anything is written)
        if importlib.util.find_spec("bpy") is None:
            get_renderer("blender")  # the install hint

        variant = probe_variant(cfg.blender_device)  # in a child: this process stays bpy-free
        cfg = cfg.model_copy(
            update={"blender_device": "gpu" if variant.startswith("cycles-gpu") else "cpu"}
        )
        if cfg.blend_out is not None:
            writable_folder(cfg.blend_out.parent, "--blend-out", target=cfg.blend_out)
    else:
        get_renderer(cfg.renderer, **cfg.renderer_options())
    return render_run(cfg, opts or RunOptions(), progress)
