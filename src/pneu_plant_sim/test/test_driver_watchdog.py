"""Tests of pneu_plant_sim.driver.watchdog (refused commands, the watchdog time)."""

import math

import pytest

from pneu_plant_sim.driver.watchdog import CommandWatchdog

MS = 1_000_000


def test_watchdog_valid_command_is_in_force_until_the_timeout():
    """A valid command holds for timeout_ns, then 0 V and one counted event."""
    wd = CommandWatchdog(20 * MS, 10.0)
    assert wd.offer(3.0, 0)
    assert wd.command(20 * MS) == 3.0 and not wd.tripped
    assert wd.command(21 * MS) == 0.0 and wd.tripped and wd.just_tripped()
    assert wd.command(22 * MS) == 0.0 and not wd.just_tripped()
    assert wd.watchdog_events == 1
    assert wd.offer(-1.0, 30 * MS) and wd.command(31 * MS) == -1.0 and not wd.tripped


@pytest.mark.parametrize('u', [math.nan, math.inf, -math.inf, 10.5, -11.0])
def test_watchdog_refuses_bad_commands_and_closes_the_valve(u):
    """NaN, inf or |u| > u_max: refused, 0 V at once, counted; the next valid one reopens."""
    wd = CommandWatchdog(20 * MS, 10.0)
    wd.offer(2.0, 0)
    assert not wd.offer(u, MS)
    assert wd.refused and wd.refused_commands == 1 and wd.command(2 * MS) == 0.0
    assert wd.offer(10.0, 3 * MS) and not wd.refused and wd.command(4 * MS) == 10.0


def test_watchdog_reset_and_close():
    """Reset closes the valve and restarts the watchdog time; close holds 0 V."""
    wd = CommandWatchdog(20 * MS, 10.0)
    wd.offer(2.0, 0)
    wd.command(50 * MS)
    wd.reset(100 * MS)
    assert not wd.tripped and not wd.refused and wd.command(110 * MS) == 0.0
    assert not wd.tripped
    wd.offer(4.0, 111 * MS)
    wd.close()
    assert wd.command(112 * MS) == 0.0


def test_watchdog_configure_changes_the_limits():
    """Configure applies a new timeout and u_max."""
    wd = CommandWatchdog(20 * MS, 10.0)
    wd.configure(5 * MS, 2.0)
    assert not wd.offer(3.0, 0)
    assert wd.offer(1.5, 0) and wd.command(6 * MS) == 0.0 and wd.tripped


def test_a_late_command_is_as_old_as_its_state():
    """A command stamped with an old state renews the watchdog only up to that stamp: arriving
    after the trip it cannot reopen the valve; a fresh one does; unstamped ones count from
    their arrival."""
    wd = CommandWatchdog(20 * MS, 10.0)
    assert wd.offer(2.0, 1 * MS, stamp_ns=1 * MS) and wd.command(2 * MS) == 2.0
    assert wd.command(22 * MS) == 0.0 and wd.tripped          # nothing for 21 ms
    # queued while the driver was starved: answers the state of 5 ms, arrives at 30 ms
    assert wd.offer(2.0, 30 * MS, stamp_ns=5 * MS)
    assert wd.command(30 * MS) == 0.0 and wd.tripped and wd.watchdog_events == 1
    assert wd.offer(3.0, 31 * MS, stamp_ns=30 * MS) and wd.command(31 * MS) == 3.0
    # an older stamp after a newer one does not move the watchdog time back
    assert wd.offer(3.0, 32 * MS, stamp_ns=2 * MS) and wd.command(49 * MS) == 3.0
    assert wd.command(51 * MS) == 0.0
    # a stamp ahead of the driver's clock counts as now; no stamp counts from the arrival
    assert wd.offer(1.0, 60 * MS, stamp_ns=10_000 * MS) and wd.command(79 * MS) == 1.0
    assert wd.offer(1.0, 100 * MS) and wd.command(119 * MS) == 1.0
    assert wd.command(121 * MS) == 0.0
