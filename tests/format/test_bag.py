"""RealSense recordings (.bag) as captures: bags written here with rosbags in librealsense's
layout (rs-record / realsense-viewer topics), read back by hiss_gen.format.bag, load_captures
and d3roma-infer; every bad recording gives one ConfigError naming the file."""

from __future__ import annotations

import struct
import sys

import numpy as np
import pytest

from hiss_gen.errors import ConfigError

W, H = 64, 36
FX, FY, CX, CY = 50.5, 50.25, 31.25, 17.75
BASELINE = 0.055
SCALE = 0.0001  # not the 0.001 default: the recorded Depth Units must be the ones used
S0 = "/device_0/sensor_0"


def _rosbags():
    return pytest.importorskip(
        "rosbags", reason="the optional 'bag' extra (rosbags) is not installed"
    )


def _frames(n, seed=0, w=W, h=H):
    rng = np.random.default_rng(seed)
    return [
        {
            "ir_l": rng.integers(0, 256, (h, w), dtype=np.uint8),
            "ir_r": rng.integers(0, 256, (h, w), dtype=np.uint8),
            "depth": rng.integers(0, 5000, (h, w), dtype=np.uint16),
        }
        for _ in range(n)
    ]


def write_bag(
    path,
    frames,
    *,
    ir=True,
    ir_r=True,
    depth=True,
    camera_info=True,
    tf=True,
    depth_units=SCALE,
    p_baseline=False,
    rs_trailer=None,
    depth_size=None,
    ir_encoding="mono8",
    dt_ns=33_333_333,
    ir_skew_ns=(1_000_000, -2_000_000),
    extra_ir=0,
):
    """A bag in librealsense's layout: Infrared_1/2 and Depth_0 image/data (+ camera_info, the
    Depth Units option, the Infrared_2 extrinsic). ``rs_trailer``: append librealsense's extra
    float32 depth_units to each depth image message (as rs-record does). ``extra_ir``: IR-only
    frames after the last depth frame (not frames: no depth)."""
    _rosbags()
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]

    def header(t_ns, seq=0):
        return Header(seq=seq, stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id="0")

    def image(arr, enc, t_ns, seq):
        step = arr.shape[1] * arr.dtype.itemsize
        data = (
            np.ascontiguousarray(arr).astype(arr.dtype.newbyteorder("<")).view(np.uint8).reshape(-1)
        )
        return T["sensor_msgs/msg/Image"](
            header=header(t_ns, seq),
            height=arr.shape[0],
            width=arr.shape[1],
            encoding=enc,
            is_bigendian=0,
            step=step,
            data=data,
        )

    def cam_info(w, h, P=None):
        roi = T["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        K = np.array([FX, 0, CX, 0, FY, CY, 0, 0, 1], float)
        return T["sensor_msgs/msg/CameraInfo"](
            header=header(0),
            height=h,
            width=w,
            distortion_model="Brown Conrady",
            D=np.zeros(5),
            K=K,
            R=np.zeros(9),
            P=np.zeros(12) if P is None else np.asarray(P, float),
            binning_x=0,
            binning_y=0,
            roi=roi,
        )

    with Writer(path) as w:
        conns = {}

        def write(topic, msgtype, msg, t_ns):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            raw = bytes(ts.serialize_ros1(msg, msgtype))
            if rs_trailer is not None and topic.endswith("Depth_0/image/data"):
                raw += struct.pack("<f", rs_trailer)
            w.write(conns[topic], t_ns, raw)

        write("/file_version", "std_msgs/msg/UInt32", T["std_msgs/msg/UInt32"](data=3), 1)
        if camera_info:
            write(
                f"{S0}/Infrared_1/info/camera_info", "sensor_msgs/msg/CameraInfo", cam_info(W, H), 1
            )
            P = [FX, 0, CX, -FX * BASELINE, 0, FY, CY, 0, 0, 0, 1, 0] if p_baseline else None
            write(
                f"{S0}/Infrared_2/info/camera_info",
                "sensor_msgs/msg/CameraInfo",
                cam_info(W, H, P),
                1,
            )
            write(f"{S0}/Depth_0/info/camera_info", "sensor_msgs/msg/CameraInfo", cam_info(W, H), 1)
        if depth_units is not None:
            write(
                f"{S0}/option/Depth Units/value",
                "std_msgs/msg/Float32",
                T["std_msgs/msg/Float32"](data=depth_units),
                1,
            )
        if tf:
            V, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
            for stream, x in (("Depth_0", 0.0), ("Infrared_1", 0.0), ("Infrared_2", -BASELINE)):
                write(
                    f"{S0}/{stream}/tf/0",
                    "geometry_msgs/msg/Transform",
                    T["geometry_msgs/msg/Transform"](
                        translation=V(x=x, y=0.0, z=0.0), rotation=Q(x=0.0, y=0.0, z=0.0, w=1.0)
                    ),
                    1,
                )
        t0 = 1_000_000_000
        for i, fr in enumerate(frames):
            t = t0 + i * dt_ns
            if ir:
                write(
                    f"{S0}/Infrared_1/image/data",
                    "sensor_msgs/msg/Image",
                    image(fr["ir_l"], ir_encoding, t + ir_skew_ns[0], i),
                    t + ir_skew_ns[0],
                )
            if ir_r:
                write(
                    f"{S0}/Infrared_2/image/data",
                    "sensor_msgs/msg/Image",
                    image(fr["ir_r"], ir_encoding, t + ir_skew_ns[1], i),
                    t + ir_skew_ns[1],
                )
            if depth:
                d = (
                    fr["depth"]
                    if depth_size is None
                    else fr["depth"][: depth_size[1], : depth_size[0]]
                )
                write(
                    f"{S0}/Depth_0/image/data", "sensor_msgs/msg/Image", image(d, "mono16", t, i), t
                )
        for k in range(extra_ir):
            t = t0 + (len(frames) + k) * dt_ns
            for stream, role in (("Infrared_1", "ir_l"), ("Infrared_2", "ir_r")):
                write(
                    f"{S0}/{stream}/image/data",
                    "sensor_msgs/msg/Image",
                    image(frames[0][role], ir_encoding, t, 0),
                    t,
                )
    return path


# ------------------------------------------------------------------------------ reading
def test_bag_frames_are_the_recorded_arrays_intrinsics_baseline_and_depth(tmp_path):
    from hiss_gen.format.capture import load_captures

    frames = _frames(2)
    bag = write_bag(tmp_path / "rec.bag", frames, extra_ir=1)
    caps = load_captures([bag])
    assert [c.name for c in caps] == ["rec_0", "rec_1"]
    for c, fr in zip(caps, frames):
        np.testing.assert_array_equal(c.ir_l, fr["ir_l"])
        np.testing.assert_array_equal(c.ir_r, fr["ir_r"])
        assert c.depth.dtype == np.float32 and c.depth.shape == (H, W)
        np.testing.assert_array_equal(c.depth, fr["depth"].astype(np.float32) * np.float32(SCALE))
        assert (c.intr.width, c.intr.height) == (W, H)
        assert (c.intr.fx, c.intr.fy, c.intr.cx, c.intr.cy) == (FX, FY, CX, CY)
        assert c.intr.baseline == pytest.approx(BASELINE, abs=1e-12)
        assert c.intr.depth_scale == pytest.approx(SCALE)
        assert c.files == {"bag": bag} and list(c.sha256) == ["rec.bag"]
    # the sensor's disparity follows from the recorded geometry
    z = caps[0].depth
    np.testing.assert_allclose(caps[0].disparity[z > 0], FX * BASELINE / z[z > 0], rtol=1e-6)


def test_bag_reader_api_depth_raw_and_names(tmp_path):
    from hiss_gen.format.bag import RealSenseBag, is_bag, read_bag

    frames = _frames(3, seed=1)
    bag = write_bag(tmp_path / "x.BAG", frames, ir_encoding="8UC1")
    assert is_bag(bag) and not is_bag(tmp_path / "x.png")
    with RealSenseBag(bag) as b:
        assert len(b) == 3 and b.size == (W, H) and b.name == "x"
        assert b.topics == {
            "ir_l": f"{S0}/Infrared_1/image/data",
            "ir_r": f"{S0}/Infrared_2/image/data",
            "depth": f"{S0}/Depth_0/image/data",
        }
        f = b.frame(2)
        assert f.index == 2 and f.depth_raw.dtype == np.uint16
        np.testing.assert_array_equal(f.depth_raw, frames[2]["depth"])
        with pytest.raises(ConfigError, match=r"x\.BAG: frame 3 out of range.*3 frame"):
            b.frame(3)
    intr, got = read_bag(bag, max_frames=2)
    assert [g.index for g in got] == [0, 2] and intr.fx == FX


def test_frames_are_evenly_spaced_up_to_the_cap(tmp_path):
    from hiss_gen.format.capture import load_captures
    from hiss_gen.format.bag import DEFAULT_MAX_FRAMES, RealSenseBag

    bag = write_bag(
        tmp_path / "long.bag", _frames(25, seed=2, w=16, h=9), camera_info=False, tf=False
    )
    intr = tmp_path / "cam.json"
    intr.write_text(
        '{"width": 16, "height": 9, "fx": 12.0, "cx": 7.5, "cy": 4.0, "baseline": 0.05}'
    )
    with RealSenseBag(bag, intrinsics=intr) as b:
        assert b.select() == [0, 3, 5, 8, 11, 13, 16, 19, 21, 24] and DEFAULT_MAX_FRAMES == 10
        assert b.select(3) == [0, 12, 24] and b.select(100) == list(range(25))
        # --intrinsics replaces the geometry, the depth units stay the recording's
        assert (b.intr.fx, b.intr.baseline, b.intr.depth_scale) == (
            12.0,
            0.05,
            pytest.approx(SCALE),
        )
    caps = load_captures([bag], intrinsics=intr, bag_frames=3)
    assert [c.name for c in caps] == ["long_0", "long_12", "long_24"]
    assert set(caps[0].files) == {"bag", "intrinsics"}
    assert len(load_captures([bag], intrinsics=intr)) == 10


def test_baseline_from_camera_info_P_and_depth_units_from_the_image_message(tmp_path):
    from hiss_gen.format.bag import RealSenseBag

    frames = _frames(1, seed=3)
    bag = write_bag(
        tmp_path / "p.bag", frames, tf=False, p_baseline=True, depth_units=None, rs_trailer=0.00025
    )
    with RealSenseBag(bag) as b:
        assert b.intr.baseline == pytest.approx(BASELINE)
        f = b.frame(0)
        assert f.depth_scale == pytest.approx(0.00025)
        np.testing.assert_array_equal(f.depth_raw, frames[0]["depth"])  # the trailer is not pixels
    with RealSenseBag(bag, depth_scale=0.001) as b:  # --depth-scale wins
        assert b.frame(0).depth_scale == 0.001 and b.intr.depth_scale == 0.001
    bag2 = write_bag(tmp_path / "d.bag", frames, depth_units=None)
    with RealSenseBag(bag2) as b:
        assert b.intr.depth_scale == 0.001  # nothing recorded: millimetres


def test_frames_pair_by_nearest_timestamp_and_skip_unmatched(tmp_path):
    from hiss_gen.format.bag import RealSenseBag

    frames = _frames(4, seed=4, w=8, h=4)
    bag = write_bag(
        tmp_path / "s.bag",
        frames,
        camera_info=False,
        ir_skew_ns=(12_000_000, -9_000_000),
        extra_ir=3,
    )
    intr = tmp_path / "c.json"
    intr.write_text('{"width": 8, "height": 4, "fx": 6.0, "cx": 3.5, "cy": 1.5, "baseline": 0.05}')
    with RealSenseBag(bag, intrinsics=intr) as b:
        assert len(b) == 4
        for i in range(4):
            np.testing.assert_array_equal(b.frame(i).ir_l, frames[i]["ir_l"])
            np.testing.assert_array_equal(b.frame(i).ir_r, frames[i]["ir_r"])
    # one depth frame, its IR pair 60 ms away (beyond the 50 ms cap): no frame
    far = write_bag(tmp_path / "far.bag", frames[:1], camera_info=False, ir_skew_ns=(60_000_000, 0))
    with pytest.raises(ConfigError, match=r"far\.bag: no frame with a left IR, right IR and depth"):
        RealSenseBag(far, intrinsics=intr)


# ------------------------------------------------------------------------------- errors
def _err(path, **kw):
    from hiss_gen.format.capture import load_captures

    with pytest.raises(ConfigError) as e:
        load_captures([path], **kw)
    assert str(path.name) in str(e.value)
    return str(e.value)


def test_a_bag_without_depth_or_ir_is_refused_with_the_file_name(tmp_path):
    frames = _frames(2)
    assert "no depth stream" in _err(write_bag(tmp_path / "nodepth.bag", frames, depth=False))
    assert "no right IR stream (Infrared 2)" in _err(
        write_bag(tmp_path / "noir2.bag", frames, ir_r=False)
    )
    msg = _err(write_bag(tmp_path / "noir.bag", frames, ir=False, ir_r=False))
    assert "no left IR stream" in msg and "Depth_0" in msg


def test_truncated_corrupt_and_missing_bags_are_refused(tmp_path):
    bag = write_bag(tmp_path / "full.bag", _frames(2))
    data = bag.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: len(data) // 2])
    assert "not a readable ROS bag" in _err(cut)
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"not a bag at all\n" * 10)
    assert "not a readable ROS bag" in _err(junk)
    empty = tmp_path / "empty.bag"
    empty.write_bytes(b"")
    assert "not a readable ROS bag" in _err(empty)
    assert "no such RealSense recording" in _err(tmp_path / "absent.bag")


def test_missing_intrinsics_mismatched_sizes_and_16bit_ir_are_refused(tmp_path):
    frames = _frames(1)
    msg = _err(write_bag(tmp_path / "noinfo.bag", frames, camera_info=False))
    assert "missing intrinsics" in msg and "--intrinsics" in msg
    msg = _err(write_bag(tmp_path / "notf.bag", frames, tf=False))
    assert "no stereo baseline" in msg
    msg = _err(write_bag(tmp_path / "size.bag", frames, depth_size=(32, 18)))
    assert "depth is 32x18 but the IR images are 64x36" in msg
    y16 = [
        {**f, "ir_l": f["ir_l"].astype(np.uint16) << 8, "ir_r": f["ir_r"].astype(np.uint16) << 8}
        for f in frames
    ]
    assert "Y16" in _err(write_bag(tmp_path / "y16.bag", y16, ir_encoding="16UC1"))
    zero = [{**f, "depth": np.zeros_like(f["depth"])} for f in frames]
    assert "no valid pixel" in _err(write_bag(tmp_path / "zero.bag", zero))


def test_without_rosbags_a_bag_gives_the_install_hint(tmp_path, monkeypatch, capsys):
    from hiss_gen.cli.main import main

    bag = tmp_path / "rec.bag"
    bag.write_bytes(b"#ROSBAG V2.0\n")
    monkeypatch.setitem(sys.modules, "rosbags", None)  # import rosbags... -> ImportError
    monkeypatch.setitem(sys.modules, "rosbags.rosbag1", None)
    msg = _err(bag)
    assert "rosbags" in msg and "hiss-gen[bag]" in msg
    assert main(["calibrate", str(bag), "--out", str(tmp_path / "my.yaml"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "rec.bag" in err and "hiss-gen[bag]" in err and "Traceback" not in err
    assert not (tmp_path / "my.yaml").exists()


# ---------------------------------------------------------------------------- d3roma-infer
def test_infer_restores_one_frame_of_a_bag(tmp_path, capsys):
    pytest.importorskip("torch")
    import json

    import torch

    from d3roma.checkpoint import save_run
    from d3roma.config import TrainConfig, model_preset
    from d3roma.diffusion import make_scheduler
    from hiss_gen.format import codecs
    from d3roma.infer import main
    from d3roma.model import build_unet

    frames = _frames(2, seed=5)
    bag = write_bag(tmp_path / "rec.bag", frames)
    cfg = TrainConfig(out=str(tmp_path / "run"))
    cfg.model = model_preset("tiny")
    torch.manual_seed(0)
    unet = build_unet(cfg.model, cfg.cond)
    torch.nn.init.zeros_(unet.conv_out.weight)  # x0 = 0 -> disparity max_disp / 2 = 64 px
    torch.nn.init.zeros_(unet.conv_out.bias)
    save_run(tmp_path / "run", unet, make_scheduler(cfg.diffusion), cfg, step=0)
    base = [
        "--ckpt",
        str(tmp_path / "run"),
        "--bag",
        str(bag),
        "--size",
        "64x36",
        "--steps",
        "1",
        "--guidance",
        "none",
        "--fuse",
        "none",
    ]  # the model's own output: its raw is near 64 px
    assert main(base + ["--frame", "1", "--out", str(tmp_path / "o")]) == 0
    info = json.loads((tmp_path / "o" / "infer.json").read_text())
    assert info["inputs"]["bag"] == str(bag) and info["inputs"]["frame"] == 1
    assert info["native_size"] == [W, H] and info["depth_scale"] == pytest.approx(SCALE)
    assert info["intrinsics"]["fx"] == FX and info["intrinsics"]["baseline"] == pytest.approx(
        BASELINE
    )
    assert np.allclose(
        codecs.decode_exr_single(tmp_path / "o" / "depth.exr"), FX * BASELINE / 64.0, rtol=1e-5
    )
    # errors: out of range, --bag with --left, no capture at all
    assert main(base + ["--frame", "2", "--out", str(tmp_path / "o2")]) == 2
    assert "rec.bag: frame 2 out of range" in capsys.readouterr().err
    assert main(base + ["--left", "l.png", "--out", str(tmp_path / "o3")]) == 2
    assert "drop --left" in capsys.readouterr().err
    assert main(["--ckpt", str(tmp_path / "run"), "--out", str(tmp_path / "o4")]) == 2
    assert "--left, --right, --raw or --raw-disp, --intrinsics (or --bag" in capsys.readouterr().err
    assert not any((tmp_path / d).exists() for d in ("o2", "o3", "o4"))
