"""Cross-camera sets that tolerate a missing camera.

ApproximateTime (``sync.py``) only ever emits complete sets, so one dropped depth frame of one
camera loses the whole frame for all of them. The person clouds of the four Kinects are
assembled here instead: clouds whose stamps lie within ``slop`` of a set's first stamp join
that set; a set is emitted as soon as every camera has contributed, or once a message arrives
more than ``slop + timeout`` after its first stamp (then with the cameras it has). Sets come out
in stamp order and never share a message; a message that falls in the last emitted set's window
(within ``slop`` of its first stamp, or before its last) is late and dropped: a camera that missed
its set's timeout does not become a set of its own a few tens of ms after it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any


class SetAssemblerError(ValueError):
    """Bad configuration or an unknown camera name."""


@dataclass
class CameraSet:
    anchor_ns: int  # earliest stamp in the set
    members: dict[str, tuple[int, Any]] = field(default_factory=dict)  # camera -> (stamp, msg)

    @property
    def stamp_ns(self) -> int:
        """The set's stamp: the mean of its members' stamps."""
        s = [st for st, _ in self.members.values()]
        return (sum(s) + len(s) // 2) // len(s)  # integer mean: a float loses ns at epoch stamps

    def messages(self) -> dict[str, Any]:
        """The set's messages by camera, in the order they joined."""
        return {k: m for k, (_, m) in self.members.items()}


class SetAssembler:
    def __init__(self, cameras: Sequence[str], slop_ns: int, timeout_ns: int, min_cameras: int = 1):
        if not cameras or len(set(cameras)) != len(cameras):
            raise SetAssemblerError(f"cameras must be distinct names, got {list(cameras)}")
        if slop_ns <= 0 or timeout_ns < 0:
            raise SetAssemblerError(f"slop must be > 0 and timeout >= 0 (ns), got {slop_ns}, {timeout_ns}")
        if not 1 <= min_cameras <= len(cameras):
            raise SetAssemblerError(f"min_cameras must be in 1..{len(cameras)}, got {min_cameras}")
        self.cameras = tuple(cameras)
        self.slop_ns = int(slop_ns)
        self.timeout_ns = int(timeout_ns)
        self.min_cameras = min_cameras
        self._pending: list[CameraSet] = []
        self._last_emitted_ns: int | None = None  # the end of the last emitted set's window
        self.dropped_late = 0
        self.dropped_incomplete = 0

    def add(self, camera: str, stamp_ns: int, msg: Any) -> list[CameraSet]:
        """Feed one camera's message; returns the sets this completes or times out, in order."""
        if camera not in self.cameras:
            raise SetAssemblerError(f"unknown camera {camera!r}; configured: {', '.join(self.cameras)}")
        stamp_ns = int(stamp_ns)
        if self._last_emitted_ns is not None and stamp_ns <= self._last_emitted_ns:
            self.dropped_late += 1
            return []
        target = None
        for s in self._pending:
            if abs(stamp_ns - s.anchor_ns) <= self.slop_ns and camera not in s.members:
                target = s
                break
        if target is None:
            target = CameraSet(stamp_ns)
            self._pending.append(target)
        target.members[camera] = (stamp_ns, msg)
        target.anchor_ns = min(target.anchor_ns, stamp_ns)
        # an earlier member can move a set's anchor before another pending set's: keep stamp order
        self._pending.sort(key=lambda s: s.anchor_ns)
        return self._emit(stamp_ns)

    def flush(self) -> list[CameraSet]:
        """Emit everything pending (end of a bag)."""
        return self._emit(None)

    def _emit(self, now_ns: int | None) -> list[CameraSet]:
        out: list[CameraSet] = []
        while self._pending:
            s = self._pending[0]
            complete = len(s.members) == len(self.cameras)
            expired = now_ns is None or now_ns > s.anchor_ns + self.slop_ns + self.timeout_ns
            if not (complete or expired):
                break
            self._pending.pop(0)
            if len(s.members) < self.min_cameras:
                self.dropped_incomplete += 1
                continue
            out.append(s)
            self._last_emitted_ns = max(max(st for st, _ in s.members.values()), s.anchor_ns + self.slop_ns)
        return out
