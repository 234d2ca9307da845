"""Procedural textures made with numpy, for floors, walls, furniture and diffuse objects.

A texture image is ONE tileable period of the pattern: it covers ``tex.scale`` x ``tex.scale``
metres of surface, and a renderer repeats it every ``tex.scale`` metres (uv = surface metres /
scale). Every kind tiles seamlessly (the noise lattices are periodic). Images are
``(size, size, 3)`` float32 **linear** RGB in [0, 1]; rows go along v, columns along u.

Kinds (:data:`TEXTURE_KINDS`): ``plain`` (color_a), ``checker`` (2 x 2 squares per period),
``stripes`` (one a/b pair per period, soft edges), ``noise`` (fBm value noise blending a -> b),
``wood`` (distorted growth rings with grain), ``tiles`` (2 x 2 tiles per period, color_a tiles
with per-tile brightness jitter, color_b grout lines).

Image textures (a user's texture set, an imported scene's maps) live in a content-addressed
cache: :func:`store_image` re-encodes an image as PNG into ``$HISS_GEN_CACHE/textures`` (default
``~/.cache/hiss_gen/textures``) named by the PNG's sha256, which an :class:`ImageRef` records;
:func:`load_image` reads it back, checking the hash. A Scene JSON therefore names its images by
content: it re-renders with the same pixels, and a lost cache is an error naming the image.
"""

from __future__ import annotations

import colorsys

import numpy as np

from hiss_gen.errors import AssetError, ConfigError, unknown_name
from hiss_gen.spec import ImageRef, Texture
from hiss_gen.io import atomic_write_bytes

TEXTURE_KINDS: tuple[str, ...] = ("plain", "checker", "stripes", "noise", "wood", "tiles")


def make_texture(tex: Texture, size: int = 256) -> np.ndarray:
    """Render ``tex`` to a ``(size, size, 3)`` float32 linear-RGB image in [0, 1].

    Deterministic: the same Texture and size give identical bytes (noise comes from
    ``np.random.default_rng(tex.seed)``).
    """
    if tex.kind == "image":
        return image_texture(tex.image)
    if tex.kind not in TEXTURE_KINDS:
        raise unknown_name("texture kind", tex.kind, TEXTURE_KINDS + ("image",))
    if size < 2:
        raise ConfigError(f"texture size must be >= 2 pixels, got {size}")
    a = np.asarray(tex.color_a, dtype=np.float64)
    b = np.asarray(tex.color_b, dtype=np.float64)
    rng = np.random.default_rng(tex.seed)
    # Pixel-centre coordinates in [0, 1) of one period.
    u = (np.arange(size) + 0.5) / size
    uu, vv = np.meshgrid(u, u)
    if tex.kind == "plain":
        img = np.broadcast_to(a, (size, size, 3))
    elif tex.kind == "checker":
        m = ((np.floor(uu * 2) + np.floor(vv * 2)) % 2).astype(np.float64)
        img = _mix(a, b, m)
    elif tex.kind == "stripes":
        m = 0.5 + 0.5 * np.tanh(6.0 * np.sin(2 * np.pi * uu))  # soft-edged stripes
        img = _mix(a, b, m)
    elif tex.kind == "noise":
        m = fbm(size, rng, octaves=5, base=4)
        img = _mix(a, b, m)
    elif tex.kind == "wood":
        img = _wood(uu, vv, a, b, rng, size)
    elif tex.kind == "tiles":
        img = _tiles(uu, vv, a, b, rng, size)
    return np.clip(img, 0.0, 1.0).astype(np.float32)


def _mix(a, b, m):
    return a * (1.0 - m[..., None]) + b * m[..., None]


def value_noise(size: int, cells: int, rng: np.random.Generator) -> np.ndarray:
    """Periodic value noise: a ``cells`` x ``cells`` lattice of uniform values, smoothstep-
    interpolated to ``(size, size)`` float64 in [0, 1]; tiles seamlessly."""
    lat = rng.random((cells, cells))
    x = (np.arange(size) + 0.5) / size * cells
    i0 = np.floor(x).astype(int) % cells
    i1 = (i0 + 1) % cells
    f = x - np.floor(x)
    f = f * f * (3 - 2 * f)
    rows = lat[i0][:, i0] * (1 - f)[None, :] + lat[i0][:, i1] * f[None, :]
    rows1 = lat[i1][:, i0] * (1 - f)[None, :] + lat[i1][:, i1] * f[None, :]
    return rows * (1 - f)[:, None] + rows1 * f[:, None]


def fbm(size: int, rng: np.random.Generator, octaves: int = 5, base: int = 4) -> np.ndarray:
    """Fractal (fBm) sum of periodic value noise, octave k with 2**k * base cells and weight
    0.5**k, normalised to [0, 1]; ``(size, size)`` float64."""
    acc = np.zeros((size, size))
    for k in range(octaves):
        acc += 0.5**k * value_noise(size, base * 2**k, rng)
    acc -= acc.min()
    return acc / max(acc.max(), 1e-12)


def _wood(uu, vv, a, b, rng, size):
    # Rings: distance from a log axis running along v (periodic in v), distorted by noise.
    warp = fbm(size, rng, octaves=4, base=2)
    rings_per_period = int(rng.integers(4, 9))
    d = np.abs(np.sin(np.pi * uu)) + 0.35 * warp  # |sin| keeps the pattern periodic in u
    ring = 0.5 + 0.5 * np.sin(2 * np.pi * rings_per_period * d)
    ring = ring**3  # thin dark late-wood bands
    grain = value_noise(size, 64, rng)
    m = np.clip(0.8 * ring + 0.2 * grain, 0, 1)
    return _mix(a, b, m)


def _tiles(uu, vv, a, b, rng, size):
    n = 2
    grout = 0.025
    fu, fv = (uu * n) % 1.0, (vv * n) % 1.0
    line = (np.minimum(fu, 1 - fu) < grout) | (np.minimum(fv, 1 - fv) < grout)
    tile_id = np.floor(uu * n).astype(int) * n + np.floor(vv * n).astype(int)
    jitter = 1.0 + 0.08 * (rng.random(n * n) - 0.5)
    speck = 0.04 * (fbm(size, rng, octaves=3, base=8) - 0.5)
    tile = a[None, None, :] * (jitter[tile_id] + speck)[..., None]
    return np.where(line[..., None], b[None, None, :], tile)


# ---------------------------------------------------------------------------------------------
# Palettes for sample_texture: (kinds with weights, HSV ranges of colour a, how b relates to a).
PALETTES: dict[str, dict] = {
    "floor": {
        "kinds": {"wood": 0.4, "tiles": 0.3, "noise": 0.2, "checker": 0.1},
        "hsv": ((0.02, 0.12), (0.15, 0.6), (0.25, 0.7)),
        "scale": (0.3, 1.2),
    },
    "wall": {
        "kinds": {"plain": 0.5, "noise": 0.3, "stripes": 0.1, "tiles": 0.1},
        "hsv": ((0.0, 1.0), (0.0, 0.25), (0.45, 0.9)),
        "scale": (0.3, 1.5),
    },
    "wood": {
        "kinds": {"wood": 1.0},
        "hsv": ((0.04, 0.1), (0.35, 0.75), (0.2, 0.65)),
        "scale": (0.2, 0.8),
    },
    "fabric": {
        "kinds": {"noise": 0.5, "stripes": 0.25, "checker": 0.25},
        "hsv": ((0.0, 1.0), (0.1, 0.8), (0.15, 0.8)),
        "scale": (0.02, 0.15),
    },
    "any": {
        "kinds": {k: 1.0 for k in TEXTURE_KINDS},
        "hsv": ((0.0, 1.0), (0.0, 0.9), (0.1, 0.9)),
        "scale": (0.05, 1.0),
    },
}


def srgb_to_linear(c):
    """sRGB-encoded [0, 1] -> linear RGB (IEC 61966-2-1); array in, float64 array out."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(c):
    """Linear RGB [0, 1] -> sRGB-encoded; array in, float64 array out."""
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * c ** (1 / 2.4) - 0.055)


def hsv_to_linear(h: float, s: float, v: float) -> tuple[float, float, float]:
    """A colour picked in (perceptual, sRGB-encoded) HSV, returned as linear RGB."""
    return tuple(float(x) for x in srgb_to_linear(colorsys.hsv_to_rgb(h % 1.0, s, v)))


def sample_texture(rng: np.random.Generator, palette: str | None = None, base=None) -> Texture:
    """A random Texture from a palette (``floor``, ``wall``, ``wood``, ``fabric``; None = any).

    Colour a is drawn in HSV from the palette's ranges (sRGB-encoded, converted to linear), or is
    ``base`` (linear RGB) when given (a material's sampled albedo); colour b is a darker or
    lighter variant of a (same hue), except for tiles, whose b is the grout (light grey).
    The same rng state gives the same Texture (the same number of draws either way).
    """
    name = "any" if palette is None else palette
    if name not in PALETTES:
        raise unknown_name("texture palette", name, [p for p in PALETTES if p != "any"])
    pal = PALETTES[name]
    kinds = list(pal["kinds"])
    w = np.array([pal["kinds"][k] for k in kinds], dtype=np.float64)
    kind = kinds[int(rng.choice(len(kinds), p=w / w.sum()))]
    (h0, h1), (s0, s1), (v0, v1) = pal["hsv"]
    h, s, v = rng.uniform(h0, h1), rng.uniform(s0, s1), rng.uniform(v0, v1)
    a = hsv_to_linear(h, s, v)
    if base is not None:
        a = tuple(float(np.clip(c, 0.0, 1.0)) for c in base)
        h, s, v = colorsys.rgb_to_hsv(*(float(x) for x in linear_to_srgb(a)))
    if kind == "tiles":
        g = rng.uniform(0.5, 0.85)
        b = hsv_to_linear(0.0, 0.0, g)
    else:
        f = rng.uniform(0.45, 0.8) if rng.random() < 0.7 else rng.uniform(1.2, 1.6)
        b = hsv_to_linear(h + rng.uniform(-0.02, 0.02), s, min(v * f, 1.0))
    scale = float(rng.uniform(*pal["scale"]))
    seed = int(rng.integers(0, 2**31 - 1))
    return Texture(kind=kind, color_a=a, color_b=b, scale=scale, seed=seed)


# ---------------------------------------------------------------------------------------------
# Image files (texture sets, imported maps)

#: Image files a texture folder may hold (read with Pillow).
IMAGE_EXTENSIONS: tuple[str, ...] = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".webp")
#: Largest side of an image texture handed to a renderer (bigger ones are downsampled).
MAX_IMAGE_SIZE = 2048
#: File-name words of the non-colour maps of a PBR texture set (``Wood049_2K_NormalGL.jpg``):
#: a texture folder uses only its colour images.
COMPANION_WORDS: tuple[str, ...] = (
    "normal",
    "normalgl",
    "normaldx",
    "nrm",
    "rough",
    "roughness",
    "metal",
    "metallic",
    "metalness",
    "ao",
    "ambientocclusion",
    "occlusion",
    "height",
    "disp",
    "displacement",
    "bump",
    "opacity",
    "mask",
    "specular",
    "gloss",
    "glossiness",
    "emission",
    "emissive",
)


def image_cache_dir():
    """``$HISS_GEN_CACHE/textures`` (default ``~/.cache/hiss_gen/textures``)."""
    import os
    from pathlib import Path

    root = os.environ.get("HISS_GEN_CACHE") or os.path.join(
        os.path.expanduser("~"), ".cache", "hiss_gen"
    )
    return Path(root) / "textures"


def open_image(path):
    """A Pillow image of ``path``, fully decoded; AssetError naming the file when it is missing,
    empty or not a readable image."""
    from pathlib import Path

    from PIL import Image, UnidentifiedImageError

    p = Path(path)
    if not p.is_file():
        raise AssetError(f"{p}: image file not found")
    if p.stat().st_size == 0:
        raise AssetError(f"{p}: empty file, not an image")
    try:
        with Image.open(p) as im:
            im.load()
            return im.copy()
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as e:
        raise AssetError(f"{p}: cannot read as an image: {type(e).__name__}: {e}") from None


def store_image(img, name: str = "") -> ImageRef:
    """Put a Pillow image into the texture cache as PNG (8-bit L/LA/RGB/RGBA, 16-bit kept as
    I;16) and return its :class:`ImageRef` (sha256 of the PNG bytes). Written atomically, once.
    Same pixels, same bytes, same ref."""
    import hashlib
    import io

    if img.mode not in ("L", "LA", "RGB", "RGBA", "I;16"):
        img = img.convert("RGBA" if "A" in img.getbands() or img.mode == "P" else "RGB")
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=False, compress_level=6)
    data = buf.getvalue()
    sha = hashlib.sha256(data).hexdigest()
    out = image_cache_dir() / f"{sha}.png"
    if not out.is_file():
        atomic_write_bytes(out, data)
    return ImageRef(sha256=sha, name=str(name))


def import_image(path) -> ImageRef:
    """Read an image file (AssetError naming it when unreadable) into the texture cache."""
    from pathlib import Path

    return store_image(open_image(path), name=Path(path).name)


def load_image(ref: ImageRef) -> np.ndarray:
    """The cached image of ``ref`` as float32 (H, W, C) in [0, 1] (no colour transform; C = 1,
    2, 3 or 4), rows flipped so that array row 0 is the image's BOTTOM row: texture coordinate
    v = 0 there, as both renderers look up arrays and as OBJ/trimesh UVs count v. Images larger
    than :data:`MAX_IMAGE_SIZE` are downsampled (Lanczos). AssetError when the file is missing
    or its bytes no longer match the hash."""
    import hashlib

    from PIL import Image

    f = image_cache_dir() / f"{ref.sha256}.png"
    what = f"texture image {ref.name or ref.sha256[:12]!r} ({f})"
    if not f.is_file():
        raise AssetError(
            f"{what}: not in the texture cache; re-import the scene or texture set "
            "that made it (HISS_GEN_CACHE must point at the same cache)"
        )
    data = f.read_bytes()
    if hashlib.sha256(data).hexdigest() != ref.sha256:
        raise AssetError(
            f"{what}: the cached file changed (sha256 mismatch); delete it and re-import"
        )
    im = open_image(f)
    if max(im.size) > MAX_IMAGE_SIZE:
        k = MAX_IMAGE_SIZE / max(im.size)
        im = im.resize(
            (max(1, round(im.size[0] * k)), max(1, round(im.size[1] * k))), Image.LANCZOS
        )
    a = np.asarray(im)
    a = a.astype(np.float32) / (65535.0 if a.dtype == np.uint16 or im.mode == "I;16" else 255.0)
    if a.ndim == 2:
        a = a[..., None]
    return np.ascontiguousarray(a[::-1])


def image_texture(ref: ImageRef) -> np.ndarray:
    """(H, W, 3) float32 linear RGB of an sRGB colour image (alpha dropped, grey expanded)."""
    a = load_image(ref)
    rgb = a[..., :3] if a.shape[2] >= 3 else np.repeat(a[..., :1], 3, axis=2)
    return np.ascontiguousarray(srgb_to_linear(rgb).astype(np.float32))


def is_colour_map(path) -> bool:
    """False for the companion maps of a PBR texture set (normal, roughness, AO, height, ...),
    judged by the words of the file name; True otherwise."""
    import re
    from pathlib import Path

    words = [
        w.lower() for w in re.split(r"[^A-Za-z0-9]+|(?<=[a-z])(?=[A-Z])", Path(path).stem) if w
    ]
    return not any(w in COMPANION_WORDS for w in words)


_readable: set = set()  # (path, size, mtime) of images decoded once in this process


def texture_folder(folder, check: bool = True) -> list:
    """The colour images of a texture folder, sorted by name (companion maps left out, see
    :func:`is_colour_map`). AssetError naming the folder or file when the folder is missing,
    holds no colour image, or (``check``) an image cannot be decoded (each file is decoded once
    per process)."""
    from pathlib import Path

    d = Path(folder)
    if not d.is_dir():
        raise AssetError(f"{d}: texture folder not found")
    files = sorted(f for f in d.iterdir() if f.is_file() and f.suffix.lower() in IMAGE_EXTENSIONS)
    colour = [f for f in files if is_colour_map(f)]
    if not colour:
        raise AssetError(
            f"{d}: no colour images ({', '.join(IMAGE_EXTENSIONS)}) in the texture folder"
            + (f" (only companion maps: {', '.join(f.name for f in files[:4])})" if files else "")
        )
    for f in colour if check else ():
        st = f.stat()
        key = (str(f), st.st_size, st.st_mtime_ns)
        if key not in _readable:
            open_image(f)
            _readable.add(key)
    return colour
