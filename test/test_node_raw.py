"""nodes/raw.py: the converters of nodes/msgs.py give the same arrays from the raw path
(wire's parsed views of the CDR bytes) as from rclpy's deserialized messages, including row
padding, big-endian pixels and NaN points; bytes that do not decode are a MessageError naming
the topic; what the builders publish deserializes to what msgs' builders make."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import CameraInfo, Image, PointCloud2

from fivesix_tracking.camera import Intrinsics
from fivesix_tracking.nodes import msgs, raw
from fivesix_tracking.nodes.msgs import MessageError

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")
STAMP = 1_767_225_600_123_456_789


@settings(max_examples=40, deadline=None)
@given(h=st.integers(1, 7), w=st.integers(1, 9), pad=st.integers(0, 5), big=st.booleans(),
       encoding=st.sampled_from(["16UC1", "mono8", "bgr8", "rgb8"]), seed=st.integers(0, 2**32 - 1),
       frame=st.sampled_from(["", "k", "kinect2_1_ir_optical_frame"]))
def test_image_to_array_is_the_same_on_both_paths(h, w, pad, big, encoding, seed, frame):
    dtype, ch, _ = msgs.IMAGE_ENCODINGS[encoding]
    m = Image(height=h, width=w, encoding=encoding, is_bigendian=int(big), step=w * ch * dtype.itemsize + pad)
    m.header.frame_id = frame
    m.header.stamp = msgs.ns_to_stamp(STAMP)
    m.data = np.random.default_rng(seed).integers(0, 256, m.step * h, dtype=np.uint8).tobytes()
    data = serialize_message(m)
    want = msgs.image_to_array(deserialize_message(data, Image))
    p = raw.image(data, "/t")
    got = msgs.image_to_array(p)
    assert got.dtype == want.dtype and np.array_equal(got, want)
    assert msgs.header_ns(p) == STAMP and p.header.frame_id == frame


def test_image_errors_are_the_same_on_both_paths():
    m = Image(height=4, width=4, encoding="16UC1", step=8, data=bytes(31))  # one byte short
    data = serialize_message(m)
    for msg in (deserialize_message(data, Image), raw.image(data, "/t")):
        with pytest.raises(MessageError, match="needs step >= 8 and 32 bytes"):
            msgs.image_to_array(msg, "/t")


@settings(max_examples=40, deadline=None)
@given(n=st.integers(0, 50), organised=st.booleans(), seed=st.integers(0, 2**32 - 1), nan=st.booleans())
def test_cloud_to_points_is_the_same_on_both_paths(n, organised, seed, nan):
    rng = np.random.default_rng(seed)
    if organised:
        xyz = rng.normal(size=(3, max(n, 1), 3)).astype(np.float32)
        bgr = rng.integers(0, 256, xyz.shape, dtype=np.uint8)
        if nan:
            xyz[1, 0] = np.nan
        m = msgs.xyz_to_cloud(xyz, STAMP, "f", bgr=bgr)
    else:
        xyz = rng.normal(size=(n, 3)).astype(np.float32)
        if nan and n:
            xyz[0, 2] = np.inf
        m = msgs.xyz_to_cloud(xyz, STAMP, "f")
    data = serialize_message(m)
    want, bad_want = msgs.cloud_to_points(deserialize_message(data, PointCloud2), "/t", frame_id="f")
    got, bad = msgs.cloud_to_points(raw.point_cloud(data, "/t"), "/t", frame_id="f")
    assert bad == bad_want and np.array_equal(got, want)


def test_cloud_errors_are_the_same_on_both_paths():
    m = msgs.xyz_to_cloud(np.zeros((4, 3), np.float32), STAMP, "other")
    data = serialize_message(m)
    with pytest.raises(MessageError, match="frame 'other', expected 'f'"):
        msgs.cloud_to_points(raw.point_cloud(data, "/t"), "/t", frame_id="f")
    m.is_bigendian = True
    with pytest.raises(MessageError, match="big-endian cloud"):
        msgs.cloud_to_points(raw.point_cloud(serialize_message(m), "/t"), "/t")


def test_camera_info_gives_the_same_intrinsics():
    intr = Intrinsics(fx=365.0, fy=366.0, cx=256.5, cy=207.5, width=512, height=424)
    data = serialize_message(msgs.intrinsics_to_camera_info(intr, STAMP, "f"))
    want = msgs.camera_info_to_intrinsics(deserialize_message(data, CameraInfo))
    assert msgs.camera_info_to_intrinsics(raw.camera_info(data, "/i")) == want
    bad = CameraInfo(width=512, height=424)  # K all zero
    with pytest.raises(MessageError, match="/i: camera_info has invalid K"):
        msgs.camera_info_to_intrinsics(raw.camera_info(serialize_message(bad), "/i"), "/i")


@pytest.mark.parametrize("parse", [raw.image, raw.camera_info, raw.point_cloud])
def test_undecodable_bytes_are_a_message_error_naming_the_topic(parse):
    data = serialize_message(Image(height=2, width=2, encoding="mono8", step=2, data=bytes(4)))
    with pytest.raises(MessageError, match=r"^/kinect2_1/sd/x: sensor_msgs/\w+: (truncated|.*shorter)"):
        parse(data[:9], "/kinect2_1/sd/x")


def test_builders_publish_what_msgs_builds():
    xyz = np.random.default_rng(0).normal(size=(17, 3)).astype(np.float32)
    got = deserialize_message(raw.cloud_xyz(xyz, STAMP, "wc"), PointCloud2)
    want = deserialize_message(serialize_message(msgs.xyz_to_cloud(xyz, STAMP, "wc")), PointCloud2)
    for f in ("height", "width", "is_bigendian", "point_step", "row_step", "is_dense"):
        assert getattr(got, f) == getattr(want, f), f
    assert got.header == want.header and list(got.fields) == list(want.fields) and bytes(got.data) == bytes(want.data)
    mask = (np.arange(12).reshape(3, 4) % 2 * 255).astype(np.uint8)
    gi = deserialize_message(raw.image_bytes(mask, "mono8", STAMP, "k"), Image)
    wi = msgs.array_to_image(mask, "mono8", STAMP, "k")
    assert (gi.header, gi.height, gi.width, gi.encoding, gi.is_bigendian, gi.step, bytes(gi.data)) == (
        wi.header, wi.height, wi.width, wi.encoding, wi.is_bigendian, wi.step, bytes(wi.data))
    with pytest.raises(MessageError, match=r"^/o: cloud must be \(N, 3\)"):
        raw.cloud_xyz(np.zeros((2, 2)), STAMP, "wc", "/o")
    with pytest.raises(MessageError, match="^/m: stamp -5 ns out of range"):
        raw.image_bytes(mask, "mono8", -5, "k", "/m")
