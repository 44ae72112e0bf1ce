"""One commander per valve (the driver contract; ROS-free).

A valve listens to whoever publishes on its ``valve_command`` topic. Two commanders on one valve
(a second controller started by mistake, a launch file started twice) fight over the piston, so
the driver refuses them all: while more than one publisher is matched on ``valve_command``,
every command is refused and the valve stays closed (0 V). Once a single publisher (or none) is
left, commands are taken again only after ``quiet_ns`` of the driver's clock without a second
one, so that a flickering graph does not toggle the valve; the first state after that carries
``STATUS_RESET`` so that the remaining controller restarts from clean filters (no jump from a
derivative or an integral of the fight).

Times are integer nanoseconds of the driver's clock (sim time in lockstep, the node's clock in
real time).
"""

from __future__ import annotations

__all__ = ['CommanderGuard']


class CommanderGuard:
    """Whether commands are taken, from the number of publishers matched on ``valve_command``.

    Parameters
    ----------
    quiet_ns : int
        Time [ns] with at most one publisher before commands are taken again.

    Examples
    --------
    >>> g = CommanderGuard(quiet_ns=500_000_000)
    >>> g.update(1, now_ns=0), g.update(2, now_ns=1_000_000), g.conflicts
    (True, False, 1)
    >>> g.update(1, now_ns=400_000_000), g.update(1, now_ns=501_000_000), g.just_resumed()
    (False, True, True)
    """

    def __init__(self, quiet_ns: int) -> None:
        self.configure(quiet_ns)
        #: whether commands are refused now (more than one commander, or not quiet yet)
        self.blocked = False
        #: conflicts seen (each run of more than one publisher counts once)
        self.conflicts = 0
        #: publishers matched at the last update
        self.publishers = 0
        self._conflict = False
        self._last_conflict_ns = 0
        self._new_conflict = False
        self._resumed = False

    def configure(self, quiet_ns: int) -> None:
        """A new quiet time [ns] from the next update on (the state is kept)."""
        if quiet_ns < 0:
            raise ValueError(f'quiet_ns = {quiet_ns!r} must be >= 0')
        self.quiet_ns = int(quiet_ns)

    def update(self, publishers: int, now_ns: int) -> bool:
        """``publishers`` are matched on ``valve_command`` at ``now_ns``; whether commands are
        taken now."""
        self.publishers = int(publishers)
        conflict = self.publishers > 1
        self._new_conflict = conflict and not self._conflict
        if self._new_conflict:
            self.conflicts += 1
        self._conflict = conflict
        if conflict:
            self.blocked = True
            self._last_conflict_ns = int(now_ns)
        elif self.blocked and now_ns - self._last_conflict_ns >= self.quiet_ns:
            self.blocked = False
            self._resumed = True
        return not self.blocked

    def just_conflicted(self) -> bool:
        """Whether the last :meth:`update` started a conflict (for a log line)."""
        return self._new_conflict

    def just_resumed(self) -> bool:
        """Whether commands were taken again since the last call (one-shot)."""
        resumed, self._resumed = self._resumed, False
        return resumed
