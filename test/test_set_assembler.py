"""Cross-camera sets that tolerate a missing camera."""

import pytest
from hypothesis import given, settings, strategies as st

from fivesix_tracking.set_assembler import SetAssembler, SetAssemblerError

MS = 1_000_000
CAMS = ["k1", "k2", "k3", "k4"]


def feed(a, msgs):
    out = []
    for i, (cam, stamp) in enumerate(msgs):
        out += a.add(cam, stamp, i)
    return out + a.flush()


def test_complete_sets_come_out_at_once():
    a = SetAssembler(CAMS, slop_ns=100 * MS, timeout_ns=200 * MS)
    got = []
    for i, c in enumerate(CAMS):
        got += a.add(c, 1000 * MS + i * 7 * MS, c)
        assert (len(got) == 1) == (i == 3)
    assert set(got[0].members) == set(CAMS)
    assert got[0].stamp_ns == 1000 * MS + int(10.5 * MS)


def test_a_missing_camera_times_out_into_a_partial_set():
    a = SetAssembler(CAMS, slop_ns=100 * MS, timeout_ns=200 * MS)
    msgs = [(c, 0) for c in CAMS[:3]]  # k4 dropped its frame
    msgs += [(c, 200 * MS + 3 * MS) for c in CAMS]
    msgs += [(c, 400 * MS) for c in CAMS]
    sets = feed(a, msgs)
    assert [len(s.members) for s in sets] == [3, 4, 4]
    assert [s.anchor_ns for s in sets] == [0, 203 * MS, 400 * MS]


def test_unknown_camera_and_bad_config():
    with pytest.raises(SetAssemblerError):
        SetAssembler(["a", "a"], 1, 1)
    with pytest.raises(SetAssemblerError):
        SetAssembler(["a"], 0, 1)
    a = SetAssembler(CAMS, 100, 100)
    with pytest.raises(SetAssemblerError, match="unknown camera"):
        a.add("k9", 0, None)


def test_an_earlier_member_reorders_pending_sets():
    # found by hypothesis: k2 at 0 joins the set anchored at 1 ms and moves it first
    a = SetAssembler(CAMS, slop_ns=50 * MS, timeout_ns=100 * MS)
    sets = feed(a, [("k1", 1 * MS), ("k1", 1 * MS), ("k2", 1 * MS), ("k2", 0)])
    anchors = [s.anchor_ns for s in sets]
    assert anchors == sorted(anchors)


def test_late_message_is_dropped_not_reordered():
    a = SetAssembler(CAMS, slop_ns=100 * MS, timeout_ns=0)
    sets = feed(a, [(c, 1000 * MS) for c in CAMS] + [("k1", 900 * MS)])
    assert len(sets) == 1 and a.dropped_late == 1


def test_a_camera_later_than_its_sets_timeout_is_dropped_not_a_set_of_its_own():
    # CI: a segmenter slow on a bag's first frames; its cloud (70 ms after the others' stamps, its
    # clock and 30 Hz phase apart) came after the set had timed out and made a set 54 ms after it
    a = SetAssembler(CAMS, slop_ns=100 * MS, timeout_ns=50 * MS)
    msgs = [(c, t * MS) for c, t in zip(CAMS[:3], (0, 5, 10))]
    msgs += [(c, 200 * MS + t * MS) for c, t in zip(CAMS[:3], (0, 5, 10))]  # times the first out
    msgs += [("k4", 70 * MS), ("k4", 270 * MS)]
    sets = feed(a, msgs)
    assert [s.anchor_ns for s in sets] == [0, 200 * MS]
    assert [len(s.members) for s in sets] == [3, 4] and a.dropped_late == 1


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(CAMS), st.integers(0, 3000)), min_size=1, max_size=80))
def test_sets_are_ordered_disjoint_and_within_slop(msgs):
    a = SetAssembler(CAMS, slop_ns=50 * MS, timeout_ns=100 * MS)
    sets = feed(a, [(c, t * MS) for c, t in msgs])
    used = [m for s in sets for _, m in s.members.values()]
    assert len(used) == len(set(used))
    for s in sets:
        stamps = [st_ for st_, _ in s.members.values()]
        assert max(stamps) - min(stamps) <= 2 * a.slop_ns
    anchors = [s.anchor_ns for s in sets]
    assert anchors == sorted(anchors)


def test_set_stamp_is_exact_at_epoch_stamps():
    from fivesix_tracking.set_assembler import CameraSet
    t = 1_765_000_000_123_456_789  # ns since 1970: beyond a float's 53 bits
    s = CameraSet(t)
    for i, c in enumerate(("kinect2_1", "kinect2_2", "kinect2_3")):
        s.members[c] = (t, None)
    assert s.stamp_ns == t
    s.members["kinect2_4"] = (t + 3, None)
    assert s.stamp_ns == t + 1  # (3 / 4 rounded)
