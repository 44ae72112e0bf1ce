"""Lockstep clock of the sim (ROS-free): when to step, wait, pace or free-run.

In lockstep the sim is the clock: it publishes the state at t_k and waits for the command that
answers it (its stamp is t_k). The loop counts as closed from the first such command. While it
is open (before, after a silent commander's timeout, or when nobody publishes commands) the sim
free-runs at real-time pace: a wall tick of :data:`LOCKSTEP_TICK_S`, at most
:data:`FREE_RUN_BURST` steps per tick, re-anchored when it falls behind; each state so reached
is uncommanded. A closed loop may be paced to at most ``max_rtf`` times real time.

Wall times are :func:`time.monotonic` seconds, sim times integer nanoseconds.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ['FREE_RUN_BURST', 'LOCKSTEP_TICK_S', 'Lockstep', 'Tick']

#: lockstep: wall period of the timer that times out a silent commander and free-runs [s]
LOCKSTEP_TICK_S = 0.005
#: lockstep free run: at most this many steps per timer tick, then the pace is re-anchored
FREE_RUN_BURST = 20
#: closed-loop pacing: a lag behind the paced schedule beyond this re-anchors it [s]
_PACE_SLACK_S = 0.1


class Tick(NamedTuple):
    """What one wall tick of the lockstep timer decided."""

    #: steps to take now without their commands (free run at real-time pace)
    steps: int
    #: why the loop was opened on this tick (None: it was not)
    opened: str | None = None
    #: whether it was opened by a timeout (a fault, counted in :attr:`Lockstep.timeouts`)
    timed_out: bool = False


class Lockstep:
    """Closed/open loop state of the lockstep clock.

    Parameters
    ----------
    dt_s : float
        Control period [s].
    timeout_s : float
        Wall time to wait for the command of the current state while a commander is
        connected [s].
    max_rtf : float
        Closed loop: at most this many times faster than real time (0: unpaced).
    now_s : float
        Wall time of the start [s].

    Examples
    --------
    >>> ls = Lockstep(dt_s=1e-3, timeout_s=2.0, max_rtf=0.0, now_s=0.0)
    >>> ls.tick(0.0105, commander_connected=False).steps   # open loop: real-time pace
    11
    >>> ls.answers(stamp_ns=11_000_000, current_ns=11_000_000), ls.locked
    (True, True)
    """

    def __init__(self, dt_s: float, timeout_s: float, max_rtf: float, now_s: float) -> None:
        self.dt_s = float(dt_s)
        self.timeout_s = float(timeout_s)
        self.max_rtf = float(max_rtf)
        self.locked = False
        self.timeouts = 0
        self._wait_start_s = now_s
        self._free_due_s = now_s
        self._pace_wall_s = now_s
        self._pace_sim_ns = 0

    def configure(self, timeout_s: float, max_rtf: float) -> None:
        """New timeout and pace from the next decision on."""
        self.timeout_s = float(timeout_s)
        self.max_rtf = float(max_rtf)

    def answers(self, stamp_ns: int, current_ns: int) -> bool:
        """A command stamped ``stamp_ns`` arrived; True if it answers the current state (then
        the loop is closed and the sim steps). See :attr:`locked` before the call for a log."""
        if stamp_ns != current_ns:
            return False
        self.locked = True
        return True

    def pace(self, now_s: float, t_ns: int) -> float:
        """Wall time to sleep [s] before the closed-loop step from sim time ``t_ns``.

        Sim time may lead wall time by the factor ``max_rtf``, measured from the last
        re-anchoring, so that a pause does not make the sim race afterwards.
        """
        if not (self.locked and self.max_rtf > 0.0):
            return 0.0
        due = self._pace_wall_s + (t_ns - self._pace_sim_ns) * 1e-9 / self.max_rtf
        if due > now_s:
            return due - now_s
        if now_s - due > _PACE_SLACK_S:
            self._pace_wall_s, self._pace_sim_ns = now_s, t_ns
        return 0.0

    def published(self, now_s: float) -> None:
        """A state was published at ``now_s``: its command is awaited from now."""
        self._wait_start_s = now_s

    def tick(self, now_s: float, commander_connected: bool) -> Tick:
        """One wall tick: time out a silent commander; while the loop is open, free-run."""
        opened: str | None = None
        timed_out = False
        if self.locked:
            if not commander_connected:
                opened = 'nobody publishes valve_command any more'
            elif now_s - self._wait_start_s >= self.timeout_s:
                self.timeouts += 1
                opened, timed_out = 'the commander is silent', True
            else:
                return Tick(0)
            self.locked = False
            self._free_due_s = now_s
        steps = 0
        while now_s >= self._free_due_s and steps < FREE_RUN_BURST:
            self._free_due_s += self.dt_s
            steps += 1
        if now_s - self._free_due_s > FREE_RUN_BURST * self.dt_s:
            self._free_due_s = now_s  # fell behind (a busy machine): do not race to catch up
        return Tick(steps, opened, timed_out)
