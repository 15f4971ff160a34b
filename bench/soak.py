"""Soak: the live graph for minutes, sampling every node's memory, open files and /dev/shm use.

    .venv/bin/python bench/soak.py [--minutes 10] [--fps 5] [--warmup 60] [--every 5] [--profile default]

Starts ``fivesix launch --synthetic`` (synthetic workcell, four segmenters, fusion, tracker; one
process each) on a params file made as ``fivesix demo`` makes it (subject 1 action 1, looping),
on a ROS domain of its own, and samples every ``--every`` s, per node: the resident set
(``VmRSS``), the open file descriptors (``/proc/<pid>/fd``) and threads; for the graph: the bytes
of Fast DDS files in ``/dev/shm`` (``fastrtps_*``, ``sem.fastrtps_*``). After ``--warmup`` s
(numba kernels load, buffers grow to their working size) it fits a line to each series and
prints JSON: per node the RSS slope in MB/min, the fd and thread slopes per minute and the
first/last values; the /dev/shm slope. The target of issue 15: memory flat within 1 MB/min after warm-up, nothing growing.

The graph is stopped with SIGINT at the end (as Ctrl-C); the launcher's exit code is reported.
The machine may be shared: the load average at the start and the end is in the output.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

STARTED = re.compile(r"\[launch\] started (\S+) \(pid (\d+)\)")
SHM = Path("/dev/shm")


def rss_kb(pid: int) -> tuple[int, int] | None:
    """(VmRSS kB, threads) of a live process, None when it is gone."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    rss = re.search(r"^VmRSS:\s+(\d+)", text, re.M)
    thr = re.search(r"^Threads:\s+(\d+)", text, re.M)
    return (int(rss.group(1)) if rss else 0, int(thr.group(1)) if thr else 0)


def open_fds(pid: int) -> int | None:
    try:
        return len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return None


def shm_bytes() -> int:
    """Bytes of Fast DDS files in /dev/shm (allocated blocks, not the apparent size)."""
    total = 0
    for p in SHM.glob("*fastrtps*"):
        try:
            total += p.stat().st_blocks * 512
        except OSError:
            pass
    return total


def slope_per_min(t_s: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of y against time, per minute (0 with fewer than two samples)."""
    if len(t_s) < 2 or np.ptp(t_s) == 0:
        return 0.0
    return float(np.polyfit(t_s / 60.0, y, 1)[0])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--fps", type=float, default=5.0)
    ap.add_argument("--warmup", type=float, default=60.0, help="seconds not fitted")
    ap.add_argument("--every", type=float, default=5.0, help="sampling period, s")
    ap.add_argument("--profile", default="default", choices=("default", "seed"))
    ap.add_argument("--domain", type=int, default=None)
    args = ap.parse_args(argv)

    from fivesix_tracking.demo import write_params

    work = Path(tempfile.mkdtemp(prefix="fivesix_soak_"))
    params, _ = write_params(work, 1, 1, args.fps, args.profile)
    domain = args.domain if args.domain is not None else 1 + os.getpid() % 101
    env = dict(os.environ, ROS_LOG_DIR=str(work / "ros_logs"), PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "fivesix_tracking.cli", "launch", "--synthetic", "--params-file", str(params),
           "--domain", str(domain)]
    load0 = os.getloadavg()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                            cwd=str(REPO))
    pids: dict[str, int] = {}
    log_lines: list[str] = []

    def reader() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            log_lines.append(line.rstrip())
            m = STARTED.search(line)
            if m:
                pids[m.group(1)] = int(m.group(2))

    th = threading.Thread(target=reader, daemon=True)
    th.start()
    samples: dict[str, list[tuple[float, int, int, int]]] = {}
    shm: list[tuple[float, int]] = []
    t0 = time.monotonic()
    end = t0 + 60.0 * args.minutes
    died: dict[str, float] = {}
    try:
        while time.monotonic() < end and proc.poll() is None:
            now = time.monotonic() - t0
            for name, pid in list(pids.items()):
                r = rss_kb(pid)
                fds = open_fds(pid)
                if r is None or fds is None:
                    died.setdefault(name, now)
                    continue
                samples.setdefault(name, []).append((now, r[0], fds, r[1]))
            shm.append((now, shm_bytes()))
            time.sleep(args.every)  # a sampling period, not synchronisation
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            code = proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            code = proc.wait()
        th.join(timeout=5)
    nodes = {}
    for name, rows in sorted(samples.items()):
        a = np.array(rows, dtype=float)
        fit = a[a[:, 0] >= args.warmup]
        nodes[name] = {
            "samples": len(rows),
            "rss_mb_first_after_warmup": round(fit[0, 1] / 1024.0, 1) if len(fit) else None,
            "rss_mb_last": round(a[-1, 1] / 1024.0, 1),
            "rss_mb_per_min": round(slope_per_min(fit[:, 0], fit[:, 1] / 1024.0), 3) if len(fit) else None,
            "fds_first_after_warmup": int(fit[0, 2]) if len(fit) else None,
            "fds_last": int(a[-1, 2]),
            "fds_per_min": round(slope_per_min(fit[:, 0], fit[:, 2]), 3) if len(fit) else None,
            "threads_last": int(a[-1, 3]),
            "threads_per_min": round(slope_per_min(fit[:, 0], fit[:, 3]), 3) if len(fit) else None,
        }
    s = np.array(shm, dtype=float) if shm else np.zeros((0, 2))
    sf = s[s[:, 0] >= args.warmup] if len(s) else s
    worst = max((v["rss_mb_per_min"] or 0.0 for v in nodes.values()), default=0.0)
    out = {
        "minutes": args.minutes, "fps": args.fps, "profile": args.profile, "warmup_s": args.warmup,
        "every_s": args.every, "launcher_exit": code, "nodes_died_during_run": died,
        "nodes": nodes,
        "shm_mb_first_after_warmup": round(sf[0, 1] / 2 ** 20, 1) if len(sf) else None,
        "shm_mb_last": round(s[-1, 1] / 2 ** 20, 1) if len(s) else None,
        "shm_mb_per_min": round(slope_per_min(sf[:, 0], sf[:, 1] / 2 ** 20), 3) if len(sf) else None,
        "worst_rss_mb_per_min": worst,
        "flat_within_1mb_per_min": bool(worst <= 1.0),
        "load_average_start": [round(x, 2) for x in load0],
        "load_average_end": [round(x, 2) for x in os.getloadavg()],
        "log_tail": log_lines[-8:],
    }
    print(json.dumps(out, indent=2))
    return 0 if code == 0 and not died else 1


if __name__ == "__main__":
    sys.exit(main())
