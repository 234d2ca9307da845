"""Schema and frame meta: one table of names and codes, one meta builder for every writer."""

import json

import numpy as np

from hiss_gen.format import schema
from hiss_gen.format.meta import camera_meta, frame_meta, object_meta, poses_meta


def test_names_and_codes_agree():
    assert schema.OBJECT_CLASS_CODES == {"S": 1, "T": 2, "D": 3}
    assert (
        schema.CLASS_NAMES[0] == "background"
        and tuple(schema.CLASS_CODES)[1:] == schema.OBJECT_CLASSES
    )
    assert set(schema.MEMBER_KEYS.values()) == set(schema.SHARD_MEMBERS)
    assert set(schema.REQUIRED_KEYS) <= set(schema.SHARD_MEMBERS) & set(schema.FOLDER_FILES)
    # pack copies folder files byte for byte: every shard member has its folder file
    assert set(schema.FOLDER_TO_MEMBER.values()) == set(schema.SHARD_MEMBERS.values()) | {
        schema.META_MEMBER
    }


def test_class_map():
    inst = np.array([[0, 1, 2], [3, 3, 9]], np.uint16)
    objects = {"1": {"cls": "S"}, "2": {"cls": "T"}, "3": {"cls": "D"}}
    np.testing.assert_array_equal(schema.class_map(inst, objects), [[0, 1, 2], [3, 3, 0]])


def test_synthetic_and_rendered_meta_share_the_builder(rig64):
    from hiss_gen.run.synthetic_job import synthetic_meta
    from hiss_gen.sensor import rig_poses

    m = synthetic_meta(
        rig64,
        scene_id="s",
        view=1,
        split="train",
        seed=5,
        scene_index=0,
        scene_seed=9,
        obj_cls="T",
        config_hash="h",
    )
    assert set(schema.META_KEYS) <= set(m) and set(schema.CAMERA_KEYS) <= set(m["camera"])
    assert m["camera"] == camera_meta(rig64) and m["camera"]["fx"] == rig64.ir.fx
    assert m["objects"]["1"] == object_meta("box_T", "box", "synthetic_T", "T")
    np.testing.assert_allclose(np.array(m["poses"]["ir_right"])[0, 3], rig64.baseline)
    assert m["poses"] == poses_meta(rig_poses(rig64, np.eye(4)))
    json.dumps(m)  # plain JSON
    extra = frame_meta(
        rig64,
        rig_poses(rig64, np.eye(4)),
        scene_id="s",
        view=0,
        split="val",
        seed=1,
        scene_seed=2,
        scene_index=3,
        recipe="r",
        surface="table",
        objects={},
        renderer={},
        config_hash="h",
        sgbm={"band": 64},
    )
    assert extra["sgbm"] == {"band": 64} and extra["split"] == "val"
