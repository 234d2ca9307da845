"""``hiss-gen render``: compose, settle and render N scenes into the D3RoMa folder layout
and/or WebDataset shards.

Reading order: config -> plan (scene index -> recipe, seed, split) -> per scene job
(:func:`hiss_gen.run.render_job.render_scene_job`): make the scene (compose + physics + views)
-> per view (:func:`render_view`): render passes, raw depth by SGBM -> write the frame
(:func:`build_meta` + the folder writer). Jobs run through :mod:`hiss_gen.run.dataset_run`
(workers, Ray, retries, manifest, resume). Since every seed derives from (base seed, scene index,
view index) a resumed or parallel run gives the same bytes as an uninterrupted serial one.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass
from typing import Literal
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, field_validator, model_validator

from hiss_gen.errors import HissError
from hiss_gen.spec.views import (
    VIEW_PROFILES,
    DistanceRange,
    ElevationRange,
    ViewDistribution,
    ViewOverrides,
)
from hiss_gen.assets.library import library_digest
from hiss_gen.compose import list_recipes, load_recipe
from hiss_gen.format.meta import frame_meta, objects_meta
from hiss_gen.render.settings import (
    DENOISE_QUALITIES,
    DENOISERS,
    IR_INTEGRATORS,
    IR_SAMPLERS,
    check_sampler_spp,
)
from hiss_gen.run.seeds import assign_split, frame_seed, scene_seed
from hiss_gen.sensor import (
    depth_to_disparity,
    get_rig,
    parse_resolution,
    raw_depth,
    register_rig_color,
    rig_poses,
    sgbm_params,
)

DEFAULT_SPLITS = {"train": 0.8, "val": 0.1, "test": 0.1}


#: Upper bounds checked before any work, far above a real run's (HISS: 4 views a scene, 2-16 spp), so
#: a typed extra zero or three is refused at once instead of hanging in the view sampler or renderer.
MAX_VIEWS = 1000
MAX_SCENES = 10_000_000
MAX_SPP = 4096


class RenderJobConfig(BaseModel):
    """Everything that defines a render run. Fields that change frames enter the config hash."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    scenes: int = Field(
        2,
        ge=1,
        le=MAX_SCENES,
        description="number of scenes to compose and render",
        json_schema_extra={"cli": {"required": True}},
    )
    out: Path = Field(
        Path("data"), description="output folder", json_schema_extra={"cli": {"required": True}}
    )
    recipes: list[str] = Field(
        default_factory=list,
        description="recipes to cycle, comma-separated "
        "and/or repeated (default: all bundled recipes)",
    )
    views_per_scene: int = Field(3, ge=1, le=MAX_VIEWS, description="camera views per scene")
    camera: str = Field(
        "d415",
        description="d415 | d435 | hiss | FILE.yaml (a rig file, e.g. from `hiss-gen calibrate`)",
    )
    resolution: str | None = Field(
        "640x360", description="WxH of the IR/depth images: 640x360 | 1280x720 | WxH"
    )
    spp_rgb: int = Field(
        2,
        ge=1,
        le=MAX_SPP,
        description="samples per pixel of the colour pass, denoised with OIDN (the default's "
        "quality against more samples: bench/RESULTS.md)",
    )
    spp_ir: int = Field(
        4,
        ge=1,
        le=MAX_SPP,
        description="samples per pixel of each IR image (multi-jittered; the default's SGBM "
        "error and time against other counts: bench/RESULTS.md)",
    )
    ir_sampler: Literal[IR_SAMPLERS] = Field(
        "multijitter",
        description="Mitsuba sampler of the IR pair: multijitter (correlated "
        "multi-jittered, any count) | ldsampler (low-discrepancy: 1, 4, 16, 64 ... spp) | "
        "stratified (squares) | independent | auto (stratified when --spp-ir is a square, "
        "else independent: the sampler before this option). Blender: Cycles' own pattern; "
        "only the default is accepted",
        json_schema_extra={"cli": {"metavar": "{" + ",".join(IR_SAMPLERS) + "}"}},
    )
    seed: int = Field(
        0, ge=0, le=2**63 - 1, description="base seed; per-frame seeds derive from it"
    )
    renderer: Literal["mitsuba", "blender"] = Field(
        "mitsuba",
        description="renderer backend: mitsuba | blender (optional extra hiss-gen[blender])",
    )
    ir_integrator: Literal[IR_INTEGRATORS] = Field(
        "hiss_ir",
        description="IR glass model: hiss_ir (projector shadow rays cross "
        "glass with Fresnel transmittance) | path (glass shadows the dots) | mnee "
        "(blender only: Cycles' shadow caustics)",
    )
    denoise: Literal[DENOISERS] = Field(
        "oidn",
        description="colour-pass denoiser: oidn (Intel Open Image Denoise with albedo "
        "+ normal guides) | none. Never applied to the IR images",
        json_schema_extra={"cli": {"metavar": "{oidn,none}"}},
    )
    denoise_quality: Literal[DENOISE_QUALITIES] = Field(
        "fast",
        description="OIDN quality: fast | balanced | high (fast: about as close to a "
        "reference as high, and faster; figures: bench/RESULTS.md)",
        json_schema_extra={"cli": {"metavar": "{fast,balanced,high}"}},
    )
    ir_room_denoise: Literal["auto", "smooth", "oidn", "none"] = Field(
        "auto",
        description="IR pass: take the Monte Carlo noise out of the room light's component "
        "alone, before the dots are added (the dots stay as rendered): smooth (its irradiance "
        "smoothed over 3 px; cheap) | oidn (Open Image Denoise, far slower; Mitsuba only) | "
        "none. auto: smooth (figures: bench/RESULTS.md)",
    )
    variant: Literal["auto", "cuda", "llvm", "scalar"] = Field(
        "auto",
        description="Mitsuba variant: auto (cuda_ad_rgb when Dr.Jit finds a CUDA device, else "
        "llvm_ad_rgb with a libLLVM >= 16, else scalar_rgb) | cuda | llvm | scalar; the same integrators "
        "on each; recorded in the frame meta (renderer.variant), not in the hash",
    )
    blender_device: Literal["auto", "cpu", "gpu"] = Field(
        "auto", description="Blender Cycles device: auto | cpu | gpu (not in the hash)"
    )
    blend_out: Path | None = Field(
        None,
        description="blender: save an inspection .blend of the first frame at this path, or of "
        "every frame when the path holds {scene} and/or {view} (not in the hash)",
        json_schema_extra={"cli": {"metavar": "FILE.blend"}},
    )
    threads: int | None = Field(
        None, ge=1, le=1024, description="render threads (default: all cores)"
    )
    objects_from: Path | None = Field(
        None,
        description="folder of object meshes (GLB/OBJ/PLY/USD, optional sidecar YAML) replacing "
        "every recipe's objects_from (see README 'Objects')",
        json_schema_extra={"cli": {"metavar": "DIR"}},
    )
    ir_noise: bool = Field(True, description="disable the IR sensor noise (shot + read noise)")
    splits: dict[str, float] = Field(
        default_factory=lambda: dict(DEFAULT_SPLITS), json_schema_extra={"cli": {"hidden": True}}
    )
    view_profile: str | None = Field(
        None,
        description="camera distribution: tabletop (0.5-0.95 m, 32-90 deg elevation; the default) | "
        "room (0.4-1.5 m, 25-85 deg); replaces each recipe's views:",
        json_schema_extra={
            "cli": {"metavar": "PROFILE", "allowed": ", ".join(sorted(VIEW_PROFILES))}
        },
    )
    view_distance: DistanceRange | None = Field(
        None,
        description="camera-to-target distance range in m, LO,HI within (0.1, 10), e.g. 0.35,1.0 "
        "(replaces the profile's / recipe's)",
        json_schema_extra={
            "cli": {
                "metavar": "LO,HI",
                "allowed": "two numbers LO,HI in metres with 0.1 < LO <= HI < 10, e.g. 0.35,1.0",
            }
        },
    )
    view_elevation: ElevationRange | None = Field(
        None,
        description="camera elevation range in degrees above the horizontal, LO,HI within [0, 90], "
        "e.g. 32,90 (replaces the profile's / recipe's)",
        json_schema_extra={
            "cli": {
                "metavar": "LO,HI",
                "allowed": "two numbers LO,HI in degrees above the horizontal with "
                "0 <= LO <= HI <= 90, e.g. 32,90",
            }
        },
    )

    _views: tuple | None = PrivateAttr(default=None)

    @field_validator("recipes", mode="before")
    @classmethod
    def _recipes(cls, v):
        if isinstance(v, str):
            v = [v]
        if not isinstance(v, list):
            return v
        names = [r.strip() for part in v for r in str(part).split(",") if r.strip()]
        if v and not names:  # `--recipes ,` is a mistake, not "every recipe"
            raise ValueError(
                f"no recipe names in {','.join(map(str, v))[:40]!r}; give names such as "
                "kitchen,office (`hiss-gen scenes` lists them) or leave the option out for all"
            )
        return names

    @field_validator("resolution")
    @classmethod
    def _resolution(cls, v):
        if v is not None:
            try:
                parse_resolution(v)  # refused here, naming --resolution, not later in a worker
            except HissError as e:
                raise ValueError(str(e)) from None
        return v

    @field_validator("blend_out")
    @classmethod
    def _blend_out(cls, v):
        return v.absolute() if v is not None else v  # workers (and Ray nodes) may run elsewhere

    @field_validator("objects_from")
    @classmethod
    def _objects_from(cls, v):
        return v.absolute() if v is not None else v

    @field_validator("view_profile")
    @classmethod
    def _view_profile(cls, v):
        return ViewOverrides(profile=v).profile

    def view_overrides(self) -> ViewOverrides | None:
        """The ``--view-*`` options as a :class:`hiss_gen.spec.ViewOverrides` (None: none given)."""
        o = ViewOverrides(
            profile=self.view_profile,
            distance=self.view_distance,
            elevation_deg=self.view_elevation,
        )
        return None if o.is_empty() else o

    def view_distributions(self) -> dict[str, ViewDistribution]:
        """recipe -> the camera distribution its views use (default profile < recipe's
        ``views:`` < the ``--view-*`` options)."""

        o = self.view_overrides()
        key = (tuple(self.recipes or list_recipes()), o)
        if self._views is None or self._views[0] != key:  # cached: frame_hash() runs per scene
            self._views = (key, {r: load_recipe(r).view_distribution(o) for r in key[0]})
        return self._views[1]

    @field_validator("splits")
    @classmethod
    def _splits(cls, v):
        if not v or any(f < 0 for f in v.values()) or sum(v.values()) <= 0:
            raise ValueError(f"split fractions must be >= 0 and sum > 0, got {v}")
        return v

    def hashed_fields(self) -> dict:
        """The fields that change frame content (the manifest's ``config``, and the hash)."""
        keys = (
            "recipes",
            "views_per_scene",
            "camera",
            "resolution",
            "spp_rgb",
            "spp_ir",
            "seed",
            "renderer",
            "ir_noise",
            "splits",
        )
        d = {k: getattr(self, k) for k in keys}
        # added after the first release: they enter only when not the default, so the frames of
        # earlier (Mitsuba, hiss_ir) runs stay complete
        if self.ir_integrator != "hiss_ir":
            d["ir_integrator"] = self.ir_integrator
        if (
            self.ir_sampler != "auto" and self.renderer != "blender"
        ):  # releases before the option: auto
            d["ir_sampler"] = self.ir_sampler
        if self.denoise != "none":  # frames of releases before the denoiser are noisy
            d["denoise"] = self.denoise
            if self.denoise_quality != "high":  # releases before the option denoised at "high"
                d["denoise_quality"] = self.denoise_quality
        if self.room_denoiser() != "none":  # frames of releases before the option: none
            d["ir_room_denoise"] = self.room_denoiser()
        if self.renderer == "blender":
            d["blender_device"] = self.blender_device  # Cycles CPU and GPU differ in the last bits
        if self.objects_from is not None:  # the library's files (and sidecars) by content
            d["objects_from"] = library_digest(self.objects_from)
        # the resolved camera distribution (one, or one per recipe when they differ); left out
        # when every recipe uses the 'room' profile, the views of releases before profiles, so
        # their datasets resume with --view-profile room
        dists = {r: v.model_dump(mode="json") for r, v in self.view_distributions().items()}
        room = VIEW_PROFILES["room"].model_dump(mode="json")
        if any(v != room for v in dists.values()):
            first = next(iter(dists.values()))
            d["views"] = first if all(v == first for v in dists.values()) else dists
        return d

    def frame_hash(self) -> str:
        """sha256 (16 hex) of :meth:`hashed_fields` (and the camera file's bytes)."""
        d = self.hashed_fields()
        if self.camera.endswith((".yaml", ".yml")) and Path(self.camera).is_file():
            d["camera_file"] = hashlib.sha256(Path(self.camera).read_bytes()).hexdigest()
        d.update(self._sensor_hash())
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]

    def _sensor_hash(self) -> dict:
        """The resolved rig's sensor model (projector, IR imager, matcher) and the bytes of a
        pattern file: a preset recalibrated in a new release, or an edited pattern PNG, changes
        the frames, so a resume must not mix them."""

        try:
            rig = get_rig(
                self.camera,
                resolution=parse_resolution(self.resolution) if self.resolution else None,
            )
        except HissError:
            return {}  # reported where the camera is resolved, before anything is written
        model = {
            "projector": rig.projector.model_dump(mode="json"),
            "ir_model": rig.ir_model.model_dump(mode="json"),
            "matcher": rig.matcher.model_dump(mode="json"),
        }
        out = {
            "sensor_model": hashlib.sha256(json.dumps(model, sort_keys=True).encode()).hexdigest()[
                :16
            ]
        }
        pat = Path(rig.projector.pattern)
        if pat.suffix.lower() == ".png" and pat.is_file():
            out["pattern_file"] = hashlib.sha256(pat.read_bytes()).hexdigest()
        return out

    # ir_integrator, ir_sampler, denoise, denoise_quality, blender_device: Literal choices, their
    # message (with the closest name) from hiss_gen.options.build

    @model_validator(mode="after")
    def _blender_only(self):
        if self.renderer != "blender":
            if self.blend_out is not None:
                raise ValueError("--blend-out needs --renderer blender")
            if self.ir_integrator == "mnee":
                raise ValueError(
                    "--ir-integrator mnee (Cycles' shadow caustics) needs --renderer blender; "
                    f"renderer {self.renderer!r} allows: hiss_ir, path"
                )
            check_sampler_spp(self.ir_sampler, self.spp_ir, "--spp-ir", "--ir-sampler")
        elif self.ir_sampler != type(self).model_fields["ir_sampler"].default:
            raise ValueError(
                f"--ir-sampler {self.ir_sampler} is a Mitsuba sampler; --renderer blender renders "
                f"with Cycles' own sampling pattern (leave --ir-sampler at its default)"
            )
        elif self.variant != "auto":
            raise ValueError(
                f"--variant {self.variant} is a Mitsuba variant; --renderer blender uses "
                "--blender-device"
            )
        elif self.ir_room_denoise == "oidn":
            raise ValueError(
                "--ir-room-denoise oidn is Mitsuba only; with --renderer blender use auto "
                "(smooth) or none"
            )
        if self.blend_out is not None and self.blend_out.suffix != ".blend":
            raise ValueError(f"--blend-out must name a .blend file, got {str(self.blend_out)!r}")
        return self

    def blend_path(self, scene_id: str, scene_index: int, view: int) -> Path | None:
        """Where to save the inspection .blend of a frame, or None (see ``blend_out``): a path
        with ``{scene}`` saves that view of every scene, with ``{view}`` every view of those
        scenes; without them only scene 0, view 0."""
        if self.blend_out is None:
            return None
        s = str(self.blend_out)
        every_scene, every_view = "{scene}" in s, "{view}" in s
        if (scene_index == 0 or every_scene) and (view == 0 or every_view):
            return Path(s.replace("{scene}", scene_id).replace("{view}", str(view)))
        return None

    def room_denoiser(self) -> str:
        """The IR room-light denoiser this run uses (``ir_room_denoise`` with ``auto`` resolved)."""
        if self.ir_room_denoise == "auto":
            return "smooth"
        return self.ir_room_denoise

    def renderer_options(self) -> dict:
        """Keyword options of ``get_renderer(self.renderer, ...)``."""
        return {"device": self.blender_device} if self.renderer == "blender" else {}


@dataclass
class SceneJob:
    """One unit of work: one scene with all its views."""

    index: int
    recipe: str
    seed: int
    split: str


def plan_jobs(cfg: RenderJobConfig) -> list[SceneJob]:
    """Scene index -> (recipe, seed, split); recipes cycle in the given order."""

    recipes = cfg.recipes or list_recipes()
    for r in recipes:
        load_recipe(r)  # fail early with the recipe's own error
    return [
        SceneJob(
            i,
            recipes[i % len(recipes)],
            scene_seed(cfg.seed, i),
            assign_split(cfg.seed, i, cfg.splits),
        )
        for i in range(cfg.scenes)
    ]


def build_meta(
    scene, view, rig, job: SceneJob, cfg: RenderJobConfig, renderer, settings, extra: dict
) -> dict:
    """The per-frame metadata dict (:func:`hiss_gen.format.meta.frame_meta`, DATASET_FORMAT.md)."""

    renderer_meta = {
        "name": renderer.name,
        "version": renderer.version,
        "variant": renderer.variant,
        "spp_rgb": cfg.spp_rgb,
        "spp_ir": cfg.spp_ir,
        "ir_sampler": "cycles"
        if cfg.renderer == "blender"
        else cfg.ir_sampler,  # Cycles' own pattern
        "ir_integrator": renderer.ir_integrator(settings),
        "denoise": cfg.denoise,
        "ir_room_denoise": cfg.room_denoiser(),
    }
    if cfg.denoise != "none":
        renderer_meta["denoise_quality"] = cfg.denoise_quality
    return frame_meta(
        rig,
        rig_poses(rig, np.asarray(view.cam_to_world)),
        scene_id=scene.scene_id,
        view=view.index,
        split=job.split,
        seed=frame_seed(cfg.seed, job.index, view.index),
        scene_seed=job.seed,
        scene_index=job.index,
        recipe=scene.recipe,
        surface=view.support,
        objects=objects_meta(scene.objects),
        renderer=renderer_meta,
        config_hash=cfg.frame_hash(),
        sgbm=sgbm_params(rig),
        view_distribution=(
            scene.view_distribution.model_dump(mode="json")
            if scene.view_distribution is not None
            else None
        ),
        **extra,
    )


def render_view(
    scene, view, rig, renderer, settings, rng, timings: dict, lighting
) -> dict[str, np.ndarray]:
    """Render all passes of one view under ``lighting`` (the frame's
    :class:`hiss_gen.render.lighting.FrameLighting`, drawn once by the job) and run the sensor
    model. Returns the frame arrays (keys of :mod:`hiss_gen.format.schema`); adds wall seconds
    per stage to ``timings``."""

    frame: dict[str, np.ndarray] = {}
    for pass_name, stage in (("gt", "pass_one"), ("color", "color"), ("ir", "ir_pair")):
        t0 = time.perf_counter()
        out = renderer.render(scene, view, [pass_name], settings, rng, lighting)
        timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - t0
        frame.update(out)
    t0 = time.perf_counter()
    frame["raw_disp"], frame["raw_depth"] = raw_depth(frame["ir_l"], frame["ir_r"], rig)
    timings["sgbm"] = timings.get("sgbm", 0.0) + time.perf_counter() - t0
    depth = frame["depth"]
    frame["disp"] = depth_to_disparity(
        depth, rig
    )  # the sensor's own conversion, as validate checks it
    if "color" in frame:  # the colour image registered to the left IR camera, and its mask
        frame["color_ir"], frame["color_ir_mask"] = register_rig_color(frame["color"], depth, rig)
    return frame
