"""RGB-conditioned modes read the colour image registered to the left IR (``color_ir.png``) and
refuse an unregistered ``color.png`` with exit 2 and a message naming the file."""

import copy
import json

import numpy as np
import pytest
import torch

from hiss_gen.format import codecs
from d3roma.data.frames import open_source
from d3roma.synthetic import make_frames, shard_members, write_folders
from d3roma.train import main

torch.set_num_threads(1)

ARGS = [
    "--preset",
    "tiny",
    "--crop",
    "32x24",
    "--batch-size",
    "2",
    "--num-workers",
    "0",
    "--max-steps",
    "1",
    "--max-disp",
    "16",
    "--no-progress",
    "--cond",
    "rgb+raw",
]


def _beside(frames):
    """The frames as a d415-like rig records them: colour camera 15 mm left, another FOV."""
    out = copy.deepcopy(frames)
    for fr in out:
        cam = fr["meta"]["camera"]
        cam["color_x"] = -0.015
        cam["color"] = dict(cam["color"], fx=cam["fx"] * 1.04, fy=cam["fx"] * 1.04)
    return out


def _write_shard(path, frames, with_color_ir: bool):
    import webdataset as wds

    path.parent.mkdir(parents=True, exist_ok=True)
    with wds.TarWriter(str(path), encoder=False) as tw:
        for fr in frames:
            s = shard_members(fr)
            if with_color_ir:
                s["color_ir.png"] = codecs.encode_png(np.full_like(fr["color"], 7), level=None)
            tw.write(s)


@pytest.fixture(scope="module")
def frames():
    return _beside(make_frames(np.random.default_rng(1), 4, 64, 48))


def test_folder_unregistered_colour_exits_2_naming_the_file(tmp_path, frames, capsys):
    pre = write_folders(tmp_path / "f", frames, "train")
    assert main(["--data", str(tmp_path / "f"), "--out", str(tmp_path / "run"), *ARGS]) == 2
    err = capsys.readouterr().err
    assert f"{pre[0]}color.png: not registered to the left IR camera" in err, err
    assert "color_ir.png" in err and "hiss-gen render" in err and "--camera hiss" in err
    # the stereo modes do not read colour: unaffected
    assert (
        main(
            [
                "--data",
                str(tmp_path / "f"),
                "--out",
                str(tmp_path / "run2"),
                *ARGS[:-2],
                "--cond",
                "left+right+raw",
            ]
        )
        == 0
    )


def test_folder_registered_colour_is_read(tmp_path, frames):
    pre = write_folders(tmp_path / "f", frames, "train")
    for p in pre:
        codecs.write_png(str(p) + "color_ir.png", np.full((48, 64, 3), 7, np.uint8), level=None)
    src = open_source(tmp_path / "f", split="train")
    fr = src.load(0, need_rgb=True)
    assert (fr["rgb"] == 7).all()  # color_ir.png, not color.png
    assert main(["--data", str(tmp_path / "f"), "--out", str(tmp_path / "run"), *ARGS]) == 0


def test_shard_unregistered_colour_exits_2_naming_the_member(tmp_path, frames, capsys):
    shard = tmp_path / "s" / "train-000000.tar"
    _write_shard(shard, frames, with_color_ir=False)
    assert main(["--data", str(tmp_path / "s"), "--out", str(tmp_path / "run"), *ARGS]) == 2
    err = capsys.readouterr().err
    key = f"{frames[0]['meta']['scene_id']}/000"
    assert f"{shard}: {key}.color.png: not registered to the left IR camera" in err, err
    assert "color_ir.png" in err
    _write_shard(shard, frames, with_color_ir=True)
    src = open_source(tmp_path / "s", split="train")
    fr = next(src.iter_frames(need_rgb=True))
    assert (fr["rgb"] == 7).all()
    assert main(["--data", str(tmp_path / "s"), "--out", str(tmp_path / "run2"), *ARGS]) == 0


def test_colour_png_at_the_left_ir_or_without_meta_still_reads(tmp_path):
    """A colour camera at the left IR camera (meta says so, the hiss rig) or no meta.json at all
    (the published HISS layout): color.png is registered already and is read."""
    frames = make_frames(np.random.default_rng(2), 2, 64, 48)
    assert frames[0]["meta"]["camera"]["color_x"] == 0.0
    write_folders(tmp_path / "ours", frames, "train")
    write_folders(tmp_path / "hiss", frames, "train", hiss_only=True)
    for root in ("ours", "hiss"):
        fr = open_source(tmp_path / root, split="train").load(0, need_rgb=True)
        assert np.array_equal(fr["rgb"], frames[0]["color"])
    meta = json.loads((sorted((tmp_path / "ours").rglob("*meta.json"))[0]).read_text())
    assert meta["camera"]["color"]["fx"] == meta["camera"]["fx"]
