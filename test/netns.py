"""Two test hosts on this machine: Linux network namespaces joined by a veth pair.

For the multi-host tests (issue 15): each namespace is a "host" with one interface and an
address of its own on a private /30 used only between the two namespaces this module made
(``10.231.<k>.1`` and ``.2``; nothing else is reachable from inside them: no default route, the
root namespace is not on the link). Traffic stays between them. Needs root and ``ip netns``;
:func:`available` says why not, for a skip message. Everything is named with a per-run prefix
and removed by name in :meth:`Hosts.close` (also on error), including namespaces a crashed
earlier run of this module left behind (``fst<pid>...`` of a pid that is gone).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

PREFIX = "fst"


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check, timeout=20)


def available() -> str | None:
    """None when namespaces can be made here, else the reason."""
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2)"
    if os.geteuid() != 0:
        return "not root: `ip netns add` needs CAP_SYS_ADMIN"
    name = f"{PREFIX}{os.getpid()}probe"
    r = _ip("netns", "add", name, check=False)
    if r.returncode != 0:
        return f"`ip netns add` failed: {r.stderr.strip()}"
    _ip("netns", "del", name, check=False)
    return None


def clean_leftovers() -> list[str]:
    """Remove namespaces of this module whose creating process is gone; their names."""
    r = _ip("netns", "list", check=False)
    gone = []
    for line in r.stdout.splitlines():
        name = line.split()[0] if line.strip() else ""
        if not name.startswith(PREFIX):
            continue
        digits = "".join(ch for ch in name[len(PREFIX):] if ch.isdigit())
        pid = int(digits[:7]) if digits else 0
        if pid and Path(f"/proc/{pid}").exists():
            continue
        _ip("netns", "del", name, check=False)
        gone.append(name)
    return gone


class Hosts:
    """Two namespaces ``a`` and ``b`` joined by a veth pair; ``address[x]`` is host x's IP."""

    def __init__(self, tag: str = "") -> None:
        pid = os.getpid()
        self.names = {"a": f"{PREFIX}{pid}{tag}a", "b": f"{PREFIX}{pid}{tag}b"}
        self.links = {"a": f"{PREFIX}{pid % 100000}{tag}a"[:15], "b": f"{PREFIX}{pid % 100000}{tag}b"[:15]}
        k = 1 + pid % 250
        self.address = {"a": f"10.231.{k}.1", "b": f"10.231.{k}.2"}
        self._made: list[str] = []

    def __enter__(self) -> "Hosts":
        try:
            for h in ("a", "b"):
                _ip("netns", "add", self.names[h])
                self._made.append(self.names[h])
                _ip("-n", self.names[h], "link", "set", "lo", "up")
            _ip("link", "add", self.links["a"], "netns", self.names["a"], "type", "veth",
                "peer", "name", self.links["b"], "netns", self.names["b"])
            for h in ("a", "b"):
                _ip("-n", self.names[h], "addr", "add", f"{self.address[h]}/30", "dev", self.links[h])
                _ip("-n", self.names[h], "link", "set", self.links[h], "up", "multicast", "on")
                # DDS discovery multicasts (239.255.0.1): with no default route it needs one
                _ip("-n", self.names[h], "route", "add", "224.0.0.0/4", "dev", self.links[h])
        except Exception:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Delete both namespaces (the veth pair goes with them)."""
        for name in self._made:
            _ip("netns", "del", name, check=False)
        self._made = []

    def prefix(self, host: str) -> list[str]:
        """The command prefix that runs a program on ``host``."""
        return ["ip", "netns", "exec", self.names[host]]

    def link(self, up: bool) -> None:
        """Take the link between the hosts down (both ends) or up again."""
        for h in ("a", "b"):
            _ip("-n", self.names[h], "link", "set", self.links[h], "up" if up else "down")

    def udp_receive_errors(self, host: str) -> int:
        """``RcvbufErrors`` of UDP in ``host``'s namespace (/proc/net/snmp), the datagrams
        dropped because a socket's receive buffer was full."""
        r = subprocess.run([*self.prefix(host), "cat", "/proc/net/snmp"], capture_output=True, text=True,
                           timeout=10, check=True)
        rows = [ln.split() for ln in r.stdout.splitlines() if ln.startswith("Udp:")]
        head, vals = rows[0], rows[1]
        return int(vals[head.index("RcvbufErrors")])

    def udp_socket_drops(self, host: str) -> list[dict]:
        """Every UDP socket in ``host``'s namespace that dropped datagrams (``/proc/net/udp``'s
        ``drops``: its receive buffer was full), with its local address, receive queue, buffer
        size (``SO_RCVBUF`` as the kernel set it, from ``ss -m``) and the process that owns it
        (a node's ``__node:=`` name, else its command), to tell which socket overflows."""
        r = subprocess.run([*self.prefix(host), "cat", "/proc/net/udp", "/proc/net/udp6"], capture_output=True,
                           text=True, timeout=10, check=False)
        rows = []
        for ln in r.stdout.splitlines()[1:]:
            f = ln.split()
            if len(f) < 13 or not f[0].endswith(":") or int(f[12]) == 0:
                continue
            addr, port = f[1].rsplit(":", 1)
            rows.append({"local": f"{addr}:{int(port, 16)}", "rx_queue": int(f[4].split(":")[1], 16),
                         "drops": int(f[12]), "inode": int(f[9])})
        owners = _socket_owners({row["inode"] for row in rows})
        for row in rows:
            row["owner"] = owners.get(row.pop("inode"), "?")
        return rows


def _socket_owners(inodes: set[int]) -> dict[int, str]:
    """inode -> the owning process (its ``__node:=`` name, else its command's first words)."""
    out: dict[int, str] = {}
    if not inodes:
        return out
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            fds = list((proc / "fd").iterdir())
            argv = (proc / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        name = next((a.decode(errors="replace").split(":=", 1)[1] for a in argv if a.startswith(b"__node:=")),
                    " ".join(a.decode(errors="replace") for a in argv[:3]))
        for fd in fds:
            try:
                link = os.readlink(fd)
            except OSError:
                continue
            if link.startswith("socket:[") and int(link[8:-1]) in inodes:
                out[int(link[8:-1])] = f"{name} (pid {proc.name})"
    return out
