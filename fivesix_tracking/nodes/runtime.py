"""How a fivesix node process starts, runs and stops (shared/ROS_NOTES.md).

:func:`run_node` is the entry of every node's ``main``::

    def main(argv: list[str] | None = None) -> int:
        return run_node(PlayerNode, argv)

It prepares the process (:func:`configure_process`: malloc tuning through ``mallopt``, a
writable ``ROS_LOG_DIR``, the shipped Fast DDS profile), initialises rclpy on an explicit
:class:`~rclpy.context.Context` with the command line (so ``--ros-args --params-file F -p k:=v
-r __node:=name`` work as with ``ros2 run``), builds the node(s), and spins one
``SingleThreadedExecutor`` (``MultiThreadedExecutor`` collapses on point clouds here) until:

* SIGINT or SIGTERM at any moment (:mod:`.stopping`: during start-up and warm-up too): clean
  stop, exit code 0, no traceback, within :data:`.stopping.GRACE_S`;
* a node calls :meth:`FivesixNode.request_exit` (e.g. the player reached the end of its bag):
  that code;
* a start-up error of a known kind (:data:`EXPECTED_ERRORS`: a bad parameter, a missing bag, a
  params-file that does not parse): one line ``[name] error: ...`` on stderr, exit code 2.

Nodes subclass :class:`FivesixNode`, declare their parameters with :class:`Param` (type and
description in the descriptor, validated with a one-line error naming the parameter), and stop
their own threads in :meth:`FivesixNode.stop`.
"""

from __future__ import annotations

import ctypes
import difflib
import os
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable, Iterable, Sequence

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from ..bag.reader import BagReadError
from ..config import ConfigError
from ..shipped import shipped_file
from . import stopping
from .msgs import MessageError

try:  # the pybind11 error type of rcl (bad --ros-args, unparsable params file, ...)
    from rclpy._rclpy_pybind11 import RCLError
except ImportError:  # pragma: no cover - rclpy layout differs
    RCLError = RuntimeError  # type: ignore[misc,assignment]

#: glibc mallopt parameters and the values ROS_NOTES measured (large messages at 30 Hz).
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
MALLOC_SETTINGS: dict[str, tuple[int, int]] = {
    "MALLOC_MMAP_THRESHOLD_": (M_MMAP_THRESHOLD, 16 << 20),
    "MALLOC_TRIM_THRESHOLD_": (M_TRIM_THRESHOLD, 128 << 20),
}
FASTDDS_PROFILE_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
FASTDDS_PROFILE = "config/fastdds_shm.xml"

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_START_ERROR = 2


class NodeError(RuntimeError):
    """A node cannot start or go on; the message says why in one line (names the parameter,
    file or topic)."""


class ParameterError(NodeError):
    """A parameter has the wrong type or an invalid value."""


#: Errors that end a node with one line and no traceback (anything else is a bug: traceback).
EXPECTED_ERRORS: tuple[type[BaseException], ...] = (
    NodeError,
    ConfigError,
    BagReadError,
    MessageError,
    ParameterException,
    RCLError,
    FileNotFoundError,
    PermissionError,
)


# ------------------------------------------------------------------------------ the process
def _writable_dir(path: str | os.PathLike) -> bool:
    try:
        Path(path).mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(path, os.W_OK | os.X_OK)


def configure_process() -> dict[str, str]:
    """Prepare this process for rclpy and large messages; returns what was applied.

    * glibc ``mallopt``: mmap threshold 16 MB, trim threshold 128 MB (it cuts the p99 latency of
      30 Hz clouds: measured in shared/ROS_NOTES.md), unless the ``MALLOC_*_`` variables already set them;
    * ``ROS_LOG_DIR``: a temporary folder when unset or unwritable (else ``rclpy.init`` fails);
    * ``FASTRTPS_DEFAULT_PROFILES_FILE``: the shipped 64 MB shared-memory profile, when neither
      it nor ``FASTDDS_DEFAULT_PROFILES_FILE`` is set.
    """
    applied: dict[str, str] = {}
    try:
        libc = ctypes.CDLL("libc.so.6")
        for env, (param, value) in MALLOC_SETTINGS.items():
            if env not in os.environ and libc.mallopt(param, value) == 1:
                applied[env] = str(value)
    except (OSError, AttributeError):  # not glibc
        pass
    log_dir = os.environ.get("ROS_LOG_DIR")
    if not log_dir or not _writable_dir(log_dir):
        fallback = Path(tempfile.gettempdir()) / f"fivesix_ros_log_{os.getuid()}"
        fallback.mkdir(parents=True, exist_ok=True)
        os.environ["ROS_LOG_DIR"] = applied["ROS_LOG_DIR"] = str(fallback)
    if FASTDDS_PROFILE_ENV not in os.environ and "FASTDDS_DEFAULT_PROFILES_FILE" not in os.environ:
        profile = shipped_file(FASTDDS_PROFILE)
        if profile is not None:
            os.environ[FASTDDS_PROFILE_ENV] = applied[FASTDDS_PROFILE_ENV] = str(profile)
    return applied


# ------------------------------------------------------------------------------ parameters
_TYPE_NAMES = {
    Parameter.Type.BOOL: "a bool",
    Parameter.Type.INTEGER: "an integer",
    Parameter.Type.DOUBLE: "a double",
    Parameter.Type.STRING: "a string",
    Parameter.Type.STRING_ARRAY: "a list of strings",
    Parameter.Type.DOUBLE_ARRAY: "a list of doubles",
    Parameter.Type.INTEGER_ARRAY: "a list of integers",
    Parameter.Type.BOOL_ARRAY: "a list of bools",
}


@dataclass(frozen=True)
class Param:
    """One declared parameter.

    Args:
        name: the parameter name.
        default: its default value; its type is the parameter's type unless ``type`` is given
            (needed for an empty list default).
        description: shown by ``ros2 param describe``.
        type: the parameter type when ``default`` does not tell (e.g. ``[]``).
        check: ``value -> bool``; a value failing it is a :class:`ParameterError`.
        expected: what ``check`` wants, in words (e.g. ``"a number > 0"``), for the error and
            the descriptor's ``additional_constraints``.
        read_only: set once at start-up (our nodes do not reconfigure at run time).
    """

    name: str
    default: Any
    description: str
    type: Parameter.Type | None = None
    check: Callable[[Any], bool] | None = None
    expected: str = ""
    read_only: bool = True

    @property
    def param_type(self) -> Parameter.Type:
        """The ROS parameter type: ``type`` when given, else that of ``default``."""
        if self.type is not None:
            return self.type
        return Parameter.Type.from_parameter_value(self.default)


def declare_params(node: Node, params: Iterable[Param]) -> SimpleNamespace:
    """Declare each parameter with a typed descriptor; return the values as attributes.

    An integer given for a double parameter (``-p rate:=2``) is accepted as that double.
    An unset list parameter declared with an empty default reads as ``[]``.

    Raises:
        ParameterError: a value of the wrong type or failing its check, naming the parameter,
            what was expected and what was given.
    """
    values: dict[str, Any] = {}
    for p in params:
        ptype = p.param_type
        desc = ParameterDescriptor(
            name=p.name,
            type=ptype.value,
            description=p.description,
            additional_constraints=p.expected,
            read_only=p.read_only,
        )
        empty_list = isinstance(p.default, (list, tuple)) and not p.default
        default: Any = ptype if empty_list else p.default
        try:
            value = node.declare_parameter(p.name, default, desc).value
        except InvalidParameterTypeException:
            override = getattr(node, "_parameter_overrides", {}).get(p.name)
            given = getattr(override, "value", "?")
            as_double = _ints_as_doubles(ptype, given)
            if as_double is not None:
                value = node.declare_parameter(p.name, as_double, desc, ignore_override=True).value
            else:
                raise ParameterError(
                    f"parameter '{p.name}': expected {_TYPE_NAMES.get(ptype, ptype.name)}, "
                    f"got {given!r}"
                ) from None
        if value is None and empty_list:
            value = []
        if isinstance(value, tuple) or (value is not None and type(value).__name__ == "array"):
            value = list(value)
        if p.check is not None and not p.check(value):
            raise ParameterError(
                f"parameter '{p.name}': expected {p.expected or 'a valid value'}, got {value!r}"
            )
        values[p.name] = value
    return SimpleNamespace(**values)


#: Parameters rclpy declares itself or that the ``/**`` block gives every node.
BUILTIN_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})
SHARED_PARAMETERS = frozenset({"workcell_frame", "cameras"})
#: Prefixes of parameters the ``/**`` block holds for other nodes (``segmenter.*``), and ROS's own.
SHARED_PREFIXES = ("segmenter.", "qos_overrides.")
CAMERA_KEYS = frozenset({"base_name", "translation", "rotation", "near", "segmentation"})


def reject_unknown_parameters(node: Any, own_prefixes: Iterable[str] = ()) -> None:
    """Fail on a parameter override the node does not know (a typo in the params file would
    otherwise be ignored silently and the default used).

    Allowed besides the declared parameters: rclpy's own, the camera table and
    ``workcell_frame`` (every node gets the ``/**`` block), and parameters under
    :data:`SHARED_PREFIXES` unless they are under one of ``own_prefixes`` (then they must be
    declared).

    Raises:
        ParameterError: naming the first unknown key, with close matches.
    """
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    declared = set(getattr(node, "_parameters", {}))
    own = tuple(own_prefixes)
    cameras = {k.split(".", 1)[0] for k in overrides if "." in k and k.split(".", 1)[1] in CAMERA_KEYS}
    for key in sorted(overrides):
        if key in declared or key in BUILTIN_PARAMETERS or key in SHARED_PARAMETERS:
            continue
        if key.split(".", 1)[0] in cameras and "." in key:
            continue
        if any(key.startswith(p) for p in SHARED_PREFIXES) and not any(key.startswith(p) for p in own):
            continue
        close = difflib.get_close_matches(key, sorted(declared), n=2, cutoff=0.85)
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        raise ParameterError(f"parameter '{key}' is not a parameter of {node.get_name()}{hint}")


# ------------------------------------------------------------------------------ node base
def _ints_as_doubles(ptype: Parameter.Type, given: Any) -> Any:
    """``given`` as double(s) when a YAML/command-line integer stands for a double, else None."""
    if ptype == Parameter.Type.DOUBLE and isinstance(given, int) and not isinstance(given, bool):
        return float(given)
    if ptype == Parameter.Type.DOUBLE_ARRAY and (
        isinstance(given, (list, tuple)) or type(given).__name__ == "array"
    ):
        if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in given):
            return [float(x) for x in given]
    return None


def declare_camera_table(node: Node) -> list[Any]:
    """The camera table of the params file (``fivesix_tracking.config`` layout), from the node's
    parameters: ``cameras`` and per camera ``<cam>.base_name``, ``.translation``, ``.rotation``
    (x y z w), ``.near``, ``.segmentation``.

    Returns:
        :class:`~fivesix_tracking.config.CameraConfig` per camera, in the table's order.

    Raises:
        ParameterError: the table is missing (no ``--params-file``) or an entry is invalid; the
            message names the parameter.
    """
    import numpy as np

    from ..config import SEGMENTATION_MODES, CameraConfig

    names = declare_params(node, [Param("cameras", [], "camera names of the workcell table",
                                        type=Parameter.Type.STRING_ARRAY)]).cameras
    if not names:
        raise ParameterError("parameter 'cameras' is not set: give the workcell params file "
                             "(--ros-args --params-file config/workcell.yaml)")
    out = []
    for cam in names:
        v = declare_params(node, [
            Param(f"{cam}.base_name", cam, f"topic base name of {cam}"),
            Param(f"{cam}.translation", [], f"{cam} position in the workcell frame (m)",
                  type=Parameter.Type.DOUBLE_ARRAY, check=lambda x: len(x) == 3,
                  expected="[x, y, z] in metres"),
            Param(f"{cam}.rotation", [], f"{cam} orientation, camera -> workcell",
                  type=Parameter.Type.DOUBLE_ARRAY,
                  check=lambda q: len(q) == 4 and abs(float(np.linalg.norm(q)) - 1.0) < 1e-3,
                  expected="a unit quaternion [x, y, z, w]"),
            Param(f"{cam}.near", True, f"{cam} is a near camera (background threshold class)"),
            Param(f"{cam}.segmentation", "colour", f"segmentation mode of {cam}",
                  check=lambda m: m in SEGMENTATION_MODES, expected=" or ".join(SEGMENTATION_MODES)),
        ])
        d = vars(v)
        out.append(CameraConfig(
            name=cam, base_name=d[f"{cam}.base_name"],
            translation=tuple(float(x) for x in d[f"{cam}.translation"]),
            rotation=tuple(float(x) for x in d[f"{cam}.rotation"]),
            near=bool(d[f"{cam}.near"]), segmentation=d[f"{cam}.segmentation"]))
    return out


def drop_bad_messages(node: Node, topic: str, callback: Callable[[Any], None],
                      throttle_s: float = 5.0) -> Callable[[Any], None]:
    """Wrap a subscription callback: a :class:`~fivesix_tracking.nodes.msgs.MessageError` it
    raises drops that message with one warning line (at most one per ``throttle_s`` per topic;
    the count of drops so far is in the line) instead of ending the node."""
    dropped = [0]

    def wrapped(msg: Any) -> None:
        try:
            callback(msg)
        except MessageError as exc:
            dropped[0] += 1
            node.get_logger().warning(f"dropped a message ({dropped[0]} so far): {exc}",
                                      throttle_duration_sec=throttle_s)

    wrapped.dropped = dropped  # type: ignore[attr-defined]
    wrapped.__name__ = getattr(callback, "__name__", "callback")
    return wrapped


class FivesixNode(Node):
    """Base of the graph's nodes: parameters with descriptors, an exit request, a stop hook.

    Subclasses call ``super().__init__(NAME, context=context, cli_args=cli_args)``, declare
    parameters with :meth:`declare_params`, start their threads last, and override :meth:`stop`
    to end them (called before the node is destroyed; must be idempotent).
    """

    def __init__(self, node_name: str, *, context: Context | None = None,
                 cli_args: list[str] | None = None, **kwargs: Any) -> None:
        super().__init__(node_name, context=context, cli_args=cli_args, **kwargs)
        stopping.built(self, context)  # torn down even if a stop interrupts the rest of __init__
        self._exit_lock = threading.Lock()
        self._exit: tuple[int, str | None] | None = None
        self._wake = self.create_guard_condition(lambda: None)

    def declare_params(self, params: Iterable[Param]) -> SimpleNamespace:
        """See :func:`declare_params`."""
        return declare_params(self, params)

    def declare_camera_table(self) -> list[Any]:
        """See :func:`declare_camera_table`."""
        return declare_camera_table(self)

    def request_exit(self, code: int = EXIT_OK, message: str | None = None) -> None:
        """Ask :func:`run_node` to end the process with ``code`` (thread-safe; the first request
        wins). ``message`` is logged: as info for code 0, as an error otherwise."""
        with self._exit_lock:
            if self._exit is None:
                self._exit = (int(code), message)
        try:
            self._wake.trigger()
        except Exception:  # noqa: BLE001 - the node may be shutting down
            pass

    @property
    def exit_request(self) -> tuple[int, str | None] | None:
        """``(code, message)`` once :meth:`request_exit` was called, else ``None``."""
        with self._exit_lock:
            return self._exit

    def stop(self) -> None:
        """End the node's own threads; called before ``destroy_node``. Default: nothing."""


def wait_for_subscribers(publishers: Sequence[Any], count: int, stop: threading.Event,
                         log: Callable[[str], None] | None = None, what: str = "") -> bool:
    """Block until every publisher has at least ``count`` matched subscriptions.

    Returns ``False`` when ``stop`` was set first. Logs progress every 5 s.
    """
    if count <= 0:
        return True
    last_log = time.monotonic()
    while not stop.is_set():
        missing = [p for p in publishers if p.get_subscription_count() < count]
        if not missing:
            return True
        if log is not None and time.monotonic() - last_log > 5.0:
            log(f"waiting for {count} subscriber(s) on {len(missing)} topic(s){what}, "
                f"e.g. {missing[0].topic_name}")
            last_log = time.monotonic()
        stop.wait(0.02)
    return False


# ------------------------------------------------------------------------------ the entry
NodeFactory = Callable[..., Node]


def _display_name(factory: Any) -> str:
    f = getattr(factory, "func", factory)  # functools.partial
    return str(getattr(f, "NODE_NAME", None) or getattr(f, "__name__", "node"))


def _error_line(name: str, exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return f"[{name}] error: {text}"


def run_node(node_factory: NodeFactory, args: list[str] | None = None) -> int:
    """Run one node in this process; returns the exit code (see the module docstring).

    Args:
        node_factory: called as ``node_factory(context=ctx)``; a :class:`FivesixNode` subclass,
            or a ``functools.partial`` of one with ``cli_args``.
        args: the command line (``sys.argv`` when ``None``); ROS arguments follow
            ``--ros-args``.
    """
    return run_nodes([node_factory], args)


def run_nodes(node_factories: Sequence[NodeFactory], args: list[str] | None = None, *,
              domain_id: int | None = None, name: str | None = None) -> int:
    """Run several nodes in this process on one context and one SingleThreadedExecutor.

    Args:
        node_factories: each called as ``factory(context=ctx)``, in order.
        args: the command line with global ROS arguments (``sys.argv`` when ``None``).
        domain_id: ROS domain (default: ``ROS_DOMAIN_ID``).
        name: the name in error lines (default: the first factory's ``NODE_NAME``).
    """
    argv = list(sys.argv if args is None else args)
    if not argv or argv[0].startswith("-"):
        argv.insert(0, name or "fivesix")
    label = name or (_display_name(node_factories[0]) if node_factories else "fivesix")
    # SIGINT/SIGTERM at any moment (nodes/stopping.py): while starting, StopRequested unwinds
    # the construction (a numba warm-up too); while running, the spin loop ends.
    own_handlers = not stopping.is_installed()
    stopping.install("starting", label)
    stop = stopping.stop_event()
    configure_process()
    ctx = Context()
    nodes: list[Node] = []
    executor: SingleThreadedExecutor | None = None
    code = EXIT_OK
    try:
        try:
            stopping.set_phase("starting")
            rclpy.init(args=argv, context=ctx, domain_id=domain_id,
                       signal_handler_options=SignalHandlerOptions.NO)
            executor = SingleThreadedExecutor(context=ctx)
            for factory in node_factories:
                stopping.check()
                label = _display_name(factory)
                node = factory(context=ctx)
                nodes.append(node)
                executor.add_node(node)
            stopping.check()
            stopping.set_phase("running")
        except stopping.StopRequested:
            code = EXIT_OK
        except EXPECTED_ERRORS as exc:
            print(_error_line(label, exc), file=sys.stderr, flush=True)
            code = EXIT_START_ERROR
        else:
            code = _spin(executor, nodes, stop, label)
    finally:
        stopping.set_phase("stopping")
        # a node whose construction a stop or an error interrupted is destroyed too (its
        # participant), without its stop(): it started no threads (they start last)
        partial_nodes = [n for n in stopping.take_built(ctx) if all(n is not m for m in nodes)]
        teardown(executor, nodes, ctx, partial_nodes)
        stopping.finished()
        if own_handlers:
            stopping.uninstall()
    if not own_handlers:
        # a node's own process: the participants are gone, the interpreter's finalisation (numba,
        # llvmlite, rclpy module teardown: 1-5 s on a loaded machine, with the signal handlers
        # already reset) has nothing left to clean up
        stopping.exit_process(code)
    return code


def _spin(executor: SingleThreadedExecutor, nodes: list[Node], stop: threading.Event,
          label: str) -> int:
    while not stop.is_set():
        try:
            executor.spin_once(timeout_sec=0.1)
        except ExternalShutdownException:
            return EXIT_OK
        except EXPECTED_ERRORS as exc:
            print(_error_line(label, exc), file=sys.stderr, flush=True)
            return EXIT_FAILED
        for node in nodes:
            req = getattr(node, "exit_request", None)
            if req is not None:
                code, message = req
                if message:
                    log = node.get_logger()
                    (log.info if code == EXIT_OK else log.error)(message)
                return code
    return EXIT_OK


def teardown(executor: SingleThreadedExecutor | None, nodes: list[Node], ctx: Context,
             partial_nodes: Sequence[Node] = ()) -> None:
    """Stop (``node.stop()`` where a node has one), remove and destroy ``nodes`` in reverse
    order, destroy ``partial_nodes`` (whose construction did not finish), shut the executor
    (None: none) and the context down."""
    trace = _stop_trace()
    for node in reversed(nodes):
        stop_node = getattr(node, "stop", None)
        if stop_node is not None:
            try:
                stop_node()
            except Exception as exc:  # noqa: BLE001 - shutting down: report, go on
                print(_error_line(node.get_name(), exc), file=sys.stderr, flush=True)
    trace("nodes stopped")
    for node in reversed(nodes):
        if executor is not None:
            executor.remove_node(node)
        node.destroy_node()
    for node in partial_nodes:
        try:
            node.destroy_node()
        except Exception:  # noqa: BLE001 - half built: destroy what there is
            pass
    trace("nodes destroyed")
    if executor is not None:
        executor.shutdown(timeout_sec=1.0)
    trace("executor shut down")
    rclpy.try_shutdown(context=ctx)
    trace(f"context shut down; own Fast DDS files {[p.name for p in stopping.own_shm_files()]}")


def _stop_trace() -> Callable[[str], None]:
    """With FIVESIX_STOP_TRACE=1, a function printing the seconds since the teardown began."""
    if os.environ.get("FIVESIX_STOP_TRACE") != "1":
        return lambda _what: None
    t0 = time.monotonic()
    return lambda what: print(f"[stop] {what} after {time.monotonic() - t0:.2f} s", file=sys.stderr, flush=True)


def warm_up_kernels(node: Node, fn: Callable[[], Any]) -> None:
    """Run ``fn`` (a core's warm-up: its numba kernels compiled or loaded from the cache) before
    the node subscribes, so the first real frame is not seconds late; a failure is logged, not
    fatal (the kernels then load on the first frame)."""
    stopping.check()  # a stop during start-up: not a warm-up first
    t0 = time.perf_counter()
    try:
        fn()
    except Exception as exc:  # noqa: BLE001 - a warm-up must never stop a node
        node.get_logger().warning(f"kernel warm-up failed ({type(exc).__name__}: {exc}); they load on the first frame")
        return
    node.get_logger().info(f"kernels ready in {time.perf_counter() - t0:.1f} s")
