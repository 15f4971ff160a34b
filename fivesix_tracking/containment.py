"""Containment (DESIGN "Command line", issue 6): the share of the true arm surface inside the
envelope the collision layer sees.

The true arm surface
--------------------
Per ground-truth frame, the *visible* true arm surface: every pixel the renderer labelled as an
arm (``synth.labels.ARM_LABELS``: upper arms, forearms, hands; sleeves, their folds and the
gloves included), deprojected with the noise-free depth through the *true* extrinsics, from all
cameras (dropped streams too: the surface is there whether the message got through or not),
subsampled at random to at most ``max_points`` (1000) a frame. It is the surface
``--stage detection``'s ``arm_surface_coverage`` scores against, but without the sensor's noise,
flying pixels or holes (the true depth has none), so edge pixels are kept. It is what a capsule
model of the limbs would miss: hands, loose sleeves, the fold hanging under the upper arm.

Each point keeps its limb label and its camera's capture time (the four Kinects capture up to
33 ms apart), so that it can be *transported* to any nearby time ``tau``: each limb moves
rigidly with its bone (upper arm: shoulder -> elbow, forearm and hand: elbow -> wrist, in the
bone frame the renderer builds the hand in), with the ground-truth joints interpolated in time
by a cubic spline. The truth at ``tau`` is the nearest ground-truth frame's surface moved to
``tau`` (at most half a frame period: 0.1 s at 5 Hz). Without it, a 0.3 s horizon at 5 Hz would
be scored at 0.2 or 0.4 s depending on the sign of a camera's clock offset.

What is scored
--------------
For a tracker output stamped ``s`` (time ``t(s)`` on the ground-truth clock) and the latency
``L`` the envelope is published with: the *current* envelope against the true surface at
``t(s) + L`` (when the robot gets it), the *predicted* envelope (horizon ``h``) against the
true surface at ``t(s) + L + h``. A point is inside when it is inside any capsule of the
envelope (the collision layer avoids their union). ``containment`` is the mean over scored
outputs of the share inside (as ``arm_surface_coverage`` is a mean over sets); outputs are
scored from ``skip_s`` (1 s) after the first scored frame, as the tracking metrics are.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import numpy as np

from .joints import L_ELBOW, L_SHOULDER, L_WRIST, R_ELBOW, R_SHOULDER, R_WRIST
from .synth import labels as L

MAX_POINTS = 1000  # true arm surface points kept per ground-truth frame
SENSOR_PERIOD = 1.0 / 30.0  # Kinect v2 free-runs at 30 Hz (synth.timing)

#: limb label -> (origin joint, bone from, bone to): the rigid body each label moves with
LIMBS: dict[int, tuple[int, int, int]] = {
    L.R_UPPER_ARM: (R_SHOULDER, R_SHOULDER, R_ELBOW),
    L.R_FOREARM: (R_ELBOW, R_ELBOW, R_WRIST),
    L.R_HAND: (R_WRIST, R_ELBOW, R_WRIST),
    L.L_UPPER_ARM: (L_SHOULDER, L_SHOULDER, L_ELBOW),
    L.L_FOREARM: (L_ELBOW, L_ELBOW, L_WRIST),
    L.L_HAND: (L_WRIST, L_ELBOW, L_WRIST),
}


# ----------------------------------------------------------------------------- the truth
@dataclass
class ArmSurface:
    """The true arm surface of every ground-truth frame of a sequence, concatenated: frame i's
    points are ``points[offsets[i]:offsets[i + 1]]`` (workcell frame, float32), with their limb
    ``labels`` (uint8) and ``dt`` (float32 s): capture time minus the frame's time."""

    points: np.ndarray
    labels: np.ndarray
    dt: np.ndarray
    offsets: np.ndarray

    def __len__(self) -> int:
        return len(self.offsets) - 1

    def frame(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Frame ``i``'s true arm points (M, 3), their limb labels (M,) and capture-time offsets (M,) s."""
        a, b = int(self.offsets[i]), int(self.offsets[i + 1])
        return self.points[a:b], self.labels[a:b], self.dt[a:b]

    @staticmethod
    def from_frames(frames: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> "ArmSurface":
        """One :class:`ArmSurface` of per-frame (points, labels, dt) triples, in frame order."""
        offs = np.cumsum([0] + [len(f[0]) for f in frames]).astype(np.int64)
        cat = lambda k, dt, shape: (np.concatenate([np.asarray(f[k], dt).reshape(shape) for f in frames])  # noqa: E731
                                    if frames else np.zeros((0,) + shape[1:], dt))
        return ArmSurface(cat(0, np.float32, (-1, 3)), cat(1, np.uint8, (-1,)), cat(2, np.float32, (-1,)), offs)

    # FusedCache stores these arrays under these names
    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays to store (``arm_points``, ``arm_labels``, ``arm_dt``, ``arm_offsets``), as
        :meth:`from_arrays` reads them."""
        return {"arm_points": self.points, "arm_labels": self.labels, "arm_dt": self.dt, "arm_offsets": self.offsets}

    @staticmethod
    def from_arrays(z: Any) -> "ArmSurface | None":
        """The :class:`ArmSurface` stored in ``z`` (an ``np.load`` result or a mapping) by :meth:`arrays`, or
        ``None`` when ``z`` holds none."""
        if "arm_offsets" not in getattr(z, "files", z):
            return None
        return ArmSurface(np.asarray(z["arm_points"]), np.asarray(z["arm_labels"]), np.asarray(z["arm_dt"]),
                          np.asarray(z["arm_offsets"]))


def camera_capture_offsets(wc: Any, index: int, t_frame: float) -> np.ndarray:
    """Per camera of the workcell ``wc``: its depth capture time minus the frame's time ``t_frame``
    (s). Each Kinect delivers the next frame of its own 30 Hz grid after the host's tick
    (``synth.timing.frame_times``, without its 0.5 ms wobble); zeros if that does not agree with
    ``t_frame`` (the mean of the captures) within 2 ms, i.e. another timing model."""
    tick = index / float(wc.seq.fps)
    t = []
    for clk in wc.clocks:
        k = np.ceil((tick - clk.phase) / SENSOR_PERIOD - 1e-9)
        t.append(clk.phase + k * SENSOR_PERIOD)
    t = np.asarray(t, dtype=float)
    if len(t) == 0 or abs(float(t.mean()) - t_frame) > 0.002:
        return np.zeros(len(t))
    return t - t_frame


def frame_arm_surface(frame: Any, rig: Sequence[Any], dts: Sequence[float], max_points: int = MAX_POINTS,
                      rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The true arm surface of one :class:`~fivesix_tracking.synth.workcell.WorkcellFrame`:
    (points (n, 3) float32, labels (n,) uint8, dt (n,) float32), n <= ``max_points``.
    ``rig``: the cameras (true ``T_world_cam``) in the frame's camera order; ``dts`` their
    capture offsets (:func:`camera_capture_offsets`)."""
    from .detection.points import mask_to_points
    from .transforms import apply

    pts, labs, dt = [], [], []
    for cam, sim, d in zip(frame.cameras, rig, dts):
        if cam.true_depth is None:
            continue
        m = np.isin(cam.labels, L.ARM_LABELS) & (cam.true_depth > 0)
        if not m.any():
            continue
        # mask_to_points walks the pixels in the same row-major order as boolean indexing
        p = mask_to_points(m.astype(np.uint8), cam.true_depth, cam.intrinsics)
        lab = cam.labels[m]
        if len(lab) != len(p):  # cannot happen (every masked pixel has depth); keep labels honest
            continue
        pts.append(apply(np.asarray(sim.T_world_cam, np.float64), p.astype(np.float64)))
        labs.append(lab)
        dt.append(np.full(len(p), d))
    if not pts:
        return np.zeros((0, 3), np.float32), np.zeros(0, np.uint8), np.zeros(0, np.float32)
    P, Lb, D = np.concatenate(pts), np.concatenate(labs), np.concatenate(dt)
    if len(P) > max_points:
        rng = rng if rng is not None else np.random.default_rng(0)
        keep = np.sort(rng.choice(len(P), max_points, replace=False))
        P, Lb, D = P[keep], Lb[keep], D[keep]
    return P.astype(np.float32), Lb.astype(np.uint8), D.astype(np.float32)


class ArmSurfaceCollector:
    """Collects :func:`frame_arm_surface` of each frame a :class:`Workcell` yields (call
    :meth:`add` with every frame, in order; :meth:`result` at the end)."""

    def __init__(self, wc: Any, max_points: int = MAX_POINTS, seed: int = 0) -> None:
        self.wc = wc
        self.max_points = int(max_points)
        self.seed = int(seed)
        self.frames: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def add(self, frame: Any) -> None:
        """The true arm surface of ``frame`` (a :class:`WorkcellFrame`), as the cameras captured it; call with
        every frame, in order."""
        caps = [getattr(c, "capture_t", None) for c in frame.cameras]
        if all(c is not None for c in caps):  # the renderer's true capture times (any timing model)
            dts = np.asarray(caps, dtype=float) - float(frame.t)
        else:  # frames without them: the clean timing model's grid
            dts = camera_capture_offsets(self.wc, frame.index, frame.t)
        rng = np.random.default_rng([self.seed, frame.index])
        self.frames.append(frame_arm_surface(frame, self.wc.rig, dts, self.max_points, rng))

    def result(self) -> ArmSurface:
        """The surfaces of all frames added, as one :class:`ArmSurface`."""
        return ArmSurface.from_frames(self.frames)


# ----------------------------------------------------------------------------- moving it in time
def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.stack([u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1], u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
                     u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]], axis=-1)


def bone_frames(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 3, 3) world->local rotations whose local x runs along a->b, built as the renderer
    builds its limb frames (``synth.body._bone_frame``: y = helper x x, helper +Z unless the bone
    is within 26 degrees of vertical, then +X)."""
    x = np.asarray(b, float) - np.asarray(a, float)
    x = x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)
    helper = np.where(np.abs(x[..., 2:3]) < 0.9, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    y = _cross(helper, x)
    y = y / np.maximum(np.linalg.norm(y, axis=-1, keepdims=True), 1e-12)
    z = _cross(x, y)
    return np.stack([x, y, z], axis=-2)


_LIMB_LABELS = np.array(list(LIMBS), dtype=np.int64)
_LIMB_OF = np.full(256, -1, dtype=np.int64)
_LIMB_OF[_LIMB_LABELS] = np.arange(len(_LIMB_LABELS))
_ORIGIN, _FROM, _TO = (np.array([v[k] for v in LIMBS.values()]) for k in range(3))


class JointTrack:
    """The ground-truth joints at any time: a cubic spline through the frames (``gt_t`` s,
    ``gt_joints`` (T, 9, 3)); clamped to the first and last frame outside them."""

    def __init__(self, t: np.ndarray, joints: np.ndarray) -> None:
        self.t = np.asarray(t, dtype=float)
        self.j = np.asarray(joints, dtype=float)
        self._spline = None
        if len(self.t) >= 4 and np.all(np.diff(self.t) > 0):
            from scipy.interpolate import CubicSpline

            self._spline = CubicSpline(self.t, self.j.reshape(len(self.t), -1), axis=0)

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        tt = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), self.t[0], self.t[-1])
        if self._spline is not None:
            out = self._spline(tt).reshape(len(tt), *self.j.shape[1:])
        else:
            idx = np.clip(np.searchsorted(self.t, tt), 0, len(self.t) - 1)
            out = self.j[idx]
        return out[0] if np.ndim(t) == 0 else out


def transport(points: np.ndarray, labels: np.ndarray, t_from: np.ndarray, t_to: float, track: JointTrack) -> np.ndarray:
    """Move arm surface points captured at ``t_from`` (N,) (s) to time ``t_to``: each limb
    rigidly with its bone (:data:`LIMBS`), the joints from ``track``; other labels stay."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    out = pts.copy()
    if len(pts) == 0:
        return out
    t_from = np.broadcast_to(np.asarray(t_from, dtype=float).reshape(-1), (len(pts),))
    times, ti = np.unique(t_from, return_inverse=True)
    j = track(np.append(times, float(t_to)))  # (K + 1, 9, 3); the last row is t_to
    R = bone_frames(j[:, _FROM], j[:, _TO])  # (K + 1, limbs, 3, 3)
    O = j[:, _ORIGIN]  # (K + 1, limbs, 3)
    li = _LIMB_OF[np.asarray(labels, dtype=np.int64).reshape(-1)]
    m = li >= 0
    ti, li = ti.reshape(-1)[m], li[m]
    local = np.einsum("nij,nj->ni", R[ti, li], pts[m] - O[ti, li])
    out[m] = O[-1, li] + np.einsum("nji,nj->ni", R[-1, li], local)
    return out


# ----------------------------------------------------------------------------- scoring
@dataclass
class ContainmentRow:
    """One tracker output: share of the true arm surface inside each envelope, the envelopes'
    mean radii (m) and how many truth points were tested."""

    t: float
    inside: float
    inside_predicted: float
    radius: float
    radius_predicted: float
    n_points: int
    n_points_predicted: int
    horizon_s: float
    fallback: bool
    groups: dict


def truth_at(surface: ArmSurface, gt_t: np.ndarray, track: JointTrack, tau: float, fps: float,
             transported: bool = True) -> np.ndarray | None:
    """The true arm surface at time ``tau`` (s): the nearest frame's (within half a period), moved
    to ``tau`` (``transported``) or as it is; None beyond the sequence."""
    if len(gt_t) == 0:
        return None
    i = int(np.clip(np.searchsorted(gt_t, tau), 1, len(gt_t) - 1)) if len(gt_t) > 1 else 0
    if len(gt_t) > 1 and abs(gt_t[i - 1] - tau) <= abs(gt_t[i] - tau):
        i -= 1
    if abs(gt_t[i] - tau) > 0.5 / fps + 1e-6:
        return None
    pts, labs, dt = surface.frame(i)
    if not transported or len(pts) == 0:
        return np.asarray(pts, dtype=float)
    return transport(pts, labs, gt_t[i] + dt.astype(float), tau, track)


def containment_rows(data: Any, out: Any, latency_s: float = 0.0, horizon_s: float = 0.3,
                     config: Any = None, skip_s: float = 1.0, transported: bool = True,
                     results: Sequence[Any] | None = None) -> list[ContainmentRow]:
    """Score the envelopes of every tracker output of one sequence (``data``: SequenceData with
    ``arm_surface``; ``out``: TrackOutput with ``results``, or ``results`` given)."""
    from .tracker.envelope import EnvelopeConfig, contains, envelopes, mean_radius

    cfg = config if config is not None else EnvelopeConfig()
    surface = getattr(data, "arm_surface", None)
    results = list(results if results is not None else getattr(out, "results", None) or [])
    if surface is None or not results or len(data.gt_t) == 0:
        return []
    gt_t = np.asarray(data.gt_t, dtype=float)
    stamp0 = int(data.gt_stamp[0])
    track = JointTrack(gt_t, data.gt_joints)
    scored = np.asarray(getattr(out, "scored", np.ones(len(gt_t), bool)), dtype=bool)
    if not scored.any():
        return []
    t_start = float(gt_t[np.argmax(scored)]) + skip_s - 1e-9
    groups = {g: v for g, v in data.groups.items() if v is not None}
    rows = []
    for r in results:
        t = float(gt_t[0] + (int(r.stamp) - stamp0) * 1e-9)
        if t < t_start:
            continue
        env = envelopes(r, latency_s, horizon_s, cfg)
        now = truth_at(surface, gt_t, track, t + latency_s, data.fps, transported)
        later = truth_at(surface, gt_t, track, t + latency_s + env.horizon_s, data.fps, transported)
        if now is None:
            continue
        def share(caps, p) -> float:
            return float(np.mean(contains(caps, p))) if p is not None and len(p) else float("nan")

        rows.append(ContainmentRow(t, share(env.current, now), share(env.predicted, later), mean_radius(env.current),
                                   mean_radius(env.predicted), len(now), 0 if later is None else len(later),
                                   env.horizon_s, env.fallback, groups))
    return rows


def summarise(rows: Sequence[ContainmentRow], latency_s: float = 0.0, transported: bool = True) -> dict:
    """The score keys: ``containment``, ``containment_predicted`` (means over outputs of the share
    inside), ``envelope_radius_mm``, ``envelope_radius_predicted_mm`` (mean capsule radius),
    and ``containment_detail`` (counts, horizon, the lowest decile, per action)."""
    def block(rs) -> dict:
        cur = np.array([r.inside for r in rs if np.isfinite(r.inside)])
        pre = np.array([r.inside_predicted for r in rs if np.isfinite(r.inside_predicted)])
        rad = np.array([r.radius for r in rs if np.isfinite(r.radius)])
        radp = np.array([r.radius_predicted for r in rs if np.isfinite(r.radius_predicted)])
        f = lambda a, s=1.0: round(float(np.mean(a)) * s, 4) if len(a) else None  # noqa: E731
        return {"containment": f(cur), "containment_predicted": f(pre), "envelope_radius_mm": f(rad, 1000.0),
                "envelope_radius_predicted_mm": f(radp, 1000.0), "frames": len(cur), "frames_predicted": len(pre)}

    out = block(rows)
    detail = {"frames": out.pop("frames"), "frames_predicted": out.pop("frames_predicted"),
              "latency_s": float(latency_s),
              "horizon_s": round(float(np.mean([r.horizon_s for r in rows])), 4) if rows else None,
              "fallback": bool(rows) and all(r.fallback for r in rows),
              "truth": "visible true arm surface"
                       + (", moved to the envelope's time" if transported else ", nearest frame"),
              "frames_below_99": int(sum(1 for r in rows if np.isfinite(r.inside) and r.inside < 0.99)),
              "frames_predicted_below_97": int(sum(1 for r in rows if np.isfinite(r.inside_predicted)
                                                   and r.inside_predicted < 0.97))}
    cur = np.array([r.inside for r in rows if np.isfinite(r.inside)])
    pre = np.array([r.inside_predicted for r in rows if np.isfinite(r.inside_predicted)])
    detail["containment_p10"] = round(float(np.percentile(cur, 10)), 4) if len(cur) else None
    detail["containment_predicted_p10"] = round(float(np.percentile(pre, 10)), 4) if len(pre) else None
    actions = sorted({r.groups.get("action") for r in rows if r.groups.get("action") is not None})
    if actions:
        per = {a: block([r for r in rows if r.groups.get("action") == a]) for a in actions}
        detail["per_action"] = {str(a): {k: v for k, v in b.items() if not k.startswith("frames")} for a, b in per.items()}
    out["containment_detail"] = detail
    return out


def containment_scores(datas: Iterable[Any], outs: Iterable[Any], latency_s: float = 0.0, horizon_s: float = 0.3,
                       config: Any = None, transported: bool = True) -> dict:
    """:func:`summarise` over sequences; all values None when no sequence has a true arm surface
    (a bag, an old cache entry) or the tracker kept no results."""
    rows: list[ContainmentRow] = []
    for d, o in zip(datas, outs):
        rows += containment_rows(d, o, latency_s, horizon_s, config, transported=transported)
    if not rows:
        return {"containment": None, "containment_predicted": None, "envelope_radius_mm": None,
                "envelope_radius_predicted_mm": None}
    return summarise(rows, latency_s, transported)


def with_predictions(results: Sequence[Any], horizon_s: float = 0.3, predictor: Any = None,
                     meas_sigma: float | None = None) -> list[Any]:
    """The results of a tracker that does not predict (the seed) with a :class:`JointPredictor`
    run on their joints: ``sigma`` its filtered sigma, ``predicted`` / ``predicted_sigma`` at
    ``horizon_s``. Joints stay as the tracker gave them (only presence gates the predictor)."""
    from dataclasses import is_dataclass, replace

    from .tracker.prediction import JointPredictor

    p = predictor if predictor is not None else JointPredictor()
    out = []
    for r in results:
        p.update(int(r.stamp), r.joints, r.present, meas_sigma)
        _, sig = p.predict(0.0)
        pred, psig = p.predict(horizon_s)
        sig = np.where(np.isfinite(sig), sig, 0.0)
        fields = dict(sigma=sig, predicted=pred, predicted_sigma=psig, horizon_s=float(horizon_s))
        out.append(replace(r, **fields) if is_dataclass(r) else type(r)(**{**vars(r), **fields}))
    return out


def arm_surface_sequence(seq: Any, rig: Any = None, max_points: int = MAX_POINTS) -> ArmSurface:
    """Render ``seq`` (no detection) for its true arm surface only: for a fused-cloud cache entry
    written before the surface was kept (about half the cost of detecting it again)."""
    from .synth.workcell import Workcell

    wc = Workcell(seq, rig)
    col = ArmSurfaceCollector(wc, max_points)
    for f in wc.frames():
        col.add(f)
    return col.result()
