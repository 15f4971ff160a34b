"""Offline evaluation: sequences (rendered in memory or read from bags) through the pipeline,
scored against the ground truth with the thesis's metrics (section 4.4).

Detection does not depend on the tracker's parameters, so the fused clouds of a sequence are
computed once (:func:`detect_sequence`, cached on disk by :class:`FusedCache`) and any number
of tracker configurations run on them (:func:`track_sequence`).
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from .config import CameraConfig, load_cameras
from .joints import N_JOINTS
from .metrics import TrackingMetrics
from .pipeline import DetectionPipeline, events_from_bag, events_from_frames
from .tracker.body_config import BodyConfig, body_config_from_dict, load_body_config
from .tracker.config import make_config, needs_body
from .tracker.profiles import build_tracker


@dataclass
class SequenceData:
    """A sequence's fused clouds and ground truth: the tracker's whole input."""

    name: str
    groups: dict  # {"subject": .., "action": ..}
    fps: float
    t0_ns: int  # the sequence's start on the stamp clock
    set_stamps: np.ndarray  # (S,) int64 ns
    clouds: list[np.ndarray]  # S x (N_i, 3) float32
    cameras_in_set: list[tuple[str, ...]]
    gt_t: np.ndarray  # (T,) s from the start
    gt_stamp: np.ndarray  # (T,) int64 ns
    gt_joints: np.ndarray  # (T, 9, 3)
    gt_observed: np.ndarray  # (T, 9) bool
    body: BodyConfig
    stage_ms: dict = field(default_factory=dict)
    singles: dict[str, list[np.ndarray]] = field(default_factory=dict)  # camera -> per-set cloud alone
    arm_surface: Any = None  # containment.ArmSurface: the true arm surface per gt frame (None: unknown)
    # (S,) int64 ns: per set the mean true capture time of its members' depth frames, on the
    # ground truth's clock (synthetic data; None: unknown, e.g. a bag or an older cache file)
    set_capture_ns: np.ndarray | None = None

    def single_camera(self, camera: str) -> "SequenceData":
        """The same sequence as one camera alone would have seen it (thesis Fig. 4.22-4.24)."""
        if camera not in self.singles:
            raise KeyError(f"{self.name}: no single-camera clouds of {camera} (detect with singles=True)")
        clouds = self.singles[camera]
        keep = [i for i, c in enumerate(clouds) if len(c)]
        return SequenceData(self.name, dict(self.groups), self.fps, self.t0_ns, self.set_stamps[keep],
                            [clouds[i] for i in keep], [(camera,)] * len(keep), self.gt_t, self.gt_stamp,
                            self.gt_joints, self.gt_observed, self.body, self.stage_ms, arm_surface=self.arm_surface)
        # (the single camera's capture times are not kept: its clouds pair by stamp)


def _camera_configs_for(wc) -> list[CameraConfig]:
    """The camera table the synthetic sequence's workcell.yaml would hold."""
    from .synth.output import workcell_config
    from .config import CameraConfig as CC

    table = workcell_config(wc)
    return [CC(n, e["base_name"], tuple(e["translation"]), tuple(e["rotation"]), e["near"], e["segmentation"])
            for n, e in table.items()]


def detect_sequence(seq, rig=None, cameras: Iterable[str] | None = None, detection: dict | None = None,
                    progress=None, singles: bool = False) -> SequenceData:
    """Render ``seq`` frame by frame in memory and run sync, segmentation and fusion on it."""
    return detect_sequence_variants(seq, [cameras], rig, detection, progress, singles)[0]


def detect_sequence_variants(seq, camera_sets: list, rig=None, detection: dict | None = None, progress=None,
                             singles: bool = False) -> list[SequenceData]:
    """:func:`detect_sequence` once per entry of ``camera_sets`` (each a list of camera names,
    or None: all), the sequence rendered only once."""
    from .containment import ArmSurfaceCollector
    from .synth.output import measured_body
    from .synth.timing import EPOCH_NS
    from .synth.workcell import Workcell

    wc = Workcell(seq, rig)
    cams = _camera_configs_for(wc)
    pipes = [DetectionPipeline(cams, fps=seq.fps, detection=detection, use=c, singles=singles) for c in camera_sets]
    gt = []
    sets: list[list] = [[] for _ in pipes]
    arms = ArmSurfaceCollector(wc)
    capture: dict[tuple[str, int], int] = {}  # (camera, depth stamp) -> true capture time (ns)

    def frames():
        for f in wc.frames():
            arms.add(f)
            for c in f.cameras:
                if c.depth_time is not None and c.capture_t is not None:
                    capture[(c.camera, c.depth_time.stamp_ns)] = EPOCH_NS + int(round(c.capture_t * 1e9))
            gt.append(WorkcellTruth(f.t, f.stamp_ns, f.joints, f.observed))  # not the images
            if progress:
                progress(len(gt), seq.n_frames)
            yield f

    for ev in events_from_frames(frames()):
        for pipe, out in zip(pipes, sets):
            out.extend(pipe.feed(ev))
    for pipe, out in zip(pipes, sets):
        out.extend(pipe.flush())
    body = body_config_from_dict(measured_body(wc), f"sequence {seq.name}")
    surface = arms.result()
    datas = []
    for pipe, out in zip(pipes, sets):
        stage = pipe.times.ms()
        stage["render"] = round(1000.0 * wc.render_s / max(len(gt), 1), 2)
        datas.append(SequenceData(
            name=seq.name, groups=sequence_groups(seq),
            fps=seq.fps, t0_ns=EPOCH_NS,
            set_stamps=np.array([s.stamp_ns for s in out], dtype=np.int64),
            clouds=[s.points for s in out], cameras_in_set=[s.cameras for s in out],
            gt_t=np.array([f.t for f in gt]), gt_stamp=np.array([f.stamp_ns for f in gt], dtype=np.int64),
            gt_joints=np.stack([f.joints for f in gt]) if gt else np.zeros((0, N_JOINTS, 3)),
            gt_observed=np.stack([f.observed for f in gt]) if gt else np.zeros((0, N_JOINTS), bool),
            body=body, stage_ms=stage,
            singles={c: [s.singles.get(c, np.zeros((0, 3), np.float32)) for s in out] for c in pipe.cameras}
            if singles else {}, arm_surface=surface, set_capture_ns=_set_capture_ns(out, capture)))
    return datas


def _set_capture_ns(sets, capture: dict) -> np.ndarray | None:
    """Per fused set the mean true capture time of its members (None if one is unknown)."""
    out = []
    for s in sets:
        t = [capture.get((cam, int(st))) for cam, st in s.member_stamps.items()]
        if not t or any(x is None for x in t):
            return None
        out.append((sum(t) + len(t) // 2) // len(t))
    return np.array(out, dtype=np.int64)


def sequence_groups(seq) -> dict:
    """The metric groups of a synthetic sequence: subject and action (5six), category (the
    procedural motions) and the sequence's name (per_subject, per_action, per_category,
    per_sequence in the summaries; a None group is left out)."""
    return {"subject": seq.meta.get("subject"), "action": seq.meta.get("action"),
            "category": seq.meta.get("category"), "sequence": seq.name}


def rig_signature(rig) -> str | None:
    """A short hash of a rig's cameras (names, serials, poses, intrinsics) for cache keys;
    None for the default rig."""
    if rig is None:
        return None
    h = hashlib.sha1()
    for c in rig:
        h.update(repr((c.name, c.serial, np.round(c.T_world_cam, 6).tolist(), c.near,
                       tuple(round(float(x), 4) for x in (c.intrinsics.fx, c.intrinsics.fy, c.intrinsics.cx,
                                                         c.intrinsics.cy)))).encode())
    return h.hexdigest()[:12]


@dataclass(frozen=True)
class WorkcellTruth:
    """What detect_sequence keeps of a rendered frame."""

    t: float
    stamp_ns: int
    joints: np.ndarray
    observed: np.ndarray


def detect_bag(seq_dir: str | Path, cameras: Iterable[str] | None = None, detection: dict | None = None) -> SequenceData:
    """Run detection on a sequence directory written by ``fivesix synth`` (bag/, groundtruth.csv,
    workcell.yaml, body.yaml) or on a bag directory with those files beside it."""
    from .synth.output import read_groundtruth

    d = Path(seq_dir)
    bag = d / "bag" if (d / "bag").is_dir() else d
    root = bag.parent if bag != d else d
    if not (root / "workcell.yaml").exists() and (bag / "workcell.yaml").exists():
        root = bag
    cams = load_cameras(root / "workcell.yaml")
    gt_t_abs, gt_j, gt_obs = read_groundtruth(root / "groundtruth.csv")
    body = load_body_config(root / "body.yaml")
    pipe = DetectionPipeline(cams, fps=_fps_of(gt_t_abs), detection=detection, use=cameras)
    sets = []
    for ev in events_from_bag(bag):
        sets.extend(pipe.feed(ev))
    sets.extend(pipe.flush())
    stamps = np.round(gt_t_abs * 1e9).astype(np.int64)
    t0 = int(stamps[0]) if len(stamps) else 0
    return SequenceData(
        name=root.name, groups={"sequence": root.name}, fps=_fps_of(gt_t_abs), t0_ns=t0,
        set_stamps=np.array([s.stamp_ns for s in sets], dtype=np.int64), clouds=[s.points for s in sets],
        cameras_in_set=[s.cameras for s in sets], gt_t=(stamps - t0) * 1e-9, gt_stamp=stamps, gt_joints=gt_j,
        gt_observed=gt_obs, body=body, stage_ms=pipe.times.ms())


def _fps_of(t: np.ndarray) -> float:
    if len(t) < 2:
        return 5.0
    return float(round(1.0 / np.median(np.diff(t))))


@dataclass
class TrackOutput:
    est: np.ndarray  # (T, 9, 3) per ground-truth frame
    present: np.ndarray  # (T, 9)
    scored: np.ndarray  # (T,) bool: frames from the tracker's start on
    frames_without_output: int
    ms_per_frame: float
    results: list = field(default_factory=list)  # the tracker's TrackResults, in stamp order (envelopes)


KINECT_PERIOD_NS = int(1e9 / 30)


def _pair_window_ns(fps: float, by_capture: bool) -> int:
    """How far (ns) an output's stamp (or its set's capture time) may lie from a ground-truth
    frame's to be scored against it: half a period; by capture time at least a Kinect period,
    because a frame's ground-truth time is the mean of the four cameras' capture times, whose
    phases are independent within a Kinect period, and a set holding some of them (a camera
    dropped, or in the next set) has a mean up to about a period away (at 30 Hz half a period
    left 5-17% of the frames of s1_a1/a5 without an output)."""
    half = int(0.5e9 / fps)
    return max(half, KINECT_PERIOD_NS) if by_capture else half


def track_sequence(data: SequenceData, profile: str = "seed", tracker: Any = None, pair: str = "capture",
                   **overrides: Any) -> TrackOutput:
    """Run a tracker over the fused sets and line its outputs up with the ground-truth frames:
    each ground-truth frame takes the output whose set was captured nearest its time, within
    half a period (``pair='capture'``, when the data knows the sets' capture times; else, and
    with ``pair='stamp'``, the output whose stamp is nearest); a frame with none is scored as
    not estimated. ``tracker``: one built by the caller (of ``profile``'s kind, e.g. with its
    own torso source), instead of ``build_tracker``'s."""
    config = make_config(profile, **overrides)
    # the seed starts where its hand-measured body was measured; the default finds the body
    # itself and starts with the sequence
    body = data.body if needs_body(config) else None
    if tracker is None:
        tracker = build_tracker(body, config)
    start_t = body.start_t if body is not None else 0.0
    start_ns = data.t0_ns + int(round(start_t * 1e9)) - int(0.5e9 / data.fps)
    outs_t, outs_j, outs_p, outs_r = [], [], [], []
    track_s = 0.0
    # an output is paired with the ground-truth frame its set was captured at: the set's
    # capture time when known (synthetic data), else its stamp (which carries the hidden host
    # latency: 10-60 ms at realism thesis, a period or two at 30 Hz)
    by_capture = pair == "capture" and data.set_capture_ns is not None
    keys = data.set_capture_ns if by_capture else data.set_stamps
    for stamp, key, cloud in zip(data.set_stamps, keys, data.clouds):
        if stamp < start_ns:
            continue
        t0 = time.perf_counter()
        r = tracker.step(cloud, int(stamp))
        track_s += time.perf_counter() - t0
        outs_t.append(int(key))
        outs_j.append(r.joints)
        outs_p.append(r.present)
        outs_r.append(r)
    T = len(data.gt_stamp)
    est = np.full((T, N_JOINTS, 3), np.nan)
    present = np.zeros((T, N_JOINTS), bool)
    scored = data.gt_stamp >= start_ns
    missing = 0
    if outs_t:
        ot = np.array(outs_t)
        idx = np.clip(np.searchsorted(ot, data.gt_stamp), 1, len(ot) - 1) if len(ot) > 1 else np.zeros(T, int)
        if len(ot) > 1:
            left = ot[idx - 1]
            idx = np.where(np.abs(data.gt_stamp - left) <= np.abs(ot[idx] - data.gt_stamp), idx - 1, idx)
        near = np.abs(ot[idx] - data.gt_stamp) <= _pair_window_ns(data.fps, by_capture)
        for i in np.nonzero(near & scored)[0]:
            est[i] = outs_j[idx[i]]
            present[i] = outs_p[idx[i]]
        missing = int((~near & scored).sum())
    else:
        missing = int(scored.sum())
    return TrackOutput(est, present, scored, missing, 1000.0 * track_s / max(len(outs_t), 1), outs_r)


def score(datas: list[SequenceData], outs: list[TrackOutput], envelope: dict | bool | None = None) -> dict:
    """The tracking metrics, and containment (``containment.containment_scores``; ``envelope``:
    its keyword arguments, e.g. ``latency_s``, ``horizon_s``, ``config``; False: no containment,
    which is faster)."""
    from .containment import containment_scores

    m = TrackingMetrics(skip_s=1.0)
    for d, o in zip(datas, outs):
        k = o.scored
        m.add(d.gt_t[k], o.est[k], o.present[k], d.gt_joints[k], d.gt_observed[k],
              {g: v for g, v in d.groups.items() if v is not None})
    out = m.summary()
    out["frames_without_output"] = int(sum(o.frames_without_output for o in outs))
    out["ms_per_frame"] = round(float(np.mean([o.ms_per_frame for o in outs])), 2) if outs else None
    stages: dict[str, list[float]] = {}
    for d in datas:
        for k, v in d.stage_ms.items():
            stages.setdefault(k, []).append(v)
    out["stage_ms"] = {k: round(float(np.mean(v)), 2) for k, v in sorted(stages.items())}
    if envelope is not False:
        out.update(containment_scores(datas, outs, **(envelope or {})))
    return out


class FusedCache:
    """Fused clouds of synthetic sequences on disk, keyed by what produced them: the sequence,
    the cameras, the detection settings and the source of the renderer and detection code."""

    def __init__(self, root: str | Path):
        self.root = Path(root)

    @staticmethod
    def code_hash() -> str:
        """A hash of the code the fused clouds depend on (synth, detection, fusion, the pipeline and sync): a
        change in any of it invalidates the cache."""
        here = Path(__file__).parent
        h = hashlib.sha1()
        for p in sorted([*here.glob("synth/*.py"), *here.glob("detection/*.py"), here / "fusion.py",
                         here / "pipeline.py", here / "set_assembler.py", here / "set_fusion.py", here / "sync.py",
                         here / "containment.py", here / "frames.py", here / "data" / "body_mesh.npz"]):
            h.update(p.read_bytes())
        return h.hexdigest()[:12]

    def key(self, seq, cameras, detection, singles: bool = False, rig=None) -> str:
        """The cache key of ``seq`` detected with ``cameras`` and ``detection`` (and singles) on
        ``rig`` (a list of SimCamera, None: the default rig): its name and a hash of everything
        that changes the clouds (the body model and the realism level included)."""
        from .synth.realism import realism_level

        parts = (seq.name, seq.seed, seq.fps, seq.n_frames, sorted(cameras or []),
                 sorted((detection or {}).items()), singles, self.code_hash(), getattr(seq, "body", "capsules"),
                 realism_level(getattr(seq, "realism", None)))
        sig = rig_signature(rig)
        h = hashlib.sha1(repr(parts if sig is None else parts + (sig,)).encode())
        return f"{seq.name}-{h.hexdigest()[:16]}"

    def load(self, key: str) -> SequenceData | None:
        """The :class:`SequenceData` stored under ``key``, or ``None`` when there is none."""
        p = self.root / f"{key}.npz"
        if not p.exists():
            return None
        z = np.load(p, allow_pickle=True)
        meta = z["meta"].item()
        offs = z["offsets"]
        pts = z["points"]
        clouds = [pts[offs[i]:offs[i + 1]] for i in range(len(offs) - 1)]
        singles = {}
        for cam in meta.get("single_cameras", []):
            so, sp = z[f"single_offsets_{cam}"], z[f"single_points_{cam}"]
            singles[cam] = [sp[so[i]:so[i + 1]] for i in range(len(so) - 1)]
        from .containment import ArmSurface

        return SequenceData(meta["name"], meta["groups"], meta["fps"], meta["t0_ns"], z["set_stamps"], clouds,
                            meta["cameras_in_set"], z["gt_t"], z["gt_stamp"], z["gt_joints"], z["gt_observed"],
                            body_config_from_dict(meta["body"], key), meta["stage_ms"], singles,
                            ArmSurface.from_arrays(z),
                            z["set_capture_ns"] if "set_capture_ns" in z.files else None)

    def save(self, key: str, d: SequenceData) -> None:
        """Store ``d`` under ``key`` (written to a temporary file and renamed, so a reader never sees half a
        file)."""
        self.root.mkdir(parents=True, exist_ok=True)
        offs = np.cumsum([0] + [len(c) for c in d.clouds])
        pts = np.concatenate(d.clouds) if d.clouds else np.zeros((0, 3), np.float32)
        meta = {"name": d.name, "groups": d.groups, "fps": d.fps, "t0_ns": d.t0_ns,
                "cameras_in_set": d.cameras_in_set, "body": d.body.to_dict(), "stage_ms": d.stage_ms,
                "single_cameras": list(d.singles)}
        extra = {}
        for cam, clouds in d.singles.items():
            extra[f"single_offsets_{cam}"] = np.cumsum([0] + [len(c) for c in clouds])
            extra[f"single_points_{cam}"] = np.concatenate(clouds) if clouds else np.zeros((0, 3), np.float32)
        if d.arm_surface is not None:
            extra.update(d.arm_surface.arrays())
        if d.set_capture_ns is not None:
            extra["set_capture_ns"] = d.set_capture_ns
        tmp = self.root / f"{key}.tmp.npz"
        np.savez(tmp, meta=np.array(meta, dtype=object), offsets=offs, points=pts, set_stamps=d.set_stamps,
                 gt_t=d.gt_t, gt_stamp=d.gt_stamp, gt_joints=d.gt_joints, gt_observed=d.gt_observed, **extra)
        tmp.replace(self.root / f"{key}.npz")


# -- detection scores (fivesix eval --stage detection) ------------------------------------------

@dataclass
class _GTView:
    """What score_frame needs of a camera: labels, the visible true depth, intrinsics, name."""

    camera: str
    labels: np.ndarray
    depth: np.ndarray
    intrinsics: Any


class DetectionScorer:
    """Scores each fused set against the ground truth of the frames its clouds came from.

    The true surface is the renderer's noise-free depth at the pixels where the sensor returned
    a depth (``/groundtruth/<cam>/depth``), seen through the true extrinsics; masks are scored
    over the pixels with depth (a pixel without depth gives no point whatever the mask says).
    """

    def __init__(self, T_true: dict[str, np.ndarray], keep: int | None = 64):
        self.T_true = T_true
        self.keep = keep  # views kept (sets come out a frame or two late); None = all
        self._gt: dict[tuple[str, int], _GTView] = {}
        self.rows: list[dict] = []

    def add_gt(self, camera: str, stamp_ns: int, labels: np.ndarray, published: np.ndarray, true: np.ndarray | None,
               intrinsics) -> None:
        """Keep one camera frame's ground truth (labels; the true depth where the published one has depth,
        else the published) to score the set that holds it (only the last ``keep`` frames when given)."""
        depth = published if true is None else np.where(published > 0, true, 0).astype(np.uint16)
        self._gt[(camera, int(stamp_ns))] = _GTView(camera, labels, depth, intrinsics)
        if self.keep is not None and len(self._gt) > self.keep:
            for k in list(self._gt)[: len(self._gt) - self.keep]:
                del self._gt[k]

    def score(self, fs, groups: dict) -> None:
        """Score the fused set ``fs`` (its masks and fused points) against the ground truth kept for its
        cameras' frames and add the row, tagged with ``groups``; a set with none of them kept is skipped."""
        from .detection_scoring import score_frame

        views, masks = [], {}
        for cam, seg in fs.per_camera.items():
            stamp = fs.member_stamps[cam]
            v = self._gt.get((cam, int(stamp)))
            if v is not None:
                views.append(v)
                masks[cam] = seg.mask
        if not views:
            return
        row = score_frame(views, masks, fs.points, {v.camera: self.T_true[v.camera] for v in views})
        row["groups"] = groups
        self.rows.append(row)


def summarise_detection(rows: list[dict]) -> dict:
    """Means over frames: per camera IoU/precision/recall, fused_within_3cm, arm_surface_coverage;
    also per action."""
    def block(rs):
        cams: dict[str, dict[str, list[float]]] = {}
        for r in rs:
            for c, s in r["cameras"].items():
                for k, v in s.items():
                    cams.setdefault(c, {}).setdefault(k, []).append(v)
        mean = lambda xs: float(np.nanmean(xs)) if len(xs) and not np.all(np.isnan(xs)) else None  # noqa: E731
        return {"frames": len(rs),
                "cameras": {c: {k: mean(v) for k, v in sorted(d.items())} for c, d in sorted(cams.items())},
                "fused_within_3cm": mean([r["fused_within_3cm"] for r in rs]),
                "arm_surface_coverage": mean([r["arm_surface_coverage"] for r in rs])}

    out = block(rows)
    actions = sorted({r["groups"].get("action") for r in rows if r["groups"].get("action") is not None})
    out["per_action"] = {str(a): block([r for r in rows if r["groups"].get("action") == a]) for a in actions}
    cats = sorted({r["groups"].get("category") for r in rows if r["groups"].get("category") is not None})
    if cats:
        out["per_category"] = {c: block([r for r in rows if r["groups"].get("category") == c]) for c in cats}
    return out


def detection_scores_sequence(seq, rig=None, cameras=None, progress=None) -> list[dict]:
    """Render ``seq`` in memory, run detection and score every fused set."""
    from .synth.workcell import Workcell

    wc = Workcell(seq, rig)
    cams = _camera_configs_for(wc)
    pipe = DetectionPipeline(cams, fps=seq.fps, use=cameras, keep_segmentation=True)
    scorer = DetectionScorer({c.name: c.T_world_cam for c in wc.rig})
    groups = sequence_groups(seq)

    def frames():
        for f in wc.frames():
            for c in f.cameras:
                if c.depth_time is not None:
                    scorer.add_gt(c.camera, c.depth_time.stamp_ns, c.labels, c.depth, c.true_depth, c.intrinsics)
            if progress:
                progress(f.index + 1, seq.n_frames)
            yield f

    for ev in events_from_frames(frames()):
        for fs in pipe.feed(ev):
            scorer.score(fs, groups)
    for fs in pipe.flush():
        scorer.score(fs, groups)
    return scorer.rows


def detection_scores_bag(seq_dir, cameras=None, warn=None) -> list[dict]:
    """Detection scores of a sequence directory from ``fivesix synth``: the ground-truth labels and
    depth are read from the bag's /groundtruth topics, the cameras' true (rendering) poses from
    ``truth.yaml`` beside ``workcell.yaml``. A directory without it (written before truth.yaml
    existed) is scored with the calibrated poses of workcell.yaml, so fused_within then includes
    the calibration error; ``warn`` (a callable taking a line) is told so."""
    from .bag.reader import open_bag
    from .synth.output import read_truth_yaml

    d = Path(seq_dir)
    bag = d / "bag" if (d / "bag").is_dir() else d
    root = bag.parent if bag != d else d
    cams = load_cameras(root / "workcell.yaml")
    pipe = DetectionPipeline(cams, fps=5.0, use=cameras, keep_segmentation=True)
    truth = {c.name: c.T_world_cam for c in cams}
    if (root / "truth.yaml").exists():
        truth.update(read_truth_yaml(root / "truth.yaml"))
    elif warn is not None:
        warn(f"{root}: no truth.yaml (rendering extrinsics); scoring with the calibrated poses of workcell.yaml")
    scorer = DetectionScorer(truth, keep=None)
    gt: dict[tuple[str, int], dict] = {}
    intr: dict[str, Any] = {}
    from .bag.layout import DEPTH, INFO, camera_streams

    with open_bag(bag) as r:
        streams = {t: ct for t, ct in camera_streams(r.topics).items() if ct.stream in (DEPTH, INFO)}
        wanted = sorted(set(streams) | {t for t in r.topics if t.startswith("/groundtruth/")})
        for rec in r.messages(wanted):
            p = rec.topic.strip("/").split("/")
            ct = streams.get(rec.topic)
            if p[0] == "groundtruth" and len(p) == 3:
                gt.setdefault((p[1], rec.stamp_ns), {})[p[2]] = rec.payload
            elif ct is not None and ct.stream == DEPTH:  # raw or compressedDepth (decoded: lossless)
                gt.setdefault((ct.camera, rec.stamp_ns), {})["published"] = rec.payload
            elif ct is not None and ct.stream == INFO:
                intr[ct.camera] = rec.payload
    for (cam, stamp), g in gt.items():
        if "labels" in g and "published" in g and cam in intr:
            scorer.add_gt(cam, stamp, g["labels"], g["published"], g.get("depth"), intr[cam])
    for ev in events_from_bag(bag):
        for fs in pipe.feed(ev):
            scorer.score(fs, {})
    for fs in pipe.flush():
        scorer.score(fs, {})
    return scorer.rows


def detection_scores(args, text: bool = False):
    """``fivesix eval --stage detection``: the summary dict, or its text form."""
    import sys

    from .synth.dataset import named_dataset
    from .synth.rig import load_rig

    cams = [f"kinect2_{k}" for k in args.cameras] if args.cameras else None
    rows: list[dict] = []
    if args.bags:
        for b in args.bags:
            rows += detection_scores_bag(b, cams, warn=lambda m: print(f"fivesix eval: {m}", file=sys.stderr))
    else:
        rig = load_rig(args.rig) if getattr(args, "rig", None) else None
        for seq in named_dataset(args.dataset or "5six", fps=args.fps, subjects=args.subjects, actions=args.actions,
                                 clips=getattr(args, "clips", None)):
            seq.realism = getattr(args, "realism", None)
            if args.frames:
                seq.n_frames = min(seq.n_frames, args.frames)
            if getattr(args, "body", None):
                seq.body = args.body
            rows += detection_scores_sequence(seq, rig=rig, cameras=cams)
    s = summarise_detection(rows)
    if not text:
        return s
    lines = [f"detection over {s['frames']} fused sets: fused within 3 cm {_f(s['fused_within_3cm'])}, "
             f"arm surface covered {_f(s['arm_surface_coverage'])}"]
    for c, v in s["cameras"].items():
        lines.append(f"  {c}: IoU {_f(v.get('iou'))}  precision {_f(v.get('precision'))}  recall {_f(v.get('recall'))}")
    for key, label in (("per_action", "action"), ("per_category", "category")):
        for a, v in s.get(key, {}).items():
            ious = " ".join(f"{c[-1]}:{_f(x.get('iou'), '.3f')}" for c, x in v["cameras"].items())
            lines.append(f"  {label} {a}: IoU {ious}  within 3 cm {_f(v['fused_within_3cm'])}")
    return "\n".join(lines)


def _f(x, spec=".4f"):
    return "-" if x is None else format(x, spec)
