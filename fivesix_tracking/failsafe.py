"""The fail-safe output contract: what the tracker's outputs promise a robot controller.

Speed and separation monitoring (ISO/TS 15066, clause 5.5.4) keeps a protective separation
that grows with the time the system needs to react; so a track that is old, or whose input is
gone, must *widen* the protected volume, never freeze it and never clear it. This module is the
state machine behind that, free of ROS: the tracker node feeds it each input's stamp and each
output, and asks it, at a fixed rate, what to announce. It never decides geometry: it says by
how much the last envelope must grow and whether it is still valid.

States (``/fivesix/status`` ``"state"``):

==============  ================================================  ==============  =========
state           when                                              envelope        level
==============  ================================================  ==============  =========
``starting``    no input yet                                      none, invalid   warn
``tracking``    fresh output, a person tracked and trusted        valid           ok
``unsure``      fresh output, the tracker does not trust it       valid, widened  warn
``no_person``   fresh output of a cloud with nobody in it         empty, valid    ok
``stale``       the newest output is older than ``stale_after``   grown, valid    warn
``input_lost``  no input for ``input_timeout``, or the newest     grown, INVALID  error
                data older than ``max_age``
==============  ================================================  ==============  =========

Only ``no_person`` (a fresh cloud that holds nobody) may clear the envelope; losing the input
keeps the last envelope, grown by ``max_speed`` times its age, and marks it invalid. A consumer
treats a missing status (none for ``2 / heartbeat rate`` s) or ``"envelope_valid": false`` as
"keep away everywhere" (DESIGN, fail-safe contract).

Input admission (:meth:`FailSafe.admit`): a cloud whose age on this node's clock (``now -
stamp``) is beyond ``max_age`` is dropped and counted, never tracked as current (a link that
comes back replays queued clouds; a bag on another clock has year-old stamps); one stamped
more than ``max_future`` ahead of ``now`` likewise (a clock that jumped back, another host's
clock). A stamp not after the previous one is out of order, unless it is more than
``restart_s`` back: fresh (at most ``stale_after`` old), the input restarted (a bag loop on sim
time: the clock went back with it) and the caller resets; older, it is queued data replayed (a
link that came back delivers what its writers held): dropped and counted, never a restart.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Sequence

from .stamp_restart import StampRestart

NS = 1_000_000_000


class State(str, enum.Enum):
    """What the outputs mean now (module docstring)."""

    STARTING = "starting"
    TRACKING = "tracking"
    UNSURE = "unsure"
    NO_PERSON = "no_person"
    STALE = "stale"
    INPUT_LOST = "input_lost"


#: diagnostic level of each state (``ok`` / ``warn`` / ``error``)
LEVEL = {State.STARTING: "warn", State.TRACKING: "ok", State.UNSURE: "warn", State.NO_PERSON: "ok",
         State.STALE: "warn", State.INPUT_LOST: "error"}


class Admission(str, enum.Enum):
    """What to do with an arriving input (:meth:`FailSafe.admit`)."""

    ACCEPT = "accept"
    RESTART = "restart"  # accept, after resetting the tracker: the input restarted
    TOO_OLD = "too_old"
    FROM_FUTURE = "from_future"
    OUT_OF_ORDER = "out_of_order"
    REPLAYED = "replayed"  # far back and not fresh: queued data replayed (a link that came back)


class FailSafeConfigError(ValueError):
    """A fail-safe setting that would defeat the envelope; the text names it."""


@dataclass(frozen=True)
class FailSafeConfig:
    """The fail-safe's settings (seconds; m/s).

    Args:
        max_age: data older than this on arrival is dropped; an output this old is invalid.
        max_future: a stamp further ahead of ``now`` than this is not on this clock.
        stale_after: the newest output older than this: ``stale`` (announced, envelope grown).
        input_timeout: no input arrived for this long: ``input_lost``.
        restart_s: a fresh stamp this far behind the previous one: the input restarted.
        max_speed: the hand speed the envelope grows by per second of age (ISO 13855: 1.6 m/s).
        max_growth: the growth is capped here (m): an invalid envelope need not fill the room.
    """

    max_age: float = 2.0
    max_future: float = 0.5
    stale_after: float = 0.5
    input_timeout: float = 1.0
    restart_s: float = 1.0
    max_speed: float = 1.6
    max_growth: float = 3.0

    def __post_init__(self) -> None:
        for name in ("max_age", "stale_after", "input_timeout", "restart_s", "max_speed", "max_growth"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise FailSafeConfigError(f"{name} must be a positive number of "
                                          f"{'m/s' if name == 'max_speed' else 'm' if name == 'max_growth' else 's'}, "
                                          f"got {v!r}: zero would defeat the envelope")
        if not (math.isfinite(self.max_future) and self.max_future >= 0):
            raise FailSafeConfigError(f"max_future must be seconds >= 0, got {self.max_future!r}")
        if self.stale_after > self.max_age:
            raise FailSafeConfigError(f"stale_after ({self.stale_after:g} s) must not exceed max_age "
                                      f"({self.max_age:g} s)")


@dataclass
class Counters:
    """Inputs not tracked, by reason (``/diagnostics``)."""

    too_old: int = 0
    from_future: int = 0
    out_of_order: int = 0
    restarts: int = 0
    replayed: int = 0


@dataclass
class FailSafe:
    """The state machine of the module docstring. Times are ``int`` ns on the node's clock
    (``now_ns``: ROS time, sim time when the node uses it) and monotonic seconds for arrivals.

    Use: :meth:`admit` on each input, :meth:`output` after each frame's outputs went out,
    :meth:`status` at the heartbeat rate (and with each output).
    """

    config: FailSafeConfig = field(default_factory=FailSafeConfig)
    counters: Counters = field(default_factory=Counters)
    last_stamp_ns: int | None = None  # the newest accepted input's stamp
    last_arrival_s: float | None = None  # monotonic, the newest input that arrived (admitted or not)
    out_stamp_ns: int | None = None  # the newest output's stamp
    out_person: bool = False
    out_trusted: bool = True
    seq: int = 0  # outputs and heartbeats announced

    def admit(self, stamp_ns: int, now_ns: int, arrival_s: float) -> Admission:
        """Whether an input stamped ``stamp_ns``, arriving now, is tracked (module docstring)."""
        self.last_arrival_s = arrival_s
        age = (now_ns - stamp_ns) / NS
        c = self.config
        if now_ns <= 0:  # the node's clock has not started (sim time before the first /clock): age unknown
            age = 0.0
        if age > c.max_age:
            self.counters.too_old += 1
            return Admission.TOO_OLD
        if age < -c.max_future:
            self.counters.from_future += 1
            return Admission.FROM_FUTURE
        last = self.last_stamp_ns
        if last is not None and stamp_ns <= last:
            if StampRestart(int(c.restart_s * NS)).went_back(last, stamp_ns):
                if age > c.stale_after:  # old data far back: replayed, not a restart
                    self.counters.replayed += 1
                    return Admission.REPLAYED
                self.counters.restarts += 1
                self.last_stamp_ns = stamp_ns
                return Admission.RESTART
            self.counters.out_of_order += 1
            return Admission.OUT_OF_ORDER
        self.last_stamp_ns = stamp_ns
        return Admission.ACCEPT

    def output(self, stamp_ns: int, person: bool, trusted: bool = True) -> None:
        """A frame's outputs (of the input stamped ``stamp_ns``) went out."""
        self.out_stamp_ns = stamp_ns
        self.out_person = bool(person)
        self.out_trusted = bool(trusted)

    def age_s(self, now_ns: int) -> float | None:
        """Age of the newest output's data on the node's clock (None before the first)."""
        return None if self.out_stamp_ns is None else (now_ns - self.out_stamp_ns) / NS

    def state(self, now_ns: int, now_s: float) -> State:
        """The state now (module docstring's table)."""
        c = self.config
        if self.out_stamp_ns is None:
            if self.last_arrival_s is not None and now_s - self.last_arrival_s > c.input_timeout:
                return State.INPUT_LOST  # inputs came, none could be used (too old: another clock?)
            return State.STARTING
        age = self.age_s(now_ns)
        silent = now_s - self.last_arrival_s if self.last_arrival_s is not None else math.inf
        if age > c.max_age or silent > c.input_timeout:
            return State.INPUT_LOST
        if age > c.stale_after:
            return State.STALE
        if not self.out_person:
            return State.NO_PERSON
        return State.TRACKING if self.out_trusted else State.UNSURE

    def growth_m(self, now_ns: int, latency_s: float = 0.0) -> float:
        """How much the last envelope must grow now, beyond what it was published with for
        ``latency_s``: ``max_speed`` x (age - latency), capped at ``max_growth``."""
        age = self.age_s(now_ns)
        if age is None:
            return 0.0
        return float(min(max(age - latency_s, 0.0) * self.config.max_speed, self.config.max_growth))

    def status(self, now_ns: int, now_s: float) -> dict[str, Any]:
        """The fail-safe part of ``/fivesix/status``: ``seq`` (counts every status), ``state``,
        ``level``, ``envelope_valid``, ``data_age_s`` (null before the first output),
        ``input_silent_s``, and the counters of inputs not tracked."""
        st = self.state(now_ns, now_s)
        self.seq += 1
        age = self.age_s(now_ns)
        silent = None if self.last_arrival_s is None else now_s - self.last_arrival_s
        return {
            "seq": self.seq, "state": st.value, "level": LEVEL[st],
            "envelope_valid": st in (State.TRACKING, State.UNSURE, State.NO_PERSON, State.STALE),
            "data_age_s": None if age is None else round(age, 3),
            "input_silent_s": None if silent is None else round(silent, 3),
            "dropped_too_old": self.counters.too_old, "dropped_from_future": self.counters.from_future,
            "out_of_order": self.counters.out_of_order, "restarts": self.counters.restarts,
            "dropped_replayed": self.counters.replayed,
        }


def grown(capsules: Iterable[Any], by_m: float) -> list[Any]:
    """Envelope capsules (any dataclass with a ``radius``) each grown by ``by_m`` metres."""
    return [dataclasses.replace(c, radius=float(c.radius) + by_m) for c in capsules]


def check_envelope_params(values: dict[str, Any], names: Sequence[str] = ("max_speed",)) -> list[str]:
    """The problems of envelope settings that would defeat it: each of ``names`` present in
    ``values`` must be a positive finite number; ``envelope_body_margin``, ``envelope_k_sigma``
    and ``envelope_hand_length`` when present must be >= 0. Returns one line per problem."""
    problems = []
    for k in names:
        if k in values:
            v = values[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                problems.append(f"'{k}' must be a positive number, got {v!r}: zero or less defeats the envelope")
    for k in ("envelope_body_margin", "envelope_k_sigma", "envelope_hand_length"):
        if k in values:
            v = values[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                problems.append(f"'{k}' must be a number >= 0, got {v!r}: a negative margin shrinks the envelope")
    return problems
