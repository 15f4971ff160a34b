"""The input restarted: stamps that go back by more than a second (a bag played again in a loop,
a player restarted), told apart from a message that is merely late or out of order.

Each node resets what it holds across messages on it (the segmenter its synchroniser, fusion its
open sets, the tracker its filters) instead of waiting for stamps it will never see again.
"""

from __future__ import annotations

NS_PER_S = 1_000_000_000
RESTART_NS = NS_PER_S  # a stamp this far behind the previous one: the input restarted (a bag loop)


class StampRestart:
    """Restarts of an input, judged by how far a stamp lies behind a previous one.

    :meth:`went_back` compares with a last stamp the caller keeps; :meth:`check` keeps the last
    stamp per stream itself (the streams of one input restart together, so on a restart the
    other streams' stamps are forgotten).
    """

    def __init__(self, back_ns: int = RESTART_NS) -> None:
        self.back_ns = int(back_ns)
        self.last: dict[str, int] = {}

    def went_back(self, last_ns: int | None, stamp_ns: int) -> int:
        """How far (ns, > 0) ``stamp_ns`` lies behind ``last_ns`` when that is more than
        :attr:`back_ns` (a restart); 0 otherwise, or without a last stamp."""
        if last_ns is not None and stamp_ns < last_ns - self.back_ns:
            return last_ns - stamp_ns
        return 0

    def check(self, stream: str, stamp_ns: int) -> int:
        """:meth:`went_back` against ``stream``'s last stamp, which ``stamp_ns`` then becomes
        (on a restart the only one kept)."""
        back = self.went_back(self.last.get(stream), stamp_ns)
        if back:
            self.last.clear()
        self.last[stream] = stamp_ns
        return back

    @staticmethod
    def text(back_ns: int) -> str:
        """The log line's words for a restart of ``back_ns``."""
        return f"stamps went back {back_ns / 1e9:.1f} s (the input restarted)"
