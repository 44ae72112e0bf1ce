"""Timing of a bag replay: when each recorded message is due, without ROS.

The ``replay_bag`` node (:mod:`ca_tuner.ros.replay_node`) publishes what :func:`replay_plan` lists,
each message when the :class:`ReplayClock` reaches its :attr:`PlanItem.due_ns` (record time).
Replay time 0 is the log time ``origin + start_offset``; at a constant rate, a message logged
at ``t`` is due at ``(t - origin - offset) / rate`` of wall time (:func:`replay_schedule`).

:class:`ReplayCursor` is where a replay of such a plan stands (the next message, the passes, the
counts), :func:`rate_reason` the check of the node's ``rate`` parameter.

Recorded valve commands (:data:`COMMAND_TOPIC`) drive whatever valve listens on the replay's
namespace, a live ``plant_sim`` or a real driver: they are replayed only when asked
(``publish_commands``), never as part of a ``topics`` choice (:func:`replayed_items`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Generic, NamedTuple, TypeVar

import numpy as np

from ca_tuner.bags.io import BagMessages
from ca_tuner.errors import BagError, TunerError

T = TypeVar('T', bound=tuple[Any, ...])
M = TypeVar('M')

#: ``--topics`` choices -> relative topic names replayed, in tie-breaking order
TOPIC_CHOICES: dict[str, tuple[str, ...]] = {
    'setpoint': ('setpoint',),
    'state': ('state',),
    'both': ('setpoint', 'state'),
}


#: the recorded valve commands: replayed beside the ``topics`` choice only when asked
COMMAND_TOPIC = 'valve_command'


class Schedule(NamedTuple):
    """Due times of one pass over a stream of messages.

    Attributes
    ----------
    index : np.ndarray
        Indices into the log times of the messages replayed, in order [-].
    due_ns : np.ndarray
        Time after the replay's start at which each is due [ns], non-decreasing (int64).
    duration_ns : int
        Length of one pass, from replay time 0 to the end of the record [ns]; the next pass of
        a looped replay starts there.
    """

    # the field shadows tuple.index (a method); its name is part of the record's API
    index: np.ndarray  # type: ignore[assignment]
    due_ns: np.ndarray
    duration_ns: int


class PlanItem(NamedTuple):
    """One message of a replay: due time [ns], relative topic name, rosbags message."""

    due_ns: int
    topic: str
    msg: Any


def check_rate(rate: float | str) -> float:
    """Return ``rate`` (a number, or its text on a command line) as a float if it is a finite
    factor > 0, else raise :class:`TunerError`."""
    try:
        value = float(rate)
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and value > 0.0):
        msg = f'rate must be a finite factor > 0, got {rate!r}'
        raise TunerError(msg)
    return value


def replay_schedule(
    log_times_ns: Sequence[int] | np.ndarray,
    rate: float = 1.0,
    *,
    start_offset_s: float = 0.0,
    origin_ns: int | None = None,
    end_ns: int | None = None,
    carry_in: bool = False,
) -> Schedule:
    """When each message of a recorded stream is due in a replay at ``rate`` times real time.

    Parameters
    ----------
    log_times_ns : sequence of int
        Log times of the stream [ns], non-decreasing.
    rate : float
        Speed factor [-]: 2.0 replays twice as fast (every gap halved).
    start_offset_s : float
        Skip this much of the record [s of log time], measured from ``origin_ns``.
    origin_ns : int, optional
        Log time of the record's start [ns] (default: the first log time). Give the earliest
        log time of all streams to keep several streams aligned.
    end_ns : int, optional
        Log time of the record's end [ns] (default: the last log time); sets ``duration_ns``.
    carry_in : bool
        Also replay the last message logged before the start, due at 0: the value in force at
        the offset (a held setpoint). Skipped if another message is logged exactly at the start.

    Returns
    -------
    Schedule
        ``due_ns = round((t - origin_ns - offset) / rate)`` of every message logged at or after
        the start, and ``duration_ns = round((end_ns - origin_ns - offset) / rate)``.

    Raises
    ------
    TunerError
        For a bad rate, a negative or non-finite offset, unsorted log times, or a start beyond
        the end of the record.

    Examples
    --------
    >>> s = replay_schedule([0, 200_000_000, 300_000_000], rate=2.0)
    >>> s.due_ns.tolist(), s.duration_ns
    ([0, 100000000, 150000000], 150000000)
    """
    rate = check_rate(rate)
    if not (math.isfinite(start_offset_s) and start_offset_s >= 0.0):
        msg = f'start offset must be a finite time >= 0 s, got {start_offset_s!r}'
        raise TunerError(msg)
    t = np.asarray(log_times_ns, dtype=np.int64)
    if t.ndim != 1:
        msg = f'log times must be one-dimensional, got shape {t.shape!r}'
        raise TunerError(msg)
    if np.any(np.diff(t) < 0):
        msg = 'log times must be non-decreasing'
        raise TunerError(msg)
    if origin_ns is None:
        origin_ns = int(t[0]) if t.size else 0
    if end_ns is None:
        end_ns = int(t[-1]) if t.size else origin_ns
    start_ns = int(origin_ns) + round(start_offset_s * 1e9)
    if start_ns > end_ns:
        msg = (f'start offset {start_offset_s!r} s is beyond the end of the record '
               f'({(end_ns - origin_ns) * 1e-9!r} s)')
        raise TunerError(msg)
    first = int(np.searchsorted(t, start_ns, side='left'))
    index = np.arange(first, t.size)
    if carry_in and first > 0 and not (first < t.size and t[first] == start_ns):
        index = np.concatenate(([first - 1], index))
    rel = np.maximum(t[index] - start_ns, 0)
    due = np.round(rel / rate).astype(np.int64)
    return Schedule(index=index, due_ns=due, duration_ns=round((end_ns - start_ns) / rate))


class ReplayClock:
    """Record time [ns] of a replay as a function of steady wall time, at a changeable rate.

    Record time is the time axis of :func:`replay_plan` (log time since the replay's start);
    it runs ``rate`` times as fast as the wall clock. Changing the rate re-anchors the clock at
    the moment of the change, so what has been replayed stays replayed and what is ahead is
    stretched or compressed from there on.

    Parameters
    ----------
    rate : float
        Speed factor [-].
    start_wall_ns : int
        Wall time of record time 0 [ns] (e.g. ``time.monotonic_ns()``).

    Examples
    --------
    >>> clock = ReplayClock(2.0, start_wall_ns=1_000)
    >>> clock.wall_ns(400), clock.record_ns(1_100)
    (1200, 200)
    >>> clock.set_rate(1.0, wall_ns=1_100)
    >>> clock.wall_ns(400)
    1300
    """

    def __init__(self, rate: float, start_wall_ns: int) -> None:
        self.rate = check_rate(rate)
        self._wall0 = int(start_wall_ns)
        self._record0 = 0

    def record_ns(self, wall_ns: int) -> int:
        """Record time [ns] reached at wall time ``wall_ns`` [ns]."""
        return self._record0 + round((int(wall_ns) - self._wall0) * self.rate)

    def wall_ns(self, record_ns: int) -> int:
        """Wall time [ns] at which record time ``record_ns`` [ns] is due."""
        return self._wall0 + round((int(record_ns) - self._record0) / self.rate)

    def set_rate(self, rate: float, wall_ns: int) -> None:
        """Run at ``rate`` from wall time ``wall_ns`` [ns] on; raises TunerError for a bad rate."""
        rate = check_rate(rate)
        self._record0 = self.record_ns(wall_ns)
        self._wall0 = int(wall_ns)
        self.rate = rate


def rate_reason(value: Any) -> str | None:
    """Why ``value`` cannot be the replay's ``rate`` parameter (not a number, or not a finite
    factor > 0); None if it can.

    >>> rate_reason(2), rate_reason(True)
    (None, 'rate must be a number, got True')
    """
    try:
        if isinstance(value, bool) or not isinstance(value, int | float):
            msg = f'rate must be a number, got {value!r}'
            raise TunerError(msg)
        check_rate(value)
    except TunerError as err:
        return str(err)
    return None


class ReplayCursor(Generic[M]):
    """Where a replay of ``plan`` stands: the next message, the passes done, the counts.

    The caller asks :meth:`wait_ns` how long until the next message is due, and takes it with
    :meth:`take` once due. The clock starts with :meth:`start`; a looped replay starts its next
    pass ``duration_ns`` [ns, record time] after the previous one.

    Parameters
    ----------
    plan : sequence of (int, str, message)
        Record time [ns], relative topic and message, in publishing order (not empty).
    duration_ns : int
        Record time of one pass [ns].
    loop : bool
        Replay until stopped.

    Examples
    --------
    >>> cur = ReplayCursor([(0, 'setpoint', 'a'), (100, 'state', 'b')], 100)
    >>> cur.start(2.0, wall_ns=1_000)
    >>> cur.wait_ns(1_000), cur.take(), cur.wait_ns(1_010), cur.take()
    (0, ('setpoint', 'a'), 40, ('state', 'b'))
    >>> cur.wait_ns(1_100), cur.passes, cur.published
    (None, 1, {'setpoint': 1, 'state': 1})
    """

    def __init__(self, plan: Sequence[tuple[int, str, M]], duration_ns: int, *,
                 loop: bool = False) -> None:
        if not plan:
            msg = 'a replay needs at least one message, got an empty plan'
            raise TunerError(msg)
        self.plan = list(plan)
        self.duration_ns = int(duration_ns)
        self.loop = bool(loop)
        #: messages published per topic, in the order of the topics' first messages
        self.published = {topic: 0 for topic in dict.fromkeys(t for _, t, _ in self.plan)}
        #: full passes over the plan
        self.passes = 0
        #: the replay's clock, None until :meth:`start`
        self.clock: ReplayClock | None = None
        self._k = 0
        self._ended = False

    def start(self, rate: float, wall_ns: int) -> None:
        """Start the replay at wall time ``wall_ns`` [ns] at ``rate`` [-]."""
        self.clock = ReplayClock(rate, wall_ns)

    def set_rate(self, rate: float, wall_ns: int) -> None:
        """Run at ``rate`` from wall time ``wall_ns`` [ns] on (nothing before :meth:`start`)."""
        if self.clock is not None:
            self.clock.set_rate(rate, wall_ns)

    @property
    def done(self) -> bool:
        """Whether a replay without ``loop`` has finished its pass."""
        return self.passes > 0 and not self.loop

    def wait_ns(self, now_ns: int) -> int | None:
        """Wall time [ns] from ``now_ns`` [ns] until the next message is due (<= 0: due now);
        None once the pass of a replay without ``loop`` is over."""
        if self.clock is None:
            msg = 'the replay has not started: call start() first'
            raise TunerError(msg)
        if self._ended:
            return None
        if self._k == len(self.plan):
            self.passes += 1
            if not self.loop:
                self._ended = True
                return None
            self._k = 0
        due = self.plan[self._k][0]
        return self.clock.wall_ns(self.passes * self.duration_ns + due) - now_ns

    def take(self) -> tuple[str, M]:
        """The next message ``(topic, message)``, counted as published."""
        _, topic, msg = self.plan[self._k]
        self._k += 1
        self.published[topic] += 1
        return topic, msg


def replay_plan(
    bag: BagMessages, topics: str = 'setpoint', *, start_offset_s: float = 0.0,
    commands: bool = False
) -> tuple[list[PlanItem], int]:
    """The messages of one replay pass of ``bag`` at rate 1, in publishing order.

    Time 0 is the earliest log time of any episode topic of the bag (not only the replayed
    ones), so that a setpoint recorded 0.2 s into a run is replayed 0.2 s after the start; the
    pass ends at the latest log time of any episode topic. Setpoints are held values: with a
    start offset, the setpoint in force at the offset is replayed first, at 0. Messages due at
    the same time keep their log order, setpoints before states before commands.

    Parameters
    ----------
    bag : BagMessages
        The bag's episode topics (:func:`~ca_tuner.bags.io.read_messages`).
    topics : {'setpoint', 'state', 'both'}
        What to replay.
    start_offset_s : float
        Skip this much of the record [s].
    commands : bool
        Also list the recorded valve commands (:data:`COMMAND_TOPIC`), if the bag has any;
        whether they are published is :func:`replayed_items`' rule.

    Returns
    -------
    list of PlanItem, int
        The items, and the duration of the pass [ns] at rate 1.

    Raises
    ------
    BagError
        If the bag has no messages on the replayed topics.
    TunerError
        For an unknown ``topics`` or a bad offset (see :func:`replay_schedule`).
    """
    if topics not in TOPIC_CHOICES:
        msg = f'topics must be one of {sorted(TOPIC_CHOICES)}, got {topics!r}'
        raise TunerError(msg)
    names = TOPIC_CHOICES[topics]
    if not any(bag.topics.get(name) for name in names):
        where = ', '.join(f'{bag.namespace}/{name}' for name in names)
        msg = f'bag {str(bag.path)!r} has no messages on {where}'
        raise BagError(msg)
    every = [lt for msgs in bag.topics.values() for lt, _ in msgs]
    origin, end = min(every), max(every)
    items: list[tuple[int, int, int, PlanItem]] = []
    duration = 0
    for rank, name in enumerate((*names, COMMAND_TOPIC) if commands else names):
        stream = bag.topics.get(name) or []
        sched = replay_schedule([lt for lt, _ in stream], 1.0, start_offset_s=start_offset_s,
                                origin_ns=origin, end_ns=end, carry_in=name == 'setpoint')
        duration = sched.duration_ns
        for i, due in zip(sched.index.tolist(), sched.due_ns.tolist(), strict=True):
            items.append((due, rank, i, PlanItem(due, name, stream[i][1])))
    items.sort(key=lambda item: item[:3])
    return [item[3] for item in items], duration


def replayed_items(items: Sequence[T], publish_commands: bool, *, where: str = '') -> list[T]:
    """What a replay publishes of the plan ``items`` (``(due_ns, topic, msg)`` tuples such as
    :class:`PlanItem`): the recorded valve commands only with ``publish_commands``.

    Without it every :data:`COMMAND_TOPIC` item is dropped, so that a replay into a live axis
    never commands its valve; with it they are kept, and a plan without one is an error (the
    user asked for commands the bag does not hold).

    Raises
    ------
    BagError
        ``publish_commands`` and no command in ``items``, naming ``where`` (the bag's
        namespace).

    >>> plan = [(0, 'setpoint', 0.1), (0, 'valve_command', 2.0)]
    >>> replayed_items(plan, False)
    [(0, 'setpoint', 0.1)]
    >>> len(replayed_items(plan, True))
    2
    """
    if not publish_commands:
        return [item for item in items if item[1] != COMMAND_TOPIC]
    if not any(item[1] == COMMAND_TOPIC for item in items):
        msg = (f'publish_commands is true but there are no messages on '
               f'{where}/{COMMAND_TOPIC} to replay')
        raise BagError(msg)
    return list(items)


__all__ = ['COMMAND_TOPIC', 'PlanItem', 'ReplayClock', 'ReplayCursor', 'Schedule', 'TOPIC_CHOICES',
           'check_rate', 'rate_reason', 'replay_plan', 'replay_schedule', 'replayed_items']
