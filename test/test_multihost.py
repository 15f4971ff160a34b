"""The graph split over two hosts (issue 15): two network namespaces joined by a veth pair.

Host ``a`` runs ``fivesix launch --synthetic --role cameras`` (the synthetic workcell and the
four segmenters), host ``b`` ``fivesix launch --role robot`` (fusion and the tracker) and a
listener; DDS finds its way over the link with static peers and the cross-host profile. Against
the whole graph in one namespace (the baseline, same params, same length):

* the joints' rate at least 0.8x the baseline's and the latency p50 within its baseline + 50 ms;
  no UDP receive-buffer error on the robot's host over the window (multihost.json names any
  socket that dropped, with its process). The launchers get no Fast DDS profile from this
  process: other modules set the shared-memory one here for their probes, and inherited, it
  gave the split graph the kernel's default UDP buffers (errors inside the whole suite only);
* a 5 s link outage: ``input_lost`` announced on the robot's side within 1.5 s of the last
  joints, the joints back within 2 s of the link coming up, their stamps increasing after it;
* every launcher exits 0 on SIGINT.

Skips with the reason where namespaces cannot be made (not root, no ``ip``). Bounded in time;
the namespaces are removed by name in ``finally``. Traffic stays between the two namespaces.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import netns
from graph_util import _ros_env, _shm  # noqa: F401  (autouse fixtures)

REPO = Path(__file__).resolve().parents[1]
PROBE = Path(__file__).with_name("netns_probe.py")
FPS = 5.0

why = netns.available()
pytestmark = pytest.mark.skipif(why is not None, reason=f"no test hosts: {why}")


def _env(tmp: Path, extra: dict[str, str]) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    env.update({"ROS_DOMAIN_ID": str(1 + os.getpid() % 101), "ROS_LOG_DIR": str(tmp / "ros_log"),
                "PYTHONUNBUFFERED": "1", **extra})
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)  # the launcher's choice (SUBNET for a split graph)
    # and its profile: other test modules set the shared-memory one in this process's environment
    # for their probes (at collection), and a launcher keeps a profile it inherits; inside the whole
    # suite the split graph then ran with the kernel's default UDP buffers (68-157 receive-buffer
    # errors on fusion's socket in 12 s, none alone)
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    env.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
    env.update({k: v for k, v in extra.items() if k.endswith("_PROFILES_FILE")})
    return env


class Lines:
    """A process's stdout lines, read in a thread (JSON ones parsed)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.proc = proc
        self.rows: list[dict] = []
        self.text: list[str] = []
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.text.append(line.rstrip())
            if line.startswith("{"):
                try:
                    self.rows.append(json.loads(line))
                except ValueError:
                    pass


def _launch(hosts, host, args, env, tmp, name) -> subprocess.Popen:
    log = open(tmp / f"{name}.log", "w")
    return subprocess.Popen([*hosts.prefix(host), sys.executable, "-m", "fivesix_tracking.cli", "launch", *args],
                            env=env, stdout=log, stderr=subprocess.STDOUT, cwd=str(REPO))


def _stop(procs: dict[str, subprocess.Popen], tmp: Path) -> dict[str, int]:
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    codes = {}
    for name, p in procs.items():
        try:
            codes[name] = p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()
            codes[name] = p.wait()
    return codes


def _probe(hosts, host, seconds, env) -> Lines:
    p = subprocess.Popen([*hosts.prefix(host), sys.executable, str(PROBE), str(seconds)], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    return Lines(p)


def _wait(cond, timeout: float, what: str, also=None) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if also is not None:
            also()
        assert time.monotonic() < deadline, f"timed out after {timeout} s waiting for {what}"
        time.sleep(0.05)  # polling a condition with a deadline


def _joint_stats(rows: list[dict], t0: float, t1: float) -> tuple[float, float]:
    """(rate Hz, latency p50 ms) of the joints heard in [t0, t1) wall time."""
    js = [r for r in rows if "joints" in r and t0 <= r["t"] < t1]
    lat = [1000.0 * (r["t"] - r["joints"] / 1e9) for r in js]
    return len(js) / (t1 - t0), float(np.median(lat)) if lat else float("inf")


def _params(tmp: Path) -> Path:
    from fivesix_tracking.demo import write_params

    path, _ = write_params(tmp, 1, 1, FPS, "default")
    return path


def _alive(procs: dict[str, subprocess.Popen], tmp: Path) -> None:
    for name, p in procs.items():
        if p.poll() is not None:
            pytest.fail(f"{name} exited with {p.returncode}: {(tmp / f'{name}.log').read_text()[-3000:]}")


WINDOW_S = 12.0


def test_graph_split_over_two_hosts(tmp_path):
    netns.clean_leftovers()
    params = _params(tmp_path)
    with netns.Hosts() as hosts:
        peers = f"{hosts.address['a']},{hosts.address['b']}"
        # the baseline: the whole graph on host a, the listener beside it
        env1 = _env(tmp_path, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
        procs = {"all": _launch(hosts, "a", ["--synthetic", "--params-file", str(params)], env1, tmp_path, "all")}
        probe = _probe(hosts, "a", 120, env1)
        try:
            _wait(lambda: sum("joints" in r for r in probe.rows) >= 3, 90, "the baseline's first joints",
                  also=lambda: _alive(procs, tmp_path))
            t0 = time.time()
            _wait(lambda: time.time() > t0 + WINDOW_S, WINDOW_S + 5, "the baseline window")
            base_rate, base_p50 = _joint_stats(probe.rows, t0, t0 + WINDOW_S)
        finally:
            codes = _stop(procs, tmp_path)
            probe.proc.kill()
        assert codes == {"all": 0}, (tmp_path / "all.log").read_text()[-3000:]

        # the split: cameras on a, robot on b, the listener on b
        env = _env(tmp_path, {"ROS_STATIC_PEERS": peers.replace(",", ";")})
        procs = {
            "cameras": _launch(hosts, "a", ["--synthetic", "--role", "cameras", "--params-file", str(params),
                                            "--peers", peers], env, tmp_path, "cameras"),
            "robot": _launch(hosts, "b", ["--role", "robot", "--params-file", str(params), "--peers", peers],
                             env, tmp_path, "robot"),
        }
        # the listener is a consumer on the robot's host, configured as the graph there is
        probe = _probe(hosts, "b", 150, {**env, "FASTRTPS_DEFAULT_PROFILES_FILE":
                                         str(REPO / "config" / "fastdds_hosts.xml")})
        try:
            _wait(lambda: sum("joints" in r for r in probe.rows) >= 3, 90, "the split graph's first joints",
                  also=lambda: _alive(procs, tmp_path))
            t0 = time.time()
            errors0 = hosts.udp_receive_errors("b")  # over the running graph's window, start-up left out
            sockets0 = hosts.udp_socket_drops("b")
            _wait(lambda: time.time() > t0 + WINDOW_S, WINDOW_S + 5, "the split window")
            rate, p50 = _joint_stats(probe.rows, t0, t0 + WINDOW_S)
            errors = hosts.udp_receive_errors("b") - errors0
            sockets = hosts.udp_socket_drops("b")  # which socket overflowed (drops since it was opened)

            # a 5 s link outage
            down_at = time.time()
            hosts.link(False)
            _wait(lambda: time.time() > down_at + 5.0, 8, "the outage")
            hosts.link(True)
            up_at = time.time()
            _wait(lambda: any("joints" in r and r["t"] > up_at and r["present"] > 0 for r in probe.rows), 30,
                  "the joints after the link came back", also=lambda: _alive(procs, tmp_path))
            back_at = min(r["t"] for r in probe.rows if "joints" in r and r["t"] > up_at and r["present"] > 0)
            settle = time.time()
            _wait(lambda: time.time() > settle + 3.0, 5, "joints after the flap")
        finally:
            codes = _stop(procs, tmp_path)
            probe.proc.kill()
    rows = probe.rows
    (tmp_path / "multihost.json").write_text(json.dumps({
        "baseline_rate_hz": round(base_rate, 2), "baseline_latency_p50_ms": round(base_p50, 1),
        "split_rate_hz": round(rate, 2), "split_latency_p50_ms": round(p50, 1), "udp_rcvbuf_errors": errors,
        "back_after_link_up_s": round(back_at - up_at, 2), "udp_sockets_with_drops_at_window_start": sockets0,
        "udp_sockets_with_drops": sockets}))
    assert codes == {"cameras": 0, "robot": 0}, [(tmp_path / f"{n}.log").read_text()[-2000:] for n in codes]
    assert rate >= 0.8 * base_rate, (rate, base_rate)
    assert p50 <= base_p50 + 50.0, (p50, base_p50)
    print(f"UDP receive-buffer errors on the robot's host over the window: {errors}; sockets with drops: "
          f"{json.dumps(sockets)}")
    assert errors == 0, sockets  # the cross-host profile's 4 MB buffers (multihost.json names the socket)
    lost = [r["t"] for r in rows if r.get("event") == "input_lost" and r["t"] > down_at]
    around = [{**r, "t": round(r["t"] - down_at, 3)} for r in rows if down_at - 0.5 < r.get("t", 0) < down_at + 3]
    (tmp_path / "around_flap.json").write_text(json.dumps(around))
    # within 1.5 s of the last joints the robot received (the docstring's measure: an output still
    # in flight on the robot's host when the link went down comes after down_at; one run at load
    # 1-4 had the last joints 0.03 s and input_lost 1.61 s after it went down)
    last = max([r["t"] for r in rows if "joints" in r and r["present"] > 0
                and down_at - 1.0 < r["t"] < (lost or [down_at])[0]], default=down_at)
    assert lost and lost[0] - max(last, down_at) <= 1.5, around
    assert back_at - up_at <= 2.0, back_at - up_at
    after = [r["joints"] for r in rows if "joints" in r and r["t"] >= back_at]
    assert after == sorted(after) and len(set(after)) == len(after), "stamps go back after the flap"
