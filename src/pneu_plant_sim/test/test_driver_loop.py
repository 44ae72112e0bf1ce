"""Tests of pneu_plant_sim.driver.loop (what each node callback does), with fake clocks."""

import pytest

from pneu_plant_sim.driver import STATUS_BITS, SimConfig, SimLoop, parameter_table, reports

MS = 1_000_000


class Clocks:
    """A wall clock [s] and a node clock [ns] that move only when told."""

    def __init__(self) -> None:
        self.wall, self.node = 100.0, 5_000 * MS

    def wall_s(self) -> float:
        return self.wall

    def node_ns(self) -> int:
        return self.node


def _values(**changes: object) -> dict[str, object]:
    values = {name: default for name, default, *_ in parameter_table()}
    values.update(changes)
    return values


def _loop(**changes: object) -> tuple[SimLoop, Clocks]:
    clocks = Clocks()
    return SimLoop(SimConfig.from_values(_values(**changes)), clocks.wall_s,
                   clocks.node_ns), clocks


def test_realtime_stamps_and_latency_reports() -> None:
    """Real time: the node's clock stamps each state; with a report period the latency of the
    commands is reported when the period is over, never without one."""
    loop, clocks = _loop(latency_report_period_s=0.01)
    assert loop.lockstep is None and loop.clock_ns() == clocks.node
    out = loop.sample()
    assert (out.stamp_ns, out.clock) == (clocks.node, False)
    loop.published(out.stamp_ns)
    clocks.node += 300_000
    assert loop.command(1.0, out.stamp_ns) == (None, False, False)
    assert loop.step(1) == (None, False, False)
    assert loop.realtime_tick() is None
    clocks.node += 10 * MS
    line = loop.realtime_tick()
    assert line is not None and '1 commands, p50 0.300 ms' in line and '2 ticks' in line
    quiet, clocks = _loop()
    quiet.command(1.0, 1)
    clocks.node += 10**10
    assert quiet.realtime_tick() is None and quiet.latency.report(clocks.node).commands == 0


def test_refused_command_names_the_voltage() -> None:
    """A command beyond u_max is refused with the line naming it; the state says so."""
    loop, _ = _loop()
    answer = loop.command(12.0, 0)
    assert answer.refused == reports.refused_line(12.0, 10.0)
    loop.step(1)
    assert loop.sample().fields['status'] & STATUS_BITS['refused']


def test_lockstep_commands_close_the_loop_and_step() -> None:
    """Only the answer to the current state steps; the first one closes the loop."""
    loop, _ = _loop(clock_mode='lockstep')
    assert loop.clock_ns() == 0
    assert loop.command(0.5, 3) == (None, False, False)
    assert loop.command(0.5, 0) == (None, True, True)
    assert loop.pace() == 0.0     # lockstep_max_rtf 0: unpaced
    loop.step(1)
    assert loop.clock_ns() == MS
    assert loop.command(0.5, MS) == (None, False, True)


def test_lockstep_pace_holds_the_sim_to_real_time() -> None:
    """lockstep_max_rtf = 1: a step 1 ms of sim time ahead of the wall clock waits 1 ms."""
    loop, _ = _loop(clock_mode='lockstep', lockstep_max_rtf=1.0)
    loop.command(0.0, 0)
    loop.step(1)
    assert loop.pace() == pytest.approx(1e-3)


@pytest.mark.parametrize('period_s, due', [(0.01, [0, 10, 20]), (0.0, list(range(21)))])
def test_lockstep_clock_at_most_every_clock_period(period_s: float, due: list[int]) -> None:
    """/clock goes out with the first state, then every clock_period_s of sim time."""
    loop, _ = _loop(clock_mode='lockstep', clock_period_s=period_s)
    clocks = []
    for k in range(21):
        out = loop.sample()
        assert out.stamp_ns == k * MS
        if out.clock:
            clocks.append(k)
        loop.step(1)
    assert clocks == due


def test_lockstep_timeout_opens_the_loop_and_free_runs_uncommanded() -> None:
    """A silent commander times out (a counted error line), then the due steps free-run;
    their states are flagged uncommanded."""
    loop, clocks = _loop(clock_mode='lockstep', lockstep_timeout_s=0.5)
    loop.command(0.0, 0)
    loop.step(1)
    loop.published(loop.sample().stamp_ns)
    clocks.wall += 0.4
    assert loop.lockstep_tick(True) == (None, None, 0)
    clocks.wall += 0.1
    run = loop.lockstep_tick(True)
    assert run.timeout == reports.lockstep_timeout_line(MS, 0.5, 1)
    assert run.opened == reports.lockstep_open_line('the commander is silent')
    assert run.steps == 1
    loop.step(1, uncommanded=True)
    assert loop.sample().fields['status'] & STATUS_BITS['uncommanded']
    assert not loop.sample().fields['status'] & STATUS_BITS['uncommanded']


def test_watchdog_line_once_per_trip() -> None:
    """No valid command for watchdog_s: the warning with the step that trips, not after."""
    loop, clocks = _loop(watchdog_s=0.01)
    loop.command(1.0, 0)
    clocks.node += 20 * MS
    assert loop.step(1).watchdog == reports.watchdog_line(0.01)
    assert loop.step(1).watchdog is None


def test_conflict_reported_once_a_second_then_resumed() -> None:
    """Two commanders: the conflict is due at once, then a second after it was reported; one
    commander for commander_quiet_s again: resumed, the state flagged reset."""
    loop, clocks = _loop(commander_quiet_s=0.0)
    assert loop.step(2).conflict
    line = loop.report_conflict('/valve_command', ['/b', '/a'])
    assert "['/a', '/b']" in line and 'conflict 1' in line
    clocks.wall += 0.5
    assert not loop.step(2).conflict
    clocks.wall += 0.5
    assert loop.step(2).conflict
    loop.sample()
    notes = loop.step(1)
    assert notes.resumed and not notes.conflict
    assert loop.sample().fields['status'] & STATUS_BITS['reset']


def test_reconfigure_applies_or_names_the_reason() -> None:
    """A valid change is applied (to the lockstep clock too); a bad or fixed one is refused
    with the reason and nothing changes."""
    loop, _ = _loop(clock_mode='lockstep')
    assert loop.reconfigure(_values(clock_mode='lockstep', lockstep_timeout_s=3.0)) is None
    assert loop.lockstep is not None and loop.lockstep.timeout_s == 3.0
    assert loop.config.lockstep_timeout_s == 3.0
    reason = loop.reconfigure(_values(clock_mode='lockstep', watchdog_s=-1.0))
    assert reason is not None and 'watchdog_s = -1.0' in reason
    assert loop.reconfigure(_values()) == 'clock_mode cannot change while running'
    assert loop.config.lockstep_timeout_s == 3.0 and loop.config.lockstep


def test_reset_answers_with_the_first_stamp() -> None:
    """Lockstep: the first state after a reset is one period later, flagged reset; the answer
    names its stamp."""
    loop, _ = _loop(clock_mode='lockstep')
    loop.step(1)
    first_ns, message = loop.reset()
    assert first_ns == 2 * MS and message.endswith(f't_ns={first_ns}')
    out = loop.sample()
    assert out.stamp_ns == first_ns and out.fields['status'] & STATUS_BITS['reset']
