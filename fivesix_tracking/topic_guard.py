"""Who may publish on a safety topic, and what to say when someone else does.

The Fast DDS of the PyPI wheels is built without the DDS security plugins, so nothing stops a
second process from publishing on ``/fivesix/person/points`` or ``/fivesix/joints`` (issue 15
measured both: a fake person 2 m away on the joints went unnoticed; an empty cloud at 30 Hz wiped
the envelope for 9 s). The application defends itself with what the ROS graph API tells every
node: the names of the nodes that publish on a topic. A :class:`TopicGuard` holds the node names
the graph itself publishes a topic from and, given the current publishers, says whether some
other node publishes there (an error: the robot must not trust the outputs while it does) or
whether the expected one is missing. On a full ROS install, SROS2 enclaves (DDS security:
authentication, access control, encryption) make this a guarantee rather than a check (README).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable


@dataclass(frozen=True)
class GuardReport:
    """What :meth:`TopicGuard.check` found: ``unexpected`` publishers' names (``ns/name``),
    ``missing`` expected ones, and ``count`` of publishers in all."""

    topic: str
    expected: tuple[str, ...]
    unexpected: tuple[str, ...]
    missing: tuple[str, ...]
    count: int

    @property
    def ok(self) -> bool:
        """No publisher but the expected ones (a missing one is not a spoof: the input is lost,
        which the fail-safe's timeouts handle)."""
        return not self.unexpected

    def text(self) -> str:
        """One line for a log or a status."""
        if self.unexpected:
            return (f"{self.topic}: unexpected publisher(s) {', '.join(self.unexpected)} besides "
                    f"the expected {', '.join(self.expected) or 'none'}: outputs not to be trusted")
        if self.missing:
            return f"{self.topic}: no publisher {', '.join(self.missing)} yet"
        return f"{self.topic}: {self.count} expected publisher(s)"


#: the graph API's node name for a publisher whose node is not known yet (rmw_dds_common)
UNKNOWN_NAME = "_NODE_NAME_UNKNOWN_"


def _full(namespace: str, name: str) -> str:
    ns = namespace.rstrip("/")
    return f"{ns}/{name}" if ns else f"/{name}"


class TopicGuard:
    """The expected publishers of one topic (node names, with or without a leading namespace;
    without, any namespace of that name matches)."""

    def __init__(self, topic: str, expected: Iterable[str]) -> None:
        self.topic = topic
        self.expected = tuple(expected)

    def _matches(self, want: str, namespace: str, name: str) -> bool:
        if want.startswith("/"):
            return _full(namespace, name) == want
        return name == want

    def check(self, publishers: Iterable[tuple[str, str]]) -> GuardReport:
        """``publishers``: (node namespace, node name) of each publisher on the topic now (the
        graph API's ``get_publishers_info_by_topic``; one entry per publisher, a node may have
        several; one whose node is not known yet, :data:`UNKNOWN_NAME`, is left out until it is)."""
        # a publisher discovered before its participant's node names is listed under these for
        # a moment (Fast DDS): not yet known, so neither expected nor unexpected
        pubs = [(ns, n) for ns, n in publishers if n != UNKNOWN_NAME]
        unexpected = sorted({_full(ns, n) for ns, n in pubs
                             if not any(self._matches(w, ns, n) for w in self.expected)})
        missing = tuple(w for w in self.expected if not any(self._matches(w, ns, n) for ns, n in pubs))
        return GuardReport(self.topic, self.expected, tuple(unexpected), missing, len(pubs))
