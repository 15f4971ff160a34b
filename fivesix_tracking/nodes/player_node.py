"""``player``: plays a rosbag2 directory (mcap or sqlite3) with its recorded timing.

Messages go out as recorded, undecoded (raw CDR ``publish(bytes)``), at
``wall_start + (log_time - first_log_time) / rate``, in log-time order, each on a publisher of
its recorded type; QoS by topic (:func:`~fivesix_tracking.nodes.qos.qos_for_topic`: sensor data
for ``/kinect2_*/sd/*``, reliable otherwise). Header stamps are the recorded ones (the bag is
not re-stamped), so downstream latency is measured against ``/clock`` when the graph runs on
simulated time (``publish_clock`` + ``use_sim_time``).

Parameters (all read-only):

================  ============  =========================================================
``bag``           string        the rosbag2 directory (required)
``rate``          double 1.0    playback speed factor (> 0)
``loop``          bool false    start again at the end
``start_offset``  double 0.0    seconds into the bag to start from (each loop too)
``publish_clock`` bool false    publish ``/clock`` (rosgraph_msgs/Clock, reliable)
``clock_rate``    double 40.0   ``/clock`` messages per wall second
``topics``        string[] []   only these topics (empty: all)
``wait_for_subscribers`` int 0  before playing, wait until every topic has this many matched
                                subscriptions (0: do not wait)
``wait_topics``   string[] []   the topics ``wait_for_subscribers`` looks at (empty: every
                                played topic; ones the bag lacks are ignored)
``wait_downstream`` string[] [] also wait until each of these topics, which the player does
                                not publish (e.g. the tracker's input), has
                                ``wait_for_subscribers`` subscriptions: the graph behind the
                                first nodes is up too
``delay``         double 0.0    then wait this many seconds more
``max_lag``       double 0.0    skip a sensor message (``/kinect2_*/sd/*``) due more than this
                                long ago (wall s; 0: never): on a saturated machine the player
                                then drops frames, as a camera does, instead of falling
                                ever further behind its schedule (counted: ``skipped_late``)
================  ============  =========================================================

``/clock`` is published on a wall-time grid of ``1 / clock_rate`` s from the start of each pass;
tick ``k`` carries ``first_log_time + k * rate / clock_rate`` (exact integer nanoseconds), so
consecutive values differ by ``rate / clock_rate`` seconds of bag time whatever the machine's
load. Without ``loop`` the node exits with code 0 after the last message; a missing or corrupt
bag exits with code 2 (start) or 1 (during playback) and one error line.
"""

from __future__ import annotations

import importlib
import sys
import threading
import time
from typing import Any

from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from ..bag.reader import BagReadError, SynthBagReader
from .msgs import ns_to_stamp
from .qos import RELIABLE_QOS, is_sensor_topic, qos_for_topic
from .runtime import (
    EXIT_FAILED,
    EXIT_OK,
    FivesixNode,
    NodeError,
    Param,
    run_node,
    wait_for_subscribers,
)

NODE_NAME = "player"
NS = 1_000_000_000

PARAMS = (
    Param("bag", "", "rosbag2 directory to play (mcap or sqlite3)",
          check=lambda v: bool(v), expected="the path of a rosbag2 directory"),
    Param("rate", 1.0, "playback speed factor", check=lambda v: v > 0, expected="a number > 0"),
    Param("loop", False, "play again from start_offset at the end of the bag"),
    Param("start_offset", 0.0, "seconds into the bag to start from",
          check=lambda v: v >= 0, expected="seconds >= 0"),
    Param("publish_clock", False, "publish /clock (rosgraph_msgs/Clock) with the bag's time"),
    Param("clock_rate", 40.0, "/clock messages per wall-clock second",
          check=lambda v: 0 < v <= 1000, expected="a rate in (0, 1000] Hz"),
    Param("topics", [], "only play these topics (empty: all)", type=Parameter.Type.STRING_ARRAY),
    Param("wait_for_subscribers", 0,
          "before playing, wait until each topic has this many matched subscriptions",
          check=lambda v: v >= 0, expected="an integer >= 0"),
    Param("wait_topics", [], "the topics wait_for_subscribers counts (empty: every played topic)",
          type=Parameter.Type.STRING_ARRAY),
    Param("wait_downstream", [], "topics the player does not publish that must have wait_for_subscribers "
          "subscriptions too before it plays (e.g. the tracker's input)", type=Parameter.Type.STRING_ARRAY),
    Param("delay", 0.0, "seconds to wait before playing (after wait_for_subscribers)",
          check=lambda v: v >= 0, expected="seconds >= 0"),
    Param("max_lag", 0.0, "a camera message due more than this long ago (wall s) is skipped, as a camera "
          "drops the frames its host cannot take (0: never skip)", check=lambda v: v >= 0, expected="seconds >= 0"),
)


def message_class(msgtype: str) -> Any:
    """The rclpy message class of a type name such as ``sensor_msgs/msg/Image``.

    Raises:
        NodeError: not a ``pkg/msg/Name`` type, or its Python package is not installed.
    """
    parts = msgtype.split("/")
    if len(parts) != 3 or parts[1] != "msg":
        raise NodeError(f"unsupported message type {msgtype!r} (need pkg/msg/Name)")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
    except (ImportError, AttributeError):
        raise NodeError(f"message type {msgtype} is not installed") from None


class PlayerNode(FivesixNode):
    """Plays one bag (see the module docstring). Playback runs in its own thread, so the
    timing does not depend on what else the process's executor does."""

    NODE_NAME = NODE_NAME

    def __init__(self, *, context: Context | None = None, cli_args: list[str] | None = None,
                 **kwargs: Any) -> None:
        super().__init__(NODE_NAME, context=context, cli_args=cli_args, **kwargs)
        self.params = p = self.declare_params(PARAMS)
        self._stop = threading.Event()
        self._reader = SynthBagReader(p.bag).open()  # BagReadError: one line, exit 2
        try:
            self._setup(p)
        except BaseException:
            self._reader.close()
            raise
        self._thread = threading.Thread(target=self._run, name="player", daemon=True)
        self._thread.start()

    def _setup(self, p: Any) -> None:
        bag_topics = self._reader.topics
        wanted = list(p.topics) or sorted(bag_topics)
        unknown = [t for t in wanted if t not in bag_topics]
        if unknown:
            raise NodeError(
                f"{p.bag}: no topic {', '.join(unknown)} in the bag "
                f"(it has {', '.join(sorted(bag_topics))})"
            )
        self._first_ns = self._reader.start_ns
        duration_s = (self._reader.end_ns - 1 - self._first_ns) / NS
        if p.start_offset > max(duration_s, 0.0):
            raise NodeError(
                f"start_offset {p.start_offset} s is past the end of {p.bag} "
                f"(it lasts {duration_s:.3f} s)"
            )
        self._topics = wanted
        self._pubs: dict[str, Any] = {}
        for t in wanted:
            msgtype = bag_topics[t][0]
            try:
                cls = message_class(msgtype)
            except NodeError as exc:
                self.get_logger().warning(f"{t}: {exc}; not played")
                continue
            self._pubs[t] = self.create_publisher(cls, t, qos_for_topic(t))
        if not self._pubs:
            raise NodeError(f"{p.bag}: none of its topics can be played")
        self._clock_pub = self.create_publisher(Clock, "/clock", RELIABLE_QOS) if p.publish_clock else None
        self._clock_step_ns = int(round(p.rate * NS / p.clock_rate))
        self._clock_period = 1.0 / p.clock_rate
        self.published = 0
        self.skipped_late = 0
        self._sensor = {t: is_sensor_topic(t) for t in self._pubs}
        self.passes = 0
        n_msgs = sum(bag_topics[t][1] for t in self._pubs)
        self.get_logger().info(
            f"playing {p.bag}: {n_msgs} messages on {len(self._pubs)} topics, {duration_s:.2f} s, "
            f"rate {p.rate:g}{', loop' if p.loop else ''}"
            f"{f', from {p.start_offset:g} s' if p.start_offset else ''}"
            f"{', publishing /clock' if self._clock_pub else ''}"
        )

    # -------------------------------------------------------------------- playback thread
    def _run(self) -> None:
        p = self.params
        try:
            pubs = [pub for t, pub in self._pubs.items() if not p.wait_topics or t in p.wait_topics]
            if p.wait_topics and not pubs:
                self.get_logger().warning(f"none of wait_topics {list(p.wait_topics)} is played: not waiting")
            if not wait_for_subscribers(pubs, p.wait_for_subscribers, self._stop,
                                        self.get_logger().info):
                return
            if not self._wait_downstream(list(p.wait_downstream), p.wait_for_subscribers):
                return
            if p.delay > 0 and self._stop.wait(p.delay):
                return
            t0 = time.monotonic()
            while not self._stop.is_set():
                if not self._play_once():
                    return
                self.passes += 1
                if not p.loop:
                    break
            self._flush()
            skipped = f", skipped {self.skipped_late} overdue by more than max_lag" if self.skipped_late else ""
            self.request_exit(EXIT_OK, f"played {self.published} messages in {self.passes} pass(es), "
                                       f"{time.monotonic() - t0:.2f} s{skipped}")
        except BagReadError as exc:
            self.request_exit(EXIT_FAILED, str(exc))
        except Exception as exc:  # noqa: BLE001 - report in one line, end the process
            if not self._stop.is_set():
                self.request_exit(EXIT_FAILED, f"playback failed: {type(exc).__name__}: {exc}")

    def _wait_downstream(self, topics: list[str], count: int) -> bool:
        """Until each of ``topics`` has ``count`` subscriptions in the graph (logged every 5 s);
        ``False`` when stopped first."""
        if count <= 0 or not topics:
            return True
        last_log = time.monotonic()
        while not self._stop.is_set():
            missing = [t for t in topics if self.count_subscribers(t) < count]
            if not missing:
                return True
            if time.monotonic() - last_log > 5.0:
                self.get_logger().info(f"waiting for {count} subscriber(s) on {', '.join(missing)} "
                                       "(the graph behind the first nodes)")
                last_log = time.monotonic()
            self._stop.wait(0.02)
        return False

    def _play_once(self) -> bool:
        """One pass over the bag; ``False`` when stopped."""
        p = self.params
        start_ns = self._first_ns + int(round(p.start_offset * NS))
        wall0 = time.monotonic()
        self._tick = 0
        for rec in self._reader.raw_messages(list(self._pubs), start_ns=start_ns):
            due = wall0 + (rec.log_ns - start_ns) / NS / p.rate
            if not self._wait_until(due, wall0, start_ns):
                return False
            if p.max_lag > 0 and self._sensor[rec.topic] and time.monotonic() - due > p.max_lag:
                self.skipped_late += 1  # overdue: a camera drops it rather than delivering it late
                continue
            self._pubs[rec.topic].publish(rec.data)
            self.published += 1
        return not self._stop.is_set()

    def _wait_until(self, due: float, wall0: float, start_ns: int) -> bool:
        """Sleep until ``due`` (monotonic s), publishing the /clock ticks that fall before it."""
        while True:
            if self._stop.is_set():
                return False
            now = time.monotonic()
            nxt = due
            if self._clock_pub is not None:
                tick_at = wall0 + self._tick * self._clock_period
                while tick_at <= now:  # late ticks still go out, with their scheduled value
                    msg = Clock()
                    msg.clock = ns_to_stamp(start_ns + self._tick * self._clock_step_ns, "/clock")
                    self._clock_pub.publish(msg)
                    self._tick += 1
                    tick_at = wall0 + self._tick * self._clock_period
                nxt = min(due, tick_at)
            if due <= now:
                return True
            self._stop.wait(min(nxt - now, 0.1))

    def _flush(self) -> None:
        """Before exiting: let reliable subscribers acknowledge (immediate unless a sample needs
        repair), and give best-effort samples a moment to leave the writer's queue. /clock is
        not waited for: its last tick's acknowledgement waits for a heartbeat (seconds)."""
        deadline = time.monotonic() + 1.0
        for topic, pub in self._pubs.items():
            left = deadline - time.monotonic()
            if not is_sensor_topic(topic) and left > 0:
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * NS)))
        self._stop.wait(0.2)

    def stop(self) -> None:
        """Stop the playback thread (waiting up to 5 s) and close the bag."""
        self._stop.set()
        thread = getattr(self, "_thread", None)
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=5.0)
        self._reader.close()


make_node = PlayerNode


def main(argv: list[str] | None = None) -> int:
    """``player_node [--ros-args -p bag:=DIR ...]``; returns the exit code."""
    return run_node(PlayerNode, argv)


if __name__ == "__main__":
    sys.exit(main())
