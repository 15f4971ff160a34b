"""How a node process stops on SIGINT or SIGTERM, whenever it comes (issue 16).

A node process goes through four phases, and a stop signal does what fits each:

* ``importing`` (the interpreter is loading numpy, numba, rclpy, ...; nothing of ROS exists
  yet): exit 0 at once. Installed by ``fivesix_tracking.nodes`` itself (:func:`install_early`)
  when this process is a node's (``python -m fivesix_tracking.nodes.X_node`` or a console
  script ``X_node``), so it holds from the first import of the package on;
* ``starting`` (rclpy initialised, nodes being built, numba kernels warming up): at the next
  safe point (:func:`check`: between two nodes, before a warm-up) the main thread raises
  :class:`StopRequested`, :func:`~.runtime.run_nodes` tears down what was built and returns 0.
  A compile cannot be interrupted safely (an exception raised into numba's compiler is
  swallowed or turned into another error), so when no safe point comes within
  :data:`START_GRACE_S` the process removes its own Fast DDS files and exits 0 at once
  (nothing has been published yet);
* ``running``: the spin loop sees :func:`requested` and ends, the nodes are torn down, 0;
* ``stopping``: further signals are ignored. Under ``ros2 launch`` from a terminal each node
  gets the terminal's SIGINT and then the launch file's (``launch`` itself does not forward a
  SIGINT it received, and a supervisor signals only the launch process), so a second signal is
  not a reason to abandon the clean stop.

The C-level signal handler also writes the signal to a pipe (``signal.set_wakeup_fd``) that a
listener thread reads, so a main thread stuck in a C call (where Python handlers cannot run)
does not keep the stop from starting; in a node's own process the listener alone acts on it
(a Python handler runs in the main thread wherever it was, possibly holding a lock the stop
needs: a deadlock only SIGKILL ended). The first signal also starts a watchdog: a clean stop that has not ended within
:data:`GRACE_S` ends the process with code 1 after removing this process's own Fast DDS
shared-memory files (a process that exits without destroying its participant leaves about 70 MB in
``/dev/shm``; ROS_NOTES). ``PR_SET_PDEATHSIG`` asks the kernel for a SIGTERM when the parent
(``ros2 launch``, ``fivesix launch``) dies, so a launcher killed by SIGTERM does not leave its
nodes running.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
from pathlib import Path
from typing import Any

GRACE_S = 2.5
START_GRACE_S = 0.5
PR_SET_PDEATHSIG = 1
SIGNALS = (signal.SIGINT, signal.SIGTERM)
PHASES = ("importing", "starting", "running", "stopping")


class StopRequested(BaseException):
    """Raised by :func:`check` in the main thread when a stop signal came while the node is
    starting (a BaseException, so ``except Exception`` around a warm-up lets it through)."""


class _State:
    def __init__(self) -> None:
        self.phase = "importing"
        self.signum: int | None = None
        self.event = threading.Event()
        self.installed = False
        self.previous: dict[int, Any] = {}
        self.label = "fivesix"
        self.listening = False  # the listener thread reads the wakeup pipe


_state = _State()


def _log(text: str) -> None:
    try:
        print(f"[{_state.label}] {text}", file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


def _own_lock_inodes(pid: int) -> set[int]:
    """Inodes of the files ``pid`` holds an flock on (``/proc/locks``)."""
    out: set[int] = set()
    try:
        lines = Path("/proc/locks").read_text().splitlines()
    except OSError:
        return out
    for line in lines:
        parts = line.split()
        # "1: FLOCK  ADVISORY  WRITE 17600 00:1c:1727 0 EOF" ("->" marks a blocked waiter)
        if len(parts) >= 6 and parts[1] == "FLOCK" and parts[4] == str(pid):
            try:
                out.add(int(parts[5].rsplit(":", 1)[1]))
            except (IndexError, ValueError):
                pass
    return out


def own_shm_files(pid: int | None = None, shm_dir: str | os.PathLike = "/dev/shm") -> list[Path]:
    """The Fast DDS shared-memory files that belong to ``pid`` (default: this process): each
    segment or port ``fastrtps_X`` whose lock file ``fastrtps_X_el`` the process holds (its
    owner holds it for its whole life), with the lock file and the ``sem.fastrtps_X_mutex``."""
    inodes = _own_lock_inodes(os.getpid() if pid is None else pid)
    d = Path(shm_dir)
    out: list[Path] = []
    if not inodes:
        return out
    try:
        locks = sorted(d.glob("fastrtps_*_el"))
    except OSError:
        return out
    for lock in locks:
        try:
            if lock.stat().st_ino not in inodes:
                continue
        except OSError:
            continue
        base = lock.name[: -len("_el")]
        out += [d / base, lock, d / f"sem.{base}_mutex"]
    return out


def remove_own_shm() -> list[str]:
    """Unlink this process's own Fast DDS files (only for an exit without a participant
    teardown: other processes keep what they mapped); returns the names removed."""
    removed = []
    for p in own_shm_files():
        try:
            p.unlink()
            removed.append(p.name)
        except OSError:
            pass
    return removed


def _exit_now(code: int, why: str) -> None:
    _log(why)
    remove_own_shm()
    exit_process(code)


def _watchdog() -> None:
    # start-up (numba compiling, a node's constructor) cannot be interrupted safely: unless the
    # main thread reaches a safe point (between two nodes, before a warm-up) within
    # START_GRACE_S, exit at once; nothing has been published yet
    if not _left_starting.wait(START_GRACE_S):
        _exit_now(0, "stop requested during start-up: exiting")
    if not _finished.wait(GRACE_S):
        _exit_now(1, f"the clean stop took more than {GRACE_S:g} s: exiting now")


_finished = threading.Event()
_left_starting = threading.Event()


_once = threading.Lock()


def _on_signal(signum: int) -> None:
    """The first stop signal (from the Python handler in the main thread, or from the listener
    thread when the main thread is stuck in a C call and cannot run Python handlers)."""
    with _once:
        if _state.signum is not None:
            return  # a duplicate (terminal + launcher), or impatience: the clean stop goes on
        _state.signum = signum
    _state.event.set()
    if _state.phase == "importing":
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except (OSError, ValueError):
            pass
        os._exit(0)  # nothing of ROS exists yet: nothing to clean up
    threading.Thread(target=_watchdog, name="stop-watchdog", daemon=True).start()


def _handler(signum: int, _frame: Any) -> None:
    # Python runs this in the main thread between two bytecodes, wherever the main thread is:
    # inside ``with lock:`` of the very lock :func:`_on_signal` takes (the stop event's
    # condition, threading's own when it starts a thread), which deadlocks the process for
    # good (the listener then waits on ``_once``; launch SIGKILLs it). With the listener
    # thread reading the wakeup pipe, the handler does nothing: C wrote the signal to the pipe
    # before calling it.
    if not _state.listening:
        _on_signal(signum)


def _listen(fd: int) -> None:
    """Read the signal numbers ``signal.set_wakeup_fd`` writes from C, whatever the main
    thread is doing."""
    while True:
        try:
            data = os.read(fd, 64)
        except InterruptedError:
            continue
        except OSError:
            return
        if not data:
            return
        for signum in data:
            if signum in SIGNALS:
                _on_signal(signum)


def _start_listener() -> None:
    r, w = os.pipe()
    os.set_blocking(w, False)
    try:
        signal.set_wakeup_fd(w, warn_on_full_buffer=False)
    except (ValueError, OSError):  # not the main thread
        os.close(r)
        os.close(w)
        return
    threading.Thread(target=_listen, args=(r,), name="stop-listener", daemon=True).start()
    _state.listening = True


def exit_process(code: int) -> None:
    """End this process now with ``code`` (stdio flushed; no interpreter finalisation). For a
    node process after its teardown."""
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
    os._exit(code)


def check() -> None:
    """A safe point of the start-up: raises :class:`StopRequested` when a stop signal came."""
    if _state.signum is not None and _state.phase in ("importing", "starting"):
        raise StopRequested(_state.signum)


def install(phase: str = "starting", label: str | None = None) -> None:
    """Handle SIGINT and SIGTERM as the module docstring says, from ``phase`` on (idempotent;
    a later call only moves the phase); also ``PR_SET_PDEATHSIG`` = SIGTERM.

    Must run in the main thread (Python's signal handlers live there)."""
    if label:
        _state.label = label
    set_phase(phase)
    if _state.installed:
        return
    _state.previous = {s: signal.signal(s, _handler) for s in SIGNALS}
    _state.installed = True
    if phase == "importing":  # a node's own process: it keeps these handlers for its life
        _start_listener()
    # `fivesix launch` starts its nodes with the two blocked: a signal that came before this
    # point is pending, and is handled now
    signal.pthread_sigmask(signal.SIG_UNBLOCK, SIGNALS)
    try:
        ctypes.CDLL("libc.so.6").prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):  # not Linux/glibc
        pass


def uninstall() -> None:
    """Put back the handlers :func:`install` replaced and forget any signal (for callers that
    run nodes inside a longer-lived process: ``fivesix play``, tests)."""
    if _state.installed:
        for s, h in _state.previous.items():
            signal.signal(s, h)
    _state.installed = False
    _state.signum = None
    _state.event.clear()
    _finished.clear()
    _left_starting.clear()
    _state.phase = "importing"


def set_phase(phase: str) -> None:
    """Move to ``phase`` (one of :data:`PHASES`). Entering ``starting`` with a signal already
    received raises :class:`StopRequested` at once."""
    if phase not in PHASES:
        raise ValueError(f"unknown phase {phase!r}")
    _state.phase = phase
    if phase in ("running", "stopping"):
        _left_starting.set()
    elif phase == "starting" and _state.signum is not None:
        raise StopRequested(_state.signum)


def is_installed() -> bool:
    """Whether :func:`install` is in force (the early install of a node process, or a caller's)."""
    return _state.installed


def stop_event() -> threading.Event:
    """Set by the first stop signal."""
    return _state.event


_built: list[tuple[Any, Any]] = []


def built(node: Any, context: Any) -> None:
    """Note a node whose construction started (see :func:`take_built`)."""
    _built.append((node, context))


def take_built(context: Any) -> list[Any]:
    """The nodes noted for ``context``, forgotten here."""
    mine = [n for n, c in _built if c is context]
    _built[:] = [(n, c) for n, c in _built if c is not context]
    return mine


def requested() -> int | None:
    """The first stop signal received, else None."""
    return _state.signum


def wait(timeout: float) -> bool:
    """Block up to ``timeout`` s for a stop signal; True when one came."""
    return _state.event.wait(timeout)


def finished() -> None:
    """The clean stop ended (the watchdog stands down)."""
    _finished.set()


def is_node_process(argv: list[str] | None = None, orig_argv: list[str] | None = None) -> bool:
    """Whether this interpreter runs one of the package's nodes: ``python -m
    fivesix_tracking.nodes.<x>_node`` or a console script ``<x>_node`` of this package."""
    orig = list(getattr(sys, "orig_argv", []) if orig_argv is None else orig_argv)
    nodes_dir = Path(__file__).resolve().parent
    for i, a in enumerate(orig[:-1]):
        if a == "-m":
            mod = orig[i + 1]
            if mod.startswith("fivesix_tracking.nodes.") and mod.endswith("_node"):
                return True
            break
    args = list(sys.argv if argv is None else argv)
    name = Path(args[0]).name if args and args[0] else ""
    return name.endswith("_node") and (nodes_dir / f"{name}.py").is_file()


def install_early() -> None:
    """From ``fivesix_tracking.nodes``' import on: :func:`install` in the ``importing`` phase,
    only in a node's own process and its main thread."""
    if _state.installed or threading.current_thread() is not threading.main_thread():
        return
    try:
        if is_node_process():
            install("importing")
    except Exception:  # noqa: BLE001 - never break an import over this
        pass
