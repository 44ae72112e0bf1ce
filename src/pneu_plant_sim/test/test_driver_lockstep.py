"""Tests of pneu_plant_sim.driver.lockstep (closing the loop, timeouts, free run, pacing)."""

import pytest

from pneu_plant_sim.driver.lockstep import FREE_RUN_BURST, Lockstep

DT = 1e-3


def test_lockstep_open_loop_free_runs_at_real_time_pace():
    """While open, each tick takes the periods due since the last one."""
    ls = Lockstep(DT, 2.0, 0.0, now_s=100.0)
    assert ls.tick(100.0, False).steps == 1
    assert ls.tick(100.0045, False).steps == 4
    assert ls.tick(100.0045, True).steps == 0


def test_lockstep_free_run_burst_is_bounded_and_reanchored():
    """A long stall gives at most FREE_RUN_BURST steps, then the pace restarts from now."""
    ls = Lockstep(DT, 2.0, 0.0, now_s=0.0)
    assert ls.tick(1.0, False).steps == FREE_RUN_BURST
    assert ls.tick(1.0, False).steps == 1   # re-anchored at 1.0: due again at once
    assert ls.tick(1.0005, False).steps == 0


def test_lockstep_only_the_answer_to_the_current_state_closes_the_loop():
    """A command with another stamp neither steps nor closes the loop."""
    ls = Lockstep(DT, 2.0, 0.0, now_s=0.0)
    assert not ls.answers(5, 6) and not ls.locked
    assert ls.answers(6, 6) and ls.locked
    assert ls.tick(1.0, True).steps == 0   # closed: no free run within the timeout


def test_lockstep_silent_commander_times_out_and_opens_the_loop():
    """No answer within timeout_s: a counted timeout, then free run."""
    ls = Lockstep(DT, 2.0, 0.0, now_s=0.0)
    ls.answers(0, 0)
    ls.published(1.0)
    assert ls.tick(2.9, True).steps == 0
    tick = ls.tick(3.0, True)
    assert tick.timed_out and tick.opened == 'the commander is silent' and tick.steps == 1
    assert ls.timeouts == 1 and not ls.locked


def test_lockstep_lost_commander_opens_the_loop_without_a_timeout():
    """Nobody publishes commands any more: open loop, not a fault."""
    ls = Lockstep(DT, 2.0, 0.0, now_s=0.0)
    ls.answers(0, 0)
    tick = ls.tick(0.001, False)
    assert tick.opened == 'nobody publishes valve_command any more' and not tick.timed_out
    assert ls.timeouts == 0


def test_lockstep_pace_limits_the_real_time_factor():
    """max_rtf 2: 10 ms of sim time may take no less than 5 ms of wall time."""
    ls = Lockstep(DT, 2.0, 2.0, now_s=0.0)
    assert ls.pace(0.0, 10_000_000) == 0.0   # open loop: never paced
    ls.answers(0, 0)
    assert ls.pace(0.001, 10_000_000) == pytest.approx(0.004)
    assert ls.pace(0.006, 10_000_000) == 0.0
    assert ls.pace(1.0, 10_000_000) == 0.0   # far behind: re-anchored at (1.0, 10 ms)
    assert ls.pace(1.0, 12_000_000) == pytest.approx(0.001)
    ls.configure(2.0, 0.0)
    assert ls.pace(1.0, 50_000_000) == 0.0
