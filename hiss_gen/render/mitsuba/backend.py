"""The Mitsuba 3 renderer: compile (``compile.py``), load, render, and turn the film into the
frame arrays documented in :mod:`hiss_gen.format.schema`.

Reading order of :meth:`MitsubaRenderer.render`: variant + threads -> the frame's lighting (an
argument: the job draws it once per frame; when None it is drawn from ``settings.seed``) -> per
pass: the loaded scene of this pass (compiled and loaded once per scene, see
:class:`LoadedScenes`), its view and lighting parameters updated (``mi.traverse``), ``mi.render``
with a seed drawn from ``rng``, post-process.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hiss_gen.errors import HissError
from hiss_gen.render.lighting import FrameLighting, frame_lighting
from hiss_gen.render.post import (
    auto_exposure,
    camera_normals,
    gt_rgb,
    ir_sensor,
    mix_ir,
    nominal_exposure,  # noqa: F401
    render_seed,
    smooth_room_light,
    to_srgb8,
)
from hiss_gen.render.settings import PASSES, RenderSettings, check_passes, ir_model_for
from hiss_gen.spec import Scene, View
from hiss_gen.render.denoise import oidn_denoise
from hiss_gen.render.meshes import MeshCache
from hiss_gen.render.mitsuba.loader import load_mitsuba
from hiss_gen.render.mitsuba.compile import (
    compile_scene,
    decode_labels,
    ir_integrator_for,
    scene_shapes,
    sensor_index,
    structure_key,
    view_params,
)
from hiss_gen.render.mitsuba.variant import set_threads

_seed = render_seed


def make_opaque(mi, scene_obj) -> None:
    """Turn every scene parameter (colours, IORs, transforms, emitter power ...) into an opaque
    Dr.Jit variable, so that it is a kernel *input* rather than a literal baked into the kernel.

    Why: with literals every new lighting or camera pose compiles new kernels (about 1 to 2 s of
    LLVM time each); opaque, the views of a scene (and scenes of the same structure) reuse them.
    Shape-level parameters are skipped (see below); moving geometry (area lights) is therefore
    built as meshes whose vertex buffers are kernel inputs anyway."""
    import drjit as dr

    if not dr.is_jit_v(mi.Float):
        return
    params = mi.traverse(scene_obj)
    shapes = {s.id() for s in scene_obj.shapes()}
    changed = False
    for key in list(params.keys()):
        head, _, rest = key.partition(".")
        # shape-level values (transforms, sampling weights, buffers) stay: updating any of them
        # rebuilds the acceleration structure (about 0.5 s); their BSDFs and emitters are done
        if head in shapes and not rest.startswith(("bsdf.", "emitter.")):
            continue
        v = params[key]
        if dr.is_jit_v(v) or isinstance(v, mi.Transform4f):
            v = type(v)(v)
            dr.make_opaque(v)
            params[key] = v
            changed = True
    if changed:
        params.update()


def _mi_value(mi, cur, kind: str, value):
    """A :func:`hiss_gen.render.mitsuba.compile.view_params` value as the type of the parameter
    ``cur`` it replaces, opaque on JIT variants (a kernel input, so no recompile per view)."""
    import drjit as dr

    if kind == "transform":
        v = type(cur)(np.asarray(value, dtype=np.float64).tolist())
    elif kind == "buffer":
        v = type(cur)(np.ascontiguousarray(value, dtype=np.float32))
    elif kind in ("spectrum", "point"):
        v = type(cur)(*[float(x) for x in value])
    else:
        v = type(cur)(float(value))
    if dr.is_jit_v(v) or isinstance(v, mi.Transform4f):
        dr.make_opaque(v)
    return v


class LoadedScenes:
    """The loaded ``mi.Scene`` of each pass of ONE scene (a worker renders its scenes one after
    another), keyed by :func:`hiss_gen.render.mitsuba.compile.structure_key`: built on the first
    view that needs the pass, then every view (this one included, so the state never depends
    on which view came first: resume and any worker count give the same bytes) sets its camera,
    projector and lighting by ``params.update``. A new scene drops the old ones.

    Why: a ``load_dict`` per pass per view (compile 0.25-0.4 s + load 0.2-0.35 s at 640x360)
    was the fixed cost of every pass."""

    def __init__(self):
        self.key: str | None = None
        self.scenes: dict[str, tuple] = {}  # pass -> (mi.Scene, SceneParameters, {key: buffer set})

    def get(self, mi, key: str, pass_name: str, build, values: dict):
        """The loaded scene of ``pass_name`` with ``values`` (``view_params``) set. ``build()``
        compiles and loads it (with the same values) when this scene has not loaded it yet."""
        if key != self.key:
            self.clear()
            self.key = key
        if pass_name not in self.scenes:
            s = build()
            # vertex buffers hold what the tree was compiled with
            bufs = {k: v for k, (kind, v) in values.items() if kind == "buffer"}
            self.scenes[pass_name] = (s, mi.traverse(s), bufs)
        s, params, bufs = self.scenes[pass_name]
        for k, (kind, value) in values.items():
            if kind == "buffer":
                # a changed vertex buffer rebuilds the acceleration structure (0.3 CPU-s per
                # pass at 640x360): only when a light really moved
                if np.array_equal(bufs.get(k), value):
                    continue
                bufs[k] = value
            params[k] = _mi_value(mi, params[k], kind, value)
        params.update()
        return s

    def clear(self) -> None:
        """Free the loaded scenes now. A Python integrator and the scene reference each other,
        so without a collection the old scenes (and their Dr.Jit registry ids) would outlive the
        next load and change the next scene's kernels: a needless recompile."""
        import gc

        had = bool(self.scenes)
        self.scenes.clear()
        self.key = None
        if had:
            gc.collect()


def _opaque_seed(mi, seed: int):
    """The render seed as an opaque ``mi.UInt32`` on JIT variants. Why: a Python int is baked
    into the kernel as a literal, so every frame (a new seed per pass) compiled new kernels, a
    Dr.Jit kernel-cache miss each time (1 to 2 s of LLVM per pass); opaque, one kernel serves
    every seed, and the on-disk cache (~/.drjit) serves every later process. Same values."""
    import drjit as dr

    if not dr.is_jit_v(mi.Float):
        return int(seed)
    return dr.opaque(mi.UInt32, int(seed))


def _check_channels(img: np.ndarray, n: int, what: str) -> None:
    if img.ndim != 3 or img.shape[-1] != n:
        raise RuntimeError(
            f"unexpected Mitsuba film layout for {what}: shape {img.shape}, expected {n} channels"
        )


class MitsubaRenderer:
    """Mitsuba 3 backend (``get_renderer("mitsuba")``).

    ``variant``: a Mitsuba variant, or None for the automatic choice (``llvm_ad_rgb`` when a
    libLLVM >= 16 is found, else ``scalar_rgb``; ``RenderSettings.variant`` overrides per call).
    Keeps a mesh cache and the current scene's loaded passes (:class:`LoadedScenes`) across
    calls; the lighting is an input of every call, never state."""

    name = "mitsuba"

    def __init__(self, variant: str | None = None):

        self._variant = variant
        self.meshes = MeshCache()
        self.loaded = LoadedScenes()
        self.last_color_exposure: float | None = None  # of the last colour pass (auto or fixed)
        self.last_denoise_s: float | None = None  # wall seconds of the last colour denoise
        self._aov = None  # (variant, the aov integrator rendering the guides on scalar variants)
        self.last_ir_denoise_s: float | None = (
            None  # wall seconds of the last IR room-light denoise
        )
        self.last_variant: str | None = None

    def save_blend(self, scene, view, settings, lighting, path):
        """Not a Mitsuba feature: ``--blend-out`` needs ``--renderer blender`` (the render config
        refuses it up front; this is for API callers)."""
        raise HissError("save_blend (--blend-out) needs the blender renderer (--renderer blender)")

    def release(self) -> None:
        """Free the current scene: its loaded passes, Dr.Jit's cached allocations and in-memory
        kernels (later processes and scenes still find them in the on-disk kernel cache). A
        worker calls it after each scene; without it a worker's RSS grew by about 25 MiB per
        scene (bench/RESULTS.md, issue 12). The next render loads what it needs again."""
        self.loaded.clear()
        import sys

        dr = sys.modules.get("drjit")
        if dr is not None:
            dr.flush_malloc_cache()
            dr.flush_kernel_cache()

    # -- identity ----------------------------------------------------------------------------
    @property
    def variant(self) -> str:
        """The variant of the last render (or the one the next render would use)."""
        if self.last_variant is not None:
            return self.last_variant
        return self._mi(None).variant()

    @property
    def version(self) -> str:
        import mitsuba as mi

        return str(mi.__version__)

    def ir_integrator(self, settings: RenderSettings) -> str:
        """The IR integrator the IR pass runs with ``settings`` (scalar variants: ``path``)."""

        return ir_integrator_for(self._mi(settings), settings)

    def _mi(self, settings: RenderSettings | None):

        req = (
            settings.variant
            if settings is not None and settings.variant is not None
            else self._variant
        )
        mi = load_mitsuba(req)
        if settings is not None:
            set_threads(settings.threads)
        return mi

    # -- rendering -----------------------------------------------------------------------------
    def render(
        self,
        scene: Scene,
        view: View,
        passes: Sequence[str],
        settings: RenderSettings,
        rng: np.random.Generator,
        lighting: FrameLighting | None = None,
    ) -> dict[str, np.ndarray]:
        """Render ``passes`` (any of "gt", "color", "ir") of ``view``.

        Returns arrays named by :mod:`hiss_gen.format.schema`: gt -> ``depth`` (H, W) float32 m
        (planar z, 0 = no surface),
        ``normal`` (H, W, 3) float32 (left IR camera frame, OpenCV axes, facing the camera, 0 on
        background), ``instance`` (H, W) uint16, ``cls`` (H, W) uint8, ``rgb_gt`` (H, W, 3) uint8;
        color -> ``color`` (Hc, Wc, 3) uint8 sRGB; ir -> ``ir_l``, ``ir_r`` (H, W) uint8.
        ``lighting``: this frame's :class:`FrameLighting` (the job draws it once per frame with
        :func:`hiss_gen.render.lighting.frame_lighting`); None draws it from ``settings.seed``
        (so separate calls for the passes of one frame agree)."""
        passes = check_passes(passes)
        mi = self._mi(settings)
        self.last_variant = mi.variant()
        settings = settings.model_copy(
            update={"variant": mi.variant()}
        )  # compile_scene sets it too
        lighting = frame_lighting(scene, view, settings, rng, lighting)
        out: dict[str, np.ndarray] = {}
        for p in PASSES:  # fixed order: rng draws do not depend on the order asked
            if p in passes:
                out.update(getattr(self, f"_render_{p}")(mi, scene, view, settings, rng, lighting))
        return out

    def _load(self, mi, scene, view, pass_name, settings, lighting):
        """The loaded scene of ``pass_name``, set to ``view`` and ``lighting``."""

        def build():
            tree = compile_scene(scene, view, pass_name, settings, lighting, meshes=self.meshes)
            s = mi.load_dict(tree)
            del tree
            make_opaque(mi, s)
            return s

        integ = ir_integrator_for(mi, settings) if pass_name == "ir" else "hiss_ir"
        values = view_params(scene, view, pass_name, settings, lighting, integ)
        return self.loaded.get(
            mi, structure_key(scene, settings, lighting), pass_name, build, values
        )

    def _render_gt(self, mi, scene, view, settings, rng, lighting) -> dict[str, np.ndarray]:

        cam = np.asarray(view.cam_to_world, dtype=np.float64)
        r_cv, origin = cam[:3, :3], cam[:3, 3]
        if mi.variant().startswith("scalar"):
            # two renders: labels encoded in the albedo of the "gt" tree, then the shading
            s = self._load(mi, scene, view, "gt", settings, lighting)
            aov = np.array(mi.render(s, spp=1, seed=_opaque_seed(mi, 0)), dtype=np.float64)
            _check_channels(aov, 10, "gt (depth, position, normal, albedo)")
            valid, p, n = aov[..., 0] > 0, aov[..., 1:4], aov[..., 4:7]
            instance, cls = decode_labels(aov[..., 7:10])
            s = self._load(mi, scene, view, "gt_rgb", settings, lighting)
            img = np.array(mi.render(s, spp=1, seed=_opaque_seed(mi, _seed(rng))), dtype=np.float64)
            _check_channels(img, 6, "gt_rgb (rgb, albedo)")
            direct, alb = img[..., 0:3], img[..., 3:6]
        else:
            # one render (hiss_gt_rgb): shading, albedo, hit flag, position, normal, shape id
            import drjit as dr

            s = self._load(mi, scene, view, "gt_rgb", settings, lighting)
            img = np.array(mi.render(s, spp=1, seed=_opaque_seed(mi, _seed(rng))), dtype=np.float64)
            reg = np.array(dr.reinterpret_array(mi.UInt32, s.shapes_dr()), dtype=np.int64)
            keys = [shape.id() for shape in s.shapes()]
            _check_channels(img, 14, "gt_rgb (rgb, albedo, hit, position, normal, shape id)")
            direct, alb, valid = img[..., 0:3], img[..., 3:6], img[..., 6] > 0.5
            p, n, sid = img[..., 7:10], img[..., 10:13], np.rint(img[..., 13]).astype(np.int64)
            labels = {key: (inst, c) for key, _, _, _, _, inst, c in scene_shapes(scene)}
            lut = np.zeros(
                (max(int(reg.max(initial=0)), int(sid.max(initial=0))) + 1, 2), dtype=np.int64
            )
            for key, rid in zip(keys, reg):
                lut[rid] = labels.get(key, (0, 0))
            instance, cls = lut[sid, 0].astype(np.uint16), lut[sid, 1].astype(np.uint8)
        instance[~valid] = 0
        cls[~valid] = 0
        rel = (p - origin) @ r_cv  # camera-frame positions (OpenCV)
        depth = np.where(valid, rel[..., 2], 0.0).astype(np.float32)
        # direct light only: gt_rgb adds an ambient term proportional to the mean brightness
        return {
            "depth": depth,
            "normal": camera_normals(n, rel, r_cv, valid),
            "instance": instance,
            "cls": cls,
            "rgb_gt": gt_rgb(direct, alb, valid, settings),
        }

    def _render_color(self, mi, scene, view, settings, rng, lighting) -> dict[str, np.ndarray]:
        s = self._load(mi, scene, view, "color", settings, lighting)
        seed = _seed(rng)
        film = np.array(
            mi.render(s, spp=settings.spp_rgb, seed=_opaque_seed(mi, seed)), dtype=np.float64
        )
        img = film[..., :3]
        if settings.denoise == "oidn":
            # JIT variants: hiss_ir rendered the guides with the colour (rgb, albedo, normal)
            guides = film[..., 3:9] if film.shape[-1] == 9 else None
            img = self._denoise(
                mi,
                s,
                img,
                settings.spp_rgb,
                seed,
                settings.threads,
                settings.denoise_quality,
                guides,
            )
        exposure = settings.color_exposure or auto_exposure(img, settings.color_key)
        self.last_color_exposure = exposure
        return {"color": to_srgb8(img, exposure)}

    def _denoise(
        self,
        mi,
        s,
        img: np.ndarray,
        spp: int,
        seed: int,
        threads: int | None,
        quality: str = "fast",
        guides: np.ndarray | None = None,
    ) -> np.ndarray:
        """OIDN on the linear colour ``img`` (H, W, 3) of loaded scene ``s``, guided by albedo and
        shading normal ``guides`` (H, W, 6): on JIT variants the colour render's own AOVs
        (``hiss_ir`` with ``guides``); None (scalar variants, Mitsuba's ``path``) renders them with
        a separate ``aov`` render of the same scene, samples and seed. Draws nothing from the
        rng: the IR pass that follows gets the same seeds with and without the denoiser."""
        import time

        if guides is None:
            if self._aov is None or self._aov[0] != mi.variant():
                self._aov = (
                    mi.variant(),
                    mi.load_dict({"type": "aov", "aovs": "a:albedo,n:sh_normal"}),
                )
            guides = np.array(
                mi.render(s, integrator=self._aov[1], spp=spp, seed=_opaque_seed(mi, seed)),
                dtype=np.float64,
            )
        _check_channels(guides, 6, "color guides (albedo, normal)")
        t0 = time.perf_counter()
        out = oidn_denoise(
            img, guides[..., 0:3], guides[..., 3:6], threads=threads, quality=quality
        )
        self.last_denoise_s = time.perf_counter() - t0
        return out

    def render_ir_linear(
        self,
        scene: Scene,
        view: View,
        settings: RenderSettings,
        rng: np.random.Generator,
        lighting: FrameLighting | None = None,
    ) -> dict[str, np.ndarray]:
        """Both IR images before noise and quantisation: ``ir_l``, ``ir_r`` (H, W) float32,
        1.0 = full scale (for analysis; ``render(..., ["ir"])`` gives the 8-bit sensor images).
        ``lighting``: the frame's lighting (None: drawn from ``settings.seed`` as in :meth:`render`)."""
        mi = self._mi(settings)
        settings = settings.model_copy(update={"variant": mi.variant()})
        lighting = frame_lighting(scene, view, settings, rng, lighting)
        return self._ir_linear(mi, scene, view, settings, rng, lighting)

    def render_ir_components(
        self,
        scene: Scene,
        view: View,
        settings: RenderSettings,
        rng: np.random.Generator,
        lighting: FrameLighting | None = None,
    ):
        """The IR pair's two light components from one render: ``(dots, room)``, each
        ``{"ir_l", "ir_r"}`` (H, W) float32 at the nominal exposure (1.0 = full scale), the
        projector's light and the room's (lamps, daylight) at the lighting's analytic scale.
        :func:`hiss_gen.render.post.mix_ir` makes the frame's image of them."""
        mi = self._mi(settings)
        settings = settings.model_copy(update={"variant": mi.variant()})
        lighting = frame_lighting(scene, view, settings, rng, lighting)
        return self._ir_components(mi, scene, view, settings, rng, lighting)

    def _ir_components(self, mi, scene, view, settings, rng, lighting):
        """Both IR images in one render of the ``ir_pair`` batch sensor (one seed), split into the
        projector's (red) and the room's (green) channels (``shading.IR_DOTS_RGB``)."""
        s = self._load(mi, scene, view, "ir", settings, lighting)
        seed = _seed(rng)
        img = np.array(
            mi.render(
                s,
                sensor=sensor_index(s, "ir_pair"),
                spp=settings.spp_ir,
                seed=_opaque_seed(mi, seed),
            ),
            dtype=np.float64,
        )
        w = img.shape[1] // 2  # the batch film: left | right
        room = img[..., 1]
        if settings.ir_room_denoise != "none":
            room = self._denoise_room(mi, s, img, seed, settings)
        out = []
        for lin in (img[..., 0], room):
            lin = (lin * lighting.ir_exposure).astype(np.float32)
            out.append(
                {"ir_l": np.ascontiguousarray(lin[:, :w]), "ir_r": np.ascontiguousarray(lin[:, w:])}
            )
        return out[0], out[1]

    def _denoise_room(
        self, mi, s, img: np.ndarray, seed: int, settings: RenderSettings
    ) -> np.ndarray:
        """The room-light channel of the IR batch film ``img`` (H, 2W, C) without its Monte Carlo
        noise (``settings.ir_room_denoise``), each camera's half on its own, guided by albedo (and
        normal): ``hiss_ir``'s own AOVs (channels 3-8), else (the ``path`` integrator) an ``aov``
        render of the same samples. Returns (H, 2W) float64."""
        import time

        guides = img[..., 3:9] if img.shape[-1] == 9 else None
        if guides is None:
            if self._aov is None or self._aov[0] != mi.variant():
                self._aov = (
                    mi.variant(),
                    mi.load_dict({"type": "aov", "aovs": "a:albedo,n:sh_normal"}),
                )
            guides = np.array(
                mi.render(
                    s,
                    sensor=sensor_index(s, "ir_pair"),
                    integrator=self._aov[1],
                    spp=settings.spp_ir,
                    seed=_opaque_seed(mi, seed),
                ),
                dtype=np.float64,
            )
        _check_channels(guides, 6, "IR guides (albedo, normal)")
        t0 = time.perf_counter()
        w = img.shape[1] // 2
        halves = []
        for cols in (slice(0, w), slice(w, 2 * w)):  # never across the seam of the batch film
            room, g = img[:, cols, 1], guides[:, cols]
            if settings.ir_room_denoise == "oidn":
                grey = np.repeat(room[..., None], 3, axis=-1)
                halves.append(
                    oidn_denoise(
                        grey, g[..., 0:3], g[..., 3:6], threads=settings.threads, quality="fast"
                    ).mean(axis=-1)
                )
            else:
                halves.append(smooth_room_light(room, g[..., 0:3].mean(axis=-1)))
        self.last_ir_denoise_s = time.perf_counter() - t0
        return np.concatenate(halves, axis=1)

    def _ir_linear(self, mi, scene, view, settings, rng, lighting) -> dict[str, np.ndarray]:
        """Both IR images, the room light set to the frame's ratio on the image (``mix_ir``)."""
        dots, room = self._ir_components(mi, scene, view, settings, rng, lighting)
        return mix_ir(
            dots, room, lighting.ir_ambient_ratio, ir_model_for(settings, scene.rig).ae_roi
        )

    def _render_ir(self, mi, scene, view, settings, rng, lighting) -> dict[str, np.ndarray]:
        return ir_sensor(
            self._ir_linear(mi, scene, view, settings, rng, lighting),
            settings,
            rng,
            ir_model_for(settings, scene.rig),
            scene.rig.ir,
            nominal_exposure(lighting.ir_exposure, scene.rig.projector.power),
        )
