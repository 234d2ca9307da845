"""``hiss_ir``: a path tracer whose projector light crosses glass.

Why: the dot projector is a point (delta) light a few centimetres from the IR cameras. In a
unidirectional path tracer (Mitsuba's ``path``) its light can only arrive by next-event shadow
rays, and any glass surface blocks them; BSDF sampling never hits a point light. So the table
seen *through* a glass is exactly the patch that the glass shadows from the projector, and it
renders black (RENDERING_NOTES.md), while a real D415 sees (refracted) dots through clear glass.

What this integrator does (vectorised, Dr.Jit symbolic loops; LLVM/CUDA variants):

* Camera paths as in ``path``: BSDF sampling through every material (so dots are seen through
  glass and in mirrors), Russian roulette, next-event estimation of the room lights with MIS.
* The projector is the scene emitter with id ``projector`` and sampling weight 0, so the room
  light sampling never picks it. At every non-delta vertex a projector sample is taken and its
  shadow ray is traced as a *transmittance* ray: at each surface it crosses, the surface's BSDF
  is sampled with a transmission-only context in importance mode, which returns the Fresnel
  transmittance (1 - F) times the tint for ``dielectric``, the multiple-reflection transmittance
  for ``thindielectric``, a microfacet estimate for ``roughdielectric``, and 0 for any opaque
  material (the ray is blocked). The ray itself goes straight on: the refraction offset is
  ignored, which is nearly exact for thin walls (cups, glasses, bottles) and an approximation for
  solid glass. Each crossing is evaluated at the outside angle (for a wall, the exit Fresnel term
  of the refracted ray equals the entry one by reciprocity), so a straight ray never totally
  reflects inside a wall.

* Path length is counted in *diffuse* scattering events (``max_diffuse``); glossy and delta
  events (metal, glass, glazes) are free up to ``max_depth`` vertices, with Russian roulette. So a
  view through both walls of a cup or in brushed steel costs no bounce budget, while the closed
  rooms of the scenes do not pay for 8 diffuse bounces. At the last light-gathering vertex the
  light samples take full weight (no MIS), which saves the extra ray MIS would need there.
  Without a projector this is a plain unidirectional MIS path tracer, used for the colour pass
  (tests check it against Mitsuba's ``path``).

Properties:

* ``max_diffuse`` (int, default 2): diffuse events that gather light (1 = direct light only).
* ``max_depth`` (int, 12): all vertices, glass and mirror events included.
* ``rr_depth`` (int, 2): Russian roulette after this many diffuse events (or from vertex
  ``rr_depth + 4`` on).
* ``projector_bounces`` (int, 1): diffuse events after which the projector is still sampled; 1
  gives the dots and their reflections and refractions, and leaves out their faint diffuse
  interreflection, which would cost a second transmittance ray.
* ``max_crossings`` (int, 8): surfaces a projector shadow ray may cross.
* ``glass_shadows`` (bool, True): False makes projector shadow rays opaque, like ``path``.
* ``guides`` (bool, False): also return the first hit's albedo (``a``, 3) and shading normal
  (``n``, 3, world space), 0 where the camera ray misses, as AOVs: the denoiser's guides from
  the colour samples themselves (Mitsuba's ``aov`` albedo and ``sh_normal``), which saved a
  second render of the colour pass (issue 12). They draw no random numbers, so the radiance is
  the same with and without them.
"""

from __future__ import annotations

# Imported only by the Mitsuba backend, after the variant is set. ``mi`` is Mitsuba's alias module
# (it resolves to the current variant); the class is built per variant by ``register``.
import math

import drjit as dr
import mitsuba as mi

_REGISTERED: set[str] = set()
NAME = "hiss_ir"
PROJECTOR_ID = "projector"  # the scene key of the dot projector
GT_NAME = "hiss_gt_rgb"


def register() -> None:
    """Register ``hiss_ir`` and ``hiss_gt_rgb`` for the current variant (once per variant)."""
    variant = mi.variant()
    if variant in _REGISTERED:
        return
    ir_cls, gt_cls = _make_class(), _make_gt_class()
    mi.register_integrator(NAME, lambda props: ir_cls(props))
    mi.register_integrator(GT_NAME, lambda props: gt_cls(props))
    _REGISTERED.add(variant)


def mis_weight(pdf_a, pdf_b):
    """Power heuristic; 0 where undefined."""
    a2 = dr.square(pdf_a)
    w = a2 / (a2 + dr.square(pdf_b))
    return dr.select(dr.isfinite(w), w, 0.0)


def _make_class():

    class HissIRIntegrator(mi.SamplingIntegrator):
        def __init__(self, props):
            super().__init__(props)
            self.max_depth = int(props.get("max_depth", 12))
            self.max_diffuse = int(props.get("max_diffuse", 2))
            self.rr_depth = int(props.get("rr_depth", 2))
            self.max_crossings = int(props.get("max_crossings", 8))
            self.glass_shadows = bool(props.get("glass_shadows", True))
            self.projector_bounces = int(props.get("projector_bounces", 1))
            self.guides = bool(props.get("guides", False))
            if self.max_depth < 1 or self.max_diffuse < 1:
                raise ValueError(
                    f"hiss_ir: max_depth and max_diffuse must be >= 1, got "
                    f"{self.max_depth}, {self.max_diffuse}"
                )

        def aov_names(self):
            return ["a.R", "a.G", "a.B", "n.X", "n.Y", "n.Z"] if self.guides else []

        def to_string(self):
            return (
                f"HissIRIntegrator[max_depth={self.max_depth}, max_diffuse={self.max_diffuse}, "
                f"guides={self.guides}, "
                f"projector_bounces={self.projector_bounces}, "
                f"rr_depth={self.rr_depth}, max_crossings={self.max_crossings}, "
                f"glass_shadows={self.glass_shadows}]"
            )

        @dr.syntax
        def transmittance(self, scene, sampler, si, target, active):
            """Transmittance (Spectrum) from ``si`` to the point ``target`` through dielectrics."""
            ctx = mi.BSDFContext(mi.TransportMode.Importance, mi.BSDFFlags.Transmission)
            tr = mi.Spectrum(1.0)
            ray = si.spawn_ray_to(target)
            crossings = mi.UInt32(0)
            active = mi.Bool(active)
            while dr.hint(active, label="hiss_ir_shadow"):
                # cheap preliminary hit first: most blockers are opaque and need no surface record
                pi = scene.ray_intersect_preliminary(ray, False, active)
                hit = active & pi.is_valid()
                bsdf = pi.shape.bsdf()
                passes = (
                    hit
                    & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Transmission)
                    & (crossings < self.max_crossings)
                )
                hit_si = pi.compute_surface_interaction(ray, mi.RayFlags.All, passes)
                # Straight-through: the real ray would have refracted on entry, so its exit angle
                # is the refracted one and it never totally reflects in a thin wall. By
                # reciprocity the exit transmittance equals the entry one at the outside angle,
                # so every crossing is evaluated from the outside (wi mirrored to the front).
                hit_si.wi = mi.Vector3f(hit_si.wi.x, hit_si.wi.y, dr.abs(hit_si.wi.z))
                bs, weight = bsdf.sample(
                    ctx, hit_si, sampler.next_1d(passes), sampler.next_2d(passes), passes
                )
                through = passes & (bs.pdf > 0)
                tr[hit] = dr.select(through, tr * weight, 0.0)
                crossings += 1
                ray = hit_si.spawn_ray_to(target)
                active = through & (dr.max(tr) > 0)
            return tr

        @dr.syntax
        def sample(self, scene, sampler, ray, medium=None, active=True):
            ctx = mi.BSDFContext()
            ray = mi.Ray3f(ray)
            L = mi.Spectrum(0.0)
            beta = mi.Spectrum(1.0)
            eta = mi.Float(1.0)
            depth = mi.UInt32(0)  # path vertices so far
            n_diffuse = mi.UInt32(0)  # non-delta scattering events so far
            active = mi.Bool(active)
            valid = mi.Bool(False)
            prev_si = dr.zeros(mi.SurfaceInteraction3f)
            prev_pdf = mi.Float(1.0)
            prev_delta = mi.Bool(True)
            prev_full = mi.Bool(False)  # the previous vertex gave its light samples full weight
            albedo = mi.Color3f(0.0)  # the first hit's, for the guides
            normal = mi.Vector3f(0.0)
            has_lights = len(scene.emitters()) > 0
            # found per call, not kept: a reference held by this Python object would keep the
            # previous scene's emitter alive (and change the next scene's kernel)
            projector = next((e for e in scene.emitters() if e.id() == PROJECTOR_ID), None)

            while dr.hint(active, max_iterations=self.max_depth, label="hiss_ir"):
                si = scene.ray_intersect(ray, mi.RayFlags.All, depth == 0, active)
                valid |= active & si.is_valid()

                # -- emission hit by BSDF sampling (room lights, sky), MIS-weighted ---------
                if dr.hint(has_lights, mode="scalar"):
                    ds = mi.DirectionSample3f(scene, si=si, ref=prev_si)
                    em_pdf = scene.pdf_emitter_direction(prev_si, ds, active & ~prev_delta)
                    w_hit = dr.select(
                        prev_delta, 1.0, dr.select(prev_full, 0.0, mis_weight(prev_pdf, em_pdf))
                    )
                    L += dr.select(active, beta * w_hit * ds.emitter.eval(si, active), 0.0)

                active_next = active & si.is_valid() & (depth + 1 < self.max_depth)
                bsdf = si.bsdf(ray)
                if dr.hint(self.guides, mode="scalar"):
                    first = active & si.is_valid() & (depth == 0)
                    albedo[first] = bsdf.eval_diffuse_reflectance(si, first)
                    normal[first] = si.sh_frame.n
                # Light is gathered until ``max_diffuse`` diffuse events; glossy and delta events
                # (metal, glass) are free. At a vertex whose diffuse sample would end the path,
                # light samples take the full weight (no MIS; BSDF-sampled emission after a
                # non-delta event from there is not counted), which saves the extra ray that
                # MIS would need.
                smooth = (
                    active_next
                    & (n_diffuse < self.max_diffuse)
                    & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
                )
                last = n_diffuse + 1 >= self.max_diffuse

                # -- room lights: next-event estimation, opaque shadow rays -------------------
                if dr.hint(has_lights, mode="scalar"):
                    ds_em, w_em = scene.sample_emitter_direction(
                        si, sampler.next_2d(smooth), True, smooth
                    )
                    use_em = smooth & (ds_em.pdf != 0)
                    f_em, pdf_em = bsdf.eval_pdf(ctx, si, si.to_local(ds_em.d), use_em)
                    mis_em = dr.select(ds_em.delta | last, 1.0, mis_weight(ds_em.pdf, pdf_em))
                    L += dr.select(use_em, beta * mis_em * f_em * w_em, 0.0)

                # -- projector: next-event estimation through glass ---------------------------
                if dr.hint(projector is not None, mode="scalar"):
                    at_p = smooth & (n_diffuse < self.projector_bounces)
                    ds_p, w_p = projector.sample_direction(si, sampler.next_2d(at_p), at_p)
                    use_p = at_p & (dr.max(w_p) > 0)
                    if dr.hint(self.glass_shadows, mode="scalar"):
                        tr = self.transmittance(scene, sampler, si, ds_p.p, use_p)
                    else:
                        tr = dr.select(
                            scene.ray_test(si.spawn_ray_to(ds_p.p), use_p), 0.0, mi.Spectrum(1.0)
                        )
                    f_p = bsdf.eval(ctx, si, si.to_local(ds_p.d), use_p)
                    L += dr.select(use_p, beta * f_p * w_p * tr, 0.0)

                # -- continue the path by BSDF sampling ---------------------------------------
                bs, w = bsdf.sample(
                    ctx, si, sampler.next_1d(active_next), sampler.next_2d(active_next), active_next
                )
                beta *= w
                eta *= bs.eta
                prev_si = dr.detach(si, True)
                prev_pdf = bs.pdf
                prev_delta = mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
                prev_full = last
                ray = si.spawn_ray(si.to_world(bs.wo))
                n_diffuse[active_next & mi.has_flag(bs.sampled_type, mi.BSDFFlags.Diffuse)] += 1
                active_next &= n_diffuse < self.max_diffuse

                # Russian roulette (on the unitless throughput, as in Mitsuba's path tracer)
                b_max = dr.max(beta)
                active_next &= b_max != 0
                rr_prob = dr.minimum(b_max * dr.square(eta), 0.95)
                rr_on = (n_diffuse > self.rr_depth) | (depth + 1 >= self.rr_depth + 4)
                beta[rr_on] *= dr.rcp(rr_prob)
                active_next &= ~rr_on | (sampler.next_1d(active_next) < rr_prob)

                depth[si.is_valid()] += 1
                active = active_next

            if dr.hint(self.guides, mode="scalar"):
                return L, valid, [albedo.x, albedo.y, albedo.z, normal.x, normal.y, normal.z]
            return L, valid, []

    return HissIRIntegrator


def _make_gt_class():
    class HissGTRGBIntegrator(mi.SamplingIntegrator):
        """Ground truth in one render (JIT variants): at the camera ray's first hit, the
        diffuse-shaded colour (emission seen directly plus the shadowed direct light of every
        room light, each emitter not at infinity; the daylight sky is left to the ambient term of
        :func:`hiss_gen.render.post.gt_rgb`) and the AOVs ``a`` albedo (3), ``v`` hit flag, ``p``
        world position (3), ``n`` shading normal (3) and ``id`` the shape's Dr.Jit registry id
        (exact in float32), which the backend maps to instance ids and classes.

        ``light_samples`` (int, default 1): points per light. 1: the centre of the light's sample
        square, the same point every frame (hard shadows, no noise, one shadow ray per light);
        N > 1: one point in each cell of a jittered grid of N cells, the jitter hashed from the
        pixel and the sample (soft shadows, with noise; deterministic).

        Why each light is sampled on its own, with its own numbers: the camera's sampler puts
        one un-jittered sample at each pixel centre (the labels must align with depth), so every
        later dimension it gives is the constant 0.5. Light samples drawn from it were all the
        same: a single emitter (chosen at 0.5 by power) lit the whole image from a single point,
        16 times over (issue 12).

        Written because Mitsuba's ``aov`` + ``direct`` with many emitter samples unrolls them into
        kernels that take seconds to compile, and a second render for the labels costs a scene
        load."""

        def __init__(self, props):
            super().__init__(props)
            self.light_samples = int(props.get("light_samples", 1))
            n = self.light_samples
            if n < 1:
                raise ValueError(f"hiss_gt_rgb: light_samples must be >= 1, got {n}")
            # the most square grid of n cells (8 -> 2 x 4, 16 -> 4 x 4, a prime -> 1 x n)
            self.grid_rows = next(a for a in range(math.isqrt(n), 0, -1) if n % a == 0)

        def aov_names(self):
            return ["a.R", "a.G", "a.B", "v", "p.X", "p.Y", "p.Z", "n.X", "n.Y", "n.Z", "id"]

        def to_string(self):
            return f"HissGTRGBIntegrator[light_samples={self.light_samples}]"

        def _light(self, scene, ctx, si, bsdf, emitter, u, valid):
            """One shadowed estimate (Spectrum) of ``emitter``'s direct light from sample ``u``."""
            ds, w = emitter.sample_direction(si, u, valid)
            use = valid & (ds.pdf != 0)
            lit = use & ~scene.ray_test(si.spawn_ray_to(ds.p), use)
            f = bsdf.eval(ctx, si, si.to_local(ds.d), lit)
            return dr.select(lit, f * w, 0.0)

        @dr.syntax
        def sample(self, scene, sampler, ray, medium=None, active=True):
            ctx = mi.BSDFContext()
            si = scene.ray_intersect(ray, mi.RayFlags.All, True, active)
            valid = mi.Bool(active) & si.is_valid()
            bsdf = si.bsdf(ray)
            L = dr.select(valid, si.emitter(scene).eval(si, valid), 0.0)
            lights = [
                e for e in scene.emitters() if not mi.has_flag(e.flags(), mi.EmitterFlags.Infinite)
            ]
            n = self.light_samples
            rows, cols = self.grid_rows, n // self.grid_rows
            lane = dr.arange(mi.UInt32, dr.width(valid)) if n > 1 else None  # the jitter's hash key
            for k, emitter in enumerate(lights):  # a Python loop: each light its own traced call
                if dr.hint(n == 1, mode="scalar"):
                    L += self._light(scene, ctx, si, bsdf, emitter, mi.Point2f(0.5, 0.5), valid)
                else:
                    acc = mi.Spectrum(0.0)
                    i = mi.UInt32(0)
                    while dr.hint(i < n, label="hiss_gt_rgb"):
                        key = (k * n + i) * 2
                        jitter = mi.Point2f(
                            mi.sample_tea_float32(lane, key), mi.sample_tea_float32(lane, key + 1)
                        )
                        u = mi.Point2f(
                            (mi.Float(i % cols) + jitter.x) / cols,
                            (mi.Float(i // cols) + jitter.y) / rows,
                        )
                        acc += self._light(scene, ctx, si, bsdf, emitter, u, valid)
                        i += 1
                    L += acc / n
            albedo = dr.select(valid, bsdf.eval_diffuse_reflectance(si, valid), 0.0)
            p = dr.select(valid, si.p, 0.0)
            nrm = dr.select(valid, si.sh_frame.n, 0.0)
            shape_id = dr.select(valid, mi.Float(dr.reinterpret_array(mi.UInt32, si.shape)), 0.0)
            return (
                L,
                valid,
                [
                    albedo.x,
                    albedo.y,
                    albedo.z,
                    dr.select(valid, 1.0, 0.0),
                    p.x,
                    p.y,
                    p.z,
                    nrm.x,
                    nrm.y,
                    nrm.z,
                    shape_id,
                ],
            )

    return HissGTRGBIntegrator
