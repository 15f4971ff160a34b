"""What the launchers do when a node of the graph dies (issue 15): restart it, go on without it,
or stop the graph. ROS-free bookkeeping; ``launcher.ProcessGraph`` (``fivesix launch``) and
``launch/workcell.launch.py`` (``ros2 launch``, launch_ros ``respawn``) apply it.

The policy, as a safety engineer would set it (the robot's side of the contract: a missing or
invalid ``/fivesix/status`` means "keep away everywhere", README "The fail-safe contract"):

* a **segmenter** (one camera) that dies is restarted, at most :attr:`RestartPolicy.max_restarts`
  times in :attr:`RestartPolicy.window_s`, after a backoff doubling from
  :attr:`RestartPolicy.first_delay_s` to :attr:`RestartPolicy.max_delay_s`. Meanwhile fusion
  fuses the other cameras and reports the camera missing (``missing_cameras`` in every set,
  ``camera_stale`` after ``camera_timeout``); the graph is degraded, not ended. Out of restarts,
  it stays down and the graph goes on without that camera (said once).
* **fusion** and the **tracker** are restarted the same way: while fusion is down the tracker
  announces ``input_lost`` (ERROR, the last envelope kept, growing, ``envelope_valid`` false);
  while the tracker is down no status goes out, which a consumer already treats as "keep away
  everywhere", and a restarted tracker starts at ``starting`` (``seq`` from 0, the envelope not
  valid) and never republishes an envelope it did not compute. Restarting them cannot make the
  outputs less safe, only available again. Out of restarts (a crash loop: a bug, not a glitch)
  the graph is stopped with exit code 1: nothing it could publish would be trusted.
* a node that exits with code 2 (a bad parameter at start-up, named in its error line) is not
  restarted, whatever it is: a restart would fail the same way; the graph stops (exit 1).
* a **source** (the synthetic workcell, the bag player) is not restarted: a player at the end of
  its bag (exit 0) ends the run normally; any other exit of a source stops the graph (exit 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: what happens when a node of this spec (``launcher.NODES`` names) exits on its own
DEGRADE = "degrade"  # restarted; out of restarts, the graph goes on without it
ESSENTIAL = "essential"  # restarted; out of restarts, the graph stops
SOURCE = "source"  # not restarted: exit 0 ends the run, any other exit fails it


@dataclass(frozen=True)
class RestartPolicy:
    """How often and how soon a node is restarted: at most ``max_restarts`` within any
    ``window_s`` seconds, the k-th of them (k = 0, 1, ...: restarts within the window before it)
    ``min(first_delay_s * 2**k, max_delay_s)`` after the exit."""

    max_restarts: int = 5
    window_s: float = 60.0
    first_delay_s: float = 1.0
    max_delay_s: float = 8.0

    def delay(self, k: int) -> float:
        """The backoff before the restart that follows ``k`` restarts within the window (s)."""
        return min(self.first_delay_s * 2.0 ** k, self.max_delay_s)


#: a node's exit code for a bad parameter at start-up (nodes/runtime.py): never restarted
STARTUP_ERROR = 2

#: the launchers' policy (``launch/workcell.launch.py`` has launch_ros's fixed ``respawn_delay``:
#: :data:`ROS2_LAUNCH_DELAY_S`, and ``respawn_max_retries`` = ``max_restarts`` over the whole run)
POLICY = RestartPolicy()
ROS2_LAUNCH_DELAY_S = 2.0

#: what each node of the graph is (``launcher.NODES`` spec names)
ROLE_OF = {"segmenter": DEGRADE, "fusion": ESSENTIAL, "tracker": ESSENTIAL,
           "synthetic_workcell": SOURCE, "player": SOURCE}


#: what the outputs say while a node of that spec (or role) is down (the restart line says it)
MEANWHILE = {"segmenter": "meanwhile the graph goes on without that camera (fusion reports it missing)",
             "fusion": "meanwhile the tracker announces input_lost (the envelope kept, growing, invalid)",
             "tracker": "meanwhile no /fivesix/status goes out (a consumer keeps away everywhere)",
             DEGRADE: "meanwhile the graph goes on without it", ESSENTIAL: "meanwhile its outputs are missing"}


def node_role(spec_name: str) -> str:
    """:data:`DEGRADE`, :data:`ESSENTIAL` or :data:`SOURCE` for a spec name (an unknown node:
    :data:`ESSENTIAL`, restarted and the graph stopped if it keeps dying)."""
    return ROLE_OF.get(spec_name, ESSENTIAL)


@dataclass(frozen=True)
class Decision:
    """What to do about one exit: ``action`` ``"restart"`` (after ``delay_s``; ``attempt`` of
    ``max_restarts`` within the window), ``"give_up"`` (leave it down, the graph goes on),
    ``"stop"`` (stop the graph; ``failed``: with exit code 1) and the ``[launch]`` line."""

    action: str
    text: str
    delay_s: float = 0.0
    attempt: int = 0
    failed: bool = True


def exit_text(code: int) -> str:
    """``exited with code 1`` / ``was killed by SIGKILL`` (a negative Popen code is a signal)."""
    if code < 0:
        import signal

        try:
            return f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with code {code}"


@dataclass
class Supervisor:
    """The restart bookkeeping of one graph: :meth:`on_exit` for each exit of a node that was not
    asked to stop; the restarts made so far per node in :attr:`restarts`."""

    policy: RestartPolicy = POLICY
    history: dict[str, list[float]] = field(default_factory=dict)  # node name -> restart times (s)
    restarts: dict[str, int] = field(default_factory=dict)

    def on_exit(self, name: str, spec_name: str, code: int, now_s: float) -> Decision:
        """Decide about node ``name`` (of spec ``spec_name``) that ended with ``code`` at
        ``now_s`` (a monotonic clock)."""
        role = node_role(spec_name)
        what = f"{name} {exit_text(code)}"
        if role == SOURCE:
            if code == 0:
                return Decision("stop", f"{name} finished; stopping the graph", failed=False)
            return Decision("stop", f"{what}; a source is not restarted: stopping the graph")
        if code == STARTUP_ERROR:
            return Decision("stop", f"{what} (a start-up error, which a restart would repeat): stopping the graph")
        p = self.policy
        recent = [t for t in self.history.get(name, []) if now_s - t < p.window_s]
        self.history[name] = recent
        if len(recent) >= p.max_restarts:
            limit = f"{p.max_restarts} restarts within {p.window_s:g} s already"
            if role == DEGRADE:
                return Decision("give_up", f"{what}; {limit}: not restarted again, the graph goes on without it "
                                           "(fusion fuses the other cameras and reports it missing)")
            return Decision("stop", f"{what}; {limit}: stopping the graph (the outputs are gone: a consumer "
                                    "keeps away everywhere)")
        delay = p.delay(len(recent))
        recent.append(now_s + delay)
        self.restarts[name] = self.restarts.get(name, 0) + 1
        meanwhile = MEANWHILE.get(spec_name, MEANWHILE[role])
        return Decision("restart", f"{what}; restarting it in {delay:g} s (restart {len(recent)} of at most "
                                   f"{p.max_restarts} within {p.window_s:g} s); {meanwhile}",
                        delay_s=delay, attempt=len(recent))
