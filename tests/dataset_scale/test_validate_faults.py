"""hiss-gen validate: a clean synthetic dataset passes; every injected fault is found, with its
kind and the file it is in."""

import json
import shutil
import tarfile
from pathlib import Path

import numpy as np
import pytest

from hiss_gen.format.codecs import decode_exr, decode_png, encode_png, write_exr, write_png
from hiss_gen.dataset.validate import ValidateOptions, validate

# synthetic backgrounds are diffuse, so the photometric check may use them
OPTS = ValidateOptions(workers=1, thumbnails=2, photometric_background=True)


def _frame(root: Path, split="train") -> str:
    """Relative prefix of the first frame of the first scene in ``split``."""
    metas = sorted((root / split).rglob("*_meta.json"))
    return metas[0].relative_to(root).as_posix()[: -len("_meta.json")]


def _problems(root, opts=OPTS):
    res = validate(root, opts)
    return res, {(p.kind, p.where) for p in res.problems}


def test_clean_dataset_is_ok(base_dataset):
    res = validate(base_dataset, OPTS)
    assert res.ok, [(p.kind, p.where, p.message) for p in res.problems]
    assert res.problems == []
    assert res.layouts == ["hiss", "shards"]
    assert res.frames == 12 and res.checked == 24
    st = res.stats
    assert sum(v["frames"] for v in st["splits"].values()) == 12
    # the synthetic sensor fails on glass and metal far more than on diffuse surfaces
    assert st["raw_hole_rate"]["T"] > 5 * st["raw_hole_rate"]["D"]
    # the [hole_rate] check's figure: holes or > 2 % off (the synthetic sensor's error is small)
    fr = st["raw_failure_rate"]
    assert fr["T"] > 5 * fr["D"] and fr["S"] > 5 * fr["D"] and st["raw_failure_pixels"]["D"] > 1000
    judged = st["photometric_ncc"]["frames"]  # frames with enough pixels at d >= 3 px
    assert (
        judged >= 6
        and judged + st["photometric_ncc"]["skipped"] == 12
        and st["photometric_ncc"]["min"] > 0.9
    )
    assert len(res.thumbnails) == 2


def _truncate(p: Path, keep=0.5):
    data = p.read_bytes()
    p.write_bytes(data[: int(len(data) * keep)])


def _truncate_inside_member(p: Path):
    """Cut a tar in the middle of the data of the member nearest its middle (a cut that lands
    on a member boundary reads as a short, complete tar)."""
    import tarfile

    with tarfile.open(p) as t:
        members = [m for m in t.getmembers() if m.size > 64]
    mid = min(members, key=lambda m: abs(m.offset_data - p.stat().st_size / 2))
    data = p.read_bytes()
    p.write_bytes(data[: mid.offset_data + mid.size // 2])


def _edit_meta(root: Path, rel: str, fn):
    p = root / f"{rel}_meta.json"
    m = json.loads(p.read_text())
    fn(m)
    p.write_text(json.dumps(m, indent=1, sort_keys=True) + "\n")


def _inject(root: Path, fault: str) -> tuple[str, str]:
    """Apply ``fault`` to the folder layout; return (expected kind, expected where)."""
    rel = _frame(root)
    f = lambda suffix: root / f"{rel}_{suffix}"  # noqa: E731
    if fault == "truncated_png":
        _truncate(f("ir_l.png"), 0.3)
        return "decode", f"{rel}_ir_l.png"
    if fault == "truncated_exr":
        _truncate(f("depth.exr"), 0.6)
        return "decode", f"{rel}_depth.exr"
    if fault == "nan_depth":
        d = decode_exr(f("depth.exr"))
        d[3:5, 7:9] = np.nan
        write_exr(f("depth.exr"), d)
        return "nonfinite", f"{rel}_depth.exr"
    if fault == "wrong_size":
        write_png(f("ir_r.png"), np.zeros((18, 32), np.uint8))
        return "shape", f"{rel}_ir_r.png"
    if fault == "missing_file":
        f("rawDisp.exr").unlink()
        return "missing_file", f"{rel}_rawDisp.exr"
    if fault == "checksum":  # same pixels, other PNG bytes: only the checksum can tell
        img = decode_png(f("color.png"))
        import cv2

        ok, buf = cv2.imencode(".png", img[..., ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 9])
        assert buf.tobytes() != f("color.png").read_bytes()
        f("color.png").write_bytes(buf.tobytes())
        return "checksum", f"{rel}_color.png"
    if fault == "intrinsics":
        _edit_meta(
            root, rel, lambda m: m["camera"].update(cx=319.5, cy=179.5)
        )  # 640x360 values, 64x36 images
        return "intrinsics", f"{rel}_meta.json"
    if fault == "intrinsics_size":
        _edit_meta(root, rel, lambda m: m["camera"].update(width=640, height=360))
        return "intrinsics", f"{rel}_meta.json"
    if fault == "disparity":
        d = decode_exr(f("disp.exr"))
        write_exr(f("disp.exr"), d * 1.05)
        return "disparity", f"{rel}_disp.exr"
    if fault == "mask_id":
        m = decode_png(f("mask.png"))
        m[0:3, 0:3] = 7
        write_png(f("mask.png"), m)
        return "mask_id", f"{rel}_mask.png"
    if fault == "split_overlap":
        scene_dir = root / Path(rel).parts[0] / Path(rel).parts[1]
        dst = root / "val" / scene_dir.name
        shutil.copytree(scene_dir, dst)
        for mp in dst.rglob("*_meta.json"):
            m = json.loads(mp.read_text())
            m["split"] = "val"
            mp.write_text(json.dumps(m))
        return "split_overlap", scene_dir.name
    if fault == "photometric":  # right IR of another view: geometry no longer consistent
        other = sorted((root / "train").rglob("*_ir_r.png"))[-1]
        arr = decode_png(other)
        write_png(f("ir_r.png"), np.roll(arr, 5, axis=1))
        return "photometric", f"{rel}_ir_r.png"
    if fault == "photometric_swapped":  # left and right IR exchanged
        left, right = f("ir_l.png").read_bytes(), f("ir_r.png").read_bytes()
        f("ir_l.png").write_bytes(right)
        f("ir_r.png").write_bytes(left)
        return "photometric", f"{rel}_ir_r.png"
    raise AssertionError(fault)


FAULTS = [
    "truncated_png",
    "truncated_exr",
    "nan_depth",
    "wrong_size",
    "missing_file",
    "checksum",
    "intrinsics",
    "intrinsics_size",
    "disparity",
    "mask_id",
    "split_overlap",
    "photometric",
    "photometric_swapped",
]


@pytest.mark.parametrize("fault", FAULTS)
def test_folder_fault_is_named(dataset_copy, fault):
    kind, where = _inject(dataset_copy, fault)
    res, found = _problems(dataset_copy)
    assert not res.ok
    assert (kind, where) in found, sorted(found)
    if fault == "checksum":  # the frame is otherwise valid
        assert {k for k, w in found} == {"checksum"}


def test_all_faults_at_once_parallel(dataset_copy):
    """Several faults in different frames, read by 2 worker processes: each is reported."""
    expected = set()
    metas = sorted(dataset_copy.rglob("*_meta.json"))
    frames = [
        m.relative_to(dataset_copy).as_posix()[: -len("_meta.json")]
        for m in metas
        if "/val/" not in "/" + str(m.relative_to(dataset_copy))
    ]
    for rel, (suffix, kind) in zip(
        frames, [("ir_l.png", "decode"), ("depth.exr", "decode"), ("rawDisp.exr", "missing_file")]
    ):
        p = dataset_copy / f"{rel}_{suffix}"
        if kind == "missing_file":
            p.unlink()
        else:
            _truncate(p, 0.4)
        expected.add((kind, f"{rel}_{suffix}"))
    res, found = _problems(
        dataset_copy,
        ValidateOptions(workers=2, chunk=2, min_frames_per_worker=1, photometric_background=True),
    )
    assert expected <= found


def _shard(root: Path, split="train") -> Path:
    return sorted((root / "shards").glob(f"{split}-*.tar"))[0]


def test_shard_faults(dataset_copy):
    root = dataset_copy
    # 1. a truncated shard: decode error naming it (and its checksum)
    sh = _shard(root)
    rel = sh.relative_to(root).as_posix()
    _truncate_inside_member(sh)
    res, found = _problems(root)
    assert ("decode", rel) in found and ("checksum", rel) in found


def test_shard_sample_faults(dataset_copy):
    """Rewrite one shard with a NaN depth and a wrong-size IR in its first sample."""
    from hiss_gen.format.codecs import decode_exr, encode_exr
    from hiss_gen.format.shards import ShardWriter, iter_shard

    root = dataset_copy
    sh = _shard(root)
    samples = list(iter_shard(sh))
    key0, mem0 = samples[0]
    d = decode_exr(mem0["depth.exr"])
    d[0, 0] = np.nan
    mem0["depth.exr"] = encode_exr(d)
    mem0["ir_r.png"] = encode_png(np.zeros((18, 32), np.uint8))
    tmpdir = root / "rewrite"
    with ShardWriter(tmpdir, sh.name.split("-")[0]) as w:
        for k, m in samples:
            w.write(k, m)
    (tmpdir / "train-000000.tar").replace(sh)
    res, found = _problems(root)
    rel = sh.relative_to(root).as_posix()
    assert ("nonfinite", f"{rel}:{key0}.depth.exr") in found
    assert ("shape", f"{rel}:{key0}.ir_r.png") in found
    assert ("checksum", rel) in found


def test_shard_scene_in_two_splits(dataset_copy):
    """A train scene's sample also written into a val shard: split_overlap names the scene."""
    from hiss_gen.format.shards import ShardWriter, iter_shard, parse_key

    root = dataset_copy
    key, members = next(iter_shard(_shard(root, "train")))
    with ShardWriter(root / "shards", "val", start_index=99) as w:
        w.write(key, members)
    res, found = _problems(root)
    assert ("split_overlap", parse_key(key)[0]) in found
    assert ("unlisted", "shards/val-000099.tar") in found


def test_missing_meta_listed_in_manifest(dataset_copy):
    rel = _frame(dataset_copy)
    (dataset_copy / f"{rel}_meta.json").unlink()
    res, found = _problems(dataset_copy)
    assert ("missing_file", f"{rel}_meta.json") in found


def test_leftover_temp_file_is_a_warning(dataset_copy):
    rel = _frame(dataset_copy)
    (dataset_copy / f"{rel}_depth.tmpabc123.exr").write_bytes(b"partial")
    res = validate(dataset_copy, OPTS)
    assert res.ok  # a warning only
    assert [(p.kind, p.severity) for p in res.problems] == [("temp_file", "warning")]


def test_shards_only_tar_read_by_tarfile_has_sorted_members(base_dataset):
    names = tarfile.open(_shard(base_dataset)).getnames()
    per_key: dict = {}
    for n in names:
        per_key.setdefault(n.split(".")[0], []).append(n)
    for members in per_key.values():
        assert members == sorted(members)


def test_registered_colour_faults(dataset_copy):
    """The registered colour: a mask that is not 0 / 255, and colour where the mask is 0, are
    [registration] problems of the file they are in."""
    rel = _frame(dataset_copy)
    mask_p, col_p = dataset_copy / f"{rel}_color_ir_mask.png", dataset_copy / f"{rel}_color_ir.png"
    mask, col = decode_png(mask_p), decode_png(col_p)
    assert (
        set(np.unique(mask)) <= {0, 255}
        and mask.shape == col.shape[:2]
        and (mask == 255).mean() > 0.9
    )
    mask[0, :3] = 7
    mask[1, :2] = 0
    col[1, :2] = 9
    write_png(mask_p, mask)
    write_png(col_p, col)
    _, found = _problems(dataset_copy)
    assert ("registration", f"{rel}_color_ir_mask.png") in found, found
    assert ("registration", f"{rel}_color_ir.png") in found, found
