"""Organised / xyz PointCloud2 payloads: layout, round trips, PCL rgb packing."""

from __future__ import annotations

import numpy as np
import pytest

from fivesix_tracking.pointcloud import (
    FLOAT32,
    FieldSpec,
    PointCloudError,
    organised_fields,
    pack_organised,
    pack_rgb,
    pack_xyz,
    unpack_rgb,
    unpack_xyz,
    xyz_fields,
)


def _cloud(h: int = 6, w: int = 8, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    xyz = rng.normal(size=(h, w, 3)).astype(np.float32)
    xyz[rng.random((h, w)) < 0.3] = np.nan
    bgr = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    return xyz, bgr


def test_organised_layout_is_iai_kinect2() -> None:
    f = organised_fields()
    assert f.names == ("x", "y", "z", "rgb")
    assert [x.offset for x in f.fields] == [0, 4, 8, 16]
    assert all(x.datatype == FLOAT32 == 7 and x.count == 1 for x in f.fields)
    assert f.point_step == 32
    assert f.row_step(512) == 32 * 512
    assert f.offset("rgb") == 16
    with pytest.raises(KeyError):
        f.offset("intensity")


def test_xyz_layout() -> None:
    f = xyz_fields()
    assert f.names == ("x", "y", "z")
    assert [x.offset for x in f.fields] == [0, 4, 8]
    assert f.point_step == 12


def test_to_msgs_with_any_factory() -> None:
    made = organised_fields().to_msgs(dict)
    assert made[3] == {"name": "rgb", "offset": 16, "datatype": 7, "count": 1}
    from rosbags.typesys import Stores, get_typestore

    PointField = get_typestore(Stores.ROS2_JAZZY).types["sensor_msgs/msg/PointField"]
    msgs = xyz_fields().to_msgs(PointField)
    assert [(m.name, m.offset, m.datatype, m.count) for m in msgs] == [
        ("x", 0, 7, 1),
        ("y", 4, 7, 1),
        ("z", 8, 7, 1),
    ]
    assert FieldSpec("x", 0) == ("x", 0, FLOAT32, 1)


def test_pack_organised_round_trip_keeps_nans() -> None:
    xyz, bgr = _cloud()
    data = pack_organised(xyz, bgr)
    assert isinstance(data, bytes)
    assert len(data) == 6 * 8 * 32
    back = unpack_xyz(data, 8, 6)
    assert back.shape == (6, 8, 3) and back.dtype == np.float32
    np.testing.assert_array_equal(np.isnan(back), np.isnan(xyz))
    np.testing.assert_array_equal(back, xyz)  # NaN == NaN for assert_array_equal
    # zero-copy view into the payload
    assert np.shares_memory(back, np.frombuffer(data, np.uint8))
    assert not back.flags.writeable
    np.testing.assert_array_equal(unpack_rgb(data, 8, 6), bgr)


def test_padding_is_zero() -> None:
    xyz, bgr = _cloud()
    words = np.frombuffer(pack_organised(xyz, bgr), "<u4").reshape(-1, 8)
    assert not words[:, 3].any()
    assert not words[:, 5:].any()


def test_rgb_packing_matches_pcl() -> None:
    # PCL: rgb = (r << 16) | (g << 8) | b as uint32, reinterpreted as float32
    r, g, b = 0x10, 0x20, 0x30
    xyz = np.zeros((1, 1, 3), np.float32)
    bgr = np.array([[[b, g, r]]], np.uint8)
    data = pack_organised(xyz, bgr)
    word = np.frombuffer(data, "<u4")[4]
    assert word == 0x00102030
    as_float = np.frombuffer(data, "<f4")[4]
    assert as_float.tobytes() == np.array([0x00102030], "<u4").view("<f4").tobytes()
    assert data[16:20] == bytes([b, g, r, 0])  # PCL's struct {b, g, r, a}
    assert pack_rgb(bgr)[0, 0] == 0x00102030


def test_unpack_rgb_ignores_alpha() -> None:
    xyz, bgr = _cloud(2, 3)
    raw = bytearray(pack_organised(xyz, bgr))
    for i in range(6):
        raw[i * 32 + 19] = 0xFF  # iai_kinect2 sets alpha 255
    np.testing.assert_array_equal(unpack_rgb(bytes(raw), 3, 2), bgr)


def test_pack_xyz_round_trip() -> None:
    pts = np.random.default_rng(1).normal(size=(17, 3))
    data = pack_xyz(pts)
    assert len(data) == 17 * 12
    back = unpack_xyz(data, 17, 1, point_step=12)
    assert back.shape == (1, 17, 3)
    np.testing.assert_array_equal(back[0], pts.astype(np.float32))
    assert pack_xyz(np.empty((0, 3))) == b""
    assert unpack_xyz(b"", 0, 1, point_step=12).shape == (1, 0, 3)


def test_unpack_general_offsets_and_row_padding() -> None:
    # points of 16 bytes: z at 0, x at 4, y at 8, junk at 12; rows padded by 8 bytes
    h, w = 3, 4
    rng = np.random.default_rng(2)
    xyz = rng.normal(size=(h, w, 3)).astype(np.float32)
    pts = np.zeros((h, w, 4), "<f4")
    pts[..., 0], pts[..., 1], pts[..., 2], pts[..., 3] = xyz[..., 2], xyz[..., 0], xyz[..., 1], 9
    rows = np.zeros((h, w * 16 + 8), np.uint8)
    rows[:, : w * 16] = pts.view(np.uint8).reshape(h, -1)
    back = unpack_xyz(rows.tobytes(), w, h, 16, (4, 8, 0), row_step=w * 16 + 8)
    np.testing.assert_array_equal(back, xyz)


def test_errors() -> None:
    xyz, bgr = _cloud()
    with pytest.raises(PointCloudError, match="bgr shape"):
        pack_organised(xyz, bgr[:, :4])
    with pytest.raises(PointCloudError, match="xyz must be"):
        pack_organised(xyz[..., :2], bgr[..., :2])
    with pytest.raises(PointCloudError, match="uint8"):
        pack_organised(xyz, bgr.astype(np.int32))
    with pytest.raises(PointCloudError, match="payload has"):
        unpack_xyz(pack_organised(xyz, bgr)[:-1], 8, 6)
    with pytest.raises(PointCloudError, match="do not fit"):
        unpack_xyz(b"\0" * 12, 1, 1, point_step=12, offsets=(4, 8, 12))
    with pytest.raises(PointCloudError, match="geometry"):
        unpack_xyz(b"\0" * 64, 2, 1, point_step=32, row_step=32)
    with pytest.raises(PointCloudError, match=r"\(N, 3\)"):
        pack_xyz(np.zeros((4, 2)))
