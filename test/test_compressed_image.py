"""image_transport's compressed payloads (fivesix_tracking.compressed_image), their CDR message
(wire) and the bag layout (bag.layout): round trips, the compressedDepth header as
compressed_depth_image_transport and kinect2_bridge lay it out, and malformed payloads, each a
clear error."""

from __future__ import annotations

import struct

import cv2
import numpy as np
import pytest

from fivesix_tracking import compressed_image as ci
from fivesix_tracking import wire
from fivesix_tracking.bag import layout
from fivesix_tracking.compressed_image import CompressedImageError

H, W = 424, 512


@pytest.fixture(scope="module")
def colour() -> np.ndarray:
    """A Kinect-sized bgr image: smooth gradients, a saturated block, a little sensor noise."""
    rng = np.random.default_rng(3)
    img = np.zeros((H, W, 3), np.int16)
    img[..., 0] = np.linspace(0, 255, W)[None]
    img[..., 1] = np.linspace(30, 200, H)[:, None]
    img[..., 2] = 90
    img[120:260, 150:330] = (200, 40, 230)  # a pink glove
    return np.clip(img + rng.integers(-3, 4, img.shape), 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def depth() -> np.ndarray:
    rng = np.random.default_rng(4)
    d = (1500 + 800 * np.sin(np.linspace(0, 6, W))[None] + rng.normal(0, 5, (H, W))).astype(np.uint16)
    d[:20] = 0  # no depth
    d[200:210, :] = 4499
    return d


# ------------------------------------------------------------------------------ round trips
def test_jpeg_colour_round_trip_is_close(colour):
    fmt, data = ci.encode_colour(colour)
    assert fmt == "bgr8; jpeg compressed bgr8"
    assert data[:3] == b"\xff\xd8\xff" and len(data) < colour.nbytes / 5
    out = ci.decode_colour(fmt, data, (H, W))
    assert out.shape == (H, W, 3) and out.dtype == np.uint8
    err = np.abs(out.astype(int) - colour)
    assert err.mean() < 3.0  # JPEG at quality 90: a few grey levels
    assert ci.decode_compressed(fmt, data)[1] == "bgr8"


def test_png_colour_round_trip_is_exact(colour):
    fmt, data = ci.encode_colour(colour, "png")
    assert fmt == "bgr8; png compressed bgr8"
    np.testing.assert_array_equal(ci.decode_colour(fmt, data), colour)
    # older publishers: the format is just the codec
    np.testing.assert_array_equal(ci.decode_colour("png", data), colour)


def test_colour_stored_in_rgb_order_comes_back_bgr(colour):
    ok, buf = cv2.imencode(".png", colour[..., ::-1].copy())  # a file holding rgb
    assert ok
    np.testing.assert_array_equal(ci.decode_colour("rgb8; png compressed rgb8", buf.tobytes()), colour)


def test_depth_round_trip_is_lossless_with_the_header(depth):
    fmt, data = ci.encode_depth(depth)
    assert fmt == "16UC1; compressedDepth png"
    assert struct.unpack("<iff", data[:12]) == (0, 0.0, 0.0)  # INV_DEPTH, depthParam unused for 16UC1
    assert data[12:20] == b"\x89PNG\r\n\x1a\n"
    out, enc = ci.decode_depth(fmt, data, (H, W))
    assert enc == "16UC1" and out.dtype == np.uint16
    np.testing.assert_array_equal(out, depth)
    far = depth.copy()
    far[0, 0] = 12000  # beyond image_transport's depth_max (10 m): zeroed as it does
    out, _ = ci.decode_depth(*ci.encode_depth(far))
    assert out[0, 0] == 0 and np.array_equal(out[1:], far[1:])


def test_a_header_laid_out_as_compressed_depth_image_transport_and_kinect2_bridge(depth):
    """The C struct {int32 format; float depthParam[2];} memcpy'd before the PNG; kinect2_bridge
    leaves depthParam uninitialised and writes the format string without the codec."""
    ok, png = cv2.imencode(".png", depth, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    assert ok
    garbage = struct.pack("<i", 0) + bytes.fromhex("deadbeef") + struct.pack("<f", float("nan"))
    for fmt in ("16UC1; compressedDepth", "16UC1; compressedDepth png", "mono16; compressedDepth png"):
        out, enc = ci.decode_depth(fmt, garbage + png.tobytes())
        assert enc == "16UC1"
        np.testing.assert_array_equal(out, depth)


def test_32fc1_inverse_depth_quantisation():
    """32FC1 depth (metres) as compressed_depth_image_transport quantises it: v = a / z + b,
    a = q (q + 1), b = 1 - a / z_max (q = depth_quantization 100, z_max 10 m)."""
    z = np.array([[0.6, 1.2, 2.5], [3.3, 4.4, np.nan]], np.float32)
    q, zmax = 100.0, 10.0
    a = np.float32(q * (q + 1.0))
    b = np.float32(1.0 - a / zmax)
    v = np.where(np.isfinite(z), a / np.nan_to_num(z, nan=1.0) + b, 0).astype(np.uint16)
    ok, png = cv2.imencode(".png", v)
    data = struct.pack("<iff", 0, a, b) + png.tobytes()
    metres, enc = ci.decode_depth("32FC1; compressedDepth png", data)
    assert enc == "32FC1" and np.isnan(metres[1, 2])
    # quantisation step at z: z^2 / a (about 2 mm at 4.4 m)
    np.testing.assert_allclose(metres[np.isfinite(z)], z[np.isfinite(z)], atol=float(4.5**2 / a))
    mm = ci.depth_millimetres(metres, enc)
    assert mm.dtype == np.uint16 and mm[1, 2] == 0 and abs(int(mm[0, 0]) - 600) <= 1
    with pytest.raises(CompressedImageError, match=r"quantisation \(0.0, 0.0\) is unusable"):
        ci.decode_depth("32FC1; compressedDepth png", struct.pack("<iff", 0, 0.0, 0.0) + png.tobytes())


# ------------------------------------------------------------------------------ malformed
def test_truncated_payloads_are_clear_errors(colour, depth):
    jfmt, jpeg = ci.encode_colour(colour)
    pfmt, png = ci.encode_colour(colour, "png")
    dfmt, dep = ci.encode_depth(depth)
    cases = [
        (lambda: ci.decode_colour(jfmt, jpeg[: len(jpeg) // 2]), r"truncated JPEG \(no end-of-image marker"),
        (lambda: ci.decode_colour(pfmt, png[:-30]), r"truncated PNG \(no IEND chunk"),
        (lambda: ci.decode_colour(jfmt, b""), r"the data is not a JPEG file \(0 bytes"),
        (lambda: ci.decode_depth(dfmt, dep[:-100]), r"truncated PNG \(no IEND chunk"),
        (lambda: ci.decode_depth(dfmt, dep[:12]), r"truncated: 12 bytes, not more than the 12-byte config header"),
        (lambda: ci.decode_depth(dfmt, dep[:5]), r"truncated: 5 bytes"),
    ]
    for call, pattern in cases:
        with pytest.raises(CompressedImageError, match=pattern):
            call()


def test_wrong_format_strings_are_clear_errors(colour, depth):
    jfmt, jpeg = ci.encode_colour(colour)
    dfmt, dep = ci.encode_depth(depth)
    cases = [
        (lambda: ci.decode_colour(dfmt, dep), r"is a compressedDepth \(depth\) payload, not a colour image"),
        (lambda: ci.decode_depth(jfmt, jpeg), r"is not a compressedDepth payload"),
        (lambda: ci.decode_colour("bgr8; tiff compressed bgr8", jpeg), r"unsupported compressed format"),
        (lambda: ci.decode_colour("bgr8", jpeg), r"unsupported compressed format"),
        (lambda: ci.decode_colour("bgr8; png compressed bgr8", jpeg), r"but the data is a JPEG file"),
        (lambda: ci.decode_depth("16UC1; compressedDepth rvl", dep), r"only png is read"),
        (lambda: ci.decode_depth("bgr8; compressedDepth png", dep), r"depth encoding 'bgr8', expected 16UC1 or 32FC1"),
    ]
    for call, pattern in cases:
        with pytest.raises(CompressedImageError, match=pattern):
            call()


def test_wrong_headers_and_contents_are_clear_errors(colour, depth):
    dfmt, dep = ci.encode_depth(depth)
    png = dep[12:]
    mono = cv2.imencode(".jpg", colour[..., 1].copy())[1].tobytes()
    eight_bit = cv2.imencode(".png", (depth // 20).astype(np.uint8))[1].tobytes()
    cases = [
        (lambda: ci.decode_depth(dfmt, struct.pack("<iff", -1, 0, 0) + png),
         r"config header format -1, expected 0 \(INV_DEPTH\)"),
        (lambda: ci.decode_depth(dfmt, png), r"starts with a PNG signature, without the 12-byte compressedDepth"),
        (lambda: ci.decode_depth(dfmt, bytes(12) + b"GIF89a" + png), r"no PNG after the 12-byte config header"),
        (lambda: ci.decode_depth(dfmt, bytes(12) + eight_bit), r"PNG has 1 channel\(s\) of uint8, expected one 16-bit"),
        (lambda: ci.decode_depth(dfmt, dep, (240, 320)), r"depth image is 512x424, expected 320x240"),
        (lambda: ci.decode_colour("mono8; jpeg compressed mono8", mono), r"decoded 1 channel\(s\) of uint8, expected 3"),
        (lambda: ci.decode_colour("bgr8; jpeg compressed bgr8", b"\xff\xd8\xff" + bytes(200) + b"\xff\xd9"),
         r"JPEG data does not decode"),
    ]
    for call, pattern in cases:
        with pytest.raises(CompressedImageError, match=pattern):
            call()


def test_encoders_refuse_what_they_cannot_write(colour, depth):
    with pytest.raises(CompressedImageError, match=r"colour must be a non-empty \(H, W, 3\) uint8"):
        ci.encode_colour(depth)
    with pytest.raises(CompressedImageError, match="unknown colour codec 'webp'"):
        ci.encode_colour(colour, "webp")
    with pytest.raises(CompressedImageError, match="JPEG quality must be 1-100"):
        ci.encode_colour(colour, quality=0)
    with pytest.raises(CompressedImageError, match=r"depth must be a non-empty \(H, W\) uint16"):
        ci.encode_depth(depth.astype(np.float32))


# ------------------------------------------------------------------------------ the message
def test_cdr_round_trip_and_rclpy_agree(colour):
    fmt, data = ci.encode_colour(colour)
    raw = wire.build_compressed_image(fmt, data, 1_700_000_000_123_456_789, "kinect2_1_ir_optical_frame")
    msg = wire.parse_compressed_image(raw)
    assert msg.format == fmt and msg.data.tobytes() == data
    assert msg.header.stamp.ns == 1_700_000_000_123_456_789
    assert msg.header.frame_id == "kinect2_1_ir_optical_frame"
    rclpy_ser = pytest.importorskip("rclpy.serialization")
    from sensor_msgs.msg import CompressedImage

    back = rclpy_ser.deserialize_message(raw, CompressedImage)
    assert back.format == fmt and bytes(back.data) == data
    again = wire.parse_compressed_image(rclpy_ser.serialize_message(back))
    assert again.format == fmt and again.data.tobytes() == data
    with pytest.raises(wire.CdrError, match="truncated"):
        wire.parse_compressed_image(raw[: len(raw) // 2])


# ------------------------------------------------------------------------------ the bag layout
def test_topic_names_and_the_layout_of_a_bag():
    assert layout.camera_topic("kinect2_1", "depth", "compressed") == "/kinect2_1/sd/image_depth_rect/compressedDepth"
    assert layout.camera_topic("kinect2_1", "colour", "compressed") == "/kinect2_1/sd/image_color_rect/compressed"
    assert layout.camera_topic("kinect2_1", "info", "compressed") == "/kinect2_1/sd/camera_info"
    with pytest.raises(ValueError, match="unknown image transport 'theora'"):
        layout.camera_topic("kinect2_1", "depth", "theora")
    p = layout.parse_camera_topic
    assert p("/kinect2_2/sd/image_depth_rect") == ("kinect2_2", "depth", "raw")
    assert p("/kinect2_2/sd/image_depth_rect/compressedDepth") == ("kinect2_2", "depth", "compressed")
    assert p("/kinect2_2/sd/image_depth_rect/compressed") == ("kinect2_2", "depth", "compressed")  # kinect2_bridge
    assert p("/kinect2_2/sd/image_color_rect/compressed") == ("kinect2_2", "colour", "compressed")
    assert p("/kinect2_2/sd/points") == ("kinect2_2", "points", None)
    assert p("/kinect2_2/sd/image_color_rect/theora") is None and p("/groundtruth/kinect2_2/depth") is None

    compressed = ["/k1/sd/image_depth_rect/compressedDepth", "/k1/sd/image_color_rect/compressed",
                  "/k1/sd/camera_info", "/k1/sd/points", "/groundtruth/k1/labels"]
    assert set(layout.camera_streams(compressed)) == set(compressed[:4])
    # both recorded: read raw (else every frame twice); compressedDepth before the bridge's name
    both = compressed + ["/k1/sd/image_depth_rect", "/k2/sd/image_depth_rect/compressed",
                         "/k2/sd/image_depth_rect/compressedDepth", "/k2/sd/camera_info"]
    chosen = layout.camera_streams(both)
    assert {t for t, c in chosen.items() if c.stream == "depth"} == {"/k1/sd/image_depth_rect",
                                                                      "/k2/sd/image_depth_rect/compressedDepth"}
    assert layout.camera_transports(both) == {"k1": "raw", "k2": "compressed"}
    assert layout.camera_transports(compressed) == {"k1": "compressed"}
