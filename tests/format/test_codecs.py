"""EXR/PNG codecs: exact round trips, the channel names the official D3RoMa loader reads,
byte-stable output, clear errors on truncated files."""

import hashlib
import io

import numpy as np
import OpenEXR
import pytest

from hiss_gen.format.codecs import (
    CodecError,
    decode_exr,
    decode_png,
    encode_exr,
    encode_png,
    write_exr,
    write_png,
)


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


# The bytes the generator wrote before the codec was unified (OpenEXR through a temp file, PNG at
# zlib level 3): the in-memory codec must give the same files, or every dataset's checksums move.
# Since issue 12 the default PNG level is 1 (other bytes, the same pixels); level 3 still gives
# the old files.
GOLDEN = {
    "exr_y": "d10a4acf65434410a7a1e6ac4dbec3ee595b335a290369fdae6485eb0bd1649f",
    "exr_rgb": "42397112ee9c70b01aaba993ac0ff3dd6bdfb830ebe5ca023eb96c5bd779e4e3",
    "png_grey_level3": "fe132f8c43b3f538da4098b9ccb69c74abf6262c959ef7a31540419f9245b065",
    "png_grey": "5beea99ed0dc330ee419772a994043acf166926c390d2bd0efdd5493d9bddce7",
}


def test_bytes_equal_the_generators_before_unification():
    a = np.linspace(0, 3, 24 * 32, dtype=np.float32).reshape(24, 32)
    grey = (a * 80).astype(np.uint8)
    got = {
        "exr_y": encode_exr(a),
        "exr_rgb": encode_exr(np.stack([a, a * 2, a * 3], -1)),
        "png_grey_level3": encode_png(grey, 3),
        "png_grey": encode_png(grey),
    }
    assert {k: hashlib.sha256(v).hexdigest() for k, v in got.items()} == GOLDEN
    np.testing.assert_array_equal(decode_png(got["png_grey"]), decode_png(got["png_grey_level3"]))


def test_one_decoder_for_paths_and_bytes(tmp_path):
    a = np.random.default_rng(3).random((24, 32)).astype(np.float32)
    write_exr(tmp_path / "d.exr", a)
    np.testing.assert_array_equal(
        decode_exr((tmp_path / "d.exr").read_bytes()), decode_exr(tmp_path / "d.exr")
    )
    with pytest.raises(CodecError, match="member.exr: not a readable EXR"):
        decode_exr(b"\x00garbage", "member.exr")
    with pytest.raises(CodecError, match="nope.exr: file not found"):
        decode_exr(tmp_path / "nope.exr")


def test_decode_keeps_the_stored_dtype_when_asked():
    half = np.full((4, 6), 1.5, np.float16)
    with io.BytesIO() as buf:
        OpenEXR.File(
            {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, {"Y": half}
        ).write(buf)
        data = buf.getvalue()
    assert decode_exr(data).dtype == np.float32  # readers get float32
    assert decode_exr(data, dtype=None).dtype == np.float16  # the validator sees what is stored


def test_d3roma_view_is_the_same_codec():
    """d3roma's conventions on the generator's files: single-channel reads of R,G,B files take B (the
    official loader's channel 0 of OpenCV's BGR); its PNGs use OpenCV's default level."""
    import cv2

    from hiss_gen.format import codecs

    rng = np.random.default_rng(4)
    d = rng.random((24, 32)).astype(np.float32)
    rgb = rng.random((24, 32, 3)).astype(np.float32)
    np.testing.assert_array_equal(codecs.decode_exr_single(encode_exr(d)), d)
    np.testing.assert_array_equal(codecs.decode_exr_single(encode_exr(rgb)), rgb[..., 2])
    np.testing.assert_array_equal(codecs.decode_exr_rgb(encode_exr(rgb)), rgb)
    img = rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)
    assert (
        codecs.encode_png(img, level=None)
        == cv2.imencode(".png", img[..., ::-1].copy())[1].tobytes()
    )
    np.testing.assert_array_equal(
        codecs.decode_png(codecs.encode_png(img, level=None)), decode_png(encode_png(img))
    )
