"""RealSense recordings (``.bag``) as captures: the left / right IR, the sensor's depth, the
intrinsics and depth scale of each recorded frame, read with the pure-Python ``rosbags``
package (the optional ``bag`` extra: ``pip install 'hiss-gen[bag]'``).

realsense-viewer and ``rs-record`` write a ROS1 bag (librealsense's file format v2/v3). The
topics read, per device ``D`` and sensor ``S`` (the D400 stereo module is ``sensor_0``)::

    /device_D/sensor_S/Infrared_1/image/data        sensor_msgs/Image   left IR, Y8 (8UC1 / mono8)
    /device_D/sensor_S/Infrared_2/image/data        sensor_msgs/Image   right IR
    /device_D/sensor_S/Depth_0/image/data           sensor_msgs/Image   depth, Z16 (mono16 / 16UC1)
    /device_D/sensor_S/Infrared_1/info/camera_info  sensor_msgs/CameraInfo  K = fx 0 ppx 0 fy ppy 0 0 1
                                                    (else the Depth_0 camera_info: the same camera)
    /device_D/sensor_S/option/Depth Units/value     std_msgs/Float32    metres per depth unit
    /device_D/sensor_S/Infrared_2/tf/R              geometry_msgs/Transform  extrinsic from the
                                                    group's reference stream (the depth = left IR
                                                    camera) to the right IR: t = (-baseline, 0, 0)

The baseline is the Infrared 1 -> Infrared 2 translation (``-t_x``, composed with the
``Infrared_1/tf/R`` transform when the bag has one), else ``-P[3] / P[0]`` of the Infrared_2
camera_info (the ROS stereo convention); the depth scale is the ``Depth Units`` option in force
at the frame, else the ``depth_units`` float librealsense appends to each depth image message,
else 0.001 (mm). Image messages are parsed here, not by rosbags' deserialiser, because
librealsense appends that ``depth_units`` float after the standard fields.

Frames: a frame is a depth image with a left and a right IR image at the nearest bag timestamps
(within half the depth stream's median frame interval, at most 50 ms). :meth:`RealSenseBag.select`
picks ``max_frames`` (default :data:`DEFAULT_MAX_FRAMES`) evenly spaced ones, first and last
included; every frame when there are no more. A frame's index counts the matched frames from 0
in recording order. Every error is a :class:`hiss_gen.errors.ConfigError` naming the file.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from hiss_gen.errors import ConfigError
from hiss_gen.format.realsense import DEFAULT_DEPTH_SCALE, StereoIntrinsics, load_intrinsics

#: frames taken from one recording by default (evenly spaced over it)
DEFAULT_MAX_FRAMES = 10
#: the most an IR image's timestamp may be off its depth frame's (s), whatever the frame rate
MAX_SKEW_S = 0.05
#: the install hint of the optional dependency
INSTALL_HINT = "pip install 'hiss-gen[bag]' (or: pip install rosbags)"

_IMAGE = re.compile(r"^/device_(\d+)/sensor_(\d+)/(Infrared|Depth)_(\d+)/image/data$")
_MONO8 = ("mono8", "8uc1")
_MONO16 = ("mono16", "16uc1")


def is_bag(path) -> bool:
    """Whether a capture argument names a RealSense recording (suffix ``.bag``, any case)."""
    return str(path).lower().endswith(".bag")


@dataclass(frozen=True)
class BagFrame:
    """One recorded frame: ``index`` among the matched frames, ``time_ns`` (bag time of the depth
    image), ``ir_l`` / ``ir_r`` (H, W) uint8, ``depth_raw`` (H, W) uint16 sensor units and
    ``depth`` (H, W) float32 metres (``depth_raw * depth_scale``, 0 = no depth)."""

    index: int
    time_ns: int
    ir_l: np.ndarray
    ir_r: np.ndarray
    depth_raw: np.ndarray
    depth: np.ndarray
    depth_scale: float


# ---------------------------------------------------------------- ROS1 message parsing
class _Buf:
    """Little-endian ROS1 serialisation reader; raises ValueError on a short message."""

    def __init__(self, raw):
        self.raw = memoryview(raw)
        self.pos = 0

    def take(self, fmt: str):
        size = struct.calcsize(fmt)
        if self.pos + size > len(self.raw):
            raise ValueError(f"message ends after {len(self.raw)} bytes, in the middle of a field")
        v = struct.unpack_from(fmt, self.raw, self.pos)
        self.pos += size
        return v

    def bytes(self) -> memoryview:
        (n,) = self.take("<I")
        if self.pos + n > len(self.raw):
            raise ValueError(f"a field of {n} bytes runs past the message's {len(self.raw)} bytes")
        out = self.raw[self.pos : self.pos + n]
        self.pos += n
        return out

    def string(self) -> str:
        return bytes(self.bytes()).decode("utf-8", errors="replace")

    def header(self) -> None:  # std_msgs/Header: seq, stamp, frame_id
        self.take("<III")
        self.bytes()

    def left(self) -> int:
        return len(self.raw) - self.pos


@dataclass(frozen=True)
class _Image:
    width: int
    height: int
    encoding: str
    bigendian: bool
    step: int
    data: memoryview
    depth_units: float  # librealsense's extra field, 0 when absent


def _parse_image(raw) -> _Image:
    b = _Buf(raw)
    b.header()
    height, width = b.take("<II")
    encoding = b.string()
    (big,) = b.take("<B")
    (step,) = b.take("<I")
    data = b.bytes()
    units = b.take("<f")[0] if b.left() >= 4 else 0.0
    return _Image(int(width), int(height), encoding, bool(big), int(step), data, float(units))


def _parse_camera_info(raw) -> dict:
    b = _Buf(raw)
    b.header()
    height, width = b.take("<II")
    b.string()  # distortion_model
    (nd,) = b.take("<I")
    b.take(f"<{nd}d")
    K = b.take("<9d")
    b.take("<9d")  # R
    P = b.take("<12d")
    return {"width": int(width), "height": int(height), "K": K, "P": P}


def _parse_transform(raw) -> tuple[np.ndarray, np.ndarray]:
    """geometry_msgs/Transform -> (R 3x3, t 3): ``p_to = R p_from + t``."""
    tx, ty, tz, qx, qy, qz, qw = _Buf(raw).take("<7d")
    n = np.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if not n > 0:
        raise ValueError("rotation quaternion is zero")
    x, y, z, w = qx / n, qy / n, qz / n, qw / n
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    return R, np.array([tx, ty, tz], float)


def _parse_float32(raw) -> float:
    return float(_Buf(raw).take("<f")[0])


# ------------------------------------------------------------------------------ the bag
class RealSenseBag:
    """An open RealSense recording. ``intrinsics`` (a file) replaces the recorded intrinsics
    (its geometry; the depth scale stays the recording's); ``depth_scale`` replaces the
    recorded depth units. Use as a context manager, or call :meth:`close`.

    Attributes: ``path``, ``name`` (the file stem), ``size`` (W, H), ``intr``
    (:class:`StereoIntrinsics` at that size, ``depth_scale`` the one of the first frame),
    ``frame_times`` (bag time in ns of each matched frame), ``topics`` (the streams read).
    """

    def __init__(self, path, *, intrinsics=None, depth_scale: float | None = None):
        self.path = Path(path)
        self.name = self.path.stem
        if not self.path.is_file():
            raise ConfigError(f"{self.path}: no such RealSense recording (.bag file)")
        try:
            from rosbags.rosbag1 import Reader
        except ImportError:
            raise ConfigError(
                f"{self.path}: reading RealSense recordings (.bag) needs the optional "
                f"'rosbags' package: {INSTALL_HINT}"
            ) from None
        if depth_scale is not None and not depth_scale > 0:
            raise ConfigError(
                f"--depth-scale must be > 0 (metres per depth unit), got {depth_scale}"
            )
        self._reader = Reader(self.path)
        try:
            self._reader.open()
        except Exception as e:  # rosbags' ReaderError, but also asserts / struct / lz4 errors
            self._reader = None
            raise ConfigError(
                f"{self.path}: not a readable ROS bag ({_why(e)}); a recording that was "
                "not stopped cleanly is truncated: `rosbag reindex` may repair it, or "
                "record it again"
            ) from None
        try:
            self._index(intrinsics, depth_scale)
        except BaseException:
            self.close()
            raise

    # -- setup
    def _fail(self, msg: str) -> ConfigError:
        return ConfigError(f"{self.path}: {msg}")

    def _index(self, intrinsics, depth_scale) -> None:
        r = self._reader
        by_topic: dict[str, list] = {}
        for c in r.connections:
            by_topic.setdefault(c.topic, []).append(c)
        self._by_topic = by_topic
        streams: dict[tuple[int, str], dict[str, str]] = {}  # (device, "Infrared_1") -> topic
        for t in by_topic:
            m = _IMAGE.match(t)
            if m:
                streams.setdefault((int(m[1]), f"{m[3]}_{m[4]}"), {"topic": t, "sensor": m[2]})
        devices = sorted({d for d, _ in streams})
        have = ", ".join(sorted(by_topic)[:8]) or "no topic at all"
        if len(by_topic) > 8:
            have += f", ... ({len(by_topic)} topics)"
        if not devices:
            raise self._fail(
                "no RealSense image streams (/device_N/sensor_N/Infrared_1/image/data, "
                f"Infrared_2, Depth_0); the bag holds: {have}. Record with realsense-viewer "
                "or rs-record (bags of realsense-ros topics are not read)"
            )
        dev = next((d for d in devices if (d, "Infrared_1") in streams), devices[0])
        s = {k: v for (d, k), v in streams.items() if d == dev}
        listed = ", ".join(sorted(s))
        for key, what in (
            ("Infrared_1", "left IR stream (Infrared 1)"),
            ("Infrared_2", "right IR stream (Infrared 2)"),
        ):
            if key not in s:
                raise self._fail(
                    f"no {what}: /device_{dev}/sensor_N/{key}/image/data is not recorded "
                    f"(image streams: {listed}); record both IR streams and the depth"
                )
        depth_keys = sorted(k for k in s if k.startswith("Depth_"))
        if not depth_keys:
            raise self._fail(
                f"no depth stream (/device_{dev}/sensor_N/Depth_0/image/data; image "
                f"streams: {listed}); record the depth with both IR streams"
            )
        self._dev = dev
        self.topics = {
            "ir_l": s["Infrared_1"]["topic"],
            "ir_r": s["Infrared_2"]["topic"],
            "depth": s[depth_keys[0]]["topic"],
        }
        self._depth_stream = depth_keys[0]
        self._sensor = {
            k: s[v]["sensor"]
            for k, v in (("ir_l", "Infrared_1"), ("ir_r", "Infrared_2"), ("depth", depth_keys[0]))
        }
        for role, topic in self.topics.items():
            types = {c.msgtype for c in by_topic[topic]}
            if types != {"sensor_msgs/msg/Image"}:
                raise self._fail(
                    f"{topic} holds {', '.join(sorted(types))}, expected sensor_msgs/Image "
                    "(uncompressed frames)"
                )
        times = {
            role: np.asarray(self._times(topic), np.int64) for role, topic in self.topics.items()
        }
        for role, what in (("ir_l", "left IR"), ("ir_r", "right IR"), ("depth", "depth")):
            if times[role].size == 0:
                raise self._fail(f"the {what} stream {self.topics[role]} has no frame")
        self.frame_times, self._pairs = self._match(times)
        if not self.frame_times:
            raise self._fail(
                f"no frame with a left IR, right IR and depth image recorded together "
                f"(nearest timestamps more than {self._tol_ns / 1e6:.1f} ms apart)"
            )
        self._static_info()
        units = f"/device_{dev}/sensor_{self._sensor['depth']}/option/Depth Units/value"
        self._depth_units = self._values(units)
        self._depth_scale_override = depth_scale
        first = self.frame(0, _check=False)
        self.size = (first.ir_l.shape[1], first.ir_l.shape[0])
        self.intr = self._intrinsics(intrinsics, first.depth_scale)

    def _times(self, topic: str) -> list[int]:
        conns = self._by_topic[topic]
        idx = getattr(self._reader, "indexes", None)
        if isinstance(idx, dict) and all(c.id in idx for c in conns):
            return sorted(e.time for c in conns for e in idx[c.id])
        try:  # older/newer rosbags without the index attribute: read the messages (slower)
            return sorted(t for _, t, _ in self._reader.messages(connections=conns))
        except Exception as e:
            raise self._fail(f"{topic}: unreadable ({_why(e)}); the file looks damaged") from None

    def _match(self, times: dict[str, np.ndarray]):
        """Depth frames with the nearest left and right IR frames within the tolerance."""
        d = times["depth"]
        tol = MAX_SKEW_S * 1e9
        if d.size >= 2:
            dt = np.diff(d)
            dt = dt[dt > 0]
            if dt.size:
                tol = min(tol, 0.5 * float(np.median(dt)))
        self._tol_ns = tol
        near = {}
        for role in ("ir_l", "ir_r"):
            t = times[role]
            j = (
                np.clip(np.searchsorted(t, d), 1, max(t.size - 1, 1))
                if t.size > 1
                else np.zeros(d.size, int)
            )
            if t.size > 1:
                j = np.where(np.abs(t[j - 1] - d) <= np.abs(t[j] - d), j - 1, j)
            near[role] = t[j]
        ok = (np.abs(near["ir_l"] - d) <= tol) & (np.abs(near["ir_r"] - d) <= tol)
        pairs = [
            {"depth": int(d[i]), "ir_l": int(near["ir_l"][i]), "ir_r": int(near["ir_r"][i])}
            for i in np.flatnonzero(ok)
        ]
        return [p["depth"] for p in pairs], pairs

    def _messages(self, topic: str, start: int | None = None, stop: int | None = None):
        conns = self._by_topic.get(topic)
        if not conns:
            return []
        try:
            msgs = self._reader.messages(connections=conns, start=start, stop=stop)
            return [(t, raw) for _, t, raw in msgs]
        except Exception as e:
            raise self._fail(
                f"{topic}: unreadable message ({_why(e)}); the file looks damaged "
                "(truncated or corrupt)"
            ) from None

    def _values(self, topic: str) -> list[tuple[int, float]]:
        out = []
        for t, raw in self._messages(topic):
            try:
                out.append((t, _parse_float32(raw)))
            except ValueError as e:
                raise self._fail(f"{topic}: malformed std_msgs/Float32 ({e})") from None
        return out

    def _static_info(self) -> None:
        """camera_info of the left IR (else the depth) and the IR extrinsics."""
        dev = self._dev

        def stream_topic(role, stream, tail):
            return f"/device_{dev}/sensor_{self._sensor[role]}/{stream}/{tail}"

        self._info = {}
        for key, topic in (
            ("ir_l", stream_topic("ir_l", "Infrared_1", "info/camera_info")),
            ("depth", stream_topic("depth", self._depth_stream, "info/camera_info")),
            ("ir_r", stream_topic("ir_r", "Infrared_2", "info/camera_info")),
        ):
            msgs = self._messages(topic)
            if msgs:
                try:
                    self._info[key] = (topic, _parse_camera_info(msgs[-1][1]))
                except ValueError as e:
                    raise self._fail(f"{topic}: malformed sensor_msgs/CameraInfo ({e})") from None
        self._tf = {}
        for role, stream in (("ir_l", "Infrared_1"), ("ir_r", "Infrared_2")):
            prefix = stream_topic(role, stream, "tf/")
            for topic in sorted(t for t in self._by_topic if t.startswith(prefix)):
                msgs = self._messages(topic)
                if msgs:
                    try:
                        self._tf[role] = (
                            topic,
                            topic[len(prefix) :],
                            _parse_transform(msgs[-1][1]),
                        )
                    except ValueError as e:
                        raise self._fail(
                            f"{topic}: malformed geometry_msgs/Transform ({e})"
                        ) from None
                    break

    def _baseline(self) -> tuple[float, str]:
        if "ir_r" in self._tf:
            topic, ref, (R2, t2) = self._tf["ir_r"]
            src = topic
            if "ir_l" in self._tf and self._tf["ir_l"][1] == ref:
                _, _, (R1, t1) = self._tf["ir_l"]
                t = t2 - R2 @ R1.T @ t1  # Infrared 1 -> Infrared 2
                src += f" with {self._tf['ir_l'][0]}"
            else:  # the reference stream is the depth = left IR camera (D400)
                t = t2
            return float(-t[0]), src
        if "ir_r" in self._info:
            topic, ci = self._info["ir_r"]
            P = ci["P"]
            if P[0] > 0 and P[3] != 0:
                return float(-P[3] / P[0]), f"{topic} P"
        raise self._fail(
            f"no stereo baseline: no Infrared 1 -> Infrared 2 extrinsic "
            f"(/device_{self._dev}/sensor_{self._sensor['ir_r']}/Infrared_2/tf/0) and no "
            "P[3] in the Infrared_2 camera_info; pass --intrinsics FILE (JSON/YAML with "
            "the baseline, or saved `rs-enumerate-devices -c` output)"
        )

    def _intrinsics(self, intrinsics, scale: float) -> StereoIntrinsics:
        w, h = self.size
        if intrinsics is not None:
            intr = load_intrinsics(intrinsics, w, h, exact=True)
            return replace(intr, depth_scale=scale)
        entry = self._info.get("ir_l") or self._info.get("depth")
        K = entry[1]["K"] if entry else None
        if entry is None or not (K[0] > 0 and K[4] > 0):
            why = (
                "no camera_info"
                if entry is None
                else f"{entry[0]} has no focal length (K is {list(K)})"
            )
            want = f"/device_{self._dev}/sensor_{self._sensor['ir_l']}/Infrared_1/info/camera_info"
            raise self._fail(
                f"missing intrinsics: {why} for the left IR ({want}) or the depth "
                "stream; pass --intrinsics FILE"
            )
        topic, ci = entry
        if (ci["width"], ci["height"]) != (w, h):
            raise self._fail(
                f"{topic} is for {ci['width']}x{ci['height']}, but the recorded images are {w}x{h}"
            )
        base, bsrc = self._baseline()
        if not 0 < base < 1.0:
            raise self._fail(
                f"stereo baseline from {bsrc} is {base} m; expected 0 < b < 1 m (the right "
                "IR camera at +x of the left)"
            )
        return StereoIntrinsics(
            width=w,
            height=h,
            fx=float(K[0]),
            fy=float(K[4]),
            cx=float(K[2]),
            cy=float(K[5]),
            baseline=base,
            depth_scale=scale,
            source=f"{self.path} [{topic}; baseline {bsrc}]",
        )

    # -- frames
    def __len__(self) -> int:
        return len(self.frame_times)

    def select(self, max_frames: int | None = DEFAULT_MAX_FRAMES) -> list[int]:
        """Indices of ``max_frames`` matched frames evenly spaced over the recording (first and
        last included); all of them when there are not more (or ``max_frames`` is None)."""
        n = len(self)
        if max_frames is None or n <= max_frames:
            return list(range(n))
        if max_frames < 1:
            raise ConfigError(f"frames per recording must be >= 1, got {max_frames}")
        return sorted({int(round(x)) for x in np.linspace(0, n - 1, max_frames)})

    def _scale_at(self, t: int, image_units: float) -> float:
        if self._depth_scale_override is not None:
            return float(self._depth_scale_override)
        if self._depth_units:
            before = [v for ts, v in self._depth_units if ts <= t]
            v = before[-1] if before else self._depth_units[0][1]
            if v > 0:
                return v
        if image_units > 0 and np.isfinite(image_units):
            return float(image_units)
        return DEFAULT_DEPTH_SCALE

    def _image(self, role: str, t: int, index: int) -> _Image:
        topic = self.topics[role]
        msgs = self._messages(topic, start=t, stop=t + 1)
        if not msgs:
            raise self._fail(
                f"{topic}: no message at {t} ns (frame {index}); the index looks damaged"
            )
        try:
            return _parse_image(msgs[0][1])
        except ValueError as e:
            raise self._fail(
                f"{topic}: malformed sensor_msgs/Image in frame {index} ({e})"
            ) from None

    def _array(self, img: _Image, role: str, index: int) -> np.ndarray:
        topic = self.topics[role]
        enc = img.encoding.lower()
        if role == "depth":
            if enc not in _MONO16:
                raise self._fail(
                    f"{topic}: depth encoding {img.encoding!r}; expected Z16 (mono16 / 16UC1)"
                )
            bpp, dt = 2, np.dtype(">u2" if img.bigendian else "<u2")
        else:
            if enc in _MONO16:
                raise self._fail(
                    f"{topic}: IR recorded as 16-bit ({img.encoding}, Y16); record "
                    "Infrared 1 and 2 as Y8 (the default format)"
                )
            if enc not in _MONO8:
                raise self._fail(
                    f"{topic}: IR encoding {img.encoding!r}; expected 8-bit grey (Y8: 8UC1 / mono8)"
                )
            bpp, dt = 1, np.dtype(np.uint8)
        w, h, step = img.width, img.height, img.step
        if w < 1 or h < 1 or step < w * bpp or len(img.data) < step * h:
            raise self._fail(
                f"{topic}: frame {index} is {w}x{h} with row step {step} but holds "
                f"{len(img.data)} bytes; the message is damaged"
            )
        rows = np.frombuffer(img.data, np.uint8, count=step * h).reshape(h, step)[:, : w * bpp]
        return np.ascontiguousarray(rows).view(dt).reshape(h, w).astype(dt.newbyteorder("="))

    def frame(self, index: int, _check: bool = True) -> BagFrame:
        """The matched frame ``index`` (0 .. len - 1): images, depth in metres."""
        n = len(self)
        if not 0 <= index < n:
            raise self._fail(
                f"frame {index} out of range: the recording has {n} frame(s) with a "
                f"left IR, right IR and depth image (0..{n - 1})"
            )
        p = self._pairs[index]
        ir_l = self._array(self._image("ir_l", p["ir_l"], index), "ir_l", index)
        ir_r = self._array(self._image("ir_r", p["ir_r"], index), "ir_r", index)
        dimg = self._image("depth", p["depth"], index)
        raw = self._array(dimg, "depth", index)
        if ir_r.shape != ir_l.shape:
            raise self._fail(
                f"frame {index}: right IR is {ir_r.shape[1]}x{ir_r.shape[0]} but the left "
                f"IR is {ir_l.shape[1]}x{ir_l.shape[0]}; a rectified pair has one size"
            )
        if raw.shape != ir_l.shape:
            raise self._fail(
                f"frame {index}: depth is {raw.shape[1]}x{raw.shape[0]} but the IR images are "
                f"{ir_l.shape[1]}x{ir_l.shape[0]}; record the depth and IR streams at one "
                "resolution (the depth is then registered to the left IR camera)"
            )
        if _check and (ir_l.shape[1], ir_l.shape[0]) != self.size:
            raise self._fail(
                f"frame {index} is {ir_l.shape[1]}x{ir_l.shape[0]}, the recording's first "
                f"frame {self.size[0]}x{self.size[1]}; the stream mode changed mid-recording"
            )
        scale = self._scale_at(p["depth"], dimg.depth_units)
        depth = (raw.astype(np.float32) * np.float32(scale)).astype(np.float32)
        return BagFrame(
            index=index,
            time_ns=p["depth"],
            ir_l=ir_l,
            ir_r=ir_r,
            depth_raw=raw,
            depth=depth,
            depth_scale=scale,
        )

    def close(self) -> None:
        if getattr(self, "_reader", None) is not None:
            try:
                self._reader.close()
            except Exception:
                pass
            self._reader = None

    def __enter__(self) -> "RealSenseBag":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _why(e: BaseException) -> str:
    text = str(e).strip()
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def read_bag(
    path,
    *,
    max_frames: int | None = DEFAULT_MAX_FRAMES,
    intrinsics=None,
    depth_scale: float | None = None,
) -> tuple[StereoIntrinsics, list[BagFrame]]:
    """The intrinsics and the :meth:`RealSenseBag.select`-ed frames of one recording."""
    with RealSenseBag(path, intrinsics=intrinsics, depth_scale=depth_scale) as bag:
        return bag.intr, [bag.frame(i) for i in bag.select(max_frames)]
