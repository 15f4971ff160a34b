"""Warm-ups: each core's numba kernels run once on made-up input, so they are compiled (or
loaded from numba's cache) when a node starts and not on its first real frame. A node calls
these before it subscribes; nothing they touch is kept.

numba compiles one specialisation per argument type, and a read-only array is a type of its
own: images and clouds from messages or bags are read-only views (``np.frombuffer``), so the
warm-ups feed read-only input as well as writable. Every kernel is ``cache=True``: compiled
once per install (``fivesix warm-up``, run by ``make venv``: :func:`warm_up_all`), then each
node process loads the machine code from numba's cache beside the package's modules.
"""

from __future__ import annotations

import numpy as np

from .camera import SD_HEIGHT, SD_WIDTH, Intrinsics


def warm_up_segmentation(config=None) -> None:
    """A made-up Kinect frame (a blue-gowned block with a pink hand in front of a wall, a green
    table below) through throwaway segmenters, in colour and in background mode."""
    from .detection.config import DetectionConfig
    from .detection.segmenter import PersonSegmenter

    intr = Intrinsics(365.0, 365.0, SD_WIDTH / 2, SD_HEIGHT / 2)
    H, W = SD_HEIGHT, SD_WIDTH
    depth = np.full((H, W), 2500, np.uint16)
    colour = np.full((H, W, 3), 120, np.uint8)
    colour[:20] = 0
    colour[-20:] = 0
    depth[300:, :] = 1900
    colour[300:] = (80, 140, 50)  # the green drape
    depth[100:300, 200:320] = 1500
    colour[100:300, 200:320] = (200, 120, 50)  # the gown
    colour[250:270, 180:200] = (160, 115, 235)  # a glove
    depth[250:270, 180:200] = 1450
    depth[0:10, 330:470] = 1200  # the ceiling robot's arm crossing the top rows (its seed box)
    colour[0:10, 330:470] = (90, 90, 90)
    base = config or DetectionConfig.for_camera("kinect2_1")
    empty = depth.copy()
    empty[100:300, 180:320] = 2500
    for writable in (True, False):  # arrays of our own, and read-only message/bag views
        d, c, e = (_readonly(a) if not writable else a for a in (depth, colour, empty))
        PersonSegmenter(base, intr, "colour").segment(d, c)
        bg = PersonSegmenter(base, intr, "background")
        bg.set_background(e)
        bg.segment(d)
        bg.segment(d, c)
        roi = PersonSegmenter(base, intr, "colour")  # the region of interest of the next frame
        roi.segment(d, c, stamp_ns=0)
        roi.segment(d, c, stamp_ns=33_333_333)
    # a window's robot reach box is a view of the camera's rays (not contiguous)
    from .detection.region_growing import Zone, grow_region

    z = Zone.make(intr, np.eye(4), ((-5.0, 5.0), (-5.0, 5.0), (0.0, 5.0)))
    seed = np.zeros((H - 20, W - 20), np.uint8)
    seed[5:10, 330:340] = 255
    grow_region(np.ascontiguousarray(depth[10:-10, 10:-10]), seed, None, zone=Zone(z.rays[10:-10, 10:-10], z.origin,
                                                                                  z.bounds))


def _person_cloud(n: int) -> np.ndarray:
    """``n`` points (float32, workcell frame, m) on a made-up standing person: a torso box, a
    head ball and two arms held out, so that body estimation and the arm search take their
    real paths (a box of random points leaves the body estimation's kernels cold)."""
    rng = np.random.default_rng(0)
    k = n // 4
    torso = rng.random((2 * k, 3)) * [0.25, 0.4, 0.6] + [-0.1, -0.2, 0.8]
    u = rng.normal(size=(k // 2, 3))
    head = 0.1 * u / np.linalg.norm(u, axis=1, keepdims=True) + [0.0, 0.0, 1.62]
    t = rng.random((n - 2 * k - k // 2, 1))
    side = np.where(rng.random((len(t), 1)) < 0.5, -1.0, 1.0)
    arms = np.hstack([0.45 * t, side * (0.2 + 0.1 * t), 1.35 - 0.3 * t]) + rng.normal(0, 0.02, (len(t), 3))
    return np.vstack([torso, head, arms]).astype(np.float32)


def _readonly(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a``, as ``np.frombuffer`` of a message's bytes gives."""
    v = np.frombuffer(a.tobytes(), a.dtype).reshape(a.shape)
    assert not v.flags.writeable
    return v


def warm_up_synthetic() -> None:
    """One frame of the default synthetic workcell rendered (the synthetic_workcell node's
    ray-casting and sensor kernels)."""
    from .synth.dataset import sequence
    from .synth.workcell import Workcell

    next(iter(Workcell(sequence(1, 1, fps=5.0, n_frames=1)).frames(0, 1)))


def warm_up_fusion(fusion) -> None:
    """Made-up clouds of every camera through ``fusion`` (a CloudFusion; it keeps nothing)."""
    person = _person_cloud(12000)
    clouds = {}
    for k, T in fusion.transforms.items():  # each camera's share, in its own frame
        T = np.asarray(T, np.float64)
        part = person[hash(k) % 3::3]
        clouds[k] = ((part - T[:3, 3]) @ T[:3, :3]).astype(np.float32)
    fusion.fuse(clouds)
    fusion.fuse({k: _readonly(v) for k, v in clouds.items()})


def warm_up_tracker(tracker) -> None:
    """Steps on made-up person clouds (the first frame only initialises the filters; small and
    writable, then large and read-only), then ``tracker.reset()``: back to its seeded start."""
    from .tracker.torso import sagittal_yaw

    # the torso's mirror-symmetry search runs only on a clear cross-section of a real torso
    ring = np.random.default_rng(1).normal(size=(400, 2))
    sagittal_yaw(0.15 * ring / np.linalg.norm(ring, axis=1, keepdims=True), 0.0)
    small, large = _person_cloud(4000), _readonly(_person_cloud(40000))
    for k in range(4):  # writable, then a read-only (message's) cloud large enough to be subsampled
        tracker.step(small if k < 2 else large, k)
    tracker.reset()


#: the parts of :func:`warm_up_all`, by the node that reaches them
PARTS = ("synthetic", "segmentation", "fusion", "tracker")


def warm_up_all(params_file=None, log=print, parts=PARTS) -> dict[str, float]:
    """Every kernel a node can reach, compiled into numba's cache (``fivesix warm-up``): the
    segmentation in both modes, fusion as the fusion node configures it, the tracker of both
    profiles; with the camera table and body of ``params_file`` (default: the shipped
    ``config/workcell.yaml``). ``parts``: only these of :data:`PARTS` (e.g. a host that runs
    only fusion and the tracker). Returns the seconds each part took.

    Raises:
        fivesix_tracking.config.ConfigError: an unreadable params file.
        ValueError: a part not in :data:`PARTS`.
    """
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        raise ValueError(f"unknown warm-up part(s) {', '.join(unknown)} (of {', '.join(PARTS)})")
    import time

    from .config import load_cameras
    from .fusion import CloudFusion, FusionConfig
    from .shipped import shipped_file
    from .tracker.profiles import build_tracker, make_config

    path = params_file or shipped_file("config/workcell.yaml")
    cams = load_cameras(path) if path is not None else []
    out: dict[str, float] = {}

    def part(name, fn):
        t0 = time.perf_counter()
        fn()
        out[name] = round(time.perf_counter() - t0, 2)
        log(f"warm-up {name}: {out[name]:.1f} s")

    if "synthetic" in parts:
        part("synthetic workcell", warm_up_synthetic)
    if "segmentation" in parts:
        part("segmentation", warm_up_segmentation)
    if cams and "fusion" in parts:
        part("fusion", lambda: warm_up_fusion(CloudFusion({c.name: c.T_world_cam for c in cams}, FusionConfig())))
    body = _shipped_body(path)
    for profile in ("seed", "default") if "tracker" in parts else ():
        if profile == "seed" and body is None:
            continue
        part(f"tracker ({profile})", lambda: warm_up_tracker(build_tracker(body, make_config(profile))))
    return out


def _shipped_body(path):
    """The tracker's inline ``body.*`` of a params file as a BodyConfig, else None."""
    import yaml

    from .tracker.body_config import BodyConfigError, body_config_from_dict

    try:
        doc = yaml.safe_load(open(path)) or {}
        body = doc["tracker"]["ros__parameters"]["body"]
        return body_config_from_dict({"joints": body}, str(path))
    except (OSError, KeyError, TypeError, BodyConfigError, yaml.YAMLError):
        return None
