"""EXR/PNG codecs: exact round trips, the channel names the official D3RoMa loader reads,
byte-stable output, clear errors on truncated files."""

import hashlib

import numpy as np
import OpenEXR
import pytest

from hiss_gen.format.codecs import CodecError, decode_exr, decode_png, encode_exr, write_exr, write_png


def test_exr_single_channel_is_Y_and_exact(tmp_path):
    a = np.random.default_rng(0).random((24, 32)).astype(np.float32) * 5
    write_exr(tmp_path / "d.exr", a)
    with OpenEXR.File(str(tmp_path / "d.exr")) as f:
        assert list(f.channels()) == ["Y"]
        assert f.channels()["Y"].pixels.dtype == np.float32
    np.testing.assert_array_equal(decode_exr(tmp_path / "d.exr"), a)


def test_exr_rgb_channels(tmp_path):
    a = np.random.default_rng(1).random((24, 32, 3)).astype(np.float32)
    write_exr(tmp_path / "n.exr", a)
    with OpenEXR.File(str(tmp_path / "n.exr")) as f:
        assert sorted(f.header()["channels"][i].name for i in range(3)) == ["B", "G", "R"]
    np.testing.assert_array_equal(decode_exr(tmp_path / "n.exr"), a)


def test_exr_bytes_stable():
    a = np.linspace(0, 3, 24 * 32, dtype=np.float32).reshape(24, 32)
    assert hashlib.sha256(encode_exr(a)).digest() == hashlib.sha256(encode_exr(a.copy())).digest()
    np.testing.assert_array_equal(decode_exr(encode_exr(a)), a)


def test_truncated_files_raise_named_errors(tmp_path):
    a = np.ones((24, 32), np.float32)
    write_exr(tmp_path / "d.exr", a)
    data = (tmp_path / "d.exr").read_bytes()
    (tmp_path / "t.exr").write_bytes(data[: len(data) // 2])
    with pytest.raises(CodecError, match="t.exr"):
        decode_exr(tmp_path / "t.exr")
    write_png(tmp_path / "i.png", np.zeros((24, 32), np.uint8))
    (tmp_path / "t.png").write_bytes((tmp_path / "i.png").read_bytes()[:20])
    with pytest.raises(CodecError, match="t.png"):
        decode_png(tmp_path / "t.png")


def test_png_roundtrip_rgb_and_uint16(tmp_path):
    rng = np.random.default_rng(2)
    rgb = rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)
    ids = rng.integers(0, 60000, (24, 32), dtype=np.uint16)
    write_png(tmp_path / "c.png", rgb)
    write_png(tmp_path / "m.png", ids)
    np.testing.assert_array_equal(decode_png(tmp_path / "c.png"), rgb)
    out = decode_png(tmp_path / "m.png")
    assert out.dtype == np.uint16
    np.testing.assert_array_equal(out, ids)
    assert not list(tmp_path.glob("*.tmp*"))
