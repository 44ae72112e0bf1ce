"""Command latency at the plant (ROS-free): arrival minus the stamp of the state it answers.

Real time only: every command's latency is recorded, every tick counted, and a command that
answers the state published last counts that tick as answered. :meth:`LatencyStats.report`
summarizes a report period (p50, p99, max) and starts the next. Times are integer ns.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ['LatencyReport', 'LatencyStats']


class LatencyReport(NamedTuple):
    """Latency over one report period."""

    span_s: float
    commands: int
    p50_ms: float
    p99_ms: float
    max_ms: float
    ticks: int
    unanswered: int

    def text(self) -> str:
        """The log line."""
        return (f'latency over {self.span_s:.1f} s: {self.commands} commands, p50 '
                f'{self.p50_ms:.3f} ms, p99 {self.p99_ms:.3f} ms, max {self.max_ms:.3f} ms; '
                f'{self.ticks} ticks, {self.unanswered} not answered before the next tick')


class LatencyStats:
    """Latencies and answered ticks of one report period.

    Examples
    --------
    >>> st = LatencyStats(start_ns=0)
    >>> st.published(1_000_000); st.command(1_000_000, arrival_ns=1_300_000); st.tick()
    >>> r = st.report(now_ns=2_000_000)
    >>> r.commands, r.p50_ms, r.ticks, r.unanswered
    (1, 0.3, 1, 0)
    """

    def __init__(self, start_ns: int) -> None:
        self._lat_ns: list[int] = []
        self._ticks = 0
        self._answered = 0
        self._last_stamp_ns = -1
        self._start_ns = int(start_ns)

    def published(self, stamp_ns: int) -> None:
        """A state stamped ``stamp_ns`` was published."""
        self._last_stamp_ns = int(stamp_ns)

    def command(self, stamp_ns: int, arrival_ns: int) -> None:
        """A command stamped ``stamp_ns`` arrived at ``arrival_ns``."""
        self._lat_ns.append(arrival_ns - stamp_ns)
        if stamp_ns == self._last_stamp_ns:
            self._answered += 1

    def tick(self) -> None:
        """One tick (one step of the plant)."""
        self._ticks += 1

    def due(self, now_ns: int, period_ns: int) -> bool:
        """Whether a report period of ``period_ns`` has passed at ``now_ns``."""
        return now_ns - self._start_ns >= period_ns

    def report(self, now_ns: int) -> LatencyReport:
        """Statistics since the last report; a new period starts at ``now_ns``."""
        lat = np.array(self._lat_ns, dtype=float) * 1e-6
        span = (now_ns - self._start_ns) * 1e-9
        if lat.size:
            p50, p99, worst = (float(np.percentile(lat, 50)), float(np.percentile(lat, 99)),
                               float(lat.max()))
        else:
            p50 = p99 = worst = math.nan
        out = LatencyReport(span, int(lat.size), p50, p99, worst, self._ticks,
                            self._ticks - self._answered)
        self._lat_ns.clear()
        self._ticks = self._answered = 0
        self._start_ns = int(now_ns)
        return out
