"""WebDataset shards: exact round trip of the folder frames, webdataset's own reader groups the
members by our keys, reproducible bytes, bounded sizes, one split per shard, crash-safe commit."""

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest

from hiss_gen.dataset.reader import find_frames, read_frame
from hiss_gen.dataset.shards import (
    COMMIT_FILE,
    NEW_DIR,
    commit_shards,
    folder_samples,
    pack,
    recover_shards,
)
from hiss_gen.format.shards import (
    ShardError,
    ShardWriter,
    iter_shard,
    iter_shard_samples,
    list_shards,
    parse_key,
    sample_key,
)


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_round_trip_equals_folder_frames(base_dataset):
    folder = {}
    for prefix in find_frames(base_dataset):
        frame, meta = read_frame(prefix)
        folder[sample_key(meta["scene_id"], meta["view"])] = (frame, meta)
    seen = set()
    for shard in list_shards(base_dataset / "shards"):
        split = shard.name.split("-")[0]
        for key, frame, meta in iter_shard_samples(shard):
            ref, ref_meta = folder[key]
            assert meta == ref_meta and meta["split"] == split
            for k in (
                "color",
                "ir_l",
                "ir_r",
                "depth",
                "disp",
                "raw_depth",
                "raw_disp",
                "instance",
                "normal",
                "cls",
            ):
                np.testing.assert_array_equal(frame[k], ref[k], err_msg=f"{key} {k}")
            seen.add(key)
    assert seen == set(folder)


def test_webdataset_reader_groups_by_our_keys(base_dataset):
    import webdataset as wds

    urls = [str(p) for p in list_shards(base_dataset / "shards")]
    samples = list(wds.WebDataset(urls, shardshuffle=False))
    assert len(samples) == 12
    for s in samples:
        scene_id, view = parse_key(s["__key__"])
        assert scene_id.startswith("synthetic_") and 0 <= view < 2
        assert {"ir_l.png", "ir_r.png", "depth.exr", "raw_disp.exr", "meta.json"} <= set(s)
        assert json.loads(s["meta.json"])["scene_id"] == scene_id


def test_pack_bytes_reproducible_and_bounded(base_dataset, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    ia = pack(base_dataset, a, max_samples=3)
    ib = pack(base_dataset, b, max_samples=3)
    assert [i.sha256 for i in ia] == [i.sha256 for i in ib]
    assert [_sha(a / i.path) for i in ia] == [i.sha256 for i in ia]
    assert all(i.samples <= 3 for i in ia)
    assert sum(i.samples for i in ia) == 12
    # byte bound: every shard but single-sample ones stays under the limit
    one = ia[0].bytes // ia[0].samples
    ic = pack(base_dataset, tmp_path / "c", max_bytes=int(2.5 * one))
    assert all(i.bytes <= int(2.5 * one) or i.samples == 1 for i in ic)
    assert max(i.samples for i in ic) >= 2
    # listed in the manifest with sha256; shards written with readable permissions
    m = json.loads((a / "manifest.json").read_text())
    assert [s["sha256"] for s in m["shards"]] == [i.sha256 for i in ia]
    assert os.stat(a / ia[0].path).st_mode & 0o044 == 0o044


def test_sample_key_rules():
    assert sample_key("kitchen_000123", 0) == "kitchen_000123/000"
    assert parse_key("kitchen_000123/007") == ("kitchen_000123", 7)
    with pytest.raises(ShardError, match="cannot be a shard key"):
        sample_key("kitchen.v2_000001", 0)


def test_writer_rejects_duplicates_and_cleans_up_on_error(tmp_path):
    with pytest.raises(ShardError, match="duplicate"):
        with ShardWriter(tmp_path / "s", "train") as w:
            w.write("a_1/000", {"meta.json": b"{}"})
            w.write("a_1/000", {"meta.json": b"{}"})
    assert list((tmp_path / "s").iterdir()) == []  # the open shard was deleted, no temp left


def test_commit_is_crash_safe(base_dataset, tmp_path):
    root = tmp_path / "ds"
    refs = folder_samples(base_dataset)
    first = commit_shards(root, refs[:4], max_samples=2)
    names_first = sorted(p.name for p in list_shards(root / "shards"))
    # crash before the commit point: a partial new set is rolled back
    (root / NEW_DIR).mkdir()
    (root / NEW_DIR / "train-000000.tar").write_bytes(b"partial")
    recover_shards(root)
    assert not (root / NEW_DIR).exists()
    assert sorted(p.name for p in list_shards(root / "shards")) == names_first
    assert [_sha(root / i.path) for i in first] == [i.sha256 for i in first]
    # crash after the commit point: the committed set is moved into place
    new = tmp_path / "other"
    infos = commit_shards(new, refs, max_samples=2)
    (root / NEW_DIR).mkdir()
    for i in infos:
        (root / NEW_DIR / Path(i.path).name).write_bytes((new / i.path).read_bytes())
    (root / NEW_DIR / COMMIT_FILE).write_text(
        json.dumps({"names": [Path(i.path).name for i in infos]})
    )
    recover_shards(root)
    assert sorted(p.name for p in list_shards(root / "shards")) == sorted(
        Path(i.path).name for i in infos
    )
    assert all(_sha(root / i.path) == i.sha256 for i in infos)


def test_repack_from_existing_shards_gives_same_bytes(base_dataset, tmp_path):
    """Shards rebuilt from the previous shards (layout ``shards`` adds scenes this way) equal
    shards packed from the folders."""
    from hiss_gen.dataset.shards import shard_samples

    a = tmp_path / "a"
    ia = commit_shards(a, folder_samples(base_dataset), max_samples=4)
    b = tmp_path / "b"
    ib = commit_shards(b, shard_samples(list_shards(a / "shards")), max_samples=4)
    assert [i.sha256 for i in ia] == [i.sha256 for i in ib]
    # and the old set can be replaced in place by itself (sources read before replacement)
    ic = commit_shards(a, shard_samples(list_shards(a / "shards")), max_samples=4)
    assert [i.sha256 for i in ic] == [i.sha256 for i in ia]
    assert len(list(iter_shard(a / ia[0].path))) == ia[0].samples
