"""Measuring the live node graph from outside, ROS-free: what ``bench/graph_bench.py`` and
``test/test_graph_replay.py`` share.

* :func:`bag_params_file`: a params file for playing a ``fivesix synth`` sequence through the
  graph: the shipped ``config/workcell.yaml`` with the sequence's own camera table (its
  calibrated extrinsics), the tracker's ``body_config`` pointing at the sequence's ``body.yaml``,
  and per-node overrides (``player``, ``fusion``, the ``segmenter.*`` values of ``/**``, ...);
* :func:`cdr_stamp_ns`: the header stamp of a raw (CDR) message, so a probe can subscribe with
  ``raw=True`` and never deserialise clouds or images;
* :func:`proc_cpu_s`, :func:`tree_cpu_s`, :func:`machine_cpu`: CPU seconds of a process (and its
  descendants) and of the whole machine, from ``/proc``;
* :func:`stats_ms`: p50 / p99 / mean / max of latencies;
* :func:`align_to_groundtruth`: tracker outputs heard from the graph, lined up with a sequence's
  ground-truth frames exactly as :func:`~fivesix_tracking.evaluation.track_sequence` lines up its
  own, so :func:`~fivesix_tracking.evaluation.score` scores both paths the same way.
"""

from __future__ import annotations

import copy
import os
import struct
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

WILDCARD = "/**"
CLK_TCK = os.sysconf("SC_CLK_TCK")
NS = 1_000_000_000


# ------------------------------------------------------------------------------ params file
def shipped_params() -> Path:
    """``config/workcell.yaml`` of the source tree (or of the installed share folder)."""
    import sys

    here = Path(__file__).resolve().parents[1] / "config" / "workcell.yaml"
    if here.is_file():
        return here
    return Path(sys.prefix) / "share" / "fivesix_tracking" / "config" / "workcell.yaml"


def _merge(dst: dict, src: Mapping[str, Any]) -> dict:
    for k, v in src.items():
        if isinstance(v, Mapping) and isinstance(dst.get(k), dict):
            _merge(dst[k], v)
        else:
            dst[k] = copy.deepcopy(v)
    return dst


def bag_params_file(seq_dir: str | os.PathLike, out: str | os.PathLike, *,
                    overrides: Mapping[str, Mapping[str, Any]] | None = None,
                    base: str | os.PathLike | None = None) -> Path:
    """Write the params file the graph needs to play the ``fivesix synth`` sequence ``seq_dir``.

    The shipped params file (``base``) with: the camera table (``cameras`` and one entry a
    camera, ``workcell_frame``) of ``seq_dir/workcell.yaml``; ``tracker.body_config`` =
    ``seq_dir/body.yaml`` (the inline ``body.*`` of the shipped file are subject 1's); then
    ``overrides``, ``{node: {key: value}}`` merged into that node's ``ros__parameters``
    (``"/**"`` for the shared block, e.g. ``{"/**": {"segmenter": {"use_points": True}}}``).

    Raises:
        FileNotFoundError: ``seq_dir`` lacks workcell.yaml or body.yaml.
    """
    seq = Path(seq_dir)
    wc_path, body = seq / "workcell.yaml", seq / "body.yaml"
    for p in (wc_path, body):
        if not p.is_file():
            raise FileNotFoundError(f"{p}: not a `fivesix synth` sequence directory (no {p.name})")
    doc = yaml.safe_load(Path(base or shipped_params()).read_text())
    shared = doc[WILDCARD]["ros__parameters"]
    for name in list(shared.get("cameras", [])):
        shared.pop(name, None)
    table = yaml.safe_load(wc_path.read_text())[WILDCARD]["ros__parameters"]
    shared["cameras"] = list(table["cameras"])
    shared["workcell_frame"] = table.get("workcell_frame", "workcell")
    for name in table["cameras"]:
        shared[name] = table[name]
    tracker = doc.setdefault("tracker", {}).setdefault("ros__parameters", {})
    tracker["body_config"] = str(body.resolve())
    tracker.pop("body", None)
    for node, values in (overrides or {}).items():
        _merge(doc.setdefault(node, {}).setdefault("ros__parameters", {}), values)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(f"# params for playing {seq} through the node graph (fivesix_tracking.graph_measure)\n"
                   + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    return out


def camera_topics(cameras: Sequence[str], colour: bool = True) -> list[str]:
    """The ``/B/sd/*`` topics the segmenters read (points are not: ``use_points`` is off)."""
    out = []
    for c in cameras:
        out += [f"/{c}/sd/camera_info", f"/{c}/sd/image_depth_rect"] + ([f"/{c}/sd/image_color_rect"] if colour else [])
    return out


# ------------------------------------------------------------------------------ raw messages
def cdr_stamp_ns(raw: bytes) -> int:
    """The ``header.stamp`` (ns) of a serialised message whose first field is a
    ``std_msgs/Header`` (Image, PointCloud2, PoseArray, ...): after the 4-byte CDR
    encapsulation header come ``int32 sec`` and ``uint32 nanosec``.

    Raises:
        ValueError: too short, or not a CDR encapsulation.
    """
    if len(raw) < 12:
        raise ValueError(f"{len(raw)} bytes: too short for a CDR message with a header")
    kind = raw[1]
    if raw[0] != 0 or kind not in (0, 1):
        raise ValueError(f"not a plain CDR encapsulation: {bytes(raw[:4]).hex()}")
    sec, nsec = struct.unpack_from("<iI" if kind == 1 else ">iI", raw, 4)
    return sec * NS + nsec


# ------------------------------------------------------------------------------ /proc
def proc_cpu_s(pid: int) -> float | None:
    """utime + stime of ``pid`` (s), ``None`` when it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()  # after "pid (comm) "
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # fields 14, 15 of stat(5)


def descendants(pid: int) -> list[int]:
    """Live descendants of ``pid`` (children first)."""
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            text = (d / "stat").read_text()
        except OSError:
            continue
        ppid = int(text[text.rindex(")") + 2:].split()[1])
        kids.setdefault(ppid, []).append(int(d.name))
    out, todo = [], list(kids.get(pid, []))
    while todo:
        p = todo.pop(0)
        out.append(p)
        todo += kids.get(p, [])
    return out


def tree_cpu_s(pid: int) -> float | None:
    """CPU seconds of ``pid`` and its live descendants (``None`` when ``pid`` is gone)."""
    own = proc_cpu_s(pid)
    if own is None:
        return None
    return own + sum(x for x in (proc_cpu_s(p) for p in descendants(pid)) if x is not None)


def machine_cpu() -> tuple[float, float]:
    """(busy, total) CPU seconds of the whole machine since boot, summed over cores (/proc/stat;
    iowait counts as idle)."""
    first = Path("/proc/stat").read_text().splitlines()[0].split()
    v = [int(x) for x in first[1:]]
    idle = v[3] + (v[4] if len(v) > 4 else 0)
    total = sum(v[:8])  # user nice system idle iowait irq softirq steal (guest is inside user)
    return (total - idle) / CLK_TCK, total / CLK_TCK


def loadavg() -> list[float]:
    """The 1, 5 and 15 minute load averages."""
    return [float(x) for x in Path("/proc/loadavg").read_text().split()[:3]]


# ------------------------------------------------------------------------------ numbers
def stats_ms(values_ms: Sequence[float]) -> dict[str, float | None]:
    """``{"p50", "p99", "mean", "max", "n"}`` of latencies in ms (rounded to 0.1 ms)."""
    a = np.asarray(values_ms, dtype=float)
    if not len(a):
        return {"p50": None, "p99": None, "mean": None, "max": None, "n": 0}
    r = lambda x: round(float(x), 1)  # noqa: E731
    return {"p50": r(np.percentile(a, 50)), "p99": r(np.percentile(a, 99)), "mean": r(a.mean()),
            "max": r(a.max()), "n": int(len(a))}


# ------------------------------------------------------------------------------ scoring
def align_to_groundtruth(data: Any, stamps: Sequence[int], joints: Sequence[np.ndarray],
                         present: Sequence[np.ndarray] | None = None) -> Any:
    """A :class:`~fivesix_tracking.evaluation.TrackOutput` of outputs stamped ``stamps``
    (``joints`` (9, 3) each; ``present`` (9,) bool each, default: the finite joints), aligned as
    :func:`~fivesix_tracking.evaluation.track_sequence` does: outputs before the tracker's start
    (``body.start_t`` minus half a period) are ignored; each ground-truth frame takes the output
    whose stamp is nearest, within half a period; a scored frame with none is not estimated."""
    from .evaluation import TrackOutput
    from .joints import N_JOINTS

    start_ns = data.t0_ns + int(round(data.body.start_t * 1e9)) - int(0.5e9 / data.fps)
    if present is None:
        present = [np.all(np.isfinite(np.asarray(j)), axis=1) for j in joints]
    keep = sorted((int(s), i) for i, s in enumerate(stamps) if int(s) >= start_ns)
    ot = np.array([s for s, _ in keep], dtype=np.int64)
    outs_j = [np.asarray(joints[i], dtype=float) for _, i in keep]
    outs_p = [np.asarray(present[i], dtype=bool) for _, i in keep]
    T = len(data.gt_stamp)
    est = np.full((T, N_JOINTS, 3), np.nan)
    pres = np.zeros((T, N_JOINTS), bool)
    scored = data.gt_stamp >= start_ns
    if not len(ot):
        return TrackOutput(est, pres, scored, int(scored.sum()), 0.0)
    if len(ot) > 1:
        idx = np.clip(np.searchsorted(ot, data.gt_stamp), 1, len(ot) - 1)
        left = ot[idx - 1]
        idx = np.where(np.abs(data.gt_stamp - left) <= np.abs(ot[idx] - data.gt_stamp), idx - 1, idx)
    else:
        idx = np.zeros(T, int)
    near = np.abs(ot[idx] - data.gt_stamp) <= int(0.5e9 / data.fps)
    for i in np.nonzero(near & scored)[0]:
        est[i] = outs_j[idx[i]]
        pres[i] = outs_p[idx[i]]
    return TrackOutput(est, pres, scored, int((~near & scored).sum()), 0.0)
