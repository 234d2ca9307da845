"""Procedural textures: deterministic, in range, tileable, and different per seed."""

import numpy as np
import pytest

from hiss_gen.assets import TEXTURE_KINDS, make_texture, sample_texture
from hiss_gen.assets.textures import PALETTES
from hiss_gen.errors import ConfigError
from hiss_gen.spec import Texture

A, B = (0.8, 0.1, 0.1), (0.05, 0.05, 0.3)


@pytest.mark.parametrize("kind", TEXTURE_KINDS)
def test_texture_deterministic_and_in_range(kind):
    tex = Texture(kind=kind, color_a=A, color_b=B, seed=3)
    img = make_texture(tex, 64)
    assert img.shape == (64, 64, 3) and img.dtype == np.float32
    assert img.min() >= 0.0 and img.max() <= 1.0
    assert make_texture(tex, 64).tobytes() == img.tobytes()
    if kind == "plain":
        assert np.allclose(img, A)
    else:
        assert img.std() > 0.01  # a pattern, not a flat colour
        # Values stay inside the colour box spanned by a and b (tiles add a little jitter).
        lo, hi = np.minimum(A, B), np.maximum(A, B)
        assert (img >= lo * 0.9 - 1e-6).all() and (img <= hi * 1.1 + 1e-6).all()


@pytest.mark.parametrize("kind", ["noise", "wood", "tiles"])
def test_seed_changes_random_kinds(kind):
    a = make_texture(Texture(kind=kind, color_a=A, color_b=B, seed=1), 32)
    b = make_texture(Texture(kind=kind, color_a=A, color_b=B, seed=2), 32)
    assert a.tobytes() != b.tobytes()


@pytest.mark.parametrize("kind", ["checker", "noise", "tiles", "stripes", "wood"])
def test_tileable(kind):
    img = make_texture(Texture(kind=kind, color_a=A, color_b=B, seed=0), 128).astype(np.float64)
    # The jump across the wrap-around seam is no larger than typical neighbour differences.
    for axis in (0, 1):
        inner = np.abs(np.diff(img, axis=axis)).max()
        seam = np.abs(np.take(img, 0, axis=axis) - np.take(img, -1, axis=axis)).max()
        assert seam <= inner + 1e-6, axis


def test_unknown_kind():
    with pytest.raises(ConfigError, match="unknown texture kind 'checkr'.*did you mean 'checker'"):
        make_texture(Texture(kind="checkr", color_a=A, color_b=B))


def test_sample_texture():
    for pal in [None, *[p for p in PALETTES if p != "any"]]:
        for s in range(5):
            t1 = sample_texture(np.random.default_rng(s), pal)
            t2 = sample_texture(np.random.default_rng(s), pal)
            assert t1 == t2 and t1.kind in TEXTURE_KINDS and t1.scale > 0
            assert all(0 <= c <= 1 for c in t1.color_a + t1.color_b)
            make_texture(t1, 16)
    kinds = {sample_texture(np.random.default_rng(s), "floor").kind for s in range(40)}
    assert len(kinds) >= 3
    with pytest.raises(ConfigError, match="did you mean 'wood'"):
        sample_texture(np.random.default_rng(0), "woods")
    base = (0.3, 0.2, 0.1)
    assert sample_texture(np.random.default_rng(0), "wood", base=base).color_a == base
