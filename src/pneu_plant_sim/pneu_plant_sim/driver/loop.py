"""What each callback of the ``plant_sim`` node does, free of ROS (:class:`SimLoop`).

The node has four inputs (a valve command, its timer, a parameter change, a reset request) and
one output (a state, with ``/clock`` in lockstep). :class:`SimLoop` holds what they share: the
axis (:class:`~.axis.SimAxis`), the lockstep clock (:class:`~.lockstep.Lockstep`, lockstep
only), the latency statistics (:class:`~.latency.LatencyStats`), the conflict-report throttle
(:class:`~.reports.ConflictReport`) and the ``/clock`` schedule, and returns to the node what to
log (the lines of :mod:`.reports`) and what to publish (:mod:`.fields`). The node keeps what
needs ROS: the publisher count and names of the command topic, the messages, the sleep of the
closed-loop pace and the throttling of its log lines.

The clocks are given as functions, read where the node read them: ``wall_s`` the monotonic
wall clock [s] (:func:`time.monotonic`), ``node_ns`` the node's clock [ns] (wall or ROS time).
The sim's own clock is :meth:`SimLoop.clock_ns`: sim time in lockstep, ``node_ns`` in real time.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

from ..errors import PlantError
from .axis import SimAxis
from .config import SimConfig
from .fields import state_fields
from .latency import LatencyStats
from .lockstep import Lockstep
from .reports import (
    ConflictReport,
    conflict_line,
    lockstep_open_line,
    lockstep_timeout_line,
    refused_line,
    reset_message,
    watchdog_line,
)

__all__ = ['Answer', 'FreeRun', 'Outgoing', 'SimLoop', 'Stepped']


class Answer(NamedTuple):
    """What a valve command decided."""

    #: warning of a refused command (None: taken)
    refused: str | None
    #: lockstep: it closed the loop (log :data:`~.reports.LOCKSTEP_CLOSED`)
    closed: bool
    #: lockstep: it answers the current state: sleep :meth:`SimLoop.pace`, then step
    step: bool


class Stepped(NamedTuple):
    """What one period of the axis asks the node to log."""

    #: warning: the watchdog tripped in this period (None: it did not)
    watchdog: str | None
    #: log the commander conflict now (look the publishers up, :meth:`SimLoop.report_conflict`)
    conflict: bool
    #: one commander again (log :data:`~.reports.RESUMED`), when no conflict is logged
    resumed: bool


class Outgoing(NamedTuple):
    """The state to publish now."""

    #: ``ActuatorState`` field values but the header (:func:`~.fields.state_fields`)
    fields: dict[str, Any]
    #: header stamp [ns]: sim time in lockstep, the node's clock in real time
    stamp_ns: int
    #: lockstep: publish ``/clock`` with this stamp too
    clock: bool


class FreeRun(NamedTuple):
    """What one wall tick of the lockstep timer asks the node to do."""

    #: error: a silent commander timed out (None: none)
    timeout: str | None
    #: warning: the loop was opened (None: it was not)
    opened: str | None
    #: uncommanded steps to take now
    steps: int


class SimLoop:
    """The sim behind the node's callbacks.

    Parameters
    ----------
    config : SimConfig
        The validated start configuration.
    wall_s : callable
        Monotonic wall clock [s].
    node_ns : callable
        The node's clock [ns].
    """

    def __init__(self, config: SimConfig, wall_s: Callable[[], float],
                 node_ns: Callable[[], int]) -> None:
        self._wall_s, self._node_ns = wall_s, node_ns
        self.axis = SimAxis(config)
        self.lockstep = Lockstep(config.dt_s, config.lockstep_timeout_s, config.lockstep_max_rtf,
                                 wall_s()) if config.lockstep else None
        self.latency = LatencyStats(node_ns())
        self.conflicts = ConflictReport()
        self._next_clock_ns = 0

    @property
    def config(self) -> SimConfig:
        """The configuration in force."""
        return self.axis.config

    def reconfigure(self, values: Mapping[str, Any]) -> str | None:
        """Apply the parameter ``values`` (every parameter, the changed ones included) from the
        next step; the reason of a refusal (nothing changed then), None when applied."""
        try:
            cfg = self.config.changed(values)
        except PlantError as err:
            return str(err)
        self.axis.reconfigure(cfg)
        if self.lockstep is not None:
            self.lockstep.configure(cfg.lockstep_timeout_s, cfg.lockstep_max_rtf)
        return None

    def clock_ns(self) -> int:
        """The sim's clock [ns]: sim time in lockstep, the node's clock in real time."""
        if self.lockstep is not None:
            return self.axis.t_ns
        return self._node_ns()

    def command(self, voltage: float, stamp_ns: int) -> Answer:
        """A valve command of ``voltage`` [V] stamped ``stamp_ns`` [ns] arrived: offered to the
        watchdog; in lockstep it may answer the current state, in real time its latency is
        recorded while ``latency_report_period_s > 0``."""
        refused = None
        if not self.axis.watchdog.offer(voltage, self.clock_ns(), stamp_ns):
            refused = refused_line(voltage, self.config.params.u_max)
        if self.lockstep is not None:
            was_locked = self.lockstep.locked
            step = self.lockstep.answers(stamp_ns, self.axis.t_ns)
            return Answer(refused, step and not was_locked, step)
        if self.config.latency_report_period_s > 0.0:
            self.latency.command(stamp_ns, self._node_ns())
        return Answer(refused, False, False)

    def pace(self) -> float:
        """Lockstep: wall time [s] to sleep before the closed-loop step (``lockstep_max_rtf``)."""
        assert self.lockstep is not None
        return self.lockstep.pace(self._wall_s(), self.axis.t_ns)

    def step(self, publishers: int, *, uncommanded: bool = False) -> Stepped:
        """One period with ``publishers`` matched on ``valve_command``; ``uncommanded``: a free
        run step (its state is flagged ``STATUS_UNCOMMANDED``)."""
        if uncommanded:
            self.axis.uncommanded = True
        self.axis.step(self.clock_ns(), publishers)
        guard = self.axis.commanders
        watchdog = (watchdog_line(self.config.watchdog_s)
                    if self.axis.watchdog.just_tripped() else None)
        conflict = self.conflicts.due(blocked=guard.blocked, publishers=guard.publishers,
                                      new_conflict=guard.just_conflicted(), now_s=self._wall_s())
        return Stepped(watchdog, conflict, self.axis.resumed)

    def report_conflict(self, topic: str, names: Sequence[str]) -> str:
        """The conflict error naming the nodes ``names`` that publish on ``topic``; it is
        logged now (the throttle starts again)."""
        self.conflicts.reported(names, self._wall_s())
        return conflict_line(self.axis.commanders, topic, names,
                                     self.config.commander_quiet_s)

    def sample(self) -> Outgoing:
        """The state to publish now, its stamp and whether ``/clock`` is due (at most every
        ``clock_period_s`` of sim time)."""
        fields = state_fields(self.axis.sample())
        if self.lockstep is None:
            return Outgoing(fields, self._node_ns(), False)
        t_ns = self.axis.t_ns
        clock = t_ns >= self._next_clock_ns
        if clock:
            self._next_clock_ns = t_ns + round(self.config.clock_period_s * 1e9)
        return Outgoing(fields, t_ns, clock)

    def published(self, stamp_ns: int) -> None:
        """The state stamped ``stamp_ns`` [ns] went out (its command is awaited from now)."""
        self.latency.published(stamp_ns)
        if self.lockstep is not None:
            self.lockstep.published(self._wall_s())

    def realtime_tick(self) -> str | None:
        """Real time, after the timer's step: count the tick while latency reports are on;
        the report line when one is due (None: not)."""
        period_ns = round(self.config.latency_report_period_s * 1e9)
        if not period_ns:
            return None
        self.latency.tick()
        now = self._node_ns()
        return self.latency.report(now).text() if self.latency.due(now, period_ns) else None

    def lockstep_tick(self, commander_connected: bool) -> FreeRun:
        """Lockstep, one wall tick: time out a silent commander; while the loop is open,
        the free-run steps due (take each with ``step(..., uncommanded=True)``)."""
        assert self.lockstep is not None
        ls = self.lockstep
        tick = ls.tick(self._wall_s(), commander_connected)
        timeout = (lockstep_timeout_line(self.axis.t_ns, ls.timeout_s, ls.timeouts)
                   if tick.timed_out else None)
        opened = None if tick.opened is None else lockstep_open_line(tick.opened)
        return FreeRun(timeout, opened, tick.steps)

    def reset(self) -> tuple[int, str]:
        """Reset the axis (:meth:`~.axis.SimAxis.reset`): the stamp [ns] of its first state and
        the service's answer (:func:`~.reports.reset_message`). In lockstep the node publishes
        the reset state at once."""
        first_ns = self.axis.reset(self.clock_ns())
        return first_ns, reset_message(self.config, first_ns, self.axis.episode)
