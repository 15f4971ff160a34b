"""The offline pipeline (sync -> segment -> fuse -> track) and `fivesix eval` on short sequences."""

import json

import numpy as np
import pytest

from fivesix_tracking.cli import main
from fivesix_tracking.evaluation import FusedCache, detect_bag, detect_sequence, score, track_sequence
from fivesix_tracking.pipeline import COLOUR, DEPTH, INFO, events_from_frames
from fivesix_tracking.synth.dataset import sequence
from fivesix_tracking.synth.workcell import Workcell


@pytest.fixture(scope="module")
def data():
    return detect_sequence(sequence(2, 1, n_frames=12), singles=True)


def test_events_come_in_receive_order_with_info_before_depth():
    frames = list(Workcell(sequence(1, 1, n_frames=3)).frames())
    evs = list(events_from_frames(frames))
    assert [e.recv_ns for e in evs] == sorted(e.recv_ns for e in evs)
    for i, e in enumerate(evs):
        if e.stream == DEPTH:
            assert any(p.stream == INFO and p.camera == e.camera for p in evs[:i])
    assert {e.stream for e in evs} == {DEPTH, COLOUR, INFO}


def test_every_frame_gives_a_fused_set_in_the_workcell_frame(data):
    assert len(data.clouds) >= len(data.gt_t) - 1
    sizes = [len(c) for c in data.clouds]
    assert min(sizes) > 3000
    chest = data.gt_joints[0, 0]
    c = data.clouds[len(data.clouds) // 2]
    assert np.linalg.norm(np.median(c, axis=0)[:2] - chest[:2]) < 0.3  # the person, not the room
    assert all(len(s) >= 1 for s in data.cameras_in_set)
    assert set(data.singles) == {"kinect2_1", "kinect2_2", "kinect2_3", "kinect2_4"}
    # the last frame too: flush() empties the depth/colour synchronisers at the end of the input
    assert abs(int(data.set_stamps[-1]) - int(data.gt_stamp[-1])) < 0.5e9 / data.fps
    assert len(data.cameras_in_set[-1]) >= 3


def test_seed_tracker_follows_the_start_of_a_sequence(data):
    out = track_sequence(data, "seed")
    r = score([data], [out])
    assert r["frames"] > 0 and r["accuracy_10cm"] is not None
    assert r["accuracy_10cm"] > 0.5  # the first seconds of action 1 hold the start pose
    single = data.single_camera("kinect2_3")
    assert len(single.clouds) > 0 and all(len(c) < len(m) for c, m in zip(single.clouds, data.clouds))


def test_cache_round_trip(tmp_path, data):
    cache = FusedCache(tmp_path)
    seq = sequence(2, 1, n_frames=12)
    key = cache.key(seq, None, None, singles=True)
    assert cache.load(key) is None
    cache.save(key, data)
    back = cache.load(key)
    assert len(back.clouds) == len(data.clouds)
    np.testing.assert_array_equal(back.clouds[3], data.clouds[3])
    np.testing.assert_array_equal(back.singles["kinect2_2"][2], data.singles["kinect2_2"][2])
    assert back.body.start_t == data.body.start_t
    np.testing.assert_array_equal(back.set_capture_ns, data.set_capture_ns)


def test_sets_know_their_capture_time(data):
    # each set's capture time is its members' true depth times: the ground truth's clock, a
    # few ms from its frame's stamp; the stamps carry the hidden host latency on top (thesis)
    cap, gt = data.set_capture_ns, data.gt_stamp
    assert cap is not None and len(cap) == len(data.set_stamps)
    near = np.abs(cap[:, None] - gt[None, :]).min(axis=1)
    assert near.max() < 20e6
    assert (data.set_stamps - cap).mean() > 5e6


class _Replay:
    """A tracker that reports the true joints of the frame its cloud (one point: the index)
    was captured at."""

    def __init__(self, truth):
        from fivesix_tracking.tracker.result import TrackResult

        self.truth, self.cls = truth, TrackResult

    def step(self, cloud, stamp):
        j = self.truth[int(cloud[0, 0])]
        z = np.zeros(0)
        return self.cls(stamp, 0, j, np.ones(len(j), bool), z, (), None, z, z, z)


def test_outputs_pair_with_the_frame_they_were_captured_at():
    """At 30 Hz a host latency of 44 ms is more than a period: paired by stamp every output
    would be scored against a later frame (or none); paired by capture time, against its own."""
    from fivesix_tracking.evaluation import SequenceData
    from fivesix_tracking.joints import N_JOINTS

    T, period = 90, int(1e9 / 30)
    t = np.arange(T) / 30.0
    gt_stamp = 10 ** 18 + np.arange(T, dtype=np.int64) * period
    truth = np.zeros((T, N_JOINTS, 3))
    truth[:, :, 0] = t[:, None]  # everything moves 1 m/s along x
    d = SequenceData("s", {}, 30.0, int(gt_stamp[0]), gt_stamp + 44_000_000,
                     [np.array([[i, 0.0, 0.0]], np.float32) for i in range(T)], [("a",)] * T, t, gt_stamp,
                     truth, np.ones((T, N_JOINTS), bool), None, set_capture_ns=gt_stamp + 1_000)
    by_capture = score([d], [track_sequence(d, "default", tracker=_Replay(truth))], envelope=False)
    by_stamp = score([d], [track_sequence(d, "default", tracker=_Replay(truth), pair="stamp")], envelope=False)
    assert by_capture["mean_error_mm"] < 1e-6 and by_capture["miss_rate"] == 0
    assert by_stamp["mean_error_mm"] > 30.0


def test_eval_from_a_bag_matches_the_json_contract(tmp_path, capsys):
    out = tmp_path / "s1_a2"
    # clean: a test of the JSON contract and its frame count (8 frames, 3 scored); at thesis a
    # bursty drop may take one of them (2 == 3 seen), which test_realism covers
    assert main(["synth", "--subject", "1", "--action", "2", "--frames", "8", "--no-points", "--realism", "clean",
                 "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["eval", str(out), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    for key in ("frames", "accuracy_10cm", "mean_error_mm", "miss_rate", "false_rate", "per_joint",
                "ms_per_frame", "curve"):
        assert key in r
    assert r["frames"] == 3  # 8 frames at 5 Hz, scored from 1 s on
    d = detect_bag(out)
    # ApproximateTime emits a set only once a later message proves it optimal, so the last
    # frame of a bag stays in the synchroniser; a dropped colour image can cost another
    assert len(d.clouds) >= len(d.gt_t) - 2


def test_eval_rejects_bad_requests(tmp_path, capsys):
    assert main(["eval"]) == 2
    assert "--dataset" in capsys.readouterr().err
    assert main(["eval", "--dataset", "5six", "--particles", "0", "--frames", "2", "--subjects", "1",
                 "--actions", "1", "--cache", ""]) == 2
    assert "particles" in capsys.readouterr().err


def test_default_profile_runs_without_the_body_config_from_the_first_frame(data):
    seed, default = track_sequence(data, "seed"), track_sequence(data, "default")
    assert default.scored.all()  # from the sequence's first frame: no manual start
    assert seed.scored.sum() <= default.scored.sum()
    r = score([data], [default])
    assert r["frames"] > 0 and 0.0 <= r["accuracy_10cm"] <= 1.0 and r["false_rate"] == 0.0
    assert all(res.predicted is not None for res in default.results[1:])  # it predicts: the envelopes use it


def test_variants_render_once_and_equal_separate_runs():
    """detect_sequence_variants: each camera set's fused clouds as detect_sequence gives them."""
    from fivesix_tracking.evaluation import detect_sequence_variants

    seq = sequence(2, 3)
    seq.n_frames = 4
    three = ["kinect2_1", "kinect2_2", "kinect2_4"]
    both = detect_sequence_variants(seq, [None, three])
    for got, cams in zip(both, (None, three)):
        want = detect_sequence(seq, cameras=cams)
        assert np.array_equal(got.set_stamps, want.set_stamps)
        assert got.cameras_in_set == want.cameras_in_set
        assert all(np.array_equal(a, b) for a, b in zip(got.clouds, want.clouds))
    assert all("kinect2_3" not in c for c in both[1].cameras_in_set)


def test_set_slop_covers_the_stamps_spread_within_a_period():
    from fivesix_tracking.pipeline import DetectionPipeline, STAMP_SPREAD_S, set_slop_ns

    assert set_slop_ns(5.0) == 100_000_000  # half a period, as before
    assert set_slop_ns(30.0) == 33_333_333  # half a period (16.7 ms) is less than the spread
    assert 0.5e9 / 15.0 < set_slop_ns(15.0) == int(STAMP_SPREAD_S * 1e9) <= 1e9 / 15.0
    from fivesix_tracking.evaluation import _camera_configs_for

    pipe = DetectionPipeline(_camera_configs_for(Workcell(sequence(1, 1, n_frames=2))), fps=30.0)
    assert pipe.assembler.slop_ns == set_slop_ns(30.0)
