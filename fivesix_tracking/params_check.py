"""The whole params file checked once, before any node starts (``fivesix launch``).

Each node checks its own parameters at start-up and names the key it rejects; but a graph of
seven processes then prints the same error seven times, seconds apart, after the ones that were
fine had started (issue 15: 4.5-7.6 s). :func:`check_params_file` reads the file once and
returns every problem it can see without starting a node: the YAML's shape, the camera table
(:func:`~fivesix_tracking.config.load_cameras`), the tracker's profile and its values
(``TrackerConfig``), and the settings that would defeat the protective envelope (a zero hand
speed, a negative margin: :func:`~fivesix_tracking.failsafe.check_envelope_params`) or its
fail-safe (:class:`~fivesix_tracking.failsafe.FailSafeConfig`). The nodes still check what only
they know (the parameters' ROS types, files they open).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from .config import ConfigError, load_cameras
from .failsafe import FailSafeConfig, FailSafeConfigError, check_envelope_params

#: the tracker node's parameters that are not TrackerConfig fields (nodes/tracker_node.py PARAMS)
TRACKER_NODE_KEYS = frozenset({
    "workcell_frame", "body_config", "body", "profile", "prediction_horizon", "max_speed", "envelope_k_sigma",
    "envelope_body_margin", "envelope_hand_length", "envelope_missing", "max_latency", "max_future",
    "stale_after", "status_rate", "expected_input_publishers", "joint_radius", "min_person_points",
    "input_timeout", "collision_objects", "collision_prefix", "diagnostics_period", "log_throttle",
    "use_sim_time", "motion_noise"})


def _block(doc: dict, node: str) -> dict:
    entry = doc.get(node)
    if isinstance(entry, dict) and isinstance(entry.get("ros__parameters"), dict):
        return entry["ros__parameters"]
    return {}


def check_params_file(path: str | Path) -> list[str]:
    """Every problem found in the params file at ``path``, one line each naming the key (empty:
    none found)."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        return [f"params file {path}: {exc.strerror or exc}"]
    except yaml.YAMLError as exc:
        return [f"params file {path} is not valid YAML: {' '.join(str(exc).split())}"]
    if not isinstance(doc, dict):
        return [f"params file {path}: expected node blocks (name: {{ros__parameters: ...}})"]
    problems: list[str] = []
    if "/**" in doc:
        try:
            load_cameras(path)
        except ConfigError as exc:
            problems.append(str(exc))
    problems += _segmenter_problems(path, doc)
    tracker = _block(doc, "tracker")
    if tracker:
        problems += [f"{path}: tracker: {p}" for p in check_envelope_params(tracker)]
        try:
            FailSafeConfig(**{k: v for k, v in (("max_age", tracker.get("max_latency")),
                                                ("max_future", tracker.get("max_future")),
                                                ("stale_after", tracker.get("stale_after")),
                                                ("input_timeout", tracker.get("input_timeout")),
                                                ("max_speed", tracker.get("max_speed"))) if v is not None})
        except (FailSafeConfigError, TypeError) as exc:
            problems.append(f"{path}: tracker fail-safe settings: {exc}")
        problems += _tracker_config_problems(path, tracker)
    return problems


def _segmenter_problems(path: Path, doc: dict) -> list[str]:
    """``segmenter.transport`` in the shared block and in every ``segmenter_<camera>`` block."""
    from .bag.layout import TRANSPORTS

    out = []
    for node in ["/**"] + sorted(k for k in doc if isinstance(k, str) and k.startswith("segmenter_")):
        seg = _block(doc, node).get("segmenter")
        value = seg.get("transport") if isinstance(seg, dict) else None
        if value is not None and value not in TRANSPORTS:
            out.append(f"{path}: {node}: parameter 'segmenter.transport': expected raw or compressed, got {value!r}")
    return out


def _tracker_config_problems(path: Path, tracker: dict[str, Any]) -> list[str]:
    from .tracker import TrackerConfig, TrackerConfigError

    values = {k: v for k, v in tracker.items() if k not in TRACKER_NODE_KEYS or k in ("profile", "motion_noise")}
    try:
        TrackerConfig.from_params(values)
    except TrackerConfigError as exc:
        return [f"{path}: tracker: {exc}"]
    except (TypeError, ValueError) as exc:
        return [f"{path}: tracker: {exc}"]
    return []
