"""Tests for fivesix_tracking.sync: the ApproximateTime policy and the thesis heuristic.

The ApproximateTime cases are ports of the published message_filters policy tests
(test/test_approximate_time_policy.cpp in ros2/message_filters): same inputs, same expected
outputs, times in whole seconds expressed as integer nanoseconds.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fivesix_tracking.sync import (
    ApproximateTimeSynchronizer,
    SyncError,
    thesis_pair,
    thesis_sync_cameras,
)

S = 10**9  # one second in ns


def run(inputs, queue_size, n_topics=2, **kwargs):
    """Feed (time_s, topic) pairs; messages are their own stamps. Return emitted stamp tuples."""
    sync = ApproximateTimeSynchronizer(n_topics, queue_size, **kwargs)
    out = []
    for t, topic in inputs:
        stamp = int(round(t * S))
        out.extend(sync.add(topic, stamp, stamp))
    return [tuple(m / S for m in s) for s in out]


# ---------------------------------------------------------------- ported policy tests


def test_exact_match():
    # A: a..b..c   B: A..B..C
    inputs = [(0, 0), (0, 1), (3, 0), (3, 1), (6, 0), (6, 1)]
    assert run(inputs, 10) == [(0, 0), (3, 3), (6, 6)]


def test_perfect_match():
    # A: a..b..c.   B: .A..B..C   -> (a,A), (b,B); (c,C) waits for more data
    inputs = [(0, 0), (1, 1), (3, 0), (4, 1), (6, 0), (7, 1)]
    assert run(inputs, 10) == [(0, 1), (3, 4)]


def test_imperfect_match():
    # A: a.xb..c.   B: .A...B.C   -> (a,A), (c,B)
    inputs = [(0, 0), (1, 1), (2, 0), (3, 0), (5, 1), (6, 0), (7, 1)]
    assert run(inputs, 10) == [(0, 1), (6, 5)]


def test_acceleration():
    # A: a...........b....c.   B: .......A.......B..C   -> (b,A), (c,C)
    inputs = [(0, 0), (7, 1), (12, 0), (15, 1), (17, 0), (18, 1)]
    assert run(inputs, 10) == [(12, 7), (17, 18)]


DROPPED_INPUT = [
    (0, 0), (1, 1), (3, 1), (4, 0), (7, 1), (8, 0), (10, 0), (11, 1), (13, 0), (14, 1),
]


def test_dropped_messages_queue_1():
    # Queue size 1 is too small: (a,A) and (c,C) are lost.
    assert run(DROPPED_INPUT, 1) == [(4, 3), (10, 11)]


def test_dropped_messages_queue_2():
    # Queue size 2 is just enough.
    assert run(DROPPED_INPUT, 2) == [(0, 1), (4, 3), (8, 7), (10, 11)]


def test_long_queue():
    # A: abcdefghiklmnp.  B: ...j......o....  queue 5 -> only (l,o)
    inputs = [(t, 0) for t in range(9)] + [(3, 1)]
    inputs += [(t, 0) for t in range(9, 13)] + [(10, 1), (13, 0)]
    assert run(inputs, 5) == [(10, 10)]


def test_double_publish():
    # A: a..b   B: .A.B   -> one add emits (a,A) then (b,B)
    sync = ApproximateTimeSynchronizer(2, 10)
    assert sync.add(0, 0, "a") == []
    assert sync.add(1, 1 * S, "A") == []
    assert sync.add(1, 3 * S, "B") == []
    assert sync.add(0, 3 * S, "b") == [("a", "A"), ("b", "B")]


def test_four_topics():
    inputs = [
        (0, 0), (1, 1), (2, 2), (3, 3), (5, 0), (5, 3), (6, 1), (6, 2),
        (8, 0), (9, 1), (10, 2), (11, 3), (10, 0), (13, 0), (14, 1),
    ]
    assert run(inputs, 10, n_topics=4) == [(0, 1, 2, 3), (5, 6, 6, 5), (10, 9, 10, 11)]


def test_early_publish():
    # The set is provably optimal as soon as e arrives: nothing later can be smaller.
    inputs = [(0, 0), (1, 1), (2, 2), (3, 3)]
    sync = ApproximateTimeSynchronizer(4, 10)
    for t, topic in inputs:
        assert sync.add(topic, t * S, t) == []
    assert sync.add(0, 7 * S, 7) == [(0, 1, 2, 3)]


RATE_INPUT = [(0, 0), (1, 1), (3, 0), (4, 1), (6, 0), (7, 1)]


def test_rate_bound_1_5():
    bounds = [int(1.5 * S), 0]
    assert run(RATE_INPUT, 10, inter_message_lower_bounds_ns=bounds) == [(0, 1), (3, 4)]


def test_rate_bound_2():
    # With a bound of 2 s on A, (c,C) can be proved optimal without waiting for more data.
    bounds = [2 * S, 0]
    assert run(RATE_INPUT, 10, inter_message_lower_bounds_ns=bounds) == [(0, 1), (3, 4), (6, 7)]


# ---------------------------------------------------------------- our own behaviour


def test_max_interval_rejects_wide_sets():
    sync = ApproximateTimeSynchronizer(2, 10, max_interval_ns=S // 2)
    out = []
    for topic, t in [(0, 0.0), (1, 5.0), (0, 10.0), (1, 10.2), (0, 20.0), (1, 20.1)]:
        out += sync.add(topic, int(t * S), t)
    # (0, 5) is 5 s wide and never emitted; (10, 10.2) is.
    assert out == [(10.0, 10.2)]


def test_callback_receives_emitted_sets():
    got = []
    sync = ApproximateTimeSynchronizer(2, 10, callback=got.append)
    returned = []
    for t, topic in [(0, 0), (0, 1), (3, 0), (3, 1)]:
        returned += sync.add(topic, t * S, (topic, t))
    assert got == returned == [((0, 0), (1, 0)), ((0, 3), (1, 3))]


def test_nine_topics():
    sync = ApproximateTimeSynchronizer(9, 4)
    out = []
    for k in range(3):
        for topic in range(9):
            out += sync.add(topic, k * S + topic * 1000, (topic, k))
    assert out == [tuple((topic, k) for topic in range(9)) for k in range(2)]


@pytest.mark.parametrize("topic", [-1, 2, 7, 1.0, "0", True, None])
def test_bad_topic_raises(topic):
    sync = ApproximateTimeSynchronizer(2, 10)
    with pytest.raises(SyncError, match="topic"):
        sync.add(topic, 0, "m")


def test_non_integer_stamp_raises():
    sync = ApproximateTimeSynchronizer(2, 10)
    with pytest.raises(SyncError, match="stamp_ns"):
        sync.add(0, 1.5, "m")


def test_numpy_integers_accepted():
    sync = ApproximateTimeSynchronizer(2, 10)
    sync.add(np.int64(0), np.int64(0), "a")
    assert sync.add(np.int32(1), np.int64(0), "A") == [("a", "A")]


def test_backwards_stamp_is_logged_and_ignored(caplog):
    sync = ApproximateTimeSynchronizer(2, 10)
    with caplog.at_level(logging.WARNING, logger="fivesix_tracking.sync"):
        assert sync.add(0, 5 * S, "a5") == []
        assert sync.add(0, 4 * S, "a4") == []  # backwards: ignored
        assert sync.add(0, 3 * S, "a3") == []  # again: ignored, logged at debug only
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "out-of-order" in warnings[0].getMessage()
    assert sync.ignored_out_of_order == (2, 0)
    # The ignored messages never show up in a set.
    assert sync.add(1, 5 * S, "A5") == [("a5", "A5")]


def test_equal_stamps_on_one_topic_accepted():
    sync = ApproximateTimeSynchronizer(2, 10)
    out = []
    for topic, t, m in [(0, 1, "a"), (0, 1, "b"), (1, 1, "A"), (1, 1, "B"), (0, 9, "c")]:
        out += sync.add(topic, t * S, m)
    assert out == [("a", "A"), ("b", "B")]
    assert sync.ignored_out_of_order == (0, 0)


def test_violated_lower_bound_warns_once(caplog):
    sync = ApproximateTimeSynchronizer(2, 10, inter_message_lower_bounds_ns=[S, 0])
    with caplog.at_level(logging.WARNING, logger="fivesix_tracking.sync"):
        for t in (0, 0.1, 0.2, 0.3):
            sync.add(0, int(t * S), t)
    msgs = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(msgs) == 1 and "lower bound" in msgs[0]


def test_reset_forgets_state():
    sync = ApproximateTimeSynchronizer(2, 10)
    sync.add(0, 10 * S, "late")
    sync.reset()
    sync.add(0, 0, "a")  # would be out of order without the reset
    assert sync.add(1, 0, "A") == [("a", "A")]


@pytest.mark.parametrize(
    "args, kwargs, match",
    [
        ((1, 10), {}, "n_topics"),
        ((10, 10), {}, "n_topics"),
        ((2, 0), {}, "queue_size"),
        ((2, 10), {"max_interval_ns": -1}, "max_interval_ns"),
        ((2, 10), {"age_penalty": -0.1}, "age_penalty"),
        ((2, 10), {"age_penalty": float("nan")}, "age_penalty"),
        ((2, 10), {"inter_message_lower_bounds_ns": [0]}, "one per topic"),
        ((2, 10), {"inter_message_lower_bounds_ns": [0, -1]}, "inter_message"),
        ((2, 10), {"callback": 3}, "callback"),
    ],
)
def test_bad_configuration_raises(args, kwargs, match):
    with pytest.raises(SyncError, match=match):
        ApproximateTimeSynchronizer(*args, **kwargs)


def test_sync_error_is_value_error():
    assert issubclass(SyncError, ValueError)


# ---------------------------------------------------------------- properties


@st.composite
def streams(draw, max_topics=4, max_len=10, max_gap=8):
    """Per-topic strictly increasing stamps (ns), and an arrival order keeping per-topic order."""
    n = draw(st.integers(2, max_topics))
    per_topic = []
    for _ in range(n):
        gaps = draw(st.lists(st.integers(1, max_gap), max_size=max_len))
        start = draw(st.integers(0, max_gap))
        per_topic.append(list(np.cumsum([start] + gaps)[1:] * 1_000_000) if gaps else [])
    labels = [t for t, s in enumerate(per_topic) for _ in s]
    order = draw(st.permutations(labels))
    return n, per_topic, order


def feed(sync, per_topic, order):
    """Feed messages (topic, index, stamp) in the given topic-label order; return the sets."""
    nxt = [0] * len(per_topic)
    out = []
    for t in order:
        k = nxt[t]
        nxt[t] += 1
        stamp = int(per_topic[t][k])
        out.extend(sync.add(t, stamp, (t, k, stamp)))
    return out


def time_order(per_topic):
    """The arrival order of a perfect network: by stamp, topic index breaking ties."""
    msgs = sorted((s, t) for t, stamps in enumerate(per_topic) for s in stamps)
    return [t for _, t in msgs]


def flush(sync, n_topics, base_ns):
    """Two rounds of far-future messages on every topic, so every pending set gets decided."""
    out = []
    for r in range(2):
        for t in range(n_topics):
            out.extend(sync.add(t, base_ns + r * S, ("flush", t, r)))
    return out


def is_prefix(a, b):
    return a == b[: len(a)]


@settings(max_examples=150, deadline=None)
@given(
    streams(),
    st.sampled_from([0.0, 0.1, 0.5]),
    st.one_of(st.none(), st.integers(0, 10).map(lambda k: k * 1_000_000)),
    st.booleans(),
)
def test_output_independent_of_arrival_order(data, age_penalty, max_interval, use_bounds):
    n, per_topic, order = data
    queue = max(len(s) for s in per_topic) + 3  # nothing is ever evicted, flush included
    bounds = None
    if use_bounds:
        # True lower bounds: the smallest gap actually present on each topic.
        bounds = [int(np.min(np.diff(s))) if len(s) > 1 else 0 for s in per_topic]

    def make():
        return ApproximateTimeSynchronizer(
            n, queue, age_penalty=age_penalty, max_interval_ns=max_interval,
            inter_message_lower_bounds_ns=bounds,
        )

    ref_sync, shuf_sync = make(), make()
    reference = feed(ref_sync, per_topic, time_order(per_topic))
    shuffled = feed(shuf_sync, per_topic, order)
    # Before the end of the data the two may differ in how many sets are out yet (as in C++,
    # process() only runs when a message lands in an empty deque), never in what they are.
    assert is_prefix(reference, shuffled) or is_prefix(shuffled, reference)
    # Once later data decides every pending set, the outputs are the same.
    base = 10**3 * S
    reference += flush(ref_sync, n, base)
    shuffled += flush(shuf_sync, n, base)

    def data_sets(sets):
        return [s for s in sets if all(m[0] != "flush" for m in s)]

    assert data_sets(shuffled) == data_sets(reference)


def test_publication_can_wait_for_a_later_message():
    # Found by the property above: same stamps, two arrival orders. In time order the last
    # message (topic 1 at 8 ms) lands in a non-empty deque, so the policy does not re-run and
    # the set (6, 6, 6, 7) only comes out with the next message into an empty deque. This is
    # the C++ behaviour too (add() calls process() only on an empty-to-non-empty transition).
    ms = 1_000_000
    per_topic = [[6 * ms], [5 * ms, 6 * ms, 8 * ms], [k * ms for k in range(1, 7)], [7 * ms]]
    expected = ((0, 0, 6 * ms), (1, 1, 6 * ms), (2, 5, 6 * ms), (3, 0, 7 * ms))
    early = ApproximateTimeSynchronizer(4, 10, age_penalty=0.0)
    assert feed(early, per_topic, [0, 1, 1, 1, 2, 2, 2, 2, 2, 2, 3]) == [expected]
    late = ApproximateTimeSynchronizer(4, 10, age_penalty=0.0)
    assert feed(late, per_topic, time_order(per_topic)) == []
    assert late.add(0, 9 * ms, "next") == [expected]  # topic 0 was the empty deque


@settings(max_examples=100, deadline=None)
@given(streams(), st.sampled_from([0.0, 0.1, 0.5]))
def test_lower_bounds_only_publish_earlier(data, age_penalty):
    # The wiki: a correct inter-message lower bound does not change the output, it only lets
    # sets out sooner. So without bounds we get a prefix of what we get with them.
    n, per_topic, order = data
    queue = max(len(s) for s in per_topic) + 1
    bounds = [int(np.min(np.diff(s))) if len(s) > 1 else 0 for s in per_topic]
    plain = feed(ApproximateTimeSynchronizer(n, queue, age_penalty=age_penalty), per_topic, order)
    bounded = feed(
        ApproximateTimeSynchronizer(
            n, queue, age_penalty=age_penalty, inter_message_lower_bounds_ns=bounds
        ),
        per_topic,
        order,
    )
    assert bounded[: len(plain)] == plain


@settings(max_examples=200, deadline=None)
@given(
    streams(max_topics=5, max_len=15),
    st.integers(1, 4),
    st.sampled_from([0.0, 0.1, 1.0]),
    st.one_of(st.none(), st.integers(0, 12).map(lambda k: k * 1_000_000)),
)
def test_sets_are_valid_under_drops(data, queue, age_penalty, max_interval):
    n, per_topic, order = data
    sync = ApproximateTimeSynchronizer(
        n, queue, age_penalty=age_penalty, max_interval_ns=max_interval
    )
    sets = feed(sync, per_topic, order)
    used = set()
    previous = None
    for s in sets:
        assert len(s) == n
        assert [m[0] for m in s] == list(range(n))  # one message per topic, in topic order
        for m in s:
            assert m not in used  # every message used at most once
            used.add(m)
        stamps = [m[2] for m in s]
        if max_interval is not None:
            assert max(stamps) - min(stamps) <= max_interval
        if previous is not None:
            # Sets never cross: each topic strictly later than in the previous set.
            assert all(a < b for a, b in zip(previous, stamps))
        previous = stamps


# ---------------------------------------------------------------- thesis heuristic


def pairs(a, b, threshold=0.3):
    ia, ib = thesis_pair(a, b, threshold)
    return [(a[i], b[j]) for i, j in zip(ia, ib)]


def test_thesis_figure_3_2_first_example():
    a = [1, 2, 3, 4, 5]
    b = [1.1, 3.2, 4.8]
    ia, ib = thesis_pair(a, b, 0.3)
    assert ia.tolist() == [0, 2, 4] and ib.tolist() == [0, 1, 2]
    assert pairs(a, b) == [(1, 1.1), (3, 3.2), (5, 4.8)]


def test_thesis_figure_3_2_second_example():
    # |5 - 4.6| = 0.4 and |4 - 4.6| = 0.6 are both above 0.3: 4, 5 and 4.6 are dropped.
    assert pairs([1, 2, 3, 4, 5], [1.1, 3.2, 4.6]) == [(1, 1.1), (3, 3.2)]


def test_thesis_pair_is_symmetric_on_the_figure():
    ib, ia = thesis_pair([1.1, 3.2, 4.8], [1, 2, 3, 4, 5], 0.3)
    assert ia.tolist() == [0, 2, 4] and ib.tolist() == [0, 1, 2]


def test_thesis_pair_prefers_the_nearest_partner():
    assert pairs([1.0, 1.2], [1.15]) == [(1.2, 1.15)]
    assert pairs([1.15], [1.0, 1.2]) == [(1.15, 1.2)]


def test_thesis_pair_threshold_is_exclusive():
    assert pairs([0.0], [0.5], threshold=0.5) == []
    assert pairs([0.0], [0.25], threshold=0.5) == [(0.0, 0.25)]


def test_thesis_pair_identity_and_empty():
    a = [0.0, 0.2, 0.4]
    ia, ib = thesis_pair(a, a, 0.3)
    assert ia.tolist() == ib.tolist() == [0, 1, 2]
    ia, ib = thesis_pair([], a, 0.3)
    assert ia.size == ib.size == 0 and ia.dtype == np.int64


@pytest.mark.parametrize(
    "a, b, threshold, match",
    [
        ([2, 1], [1], 0.3, "not sorted"),
        ([1], [1, float("nan")], 0.3, "non-finite"),
        ([[1, 2]], [1], 0.3, "1-D"),
        ([1], [1], 0.0, "threshold"),
        ([1], [1], -1.0, "threshold"),
    ],
)
def test_thesis_pair_bad_input_raises(a, b, threshold, match):
    with pytest.raises(SyncError, match=match):
        thesis_pair(a, b, threshold)


sorted_stamps = st.lists(
    st.floats(0, 20, allow_nan=False, allow_infinity=False), max_size=30
).map(sorted)


@settings(max_examples=200, deadline=None)
@given(sorted_stamps, sorted_stamps, st.sampled_from([0.05, 0.3, 1.0]))
def test_thesis_pair_properties(a, b, threshold):
    ia, ib = thesis_pair(a, b, threshold)
    assert ia.shape == ib.shape
    assert np.all(np.diff(ia) > 0) and np.all(np.diff(ib) > 0)  # used once, never crossing
    for i, j in zip(ia, ib):
        assert abs(a[i] - b[j]) < threshold
    jb, ja = thesis_pair(b, a, threshold)
    assert ja.tolist() == ia.tolist() and jb.tolist() == ib.tolist()


def test_thesis_sync_cameras_with_drops():
    cameras = [
        {  # camera 0: points lost the frame at 0.4 s, colour is 50 ms late
            "depth": [0.00, 0.20, 0.40, 0.60, 0.80],
            "points": [0.01, 0.21, 0.61, 0.81],
            "colour": [0.05, 0.25, 0.45, 0.65, 0.85],
        },
        {  # camera 1: 30 ms clock offset, colour lost the frame at 0.2 s
            "colour": [0.07, 0.47, 0.67, 0.87],
            "depth": [0.03, 0.23, 0.43, 0.63, 0.83],
            "points": [0.03, 0.23, 0.43, 0.63, 0.83],
        },
    ]
    out = thesis_sync_cameras(cameras, threshold=0.3)
    # Within camera 0: depth 0.4 dropped (0.6 is nearer points 0.61), then colour 0.45.
    # Within camera 1: depth/points 0.23 dropped (0.43 is nearer colour 0.47).
    # Across: camera 0's fused 0.2275 and camera 1's 0.45 have no partner.
    assert out == [
        [{"depth": 0, "points": 0, "colour": 0}, {"depth": 0, "points": 0, "colour": 0}],
        [{"depth": 3, "points": 2, "colour": 3}, {"depth": 3, "points": 3, "colour": 2}],
        [{"depth": 4, "points": 3, "colour": 4}, {"depth": 4, "points": 4, "colour": 3}],
    ]


def test_thesis_sync_cameras_perfect_four_cameras_and_optional_points():
    t = [0.0, 0.2, 0.4, 0.6]
    cams = [{"depth": t, "points": t, "colour": t} for _ in range(3)] + [{"colour": t, "depth": t}]
    out = thesis_sync_cameras(cams)
    assert len(out) == 4
    for k, s in enumerate(out):
        assert len(s) == 4
        assert s[:3] == [{"depth": k, "points": k, "colour": k}] * 3
        assert s[3] == {"depth": k, "colour": k}


def test_thesis_sync_cameras_bad_input_raises():
    with pytest.raises(SyncError, match="at least one camera"):
        thesis_sync_cameras([])
    with pytest.raises(SyncError, match="no streams"):
        thesis_sync_cameras([{}])
    with pytest.raises(SyncError, match="camera 0 stream 'depth'"):
        thesis_sync_cameras([{"depth": [1.0, 0.0]}])
    with pytest.raises(SyncError, match="threshold"):
        thesis_sync_cameras([{"depth": [0.0]}], threshold=0)
