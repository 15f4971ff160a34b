"""A rendered bag played through ``player`` and the node graph scores as ``fivesix eval`` does.

The offline path (``fivesix eval BAG``: :func:`~fivesix_tracking.evaluation.detect_bag`,
:func:`~fivesix_tracking.evaluation.track_sequence`, :func:`~fivesix_tracking.evaluation.score`)
and the live one (``player`` -> four ``segmenter`` -> ``fusion`` -> ``tracker``, one process each,
with the shipped ``config/workcell.yaml`` made for the bag by
:func:`~fivesix_tracking.graph_measure.bag_params_file`: its camera table and ``body.yaml``) run
the same cores with the same settings, and the tracker is seeded: fed the same fused sets, the
two must agree exactly, set by set, not within a tolerance. So the test checks, in order:

1. no stage dropped anything (every node's drop counters on ``/diagnostics`` did not move, no
   camera went stale): otherwise the two paths saw different inputs and the test fails saying
   where (a run with drops is repeated once at half the rate first: the machine is shared);
2. the fused sets are the same: the graph has every offline set (same stamp, same cameras, the
   same points up to order: fusion merges the cameras in arrival order);
3. the joints of every common set are identical (NaN where missing), so are the present flags;
4. scores (the live joints lined up with the ground truth as ``track_sequence`` does): on the
   common sets equal to ``fivesix eval``'s; on all of them within what the graph-only sets can
   change: each is one ground-truth frame, at most 4 (joint) pairs of ``n_both``.

Where the two paths differ by design, the test makes them meet:

* the first frame: offline it never gives a set (the bag writer logs each depth image just
  before its camera_info, and the offline pipeline drops images that come before a camera's
  first camera_info); live it depends on which the segmenter's executor takes first. The
  player starts just after frame 0 (``start_offset``), and the segmenters know the intrinsics
  from the warm-up, so both paths start at frame 1;
* the last frame: both paths fuse it (offline, ``DetectionPipeline.flush()`` empties each
  camera's depth/colour synchroniser at the end of the input; live, the segmenter's
  ``inter_message_lower_bound`` lets the pair go as soon as it is complete);
* the warm-up: the first call of each node's cores loads numba kernels, several frame periods
  on this machine, so the worker would skip frames. The probe first feeds the segmenters the
  bag's first frame stamped 100 s later, until its joints come out; the bag's stamps are then
  100 s earlier and every node restarts as on a bag loop (synchronisers and sets reset, the
  tracker back to its seeded start, as new).

The player runs slowly (a rate factor from the offline stage times, 0.1-0.35) and the fusion
node's ``camera_timeout`` is 60 s (the warm-up and the player's start can be seconds apart;
staleness is tested in test_graph_pipeline).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from std_msgs.msg import String

from fivesix_tracking import graph_measure as gm
from fivesix_tracking.joints import JOINT_NAMES, TRACKED_JOINTS
from fivesix_tracking.nodes import msgs
from fivesix_tracking.nodes.qos import sensor_qos
from graph_util import _ros_env, _shm  # noqa: F401  (autouse fixtures)
from graph_util import NodeProcess, Probe, graph_env, use_node_shm_profile

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")

use_node_shm_profile()  # set when collected: before this process's first participant

NODES = "fivesix_tracking.nodes."
CAMERAS = [f"kinect2_{k}" for k in (1, 2, 3, 4)]
FRAMES = 15  # 3 s at 5 Hz: 10 scored frames (from 1 s on) x 4 tracked joints
DEADLINE = 60.0
NS = 1_000_000_000
MIN_RATE, MAX_RATE = 0.1, 0.35  # player rate factors
SEG_DROPS = ("skipped_busy", "dropped_bad_messages", "dropped_error", "dropped_segmentation_error")
FUSION_DROPS = ("dropped_late", "dropped_incomplete", "skipped_busy", "fuse_errors", "dropped_bad_messages")
TRACKER_DROPS = ("skipped_busy", "out_of_order", "errors", "dropped_bad_messages")


@pytest.fixture(scope="module")
def seq_dir(tmp_path_factory) -> Path:
    """A short rendered sequence (subject 1, action 1, 5 Hz), as ``fivesix demo`` writes one."""
    from fivesix_tracking.synth.dataset import sequence
    from fivesix_tracking.synth.output import write_sequence
    from fivesix_tracking.synth.workcell import Workcell

    out = tmp_path_factory.mktemp("replay") / "s1_a1"
    seq = sequence(1, 1, fps=5.0, n_frames=FRAMES)
    # clean (the skinned body, the default): a test that the graph fuses and tracks what the
    # offline path does, set by set, with the player's start offset measured on the clean timing
    # model; at thesis the host stamps move frame 0 (the offline path fused a set the player skips)
    seq.realism = "clean"
    write_sequence(Workcell(seq), out, points=False)
    return out


@pytest.fixture(scope="module")
def offline(seq_dir: Path) -> dict:
    """``fivesix eval seq_dir``'s calls, and the tracker's output for every fused set."""
    from fivesix_tracking.evaluation import detect_bag, score, track_sequence
    from fivesix_tracking.tracker import build_tracker, make_config

    data = detect_bag(seq_dir)
    out = track_sequence(data, "seed")
    result = score([data], [out])
    tracker = build_tracker(data.body, make_config("seed"))  # what track_sequence steps, set by set
    assert data.body.start_t == 0.0  # so the live tracker, which tracks every set, starts as it does
    steps = {int(s): tracker.step(c, int(s)) for s, c in zip(data.set_stamps, data.clouds)}
    return {"data": data, "out": out, "score": result, "steps": steps}


def playback_rate(data) -> float:
    """A rate factor leaving every stage two frame periods of slack on this machine: four
    segmentations, a fusion and a tracker step (offline ms, which include this machine's load)
    take at most half a period of one core."""
    ms = data.stage_ms
    work_s = (len(CAMERAS) * ms.get("segment", 50.0) + ms.get("fuse", 20.0) + 30.0) / 1000.0
    return float(np.clip((1.0 / data.fps) / (2.0 * work_s), MIN_RATE, MAX_RATE))


def statuses(arr: DiagnosticArray) -> dict[str, dict[str, str]]:
    return {st.name: msgs.diagnostic_values(st) for st in arr.status}


DIAG_NAMES = {f"segmenter_{c}: {c}" for c in CAMERAS} | {"fusion", "tracker"}
WARM_SHIFT_NS = 100 * NS  # the warm-up frame is stamped this far after the bag


def first_frame_and_offset(bag: Path) -> tuple[dict, float]:
    """The bag's first message of each camera topic (decoded), and the start offset (s) that
    skips the first frame: offline, that frame never gives a set (the writer logs each depth
    image just before its camera_info, and the offline pipeline drops images before a camera's
    first camera_info); live, after the warm-up, the segmenters know the intrinsics already."""
    from fivesix_tracking.bag.reader import SynthBagReader

    first: dict = {}
    log_of: list[tuple[int, int]] = []  # (stamp, log time) of every camera message
    with SynthBagReader(bag) as r:
        start = r.start_ns
        for rec in r.messages(gm.camera_topics(CAMERAS)):
            first.setdefault(rec.topic, rec)
            log_of.append((rec.stamp_ns, rec.log_ns))
    from fivesix_tracking.synth.output import read_groundtruth

    # frame 0's messages are stamped within 0.1 s of its tick (capture phase, colour lag, clock offset)
    t0 = int(round(read_groundtruth(bag.parent / "groundtruth.csv")[0][0] * 1e9))
    last0 = max(lg for st, lg in log_of if st < t0 + NS // 10)
    first1 = min(lg for st, lg in log_of if st >= t0 + NS // 10)
    assert last0 < first1, "frames 0 and 1 overlap in log time: no start offset skips frame 0 alone"
    return first, (first1 - 1_000_000 - start) / NS  # 1 ms before frame 1's first message


class LiveRun:
    """Segmenters, fusion, tracker and a waiting player, one process each, heard by a probe.

    :meth:`warm_up` feeds the segmenters the bag's first frame, stamped 100 s after the bag,
    until its joints come out: every node has then loaded its numba kernels (seconds on this
    machine, several frame periods) and knows the intrinsics. :meth:`play` lets the player go
    (it waits for two subscribers a topic: the segmenter and, subscribing last, the probe); its
    stamps are 100 s earlier, so every node restarts as on a bag loop: segmenter synchronisers
    and fusion's sets reset, and the tracker is reset to its seeded start, as a new one.
    """

    def __init__(self, seq_dir: Path, workdir: Path, rate: float, start_offset: float) -> None:
        self.workdir = workdir
        self.rate = rate
        self.params = gm.bag_params_file(seq_dir, workdir / "params.yaml",
                                         overrides={"fusion": {"camera_timeout": 60.0},
                                                    # the bag's own stamps on today's clock (no sim time): the
                                                    # fail-safe's age limit off, this test compares the joints
                                                    # the seed, as the offline run it is compared with
                                                    "tracker": {"profile": "seed",
                                                                "max_latency": 1.0e9, "stale_after": 1.0e9,
                                                                "input_timeout": 60.0}})
        self.env = graph_env(workdir / "ros_log")
        self.procs: dict[str, NodeProcess] = {}
        self.probe = Probe(name="replay_probe")
        p = self.probe
        self.joints = p.subscribe("/fivesix/joints", PoseArray)
        self.fused = p.subscribe("/fivesix/person/points", PointCloud2)
        self.status = p.subscribe("/fivesix/status", String, depth=500)
        self.diag = p.subscribe("/diagnostics", DiagnosticArray, depth=500)
        for c in CAMERAS:
            self.start(f"segmenter_{c}", "segmenter_node", ["-r", f"__node:=segmenter_{c}", "-p", f"camera:={c}"])
        self.start("fusion", "fusion_node", [])
        self.start("tracker", "tracker_node", [])
        topics = "[" + ",".join(gm.camera_topics(CAMERAS)) + "]"
        self.procs["player"] = NodeProcess.module(
            NODES + "player_node", ["-p", f"bag:={seq_dir / 'bag'}", "-p", f"rate:={rate!r}", "-p", f"topics:={topics}",
                                    "-p", f"start_offset:={start_offset!r}", "-p", "wait_for_subscribers:=2",
                                    "-p", "delay:=0.5"], workdir, "player", self.env)

    def start(self, name: str, module: str, extra: list[str]) -> None:
        self.procs[name] = NodeProcess.module(NODES + module, ["--params-file", str(self.params), *extra],
                                              self.workdir, name, self.env)

    def alive(self) -> None:
        for name, proc in self.procs.items():
            code = proc.poll()
            if code is not None and not (name == "player" and code == 0):
                pytest.fail(f"{name} exited with {code}:\n{proc.stderr[-3000:]}")

    def spin_until(self, cond, what: str, timeout: float = DEADLINE) -> None:
        self.probe.spin_until(cond, timeout, what, also=self.alive)

    def diag_round(self, what: str) -> dict[str, dict[str, str]]:
        """The next /diagnostics of every node; the latest values per status name."""
        seen = len(self.diag)
        self.spin_until(lambda: DIAG_NAMES <= {n for arr in self.diag[seen:] for n in statuses(arr)}, what, 15)
        out: dict[str, dict[str, str]] = {}
        for arr in self.diag:
            out.update(statuses(arr))
        return out

    def warm_up(self, first: dict) -> None:
        node = self.probe.node
        pubs = {t: node.create_publisher(CameraInfo if t.endswith("camera_info") else Image, t, sensor_qos(5))
                for t in first}
        self.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs.values())
                        and all(node.count_subscribers(f"/{c}/person/points") >= 1 for c in CAMERAS)
                        and node.count_subscribers("/fivesix/person/points") >= 2
                        and self.probe.subs["/fivesix/joints"].get_publisher_count() >= 1,
                        "the segmenters, fusion and tracker to be up")
        base = max(rec.stamp_ns for rec in first.values()) + WARM_SHIFT_NS
        deadline = time.monotonic() + DEADLINE
        k = 0
        while not any(msgs.header_ns(m) >= base for m in self.joints):
            assert time.monotonic() < deadline, "the warm-up frame never came out of the tracker"
            shift = WARM_SHIFT_NS + k * NS
            for kind in ("camera_info", "image_depth_rect", "image_color_rect"):  # as the bridge sends them
                for c in CAMERAS:
                    rec = first[f"/{c}/sd/{kind}"]
                    stamp, frame = rec.stamp_ns + shift, f"{c}_ir_optical_frame"
                    pubs[rec.topic].publish(
                        msgs.intrinsics_to_camera_info(rec.payload, stamp, frame) if kind == "camera_info" else
                        msgs.array_to_image(rec.payload, "16UC1" if kind == "image_depth_rect" else "bgr8", stamp,
                                            frame))
            k += 1
            t_next = time.monotonic() + 3.0
            self.probe.spin_until(lambda: time.monotonic() > t_next or any(
                msgs.header_ns(m) >= base for m in self.joints), 10, "warm-up", also=self.alive)
        self.warm_ups = k
        for p in pubs.values():
            node.destroy_publisher(p)

    def play(self) -> None:
        """Subscribe to the camera topics: the player's second subscriber, so it plays."""
        for t in gm.camera_topics(CAMERAS):
            cls = CameraInfo if t.endswith("camera_info") else Image
            self.probe.node.create_subscription(cls, t, lambda _raw: None, sensor_qos(5), raw=True)

    def close(self) -> dict[str, int]:
        codes = {}
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.proc.send_signal(2)
        for name, proc in self.procs.items():
            try:
                codes[name] = proc.wait()
            finally:
                proc.close()
        self.probe.close()
        return codes


def run_live(seq_dir: Path, workdir: Path, data, rate: float) -> dict:
    """One live run: warm-up, the bag at ``rate``, what the probe heard (the warm-up's left out)."""
    first, offset = first_frame_and_offset(seq_dir / "bag")
    first_stamp = min(rec.stamp_ns for rec in first.values())
    real = lambda st: st < first_stamp + WARM_SHIFT_NS // 2  # noqa: E731  (not the warm-up's)
    run = LiveRun(seq_dir, workdir, rate, offset)
    try:
        run.warm_up(first)
        baseline = run.diag_round("a /diagnostics round after the warm-up")
        n_warm = len(run.joints)
        run.play()
        run.spin_until(lambda: run.procs["player"].poll() is not None, "the player to play the bag",
                       timeout=DEADLINE + FRAMES / data.fps / rate)
        assert run.procs["player"].poll() == 0, run.procs["player"].stderr
        done_at = time.monotonic()

        def n_sets() -> int:
            return sum(1 for m in run.status if (d := json.loads(m.data)).get("event") == "set"
                       and real(int(d["stamp_ns"])))

        # every fused set tracked, a second's grace, then one more /diagnostics round from every node
        run.spin_until(lambda: len(run.joints) - n_warm >= n_sets() and time.monotonic() > done_at + 1.0,
                       "the last sets to be fused and tracked", timeout=20)
        final = run.diag_round("a /diagnostics round from every node after the bag")
    finally:
        codes = run.close()
    for name, proc in run.procs.items():
        assert codes[name] == 0, (name, proc.stderr[-3000:])
        assert "Traceback" not in proc.stderr, (name, proc.stderr[-3000:])
    status = [d for d in (json.loads(m.data) for m in run.status) if real(int(d.get("stamp_ns") or 0))]
    return {"rate": rate, "offset": offset, "warm_ups": run.warm_ups, "baseline": baseline, "diag": final,
            "dropped": drops_between(final, baseline), "status": status,
            "tracker_status": {int(s["stamp_ns"]): s for s in status
                               if s.get("node") == "tracker" and "event" not in s and not s.get("heartbeat")},
            "joints": {msgs.header_ns(m): msgs.pose_array_to_joints(m) for m in run.joints if real(msgs.header_ns(m))},
            "fused": {msgs.header_ns(m): msgs.cloud_to_xyz(m).reshape(-1, 3) for m in run.fused
                      if real(msgs.header_ns(m))},
            "stderr": {n: p.stderr for n, p in run.procs.items()}}


def drops_between(final: dict, baseline: dict) -> dict[str, int]:
    """Every node's drop counters after the bag minus after the warm-up, the non-zero ones."""
    def delta(name: str, keys) -> dict[str, int]:
        return {f"{name.split(':')[0]}.{k}": int(float(final[name].get(k, 0))) - int(float(baseline[name].get(k, 0)))
                for k in keys}

    drops: dict[str, int] = {}
    for c in CAMERAS:
        drops.update(delta(f"segmenter_{c}: {c}", SEG_DROPS))
    drops.update(delta("fusion", FUSION_DROPS))
    drops.update(delta("tracker", TRACKER_DROPS))
    return {k: v for k, v in drops.items() if v}


@pytest.fixture(scope="module")
def live(seq_dir: Path, offline: dict, tmp_path_factory) -> dict:
    """The live run; one with drops is not compared but repeated once at half the rate (the
    machine is shared: another job's burst can hold a node up for a frame period)."""
    data = offline["data"]
    rate = playback_rate(data)
    attempts = []
    while True:
        r = run_live(seq_dir, tmp_path_factory.mktemp("replay_graph"), data, rate)
        attempts.append({"rate": round(rate, 3), "dropped": r["dropped"]})
        if not r["dropped"] or len(attempts) == 2 or rate <= MIN_RATE:
            break
        rate = max(MIN_RATE, rate / 2)
    r["attempts"] = attempts
    return r


def test_no_stage_dropped_anything(live):
    """Counters after the bag minus those after the warm-up: all zero, and no camera went stale."""
    d = live["diag"]
    warnings = [ln for err in live["stderr"].values() for ln in err.splitlines() if "WARN" in ln or "error" in ln]
    timing = {n: {k: v[k] for k in ("segment_ms_mean", "segment_ms_max", "fuse_ms_mean", "fuse_ms_max",
                                    "processing_ms_max", "latency_ms_max") if k in v} for n, v in d.items()}
    assert live["dropped"] == {}, (f"stages dropped inputs: attempts {live['attempts']}; stage times {timing}; "
                                   "warnings:\n" + "\n".join(warnings[:20]))
    stale = [s for s in live["status"] if s.get("event") in ("camera_stale", "camera_back")]
    assert stale == []


def fused_sets(live: dict) -> dict[int, list[str]]:
    return {int(s["stamp_ns"]): s["cameras"] for s in live["status"]
            if s.get("node") == "fusion" and s.get("event") == "set"}


def test_same_fused_sets(offline, live):
    data = offline["data"]
    off = {int(s): sorted(c) for s, c in zip(data.set_stamps, data.cameras_in_set)}
    got = fused_sets(live)
    missing = sorted(set(off) - set(got))
    assert not missing, (f"offline sets the graph never fused: {[(s, off[s]) for s in missing]}; "
                         f"graph sets {sorted(got.items())}"
                         + ("; the offline path now fuses frame 0, which the player skips (start_offset "
                            f"{live['offset']:.3f} s): drop the offset" if missing[0] < min(got, default=0) else ""))
    extra = sorted(set(got) - set(off))
    assert not extra, f"sets only the graph fused: {[(s, got[s]) for s in extra]} (offline ends at {max(off)})"
    for s, cams in off.items():
        assert sorted(got[s]) == cams, (s, got[s], cams)
        a = np.asarray(data.clouds[list(data.set_stamps).index(s)], dtype=np.float32)
        b = live["fused"][s]
        assert a.shape == b.shape, (s, a.shape, b.shape)
        # fusion merges the cameras in arrival order: the same points, maybe in another order
        sa, sb = a[np.lexsort(a.T[::-1])], b[np.lexsort(b.T[::-1])]
        np.testing.assert_allclose(sb, sa, rtol=0, atol=1e-6, err_msg=f"fused cloud of set {s}")


def test_same_joints_set_by_set(offline, live):
    steps = offline["steps"]
    common = sorted(set(steps) & set(live["joints"]))
    assert len(common) == len(steps)
    diffs = []
    for s in common:
        want, got = steps[s].joints, live["joints"][s]
        if not np.array_equal(np.isnan(want), np.isnan(got)) or not np.allclose(
                np.nan_to_num(want), np.nan_to_num(got), rtol=0, atol=1e-9):
            diffs.append((s, np.nanmax(np.abs(want - got)) if np.isfinite(want - got).any() else "nan pattern"))
        present = [live["tracker_status"][s]["present"][n] for n in JOINT_NAMES]
        assert present == [bool(x) for x in steps[s].present], s
    assert not diffs, f"{len(diffs)} of {len(common)} sets tracked differently: {diffs[:5]}"


def test_same_accuracy_as_fivesix_eval(offline, live):
    from fivesix_tracking.evaluation import score

    data, ref = offline["data"], offline["score"]
    steps = offline["steps"]
    # the alignment helper is track_sequence's own: fed the offline outputs it gives its result
    again = gm.align_to_groundtruth(data, list(steps), [r.joints for r in steps.values()],
                                    [r.present for r in steps.values()])
    np.testing.assert_array_equal(again.est, offline["out"].est)
    np.testing.assert_array_equal(again.present, offline["out"].present)
    assert again.frames_without_output == offline["out"].frames_without_output

    st = live["tracker_status"]

    def live_output(stamps):
        return gm.align_to_groundtruth(data, stamps, [live["joints"][s] for s in stamps],
                                       [np.array([st[s]["present"][n] for n in JOINT_NAMES]) for s in stamps])

    keys = ("accuracy_10cm", "mean_error_mm", "miss_rate", "false_rate", "n_both", "frames")
    common = sorted(set(steps) & set(live["joints"]))
    same = score([data], [live_output(common)])
    assert {k: same[k] for k in keys} == {k: ref[k] for k in keys}
    tracked = sorted(s for s in live["joints"] if s in st)  # not the person-lost message after the bag
    full = score([data], [live_output(tracked)])
    extra = len(set(tracked) - set(common))
    n = ref["n_both"]
    # one extra set can change only its own ground-truth frame: at most 4 joint pairs
    tol_acc = 4 * extra / n
    assert abs(full["accuracy_10cm"] - ref["accuracy_10cm"]) <= tol_acc + 1e-12
    assert abs(full["n_both"] - n) <= 4 * extra
    print(json.dumps({"attempts": live["attempts"], "warm_ups": live["warm_ups"], "offline": {k: ref[k] for k in keys},
                      "graph": {k: full[k] for k in keys}, "graph_only_sets": extra,
                      "tracked_joints": [JOINT_NAMES[j] for j in TRACKED_JOINTS]}))
