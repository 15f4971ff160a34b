"""The graph over several hosts: which nodes a host runs, and the DDS settings that join them.

A workcell spreads the graph over PCs (issue 15): each Kinect v2 needs a USB 3 controller of its
own, so the source and the segmenters run on the PCs the cameras hang off (role ``cameras``)
and fusion and the tracker on the robot's PC (role ``robot``); ``all`` is one host. What
crosses the network is then the four person clouds (a few hundred kB a set), not the images.

Between hosts DDS needs discovery beyond this machine: ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``
(multicast on the local network), and, where multicast is blocked, ``ROS_STATIC_PEERS`` (the
other hosts' addresses). The cross-host Fast DDS profile ``config/fastdds_hosts.xml`` keeps
shared memory within a host and gives UDP 4 MB socket buffers (the kernel default dropped
datagrams under the clouds' bursts).
"""

from __future__ import annotations

import ipaddress
import re
from typing import Iterable, Sequence

#: node spec names each role starts (launcher.NODES); ``all``: every node
ROLES: dict[str, tuple[str, ...] | None] = {
    "all": None,
    "cameras": ("synthetic_workcell", "player", "segmenter"),
    "robot": ("fusion", "tracker"),
}
HOSTS_PROFILE = "config/fastdds_hosts.xml"
_HOSTNAME = re.compile(r"^(?=.{1,253}$)[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$")


class HostsError(ValueError):
    """A bad role or peer list; the text says which and why."""


def check_role(role: str) -> str:
    """``role`` if it is one of :data:`ROLES`.

    Raises:
        HostsError: an unknown role.
    """
    if role not in ROLES:
        raise HostsError(f"unknown role {role!r} (one of {', '.join(ROLES)})")
    return role


def in_role(role: str, spec_name: str) -> bool:
    """Whether the node spec ``spec_name`` runs on a host of ``role``."""
    names = ROLES[check_role(role)]
    return names is None or spec_name in names


def parse_peers(text: str | Iterable[str] | None) -> list[str]:
    """The peer list of ``--peers`` (``IP,IP`` or ``host;host``, or a list), each an IPv4/IPv6
    address or a host name.

    Raises:
        HostsError: an entry that is neither.
    """
    if text is None:
        return []
    items = re.split(r"[,;\s]+", text) if isinstance(text, str) else list(text)
    out = []
    for item in (i.strip() for i in items):
        if not item:
            continue
        try:
            ipaddress.ip_address(item)
        except ValueError:
            if not _HOSTNAME.match(item):
                raise HostsError(f"peer {item!r} is neither an IP address nor a host name") from None
        out.append(item)
    return out


def host_env(env: dict[str, str], role: str, peers: Sequence[str] = (), profile: str | None = None) -> dict[str, str]:
    """``env`` with what a graph over hosts needs (a copy): for a split role or with peers, the
    discovery range ``SUBNET`` unless one is set, ``ROS_STATIC_PEERS`` from ``peers`` (joined
    with ``;``, replacing a set value only when ``peers`` is given), and the cross-host profile
    ``profile`` unless a Fast DDS profile is set. For ``all`` without peers: unchanged."""
    out = dict(env)
    check_role(role)
    if role == "all" and not peers:
        return out
    out.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    if peers:
        out["ROS_STATIC_PEERS"] = ";".join(peers)
    if profile is not None and "FASTRTPS_DEFAULT_PROFILES_FILE" not in out and "FASTDDS_DEFAULT_PROFILES_FILE" not in out:
        out["FASTRTPS_DEFAULT_PROFILES_FILE"] = profile
    return out


def profile_warning(env: dict[str, str], role: str, peers: Sequence[str] = (), profile: str | None = None) -> str | None:
    """A line to log when a graph over hosts runs with a Fast DDS profile from the environment
    other than the cross-host ``profile`` (e.g. the shared-memory ``config/fastdds_shm.xml``,
    whose UDP has the kernel's default buffers: a split graph run so lost 157 datagrams in 12 s
    to a full receive buffer on fusion's socket, test_multihost); None when all is well."""
    if (role == "all" and not peers) or profile is None:
        return None
    used = env.get("FASTRTPS_DEFAULT_PROFILES_FILE") or env.get("FASTDDS_DEFAULT_PROFILES_FILE")
    if not used or used == profile:
        return None
    return (f"Fast DDS profile {used} (from the environment) across hosts: {profile} gives UDP 4 MB socket "
            "buffers; without them the clouds' bursts overrun the receive buffers (datagrams lost)")
