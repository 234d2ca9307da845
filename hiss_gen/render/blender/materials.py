"""Our material presets as Cycles node trees, per pass (``bpy`` is passed in, never imported).

Mapping (Mitsuba's in :func:`hiss_gen.render.mitsuba.compile.bsdf_dict`): ``diffuse`` -> Diffuse
BSDF (Lambertian, as Mitsuba's ``diffuse``); ``plastic`` -> Principled (base = albedo, IOR,
roughness); ``dielectric`` -> Principled with transmission 1 (tint as base colour), or, when
``thin``, a Fresnel mix of Transparent and sharp Glossy BSDFs with the thin-slab reflectance
2R/(1+R) (Mitsuba's ``thindielectric``); ``conductor`` -> Principled metallic 1 (colour from
:data:`CONDUCTOR_RGB` x specular). Roughness: Mitsuba's GGX alpha is Blender's roughness squared,
so Blender roughness = sqrt(alpha). Ground truth: every shape diffuse with :func:`gt_albedo`
plus two value AOVs, ``inst`` (instance id) and ``cls`` (class code), read exactly at pixel
centres. IR: grey, ``ir_albedo`` for diffuse/plastic, metals a grey mirror of their near-IR
reflectance, glass clear, and glass/metal with a faint white diffuse lobe of weight ``ir_albedo``.
"""

from __future__ import annotations

import math

import numpy as np

from hiss_gen.errors import unknown_name
from hiss_gen.render.shading import (
    CONDUCTOR_IR,
    CONDUCTOR_RGB,
    IR_BLEND_MIN,
    gt_albedo,
    ir_reflectance_map,
    ir_texture,
    map_image,
    texture_image,
)
from hiss_gen.spec import Material

AOV_INSTANCE = "inst"
AOV_CLASS = "cls"
PASS_MATERIALS: tuple[str, ...] = ("gt", "color", "ir")


class _Tree:
    """A small builder over a material's node tree (nodes, links, constants)."""

    def __init__(self, mat):
        self.nt = mat.node_tree
        for n in list(self.nt.nodes):
            self.nt.nodes.remove(n)
        self.out = self.nt.nodes.new("ShaderNodeOutputMaterial")

    def node(self, kind: str, **inputs):
        n = self.nt.nodes.new(kind)
        for name, v in inputs.items():
            self.set(n, name, v)
        return n

    def set(self, n, name, v):
        if hasattr(v, "bl_idname") or hasattr(v, "links"):  # a socket: link it
            self.nt.links.new(v, n.inputs[name])
        else:
            n.inputs[name].default_value = v

    def link(self, a, b):
        self.nt.links.new(a, b)


def _rgba(c) -> tuple[float, float, float, float]:
    c = [float(x) for x in c]
    return (c[0], c[1], c[2], 1.0)


def _grey(g: float) -> tuple[float, float, float, float]:
    return (float(g), float(g), float(g), 1.0)


def _rough(alpha: float) -> float:
    return math.sqrt(max(float(alpha), 0.0))


def new_image(bpy, name: str, img: np.ndarray, top_at_v1: bool):
    """A packed float image datablock from ``img`` (H, W) or (H, W, 3) linear values.

    Blender looks up row ``v * H`` counting from its first stored row. ``top_at_v1``: array row
    0 at v = 1 (an image shown upright, the projector slide); else at v = 0, as Mitsuba's bitmap
    (surface textures, so both backends put a texture the same way round). Non-Color: no
    transform on lookup."""
    img = np.asarray(img, dtype=np.float32)
    h, w = img.shape[:2]
    rgba = np.ones((h, w, 4), dtype=np.float32)
    rgba[..., :3] = img[..., None] if img.ndim == 2 else img[..., :3]
    im = bpy.data.images.new(name, w, h, float_buffer=True, alpha=False)
    im.colorspace_settings.name = "Non-Color"
    im.pixels.foreach_set(np.ascontiguousarray(rgba[::-1] if top_at_v1 else rgba).ravel())
    im.update()
    im.pack()
    return im


class ImageCache:
    """Texture images of one Blender scene build, by (texture, pass)."""

    def __init__(self, bpy):
        self.bpy = bpy
        self._items: dict = {}

    def array(self, key, img: np.ndarray):
        """An image datablock of an array (an imported material's map), built once per key."""
        if key not in self._items:
            self._items[key] = new_image(
                self.bpy, f"tex_{len(self._items):03d}", img, top_at_v1=False
            )
        return self._items[key]

    def get(self, tex, ir_albedo: float | None):
        key = (tex, ir_albedo)
        if key not in self._items:
            img = texture_image(tex)
            data = img if ir_albedo is None else ir_texture(img, ir_albedo)
            self._items[key] = new_image(
                self.bpy, f"tex_{len(self._items):03d}", data, top_at_v1=False
            )
        return self._items[key]


def _colour_socket(t: _Tree, m: Material, pass_name: str, albedo, images: ImageCache):
    """Base colour: a constant, or the material's texture (UV lookup, repeat) when it has one."""
    if m.texture is None or m.bsdf not in ("diffuse", "plastic"):
        return _grey(albedo) if np.isscalar(albedo) else _rgba(albedo)
    tex = t.node("ShaderNodeTexImage")
    tex.image = images.get(m.texture, m.ir_albedo if pass_name == "ir" else None)
    tex.interpolation = "Linear"
    tex.extension = "REPEAT"
    return tex.outputs["Color"]


def _map_socket(t: _Tree, images: ImageCache, key, value):
    """A constant (float or RGB), or an image node over an (H, W[, 3]) map (UV lookup, repeat)."""
    if np.isscalar(value):
        return float(value)
    v = np.asarray(value)
    if v.ndim == 1:
        return _rgba(v)
    tex = t.node("ShaderNodeTexImage")
    tex.image = images.array(key, v)
    tex.interpolation = "Linear"
    tex.extension = "REPEAT"
    return tex.outputs["Color"]


def _principled_imported(t: _Tree, m: Material, pass_name: str, images: ImageCache):
    """An imported part's PBR material (``principled``), as Mitsuba's :func:`principled_dict`:
    Principled BSDF with base colour, metallic, roughness (maps: glTF's B / G channels), a
    Normal Map node, emission (colour pass) and an alpha cut-out (``mask`` mode: alpha >=
    cutoff, mixed with a Transparent BSDF)."""
    mp = m.maps
    base_map = mp.base_color if mp is not None else None
    base = map_image(base_map, "base", m.albedo) if base_map is not None else m.albedo
    if pass_name == "ir":
        base = ir_reflectance_map(m)
    metallic, rough = (mp.metallic if mp is not None else 0.0), m.roughness
    if mp is not None and mp.metallic_roughness is not None:
        metallic = map_image(mp.metallic_roughness, "metallic", scale=metallic)
        rough = map_image(mp.metallic_roughness, "roughness", scale=m.roughness)
    if np.isscalar(base):  # a grey (the near-IR reflectance): a colour socket needs RGBA
        base = _grey(base)
    ins = {
        "Base Color": _map_socket(
            t, images, ("base", base_map, pass_name, m.albedo, m.ir_albedo, m.cls), base
        ),
        "Metallic": _map_socket(
            t,
            images,
            ("metallic", mp and mp.metallic_roughness, metallic if np.isscalar(metallic) else 0),
            metallic,
        ),
        "Roughness": _map_socket(
            t, images, ("rough", mp and mp.metallic_roughness, m.roughness), rough
        ),
        "IOR": 1.5,
    }
    if mp is not None and mp.normal is not None:
        nm = t.node("ShaderNodeNormalMap")
        nm.space = "TANGENT"
        nm.uv_map = "UVMap"
        t.link(
            _map_socket(
                t,
                images,
                ("normal", mp.normal, mp.normal_scale),
                map_image(mp.normal, "normal", scale=mp.normal_scale),
            ),
            nm.inputs["Color"],
        )
        ins["Normal"] = nm.outputs["Normal"]
    if pass_name == "color" and mp is not None and max(mp.emissive) > 0:
        em = (
            map_image(mp.emissive_map, "emissive", mp.emissive)
            if mp.emissive_map is not None
            else mp.emissive
        )
        ins["Emission Color"] = _map_socket(
            t, images, ("emissive", mp.emissive_map, mp.emissive), em
        )
        ins["Emission Strength"] = 1.0
    if pass_name == "ir" and m.cls == "D":  # as the diffuse presets in IR: grey Lambertian
        d = t.node("ShaderNodeBsdfDiffuse", Color=ins["Base Color"])
        if "Normal" in ins:
            t.link(ins["Normal"], d.inputs["Normal"])
        shader = d.outputs[0]
    elif pass_name == "ir":  # as the metal presets: grey mirror, the faint diffuse lobe
        ins["Metallic"] = 1.0
        shader = _ir_blend(t, _principled(t, **ins), m)
    else:
        shader = _principled(t, **ins)
    if mp is not None and mp.alpha_mode == "mask":
        alpha = map_image(base_map, "alpha", scale=mp.alpha) if base_map is not None else mp.alpha
        cut = (np.asarray(alpha) >= mp.alpha_cutoff).astype(np.float32)
        fac = _map_socket(
            t,
            images,
            ("alpha", base_map, mp.alpha, mp.alpha_cutoff),
            float(cut) if cut.ndim == 0 else cut,
        )
        mix = t.node("ShaderNodeMixShader")
        if isinstance(fac, float):
            mix.inputs[0].default_value = fac
        else:
            t.link(fac, mix.inputs[0])
        t.link(t.node("ShaderNodeBsdfTransparent").outputs[0], mix.inputs[1])
        t.link(shader, mix.inputs[2])
        shader = mix.outputs[0]
    return shader


def _principled(t: _Tree, **inputs):
    n = t.node("ShaderNodeBsdfPrincipled")
    for k, v in inputs.items():
        t.set(n, k, v)
    return n.outputs[0]


def _math(t: _Tree, op: str, a, b=None, c=None):
    n = t.node("ShaderNodeMath")
    n.operation = op
    for i, x in enumerate((a, b, c)):
        if x is None:
            continue
        if isinstance(x, (int, float)):
            n.inputs[i].default_value = float(x)
        else:
            t.link(x, n.inputs[i])
    return n.outputs[0]


def _outside_fresnel(t: _Tree, ior: float):
    """Unpolarised dielectric Fresnel reflectance R at the *outside* angle, cos = |N . I|, for
    both faces (Blender's Fresnel node swaps the IOR on back faces, so a straight ray leaving a
    wall would be totally reflected): with g = sqrt(n^2 - 1 + c^2),
    R = 1/2 ((g - c)/(g + c))^2 (1 + ((c (g + c) - 1)/(c (g - c) + 1))^2)."""
    geo = t.node("ShaderNodeNewGeometry")
    dot = t.node("ShaderNodeVectorMath")
    dot.operation = "DOT_PRODUCT"
    t.link(geo.outputs["Normal"], dot.inputs[0])
    t.link(geo.outputs["Incoming"], dot.inputs[1])
    c = _math(t, "ABSOLUTE", dot.outputs["Value"])
    g = _math(t, "SQRT", _math(t, "MULTIPLY_ADD", c, c, ior * ior - 1.0))
    gmc, gpc = _math(t, "SUBTRACT", g, c), _math(t, "ADD", g, c)
    a = _math(t, "POWER", _math(t, "DIVIDE", gmc, gpc), 2.0)
    num = _math(t, "MULTIPLY_ADD", c, gpc, -1.0)
    den = _math(t, "MULTIPLY_ADD", c, gmc, 1.0)
    b = _math(t, "ADD", _math(t, "POWER", _math(t, "DIVIDE", num, den), 2.0), 1.0)
    return _math(t, "MULTIPLY", _math(t, "MULTIPLY", a, b), 0.5)


def _thin_glass(t: _Tree, m: Material, tint, shadows: bool = True):
    """Thin dielectric slab (Mitsuba's ``thindielectric``): reflect with 2R/(1+R), R the Fresnel
    reflectance at the outside angle (the same from either face), else pass straight through
    (Transparent BSDF, so shadow rays cross it too). ``shadows=False``: opaque to shadow rays,
    as a plain path tracer's delta BSDF (the IR "path" model)."""
    r = _outside_fresnel(t, float(m.ior))
    fac = _math(t, "DIVIDE", _math(t, "MULTIPLY", r, 2.0), _math(t, "ADD", r, 1.0))
    mix = t.node("ShaderNodeMixShader")
    t.link(fac, mix.inputs[0])
    t.link(t.node("ShaderNodeBsdfTransparent", Color=tint).outputs[0], mix.inputs[1])
    glossy = t.node("ShaderNodeBsdfGlossy")
    glossy.distribution = "GGX"
    t.set(glossy, "Roughness", _rough(m.roughness))
    t.set(glossy, "Color", _grey(1.0))
    t.link(glossy.outputs[0], mix.inputs[2])
    if shadows:
        return mix.outputs[0]
    block = t.node("ShaderNodeMixShader")
    t.link(t.node("ShaderNodeLightPath").outputs["Is Shadow Ray"], block.inputs[0])
    t.link(mix.outputs[0], block.inputs[1])
    t.link(t.node("ShaderNodeBsdfDiffuse", Color=_grey(0.0)).outputs[0], block.inputs[2])
    return block.outputs[0]


def _ir_blend(t: _Tree, shader, m: Material):
    """Glass and metal scatter a little near-IR diffusely: mix in white diffuse by ir_albedo."""
    if m.ir_albedo < IR_BLEND_MIN:
        return shader
    mix = t.node("ShaderNodeMixShader")
    mix.inputs[0].default_value = float(m.ir_albedo)
    t.link(shader, mix.inputs[1])
    t.link(t.node("ShaderNodeBsdfDiffuse", Color=_grey(1.0)).outputs[0], mix.inputs[2])
    return mix.outputs[0]


def _shadow_straight_through(t: _Tree, shader, m: Material, tint: float):
    """Shadow rays cross the glass straight, attenuated at each interface by the Fresnel
    transmittance 1 - R at the outside angle (times the tint, and the part not scattered
    diffusely): the ``hiss_ir`` model of the Mitsuba backend, nearly exact for thin walls."""
    k = tint * (1.0 - (m.ir_albedo if m.ir_albedo >= IR_BLEND_MIN else 0.0))
    trans = _math(t, "MULTIPLY_ADD", _outside_fresnel(t, float(m.ior)), -k, k)  # k (1 - R)
    clear = t.node("ShaderNodeBsdfTransparent")
    t.link(trans, clear.inputs["Color"])
    path = t.node("ShaderNodeLightPath")
    mix = t.node("ShaderNodeMixShader")
    t.link(path.outputs["Is Shadow Ray"], mix.inputs[0])
    t.link(shader, mix.inputs[1])
    t.link(clear.outputs[0], mix.inputs[2])
    return mix.outputs[0]


def _aov(t: _Tree, name: str, value: float):
    n = t.node("ShaderNodeOutputAOV")
    n.aov_name = name
    n.inputs["Value"].default_value = float(value)


def build_material(
    bpy,
    name: str,
    m: Material,
    pass_name: str,
    images: ImageCache,
    *,
    instance: int = 0,
    cls: int = 0,
    ir_glass: str = "hiss_ir",
):
    """A new Blender material for ``m`` in ``pass_name`` ("gt", "color" or "ir").

    ``instance``/``cls`` are written to the ``inst``/``cls`` AOVs in the "gt" pass;
    ``ir_glass`` (the IR glass model, ``RenderSettings.ir_integrator``): "hiss_ir" lets shadow
    rays cross thick glass with its Fresnel transmittance (:func:`_shadow_straight_through`),
    "path" makes thin glass opaque to them too, "mnee" leaves glass to Cycles' MNEE."""
    if pass_name not in PASS_MATERIALS:
        raise unknown_name("material pass", pass_name, PASS_MATERIALS)
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True  # a no-op on Blender 5 (always nodes), needed on 4.x
    t = _Tree(mat)
    ir = pass_name == "ir"
    if pass_name == "gt" and m.bsdf == "principled":
        mp = m.maps
        base = (
            map_image(mp.base_color, "base", m.albedo)
            if mp is not None and mp.base_color is not None
            else m.albedo
        )
        colour = _map_socket(t, images, ("base", mp and mp.base_color, "gt", m.albedo), base)
        shader = t.node("ShaderNodeBsdfDiffuse", Color=colour).outputs[0]
        _aov(t, AOV_INSTANCE, instance)
        _aov(t, AOV_CLASS, cls)
    elif pass_name == "gt":
        albedo = m.albedo if m.bsdf in ("diffuse", "plastic") else gt_albedo(m)
        shader = t.node(
            "ShaderNodeBsdfDiffuse", Color=_colour_socket(t, m, "color", albedo, images)
        ).outputs[0]
        _aov(t, AOV_INSTANCE, instance)
        _aov(t, AOV_CLASS, cls)
    elif m.bsdf == "principled":
        shader = _principled_imported(t, m, pass_name, images)
    elif m.bsdf == "diffuse":
        albedo = m.ir_albedo if ir else m.albedo
        shader = t.node(
            "ShaderNodeBsdfDiffuse", Color=_colour_socket(t, m, pass_name, albedo, images)
        ).outputs[0]
    elif m.bsdf == "plastic":
        albedo = m.ir_albedo if ir else m.albedo
        shader = _principled(
            t,
            **{
                "Base Color": _colour_socket(t, m, pass_name, albedo, images),
                "Roughness": _rough(m.roughness),
                "IOR": float(m.ior),
                "Specular IOR Level": 0.5,
            },
        )
    elif m.bsdf == "dielectric":
        tint = _grey(float(np.max(m.tint))) if ir else _rgba(m.tint)
        if m.thin:
            shader = _thin_glass(t, m, tint, shadows=not (ir and ir_glass == "path"))
        else:
            shader = _principled(
                t,
                **{
                    "Base Color": tint,
                    "Roughness": _rough(m.roughness),
                    "IOR": float(m.ior),
                    "Transmission Weight": 1.0,
                },
            )
        shader = _ir_blend(t, shader, m) if ir else shader
        if ir and ir_glass == "hiss_ir" and not m.thin:  # thin glass: Transparent BSDF already
            shader = _shadow_straight_through(t, shader, m, float(np.max(m.tint)))
    elif m.bsdf == "conductor":
        if ir:
            r = (
                CONDUCTOR_IR.get(m.conductor, 0.8)
                if m.conductor != "none"
                else float(np.mean(m.specular))
            )
            colour = _grey(r)
        else:
            base = (
                CONDUCTOR_RGB.get(m.conductor, (0.7, 0.7, 0.7))
                if m.conductor != "none"
                else (1.0, 1.0, 1.0)
            )
            colour = _rgba([b * s for b, s in zip(base, m.specular)])
        shader = _principled(
            t, **{"Base Color": colour, "Metallic": 1.0, "Roughness": _rough(m.roughness)}
        )
        shader = _ir_blend(t, shader, m) if ir else shader
    else:
        raise unknown_name(
            "material bsdf", m.bsdf, ("diffuse", "plastic", "dielectric", "conductor", "principled")
        )
    t.link(shader, t.out.inputs["Surface"])
    return mat


def panel_material(bpy, name: str, radiance, pass_name: str):
    """An area light's panel: white-ish diffuse (0.8) on both sides, emitting ``radiance`` (RGB,
    W/m^2/sr) from its front (+normal) side only, as Mitsuba's one-sided ``area`` emitter. The
    "gt" pass writes instance/class 0."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    t = _Tree(mat)
    diffuse = t.node("ShaderNodeBsdfDiffuse", Color=_grey(0.8)).outputs[0]
    shader = diffuse
    if radiance is not None and max(radiance) > 0:
        em = t.node("ShaderNodeEmission", Color=_rgba(radiance), Strength=1.0)
        add = t.node("ShaderNodeAddShader")
        t.link(em.outputs[0], add.inputs[0])
        t.link(diffuse, add.inputs[1])
        geo = t.node("ShaderNodeNewGeometry")
        mix = t.node("ShaderNodeMixShader")  # backfacing: diffuse only
        t.link(geo.outputs["Backfacing"], mix.inputs[0])
        t.link(add.outputs[0], mix.inputs[1])
        t.link(diffuse, mix.inputs[2])
        shader = mix.outputs[0]
        mat.cycles.emission_sampling = "FRONT"
    if pass_name == "gt":
        _aov(t, AOV_INSTANCE, 0)
        _aov(t, AOV_CLASS, 0)
    t.link(shader, t.out.inputs["Surface"])
    return mat


def stop_at_diffuse_rays(mat) -> None:
    """Make ``mat`` black to rays that left a diffuse bounce (Light Path "Is Diffuse Ray"), so a
    render with one diffuse bounce allowed (which Cycles' MNEE needs) still has no diffuse
    interreflection, as Mitsuba's ``ir_bounces = 1``. Casters of shadow caustics keep their shader."""
    nt = mat.node_tree
    out = next(n for n in nt.nodes if n.bl_idname == "ShaderNodeOutputMaterial")
    link = out.inputs["Surface"].links[0]
    src = link.from_socket
    nt.links.remove(link)
    path = nt.nodes.new("ShaderNodeLightPath")
    black = nt.nodes.new("ShaderNodeBsdfDiffuse")
    black.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    mix = nt.nodes.new("ShaderNodeMixShader")
    nt.links.new(path.outputs["Is Diffuse Ray"], mix.inputs[0])
    nt.links.new(src, mix.inputs[1])
    nt.links.new(black.outputs[0], mix.inputs[2])
    nt.links.new(mix.outputs[0], out.inputs["Surface"])
