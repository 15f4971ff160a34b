"""SynthBagWriter / SynthBagReader: a bag written here, read by rosbags, rclpy and our reader."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML

from fivesix_tracking.bag import (
    BagReadError,
    BagWriteError,
    CameraTopics,
    SynthBagReader,
    SynthBagWriter,
    image_array,
    open_bag,
    topics,
)
from fivesix_tracking.camera import Intrinsics, deproject
from fivesix_tracking.frames import CameraFrame, StreamTime
from fivesix_tracking.pointcloud import pack_organised

# rosidl's lark import warns on Python 3.11; not ours
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")

TS = get_typestore(Stores.ROS2_JAZZY)
H, W = 12, 16
INTR = {
    "kinect2_1": Intrinsics(fx=20.0, fy=21.0, cx=7.5, cy=5.5, width=W, height=H),
    "kinect2_3": Intrinsics(fx=19.0, fy=19.5, cx=8.0, cy=6.0, width=W, height=H),
}
T0 = 1_700_000_000_123_456_789


def _frame(camera: str, i: int, rng: np.random.Generator, **drop: bool) -> CameraFrame:
    intr = INTR[camera]
    depth = rng.integers(500, 4500, (H, W)).astype(np.uint16)
    depth[rng.random((H, W)) < 0.25] = 0
    color = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    labels = rng.integers(0, 9, (H, W), dtype=np.uint8)
    base = T0 + i * 200_000_000 + (7_000_000 if camera == "kinect2_3" else 0)
    depth_t = StreamTime(base, base + 3_000_000)
    color_t = StreamTime(base + 25_000_000, base + 29_000_000)
    points_t = StreamTime(base + 1_000, base + 4_000_000)
    return CameraFrame(
        camera=camera,
        intrinsics=intr,
        depth=depth,
        color=color,
        labels=labels,
        depth_time=None if drop.get("depth") else depth_t,
        color_time=None if drop.get("color") else color_t,
        points_time=None if drop.get("points") else points_t,
    )


@pytest.fixture
def frames() -> list[CameraFrame]:
    rng = np.random.default_rng(42)
    out = []
    for cam in ("kinect2_1", "kinect2_3"):
        out += [
            _frame(cam, 0, rng),
            _frame(cam, 1, rng, color=True),
            _frame(cam, 2, rng, points=True),
        ]
    out.append(_frame("kinect2_1", 3, rng, depth=True))  # colour + points without depth
    return out


def _expected(frames: list[CameraFrame], points: bool = True) -> dict[str, list[dict[str, Any]]]:
    """topic -> [{type, time, frame, ...}] in write order."""
    exp: dict[str, list[dict[str, Any]]] = {}
    for f in frames:
        t = CameraTopics.for_camera(f.camera)
        rows = []
        if f.depth_time:
            rows += [
                (t.depth, "sensor_msgs/msg/Image", f.depth_time, "16UC1", f.depth),
                (t.camera_info, "sensor_msgs/msg/CameraInfo", f.depth_time, None, f.intrinsics),
                (t.labels, "sensor_msgs/msg/Image", f.depth_time, "mono8", f.labels),
            ]
        if f.color_time:
            rows.append((t.color, "sensor_msgs/msg/Image", f.color_time, "bgr8", f.color))
        if points and f.points_time:
            cloud = deproject(f.depth, f.intrinsics)
            rows.append((t.points, "sensor_msgs/msg/PointCloud2", f.points_time, None, (cloud, f)))
        for topic, msgtype, time, enc, value in rows:
            exp.setdefault(topic, []).append(
                {"type": msgtype, "time": time, "enc": enc, "value": value, "frame": f}
            )
    return exp


def _write(path: Path, frames: list[CameraFrame], **kw: Any) -> Path:
    with SynthBagWriter(path, **kw) as bag:
        for f in frames:
            bag.write_frame(f)
    return path


def _metadata(path: Path) -> dict[str, Any]:
    meta = YAML(typ="safe").load((path / "metadata.yaml").read_text())
    return meta["rosbag2_bagfile_information"]


def _stamp_ns(header: Any) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _check_decoded(msg: Any, e: dict[str, Any]) -> None:
    """Field-by-field check of a decoded message (rosbags' or rclpy's) against what was written."""
    f: CameraFrame = e["frame"]
    assert _stamp_ns(msg.header) == e["time"].stamp_ns
    assert msg.header.frame_id == f.frame_id == f"{f.camera}_ir_optical_frame"
    data = np.frombuffer(bytes(msg.data), np.uint8) if hasattr(msg, "data") else None
    if e["type"] == "sensor_msgs/msg/Image":
        arr: np.ndarray = e["value"]
        assert msg.encoding == e["enc"]
        assert (msg.height, msg.width) == (H, W)
        assert msg.is_bigendian == 0
        bpp = {"16UC1": 2, "mono8": 1, "bgr8": 3}[e["enc"]]
        assert msg.step == W * bpp
        assert data.size == H * W * bpp
        assert data.tobytes() == arr.astype(arr.dtype.newbyteorder("<")).tobytes()
    elif e["type"] == "sensor_msgs/msg/CameraInfo":
        intr: Intrinsics = e["value"]
        assert (msg.height, msg.width) == (intr.height, intr.width)
        assert msg.distortion_model == "plumb_bob"
        np.testing.assert_array_equal(np.asarray(msg.d), np.zeros(5))
        np.testing.assert_array_equal(np.asarray(msg.k).reshape(3, 3), intr.K)
        np.testing.assert_array_equal(np.asarray(msg.r).reshape(3, 3), np.eye(3))
        np.testing.assert_array_equal(
            np.asarray(msg.p).reshape(3, 4), np.hstack([intr.K, np.zeros((3, 1))])
        )
    else:
        cloud, frame = e["value"]
        assert (msg.height, msg.width) == (H, W)
        assert [(x.name, x.offset, x.datatype, x.count) for x in msg.fields] == [
            ("x", 0, 7, 1),
            ("y", 4, 7, 1),
            ("z", 8, 7, 1),
            ("rgb", 16, 7, 1),
        ]
        assert msg.point_step == 32 and msg.row_step == 32 * W
        assert not msg.is_dense and not msg.is_bigendian
        assert data.size == H * W * 32
        assert data.tobytes() == pack_organised(cloud, frame.color)
        xyz = data.view("<f4").reshape(H, W, 8)[..., :3]
        np.testing.assert_array_equal(np.isnan(xyz[..., 0]), frame.depth == 0)
        np.testing.assert_array_equal(xyz, cloud)


def test_round_trip_rosbags_reader(tmp_path: Path, frames: list[CameraFrame]) -> None:
    path = _write(tmp_path / "bag", frames)
    exp = _expected(frames)
    seen: dict[str, list[int]] = {}
    with Reader(path) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {
            k: v[0]["type"] for k, v in exp.items()
        }
        last = -1
        for conn, log_ns, raw in reader.messages():
            assert log_ns >= last  # log-time order
            last = log_ns
            i = len(seen.setdefault(conn.topic, []))
            e = exp[conn.topic][i]
            assert conn.msgtype == e["type"]
            assert log_ns == e["time"].recv_ns
            msg = TS.deserialize_cdr(raw, conn.msgtype)
            _check_decoded(msg, e)
            seen[conn.topic].append(_stamp_ns(msg.header))
    assert {k: len(v) for k, v in seen.items()} == {k: len(v) for k, v in exp.items()}
    for topic, stamps in seen.items():
        assert stamps == sorted(stamps), topic
    # dropped streams: kinect2_1 has 3 depth frames, 3 colour (one dropped, one depth-less
    # frame), 3 clouds (one dropped)
    assert len(seen["/kinect2_1/sd/image_depth_rect"]) == 3
    assert len(seen["/kinect2_1/sd/image_color_rect"]) == 3
    assert len(seen["/kinect2_1/sd/points"]) == 3
    assert len(seen["/kinect2_3/sd/image_color_rect"]) == 2
    assert len(seen["/kinect2_3/sd/points"]) == 2


def test_rclpy_decodes_every_message(
    tmp_path: Path, frames: list[CameraFrame], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))
    pytest.importorskip("rclpy")
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import CameraInfo, Image, PointCloud2

    classes = {
        "sensor_msgs/msg/Image": Image,
        "sensor_msgs/msg/CameraInfo": CameraInfo,
        "sensor_msgs/msg/PointCloud2": PointCloud2,
    }
    path = _write(tmp_path / "bag", frames)
    exp = _expected(frames)
    n = 0
    counters: dict[str, int] = {}
    with Reader(path) as reader:
        for conn, _log_ns, raw in reader.messages():
            i = counters.get(conn.topic, 0)
            counters[conn.topic] = i + 1
            msg = deserialize_message(bytes(raw), classes[conn.msgtype])
            _check_decoded(msg, exp[conn.topic][i])
            n += 1
    assert n == sum(len(v) for v in exp.values())


def test_qos_is_rclpy_sensor_data(
    tmp_path: Path, frames: list[CameraFrame], monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _write(tmp_path / "bag", frames)
    meta = _metadata(path)
    by_topic = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    qos = by_topic["/kinect2_1/sd/image_depth_rect"]["topic_metadata"]["offered_qos_profiles"]
    assert isinstance(qos, list) and len(qos) == 1  # version 9: a list of dicts, not a string
    assert qos[0]["history"] == "keep_last"
    assert qos[0]["depth"] == 5
    assert qos[0]["reliability"] == "best_effort"
    assert qos[0]["durability"] == "volatile"
    gt = by_topic["/groundtruth/kinect2_1/labels"]["topic_metadata"]["offered_qos_profiles"][0]
    assert gt["reliability"] == "reliable"
    with Reader(path) as reader:
        conn = next(c for c in reader.connections if c.topic.endswith("sd/points"))
        (q,) = conn.ext.offered_qos_profiles
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))
    rclpy_qos = pytest.importorskip("rclpy.qos")
    ref = rclpy_qos.qos_profile_sensor_data
    assert q.history.value == ref.history.value
    assert q.depth == ref.depth
    assert q.reliability.value == ref.reliability.value
    assert q.durability.value == ref.durability.value
    assert q.liveliness.value == ref.liveliness.value
    assert q.deadline.sec * 10**9 + q.deadline.nsec == ref.deadline.nanoseconds


def test_metadata_storage_counts_and_compression(
    tmp_path: Path, frames: list[CameraFrame]
) -> None:
    path = _write(tmp_path / "bag", frames, custom_data={"scenario": "unit"})
    exp = _expected(frames)
    meta = _metadata(path)
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["bag.mcap"]
    assert meta["message_count"] == sum(len(v) for v in exp.values())
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]
    }
    assert counts == {k: len(v) for k, v in exp.items()}
    assert all(
        t["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
        for t in meta["topics_with_message_count"]
    )
    assert meta["custom_data"] == {"scenario": "unit"}
    assert meta["starting_time"]["nanoseconds_since_epoch"] == min(
        e["time"].recv_ns for v in exp.values() for e in v
    )
    # storage-level (mcap chunk) compression: metadata shows none, the chunks say zstd
    assert meta["compression_mode"] == "" and meta["compression_format"] == ""
    blob = (path / "bag.mcap").read_bytes()
    assert blob.startswith(b"\x89MCAP0\r\n")
    assert b"\x04\x00\x00\x00zstd" in blob
    plain = _write(tmp_path / "plain", frames, compress=False)
    assert b"\x04\x00\x00\x00zstd" not in (plain / "plain.mcap").read_bytes()
    assert topics(plain) == topics(path)


def test_our_reader(tmp_path: Path, frames: list[CameraFrame]) -> None:
    path = _write(tmp_path / "bag", frames)
    exp = _expected(frames)
    assert topics(path) == {k: (v[0]["type"], len(v)) for k, v in exp.items()}
    seen: dict[str, int] = {}
    last = -1
    with open_bag(path) as bag:
        assert bag.message_count == sum(len(v) for v in exp.values())
        for rec in bag.messages():
            topic, log_ns, stamp_ns, msgtype, payload = rec
            assert log_ns >= last
            last = log_ns
            i = seen.get(topic, 0)
            seen[topic] = i + 1
            e = exp[topic][i]
            assert msgtype == e["type"]
            assert log_ns == e["time"].recv_ns and stamp_ns == e["time"].stamp_ns
            if e["type"] == "sensor_msgs/msg/Image":
                assert payload.dtype == e["value"].dtype and payload.shape == e["value"].shape
                np.testing.assert_array_equal(payload, e["value"])
            elif e["type"] == "sensor_msgs/msg/CameraInfo":
                assert payload == e["value"]
            else:
                cloud, _ = e["value"]
                assert payload.shape == (H, W, 3) and payload.dtype == np.float32
                np.testing.assert_array_equal(payload, cloud)
        want = ["/kinect2_3/sd/points", "/kinect2_1/sd/camera_info"]
        recs = list(bag.messages(want))
        assert {r.topic for r in recs} == set(want)
        assert len(recs) == len(exp[want[0]]) + len(exp[want[1]])
        assert [r.log_ns for r in recs] == sorted(r.log_ns for r in recs)
        raws = list(bag.raw_messages("/kinect2_1/sd/image_depth_rect"))
        assert len(raws) == 3 and all(isinstance(r.data, (bytes, memoryview)) for r in raws)
        with pytest.raises(BagReadError, match="/nope"):
            list(bag.messages(["/nope"]))
    assert seen == {k: len(v) for k, v in exp.items()}


def test_no_points_leaves_topic_out(tmp_path: Path, frames: list[CameraFrame]) -> None:
    path = _write(tmp_path / "bag", frames, points=False)
    names = topics(path)
    assert not any(t.endswith("/sd/points") for t in names)
    assert names == {k: (v[0]["type"], len(v)) for k, v in _expected(frames, points=False).items()}


def test_full_sd_frame(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    intr = Intrinsics(fx=365.0, fy=365.0, cx=256.0, cy=212.0)
    depth = rng.integers(0, 4500, (424, 512)).astype(np.uint16)
    t = StreamTime(T0, T0 + 1)
    frame = CameraFrame(
        "kinect2_2",
        intr,
        depth,
        rng.integers(0, 256, (424, 512, 3), dtype=np.uint8),
        np.zeros((424, 512), np.uint8),
        t,
        t,
        t,
    )
    path = _write(tmp_path / "bag", [frame])
    with SynthBagReader(path) as bag:
        got = {r.topic: r.payload for r in bag.messages()}
    assert got["/kinect2_2/sd/image_depth_rect"].shape == (424, 512)
    assert got["/kinect2_2/sd/image_color_rect"].shape == (424, 512, 3)
    assert got["/kinect2_2/sd/points"].shape == (424, 512, 3)
    assert got["/kinect2_2/sd/camera_info"] == intr
    with Reader(path) as reader:
        conn, _, raw = next(reader.messages([c for c in reader.connections if "depth" in c.topic]))
        msg = TS.deserialize_cdr(raw, conn.msgtype)
        assert msg.step == 1024 and msg.is_bigendian == 0


# ------------------------------------------------------------------ errors
def test_existing_output(tmp_path: Path, frames: list[CameraFrame]) -> None:
    full = tmp_path / "full"
    full.mkdir()
    (full / "something").write_text("x")
    with pytest.raises(BagWriteError, match=str(full)):
        SynthBagWriter(full).open()
    a_file = tmp_path / "file"
    a_file.write_text("x")
    with pytest.raises(BagWriteError, match=str(a_file)):
        with SynthBagWriter(a_file):
            pass
    empty = tmp_path / "empty"
    empty.mkdir()
    _write(empty, frames[:1])  # an empty directory is fine
    assert (empty / "metadata.yaml").exists()


def test_writer_misuse(tmp_path: Path, frames: list[CameraFrame]) -> None:
    w = SynthBagWriter(tmp_path / "bag")
    with pytest.raises(BagWriteError, match="not open"):
        w.write_frame(frames[0])
    with w:
        f = frames[0]
        bad = CameraFrame(f.camera, f.intrinsics, f.depth.astype(np.int32), f.color, f.labels,
                          f.depth_time, f.color_time, f.points_time)
        with pytest.raises(BagWriteError, match="image_depth_rect.*uint16"):
            w.write_frame(bad)
        neg = CameraFrame(f.camera, f.intrinsics, f.depth, f.color, f.labels,
                          StreamTime(-1, 0), None, None)
        with pytest.raises(BagWriteError, match="out of range"):
            w.write_frame(neg)
        assert w.write_frame(f) == 5
    with pytest.raises(BagWriteError, match="not open"):
        w.write_frame(frames[0])
    assert topics(tmp_path / "bag")["/kinect2_1/sd/points"] == ("sensor_msgs/msg/PointCloud2", 1)


def test_exception_aborts(tmp_path: Path, frames: list[CameraFrame]) -> None:
    path = tmp_path / "bag"
    with pytest.raises(ZeroDivisionError):
        with SynthBagWriter(path) as bag:
            bag.write_frame(frames[0])
            1 / 0  # noqa: B018
    assert not (path / "metadata.yaml").exists()
    with pytest.raises(BagReadError, match=str(path)):
        SynthBagReader(path).open()


def test_missing_and_unreadable_bag(tmp_path: Path) -> None:
    missing = tmp_path / "missing"
    with pytest.raises(BagReadError, match=str(missing)):
        with open_bag(missing):
            pass
    with pytest.raises(BagReadError, match=str(missing)):
        topics(missing)
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "metadata.yaml").write_text("not: [a bag")
    with pytest.raises(BagReadError, match=str(junk)):
        topics(junk)


def test_unsupported_encoding_names_topic(tmp_path: Path) -> None:
    path = tmp_path / "yuv"
    Image = TS.types["sensor_msgs/msg/Image"]
    Header = TS.types["std_msgs/msg/Header"]
    Time = TS.types["builtin_interfaces/msg/Time"]
    msg = Image(header=Header(stamp=Time(sec=1, nanosec=0), frame_id="f"), height=2, width=2,
                encoding="yuv422", is_bigendian=0, step=4, data=np.zeros(8, np.uint8))
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/cam/odd", "sensor_msgs/msg/Image", typestore=TS)
        w.write(conn, 5, TS.serialize_cdr(msg, "sensor_msgs/msg/Image"))
    with open_bag(path) as bag:
        with pytest.raises(BagReadError, match="/cam/odd.*yuv422"):
            list(bag.messages())
        (raw,) = bag.raw_messages()  # raw access still works
        assert raw.topic == "/cam/odd" and raw.log_ns == 5


def test_image_array_variants() -> None:
    arr = np.arange(12, dtype=np.uint16).reshape(3, 4) * 1000
    padded = np.zeros((3, 10), np.uint8)  # step 10 > 8: two bytes of row padding
    padded[:, :8] = arr.astype(">u2").view(np.uint8)
    msg = SimpleNamespace(height=3, width=4, encoding="16UC1", is_bigendian=1, step=10,
                          data=padded.reshape(-1))
    out = image_array(msg)
    assert out.dtype == np.uint16 and out.dtype.isnative
    np.testing.assert_array_equal(out, arr)
    rgb = np.arange(24, dtype=np.uint8).reshape(2, 4, 3)
    msg = SimpleNamespace(height=2, width=4, encoding="rgb8", is_bigendian=0, step=12,
                          data=rgb.tobytes())
    np.testing.assert_array_equal(image_array(msg), rgb[..., ::-1])  # returned as bgr
    short = SimpleNamespace(height=2, width=4, encoding="mono8", is_bigendian=0, step=4,
                            data=b"\0" * 7)
    with pytest.raises(BagReadError, match="/t"):
        image_array(short, "/t")
    one = image_array(SimpleNamespace(height=1, width=1, encoding="mono8", is_bigendian=0,
                                      step=1, data=b"\x07"))
    assert one.shape == (1, 1) and one.dtype == np.uint8 and one[0, 0] == 7


def test_compressed_layout_written_and_read_back(tmp_path: Path, frames: list[CameraFrame]) -> None:
    """``compressed=True``: depth and colour as image_transport records them (CompressedImage on
    .../compressedDepth and .../compressed); the reader decodes them: depth identical, colour
    within JPEG's loss; camera_info, points and ground truth as in the raw layout."""
    path = _write(tmp_path / "compressed", frames, compressed=True)
    raw_path = _write(tmp_path / "raw", frames)
    with open_bag(path) as bag:
        types = {t: ty for t, (ty, _) in bag.topics.items()}
        got = {}
        for rec in bag.messages():
            got.setdefault(rec.topic, []).append(rec)
    assert types["/kinect2_1/sd/image_depth_rect/compressedDepth"] == "sensor_msgs/msg/CompressedImage"
    assert types["/kinect2_1/sd/image_color_rect/compressed"] == "sensor_msgs/msg/CompressedImage"
    assert "/kinect2_1/sd/image_depth_rect" not in types and "/kinect2_1/sd/image_color_rect" not in types
    with open_bag(raw_path) as bag:
        raw_types = bag.topics
        want = {rec.topic: rec for rec in bag.messages()}  # the last of each topic
    renamed = {t.replace("/compressedDepth", "").replace("/compressed", "") for t in types}
    assert renamed == set(raw_types)
    for t, recs in got.items():
        base = t.replace("/compressedDepth", "").replace("/compressed", "")
        assert len(recs) == raw_types[base][1], t
        last, ref = recs[-1], want[base]
        assert (last.log_ns, last.stamp_ns) == (ref.log_ns, ref.stamp_ns), t
        if t.endswith("/compressedDepth") or base == t and isinstance(ref.payload, np.ndarray):
            np.testing.assert_array_equal(last.payload, ref.payload, err_msg=t)  # lossless
        elif t.endswith("/compressed"):
            assert last.payload.shape == ref.payload.shape and last.payload.dtype == np.uint8
    with Reader(path) as r:  # the format strings as image_transport writes them
        fmts = {c.topic: TS.deserialize_cdr(raw, c.msgtype).format for c, _, raw in r.messages()
                if c.msgtype == "sensor_msgs/msg/CompressedImage"}
    assert fmts["/kinect2_3/sd/image_depth_rect/compressedDepth"] == "16UC1; compressedDepth png"
    assert fmts["/kinect2_3/sd/image_color_rect/compressed"] == "bgr8; jpeg compressed bgr8"


def test_undecodable_compressed_image_names_topic(tmp_path: Path) -> None:
    path = tmp_path / "bad_png"
    CompressedImage = TS.types["sensor_msgs/msg/CompressedImage"]
    Header = TS.types["std_msgs/msg/Header"]
    Time = TS.types["builtin_interfaces/msg/Time"]
    msg = CompressedImage(header=Header(stamp=Time(sec=1, nanosec=0), frame_id="f"),
                          format="16UC1; compressedDepth png", data=np.zeros(8, np.uint8))
    topic = "/kinect2_1/sd/image_depth_rect/compressedDepth"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection(topic, "sensor_msgs/msg/CompressedImage", typestore=TS)
        w.write(conn, 5, TS.serialize_cdr(msg, "sensor_msgs/msg/CompressedImage"))
    with open_bag(path) as bag:
        with pytest.raises(BagReadError, match=f"^{topic}: format '16UC1; compressedDepth png': truncated: 8 bytes"):
            list(bag.messages())
