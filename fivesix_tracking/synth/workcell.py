"""The synthetic workcell: a sequence rendered frame by frame for every camera of the rig.

Streaming by design: :meth:`Workcell.frames` yields one :class:`WorkcellFrame` at a time, so the
bag writer, a live node and the in-memory evaluation all consume the same renderer.
Deterministic for a given seed.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Iterator

import numpy as np

from ..camera import Intrinsics
from ..frames import CameraFrame
from ..joints import (CHEST, HEAD, L_ELBOW, L_SHOULDER, L_WRIST, N_JOINTS, NECK, R_ELBOW, R_SHOULDER,
                      R_WRIST)
from ..transforms import homogeneous, invert
from . import labels as L
from .body import Clothing, person_primitives
from .materials import palette
from .mesh_body import MeshBody
from .primitives import PackedScene, pack, to_camera
from .raycast import Hits, raycast, raycast_into
from .rig import SimCamera, default_rig, perturbed_extrinsics
from .scene import initial_tools, robot_primitives, static_primitives, step_tools, tool_primitives
from .noise import make_key
from .sensor import DepthModel, Lighting, measure_depth, register_colour, shade, unit_rays
from .timing import EPOCH_NS, CameraClock, TimingModel, frame_times, make_clocks

COLOUR_SCALE = 1.0 / 3.0  # the colour camera is rendered at 640x360 (of 1920x1080)
OBSERVED_MIN_PIXELS = 40
BODIES = ("capsules", "mesh")

# Which labels show each joint: a joint is observed when enough valid-depth pixels of the
# limb ending in it are seen by at least one camera.
OBSERVED_LABELS: dict[int, tuple[int, ...]] = {
    CHEST: (L.TORSO,),
    NECK: (L.HEAD, L.TORSO),
    HEAD: (L.HEAD,),
    R_SHOULDER: (L.R_UPPER_ARM,),
    R_ELBOW: (L.R_UPPER_ARM,),
    R_WRIST: (L.R_FOREARM, L.R_HAND),
    L_SHOULDER: (L.L_UPPER_ARM,),
    L_ELBOW: (L.L_UPPER_ARM,),
    L_WRIST: (L.L_FOREARM, L.L_HAND),
}


@dataclass
class WorkcellFrame:
    index: int
    t: float  # true time (s from the start) of the frame: mean of the cameras' depth captures
    stamp_ns: int  # the same on the epoch the bag stamps use
    joints: np.ndarray  # (9, 3) true joint centres at t
    observed: np.ndarray  # (9,) bool
    cameras: list[CameraFrame]


@dataclass
class _View:
    """Per-camera constants: rays, the static background's hits, colour camera geometry."""

    cam: SimCamera
    rays: np.ndarray
    static_depth: Hits
    T_cam_world: np.ndarray
    colour_K: np.ndarray
    colour_size: tuple[int, int]
    T_colour_world: np.ndarray
    static_colour: Hits
    lighting: Lighting
    residual_bias_mm: float
    clock: CameraClock


@dataclass
class Sequence:
    """What to render: a body, its motion, its clothes, and for how long."""

    subject: object  # synth.subjects.Subject
    motion: object  # synth.actions.Motion: joints(t) -> (9, 3) in the workcell frame
    n_frames: int
    fps: float = 5.0
    street_clothes: bool = False
    seed: int = 0
    name: str = "sequence"
    meta: dict = field(default_factory=dict)
    #: the person's body: "capsules" (``synth.body``) or "mesh" (``synth.mesh_body``, skinned)
    body: str = "capsules"


class Workcell:
    """Renders a :class:`Sequence` through a rig of simulated Kinect v2 sensors."""

    def __init__(self, seq: Sequence, rig: list[SimCamera] | None = None, *,
                 depth_model: DepthModel = DepthModel(), timing: TimingModel = TimingModel(),
                 bridge_applies_shift: bool = True):
        self.seq = seq
        self.rig = rig if rig is not None else default_rig()
        self.depth_model = depth_model
        self.timing = timing
        self.bridge_applies_shift = bridge_applies_shift
        self.rng = np.random.default_rng(seq.seed)
        r = self.rng
        if seq.street_clothes:
            self.clothing, street = Clothing.street(r)
        else:
            self.clothing, street = Clothing.surgical(r), None
        self.colours, self.albedo = palette(street)
        if seq.body not in BODIES:
            raise ValueError(f"Sequence {seq.name}: body must be one of {BODIES}, got {seq.body!r}")
        self.mesh_body = MeshBody(seq.subject, self.clothing) if seq.body == "mesh" else None
        self.static = pack(static_primitives())
        self.clocks = make_clocks(len(self.rig), r, timing)
        self.robot_phase = float(r.uniform(0, 2 * np.pi))
        self.tools0 = initial_tools(r)
        self._tools = [self.tools0]
        self._views = [self._make_view(c, clk, r) for c, clk in zip(self.rig, self.clocks)]
        #: accumulated seconds per rendering stage (for bench/), the whole frames' seconds, and
        #: the frames they cover
        self.stage_s: dict[str, float] = defaultdict(float)
        self.render_s = 0.0
        self.frames_rendered = 0

    def _tick(self, stage: str, t0: float) -> float:
        t1 = time.perf_counter()
        self.stage_s[stage] += t1 - t0
        return t1

    # -- per-camera constants -------------------------------------------------------------
    def _make_view(self, cam: SimCamera, clock: CameraClock, r: np.random.Generator) -> _View:
        intr = cam.intrinsics
        T_cw = cam.T_cam_world
        static_d = raycast(to_camera(self.static, T_cw), intr.fx, intr.fy, intr.cx, intr.cy,
                           intr.width, intr.height)
        Kc = cam.calib.color_K.copy()
        Kc[:2] *= COLOUR_SCALE
        w, h = int(round(1920 * COLOUR_SCALE)), int(round(1080 * COLOUR_SCALE))
        T_colour_ir = homogeneous(cam.calib.color_R, cam.calib.color_t)
        T_colw = T_colour_ir @ T_cw
        static_c = raycast(to_camera(self.static, T_colw), Kc[0, 0], Kc[1, 1], Kc[0, 2], Kc[1, 2], w, h)
        return _View(cam, unit_rays(intr), static_d, T_cw, Kc, (w, h), T_colw, static_c,
                     Lighting.random(r), float(r.normal(0.0, 2.0)), clock)

    # -- the moving scene -----------------------------------------------------------------
    def joints_at(self, t: float) -> np.ndarray:
        """True joint centres (9, 3) at time t (s from the start), workcell frame."""
        return np.asarray(self.seq.motion.joints(float(t)), dtype=np.float64).reshape(N_JOINTS, 3)

    def _dynamic(self, t: float, tools) -> PackedScene:
        j = self.joints_at(t)
        prims = tool_primitives(tools) + robot_primitives(t, self.robot_phase)
        if self.mesh_body is None:
            return pack(person_primitives(j, self.seq.subject, self.clothing, t) + prims)
        return PackedScene.concat(self.mesh_body.packed(j, t), pack(prims))

    def _render(self, hits0: Hits, dyn: PackedScene, T: np.ndarray, K: np.ndarray) -> Hits:
        hits = hits0.copy()
        return raycast_into(hits, to_camera(dyn, T), K[0, 0], K[1, 1], K[0, 2], K[1, 2], offset=len(self.static))

    def _per_prim(self, dyn: PackedScene):
        """(labels, IR albedo, colours) of every primitive, static first, as the hits index them."""
        mats = np.concatenate([self.static.material, dyn.material])
        labs = np.concatenate([self.static.label, dyn.label, [L.NONE]]).astype(np.uint8)
        return labs, np.append(self.albedo[mats], 0.0), self.colours[mats]

    def _camera_frame(self, view: _View, cam_index: int, i: int, tools, r: np.random.Generator):
        ft = frame_times(i, self.seq.fps, view.clock, r, self.timing)
        intr: Intrinsics = view.cam.intrinsics
        t0 = time.perf_counter()
        dyn_d = self._dynamic(ft.t_depth, tools)
        t0 = self._tick("scene", t0)
        hd = self._render(view.static_depth, dyn_d, view.T_cam_world, intr.K)
        t0 = self._tick("raycast", t0)
        labs, albedo, _ = self._per_prim(dyn_d)
        labels = labs[hd.prim]  # index -1 picks the trailing NONE / 0.0
        depth = measure_depth(hd.depth, hd.normal, albedo[hd.prim], view.rays,
                              make_key(self.seq.seed, i, cam_index, 0),
                              residual_bias_mm=view.residual_bias_mm,
                              depth_shift_mm=view.cam.calib.depth_shift_mm,
                              bridge_applies_shift=self.bridge_applies_shift, model=self.depth_model)
        t0 = self._tick("depth_model", t0)
        # colour: the scene at the colour camera's own time, from its own pose
        dyn_c = self._dynamic(ft.t_colour, tools)
        t0 = self._tick("scene", t0)
        hc = self._render(view.static_colour, dyn_c, view.T_colour_world, view.colour_K)
        t0 = self._tick("raycast", t0)
        _, _, colours = self._per_prim(dyn_c)
        R_wc = invert(view.T_colour_world)[:3, :3]
        colour_img = shade(hc.prim, hc.normal, colours, R_wc, view.lighting,
                           make_key(self.seq.seed, i, cam_index, 1))
        cal = view.cam.calib
        colour = register_colour(depth, intr, colour_img, hc.depth, view.colour_K, cal.color_R, cal.color_t)
        self._tick("colour_model", t0)
        true_mm = np.where(np.isfinite(hd.depth), np.minimum(hd.depth * 1000.0, 65535.0), 0.0)
        frame = CameraFrame(view.cam.name, intr, depth, colour, labels, ft.depth, ft.colour, ft.points,
                            np.rint(true_mm).astype(np.uint16))
        return frame, ft

    def _tools_at(self, i: int, r: np.random.Generator):
        """The tools of frame i (a random walk from frame 0, kept so a jump ahead is cheap);
        ``r`` is frame i's generator, advanced exactly as if the walk had been replayed."""
        dt = 1.0 / self.seq.fps
        while len(self._tools) <= i:
            k = len(self._tools)
            self._tools.append(step_tools(self._tools[-1], np.random.default_rng([self.seq.seed, k]), dt))
        if i > 0:
            step_tools(self._tools[i - 1], r, dt)  # consume the same draws as the walk did
        return self._tools[i]

    def frames(self, start: int = 0, stop: int | None = None) -> Iterator[WorkcellFrame]:
        """Yield frames ``start <= i < stop`` (default: the whole sequence), in order.

        Deterministic: frame i is the same whatever ``start`` is (the random state is replayed).
        """
        stop = self.seq.n_frames if stop is None else min(stop, self.seq.n_frames)
        for i in range(start, stop):
            t_frame = time.perf_counter()
            r = np.random.default_rng([self.seq.seed, i])
            tools = self._tools_at(i, r)
            cams, times = [], []
            for k, view in enumerate(self._views):
                f, ft = self._camera_frame(view, k, i, tools, r)
                cams.append(f)
                times.append(ft.t_depth)
            t = float(np.mean(times))
            j = self.joints_at(t)
            self.frames_rendered += 1
            self.render_s += time.perf_counter() - t_frame
            yield WorkcellFrame(i, t, EPOCH_NS + int(round(t * 1e9)), j, observed_flags(cams), cams)


def observed_flags(cams: list[CameraFrame], min_pixels: int = OBSERVED_MIN_PIXELS) -> np.ndarray:
    """Per joint: enough valid-depth pixels of its limb seen by at least one camera."""
    obs = np.zeros(N_JOINTS, dtype=bool)
    for f in cams:
        if f.depth_time is None:
            continue
        counts = np.bincount(f.labels[f.depth > 0], minlength=256)
        for jn, labs in OBSERVED_LABELS.items():
            if sum(int(counts[x]) for x in labs) >= min_pixels:
                obs[jn] = True
    return obs


