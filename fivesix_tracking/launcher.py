"""``fivesix launch``: start the node graph without ``ros2 launch`` (not on PyPI).

The graph is data: :data:`NODES` lists every node as a :class:`NodeSpec`. A source (the
synthetic workcell or the bag player) is chosen on the command line; the algorithm nodes are
started when their module ``fivesix_tracking.nodes.<module>`` exists, with one log line
naming each that does not exist yet. :func:`graph_plan` turns a source, a bag and a params file
into the run (nodes, per-node parameters, environment); ``launch/workcell.launch.py`` runs the
same plan, so ``ros2 launch`` and ``fivesix launch`` start the same graph.

By default every node runs in its own process (``python -m fivesix_tracking.nodes.<module>
--ros-args -r __node:=<name> --params-file F [-p k:=v]``), the layout ROS_NOTES measured best
(one SingleThreadedExecutor per process). The children get:

* ``FASTRTPS_DEFAULT_PROFILES_FILE`` = the shipped ``config/fastdds_shm.xml`` (64 MB
  shared-memory segment), unless a profile is already set;
* ``MALLOC_MMAP_THRESHOLD_`` / ``MALLOC_TRIM_THRESHOLD_`` (16 MB / 128 MB), unless set;
* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless set, and ``ROS_DOMAIN_ID`` from
  ``--domain``.

Each child runs in its own session (a terminal's Ctrl-C reaches only the launcher, which
forwards it once) and gets SIGTERM if the launcher dies. SIGINT or SIGTERM to the launcher is
forwarded to every child; children still running after ``stop_timeout`` get SIGKILL (their
Fast DDS shared-memory files are then removed). The launcher exits 0 when every child's last
run ended with 0, else 1. A child that exits on its own is named in a ``[launch]`` line that
says what happens (:mod:`~fivesix_tracking.supervision`): a segmenter, fusion or the tracker is
restarted after a backoff (1, 2, 4, 8 s), at most 5 times in 60 s (never after a start-up error,
exit code 2: the graph stops); a segmenter out of restarts
is left down and the graph goes on without that camera, fusion or the tracker out of restarts
stops the graph (exit 1); a source that finished (exit 0, e.g. the player at the end of its bag)
ends the run normally, a source that failed ends it with 1.

``--single-process`` runs all nodes in this process on one SingleThreadedExecutor instead.
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import importlib
import importlib.util
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from .hosts import HOSTS_PROFILE, HostsError, check_role, host_env, in_role, profile_warning
from .params_check import check_params_file as params_problems
from .shipped import shipped_file
from .supervision import Supervisor

PACKAGE = "fivesix_tracking"
NODES_PACKAGE = f"{PACKAGE}.nodes"
DEFAULT_CAMERAS: tuple[str, ...] = ("kinect2_1", "kinect2_2", "kinect2_3", "kinect2_4")
SOURCES = ("synthetic", "bag", "live")
#: the segmenters' image transport: ``auto`` (for a bag, from its topics; else the params file's,
#: raw unless set), or every segmenter ``raw`` / ``compressed`` (fivesix_tracking.bag.layout)
TRANSPORT_CHOICES = ("auto", "raw", "compressed")
MALLOC_ENV = {"MALLOC_MMAP_THRESHOLD_": str(16 << 20), "MALLOC_TRIM_THRESHOLD_": str(128 << 20)}
PROFILE_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
PR_SET_PDEATHSIG = 1


class LaunchError(RuntimeError):
    """The graph cannot be started (bad arguments, nothing to launch); the text says why."""


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph.

    Args:
        name: the ROS node name (per camera: ``<name>_<camera>``).
        module: ``fivesix_tracking.nodes.<module>``, which has ``main(argv)`` and
            ``make_node(context=, cli_args=)``; also the console script's name.
        source: ``"synthetic"`` or ``"bag"`` for a source (started only for that source),
            ``None`` for an algorithm node (started with every source).
        per_camera: one instance per camera, with ``-p camera:=<camera>``.
        params: extra ``-p`` parameters.
    """

    name: str
    module: str
    source: str | None = None
    per_camera: bool = False
    params: tuple[tuple[str, str], ...] = ()

    @property
    def module_path(self) -> str:
        """The node's module, ``fivesix_tracking.nodes.<module>``."""
        return f"{NODES_PACKAGE}.{self.module}"

    def available(self) -> bool:
        """Whether the node's module exists (algorithm nodes are added as they are written)."""
        try:
            return importlib.util.find_spec(self.module_path) is not None
        except ModuleNotFoundError:
            return False


#: The node graph (DESIGN, "Node graph and topics"). A new node is one line here.
NODES: tuple[NodeSpec, ...] = (
    NodeSpec("synthetic_workcell", "synthetic_workcell_node", source="synthetic"),
    NodeSpec("player", "player_node", source="bag"),
    NodeSpec("segmenter", "segmenter_node", per_camera=True),
    NodeSpec("fusion", "fusion_node"),
    NodeSpec("tracker", "tracker_node"),
)


@dataclass(frozen=True)
class NodeInstance:
    """One node to start: its spec, ROS name and its own parameters (typed values: str, bool,
    int, float or a list of one of them), which beat the params file's."""

    spec: NodeSpec
    name: str
    params: tuple[tuple[str, Any], ...] = field(default=())

    def ros_args(self, params_file: Path | None) -> list[str]:
        """``--ros-args -r __node:=NAME [--params-file F] [-p NAME:k:=v ...]``: each ``-p``
        names the node, or a value in the params file's block of that node would beat it
        (rcl applies ``/**`` values, which an unnamed ``-p`` is, before the node's own)."""
        args = ["--ros-args", "-r", f"__node:={self.name}"]
        if params_file is not None:
            args += ["--params-file", str(params_file)]
        for k, v in self.params:
            args += ["-p", f"{self.name}:{k}:={ros_value(v)}"]
        return args

    def command(self, params_file: Path | None) -> list[str]:
        """The command line that starts this node as a process of its own."""
        return [sys.executable, "-m", self.spec.module_path, *self.ros_args(params_file)]


def ros_value(value: Any) -> str:
    """A typed parameter value as the text of ``-p name:=value`` (rcl parses it as YAML): a
    string stays a string (quoted), a bool is ``true``/``false``, a list is ``[a, b]``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(ros_value(v) for v in value) + "]"
    return yaml_str(str(value))


def yaml_str(text: str) -> str:
    """A ``-p name:=value`` value that rcl's YAML parser reads back as this exact string."""
    return "'" + text.replace("'", "''") + "'"


def log(text: str) -> None:
    """One ``[launch]`` line on stderr."""
    print(f"[launch] {text}", file=sys.stderr, flush=True)


_launch_log = log  # ProcessGraph's default (its ``log`` argument shadows the name)


# ------------------------------------------------------------------------------ planning
def resolve_bag(path: str | os.PathLike) -> Path:
    """The rosbag2 directory of ``path``: itself, or ``path/bag`` for a ``fivesix synth`` output
    directory. (A missing path is returned as is; the player reports it.)"""
    p = Path(path)
    if not (p / "metadata.yaml").exists() and (p / "bag" / "metadata.yaml").exists():
        return p / "bag"
    return p


def default_params_file(bag: Path | None = None) -> Path | None:
    """The ``workcell.yaml`` beside a synth bag, else the shipped ``config/workcell.yaml``."""
    if bag is not None and (bag.parent / "workcell.yaml").is_file():
        return bag.parent / "workcell.yaml"
    return shipped_file("config/workcell.yaml")


def check_params_file(path: Path) -> None:
    """Raises LaunchError unless ``path`` is a readable YAML mapping."""
    import yaml

    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise LaunchError(f"params file {path}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise LaunchError(f"params file {path} is not valid YAML: {' '.join(str(exc).split())}") from None
    if not isinstance(doc, dict):
        raise LaunchError(f"params file {path}: expected node blocks (name: {{ros__parameters: ...}})")


def _camera_table(params_file: Path | None, key: str) -> list[str]:
    """``key`` (``name``, ``base_name``) of every camera of a params file's table, else
    :data:`DEFAULT_CAMERAS` (no file, or a table the nodes will reject with the reason)."""
    if params_file is not None:
        from .config import ConfigError, load_cameras

        try:
            return [getattr(c, key) for c in load_cameras(params_file)]
        except ConfigError:
            pass
    return list(DEFAULT_CAMERAS)


def cameras_of(params_file: Path | None) -> list[str]:
    """Camera names from a params file's camera table, else :data:`DEFAULT_CAMERAS`."""
    return _camera_table(params_file, "name")


def _base_names(params_file: Path | None) -> list[str]:
    return _camera_table(params_file, "base_name")


def _tracker_sets_body(params_file: Path | None) -> bool:
    """Whether a params file's ``tracker`` block gives the subject's body (``body_config`` or
    any ``body.*``); an unreadable file counts as not (the nodes report it)."""
    if params_file is None:
        return False
    import yaml

    try:
        doc = yaml.safe_load(params_file.read_text()) or {}
        tracker = (doc.get("tracker") or doc.get("/tracker") or {}).get("ros__parameters") or {}
    except (OSError, yaml.YAMLError, AttributeError):
        return False
    body = tracker.get("body")
    return bool(tracker.get("body_config")) or (isinstance(body, dict) and any(body.values()))


def bag_transports(bag: Path) -> dict[str, str]:
    """Per camera base name, the image transport of the bag's camera images (raw Images, or
    image_transport's compressed topics: :func:`~fivesix_tracking.bag.layout.camera_transports`);
    ``{}`` for a bag that cannot be read (the player reports it)."""
    from .bag.layout import camera_transports
    from .bag.reader import BagReadError, topics

    try:
        return camera_transports(topics(bag))
    except BagReadError:
        return {}


def transport_params(transport: str, params_file: Path | None, bag: Path | None
                     ) -> dict[str, list[tuple[str, Any]]]:
    """The ``segmenter.transport`` of each segmenter instance (``segmenter_<camera>``) for
    ``transport`` (:data:`TRANSPORT_CHOICES`): ``auto`` takes each camera's from the bag's topics
    (nothing without a bag: the params file decides).

    Raises:
        LaunchError: an unknown transport, or one the bag does not hold for a camera.
    """
    if transport not in TRANSPORT_CHOICES:
        raise LaunchError(f"unknown transport {transport!r} (one of {', '.join(TRANSPORT_CHOICES)})")
    found = bag_transports(bag) if bag is not None else {}
    out: dict[str, list[tuple[str, Any]]] = {}
    for name, base in zip(cameras_of(params_file), _base_names(params_file)):
        have = found.get(base)
        if transport != "auto" and have is not None and have != transport:
            raise LaunchError(f"transport {transport}: the bag {bag} holds {base}'s images {have} "
                              f"(leave transport auto to read them so)")
        value = have if transport == "auto" else transport
        if value is not None:
            out[f"segmenter_{name}"] = [("segmenter.transport", value)]
    return out


def bag_params(bag: Path, params_file: Path | None, role: str = "all") -> dict[str, list[tuple[str, Any]]]:
    """Per node (spec name, ``"*"`` = every node) the parameters a bag replay needs: the bag's
    time on ``/clock`` and ``use_sim_time`` everywhere (latency and prediction against the
    recorded stamps, not today's clock: a year-old stamp against the wall clock is clamped to
    the tracker's ``max_latency``), the player waiting for every segmenter's camera_info before
    it plays (else the first second is lost to discovery) and, when this host runs the whole
    graph (``role`` all), for fusion's and the tracker's inputs to be subscribed too (a tracker
    still starting on a loaded machine missed a whole short bag), and, for a ``fivesix synth``
    directory (a ``body.yaml`` beside the bag) replayed with its own ``workcell.yaml`` or with a
    params file that gives no body, the tracker's ``body_config`` from that ``body.yaml`` (the
    seed profile needs one)."""
    infos = [f"/{b}/sd/camera_info" for b in _base_names(params_file)]  # every segmenter takes its camera_info
    out: dict[str, list[tuple[str, Any]]] = {
        "*": [("use_sim_time", True)],
        "player": [("publish_clock", True), ("wait_for_subscribers", 1), ("wait_topics", infos)]}
    if role == "all":  # fusion takes every camera's person cloud, the tracker the fused one
        downstream = [f"/{b}/person/points" for b in _base_names(params_file)] + ["/fivesix/person/points"]
        out["player"].append(("wait_downstream", downstream))
        # a subscription in the graph is not yet fusion's publisher matched to the tracker (the
        # player cannot see that pair): a second for their discovery, or the bag's first frames
        # go untracked (first joints 0.65 s into a 12-frame bag in one fresh-clone run)
        out["player"].append(("delay", 1.0))
    body = bag.parent / "body.yaml"
    own = params_file is not None and params_file.resolve() == (bag.parent / "workcell.yaml").resolve()
    if body.is_file() and (own or not _tracker_sets_body(params_file)):
        out["tracker"] = [("body_config", str(body))]
    return out


def plan(source: str, *, bag: Path | None = None, cameras: Sequence[str] = DEFAULT_CAMERAS,
         nodes: Sequence[NodeSpec] = NODES, quiet: bool = False,
         extra: dict[str, list[tuple[str, Any]]] | None = None) -> list[NodeInstance]:
    """The node instances to start for ``source`` (``synthetic``, ``bag`` or ``live``);
    ``extra``: more parameters per node spec name (``"*"``: for every node), or for one
    instance of a per-camera node (``<spec name>_<camera>``).

    Raises:
        LaunchError: unknown source, ``bag`` source without a bag, or nothing to start.
    """
    if source not in SOURCES:
        raise LaunchError(f"unknown source {source!r} (one of {', '.join(SOURCES)})")
    if source == "bag" and bag is None:
        raise LaunchError("the bag source needs a bag directory")
    out: list[NodeInstance] = []
    for spec in nodes:
        if spec.source is not None and spec.source != source:
            continue
        if not spec.available():
            if not quiet:
                log(f"{spec.name}: module {spec.module_path} does not exist yet; not started")
            continue
        params = list(spec.params)
        if spec.source == "bag":
            params.append(("bag", str(bag)))
        params += (extra or {}).get("*", []) + (extra or {}).get(spec.name, [])
        if spec.per_camera:
            for cam in cameras:
                own = (extra or {}).get(f"{spec.name}_{cam}", [])
                out.append(NodeInstance(spec, f"{spec.name}_{cam}", tuple(params + own + [("camera", cam)])))
        else:
            out.append(NodeInstance(spec, spec.name, tuple(params)))
    if not out:
        raise LaunchError(f"nothing to launch for source {source!r}: give --synthetic or --bag DIR")
    return out


@dataclass(frozen=True)
class GraphPlan:
    """Everything about one run of the graph, for ``fivesix launch`` and
    ``launch/workcell.launch.py`` alike (one source of truth): the nodes with their own
    parameters, the params file every node reads, the environment the node processes get.

    The run's rules, which both launchers follow: every node is its own process; a node that
    exits on its own is restarted or stops the graph as :mod:`~fivesix_tracking.supervision`
    says (segmenters, fusion and the tracker restarted after a backoff, a bounded number of
    times; a source that finished, exit 0, e.g. the player at the end of its bag, is a normal
    end, a source that failed a failure); SIGINT or SIGTERM stops every node (they end within
    :data:`STOP_GRACE_S`).
    """

    source: str
    bag: Path | None
    params_file: Path | None
    instances: tuple[NodeInstance, ...]
    env: dict[str, str]

    def summary(self) -> list[str]:
        """Lines saying what runs (the launchers log them)."""
        lines = [f"params file {self.params_file}" if self.params_file is not None
                 else "no params file (no --params-file, no config/workcell.yaml): node defaults"]
        if self.bag is not None:
            lines.append(f"bag {self.bag}")
        lines.append("environment " + " ".join(f"{k}={v}" for k, v in sorted(self.env.items())))
        return lines


#: seconds a node needs at most to stop cleanly after SIGINT/SIGTERM (nodes/runtime.py)
STOP_GRACE_S = 3.0


def graph_plan(source: str, *, bag: str | os.PathLike | None = None,
               params_file: str | os.PathLike | None = None, base_env: dict[str, str] | None = None,
               quiet: bool = False, role: str = "all", peers: Sequence[str] = (),
               transport: str = "auto") -> GraphPlan:
    """The plan of a run (see :class:`GraphPlan`).

    Args:
        source: ``synthetic``, ``bag`` or ``live``.
        bag: a rosbag2 directory or a ``fivesix synth`` output directory (its ``bag/``).
        params_file: every node's params file; None: the ``workcell.yaml`` beside a synth
            bag, else the shipped ``config/workcell.yaml``.
        base_env: the environment the node processes inherit (default ``os.environ``): only
            what it lacks goes into :attr:`GraphPlan.env`.
        quiet: no log line for nodes whose module does not exist.
        role: the nodes of one host of a graph over hosts (:mod:`~fivesix_tracking.hosts`:
            ``cameras``: the source and the segmenters; ``robot``: fusion and the tracker;
            ``all``); a split role or ``peers`` (the other hosts' addresses) also sets the
            discovery range ``SUBNET``, ``ROS_STATIC_PEERS`` and the cross-host Fast DDS profile
            where the environment has none.
        transport: the segmenters' image transport (:data:`TRANSPORT_CHOICES`): ``auto`` reads
            a bag's layout from its topics (raw Images or image_transport's compressed ones,
            per camera) and leaves a live source to the params file; ``raw`` / ``compressed``
            for every segmenter.

    Raises:
        LaunchError: unknown source, role or transport, a transport the bag does not hold,
            ``bag`` source without a bag, an unreadable params
            file or one with values the nodes would refuse (every problem, once, before any node
            starts: :mod:`~fivesix_tracking.params_check`), nothing to launch.
    """
    try:
        check_role(role)
    except HostsError as exc:
        raise LaunchError(str(exc)) from None
    if source not in SOURCES:
        raise LaunchError(f"unknown source {source!r} (one of {', '.join(SOURCES)})")
    bag_path = resolve_bag(bag) if bag not in (None, "") and source == "bag" else None
    if source == "bag" and bag_path is None:
        raise LaunchError("the bag source needs a bag directory (a rosbag2 directory or a `fivesix synth` output)")
    pf = Path(params_file) if params_file not in (None, "") else default_params_file(bag_path)
    if pf is not None:
        check_params_file(pf)
        problems = params_problems(pf)
        if problems:
            raise LaunchError("the params file would not start the graph:\n  " + "\n  ".join(problems))
    if source == "synthetic" and transport == "compressed":
        raise LaunchError("transport compressed: the synthetic workcell publishes raw images (use a bag written "
                          "with `fivesix synth --compressed`, or live drivers)")
    extra = bag_params(bag_path, pf, role) if bag_path is not None else {}
    extra.update(transport_params(transport, pf, bag_path))
    instances = [i for i in plan(source, bag=bag_path, cameras=cameras_of(pf), extra=extra, quiet=quiet)
                 if in_role(role, i.spec.name)]
    if not instances:
        raise LaunchError(f"nothing to launch for source {source!r} on role {role!r}")
    base = dict(os.environ if base_env is None else base_env)
    hosts_profile = shipped_file(HOSTS_PROFILE)
    warning = profile_warning(base, role, list(peers), str(hosts_profile) if hosts_profile else None)
    if warning is not None and not quiet:
        log(f"warning: {warning}")
    full = graph_env(host_env(base, role, list(peers), str(hosts_profile) if hosts_profile else None))
    env = {k: v for k, v in full.items() if base.get(k) != v}
    return GraphPlan(source, bag_path, pf, tuple(instances), env)


def graph_env(base: dict[str, str] | None = None, domain: int | None = None) -> dict[str, str]:
    """The environment of the graph's processes (see the module docstring)."""
    env = dict(os.environ if base is None else base)
    if PROFILE_ENV not in env and "FASTDDS_DEFAULT_PROFILES_FILE" not in env:
        profile = _shipped_profile()
        if profile is not None:
            env[PROFILE_ENV] = str(profile)
    for k, v in MALLOC_ENV.items():
        env.setdefault(k, v)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _shipped_profile() -> Path | None:
    return shipped_file("config/fastdds_shm.xml")


# ------------------------------------------------------------------------------ /dev/shm
def clean_stale_shm(min_age_s: float = 5.0, shm_dir: str | os.PathLike = "/dev/shm") -> list[str]:
    """Remove Fast DDS shared-memory files whose owner is dead; returns the names removed.

    A segment or port ``fastrtps_X`` has a lock file ``fastrtps_X_el`` that its live owner holds
    with ``flock``; when the lock can be taken the owner is gone (a SIGKILLed process leaves its
    files, 70 MB a segment with our profile). Files younger than ``min_age_s`` are left alone: a
    starting process may not have locked them yet.
    """
    removed: list[str] = []
    d = Path(shm_dir)
    try:
        locks = sorted(d.glob("fastrtps_*_el"))
    except OSError:
        return removed
    now = time.time()
    for lock in locks:
        base = lock.name[: -len("_el")]
        try:
            if now - lock.stat().st_mtime < min_age_s:
                continue
            fd = os.open(lock, os.O_RDONLY)
        except OSError:
            continue
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                continue  # held: the owner is alive
            for name in (base, f"sem.{base}_mutex", lock.name):
                try:
                    (d / name).unlink()
                    removed.append(name)
                except FileNotFoundError:
                    pass
                except OSError:
                    pass
        finally:
            os.close(fd)
    # a port whose listener is gone can lose its lock file and stay behind (52 KB each)
    for port in sorted(d.glob("fastrtps_port*")):
        if port.name.endswith("_el") or (d / f"{port.name}_el").exists():
            continue
        try:
            if now - port.stat().st_mtime < min_age_s:
                continue
            port.unlink()
            removed.append(port.name)
            (d / f"sem.{port.name}_mutex").unlink(missing_ok=True)
        except OSError:
            pass
    return removed


# ------------------------------------------------------------------------------ processes
def _child_setup() -> None:  # pragma: no cover - runs in the child between fork and exec
    try:
        ctypes.CDLL("libc.so.6").prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        pass
    # blocked (the mask survives exec) until the node's handlers are in (nodes/stopping.py
    # unblocks them): a stop in the interpreter's first moments waits for them, pending,
    # instead of killing the node half-started
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})


class ProcessGraph:
    """The graph as child processes (see the module docstring).

    :meth:`run` is ``fivesix launch``: :meth:`start`, wait for a signal or a child's exit,
    :meth:`stop`. A caller with its own loop (``fivesix demo``) uses the steps: ``with
    graph.signals():`` (SIGINT/SIGTERM set :attr:`signalled`), :meth:`start`, :meth:`exited`
    in its loop, :meth:`stop`. With ``log_dir`` each child's stdout and stderr go to
    ``<log_dir>/<name>.log`` (:meth:`tail` reads its last lines) instead of this terminal;
    ``log`` replaces the ``[launch]`` lines on stderr.
    """

    def __init__(self, instances: Sequence[NodeInstance], params_file: Path | None,
                 env: dict[str, str], stop_timeout: float = 10.0, *,
                 log_dir: str | os.PathLike | None = None, log: Callable[[str], None] | None = None) -> None:
        self.instances = list(instances)
        self.params_file = params_file
        self.env = env
        self.stop_timeout = stop_timeout
        self.log_dir = Path(log_dir) if log_dir is not None else None
        self.log = log if log is not None else _launch_log
        self.procs: list[tuple[NodeInstance, subprocess.Popen]] = []
        self.log_paths: dict[str, Path] = {}
        self._files: list[Any] = []
        self._signal: int | None = None
        self._signals = 0
        self.supervisor = Supervisor()  # restarts (run() only; a caller of exited() decides itself)
        self.given_up: set[int] = set()  # indices in procs of nodes left down, out of restarts

    def _on_signal(self, signum: int, _frame: Any) -> None:
        self._signal = signum
        self._signals += 1
        if self._signals > 1:  # a second signal: do not wait for the children's clean stop
            for _, p in self.procs:
                if p.poll() is None:
                    p.send_signal(signal.SIGTERM)

    @property
    def signalled(self) -> int | None:
        """The first SIGINT / SIGTERM received while :meth:`signals` was active, else None."""
        return self._signal

    @contextlib.contextmanager
    def signals(self) -> Iterator[None]:
        """SIGINT and SIGTERM to this process stop the graph (a second one: SIGTERM at once)."""
        previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield
        finally:
            for s, h in previous.items():
                signal.signal(s, h)

    def run(self) -> int:
        """Start every node, wait until a signal or a child's exit, stop all; the exit code."""
        with self.signals():
            self.start()
            failed = self._watch()
            failed |= self.stop()
            return 1 if failed else 0

    def start(self, instances: Sequence[NodeInstance] | None = None) -> None:
        """Start every node, or those of ``instances`` (of this graph, not yet started), in
        order; none after a signal. Raises OSError if one cannot be spawned (the ones already
        started are stopped)."""
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        started = {id(inst) for inst, _ in self.procs}
        for inst in self.instances if instances is None else instances:
            if id(inst) in started:
                continue
            if self._signal is not None:
                break
            try:
                p = self._spawn(inst)
            except OSError:
                self.stop()
                raise
            self.procs.append((inst, p))
            self.log(f"started {inst.name} (pid {p.pid}): python -m {inst.spec.module_path} "
                     f"{' '.join(inst.command(self.params_file)[3:])}")

    def _spawn(self, inst: NodeInstance, again: bool = False) -> subprocess.Popen:
        """One node's process (``again``: a restart, its log appended to)."""
        out: Any = None
        if self.log_dir is not None:
            path = self.log_dir / f"{inst.name}.log"
            out = open(path, "ab" if again else "wb")
            self._files.append(out)
            self.log_paths[inst.name] = path
        return subprocess.Popen(inst.command(self.params_file), env=self.env, stdin=subprocess.DEVNULL, stdout=out,
                                stderr=subprocess.STDOUT if out is not None else None,
                                start_new_session=True, preexec_fn=_child_setup)

    def exited(self) -> tuple[NodeInstance, int] | None:
        """The first child (in start order) that has ended, with its exit code; else None."""
        for inst, p in self.procs:
            code = p.poll()
            if code is not None:
                return inst, code
        return None

    def tail(self, name: str, lines: int = 15) -> list[str]:
        """The last ``lines`` non-empty lines a child wrote (with ``log_dir``; else [])."""
        path = self.log_paths.get(name)
        if path is None:
            return []
        for f in self._files:
            try:
                f.flush()
            except (OSError, ValueError):
                pass
        try:
            text = path.read_text(errors="replace")
        except OSError:
            return []
        return [ln for ln in text.splitlines() if ln.strip()][-lines:]

    def _watch(self) -> bool:
        """Until a signal or an exit that ends the graph; True when the graph failed.

        A node that exits on its own is handled by :mod:`~fivesix_tracking.supervision`'s policy,
        each step one ``[launch]`` line naming the node: a segmenter, fusion or the tracker is
        restarted after a backoff (a segmenter out of restarts is left down and the graph goes
        on; fusion or the tracker out of restarts stops it); a source's exit ends the run."""
        pending: dict[int, float] = {}  # index in self.procs -> when to restart it (monotonic s)
        while self._signal is None:
            now = time.monotonic()
            for i, (inst, p) in enumerate(self.procs):
                code = p.poll()
                if code is None or i in pending or i in self.given_up:
                    continue
                d = self.supervisor.on_exit(inst.name, inst.spec.name, code, now)
                self.log(d.text)
                if code < 0:  # killed: its Fast DDS shared-memory files stay behind (ROS_NOTES)
                    clean_stale_shm()
                if d.action == "stop":
                    return d.failed
                if d.action == "give_up":
                    self.given_up.add(i)
                else:
                    pending[i] = now + d.delay_s
            for i, at in list(pending.items()):
                if now < at or self._signal is not None:
                    continue
                del pending[i]
                inst = self.procs[i][0]
                try:
                    p = self._spawn(inst, again=True)
                except OSError as exc:
                    self.log(f"{inst.name} could not be restarted ({exc}); stopping the graph")
                    return True
                self.procs[i] = (inst, p)
                self.log(f"restarted {inst.name} (pid {p.pid}; restart {self.supervisor.restarts.get(inst.name, 0)})")
            time.sleep(0.1)
        self.log(f"{signal.Signals(self._signal).name}: stopping the graph")
        return False

    def stop(self) -> bool:
        """Forward the stop signal, wait, escalate; True when a child failed or was killed."""
        # the user's signal, forwarded; when a child failed, SIGTERM: a node still importing (no
        # handler yet) then ends quietly instead of with a KeyboardInterrupt traceback
        sig = self._signal if self._signal in (signal.SIGINT, signal.SIGTERM) else signal.SIGTERM
        for _, p in self.procs:
            if p.poll() is None:
                p.send_signal(sig)
        deadline = time.monotonic() + self.stop_timeout
        while time.monotonic() < deadline and any(p.poll() is None for _, p in self.procs):
            time.sleep(0.05)
        failed = False
        killed = False
        for inst, p in self.procs:
            if p.poll() is None:
                self.log(f"{inst.name} did not stop within {self.stop_timeout:g} s: SIGKILL")
                p.kill()
                p.wait()
                killed = failed = True
            elif p.returncode != 0:
                self.log(f"{inst.name} ended with code {p.returncode}")
                failed = True
        if killed:
            clean_stale_shm(min_age_s=0.0)
        for f in self._files:
            try:
                f.close()
            except OSError:
                pass
        return failed



def run_single_process(instances: Sequence[NodeInstance], params_file: Path | None,
                       domain: int | None = None) -> int:
    """Every node in this process, one context, one SingleThreadedExecutor."""
    for k, v in graph_env(domain=domain).items():
        if k not in MALLOC_ENV:  # glibc reads these at start only: runtime applies mallopt instead
            os.environ.setdefault(k, v)
    from .nodes.runtime import run_nodes

    factories = []
    for inst in instances:
        module = importlib.import_module(inst.spec.module_path)
        cli = inst.ros_args(None)
        factories.append(partial(module.make_node, cli_args=cli))
        log(f"in-process {inst.name}: {' '.join(cli[1:])}")
    argv = ["fivesix-launch"]
    if params_file is not None:
        argv += ["--ros-args", "--params-file", str(params_file)]
    return run_nodes(factories, argv, domain_id=domain, name="launch")


def launch(source: str, *, bag: str | os.PathLike | None = None,
           params_file: str | os.PathLike | None = None, single_process: bool = False,
           domain: int | None = None, stop_timeout: float = 10.0, role: str = "all",
           peers: Sequence[str] = (), transport: str = "auto") -> int:
    """Start the graph for ``source``; returns the exit code (see the module docstring).

    Raises:
        LaunchError: bad arguments or nothing to launch.
    """
    if domain is not None and not 0 <= domain <= 232:
        raise LaunchError(f"--domain {domain}: a ROS domain is 0-232 (101 at most with many processes)")
    gp = graph_plan(source, bag=bag, params_file=params_file, role=role, peers=peers, transport=transport)
    for line in gp.summary()[:-1]:
        log(line)
    if single_process:
        return run_single_process(gp.instances, gp.params_file, domain)
    env = {**os.environ, **gp.env}
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    log(f"domain {env.get('ROS_DOMAIN_ID', '0')}, discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}, "
        f"Fast DDS profile {env.get(PROFILE_ENV, env.get('FASTDDS_DEFAULT_PROFILES_FILE', 'default'))}")
    return ProcessGraph(gp.instances, gp.params_file, env, stop_timeout).run()
