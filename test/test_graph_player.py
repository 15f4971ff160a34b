"""The player node in its own process, heard from this one: a real rendered bag comes back with
its recorded stamps, per topic and in order; the rate factor, loop and start offset; a missing or
corrupt bag ends with one clear line."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from rclpy.context import Context
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

import rclpy
from fivesix_tracking.bag.reader import SynthBagReader
from fivesix_tracking.cli import main as cli_main
from fivesix_tracking.nodes import msgs
from fivesix_tracking.nodes.player_node import PlayerNode, message_class
from fivesix_tracking.nodes.runtime import ParameterError
from graph_util import _ros_env, _shm  # noqa: F401  (autouse fixtures)
from graph_util import DEADLINE_S, DOMAIN_ID, NodeProcess, Probe, error_lines, graph_env

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")

PLAYER = "fivesix_tracking.nodes.player_node"
CLOCK_RATE = 20.0




@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("player") / "s1_a1"
    assert cli_main(["synth", "--subject", "1", "--action", "1", "--frames", "3", "--out", str(out)]) == 0
    return out / "bag"


@pytest.fixture(scope="module")
def recorded(bag: Path) -> dict:
    """What the bag holds: per topic the type, header stamps and log times, in log order."""
    out: dict = {}
    with SynthBagReader(bag) as r:
        types = {t: ty for t, (ty, _) in r.topics.items()}
        for rec in r.messages():
            d = out.setdefault(rec.topic, {"type": types[rec.topic], "stamps": [], "log": []})
            d["stamps"].append(rec.stamp_ns)
            d["log"].append(rec.log_ns)
        out["_start"] = r.start_ns
    return out


def topics_of(recorded: dict) -> list[str]:
    return sorted(t for t in recorded if not t.startswith("_"))


def subscribe_all(probe: Probe, recorded: dict) -> None:
    for t in topics_of(recorded):
        probe.subscribe(t, message_class(recorded[t]["type"]))


def stamps(probe: Probe, topic: str) -> list[int]:
    return [msgs.header_ns(m) for m in probe.received[topic]]


def start_player(bag: Path, tmp_path: Path, *params: str, name: str = "player") -> NodeProcess:
    ros = ["-p", f"bag:={bag}", "-p", "wait_for_subscribers:=1", "-p", "delay:=0.3", *params]
    return NodeProcess.module(PLAYER, ros, tmp_path, name)


@pytest.mark.parametrize("rate", [1.0, 3.0])
def test_replays_recorded_stamps_counts_and_clock(bag, recorded, tmp_path, rate):
    topics = topics_of(recorded)
    for cam in ("kinect2_1", "kinect2_2", "kinect2_3", "kinect2_4"):
        assert {f"/{cam}/sd/{s}" for s in ("image_depth_rect", "image_color_rect", "camera_info", "points")
                } | {f"/groundtruth/{cam}/labels"} <= set(topics)
    with Probe() as probe:
        subscribe_all(probe, recorded)
        clock = probe.subscribe("/clock", Clock)
        player = start_player(bag, tmp_path, "-p", f"rate:={rate}", "-p", "publish_clock:=true",
                              "-p", f"clock_rate:={CLOCK_RATE}")
        try:
            probe.spin_until(lambda: player.poll() is not None, what="the player to finish its bag")
            assert player.poll() == 0, player.stderr
            probe.spin_until(
                lambda: all(len(probe.received[t]) >= len(recorded[t]["stamps"]) for t in topics),
                timeout=10, what="every recorded message")
        finally:
            player.close()
        for t in topics:
            assert stamps(probe, t) == recorded[t]["stamps"], t
        # /clock: a wall-time grid whose values advance rate / clock_rate of bag time per tick
        values = [msgs.stamp_to_ns(c.clock) for c in clock]
        step = round(rate * 1e9 / CLOCK_RATE)
        assert values[0] == recorded["_start"]
        assert all(b - a == step for a, b in zip(values, values[1:])), values[:5]
        last_log = max(max(recorded[t]["log"]) for t in topics)
        assert values[-1] >= last_log - step
    assert "Traceback" not in player.stderr


def test_loop_and_start_offset(bag, recorded, tmp_path):
    topics = topics_of(recorded)
    start = recorded["_start"]
    offset_ns = 150_000_000  # skips the first frame (5 Hz: frames are 200 ms apart)
    expect = {t: [s for s, lg in zip(recorded[t]["stamps"], recorded[t]["log"]) if lg >= start + offset_ns]
              for t in topics}
    assert 0 < sum(map(len, expect.values())) < sum(len(recorded[t]["stamps"]) for t in topics)
    with Probe() as probe:
        subscribe_all(probe, recorded)
        player = start_player(bag, tmp_path, "-p", "rate:=4.0", "-p", "loop:=true",
                              "-p", f"start_offset:={offset_ns / 1e9}")
        try:
            probe.spin_until(lambda: all(len(probe.received[t]) >= 2 * len(expect[t]) for t in topics),
                             what="two passes of the bag")
            assert player.poll() is None, "a looping player must not exit"
            assert player.interrupt() == 0, player.stderr
        finally:
            player.close()
        for t in topics:
            got = stamps(probe, t)
            assert got[: 2 * len(expect[t])] == expect[t] * 2, t
    assert "Traceback" not in player.stderr


@pytest.mark.parametrize("case", ["missing", "corrupt", "cli"])
def test_bad_bag_is_one_clear_line(tmp_path, case):
    if case == "corrupt":
        bad = tmp_path / "corrupt"
        bad.mkdir()
        (bad / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n")
    else:
        bad = tmp_path / "no_such_bag"
    if case == "cli":
        cmd = [sys.executable, "-m", "fivesix_tracking.cli", "play", str(bad), "--rate", "2"]
        node = NodeProcess(cmd, tmp_path, "play", graph_env(tmp_path / "ros_log"))
    else:
        node = NodeProcess.module(PLAYER, ["-p", f"bag:={bad}"], tmp_path)
    try:
        code = node.wait(DEADLINE_S)
    finally:
        node.close()
    lines = error_lines(node.stderr)
    assert code == 2
    assert len(lines) == 1, lines
    assert lines[0].startswith("[player] error: ") and str(bad) in lines[0]
    assert ("no such bag" if case != "corrupt" else "not a readable rosbag2") in lines[0]


def test_parameters_typed_and_checked(bag):
    """In-process: an integer for a double parameter is accepted; bad values name the parameter."""
    ctx = Context()
    rclpy.init(args=[], context=ctx, domain_id=DOMAIN_ID, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = PlayerNode(context=ctx, cli_args=["--ros-args", "-p", f"bag:={bag}", "-p", "rate:=2",
                                                 "-p", "topics:=[/kinect2_1/sd/camera_info]"])
        try:
            assert node.params.rate == 2.0 and isinstance(node.params.rate, float)
            assert node.params.topics == ["/kinect2_1/sd/camera_info"]
            assert list(node._pubs) == ["/kinect2_1/sd/camera_info"]
            desc = node.describe_parameter("rate")
            assert desc.type == 3 and "speed" in desc.description and desc.read_only
        finally:
            node.stop()
            node.destroy_node()
        for args, match in [
            (["-p", "rate:=-1.0"], r"parameter 'rate': expected a number > 0, got -1.0"),
            (["-p", "loop:=3"], r"parameter 'loop': expected a bool, got 3"),
            (["-p", "start_offset:=99.0"], r"start_offset 99.0 s is past the end"),
            (["-p", "topics:=[/nope]"], r"no topic /nope in the bag"),
        ]:
            with pytest.raises(Exception, match=match) as info:
                PlayerNode(context=ctx, cli_args=["--ros-args", "-p", f"bag:={bag}", *args])
            assert isinstance(info.value, (ParameterError, RuntimeError))
    finally:
        rclpy.try_shutdown(context=ctx)


def test_configure_process(monkeypatch):
    """A node process gets a writable ROS_LOG_DIR, the shipped Fast DDS profile and mallopt."""
    from fivesix_tracking.nodes.runtime import configure_process

    monkeypatch.setenv("ROS_LOG_DIR", "/proc/not_writable/log")
    monkeypatch.delenv("FASTRTPS_DEFAULT_PROFILES_FILE", raising=False)
    monkeypatch.delenv("FASTDDS_DEFAULT_PROFILES_FILE", raising=False)
    for k in ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_"):
        monkeypatch.delenv(k, raising=False)
    applied = configure_process()
    import os

    log_dir = Path(os.environ["ROS_LOG_DIR"])
    assert applied["ROS_LOG_DIR"] == str(log_dir) and os.access(log_dir, os.W_OK)
    profile = Path(os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"])
    assert profile.name == "fastdds_shm.xml" and "<segment_size>67108864</segment_size>" in profile.read_text()
    assert applied["MALLOC_MMAP_THRESHOLD_"] == str(16 << 20)
    assert applied["MALLOC_TRIM_THRESHOLD_"] == str(128 << 20)
