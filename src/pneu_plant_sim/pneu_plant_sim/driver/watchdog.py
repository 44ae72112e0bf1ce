"""The command rule of the driver contract (ROS-free): refused commands and the watchdog.

* A command that is NaN, inf or beyond ``+-u_max`` [V] is refused: the valve closes at once
  (0 V) until the next valid command.
* No valid command for ``timeout_ns`` of the driver's clock: the valve closes (0 V) until a
  valid command arrives; each such event is counted once.
* A command is as fresh as the state it answers: its stamp is that state's stamp (the driver's
  own clock, echoed back), so a command that arrives late (queued while the driver was
  starved of CPU, delayed on the network) renews the watchdog only up to its stamp and cannot
  reopen a valve the watchdog closed. A command without a stamp (0) counts from its arrival.

Times are integer nanoseconds of the driver's clock (sim time in lockstep, the node's clock in
real time).
"""

from __future__ import annotations

import math

__all__ = ['CommandWatchdog']


class CommandWatchdog:
    """The voltage in force after the refusal and watchdog rules.

    Parameters
    ----------
    timeout_ns : int
        Watchdog time [ns].
    u_max : float
        Largest valid command magnitude [V].

    Examples
    --------
    >>> wd = CommandWatchdog(timeout_ns=20_000_000, u_max=10.0)
    >>> wd.offer(2.0, now_ns=0), wd.command(now_ns=1_000_000)
    (True, 2.0)
    >>> wd.command(now_ns=30_000_000), wd.tripped, wd.watchdog_events
    (0.0, True, 1)
    """

    def __init__(self, timeout_ns: int, u_max: float) -> None:
        self.timeout_ns = int(timeout_ns)
        self.u_max = float(u_max)
        self._u = 0.0
        self._last_valid_ns = 0
        self.refused = False
        self.tripped = False
        self._new_trip = False
        self.watchdog_events = 0
        self.refused_commands = 0

    def configure(self, timeout_ns: int, u_max: float) -> None:
        """New limits from the next command on (the state of the rule is kept)."""
        self.timeout_ns = int(timeout_ns)
        self.u_max = float(u_max)

    def offer(self, u: float, now_ns: int, stamp_ns: int = 0) -> bool:
        """A command of ``u`` [V] stamped ``stamp_ns`` (the state it answers; 0: unknown)
        arrived at ``now_ns``; False if it was refused."""
        if not math.isfinite(u) or abs(u) > self.u_max:
            self.refused_commands += 1
            self.refused = True
            self._u = 0.0
            return False
        self.refused = False
        self._u = float(u)
        fresh_ns = int(now_ns) if stamp_ns <= 0 else min(int(now_ns), int(stamp_ns))
        self._last_valid_ns = max(self._last_valid_ns, fresh_ns)
        return True

    def command(self, now_ns: int) -> float:
        """The voltage [V] applied over the next period; updates :attr:`tripped`.

        A newly tripped watchdog increments :attr:`watchdog_events` (see :meth:`just_tripped`).
        """
        late = now_ns - self._last_valid_ns > self.timeout_ns
        self._new_trip = late and not self.tripped
        if self._new_trip:
            self.watchdog_events += 1
        self.tripped = late
        return 0.0 if (late or self.refused) else self._u

    def just_tripped(self) -> bool:
        """Whether the last :meth:`command` tripped the watchdog (for a log line)."""
        return self._new_trip

    def reset(self, now_ns: int) -> None:
        """Valve closed, flags cleared, the watchdog time starts again at ``now_ns``."""
        self._u = 0.0
        self.refused = False
        self.tripped = False
        self._last_valid_ns = int(now_ns)

    def close(self) -> None:
        """Close the valve (0 V) until the next valid command (the way out on shutdown)."""
        self._u = 0.0
