"""Message synchronisation: the ROS ApproximateTime policy and the thesis's batch heuristic.

Two independent tools live here:

* :class:`ApproximateTimeSynchronizer`, an online, pure-Python re-implementation of the
  adaptive ``ApproximateTime`` policy of ROS ``message_filters``
  (``message_filters/sync_policies/approximate_time.h``; algorithm described on the ROS wiki
  page ``message_filters/ApproximateTime``). The live nodes use it so that their behaviour is
  the same as a C++ ``message_filters::Synchronizer`` would give, but it can be driven from a
  bag reader or a test without rclpy.
* :func:`thesis_pair` and :func:`thesis_sync_cameras`, the offline heuristic of the thesis
  (section 3.1, Figure 3.2), used by the ``seed`` profile and for side-by-side comparison.

This module never imports rclpy.
"""

from __future__ import annotations

import logging
import math
import numbers
from collections import deque
from collections.abc import Callable, Mapping, Sequence

import numpy as np

__all__ = [
    "SyncError",
    "ApproximateTimeSynchronizer",
    "thesis_pair",
    "thesis_sync_cameras",
    "DEFAULT_STREAM_ORDER",
]

logger = logging.getLogger(__name__)


class SyncError(ValueError):
    """A synchroniser was configured or called with invalid arguments."""


# message_filters supports 2..9 inputs (its Signal9); keep the same limits.
_MIN_TOPICS = 2
_MAX_TOPICS = 9
_NO_PIVOT = -1


def _as_int(value: object, what: str) -> int:
    """Return ``value`` as a Python int, rejecting bools and non-integers."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise SyncError(f"{what} must be an integer, got {value!r}")
    return int(value)


class ApproximateTimeSynchronizer:
    """Online approximate-time synchroniser, the ``message_filters`` ApproximateTime policy.

    Messages of ``n_topics`` topics are fed one at a time with :meth:`add`; whenever the policy
    can prove a set (one message per topic) is the best one available it is emitted. The
    properties are those of the C++ policy: a message is used at most once, sets never cross,
    sets are contiguous and of minimal size among the sets contiguous to the previous one, and
    (queues permitting) the output depends only on the stamps, not on the arrival order across
    topics. Messages must arrive in stamp order within a topic.

    The state machine follows the C++ code step by step (per-topic deques of waiting messages,
    per-topic "past" vectors of messages already examined for the current candidate, the pivot,
    age penalty, has-dropped flags, and the virtual search using the inter-message lower
    bounds), so that the same input gives the same output as a C++ ``Synchronizer``.

    As in C++, the policy only re-examines its queues when a message lands in an empty
    per-topic deque, so depending on arrival order a set that is already decided may come out
    one message later; what is emitted, and in which order, does not change.

    Not thread-safe: callers feeding it from several threads must serialise :meth:`add`.
    """

    def __init__(
        self,
        n_topics: int,
        queue_size: int,
        *,
        max_interval_ns: int | None = None,
        age_penalty: float = 0.1,
        inter_message_lower_bounds_ns: Sequence[int] | None = None,
        callback: Callable[[tuple], None] | None = None,
    ) -> None:
        """Create a synchroniser.

        Args:
            n_topics: number of input topics, 2 to 9.
            queue_size: per-topic bound on the messages held (waiting plus examined), at least
                1 (2 or more is recommended, as in message_filters).
            max_interval_ns: largest allowed spread (latest minus earliest stamp) of an emitted
                set, in nanoseconds; ``None`` for no bound (the C++ default of ~68 years).
            age_penalty: later candidate sets are penalised by the factor ``1 + age_penalty``
                when compared; must be >= 0. Default 0.1, as in the C++ code.
            inter_message_lower_bounds_ns: per topic, a known lower bound on the gap between
                consecutive stamps (ns, >= 0). It does not change which sets are emitted, only
                lets them be emitted earlier. ``None`` means 0 for every topic.
            callback: called with each emitted set (a tuple of ``n_topics`` messages, in topic
                order), after the internal state has been updated.

        Raises:
            SyncError: if any argument is out of range or of the wrong type.
        """
        n_topics = _as_int(n_topics, "n_topics")
        if not _MIN_TOPICS <= n_topics <= _MAX_TOPICS:
            raise SyncError(f"n_topics must be in [{_MIN_TOPICS}, {_MAX_TOPICS}], got {n_topics}")
        queue_size = _as_int(queue_size, "queue_size")
        if queue_size < 1:
            raise SyncError(f"queue_size must be >= 1, got {queue_size}")
        if max_interval_ns is not None:
            max_interval_ns = _as_int(max_interval_ns, "max_interval_ns")
            if max_interval_ns < 0:
                raise SyncError(f"max_interval_ns must be >= 0, got {max_interval_ns}")
        age_penalty = float(age_penalty)
        if not (math.isfinite(age_penalty) and age_penalty >= 0.0):
            raise SyncError(f"age_penalty must be finite and >= 0, got {age_penalty!r}")
        if inter_message_lower_bounds_ns is None:
            bounds = [0] * n_topics
        else:
            bounds = [
                _as_int(b, f"inter_message_lower_bounds_ns[{i}]")
                for i, b in enumerate(inter_message_lower_bounds_ns)
            ]
            if len(bounds) != n_topics:
                raise SyncError(
                    f"inter_message_lower_bounds_ns has {len(bounds)} entries, "
                    f"expected one per topic ({n_topics})"
                )
            for i, b in enumerate(bounds):
                if b < 0:
                    raise SyncError(f"inter_message_lower_bounds_ns[{i}] must be >= 0, got {b}")
        if callback is not None and not callable(callback):
            raise SyncError(f"callback must be callable, got {callback!r}")

        self._n = n_topics
        self._queue_size = queue_size
        self._max_interval = max_interval_ns
        self._age_penalty = age_penalty
        # C++ scales an rclcpp::Duration by the double (1 + age_penalty) and truncates toward
        # zero; an exact rational product keeps that rule without float rounding on 64-bit ns.
        self._scale_num, self._scale_den = (1.0 + age_penalty).as_integer_ratio()
        self._bounds = bounds
        self._callback = callback
        self.reset()

    # ------------------------------------------------------------------ public API

    @property
    def n_topics(self) -> int:
        """Number of input topics."""
        return self._n

    @property
    def queue_size(self) -> int:
        """Per-topic queue bound."""
        return self._queue_size

    @property
    def ignored_out_of_order(self) -> tuple[int, ...]:
        """Per topic, how many messages were ignored because their stamp went backwards."""
        return tuple(self._n_out_of_order)

    def reset(self) -> None:
        """Forget every queued message, the candidate and the per-topic last stamps.

        Use it when the input restarts (e.g. a looping bag player jumps back in time).
        """
        n = self._n
        # Each entry is (stamp_ns, msg).
        self._deques: list[deque[tuple[int, object]]] = [deque() for _ in range(n)]
        self._past: list[list[tuple[int, object]]] = [[] for _ in range(n)]
        self._num_non_empty = 0
        self._candidate: list[tuple[int, object]] | None = None
        self._candidate_start = 0
        self._candidate_end = 0
        self._pivot = _NO_PIVOT
        self._pivot_time = 0
        self._has_dropped = [False] * n
        self._warned_bound = [False] * n
        self._last_stamp: list[int | None] = [None] * n
        self._n_out_of_order = [0] * n
        self._emitted: list[tuple] = []

    def add(self, topic: int, stamp_ns: int, msg: object) -> list[tuple]:
        """Feed one message.

        A message whose stamp is earlier than the previous accepted one on the same topic is
        logged and ignored (the policy assumes in-order input per topic). Equal stamps are
        accepted, as in message_filters.

        Args:
            topic: topic index, ``0 <= topic < n_topics``.
            stamp_ns: the message's header stamp, integer nanoseconds.
            msg: the message (any object; it is returned as is in emitted sets).

        Returns:
            The sets emitted by this call, oldest first; each a tuple of ``n_topics`` messages
            in topic order. Usually empty or one set; several when one message unblocks more.

        Raises:
            SyncError: if ``topic`` is not an integer in range, or ``stamp_ns`` is not an
                integer.
        """
        if isinstance(topic, bool) or not isinstance(topic, numbers.Integral):
            raise SyncError(f"topic index must be an integer, got {topic!r}")
        topic = int(topic)
        if not 0 <= topic < self._n:
            raise SyncError(f"topic index {topic} out of range [0, {self._n - 1}]")
        stamp = _as_int(stamp_ns, "stamp_ns")

        last = self._last_stamp[topic]
        if last is not None and stamp < last:
            self._n_out_of_order[topic] += 1
            # Warn once per topic, like RCUTILS_LOG_WARN_ONCE; later ones at debug level.
            log = logger.warning if self._n_out_of_order[topic] == 1 else logger.debug
            log(
                "topic %d: message stamped %d ns arrived after one stamped %d ns; "
                "out-of-order message ignored",
                topic,
                stamp,
                last,
            )
            return []
        self._last_stamp[topic] = stamp

        self._add(topic, (stamp, msg))

        emitted, self._emitted = self._emitted, []
        if self._callback is not None:
            for s in emitted:
                self._callback(s)
        return emitted

    # ------------------------------------------------------------------ C++ policy

    def _scaled(self, d: int) -> int:
        """``d * (1 + age_penalty)`` truncated toward zero, as rclcpp::Duration * double."""
        if d >= 0:
            return d * self._scale_num // self._scale_den
        return -((-d) * self._scale_num // self._scale_den)

    def _add(self, i: int, evt: tuple[int, object]) -> None:
        q = self._deques[i]
        q.append(evt)
        if len(q) == 1:
            # The deque was empty: one more topic has a message.
            self._num_non_empty += 1
            if self._num_non_empty == self._n:
                self._process()
        else:
            self._check_inter_message_bound(i)
        # Note: during _process() queue i may briefly hold queue_size + 1 messages.
        past = self._past[i]
        if len(q) + len(past) > self._queue_size:
            # Cancel the ongoing candidate search and drop the oldest message of this topic.
            self._num_non_empty = 0
            for j in range(self._n):
                self._recover(j)
            q.popleft()
            self._has_dropped[i] = True
            if self._pivot != _NO_PIVOT:
                self._candidate = None
                self._pivot = _NO_PIVOT
                # There might still be enough messages for a new candidate.
                self._process()

    def _check_inter_message_bound(self, i: int) -> None:
        # Only a warning, as in C++: a violated bound means sets may be published too early.
        if self._warned_bound[i]:
            return
        q = self._deques[i]
        t = q[-1][0]
        if len(q) >= 2:
            prev = q[-2][0]
        elif self._past[i]:
            prev = self._past[i][-1][0]
        else:
            return
        if t - prev < self._bounds[i]:
            logger.warning(
                "topic %d: messages arrived closer (%d ns) than the inter-message lower bound "
                "(%d ns); will warn only once",
                i,
                t - prev,
                self._bounds[i],
            )
            self._warned_bound[i] = True

    def _delete_front(self, i: int) -> None:
        q = self._deques[i]
        q.popleft()
        if not q:
            self._num_non_empty -= 1

    def _move_front_to_past(self, i: int) -> None:
        q = self._deques[i]
        self._past[i].append(q.popleft())
        if not q:
            self._num_non_empty -= 1

    def _make_candidate(self) -> None:
        self._candidate = [q[0] for q in self._deques]
        # A better candidate: messages examined for the previous one are no longer needed.
        for p in self._past:
            p.clear()

    def _recover(self, i: int, num: int | None = None) -> None:
        """Move the last ``num`` (all if None) past messages of topic i back to its deque."""
        p = self._past[i]
        q = self._deques[i]
        if num is None:
            q.extendleft(reversed(p))
            p.clear()
        else:
            for _ in range(num):
                q.appendleft(p.pop())
        if q:
            self._num_non_empty += 1

    def _recover_and_delete(self, i: int) -> None:
        p = self._past[i]
        q = self._deques[i]
        q.extendleft(reversed(p))
        p.clear()
        # The front is now this topic's candidate message, which has just been published.
        q.popleft()
        if q:
            self._num_non_empty += 1

    def _publish_candidate(self) -> None:
        assert self._candidate is not None
        self._emitted.append(tuple(m for _, m in self._candidate))
        self._candidate = None
        self._pivot = _NO_PIVOT
        self._num_non_empty = 0
        for i in range(self._n):
            self._recover_and_delete(i)

    @staticmethod
    def _boundary(times: Sequence[int], end: bool) -> tuple[int, int]:
        """Index and time of the earliest (end=False) or latest (end=True) of ``times``.

        Ties go to the lowest index for the start and the highest for the end, exactly as the
        C++ ``(t < time) ^ end`` scan does; the pivot choice depends on it.
        """
        index = 0
        time = times[0]
        for k in range(1, len(times)):
            if (times[k] < time) ^ end:
                time = times[k]
                index = k
        return index, time

    def _virtual_time(self, i: int) -> int:
        q = self._deques[i]
        if q:
            return q[0][0]
        # No message yet: the earliest the next one can be stamped, and never before the pivot.
        lower = self._past[i][-1][0] + self._bounds[i]
        return lower if lower > self._pivot_time else self._pivot_time

    def _process(self) -> None:
        n = self._n
        deques = self._deques
        while self._num_non_empty == n:
            heads = [q[0][0] for q in deques]
            end_index, end_time = self._boundary(heads, end=True)
            start_index, start_time = self._boundary(heads, end=False)
            for k in range(n):
                if k != end_index:
                    # No dropped message could have beaten the ones we have, so topic k may
                    # be a pivot again.
                    self._has_dropped[k] = False
            if self._pivot == _NO_PIVOT:
                if self._max_interval is not None and end_time - start_time > self._max_interval:
                    # Too wide to be a candidate: move on.
                    self._delete_front(start_index)
                    continue
                if self._has_dropped[end_index]:
                    # A topic that dropped messages would be a bad pivot.
                    self._delete_front(start_index)
                    continue
                self._make_candidate()
                self._candidate_start = start_time
                self._candidate_end = end_time
                self._pivot = end_index
                self._pivot_time = end_time
                self._move_front_to_past(start_index)
            else:
                grown = self._scaled(end_time - self._candidate_end)
                if grown >= start_time - self._candidate_start:
                    # Not better than the current candidate.
                    self._move_front_to_past(start_index)
                else:
                    # Better; keep the same pivot and pivot time.
                    self._make_candidate()
                    self._candidate_start = start_time
                    self._candidate_end = end_time
                    self._move_front_to_past(start_index)

            age_check = self._scaled(end_time - self._candidate_end)
            if start_index == self._pivot:
                # Every candidate for this pivot has been examined: the best one wins.
                self._publish_candidate()
            elif age_check >= self._pivot_time - self._candidate_start:
                # Provably optimal already: any future candidate contains [pivot_time, end_time].
                self._publish_candidate()
            elif self._num_non_empty < n:
                self._virtual_search()

    def _virtual_search(self) -> None:
        """Use the inter-message lower bounds to try to prove the candidate optimal early."""
        n = self._n
        moves = [0] * n
        while True:
            vtimes = [self._virtual_time(k) for k in range(n)]
            _, end_time = self._boundary(vtimes, end=True)
            start_index, start_time = self._boundary(vtimes, end=False)
            grown = self._scaled(end_time - self._candidate_end)
            if grown >= self._pivot_time - self._candidate_start:
                # Optimal: publishing also undoes the virtual moves.
                self._publish_candidate()
                return
            if grown < start_time - self._candidate_start:
                # An optimistic future candidate could beat ours: undo the virtual moves.
                self._num_non_empty = 0
                for k in range(n):
                    self._recover(k, moves[k])
                return
            # start_time < pivot_time here (else one of the tests above holds), so topic
            # start_index has a real message at its head.
            self._move_front_to_past(start_index)
            moves[start_index] += 1


# ---------------------------------------------------------------------- thesis heuristic

# The order in which the thesis folds a camera's streams (section 3.1): depth with points
# first (the project relies most on them), then colour.
DEFAULT_STREAM_ORDER: tuple[str, ...] = ("depth", "points", "colour")


def _as_stamps(values: Sequence[float], what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1:
        raise SyncError(f"{what} must be a 1-D sequence of stamps, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SyncError(f"{what} contains a non-finite stamp")
    if arr.size > 1 and np.any(np.diff(arr) < 0):
        k = int(np.argmax(np.diff(arr) < 0))
        raise SyncError(
            f"{what} is not sorted: element {k + 1} ({arr[k + 1]}) < element {k} ({arr[k]})"
        )
    return arr


def thesis_pair(
    a: Sequence[float], b: Sequence[float], threshold: float
) -> tuple[np.ndarray, np.ndarray]:
    """Pair two sorted stamp vectors, dropping elements without a close partner (thesis 3.1).

    The rule (a greedy two-pointer merge, O(len(a) + len(b))): with heads ``a[i]`` and
    ``b[j]``,

    * if ``|a[i] - b[j]| >= threshold`` the earlier of the two cannot be paired with anything
      later, so it is dropped;
    * otherwise, if the next element of the other vector is strictly closer to the later head
      (``|a[i+1] - b[j]| < |a[i] - b[j]|``, or the same with a and b swapped), the earlier
      head is dropped in favour of that better pair;
    * otherwise ``a[i]`` and ``b[j]`` are paired and both pointers advance.

    So each kept element is paired with its nearest neighbour among the candidates, the pairs
    never cross, and both outputs have the same length. "Synchronised" is strict, as the
    thesis words it: the absolute difference must be *less than* the threshold.

    Args:
        a: stamps of the first stream, non-decreasing (seconds, or any one unit).
        b: stamps of the second stream, non-decreasing, same unit.
        threshold: largest allowed difference (exclusive), > 0, same unit.

    Returns:
        ``(ia, ib)``: int64 index arrays of equal length; ``a[ia[k]]`` is paired with
        ``b[ib[k]]``, and both are increasing.

    Raises:
        SyncError: if a vector is not 1-D, not finite or not sorted, or the threshold is not
            a positive finite number.
    """
    av = _as_stamps(a, "a")
    bv = _as_stamps(b, "b")
    threshold = float(threshold)
    if not (math.isfinite(threshold) and threshold > 0.0):
        raise SyncError(f"threshold must be a positive finite number, got {threshold!r}")
    na, nb = av.size, bv.size
    ia: list[int] = []
    ib: list[int] = []
    i = j = 0
    while i < na and j < nb:
        d = abs(av[i] - bv[j])
        if d >= threshold:
            if av[i] <= bv[j]:
                i += 1
            else:
                j += 1
            continue
        # A strictly better partner for the later head can only be the next element of the
        # earlier head's vector; at most one of the two tests can hold.
        if i + 1 < na and abs(av[i + 1] - bv[j]) < d:
            i += 1
            continue
        if j + 1 < nb and abs(bv[j + 1] - av[i]) < d:
            j += 1
            continue
        ia.append(i)
        ib.append(j)
        i += 1
        j += 1
    return np.asarray(ia, dtype=np.int64), np.asarray(ib, dtype=np.int64)


# A group of streams already paired together: the fused stamp of each set and, for each
# stream key, the index of its message in each set.
_Group = tuple[np.ndarray, dict[object, np.ndarray]]


def _fold(groups: Sequence[_Group], threshold: float) -> _Group:
    """Pair groups left to right, averaging the paired stamps at each step (thesis 3.1)."""
    stamps, index = groups[0]
    for other_stamps, other_index in groups[1:]:
        ka, kb = thesis_pair(stamps, other_stamps, threshold)
        stamps = 0.5 * (stamps[ka] + other_stamps[kb])
        index = {key: idx[ka] for key, idx in index.items()} | {
            key: idx[kb] for key, idx in other_index.items()
        }
    return stamps, index


def thesis_sync_cameras(
    cameras: Sequence[Mapping[str, Sequence[float]]],
    threshold: float = 0.3,
    *,
    order: Sequence[str] = DEFAULT_STREAM_ORDER,
) -> list[list[dict[str, int]]]:
    """Synchronise several cameras' streams offline with the thesis procedure (section 3.1).

    Within each camera the streams are paired with :func:`thesis_pair` in ``order`` (by
    default depth with points first, then that with colour), replacing each paired vector by
    the element-wise average of the two. The cameras' resulting vectors are then paired the
    same way, camera 0 with camera 1, the average with camera 2, and so on. Every stream of
    every camera thus ends with the same number of messages. As in the thesis the averages are
    pairwise, so later streams weigh more in the fused stamp; it only steers later pairings.

    Args:
        cameras: per camera, a mapping from stream name to its sorted stamps (seconds).
            Streams named in ``order`` are folded in that order; any others follow in the
            mapping's own order. Cameras may have different stream sets.
        threshold: largest allowed difference (exclusive) at each pairing, in the stamps'
            unit; the thesis uses 0.3 s.
        order: preferred stream folding order.

    Returns:
        One entry per synchronised set, in time order; each a list with, per camera, a dict
        from stream name to the index of that stream's message in the camera's input vector.

    Raises:
        SyncError: if there are no cameras, a camera has no streams, a stamp vector is not
            sorted, 1-D and finite, or the threshold is not positive.
    """
    if len(cameras) == 0:
        raise SyncError("thesis_sync_cameras needs at least one camera")
    threshold = float(threshold)
    if not (math.isfinite(threshold) and threshold > 0.0):
        raise SyncError(f"threshold must be a positive finite number, got {threshold!r}")
    camera_groups: list[_Group] = []
    for c, streams in enumerate(cameras):
        if len(streams) == 0:
            raise SyncError(f"camera {c} has no streams")
        names = [s for s in order if s in streams] + [s for s in streams if s not in order]
        groups: list[_Group] = []
        for name in names:
            st = _as_stamps(streams[name], f"camera {c} stream {name!r}")
            groups.append((st, {(c, name): np.arange(st.size, dtype=np.int64)}))
        camera_groups.append(_fold(groups, threshold))
    _, index = _fold(camera_groups, threshold)

    n_sets = len(next(iter(index.values())))
    out: list[list[dict[str, int]]] = [[{} for _ in cameras] for _ in range(n_sets)]
    for (c, name), idx in index.items():
        for k, v in enumerate(idx.tolist()):
            out[k][c][name] = v
    return out
