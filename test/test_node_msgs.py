"""nodes/msgs.py: numpy <-> rclpy message round trips (through rclpy's own serialiser) and the
one-line errors a node logs when it drops a bad message; nodes/qos.py's topic rule."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.qos import ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2, PointField
from geometry_msgs.msg import PoseArray

from fivesix_tracking.camera import Intrinsics
from fivesix_tracking.joints import JOINT_NAMES
from fivesix_tracking.nodes import msgs
from fivesix_tracking.nodes.msgs import MessageError
from fivesix_tracking.nodes.qos import qos_for_topic
from fivesix_tracking.pointcloud import organised_fields

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")

STAMP = 1_767_225_600_123_456_789
TOPIC = "/kinect2_1/sd/image_depth_rect"


def wire(msg):
    """The message after a trip through CDR, as a subscriber gets it."""
    return deserialize_message(serialize_message(msg), type(msg))


# ----------------------------------------------------------------------------- stamps
def test_stamp_round_trip_and_range():
    t = msgs.ns_to_stamp(STAMP)
    assert (t.sec, t.nanosec) == (1_767_225_600, 123_456_789)
    assert msgs.stamp_to_ns(t) == STAMP
    assert msgs.header_ns(wire(msgs.array_to_image(np.zeros((2, 2), np.uint8), "mono8", STAMP, "f"))) == STAMP
    with pytest.raises(MessageError, match=r"/t: stamp -1 ns out of range"):
        msgs.ns_to_stamp(-1, "/t")
    with pytest.raises(MessageError, match="out of range"):
        msgs.ns_to_stamp(2**31 * 10**9)


# ----------------------------------------------------------------------------- images
@pytest.mark.parametrize("encoding,dtype,shape", [
    ("16UC1", np.uint16, (424, 512)),
    ("mono16", np.uint16, (5, 7)),
    ("mono8", np.uint8, (424, 512)),
    ("8UC1", np.uint8, (3, 4)),
    ("bgr8", np.uint8, (424, 512, 3)),
    ("8UC3", np.uint8, (2, 3, 3)),
])
def test_image_round_trip(encoding, dtype, shape):
    rng = np.random.default_rng(1)
    arr = rng.integers(0, np.iinfo(dtype).max, size=shape, dtype=dtype)
    msg = msgs.array_to_image(arr, encoding, STAMP, "kinect2_1_ir_optical_frame", TOPIC)
    assert isinstance(msg.data, (bytes, bytearray)) or type(msg.data).__name__ == "array"
    assert msg.step == shape[1] * (shape[2] if len(shape) == 3 else 1) * np.dtype(dtype).itemsize
    got = msgs.image_to_array(wire(msg), TOPIC)
    assert got.dtype == dtype and got.shape == shape
    np.testing.assert_array_equal(got, arr)
    assert msg.header.frame_id == "kinect2_1_ir_optical_frame"


def test_image_rgb8_reads_as_bgr_and_honours_padding_and_byte_order():
    bgr = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    m = Image(height=2, width=3, encoding="rgb8", step=3 * 3 + 3)  # 3 bytes of row padding
    rows = [np.concatenate([bgr[r, :, ::-1].reshape(-1), np.zeros(3, np.uint8)]) for r in range(2)]
    m.data = np.concatenate(rows).tobytes()
    np.testing.assert_array_equal(msgs.image_to_array(m), bgr)

    depth = np.array([[1, 2, 3], [400, 500, 65535]], dtype=np.uint16)
    big = Image(height=2, width=3, encoding="16UC1", is_bigendian=1, step=6)
    big.data = depth.astype(">u2").tobytes()
    np.testing.assert_array_equal(msgs.image_to_array(big), depth)


def test_image_errors_name_topic_encoding_and_size():
    good = msgs.array_to_image(np.zeros((424, 512), np.uint16), "16UC1", STAMP, "f", TOPIC)
    with pytest.raises(MessageError, match=rf"^{TOPIC}: image encoding '16UC1' not accepted \(expected bgr8\)"):
        msgs.image_to_array(good, TOPIC, encodings=("bgr8",))
    with pytest.raises(MessageError, match=rf"^{TOPIC}: 16UC1 image is 512x424, expected 640x480"):
        msgs.image_to_array(good, TOPIC, shape=(480, 640))
    weird = Image(height=1, width=1, encoding="32FC1", step=4, data=b"\0" * 4)
    with pytest.raises(MessageError, match="'32FC1' not accepted"):
        msgs.image_to_array(weird, TOPIC)
    truncated = wire(good)
    truncated.data = bytes(truncated.data)[:-1]
    with pytest.raises(MessageError, match=rf"^{TOPIC}: 16UC1 image 512x424 needs step >= 1024 and 434176 bytes, "
                                           r"got step 1024 and 434175 bytes"):
        msgs.image_to_array(truncated, TOPIC)
    colour = wire(msgs.array_to_image(np.zeros((424, 512, 3), np.uint8), "bgr8", STAMP, "f"))
    colour.data = bytes(colour.data)[: 1536 * 100]  # 100 of 424 rows
    with pytest.raises(MessageError, match=r"^/kinect2_1/sd/image_color_rect: bgr8 image 512x424 needs step >= "
                                           r"1536 and 651264 bytes, got step 1536 and 153600 bytes$"):
        msgs.image_to_array(colour, "/kinect2_1/sd/image_color_rect", encodings=("bgr8",), shape=(424, 512))
    colour.data = b""
    with pytest.raises(MessageError, match="got step 1536 and 0 bytes"):
        msgs.image_to_array(colour, TOPIC)
    short_step = Image(height=2, width=4, encoding="bgr8", step=11, data=b"\0" * 24)
    with pytest.raises(MessageError, match="needs step >= 12"):
        msgs.image_to_array(short_step, TOPIC)
    with pytest.raises(MessageError, match="empty"):
        msgs.image_to_array(Image(height=0, width=5, encoding="mono8"), TOPIC)


def test_image_publish_errors():
    with pytest.raises(MessageError, match=r"/t: 16UC1 needs a uint16 array of shape \(H, W\), got uint8 \(2, 2\)"):
        msgs.array_to_image(np.zeros((2, 2), np.uint8), "16UC1", STAMP, "f", "/t")
    with pytest.raises(MessageError, match=r"bgr8 needs a uint8 array of shape \(H, W, 3\), got uint8 \(2, 2, 4\)"):
        msgs.array_to_image(np.zeros((2, 2, 4), np.uint8), "bgr8", STAMP, "f", "/t")
    with pytest.raises(MessageError, match="cannot publish image encoding 'rgb8'"):
        msgs.array_to_image(np.zeros((2, 2, 3), np.uint8), "rgb8", STAMP, "f", "/t")


# ----------------------------------------------------------------------------- camera info
def test_camera_info_round_trip_and_errors():
    intr = Intrinsics(fx=365.2, fy=365.1, cx=255.7, cy=207.9)
    msg = wire(msgs.intrinsics_to_camera_info(intr, STAMP, "kinect2_1_ir_optical_frame", "/ci"))
    assert isinstance(msg, CameraInfo) and msg.distortion_model == "plumb_bob"
    assert list(msg.p) == [intr.fx, 0.0, intr.cx, 0.0, 0.0, intr.fy, intr.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    assert msgs.camera_info_to_intrinsics(msg, "/ci") == intr
    msg.k = [0.0] * 9
    with pytest.raises(MessageError, match=r"^/ci: camera_info has invalid K"):
        msgs.camera_info_to_intrinsics(msg, "/ci")
    for k in ([np.nan, 0, 255.7, 0, 365.1, 207.9, 0, 0, 1],  # NaN focal length
              [365.2, 0, np.nan, 0, 365.1, 207.9, 0, 0, 1],  # NaN principal point
              [365.2, 0, 255.7, 0, -365.1, 207.9, 0, 0, 1]):  # negative focal length
        msg.k = [float(x) for x in k]
        with pytest.raises(MessageError, match=r"^/ci: camera_info has invalid K \["):
            msgs.camera_info_to_intrinsics(wire(msg), "/ci")
    msg = wire(msgs.intrinsics_to_camera_info(intr, STAMP, "f"))
    msg.width = 0
    with pytest.raises(MessageError, match="empty size 0x424"):
        msgs.camera_info_to_intrinsics(msg, "/ci")


# ----------------------------------------------------------------------------- clouds
def test_unorganised_cloud_round_trip():
    pts = np.random.default_rng(2).normal(size=(1000, 3)).astype(np.float32)
    msg = wire(msgs.xyz_to_cloud(pts, STAMP, "workcell", "/fivesix/person/points"))
    assert (msg.height, msg.width, msg.point_step, msg.row_step) == (1, 1000, 12, 12000)
    assert [f.name for f in msg.fields] == ["x", "y", "z"] and msg.is_dense
    got = msgs.cloud_to_xyz(msg)
    assert got.shape == (1000, 3) and got.dtype == np.float32
    np.testing.assert_array_equal(got, pts)
    empty = wire(msgs.xyz_to_cloud(np.zeros((0, 3)), STAMP, "workcell"))
    assert msgs.cloud_to_xyz(empty).shape == (0, 3)


def test_organised_cloud_round_trip_with_colour():
    rng = np.random.default_rng(3)
    xyz = rng.normal(size=(424, 512, 3)).astype(np.float32)
    xyz[0, 0] = np.nan
    bgr = rng.integers(0, 255, size=(424, 512, 3), dtype=np.uint8)
    msg = wire(msgs.xyz_to_cloud(xyz, STAMP, "kinect2_1_ir_optical_frame", "/kinect2_1/sd/points", bgr=bgr))
    spec = organised_fields()
    assert (msg.height, msg.width, msg.point_step) == (424, 512, spec.point_step)
    assert [(f.name, f.offset) for f in msg.fields] == [(f.name, f.offset) for f in spec.fields]
    assert not msg.is_dense
    np.testing.assert_array_equal(msgs.cloud_to_xyz(msg), xyz)
    np.testing.assert_array_equal(msgs.cloud_to_bgr(msg), bgr)
    xyz_only = wire(msgs.xyz_to_cloud(xyz, STAMP, "f"))
    assert xyz_only.point_step == 12 and msgs.cloud_to_xyz(xyz_only).shape == (424, 512, 3)


def test_cloud_errors():
    msg = wire(msgs.xyz_to_cloud(np.ones((10, 3), np.float32), STAMP, "f", "/c"))
    truncated = wire(msg)
    truncated.data = bytes(truncated.data)[:100]
    with pytest.raises(MessageError, match=r"^/c: cloud payload has 100 bytes, 120 needed"):
        msgs.cloud_to_xyz(truncated, "/c")
    no_z = wire(msg)
    no_z.fields = [f for f in no_z.fields if f.name != "z"]
    with pytest.raises(MessageError, match=r"^/c: cloud has no field 'z' \(fields: 'x', 'y'\)$"):
        msgs.cloud_to_xyz(no_z, "/c")
    doubles = wire(msg)
    doubles.fields[0].datatype = 8  # FLOAT64
    with pytest.raises(MessageError, match="^/c: cloud field 'x' is FLOAT64 with count 1, need FLOAT32 with count 1$"):
        msgs.cloud_to_xyz(doubles, "/c")
    with pytest.raises(MessageError, match="has no field 'rgb'"):
        msgs.cloud_to_bgr(msg, "/c")
    with pytest.raises(MessageError, match=r"/c: cloud must be \(N, 3\) or \(H, W, 3\), got \(4,\)"):
        msgs.xyz_to_cloud(np.zeros(4), STAMP, "f", "/c")
    with pytest.raises(MessageError, match="colour needs an organised"):
        msgs.xyz_to_cloud(np.zeros((4, 3)), STAMP, "f", "/c", bgr=np.zeros((4, 3), np.uint8))
    with pytest.raises(MessageError, match="bgr shape"):
        msgs.xyz_to_cloud(np.zeros((2, 2, 3)), STAMP, "f", "/c", bgr=np.zeros((2, 3, 3), np.uint8))
    assert isinstance(msg, PointCloud2)


PERSON = "/kinect2_1/person/points"
POINTS = "/kinect2_1/sd/points"


def person_cloud(n: int = 10) -> PointCloud2:
    return wire(msgs.xyz_to_cloud(np.ones((n, 3), np.float32), STAMP, "kinect2_1_ir_optical_frame", PERSON))


def kinect_cloud() -> PointCloud2:
    xyz = np.ones((424, 512, 3), np.float32)
    return wire(msgs.xyz_to_cloud(xyz, STAMP, "kinect2_1_ir_optical_frame", POINTS,
                                  bgr=np.zeros((424, 512, 3), np.uint8)))


def _fields(msg: PointCloud2, **changes) -> PointCloud2:
    """``msg`` with the named fields changed: ``x=dict(datatype=8)``, or ``x=None`` to remove it."""
    out = []
    for f in msg.fields:
        if f.name in changes and changes[f.name] is None:
            continue
        kw = {"name": f.name, "offset": f.offset, "datatype": f.datatype, "count": f.count}
        kw.update(changes.get(f.name) or {})
        out.append(PointField(**kw))
    msg.fields = out
    return msg


@pytest.mark.parametrize("make,topic", [(person_cloud, PERSON), (kinect_cloud, POINTS)])
@pytest.mark.parametrize("case,change,error", [
    ("no x", {"x": None}, r"cloud has no field 'x' \(fields: 'y', 'z'.*\)"),
    ("no y", {"y": None}, r"cloud has no field 'y' \(fields: 'x', 'z'.*\)"),
    ("no z", {"z": None}, r"cloud has no field 'z' \(fields: 'x', 'y'.*\)"),
    ("float64", {"y": {"datatype": PointField.FLOAT64}},
     "cloud field 'y' is FLOAT64 with count 1, need FLOAT32 with count 1"),
    ("uint16", {"z": {"datatype": PointField.UINT16}},
     "cloud field 'z' is UINT16 with count 1, need FLOAT32 with count 1"),
    ("unknown type", {"z": {"datatype": 42}}, "cloud field 'z' is datatype 42 with count 1, need FLOAT32 with count 1"),
    ("count 3", {"x": {"count": 3}}, "cloud field 'x' is FLOAT32 with count 3, need FLOAT32 with count 1"),
    ("offset beyond point_step", {"z": {"offset": 40}}, r"cloud field 'z' at offset 40 does not fit point_step \d+"),
    ("offset across the end", {"x": {"offset": 30}}, r"cloud field 'x' at offset 30 does not fit point_step \d+"),
])
def test_cloud_bad_field_layout(make, topic, case, change, error):
    msg = _fields(make(), **change)
    if case.startswith("offset across") and msg.point_step == 12:
        _fields(msg, x={"offset": 10})
        error = error.replace("30", "10")
    with pytest.raises(MessageError, match=rf"^{topic}: {error}$"):
        msgs.cloud_to_xyz(msg, topic)
    with pytest.raises(MessageError, match=rf"^{topic}: {error}$"):
        msgs.cloud_to_points(msg, topic)


def test_cloud_big_endian_and_geometry_errors():
    msg = person_cloud()
    msg.is_bigendian = True
    with pytest.raises(MessageError, match=rf"^{PERSON}: big-endian cloud, need little-endian float32 x y z$"):
        msgs.cloud_to_xyz(msg, PERSON)
    msg = person_cloud()
    msg.point_step = 0  # points, but no bytes for them
    with pytest.raises(MessageError, match=rf"^{PERSON}: cloud field 'x' at offset 0 does not fit point_step 0$"):
        msgs.cloud_to_xyz(msg, PERSON)
    msg = person_cloud()
    msg.row_step = 60  # 10 points of 12 bytes need 120
    with pytest.raises(MessageError, match=rf"^{PERSON}: bad cloud geometry: width 10, height 1, point_step 12, "
                                           "row_step 60$"):
        msgs.cloud_to_xyz(msg, PERSON)


def test_cloud_truncated_data():
    msg = person_cloud()
    msg.data = bytes(msg.data)[:-1]
    with pytest.raises(MessageError, match=rf"^{PERSON}: cloud payload has 119 bytes, 120 needed for 1 rows of 120$"):
        msgs.cloud_to_points(msg, PERSON)
    msg.data = b""
    with pytest.raises(MessageError, match="cloud payload has 0 bytes, 120 needed"):
        msgs.cloud_to_xyz(msg, PERSON)
    kinect = kinect_cloud()
    kinect.data = bytes(kinect.data)[: 16384 * 423]  # the last row is missing
    with pytest.raises(MessageError, match=rf"^{POINTS}: cloud payload has 6930432 bytes, 6946816 needed for "
                                           r"424 rows of 16384$"):
        msgs.cloud_to_xyz(kinect, POINTS, shape=(424, 512))


def test_organised_cloud_size_and_nan_pixels():
    kinect = kinect_cloud()
    with pytest.raises(MessageError, match=rf"^{POINTS}: expected an organised 640x480 cloud, got 512x424$"):
        msgs.cloud_to_xyz(kinect, POINTS, shape=(480, 640))
    with pytest.raises(MessageError, match=rf"^{POINTS}: expected an organised 512x424 cloud, got 10x1$"):
        msgs.cloud_to_xyz(person_cloud(), POINTS, shape=(424, 512))
    with pytest.raises(MessageError, match=rf"^{POINTS}: expected an organised 512x424 cloud, got 0x1$"):
        msgs.cloud_to_xyz(PointCloud2(height=1), POINTS, shape=(424, 512))
    # NaN pixels (no depth) are normal in a Kinect cloud: kept as NaN, not an error
    xyz = np.ones((424, 512, 3), np.float32)
    xyz[:200] = np.nan
    xyz[300, 7, 2] = np.nan
    msg = wire(msgs.xyz_to_cloud(xyz, STAMP, "kinect2_1_ir_optical_frame", POINTS, bgr=np.zeros_like(xyz, np.uint8)))
    got = msgs.cloud_to_xyz(msg, POINTS, shape=(424, 512))
    np.testing.assert_array_equal(got, xyz)  # NaN where NaN was sent
    pts, left_out = msgs.cloud_to_points(msg, POINTS)
    assert pts.shape == (224 * 512 - 1, 3) and left_out == 200 * 512 + 1 and np.isfinite(pts).all()


def test_cloud_points_leave_out_nan_and_inf_with_a_count():
    xyz = np.arange(30, dtype=np.float32).reshape(10, 3)
    bad = xyz.copy()
    bad[1, 0], bad[4, 2], bad[7] = np.nan, np.inf, -np.inf
    pts, left_out = msgs.cloud_to_points(wire(msgs.xyz_to_cloud(bad, STAMP, "workcell")), "/fivesix/person/points")
    assert left_out == 3 and pts.dtype == np.float32
    np.testing.assert_array_equal(pts, xyz[[0, 2, 3, 5, 6, 8, 9]])
    pts, left_out = msgs.cloud_to_points(wire(msgs.xyz_to_cloud(xyz, STAMP, "workcell")))
    assert left_out == 0
    np.testing.assert_array_equal(pts, xyz)
    pts, left_out = msgs.cloud_to_points(wire(msgs.xyz_to_cloud(np.full((5, 3), np.nan), STAMP, "workcell")))
    assert pts.shape == (0, 3) and left_out == 5


@pytest.mark.parametrize("case", ["ours", "height 0", "no fields", "default message", "organised 0 wide"])
def test_empty_cloud_is_valid(case):
    """A camera that sees nobody: zero points, whatever the empty cloud's layout."""
    msg = {"ours": lambda: wire(msgs.xyz_to_cloud(np.zeros((0, 3)), STAMP, "kinect2_1_ir_optical_frame")),
           "height 0": lambda: _height0(),
           "no fields": lambda: PointCloud2(height=1, width=0, point_step=12),
           "default message": PointCloud2,
           "organised 0 wide": lambda: PointCloud2(height=424, width=0)}[case]()
    xyz = msgs.cloud_to_xyz(msg, PERSON)
    assert xyz.size == 0 and xyz.dtype == np.float32
    pts, left_out = msgs.cloud_to_points(msg, PERSON, frame_id="kinect2_1_ir_optical_frame")
    assert pts.shape == (0, 3) and left_out == 0


def _height0() -> PointCloud2:
    msg = wire(msgs.xyz_to_cloud(np.zeros((0, 3)), STAMP, ""))
    msg.height = 0
    return msg


def test_cloud_frame_check():
    msg = person_cloud()
    pts, _ = msgs.cloud_to_points(msg, PERSON, frame_id="kinect2_1_ir_optical_frame")
    assert pts.shape == (10, 3)
    with pytest.raises(MessageError, match=rf"^{PERSON}: frame 'kinect2_1_ir_optical_frame', "
                                           r"expected 'kinect2_2_ir_optical_frame'$"):
        msgs.cloud_to_points(msg, PERSON, frame_id="kinect2_2_ir_optical_frame")
    with pytest.raises(MessageError, match=r"^/fivesix/person/points: frame 'kinect2_1_ir_optical_frame', "
                                           r"expected 'workcell'$"):
        msgs.check_frame(msg, "workcell", "/fivesix/person/points")
    msg.header.frame_id = ""  # no frame given: taken as the expected one
    msgs.check_frame(msg, "workcell", "/fivesix/person/points")
    empty = wire(msgs.xyz_to_cloud(np.zeros((0, 3)), STAMP, "kinect2_3_ir_optical_frame"))
    with pytest.raises(MessageError, match="frame 'kinect2_3_ir_optical_frame', expected 'workcell'"):
        msgs.cloud_to_points(empty, "/fivesix/person/points", frame_id="workcell")  # empty, but from elsewhere


# ----------------------------------------------------------------------------- ground truth
def test_ground_truth_round_trips():
    joints = np.arange(27, dtype=np.float64).reshape(9, 3) / 10
    pa = wire(msgs.joints_to_pose_array(joints, STAMP, "workcell", "/groundtruth/joints"))
    assert isinstance(pa, PoseArray) and pa.header.frame_id == "workcell"
    assert all(p.orientation.w == 1.0 for p in pa.poses)
    np.testing.assert_array_equal(msgs.pose_array_to_joints(pa), joints)
    with pytest.raises(MessageError, match="expected 9 poses, got 2"):
        msgs.pose_array_to_joints(msgs.joints_to_pose_array(joints[:2], STAMP), "/g")
    observed = np.array([1, 1, 1, 0, 1, 0, 1, 1, 0], dtype=bool)
    js = wire(msgs.observed_to_joint_state(observed, STAMP))
    assert isinstance(js, JointState) and list(js.name) == list(JOINT_NAMES)
    np.testing.assert_array_equal(msgs.joint_state_to_observed(js), observed)
    js.name = list(js.name)[:-1]
    with pytest.raises(MessageError, match="8 names but 9 positions"):
        msgs.joint_state_to_observed(js, "/o")


# ----------------------------------------------------------------------------- QoS
def test_qos_rule():
    for t in ("/kinect2_1/sd/image_depth_rect", "/kinect2_4/sd/points", "/kinect2_2/sd/camera_info"):
        assert qos_for_topic(t).reliability == ReliabilityPolicy.BEST_EFFORT, t
    for t in ("/groundtruth/kinect2_1/labels", "/kinect2_1/person/points", "/fivesix/joints", "/clock"):
        assert qos_for_topic(t).reliability == ReliabilityPolicy.RELIABLE, t
