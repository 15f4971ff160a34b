"""The synthetic workcell: a sequence rendered frame by frame for every camera of the rig.

Streaming by design: :meth:`Workcell.frames` yields one :class:`WorkcellFrame` at a time, so the
bag writer, a live node and the in-memory evaluation all consume the same renderer.
Deterministic for a given seed.
"""

from __future__ import annotations

import threading
import time
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Iterator

import numba
import numpy as np

from ..camera import Intrinsics
from ..frames import CameraFrame
from ..joints import (CHEST, HEAD, L_ELBOW, L_SHOULDER, L_WRIST, N_JOINTS, NECK, R_ELBOW, R_SHOULDER,
                      R_WRIST)
from ..transforms import homogeneous, invert
from . import labels as L
from .body import Clothing, person_primitives
from .clutter import OTHER_PERSON, drape_primitives, make_nurse, nurse_primitives, trolley_primitives
from .materials import palette, specular
from .mesh_body import MeshBody
from .primitives import PackedScene, pack, to_camera
from .raycast import Hits, hit_attributes, label_box, raycast, raycast_into
from .rig import SimCamera, default_rig, perturbed_extrinsics
from .scene import initial_tools, robot_primitives, static_primitives, step_tools, tool_primitives
from .noise import make_key
from .realism import Realism, realism_level
from .sensor import (LAMP_F, LAMP_SIZE, MULTIPATH_REACH, DepthModel, Lighting, corner_r4, interference_amplitude_mm,
                     lamp_camera, measure_depth, measure_depth_realistic, mjpeg, multipath_bias_mm, register_colour,
                     shade, shade_lamp, unit_rays)
from .timing import (EPOCH_NS, CameraClock, TimingModel, frame_times, frame_times_realistic, in_spell, make_clocks,
                     make_timelines, spells)

COLOUR_SCALE = 1.0 / 3.0  # the colour camera is rendered at 640x360 (of 1920x1080)
OBSERVED_MIN_PIXELS = 40
BODIES = ("capsules", "mesh")
#: the body every Sequence gets unless told (issue 12: the skinned mesh; "capsules" on request)
DEFAULT_BODY = "mesh"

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
    effects: "_CameraEffects | None" = None


@dataclass
class _CameraEffects:
    """Per-camera constants of the realism effects (drawn from generators of their own)."""

    wiggle_phase: float
    corner_mm: float
    registration: tuple[float, float]  # colour lookup shift (px, colour grid)
    interference: np.ndarray  # (n, 2) spells
    beat_hz: float
    beat_phase: float
    r4: np.ndarray  # sensor.corner_r4 of the depth grid
    static_multipath: np.ndarray | None  # multipath map (mm) of the static scene alone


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
    #: the person's body: "mesh" (``synth.mesh_body``, skinned; :data:`DEFAULT_BODY`) or
    #: "capsules" (``synth.body``, the shapes the tracker fits)
    body: str = DEFAULT_BODY
    #: synth.realism level name (None: realism.DEFAULT_REALISM)
    realism: str | None = None


class Workcell:
    """Renders a :class:`Sequence` through a rig of simulated Kinect v2 sensors."""

    def __init__(self, seq: Sequence, rig: list[SimCamera] | None = None, *,
                 depth_model: DepthModel = DepthModel(), timing: TimingModel = TimingModel(),
                 bridge_applies_shift: bool = True, realism: Realism | str | None = None,
                 camera_workers: int | None = None):
        self.seq = seq
        #: the Kinect v2 effects rendered (synth.realism): ``realism`` or the sequence's level
        self.realism = realism_level(realism if realism is not None else seq.realism)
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
        self._setup_clutter()
        self.static = pack(static_primitives() + self._static_clutter)
        self.clocks = make_clocks(len(self.rig), r, timing)
        self.robot_phase = float(r.uniform(0, 2 * np.pi))
        self.tools0 = initial_tools(r)
        self._tools = [self.tools0]
        self._views = [self._make_view(c, clk, r) for c, clk in zip(self.rig, self.clocks)]
        self._setup_effects()
        #: accumulated seconds per rendering stage (for bench/), the whole frames' seconds, and
        #: the frames they cover; ``substage_s`` splits the realism stages (keys "stage.part",
        #: their seconds also counted in the stage)
        self.stage_s: dict[str, float] = defaultdict(float)
        self.substage_s: dict[str, float] = defaultdict(float)
        self._stage_lock = threading.Lock()
        #: cameras rendered at once, each by one worker thread whose numba kernels get
        #: ``numba threads // workers`` threads (the kernels release the GIL, so one camera's
        #: Python overlaps another's kernels); 1 = one camera after the other, all threads each.
        #: None: as many as numba has threads, at most one per camera. The output is the same.
        n_threads = numba.config.NUMBA_NUM_THREADS
        w = min(len(self.rig), n_threads) if camera_workers is None else int(camera_workers)
        self.camera_workers = max(1, min(w, len(self.rig)))
        self._kernel_threads = max(1, n_threads // self.camera_workers)
        self._pool: ThreadPoolExecutor | None = None
        self.render_s = 0.0
        self.frames_rendered = 0

    def _tick(self, stage: str, t0: float) -> float:
        t1 = time.perf_counter()
        with self._stage_lock:
            self.stage_s[stage] += t1 - t0
        return t1

    def _sub(self, part: str, t0: float) -> float:
        t1 = time.perf_counter()
        with self._stage_lock:
            self.substage_s[part] += t1 - t0
        return t1

    # -- the realism effects (synth.realism; none at clean) ---------------------------------
    def _setup_clutter(self) -> None:
        R = self.realism
        r = np.random.default_rng([self.seq.seed, 4283])
        duration = self.seq.n_frames / self.seq.fps
        self.nurse = make_nurse(r, duration, R.nurse_fraction)
        self._static_clutter = (trolley_primitives(r) if R.trolley else []) + (drape_primitives(r) if R.drapes else [])

    def _setup_effects(self) -> None:
        R = self.realism
        duration = self.seq.n_frames / self.seq.fps
        self.timelines = make_timelines(len(self.rig), self.seq.seed, duration, R)
        static_albedo = np.append(self.albedo[self.static.material], 0.0)
        for k, view in enumerate(self._views):
            r = np.random.default_rng([self.seq.seed, 4289, k])
            ang = float(r.uniform(0, 2 * np.pi))
            mag = float(r.uniform(*R.registration_px))
            on = R.interference_mm > 0 or R.interference_holes > 0
            mp = None
            if R.multipath_mm > 0:
                sd = view.static_depth
                mp = multipath_bias_mm(sd.depth, sd.normal, static_albedo[sd.prim], view.rays, R.multipath_mm,
                                       R.multipath_range_m)
            view.effects = _CameraEffects(
                wiggle_phase=float(r.uniform(0, 2 * np.pi)), corner_mm=float(r.uniform(*R.corner_mm)),
                registration=(mag * np.cos(ang), mag * np.sin(ang)),
                interference=spells(r, duration, R.interference_off_s if on else 0.0, R.interference_on_s),
                beat_hz=float(r.uniform(*R.interference_beat_hz)), beat_phase=float(r.uniform(0, 2 * np.pi)),
                r4=corner_r4(view.cam.intrinsics) if R.corner_mm[1] > 0 else None, static_multipath=mp)
        self._specular = specular(len(self.colours))

    def _measure_realistic(self, view: _View, cam_index: int, i: int, hd: Hits, alb: np.ndarray, t: float,
                           tools, labels: np.ndarray) -> np.ndarray:
        """The depth image with the realism level's depth effects (sensor.measure_depth_realistic);
        ``alb`` and ``labels`` are the per-pixel IR albedo and labels of ``hd``."""
        R, e, intr = self.realism, view.effects, view.cam.intrinsics
        z_late = alb_late = None
        t0 = time.perf_counter()
        if R.blur_window_s > 0:  # the end of the nine raw captures' window
            dyn_l = self._dynamic(t + R.blur_window_s, tools)
            t0 = self._sub("depth_model.blur_scene", t0)
            hl = self._render(view.static_depth, dyn_l, view.T_cam_world, intr.K)
            labs_l, albedo_l, _ = self._per_prim(dyn_l)
            z_late, alb_late = hl.depth, hit_attributes(hl, labs_l, albedo_l, want_true=False)[1]
            t0 = self._sub("depth_model.blur_raycast", t0)
        mp = None
        if R.multipath_mm > 0:  # recomputed only around the people (tools and robot: the static map's)
            box = label_box(labels, L.PERSON_MIN, L.PERSON_MAX, OTHER_PERSON)
            mp = e.static_multipath
            if box is not None:
                m = MULTIPATH_REACH + 4
                H, W = hd.depth.shape
                region = (max(box[0] - m, 0), min(box[1] + m, H), max(box[2] - m, 0), min(box[3] + m, W))
                mp = multipath_bias_mm(hd.depth, hd.normal, alb, view.rays, R.multipath_mm, R.multipath_range_m,
                                       region=region, base=e.static_multipath)
        t0 = self._sub("depth_model.multipath", t0)
        holes, interf = 0.0, 0.0
        if in_spell(t, e.interference):
            interf = interference_amplitude_mm(t, 1.0, e.beat_hz, e.beat_phase, R.interference_mm)
            holes = R.interference_holes
        out = measure_depth_realistic(
            hd.depth, hd.normal, alb, view.rays, make_key(self.seq.seed, i, cam_index, 0),
            make_key(self.seq.seed, i, cam_index, 2), r4=e.r4, corner_mm=e.corner_mm, wiggle_mm=R.wiggle_mm,
            wiggle_period_m=R.wiggle_period_m, wiggle_phase=e.wiggle_phase, interference_mm=interf,
            band_phase=e.beat_phase, multipath_mm=mp, z_late=z_late, albedo_late=alb_late,
            lateral_sd_px=R.lateral_sd_px, blur_reject=R.blur_reject, bilateral_gain=R.bilateral_gain,
            bilateral_range_mm=R.bilateral_range_mm, holes=holes, residual_bias_mm=view.residual_bias_mm,
            depth_shift_mm=view.cam.calib.depth_shift_mm, bridge_applies_shift=self.bridge_applies_shift,
            model=self.depth_model)
        self._sub("depth_model.sensor", t0)
        return out

    def _colour_realistic(self, view: _View, cam_index: int, i: int, hc: Hits, dyn_c: PackedScene) -> np.ndarray:
        """The colour camera's image with the realism level's colour effects (before registration)."""
        R = self.realism
        _, _, colours = self._per_prim(dyn_c)
        key = make_key(self.seq.seed, i, cam_index, 1)
        R_wc = invert(view.T_colour_world)
        t0 = time.perf_counter()
        if R.shadows or R.highlights:
            shadow_z = None
            if R.shadows:
                sc = to_camera(dyn_c, lamp_camera(R.lamp_world))
                shadow_z = raycast(sc, LAMP_F, LAMP_F, 0.5 * LAMP_SIZE, 0.5 * LAMP_SIZE, LAMP_SIZE, LAMP_SIZE).depth
                t0 = self._sub("colour_model.shadow_map", t0)
            mats = np.concatenate([self.static.material, dyn_c.material])
            spec = self._specular[mats] if R.highlights else np.zeros((len(mats), 2))
            img = shade_lamp(hc.prim, hc.depth, hc.normal, colours, spec, view.colour_K, R_wc, view.lighting, key,
                             R.lamp_world, shadow_z, R.shadow_ambient)
        else:
            img = shade(hc.prim, hc.normal, colours, R_wc[:3, :3], view.lighting, key)
        t0 = self._sub("colour_model.shade", t0)
        if R.jpeg_quality:
            img = mjpeg(img, R.jpeg_quality)
            self._sub("colour_model.jpeg", t0)
        return img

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
        prims = tool_primitives(tools) + robot_primitives(t, self.robot_phase) + nurse_primitives(self.nurse, t)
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

    def _frame_times(self, view: _View, cam_index: int, i: int, r: np.random.Generator):
        """Camera ``cam_index``'s stream times of frame i (draws from the frame's generator
        ``r``: the cameras' in their order, before any is rendered)."""
        R = self.realism
        if R.any_timing_effect:
            return frame_times_realistic(i, self.seq.fps, view.clock, self.timelines[cam_index], r, self.seq.seed,
                                         cam_index, R, self.timing)
        return frame_times(i, self.seq.fps, view.clock, r, self.timing)

    def _camera_frame(self, view: _View, cam_index: int, i: int, tools, ft):
        R = self.realism
        intr: Intrinsics = view.cam.intrinsics
        t0 = time.perf_counter()
        dyn_d = self._dynamic(ft.t_depth, tools)
        t0 = self._tick("scene", t0)
        hd = self._render(view.static_depth, dyn_d, view.T_cam_world, intr.K)
        t0 = self._tick("raycast", t0)
        labs, albedo, _ = self._per_prim(dyn_d)
        # index -1 picks the trailing NONE / 0.0
        labels, alb, true_mm = hit_attributes(hd, labs, albedo)
        if R.any_depth_effect:
            depth = self._measure_realistic(view, cam_index, i, hd, alb, ft.t_depth, tools, labels)
        else:
            depth = measure_depth(hd.depth, hd.normal, alb, view.rays,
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
        cal = view.cam.calib
        if R.any_colour_effect:
            colour_img = self._colour_realistic(view, cam_index, i, hc, dyn_c)
            K_reg = view.colour_K.copy()  # the factory registration is off by a pixel or two
            K_reg[0, 2] += view.effects.registration[0]
            K_reg[1, 2] += view.effects.registration[1]
        else:
            _, _, colours = self._per_prim(dyn_c)
            R_wc = invert(view.T_colour_world)[:3, :3]
            colour_img = shade(hc.prim, hc.normal, colours, R_wc, view.lighting,
                               make_key(self.seq.seed, i, cam_index, 1))
            K_reg = view.colour_K
        colour = register_colour(depth, intr, colour_img, hc.depth, K_reg, cal.color_R, cal.color_t)
        self._tick("colour_model", t0)
        frame = CameraFrame(view.cam.name, intr, depth, colour, labels, ft.depth, ft.colour, ft.points,
                            true_mm, capture_t=float(ft.t_depth))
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
            fts = [self._frame_times(view, k, i, r) for k, view in enumerate(self._views)]
            if self.camera_workers > 1:
                if self._pool is None:
                    self._pool = ThreadPoolExecutor(self.camera_workers, thread_name_prefix="workcell",
                                                    initializer=numba.set_num_threads,
                                                    initargs=(self._kernel_threads,))
                jobs = [self._pool.submit(self._camera_frame, view, k, i, tools, fts[k])
                        for k, view in enumerate(self._views)]
                out = [j.result() for j in jobs]
            else:
                out = [self._camera_frame(view, k, i, tools, fts[k]) for k, view in enumerate(self._views)]
            cams = [f for f, _ in out]
            times = [ft.t_depth for _, ft in out]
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


