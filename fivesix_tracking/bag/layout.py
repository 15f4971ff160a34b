"""The camera topics of a bag: iai_kinect2's raw SD names, or image_transport's compressed ones.

Per camera with base name ``B`` (DESIGN, "Node graph and topics")::

    stream   raw (transport "raw")        compressed (transport "compressed")
    depth    /B/sd/image_depth_rect       /B/sd/image_depth_rect/compressedDepth  (16UC1 PNG + header)
    colour   /B/sd/image_color_rect       /B/sd/image_color_rect/compressed       (JPEG or PNG)
    info     /B/sd/camera_info            (the same)
    points   /B/sd/points                 (the same)

image_transport names a transport's topic ``<image topic>/<transport>``; kinect2_bridge's own
compressed depth topic is ``/B/sd/image_depth_rect/compressed`` (format ``16UC1;
compressedDepth``), read here as compressed depth too. A bag that holds a camera's image both
raw and compressed is read raw (the same frames twice otherwise).
"""

from __future__ import annotations

from typing import Iterable, NamedTuple

RAW, COMPRESSED = "raw", "compressed"
TRANSPORTS = (RAW, COMPRESSED)
DEPTH, COLOUR, INFO, POINTS = "depth", "colour", "info", "points"  # as fivesix_tracking.pipeline

_IMAGES = {"image_depth_rect": DEPTH, "image_color_rect": COLOUR}
_OTHERS = {"camera_info": INFO, "points": POINTS}
_SUFFIX = {DEPTH: "compressedDepth", COLOUR: "compressed"}
_NAME = {DEPTH: "image_depth_rect", COLOUR: "image_color_rect", INFO: "camera_info", POINTS: "points"}


class CameraTopic(NamedTuple):
    """What one bag topic carries: the camera's base name, the stream, and for an image the
    transport (``raw`` / ``compressed``; ``None`` for camera_info and points)."""

    camera: str
    stream: str
    transport: str | None


def camera_topic(base: str, stream: str, transport: str = RAW) -> str:
    """The topic of camera ``base``'s ``stream`` (``depth``, ``colour``, ``info``, ``points``) under
    ``transport`` (images only; the others have one topic).

    Raises:
        ValueError: an unknown stream or transport.
    """
    if stream not in _NAME:
        raise ValueError(f"unknown camera stream {stream!r} (one of {', '.join(_NAME)})")
    if transport not in TRANSPORTS:
        raise ValueError(f"unknown image transport {transport!r} (one of {', '.join(TRANSPORTS)})")
    topic = f"/{base}/sd/{_NAME[stream]}"
    return f"{topic}/{_SUFFIX[stream]}" if transport == COMPRESSED and stream in _SUFFIX else topic


def parse_camera_topic(topic: str) -> CameraTopic | None:
    """What ``topic`` carries (see the module docstring), or None for any other topic."""
    parts = topic.strip("/").split("/")
    if len(parts) < 3 or parts[1] != "sd":
        return None
    if len(parts) == 3:
        if parts[2] in _IMAGES:
            return CameraTopic(parts[0], _IMAGES[parts[2]], RAW)
        if parts[2] in _OTHERS:
            return CameraTopic(parts[0], _OTHERS[parts[2]], None)
        return None
    if len(parts) == 4 and parts[2] in _IMAGES:
        stream = _IMAGES[parts[2]]
        if parts[3] == _SUFFIX[stream] or (stream == DEPTH and parts[3] == _SUFFIX[COLOUR]):
            return CameraTopic(parts[0], stream, COMPRESSED)
    return None


def camera_streams(topics: Iterable[str]) -> dict[str, CameraTopic]:
    """The camera topics to read from a bag holding ``topics``: every camera_info and points
    topic, and per camera and image stream one topic, the raw one where both are there (and
    image_transport's ``compressedDepth`` before kinect2_bridge's ``compressed`` depth)."""
    found = {t: ct for t in topics if (ct := parse_camera_topic(t)) is not None}
    best: dict[tuple[str, str], str] = {}

    def rank(t: str) -> int:
        ct = found[t]
        return 0 if ct.transport == RAW else 1 if t.endswith(_SUFFIX.get(ct.stream, "")) else 2

    for t, ct in sorted(found.items()):
        if ct.transport is None:
            continue
        key = (ct.camera, ct.stream)
        if key not in best or rank(t) < rank(best[key]):
            best[key] = t
    chosen = set(best.values())
    return {t: ct for t, ct in found.items() if ct.transport is None or t in chosen}


def camera_transports(topics: Iterable[str]) -> dict[str, str]:
    """Per camera base name, the transport a reader of a bag holding ``topics`` takes its images
    from (:func:`camera_streams`): that of its depth images, else of its colour ones."""
    out: dict[str, str] = {}
    for ct in sorted(camera_streams(topics).values(), key=lambda c: c.stream != DEPTH):
        if ct.transport is not None:
            out.setdefault(ct.camera, ct.transport)
    return out
