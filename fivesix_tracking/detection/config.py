"""Every threshold of the detection stage (thesis 3.2), as frozen dataclasses.

Defaults are the values tuned on the synthetic workcell (see the module docstrings of
``colour``, ``region_growing`` and ``background`` for what each one does). A config file or a
ROS parameter tree reaches them through :meth:`DetectionConfig.from_dict`, which accepts nested
mappings or dotted keys (``{"growing.depth_step_mm": 100}``) and raises
:class:`DetectionConfigError` naming the key and what was expected.

Hue is OpenCV's 0..179 (degrees / 2); saturation and value are 0..255. A hue range whose low end
is above its high end wraps through red (``(170, 10)``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping


class DetectionError(ValueError):
    """Input the detection stage cannot work with (wrong size, dtype or shape, bad config)."""


class DetectionConfigError(DetectionError):
    """A detection config value is missing, unknown or out of range. The message names the key."""


# -- value checkers (each returns the normalised value or raises with the key's name) ------------

def _fail(key: str, expected: str, got: Any) -> None:
    raise DetectionConfigError(f"{key}: expected {expected}, got {got!r}")


def _int(key: str, v: Any, lo: int | None = None, hi: int | None = None) -> int:
    rng = f" in [{lo}, {hi}]" if lo is not None and hi is not None else (f" >= {lo}" if lo is not None else "")
    if isinstance(v, bool) or not isinstance(v, (int, float)) or isinstance(v, float) and not v.is_integer():
        _fail(key, f"an integer{rng}", v)
    v = int(v)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        _fail(key, f"an integer{rng}", v)
    return v


def _float(key: str, v: Any, lo: float | None = None, hi: float | None = None, lo_open: bool = False) -> float:
    if lo is not None and hi is not None:
        rng = f" in {'(' if lo_open else '['}{lo}, {hi}]"
    elif lo is not None:
        rng = f" {'>' if lo_open else '>='} {lo}"
    else:
        rng = ""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        _fail(key, f"a finite number{rng}", v)
    v = float(v)
    if lo is not None and (v < lo or (lo_open and v == lo)):
        _fail(key, f"a finite number{rng}", v)
    if hi is not None and v > hi:
        _fail(key, f"a finite number{rng}", v)
    return v


def _bool(key: str, v: Any) -> bool:
    if not isinstance(v, bool):
        _fail(key, "true or false", v)
    return v


def _seq(key: str, v: Any, n: int, what: str) -> list:
    if isinstance(v, (str, bytes, Mapping)) or not hasattr(v, "__len__") or len(v) != n:
        _fail(key, f"a list of {n} {what}", v)
    return list(v)


def _pair_int(key: str, v: Any, lo: int, hi: int) -> tuple[int, int]:
    a, b = _seq(key, v, 2, f"integers in [{lo}, {hi}]")
    return (_int(key, a, lo, hi), _int(key, b, lo, hi))


def _odd_size(key: str, v: Any) -> int:
    """A structuring element size: 0 or 1 = off, else an odd number of pixels."""
    v = _int(key, v, 0, 99)
    if v > 1 and v % 2 == 0:
        _fail(key, "0 (off) or an odd kernel size in pixels", v)
    return v


# -- the dataclasses ----------------------------------------------------------------------------

# Where the clinician can be, workcell frame (m): behind the table's near edge up to its far
# side, from the -Y wall to past the +Y walk-in start, off the floor.
PERSON_ZONE = ((-0.8, 1.3), (-1.45, 2.0), (0.02, 2.6))
# Where the ceiling robot can be (its base at x = 1.05 m, 2.3-2.6 m up; links reach back to
# x = 0.46 m and down to 1.2 m).
ROBOT_ZONE = ((0.42, 2.4), (-1.45, 1.45), (1.05, 2.9))

# The ceiling robot's base (synth.scene.robot_primitives: the mount's lowest point).
ROBOT_BASE = (1.05, 0.0, 2.32)
# Where a near camera's distance is measured from (the clinician's chest at the station, workcell
# origin) and the distance that splits near (~1.2-1.7 m) from far (~2.1-2.5 m) cameras.
STATION_POINT = (0.0, 0.0, 1.2)
NEAR_MAX_M = 1.9


@dataclass(frozen=True)
class HSVRange:
    """An HSV box. ``h`` wraps through red when its low end is above its high end."""

    h: tuple[int, int]
    s: tuple[int, int]
    v: tuple[int, int]

    @staticmethod
    def parse(key: str, d: Any, default: "HSVRange") -> "HSVRange":
        """An :class:`HSVRange` from a mapping of ``h``, ``s``, ``v`` pairs over ``default`` (``h`` may wrap:
        low > high, the red hues).

        Raises:
            DetectionConfigError: an unknown key, a value out of range (h 0..179, s and v 0..255) or an
                s/v pair with low > high; the message starts with the full key.
        """
        vals = _mapping(key, d, ("h", "s", "v"))
        h = _pair_int(f"{key}.h", vals.get("h", default.h), 0, 179)
        s = _pair_int(f"{key}.s", vals.get("s", default.s), 0, 255)
        v = _pair_int(f"{key}.v", vals.get("v", default.v), 0, 255)
        if s[0] > s[1]:
            _fail(f"{key}.s", "[low, high] with low <= high", list(s))
        if v[0] > v[1]:
            _fail(f"{key}.v", "[low, high] with low <= high", list(v))
        return HSVRange(h, s, v)


@dataclass(frozen=True)
class ColourConfig:
    """Colour seeds (thesis 3.2.1.1.1-2): HSV boxes and the morphology that cleans them.

    Per colour: remove groups below ``min_group_px``, close with a ``close_px`` ellipse, remove
    groups below ``min_blob_px``, keep the ``*_blobs`` largest. The table only loses its specks
    (an opening, or groups below ``table_min_group_px``): noise there is harmless (3.2.1.1.2).
    """

    # Tuned on rendered frames of all four cameras (per-camera white balance 0.9-1.1, exposure
    # 0.85-1.15): gown H 98-120, gloves 158-171, drape 66-80; margins of about 5 hue units.
    gown: HSVRange = HSVRange((93, 126), (60, 255), (40, 255))
    glove: HSVRange = HSVRange((150, 178), (45, 170), (110, 255))
    table: HSVRange = HSVRange((55, 90), (55, 255), (40, 255))
    min_group_px: int = 10
    close_px: int = 5
    min_blob_px: int = 50
    gown_blobs: int = 1
    glove_blobs: int = 2
    table_open_px: int = 3  # the table's small groups go by an opening (cheaper than labelling) ...
    table_min_group_px: int = 0  # ... or by size, as the thesis did (0 = off)
    # Not in the thesis: blobs are split where the depth jumps by this much (mm; 0 = off), so
    # the gown seen in front of the blue cupboard is not one blob with it ...
    split_depth_mm: float = 100.0
    gown_join_m: float = 0.6  # gown pieces whose centroid is this close to the largest's are kept
    # ... and with extrinsics, a gown/glove blob competes for "largest" only if the
    # centroid of its 3D points is in this workcell box (the clinician's side of the table;
    # the blue cupboard stands outside it). None = off.
    seed_zone: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] | None = PERSON_ZONE


@dataclass(frozen=True)
class GrowingConfig:
    """Region growing (thesis Algorithm 1) and the preparation of its input (thesis 3.2.1.1.3)."""

    depth_step_mm: float = 100.0  # grow while |depth(seed) - depth(neighbour)| < this
    neighbourhood: int = 8  # 4 (von Neumann) or 8 (Moore)
    adjacency: int = 1  # neighbour distance in pixels (thesis Fig. 3.17)
    max_iterations: int = 200_000  # seeds processed before giving up (a runaway grow)
    # Not in the thesis: a neighbour without depth is looked through, up to this many pixels
    # along its direction (dark hair returns depth only here and there). 0 = the thesis.
    bridge_holes: int = 2
    # Not in the thesis: a grown pixel whose depth lies more than this inside its 8 neighbours'
    # depth range (a mixed "flying" pixel on a depth edge) grows nothing, so a chain of them is
    # not a bridge from a limb onto the wall behind it. Half the depth step: a pixel between two
    # surfaces a step or more apart. 0 = the thesis.
    flying_margin_mm: float = 50.0
    seed_erode_px: int = 5  # shrink the colour mask so every seed is on the person
    table_dilate_px: int = 9  # grow the table mask over colour/depth lag ...
    table_front_mm: float = 30.0  # ... but not onto what is this far in front of it (0 = thesis)
    # with extrinsics, green pixels higher than this (m) are not the table (the drape and the
    # covered mannequin stay below 1.08 m; an arm seen with the colour of the drape behind it,
    # through the colour/depth lag, is above it). None = off.
    table_max_height_m: float | None = 1.12
    close_px: int = 5  # closing of the final mask
    points_before_close: bool = True  # points from the mask before the closing (not in the thesis)
    remove_uncoloured_rows: bool = True  # drop the top/bottom strips the colour camera misses
    # Not in the thesis: pixels within this height of the workcell floor (z = 0) are excluded
    # like the table, so a grow down the legs cannot spread over the floor. Needs extrinsics.
    floor_margin_m: float = 0.04
    use_floor: bool = True


@dataclass(frozen=True)
class BackgroundConfig:
    """Depth background subtraction for street clothes (thesis 3.2.1.2)."""

    threshold_mm: float = 100.0  # foreground where background - frame > threshold
    n_frames: int = 1  # frames the model is learnt from (thesis: the first frame)
    percentile: float = 50.0  # per-pixel statistic of the valid depths (50 = median)
    new_depth_max_mm: float = 3500.0  # no background depth, frame nearer than this: foreground
    fill_holes_px: int = 7  # small holes of the model are filled from around them (0 = off)
    open_px: int = 3
    close_px: int = 5
    min_group_px: int = 10
    min_blob_px: int = 150  # blobs kept must have this many pixels ...
    max_blobs: int = 6  # ... and at most this many of the largest are kept
    min_blob_ratio: float = 0.02  # ... and each at least this share of the largest one
    points_before_close: bool = True  # points only from foreground pixels (not the closing's)
    # Not in the thesis: the kept blobs' interiors (eroded by seed_erode_px) grow over the raw
    # foreground with this depth step, looking through this many holes (dark hair's sparse
    # returns come back, the flying pixels along the silhouette stay out of the points); -1 = off
    grow_bridge: int = 2
    grow_step_mm: float = 100.0
    seed_erode_px: int = 5
    # Not in the thesis: where a frame sees further than the model by this much (mm), the model
    # takes the frame's depth (what stood in front when it was learnt has gone). 0 = off.
    reveal_mm: float = 150.0
    use_floor: bool = True  # exclude the floor band (GrowingConfig.floor_margin_m), needs extrinsics


@dataclass(frozen=True)
class RobotConfig:
    """Robot arm by region growing from a fixed seed box (thesis appendix A).

    ``seed_box`` is (u0, v0, u1, v1) in pixels, inclusive-exclusive; seeds are its pixels whose
    depth is inside ``seed_depth_mm``. ``None`` disables the robot segmentation.
    """

    seed_box: tuple[int, int, int, int] | None = None
    seed_depth_mm: tuple[float, float] = (500.0, 2100.0)
    depth_step_mm: float = 60.0
    neighbourhood: int = 8
    adjacency: int = 1
    max_iterations: int = 100_000
    close_px: int = 3
    remove_dilate_px: int = 5  # the robot mask kept out of the person is dilated by this
    # Not in the thesis: with extrinsics, the robot grows only inside this workcell box, the arm's
    # reach (its tool stays above ~1.2 m and beyond x = 0.45 m): not onto the table, the floor or
    # the clinician's body when a hand touches it. None = off.
    zone: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] | None = ROBOT_ZONE
    # Not in the thesis: where the robot's base is (workcell frame, m; the ceiling mount's lowest
    # point, where the first link starts) and the radius about it the robot always fills whatever
    # its joints do. A camera with extrinsics and no seed_box seeds the robot in the projection
    # of that ball (:func:`derived_robot_seed`); None = no derivation.
    base_m: tuple[float, float, float] | None = ROBOT_BASE
    seed_radius_m: float = 0.15


@dataclass(frozen=True)
class PointsConfig:
    """Mask -> 3D points (thesis 3.2.2) and the removal of points far from the person."""

    min_depth_mm: int = 500
    max_depth_mm: int = 4500
    # points further than this from the robust centre (median) of the cloud are removed; 0 = off
    max_distance_from_centre_m: float = 1.6
    # ((xmin, xmax), (ymin, ymax), (zmin, zmax)) in the workcell frame, applied when the
    # segmenter knows its extrinsics; None = off
    workcell_box: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] | None = PERSON_ZONE


@dataclass(frozen=True)
class RoiConfig:
    """Segmentation that uses the previous frame (issue 14; colour mode only).

    A frame is segmented inside a region of interest: the last result's person box and robot
    box, each grown by the most a point can move in the frame interval (``max_speed_mps`` times
    the time since the last frame, projected at the nearest depth the last mask had) plus
    ``pad_px``, together with the robot's seed box. The same steps run on that window of the
    images as on the whole frame (the same result while the person and the robot stay inside
    it). A full-frame pass instead: the first frame, every ``full_every``-th frame, after a gap
    of more than ``max_dt_s`` (or a stamp going back), when the window would cover more than
    ``max_fraction`` of the image, and again on the same frame when the window's result comes
    within ``edge_px`` of the window's edge (the person or the robot may be leaving it) or finds
    no person. ``enabled`` false: every frame is a full-frame pass (the thesis).
    """

    enabled: bool = True
    max_speed_mps: float = 2.5  # faster than the 5six wrists (about 1.6 m/s) and the robot
    pad_px: int = 10  # more than edge_px: a person who does not move stays inside
    edge_px: int = 8  # beyond the table exclusion's reach from an edge (its opening and dilation)
    full_every: int = 15  # a full-frame pass at least every this many frames (0.5 s at 30 Hz)
    max_dt_s: float = 0.5
    max_fraction: float = 0.65  # a larger window costs about what the whole frame does (its copies)
    default_dt_s: float = 0.2  # the frame interval when the frames carry no stamps


# Defaults per camera of the default rig (synth.rig.DEFAULT_RIG): near cameras 100 mm, far 50 mm
# (thesis 3.2.1.2); the robot seed boxes are where the robot's first link (3, 4) or its second
# link (1, 2: the base is above their view) always crosses the top rows, in front of walls
# more than 2.5 m away.
DEFAULT_ROBOT_SEED_BOXES: dict[str, tuple[int, int, int, int]] = {
    "kinect2_1": (326, 0, 474, 10),
    "kinect2_2": (40, 0, 188, 10),
    "kinect2_3": (346, 0, 396, 14),
    "kinect2_4": (112, 0, 162, 14),
}
NEAR_CAMERAS = ("kinect2_1", "kinect2_2")
# The poses the default boxes were tuned for (synth.rig.DEFAULT_RIG): a camera of that name
# elsewhere gets derived values, not the default rig's pixel windows.
DEFAULT_CAMERA_POSITIONS: dict[str, tuple[float, float, float]] = {
    "kinect2_1": (-0.30, -1.00, 2.20), "kinect2_2": (-0.30, 1.00, 2.20),
    "kinect2_3": (2.05, -1.05, 2.25), "kinect2_4": (2.05, 1.05, 2.25),
}
MODES = ("colour", "background")


def is_near(T_world_cam, station=STATION_POINT, near_max_m: float = NEAR_MAX_M) -> bool:
    """A near camera (100 mm background threshold) is nearer the station than ``near_max_m``."""
    t = [float(T_world_cam[i][3]) for i in range(3)]
    return math.dist(t, station) < near_max_m


def at_default_pose(name: str, T_world_cam, tol_m: float = 0.15) -> bool:
    """Whether camera ``name`` sits where the default rig's camera of that name does."""
    p = DEFAULT_CAMERA_POSITIONS.get(name)
    return p is not None and math.dist([float(T_world_cam[i][3]) for i in range(3)], p) < tol_m


def derived_robot_seed(T_world_cam, intrinsics, base=ROBOT_BASE, radius_m: float = 0.15,
                       min_visible: float = 0.1, margin_mm: float = 150.0):
    """The robot seed region of a camera from the workcell geometry: the pixel box of the
    projection of the ball of ``radius_m`` about the robot's ``base`` (the part of the arm that
    is there whatever its joints do), and the depth range of that ball (mm, +-``margin_mm``).
    None when less than ``min_visible`` of the ball's surface projects into the image (the base
    is out of view: no robot seeds for this camera). Takes any 4x4 camera -> workcell transform
    and :class:`~fivesix_tracking.camera.Intrinsics`."""
    import numpy as np

    if base is None:
        return None
    n = 400
    i = np.arange(n) + 0.5
    phi, th = np.arccos(1 - 2 * i / n), np.pi * (1 + 5 ** 0.5) * i
    pts = np.asarray(base, float) + radius_m * np.stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi),
                                                         np.cos(phi)], 1)
    T = np.asarray(T_world_cam, float)
    pc = (pts - T[:3, 3]) @ T[:3, :3]  # workcell -> camera
    ok = pc[:, 2] > 0.3
    if not ok.any():
        return None
    u = intrinsics.fx * pc[ok, 0] / pc[ok, 2] + intrinsics.cx
    v = intrinsics.fy * pc[ok, 1] / pc[ok, 2] + intrinsics.cy
    inside = (u >= 0) & (u < intrinsics.width) & (v >= 0) & (v < intrinsics.height)
    if inside.sum() < min_visible * n:
        return None
    box = (int(u[inside].min()), int(v[inside].min()), int(u[inside].max()) + 1, int(v[inside].max()) + 1)
    z = pc[ok, 2] * 1000.0
    return box, (float(max(0.0, z.min() - margin_mm)), float(z.max() + margin_mm))


@dataclass(frozen=True)
class DetectionConfig:
    """Everything one camera's segmenter needs."""

    mode: str = "colour"
    colour: ColourConfig = field(default_factory=ColourConfig)
    growing: GrowingConfig = field(default_factory=GrowingConfig)
    background: BackgroundConfig = field(default_factory=BackgroundConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    points: PointsConfig = field(default_factory=PointsConfig)
    roi: RoiConfig = field(default_factory=RoiConfig)

    @staticmethod
    def for_camera(name: str, mode: str = "colour", near: bool | None = None,
                   T_world_cam=None) -> "DetectionConfig":
        """The tuned defaults for a camera: the near (100 mm) or far (50 mm) background threshold
        and, for the default rig's cameras, the robot seed box. ``near`` defaults to the camera's
        distance from the station (:func:`is_near`) when ``T_world_cam`` is given, else to whether
        ``name`` is kinect2_1 or kinect2_2. With ``T_world_cam``, a default camera name away from
        its default pose gets no pixel seed box (the segmenter derives one from the robot's base,
        :func:`derived_robot_seed`)."""
        if near is None:
            near = is_near(T_world_cam) if T_world_cam is not None else name in NEAR_CAMERAS
        bg = BackgroundConfig(threshold_mm=100.0 if near else 50.0)
        box = DEFAULT_ROBOT_SEED_BOXES.get(name)
        if T_world_cam is not None and not at_default_pose(name, T_world_cam):
            box = None
        robot = RobotConfig(seed_box=box)
        return DetectionConfig(mode=mode, background=bg, robot=robot)

    @staticmethod
    def thesis(name: str = "", mode: str = "colour", near: bool | None = None) -> "DetectionConfig":
        """:meth:`for_camera` with every addition to the thesis switched off (for side-by-side
        comparison, as the tracker's ``seed`` profile): no depth split or zone for the colour
        blobs, no hole bridging, the plain table dilation, the closed mask's points, no floor
        band, no robot reach box, the background learnt once and never updated or grown."""
        c = DetectionConfig.for_camera(name, mode, near)
        return dataclasses.replace(
            c,
            colour=dataclasses.replace(c.colour, split_depth_mm=0.0, gown_join_m=0.0, seed_zone=None),
            growing=dataclasses.replace(c.growing, bridge_holes=0, flying_margin_mm=0.0, table_front_mm=0.0, table_max_height_m=None,
                                        points_before_close=False, use_floor=False),
            background=dataclasses.replace(c.background, fill_holes_px=0, points_before_close=False, grow_bridge=-1,
                                           reveal_mm=0.0, use_floor=False),
            robot=dataclasses.replace(c.robot, zone=None),
            points=dataclasses.replace(c.points, workcell_box=None),
        )

    @staticmethod
    def from_dict(d: Mapping[str, Any] | None, base: "DetectionConfig | None" = None,
                  key: str = "detection") -> "DetectionConfig":
        """Build from a (nested or dotted-key) mapping over ``base`` (default: the defaults).

        Unknown keys, wrong types and out-of-range values raise :class:`DetectionConfigError`
        whose message starts with the full key (``key`` is its prefix).
        """
        base = base if base is not None else DetectionConfig()
        d = _mapping(key, _undot(key, d or {}), ("mode", "colour", "growing", "background", "robot", "points",
                                                         "roi"))
        mode = d.get("mode", base.mode)
        if mode not in MODES:
            _fail(f"{key}.mode", "'colour' or 'background'", mode)
        return DetectionConfig(
            mode=mode,
            colour=_parse_colour(f"{key}.colour", d.get("colour", {}), base.colour),
            growing=_parse_growing(f"{key}.growing", d.get("growing", {}), base.growing),
            background=_parse_background(f"{key}.background", d.get("background", {}), base.background),
            robot=_parse_robot(f"{key}.robot", d.get("robot", {}), base.robot),
            points=_parse_points(f"{key}.points", d.get("points", {}), base.points),
            roi=_parse_roi(f"{key}.roi", d.get("roi", {}), base.roi),
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (lists for tuples), the inverse of :meth:`from_dict`."""
        def conv(x):
            if dataclasses.is_dataclass(x):
                return {f.name: conv(getattr(x, f.name)) for f in dataclasses.fields(x)}
            if isinstance(x, tuple):
                return [conv(y) for y in x]
            return x
        return conv(self)


# -- parsing ------------------------------------------------------------------------------------

def _undot(key: str, d: Any) -> Any:
    """Expand dotted keys ({"a.b": 1} -> {"a": {"b": 1}}), recursively."""
    if not isinstance(d, Mapping):
        return d
    out: dict[str, Any] = {}
    for k, v in d.items():
        if not isinstance(k, str):
            _fail(f"{key}.{k}", "string keys", k)
        parts = k.split(".")
        node = out
        for p in parts[:-1]:
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                _fail(f"{key}.{p}", "a mapping", nxt)
            node = nxt
        leaf = parts[-1]
        v = _undot(f"{key}.{k}", v)
        if isinstance(v, Mapping) and isinstance(node.get(leaf), dict):
            node[leaf].update(v)
        else:
            node[leaf] = v
    return out


def _mapping(key: str, d: Any, allowed: tuple[str, ...]) -> Mapping[str, Any]:
    if not isinstance(d, Mapping):
        _fail(key, f"a mapping with keys {', '.join(allowed)}", d)
    for k in d:
        if k not in allowed:
            raise DetectionConfigError(f"{key}.{k}: unknown key; expected one of {', '.join(allowed)}")
    return d


def _names(cls) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


def _box(key: str, box: Any):
    if box is None:
        return None
    rows = _seq(key, box, 3, "[min, max] pairs (x, y, z, metres)")
    out = []
    for axis, r in zip("xyz", rows):
        k = f"{key}.{axis}"
        a, c = _seq(k, r, 2, "numbers [min, max] in metres")
        a, c = _float(k, a), _float(k, c)
        if a >= c:
            _fail(k, "[min, max] with min < max", [a, c])
        out.append((a, c))
    return tuple(out)


def _parse_colour(key: str, d: Any, b: ColourConfig) -> ColourConfig:
    d = _mapping(key, d, _names(ColourConfig))
    g = lambda n: d.get(n, getattr(b, n))  # noqa: E731
    return ColourConfig(
        gown=HSVRange.parse(f"{key}.gown", d.get("gown", {}), b.gown),
        glove=HSVRange.parse(f"{key}.glove", d.get("glove", {}), b.glove),
        table=HSVRange.parse(f"{key}.table", d.get("table", {}), b.table),
        min_group_px=_int(f"{key}.min_group_px", g("min_group_px"), 0),
        close_px=_odd_size(f"{key}.close_px", g("close_px")),
        min_blob_px=_int(f"{key}.min_blob_px", g("min_blob_px"), 0),
        gown_blobs=_int(f"{key}.gown_blobs", g("gown_blobs"), 0, 64),
        glove_blobs=_int(f"{key}.glove_blobs", g("glove_blobs"), 0, 64),
        table_open_px=_odd_size(f"{key}.table_open_px", g("table_open_px")),
        table_min_group_px=_int(f"{key}.table_min_group_px", g("table_min_group_px"), 0),
        split_depth_mm=_float(f"{key}.split_depth_mm", g("split_depth_mm"), 0.0, 10000.0),
        gown_join_m=_float(f"{key}.gown_join_m", g("gown_join_m"), 0.0, 10.0),
        seed_zone=_box(f"{key}.seed_zone", g("seed_zone")),
    )


def _neigh(key: str, v: Any) -> int:
    v = _int(key, v)
    if v not in (4, 8):
        _fail(key, "4 or 8", v)
    return v


def _parse_growing(key: str, d: Any, b: GrowingConfig) -> GrowingConfig:
    d = _mapping(key, d, _names(GrowingConfig))
    g = lambda n: d.get(n, getattr(b, n))  # noqa: E731
    return GrowingConfig(
        depth_step_mm=_float(f"{key}.depth_step_mm", g("depth_step_mm"), 0.0, 10000.0, lo_open=True),
        neighbourhood=_neigh(f"{key}.neighbourhood", g("neighbourhood")),
        adjacency=_int(f"{key}.adjacency", g("adjacency"), 1, 100),
        max_iterations=_int(f"{key}.max_iterations", g("max_iterations"), 1),
        bridge_holes=_int(f"{key}.bridge_holes", g("bridge_holes"), 0, 50),
        flying_margin_mm=_float(f"{key}.flying_margin_mm", g("flying_margin_mm"), 0.0, 10000.0),
        seed_erode_px=_odd_size(f"{key}.seed_erode_px", g("seed_erode_px")),
        table_dilate_px=_odd_size(f"{key}.table_dilate_px", g("table_dilate_px")),
        table_front_mm=_float(f"{key}.table_front_mm", g("table_front_mm"), 0.0, 10000.0),
        table_max_height_m=(None if g("table_max_height_m") is None
                            else _float(f"{key}.table_max_height_m", g("table_max_height_m"), -10.0, 10.0)),
        close_px=_odd_size(f"{key}.close_px", g("close_px")),
        points_before_close=_bool(f"{key}.points_before_close", g("points_before_close")),
        remove_uncoloured_rows=_bool(f"{key}.remove_uncoloured_rows", g("remove_uncoloured_rows")),
        floor_margin_m=_float(f"{key}.floor_margin_m", g("floor_margin_m"), 0.0, 2.0),
        use_floor=_bool(f"{key}.use_floor", g("use_floor")),
    )


def _parse_background(key: str, d: Any, b: BackgroundConfig) -> BackgroundConfig:
    d = _mapping(key, d, _names(BackgroundConfig))
    g = lambda n: d.get(n, getattr(b, n))  # noqa: E731
    return BackgroundConfig(
        threshold_mm=_float(f"{key}.threshold_mm", g("threshold_mm"), 0.0, 10000.0, lo_open=True),
        n_frames=_int(f"{key}.n_frames", g("n_frames"), 1, 1000),
        percentile=_float(f"{key}.percentile", g("percentile"), 0.0, 100.0),
        new_depth_max_mm=_float(f"{key}.new_depth_max_mm", g("new_depth_max_mm"), 0.0, 20000.0),
        fill_holes_px=_odd_size(f"{key}.fill_holes_px", g("fill_holes_px")),
        open_px=_odd_size(f"{key}.open_px", g("open_px")),
        close_px=_odd_size(f"{key}.close_px", g("close_px")),
        min_group_px=_int(f"{key}.min_group_px", g("min_group_px"), 0),
        min_blob_px=_int(f"{key}.min_blob_px", g("min_blob_px"), 0),
        max_blobs=_int(f"{key}.max_blobs", g("max_blobs"), 1, 255),
        min_blob_ratio=_float(f"{key}.min_blob_ratio", g("min_blob_ratio"), 0.0, 1.0),
        points_before_close=_bool(f"{key}.points_before_close", g("points_before_close")),
        reveal_mm=_float(f"{key}.reveal_mm", g("reveal_mm"), 0.0, 20000.0),
        grow_bridge=_int(f"{key}.grow_bridge", g("grow_bridge"), -1, 50),
        grow_step_mm=_float(f"{key}.grow_step_mm", g("grow_step_mm"), 0.0, 10000.0, lo_open=True),
        seed_erode_px=_odd_size(f"{key}.seed_erode_px", g("seed_erode_px")),
        use_floor=_bool(f"{key}.use_floor", g("use_floor")),
    )


def _parse_robot(key: str, d: Any, b: RobotConfig) -> RobotConfig:
    d = _mapping(key, d, _names(RobotConfig))
    g = lambda n: d.get(n, getattr(b, n))  # noqa: E731
    box = g("seed_box")
    if box is not None:
        vals = _seq(f"{key}.seed_box", box, 4, "integers [u0, v0, u1, v1] (pixels, u0 < u1, v0 < v1)")
        u0, v0, u1, v1 = (_int(f"{key}.seed_box", x, 0, 100000) for x in vals)
        if u0 >= u1 or v0 >= v1:
            _fail(f"{key}.seed_box", "[u0, v0, u1, v1] with u0 < u1 and v0 < v1", list(vals))
        box = (u0, v0, u1, v1)
    lo, hi = _seq(f"{key}.seed_depth_mm", g("seed_depth_mm"), 2, "numbers [low, high] in mm")
    lo = _float(f"{key}.seed_depth_mm", lo, 0.0)
    hi = _float(f"{key}.seed_depth_mm", hi, 0.0)
    if lo >= hi:
        _fail(f"{key}.seed_depth_mm", "[low, high] with low < high", [lo, hi])
    base = g("base_m")
    if base is not None:
        vals = _seq(f"{key}.base_m", base, 3, "numbers [x, y, z] (workcell frame, m)")
        base = tuple(_float(f"{key}.base_m", x, -100.0, 100.0) for x in vals)
    return RobotConfig(
        seed_box=box,
        seed_depth_mm=(lo, hi),
        base_m=base,
        seed_radius_m=_float(f"{key}.seed_radius_m", g("seed_radius_m"), 0.0, 5.0, lo_open=True),
        depth_step_mm=_float(f"{key}.depth_step_mm", g("depth_step_mm"), 0.0, 10000.0, lo_open=True),
        neighbourhood=_neigh(f"{key}.neighbourhood", g("neighbourhood")),
        adjacency=_int(f"{key}.adjacency", g("adjacency"), 1, 100),
        max_iterations=_int(f"{key}.max_iterations", g("max_iterations"), 1),
        close_px=_odd_size(f"{key}.close_px", g("close_px")),
        remove_dilate_px=_odd_size(f"{key}.remove_dilate_px", g("remove_dilate_px")),
        zone=_box(f"{key}.zone", g("zone")),
    )


def _parse_points(key: str, d: Any, b: PointsConfig) -> PointsConfig:
    d = _mapping(key, d, _names(PointsConfig))
    g = lambda n: d.get(n, getattr(b, n))  # noqa: E731
    lo = _int(f"{key}.min_depth_mm", g("min_depth_mm"), 0, 65535)
    hi = _int(f"{key}.max_depth_mm", g("max_depth_mm"), 1, 65535)
    if lo >= hi:
        _fail(f"{key}.max_depth_mm", f"a value above min_depth_mm ({lo})", hi)
    box = _box(f"{key}.workcell_box", g("workcell_box"))
    return PointsConfig(
        min_depth_mm=lo,
        max_depth_mm=hi,
        max_distance_from_centre_m=_float(f"{key}.max_distance_from_centre_m", g("max_distance_from_centre_m"), 0.0),
        workcell_box=box,
    )


def _parse_roi(key: str, d: Any, b: RoiConfig) -> RoiConfig:
    d = _mapping(key, d, _names(RoiConfig))
    g = lambda n: d.get(n, getattr(b, n))  # noqa: E731
    return RoiConfig(
        enabled=_bool(f"{key}.enabled", g("enabled")),
        max_speed_mps=_float(f"{key}.max_speed_mps", g("max_speed_mps"), 0.0, 100.0),
        pad_px=_int(f"{key}.pad_px", g("pad_px"), 0, 10000),
        edge_px=_int(f"{key}.edge_px", g("edge_px"), 0, 10000),
        full_every=_int(f"{key}.full_every", g("full_every"), 1, 1_000_000),
        max_dt_s=_float(f"{key}.max_dt_s", g("max_dt_s"), 0.0, 1000.0, lo_open=True),
        max_fraction=_float(f"{key}.max_fraction", g("max_fraction"), 0.0, 1.0, lo_open=True),
        default_dt_s=_float(f"{key}.default_dt_s", g("default_dt_s"), 0.0, 1000.0, lo_open=True),
    )
