"""Tests of the replay cursor and the rate check without ROS (the schedule and the plan are
tested in the repository's test/test_replay_bag.py)."""

from __future__ import annotations

import doctest

import pytest

from ca_tuner.bags import replay
from ca_tuner.bags.replay import ReplayCursor, rate_reason
from ca_tuner.errors import TunerError

MS = 1_000_000  # [ns]
PLAN = [(0, 'setpoint', 'a'), (100 * MS, 'state', 'b'), (100 * MS, 'setpoint', 'c')]


def test_doctests() -> None:
    assert doctest.testmod(replay).failed == 0


@pytest.mark.parametrize(('value', 'reason'), [
    (1, None), (0.25, None),
    (0, 'rate must be a finite factor > 0, got 0'),
    (-2.0, 'rate must be a finite factor > 0, got -2.0'),
    (float('inf'), 'rate must be a finite factor > 0, got inf'),
    ('2', "rate must be a number, got '2'"),
    (False, 'rate must be a number, got False'),
])
def test_rate_reason(value: object, reason: str | None) -> None:
    assert rate_reason(value) == reason


def test_cursor_one_pass_counts_and_ends() -> None:
    """Each message is due at its record time over the rate; the pass ends once."""
    cur = ReplayCursor(PLAN, 200 * MS)
    assert cur.published == {'setpoint': 0, 'state': 0} and cur.clock is None
    cur.start(2.0, wall_ns=0)
    assert cur.wait_ns(0) == 0 and cur.take() == ('setpoint', 'a')
    assert cur.wait_ns(10 * MS) == 40 * MS  # due at 50 ms of wall time
    assert cur.wait_ns(60 * MS) == -10 * MS and cur.take() == ('state', 'b')
    assert cur.wait_ns(60 * MS) == -10 * MS and cur.take() == ('setpoint', 'c')
    assert not cur.done
    assert cur.wait_ns(60 * MS) is None and cur.done and cur.passes == 1
    assert cur.wait_ns(70 * MS) is None and cur.passes == 1  # ended: not counted again
    assert cur.published == {'setpoint': 2, 'state': 1}


def test_cursor_loop_starts_each_pass_a_duration_later() -> None:
    cur = ReplayCursor(PLAN, 200 * MS, loop=True)
    cur.start(1.0, wall_ns=0)
    for _ in range(3):
        cur.wait_ns(0)
        cur.take()
    assert cur.wait_ns(0) == 200 * MS and cur.passes == 1 and not cur.done
    assert cur.take() == ('setpoint', 'a')
    assert cur.wait_ns(0) == 300 * MS
    assert cur.published == {'setpoint': 3, 'state': 1}


def test_cursor_rate_change_applies_from_its_moment() -> None:
    """A rate change re-anchors the clock; before start() it changes nothing."""
    cur = ReplayCursor(PLAN, 200 * MS)
    cur.set_rate(4.0, wall_ns=0)
    with pytest.raises(TunerError, match='start'):
        cur.wait_ns(0)
    cur.start(1.0, wall_ns=0)
    cur.wait_ns(0)
    cur.take()
    cur.set_rate(2.0, wall_ns=50 * MS)  # record time 50 ms reached; 50 ms left at 2x
    assert cur.wait_ns(50 * MS) == 25 * MS
    with pytest.raises(TunerError, match='rate'):
        cur.set_rate(0.0, wall_ns=60 * MS)


def test_cursor_empty_plan_refused() -> None:
    with pytest.raises(TunerError, match='empty plan'):
        ReplayCursor([], 0)
