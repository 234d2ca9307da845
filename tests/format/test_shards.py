"""The one shard reader: it hashes while it reads, refuses or reports unsafe member names, names
the shard on a broken tar, and gives both the validator and d3roma their samples."""

import io
import tarfile

import numpy as np
import pytest

from hiss_gen.format.codecs import encode_exr, encode_png
from hiss_gen.format.schema import META_MEMBER, SHARD_MEMBERS
from hiss_gen.format.shards import (
    ShardError,
    ShardReader,
    ShardWriter,
    decode_sample,
    iter_shard,
    sha256_file,
)


def _members(i: int) -> dict[str, bytes]:
    rng = np.random.default_rng(i)
    return {
        SHARD_MEMBERS["ir_l"]: encode_png(rng.integers(0, 256, (24, 32), dtype=np.uint8)),
        SHARD_MEMBERS["depth"]: encode_exr(rng.random((24, 32)).astype(np.float32) + 0.5),
        SHARD_MEMBERS["instance"]: encode_png(np.ones((24, 32), np.uint16)),
        META_MEMBER: b'{"objects": {"1": {"cls": "T"}}}',
    }


@pytest.fixture
def shard(tmp_path):
    with ShardWriter(tmp_path / "shards", "train") as w:
        for i in range(3):
            w.write(f"scene_{i}/000", _members(i))
    return tmp_path / w.shards[0].path, w.shards[0]


def test_reader_hashes_what_it_reads(shard):
    path, info = shard
    r = ShardReader(path)
    keys = [k for k, _ in r]
    assert keys == ["scene_0/000", "scene_1/000", "scene_2/000"] == info.keys
    assert r.samples == 3 and r.sha256 == sha256_file(path) == info.sha256


def test_early_stop_gives_no_digest(shard):
    r = ShardReader(shard[0])
    for _ in r:
        break
    assert r.sha256 is None


def test_decode_sample_adds_class_map(shard):
    key, members = next(iter_shard(shard[0]))
    frame, meta = decode_sample(members, key)
    assert frame["depth"].dtype == np.float32 and frame["ir_l"].shape == (24, 32)
    assert (frame["cls"] == 2).all()  # T
    np.testing.assert_array_equal(
        frame["ir_l"], np.random.default_rng(0).integers(0, 256, (24, 32), dtype=np.uint8)
    )


def _evil_tar(path):
    with tarfile.open(path, "w") as tar:
        for name in ("ok/000.ir_l.png", "../evil/000.ir_r.png", "/abs/000.ir_r.png"):
            ti = tarfile.TarInfo(name)
            ti.size = 3
            tar.addfile(ti, io.BytesIO(b"abc"))
    return path


def test_unsafe_names_refused_or_listed(tmp_path):
    path = _evil_tar(tmp_path / "train-000000.tar")
    with pytest.raises(ShardError, match=r"unsafe member name '\.\./evil"):
        list(iter_shard(path))
    r = ShardReader(path, unsafe="skip")
    assert [k for k, _ in r] == ["ok/000"]
    assert r.unsafe_names == ["../evil/000.ir_r.png", "/abs/000.ir_r.png"]
    assert r.sha256 == sha256_file(path)


def test_truncated_shard_names_itself(shard, tmp_path):
    data = shard[0].read_bytes()
    cut = tmp_path / "train-000001.tar"
    # inside the third sample's first member: the first sample was whole and handed out
    third = data.index(b"scene_2/000.")
    cut.write_bytes(data[: third + 600])
    r = ShardReader(cut)
    with pytest.raises(ShardError, match="train-000001.tar: broken tar"):
        list(r)
    assert r.samples == 1 and r.sha256 == sha256_file(cut)


def test_d3roma_reads_through_the_same_reader(shard, tmp_path):
    from d3roma.data.frames import DataError, iter_shard_members

    samples = list(iter_shard_members(shard[0]))
    assert [s["__key__"] for s in samples] == shard[1].keys
    assert samples[0][SHARD_MEMBERS["depth"]] == _members(0)[SHARD_MEMBERS["depth"]]
    with pytest.raises(DataError, match="unsafe member name"):
        list(iter_shard_members(_evil_tar(tmp_path / "train-000002.tar")))
