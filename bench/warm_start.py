"""Seconds from starting the graph to its first joints, with numba's cache cold and warm.

    .venv/bin/python bench/warm_start.py [--out out/bench/warm_start.json] [--skip-cold]

Each run starts ``fivesix launch --synthetic`` (the graph ``ros2 launch`` starts too: the same
plan) on its own ROS domain and waits for the first ``/fivesix/joints``. numba's cache goes to
a fresh folder (``NUMBA_CACHE_DIR``), so the cold run compiles everything as the first start
after an install did before ``fivesix warm-up`` existed (seven processes compiling the same
kernels at once); then ``fivesix warm-up`` fills that folder (its time is reported: once per
install) and the warm run starts the graph again. JSON on stdout (and in ``--out``).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TIMEOUT_S = 900.0


def first_joints(env: dict[str, str], domain: int, log: Path) -> float:
    """Start the graph, return the seconds until the first joints (then stop it)."""
    import rclpy
    from geometry_msgs.msg import PoseArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from fivesix_tracking.nodes.qos import RELIABLE_QOS

    ctx = Context()
    rclpy.init(args=[], context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("warm_start_probe", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    got: list = []
    node.create_subscription(PoseArray, "/fivesix/joints", got.append, RELIABLE_QOS)
    with open(log, "wb") as f:
        t0 = time.monotonic()
        proc = subprocess.Popen([sys.executable, "-m", "fivesix_tracking.cli", "launch", "--synthetic",
                                 "--domain", str(domain)], env=env, stdout=f, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)
        try:
            while not got and time.monotonic() - t0 < TIMEOUT_S and proc.poll() is None:
                ex.spin_once(timeout_sec=0.05)
            dt = time.monotonic() - t0
            if not got:
                raise RuntimeError(f"no joints after {dt:.0f} s (launcher {proc.poll()}); see {log}")
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                proc.wait(timeout=60)
            ex.shutdown(timeout_sec=1.0)
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)
    return round(dt, 1)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path)
    ap.add_argument("--skip-cold", action="store_true", help="only warm-up + the warm start")
    ap.add_argument("--installed-cache", action="store_true",
                    help="only the warm start, on the install's own numba cache (after make venv)")
    args = ap.parse_args(argv)
    domain = 1 + (os.getpid() + 37) % 101
    work = Path(tempfile.mkdtemp(prefix="fivesix_warm_start_"))
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    env.update(NUMBA_CACHE_DIR=str(work / "numba_cache"), ROS_LOG_DIR=str(work / "ros_log"),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    os.environ.update(ROS_LOG_DIR=env["ROS_LOG_DIR"], ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    out: dict = {"load_avg_1min_at_start": round(os.getloadavg()[0], 2), "cpus": os.cpu_count()}
    if args.installed_cache:
        del env["NUMBA_CACHE_DIR"]
        out["warm_first_joints_s"] = first_joints(env, domain, work / "warm.log")
        out["load_avg_1min_at_end"] = round(os.getloadavg()[0], 2)
        print(json.dumps(out))
        if args.out:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(out) + "\n")
        return 0
    if not args.skip_cold:
        out["cold_first_joints_s"] = first_joints(env, domain, work / "cold.log")
        # the cold run filled the cache: a fresh one for warm-up's own cold time
        env["NUMBA_CACHE_DIR"] = str(work / "numba_cache_2")
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-m", "fivesix_tracking.cli", "warm-up"], env=env, check=True,
                   stdin=subprocess.DEVNULL, capture_output=True)
    out["warm_up_s"] = round(time.monotonic() - t0, 1)
    out["warm_first_joints_s"] = first_joints(env, domain, work / "warm.log")
    out["load_avg_1min_at_end"] = round(os.getloadavg()[0], 2)
    text = json.dumps(out)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
