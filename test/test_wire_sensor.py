"""fivesix_tracking/wire: the raw CDR codec against rclpy's own (de)serialisation, field by field.

Parsing: rclpy serializes a message, :mod:`fivesix_tracking.wire` parses the bytes, every field
must equal the message's. Building: wire builds the bytes, rclpy deserializes them, every field
must equal what was asked for. Sizes, odd steps (row padding), the is_bigendian flag and frame
ids of every length mod 8 (they shift the alignment of all that follows) come from hypothesis;
truncated and corrupted buffers must raise CdrError, never anything else.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField
from std_msgs.msg import String

from fivesix_tracking import wire
from fivesix_tracking.wire import CdrError

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
frame_ids = st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=0x2FF), max_size=19)
stamps = st.tuples(st.integers(0, 2**31 - 1), st.integers(0, 999_999_999))


def _header(msg, stamp, frame):
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id = frame


def _same_header(parsed, msg):
    assert (parsed.header.stamp.sec, parsed.header.stamp.nanosec) == (msg.header.stamp.sec, msg.header.stamp.nanosec)
    assert parsed.header.frame_id == msg.header.frame_id


# ----------------------------------------------------------------------------- parsing
@SETTINGS
@given(stamp=stamps, frame=frame_ids, h=st.integers(0, 9), w=st.integers(0, 11), pad=st.integers(0, 7),
       big=st.integers(0, 1), encoding=st.sampled_from(["16UC1", "mono8", "bgr8", "rgb8", "32FC1", ""]),
       seed=st.integers(0, 2**32 - 1))
def test_image_parses_as_rclpy_serialized_it(stamp, frame, h, w, pad, big, encoding, seed):
    m = Image()
    _header(m, stamp, frame)
    m.height, m.width, m.encoding, m.is_bigendian = h, w, encoding, big
    m.step = 2 * w + pad
    payload = np.random.default_rng(seed).integers(0, 256, m.step * h, dtype=np.uint8)
    m.data = payload.tobytes()
    p = wire.parse_image(serialize_message(m))
    _same_header(p, m)
    assert (p.height, p.width, p.encoding, p.is_bigendian, p.step) == (h, w, encoding, big, m.step)
    assert p.data.dtype == np.uint8 and np.array_equal(p.data, payload)
    assert not p.data.flags.writeable and not p.data.flags.owndata  # a view of the buffer


def test_image_pixels_are_a_view_of_the_buffer():
    m = Image(height=424, width=512, encoding="16UC1", step=1024, data=bytes(424 * 1024))
    raw = serialize_message(m)
    p = wire.parse_image(raw)
    assert p.data.base is not None and np.shares_memory(p.data, np.frombuffer(raw, np.uint8))


@SETTINGS
@given(stamp=stamps, frame=frame_ids, model=st.sampled_from(["plumb_bob", "", "rational_polynomial", "equidistant"]),
       nd=st.integers(0, 14), h=st.integers(0, 2000), w=st.integers(0, 2000), seed=st.integers(0, 2**32 - 1),
       rect=st.booleans())
def test_camera_info_parses_as_rclpy_serialized_it(stamp, frame, model, nd, h, w, seed, rect):
    rng = np.random.default_rng(seed)
    m = CameraInfo()
    _header(m, stamp, frame)
    m.height, m.width, m.distortion_model = h, w, model
    m.d = rng.normal(size=nd).tolist()
    m.k, m.r, m.p = rng.normal(size=9).tolist(), rng.normal(size=9).tolist(), rng.normal(size=12).tolist()
    m.binning_x, m.binning_y = int(rng.integers(0, 5)), int(rng.integers(0, 5))
    m.roi.x_offset, m.roi.y_offset, m.roi.height, m.roi.width = (int(x) for x in rng.integers(0, 600, 4))
    m.roi.do_rectify = rect
    p = wire.parse_camera_info(serialize_message(m))
    _same_header(p, m)
    assert (p.height, p.width, p.distortion_model, p.binning_x, p.binning_y) == (h, w, model, m.binning_x, m.binning_y)
    for name in ("d", "k", "r", "p"):
        assert np.array_equal(getattr(p, name), np.asarray(getattr(m, name))), name
    r = m.roi
    assert (p.roi.x_offset, p.roi.y_offset, p.roi.height, p.roi.width, p.roi.do_rectify) == (
        r.x_offset, r.y_offset, r.height, r.width, r.do_rectify)


field_names = st.text(alphabet="xyzrgbintensity_", min_size=0, max_size=11)


@SETTINGS
@given(stamp=stamps, frame=frame_ids, h=st.integers(0, 5), w=st.integers(0, 7),
       fields=st.lists(st.tuples(field_names, st.integers(0, 40), st.integers(1, 8), st.integers(0, 3)), max_size=5),
       point_step=st.integers(0, 37), pad=st.integers(0, 9), big=st.booleans(), dense=st.booleans(),
       seed=st.integers(0, 2**32 - 1))
def test_point_cloud2_parses_as_rclpy_serialized_it(stamp, frame, h, w, fields, point_step, pad, big, dense, seed):
    m = PointCloud2()
    _header(m, stamp, frame)
    m.height, m.width = h, w
    m.fields = [PointField(name=n, offset=o, datatype=d, count=c) for n, o, d, c in fields]
    m.is_bigendian, m.point_step, m.row_step, m.is_dense = big, point_step, point_step * w + pad, dense
    payload = np.random.default_rng(seed).integers(0, 256, m.row_step * h, dtype=np.uint8)
    m.data = payload.tobytes()
    p = wire.parse_point_cloud2(serialize_message(m))
    _same_header(p, m)
    assert (p.height, p.width, p.is_bigendian, p.point_step, p.row_step, p.is_dense) == (
        h, w, big, point_step, m.row_step, dense)
    assert [(f.name, f.offset, f.datatype, f.count) for f in p.fields] == fields
    assert np.array_equal(p.data, payload) and not p.data.flags.writeable


@SETTINGS
@given(text=st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=300))  # a C string holds no NUL
def test_string_parses_and_builds_as_rclpy(text):
    assert wire.parse_string(serialize_message(String(data=text))) == text
    assert deserialize_message(wire.build_string(text), String).data == text


@SETTINGS
@given(stamp=stamps, frame=frame_ids)
def test_stamp_of_any_header(stamp, frame):
    m = Image()
    _header(m, stamp, frame)
    assert wire.stamp_ns(serialize_message(m)) == stamp[0] * 10**9 + stamp[1]


# ----------------------------------------------------------------------------- building
@SETTINGS
@given(stamp=stamps, frame=frame_ids, n=st.integers(0, 300), seed=st.integers(0, 2**32 - 1), nan=st.booleans(),
       dtype=st.sampled_from([np.float32, np.float64]))
def test_built_xyz_cloud_deserializes_in_rclpy(stamp, frame, n, seed, nan, dtype):
    xyz = np.random.default_rng(seed).normal(size=(n, 3)).astype(dtype)
    if nan and n:
        xyz[n // 2, 1] = np.nan
    ns = stamp[0] * 10**9 + stamp[1]
    m = deserialize_message(wire.build_point_cloud2_xyz(xyz, ns, frame), PointCloud2)
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (*stamp, frame)
    assert (m.height, m.width, m.point_step, m.row_step, m.is_bigendian) == (1, n, 12, 12 * n, False)
    assert [(f.name, f.offset, f.datatype, f.count) for f in m.fields] == [
        ("x", 0, PointField.FLOAT32, 1), ("y", 4, PointField.FLOAT32, 1), ("z", 8, PointField.FLOAT32, 1)]
    assert m.is_dense == (not (nan and n))
    got = np.frombuffer(bytes(m.data), np.float32).reshape(-1, 3)
    np.testing.assert_array_equal(got, xyz.astype(np.float32))


@SETTINGS
@given(stamp=stamps, frame=frame_ids, h=st.integers(0, 9), w=st.integers(0, 13),
       encoding=st.sampled_from(sorted(wire.sensor.PUBLISHED_ENCODINGS)), seed=st.integers(0, 2**32 - 1))
def test_built_image_deserializes_in_rclpy(stamp, frame, h, w, encoding, seed):
    dtype, ch = wire.sensor.PUBLISHED_ENCODINGS[encoding]
    shape = (h, w) if ch == 1 else (h, w, ch)
    arr = np.random.default_rng(seed).integers(0, 60000, shape).astype(np.dtype(dtype).type)
    m = deserialize_message(wire.build_image(arr, encoding, stamp[0] * 10**9 + stamp[1], frame), Image)
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (*stamp, frame)
    itemsize = np.dtype(dtype).itemsize
    assert (m.height, m.width, m.encoding, m.is_bigendian, m.step) == (h, w, encoding, 0, w * ch * itemsize)
    assert np.array_equal(np.frombuffer(bytes(m.data), dtype).reshape(shape), arr)


def test_builders_reject_what_they_cannot_write():
    with pytest.raises(ValueError, match=r"cloud must be \(N, 3\)"):
        wire.build_point_cloud2_xyz(np.zeros((4, 2)), 0, "f")
    with pytest.raises(ValueError, match="out of range"):
        wire.build_point_cloud2_xyz(np.zeros((4, 3)), -1, "f")
    with pytest.raises(ValueError, match="cannot publish image encoding 'rgb8'"):
        wire.build_image(np.zeros((2, 2, 3), np.uint8), "rgb8", 0, "f")
    with pytest.raises(ValueError, match=r"mono8 needs a uint8 array of shape \(H, W\)"):
        wire.build_image(np.zeros((2, 2), np.uint16), "mono8", 0, "f")


# ----------------------------------------------------------------------------- bad buffers
def _samples() -> list[tuple[object, bytes]]:
    img = Image(height=3, width=4, encoding="16UC1", step=9, data=bytes(27))
    img.header.frame_id = "kinect2_1_ir_optical_frame"
    info = CameraInfo(height=424, width=512, distortion_model="plumb_bob", d=[0.1] * 5)
    info.header.frame_id = "abc"
    cloud = PointCloud2(height=1, width=2, point_step=12, row_step=24, data=bytes(24), is_dense=True,
                        fields=[PointField(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")])
    return [(wire.parse_image, serialize_message(img)), (wire.parse_camera_info, serialize_message(info)),
            (wire.parse_point_cloud2, serialize_message(cloud)), (wire.parse_string, serialize_message(String(data="hi")))]


@pytest.mark.parametrize("k", range(4))
def test_every_truncation_is_a_clear_error(k):
    parse, raw = _samples()[k]
    parse(raw)
    for n in range(len(raw)):
        with pytest.raises(CdrError, match="truncated|shorter than|claims|not plain CDR"):
            parse(raw[:n])


def test_named_errors():
    parse, raw = _samples()[0]
    with pytest.raises(CdrError, match=r"sensor_msgs/Image: truncated at 'data': needs 27 bytes"):
        parse(raw[:-1])
    bad = bytearray(raw)
    bad[0:2] = b"\x00\x07"
    with pytest.raises(CdrError, match="encapsulation 0007 is not plain CDR"):
        parse(bytes(bad))
    bad = bytearray(raw)
    bad[12:16] = (2**31).to_bytes(4, "little")  # the frame_id's length
    with pytest.raises(CdrError, match="truncated at 'header.frame_id'"):
        parse(bytes(bad))
    parse, raw = _samples()[2]
    bad = bytearray(raw)
    off = 4 + 8 + 4 + 4 + 8  # header, stamp, frame length, "" + NUL padded to 4, height, width
    bad[off:off + 4] = (10**9).to_bytes(4, "little")  # the fields' count
    with pytest.raises(CdrError, match="'fields' claims 1000000000 elements"):
        parse(bytes(bad))


@settings(max_examples=300, deadline=None)
@given(k=st.integers(0, 3), data=st.data())
def test_corrupted_buffers_raise_only_cdr_error(k, data):
    parse, raw = _samples()[k]
    buf = bytearray(raw)
    for _ in range(data.draw(st.integers(1, 4))):
        buf[data.draw(st.integers(0, len(buf) - 1))] = data.draw(st.integers(0, 255))
    try:
        parse(bytes(buf))
    except CdrError:
        pass


def test_big_endian_cdr_is_read_too():
    """The encapsulation's byte order (not the message's is_bigendian) decides how lengths read."""
    w = wire.CdrWriter()
    w.buf[0:2] = wire.cdr.CDR_BE
    be = bytearray(w.buf)
    be += (7).to_bytes(4, "big") + (9).to_bytes(4, "big")  # stamp
    be += (2).to_bytes(4, "big") + b"f\x00" + b"\x00\x00"
    be += (1).to_bytes(4, "big") + (2).to_bytes(4, "big")  # height, width
    be += (6).to_bytes(4, "big") + b"mono8\x00" + b"\x00"  # encoding, is_bigendian
    be += b"\x00" + (2).to_bytes(4, "big") + (2).to_bytes(4, "big") + b"\x05\x06"
    p = wire.parse_image(bytes(be))
    assert (p.header.stamp.sec, p.header.stamp.nanosec, p.header.frame_id, p.height, p.width, p.encoding,
            p.step, p.data.tolist()) == (7, 9, "f", 1, 2, "mono8", 2, [5, 6])
