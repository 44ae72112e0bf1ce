"""Tests of the episode monitors (no ROS): every abort and invalid reason, saturation timing."""

from __future__ import annotations

import doctest
from dataclasses import dataclass

import pytest

from ca_tuner.tuning import episode_monitor
from ca_tuner.tuning.episode_monitor import (
    STATUS_COMMANDERS,
    STATUS_UNCOMMANDED,
    EpisodeMonitor,
    ProfileMonitor,
    SafetyLimits,
    SaturationTimer,
    StepWindowMonitor,
    Verdict,
    state_gap_reason,
    step_profile,
)
from it2flc_controller.supervisor import SafeReason

MS = 1_000_000  # [ns]


@dataclass
class _State:
    position: float = 0.0
    pressure_1: float = 3e5
    pressure_2: float = 3e5
    status: int = 0
    sequence: int = 0


@dataclass
class _Diag:
    setpoint: float
    safe_reason: int = 0


def test_doctests() -> None:
    assert doctest.testmod(episode_monitor).failed == 0


def test_status_uncommanded_matches_pneu_msgs() -> None:
    msg = pytest.importorskip('pneu_msgs.msg')
    assert msg.ActuatorState.STATUS_UNCOMMANDED == STATUS_UNCOMMANDED
    assert msg.ActuatorState.STATUS_COMMANDERS == STATUS_COMMANDERS


def test_window_invalid_when_the_valve_had_two_commanders() -> None:
    states, diags = _clean_window()
    states[40][1].status = STATUS_COMMANDERS
    mon = _window_run(states, diags)
    assert _verdict(mon)[:2] == (
        'invalid: the valve refused every command at t = 5.040000 s: more than one publisher '
        'on valve_command (STATUS_COMMANDERS)', False)


@pytest.mark.parametrize(('position', 'pressures', 'expected'), [
    (0.1, (3e5, 3e5), None),
    (0.1 + 0.1 + 0.05, (3e5, 3e5), None),  # on the band's edge
    (0.26, (3e5, 3e5), 'position 0.26 m left the band around 0.1 m'),
    (float('nan'), (3e5, 3e5), 'position nan m left the band around 0.1 m'),
    (0.1, (0.8e5, 3e5), 'pressure 80000.0 Pa outside the safety band'),
    (0.1, (3e5, 8.5e5), 'pressure 850000.0 Pa outside the safety band'),
    (0.3, (3e5, 9e5), 'pressure 900000.0 Pa outside the safety band'),  # pressure named first
])
def test_safety_violation(position: float, pressures: tuple[float, float],
                          expected: str | None) -> None:
    assert SafetyLimits().violation(0.1, 0.1, position, pressures) == expected


def _saturation_abort_s(rate_hz: int, start_s: float = 0.3, max_s: float = 0.5) -> float:
    """State time [s] at which a run of saturated commands from ``start_s`` aborts."""
    timer = SaturationTimer(max_s)
    period_ns = 1_000_000_000 // rate_hz
    for k in range(10 * rate_hz):
        stamp = k * period_ns
        if timer.update(stamp >= round(start_s * 1e9), stamp):
            return stamp * 1e-9
    raise AssertionError('no abort')


def test_saturation_timed_by_stamps_not_by_count() -> None:
    # 1 kHz and 500 Hz (and 250 Hz) abort at the same state time: max_saturated_s after the
    # first saturated command (at 1 kHz this is the old count of 1 ms per command)
    at_1k = _saturation_abort_s(1000)
    assert at_1k == pytest.approx(0.8, abs=1e-12)
    assert _saturation_abort_s(500) == pytest.approx(at_1k, abs=1e-12)
    assert _saturation_abort_s(250) == pytest.approx(at_1k, abs=1e-12)


def test_saturation_run_restarts_after_a_break() -> None:
    timer = SaturationTimer(0.01)
    for k in range(100):  # saturated, one unsaturated command every 5 ms: never too long
        assert not timer.update(k % 5 != 4, k * MS)
    assert not timer.update(True, 100 * MS)
    assert any(timer.update(True, (100 + k) * MS) for k in range(1, 12))


def _verdict(mon: EpisodeMonitor) -> Verdict:
    verdict = mon.verdict()
    assert verdict is not None
    return verdict


def _profile_run(states: list[_State], *, step_s: float = 0.1, dt_ns: int = MS,
                 take: bool = True, setpoint_timeout_s: float | None = None,
                 after_change_s: float | None = None
                 ) -> tuple[ProfileMonitor, list[float | None]]:
    """Feed ``states`` 1 ms apart to a 0.05 m step profile; the controller takes every
    published setpoint at once if ``take``."""
    def profile(t: float) -> float:
        return 0.05 if t >= step_s else 0.0
    mon = ProfileMonitor(profile, 0.2, published_m=0.0, step_size_m=0.05,
                         setpoint_timeout_s=setpoint_timeout_s, after_change_s=after_change_s)
    diag = 0.0
    published = []
    for k, state in enumerate(states):
        stamp = 10_000 * MS + k * dt_ns
        r = mon.on_state(state, stamp, diag)
        published.append(r)
        if take and r is not None:
            diag = r
        mon.on_controller_state(diag, False, stamp)
    return mon, published


def test_profile_monitor_completes_and_publishes_the_step_once() -> None:
    mon, published = _profile_run([_State(sequence=k) for k in range(250)])
    assert mon.verdict() is None and not mon.running()
    assert [p for p in published if p is not None] == [0.05]
    assert published.index(0.05) == 100
    assert mon.n_states == 250 and mon.t_s == pytest.approx(0.249)
    assert mon.taken_s == pytest.approx(0.1)


def test_profile_monitor_aborts_outside_the_band() -> None:
    states = [_State(sequence=k) for k in range(50)] + [_State(position=0.2, sequence=50)]
    mon, _ = _profile_run(states)
    assert mon.verdict() == ('aborted: position 0.2 m left the band around 0.0 m', False, True)


def test_profile_monitor_aborts_outside_the_pressure_band() -> None:
    mon, _ = _profile_run([_State(sequence=0), _State(pressure_2=9e5, sequence=1)])
    assert mon.verdict() == ('aborted: pressure 900000.0 Pa outside the safety band', False, True)


def test_profile_monitor_aborts_when_saturated_too_long() -> None:
    limits = SafetyLimits(max_saturated_s=0.02)
    mon = ProfileMonitor(lambda t: 0.0, 1.0, published_m=0.0, limits=limits)
    for k in range(25):
        mon.on_state(_State(sequence=k), k * 2 * MS, 0.0)
        mon.on_controller_state(0.0, True, k * 2 * MS)  # 500 Hz
        if k < 10:
            assert mon.verdict() is None
    assert mon.verdict() == ('aborted: saturated for more than 0.02 s', False, True)


def test_profile_monitor_invalid_when_uncommanded() -> None:
    states = [_State(sequence=k) for k in range(20)]
    states[5].status = STATUS_UNCOMMANDED
    states[9].status = STATUS_UNCOMMANDED | 4
    mon, _ = _profile_run(states)
    message, completed, valid = _verdict(mon)
    assert not completed and not valid
    assert 'STATUS_UNCOMMANDED' in message and 't = 10.005000 s' in message  # the first one


def test_profile_monitor_invalid_and_aborted_reports_invalid() -> None:
    states = [_State(sequence=0, status=STATUS_UNCOMMANDED), _State(position=1.0, sequence=1)]
    mon, _ = _profile_run(states)
    assert _verdict(mon)[0].startswith('invalid: the plant advanced')


def test_profile_monitor_republishes_then_invalid_when_the_step_is_not_taken() -> None:
    mon, published = _profile_run([_State(sequence=k) for k in range(200)], take=False,
                                  setpoint_timeout_s=0.05)
    # published at the change, again every 5 ms, until the timeout makes it invalid
    sent = [k for k, p in enumerate(published) if p is not None]
    assert sent[0] == 100 and all(b - a in (5, 6)
                                  for a, b in zip(sent[:-1], sent[1:], strict=True))
    assert len(sent) >= 9 and sent[-1] <= 151  # none after the timeout (at 150-151 ms)
    assert mon.verdict() == ('invalid: the controller did not take the setpoint 0.05 m within '
                             '0.05 s (state time)', False, False)
    assert mon.taken_s is None


def test_profile_monitor_runs_on_after_the_change() -> None:
    mon, _ = _profile_run([_State(sequence=k) for k in range(250)], after_change_s=0.2)
    assert mon.running()  # 0.249 s of state time < taken 0.1 + 0.2
    mon.on_state(_State(sequence=250), 10_000 * MS + 300 * MS, 0.05)
    assert not mon.running()


def _window_run(states: list[tuple[int, _State]], diags: list[tuple[int, float]],
                t_r_ns: int = 5_000 * MS, commands: list[int] | None = None,
                commands_required: bool = False) -> StepWindowMonitor:
    mon = StepWindowMonitor(0.0, 0.05, 0.1, 0.2, commands_required=commands_required)
    assert mon.keep('state', _State(), t_r_ns) is None  # window unknown yet
    step_ns, end_ns = mon.schedule(t_r_ns)
    assert (step_ns, end_ns) == (t_r_ns + 100 * MS, t_r_ns + 300 * MS)
    assert mon.open() == (t_r_ns, end_ns)
    events = sorted([(t, 'state', s) for t, s in states]
                    + [(t, 'controller_state', _Diag(r)) for t, r in diags]
                    + [(t, 'valve_command', object()) for t in commands or []],
                    key=lambda e: (e[0], e[1] != 'state'))
    for t, topic, msg in events:
        mon.keep(topic, msg, t_r_ns + t * MS)
    return mon


def _clean_window(n: int = 301) -> tuple[list[tuple[int, _State]], list[tuple[int, float]]]:
    states = [(k, _State(position=0.0 if k < 100 else 0.05, sequence=1000 + k))
              for k in range(n)]
    diags = [(k, 0.0 if k < 100 else 0.05) for k in range(n)]
    return states, diags


def test_window_keeps_by_stamp_and_completes() -> None:
    states, diags = _clean_window()
    mon = _window_run(states, diags)
    assert mon.seen_end and mon.n_states == 301 and mon.gaps == 0
    assert mon.taken_ns == mon.step_ns
    assert mon.final(('completed', True, True)) == ('completed', True, True)
    assert mon.keep('state', _State(), 5_000 * MS - 1) is False
    assert mon.keep('valve_command', object(), mon.step_ns) is True


def test_window_uses_one_band_around_start_then_target() -> None:
    states, diags = _clean_window()
    states[50] = (50, _State(position=0.0 + 0.05 + 0.05 + 1e-3, sequence=1050))
    mon = _window_run(states, diags)
    assert mon.verdict() == ('aborted: position 0.101 m left the band around 0.0 m', False,
                             True)
    states, diags = _clean_window()
    states[200] = (200, _State(position=0.05, pressure_1=0.5e5, sequence=1200))
    mon = _window_run(states, diags)
    assert mon.verdict() == ('aborted: pressure 50000.0 Pa outside the safety band', False, True)


def test_window_invalid_on_gaps() -> None:
    states, diags = _clean_window()
    del states[150:153]
    mon = _window_run(states, diags)
    assert mon.gaps == 1
    message, completed, valid = mon.final(('completed', True, True))
    assert (completed, valid) == (True, False)
    assert message == ('invalid: 1 gap(s) in the state sequence (this node lost states: pace '
                       'the sim with lockstep_max_rtf)')


def test_window_invalid_when_the_step_is_taken_late() -> None:
    states, _ = _clean_window()
    diags = [(k, 0.0 if k < 103 else 0.05) for k in range(301)]
    mon = _window_run(states, diags)
    message, _, valid = mon.final(('completed', True, True))
    assert not valid
    assert message == (f'invalid: the controller took the step at t_ns={mon.step_ns + 3 * MS}, '
                       f'not at the scheduled {mon.step_ns}')


def test_window_invalid_when_uncommanded() -> None:
    states, diags = _clean_window()
    states[120][1].status = STATUS_UNCOMMANDED
    mon = _window_run(states, diags)
    assert _verdict(mon)[:2] == (
        'invalid: the plant advanced without the command of its state at t = 5.120000 s '
        '(STATUS_UNCOMMANDED: a lockstep timeout, or no controller answered)', False)
    # an aborted or timed-out episode keeps its own verdict
    assert mon.final(('aborted: x', False, True)) == ('aborted: x', False, True)


def test_window_invalid_when_commands_were_lost_on_a_lockstep_sim() -> None:
    states, diags = _clean_window()
    every = list(range(301))
    mon = _window_run(states, diags, commands=every, commands_required=True)
    assert mon.missing_commands == 0
    assert mon.final(('completed', True, True)) == ('completed', True, True)
    # the recorder lost the commands after the first 8 ms of the step: a response without
    # most of its effort must not be scored
    kept = [k for k in every if k < 108]
    mon = _window_run(states, diags, commands=kept, commands_required=True)
    assert mon.missing_commands == 193
    message, completed, valid = mon.final(('completed', True, True))
    assert (completed, valid) == (True, False)
    assert message == ('invalid: 193 of 301 state(s) without their valve command in the '
                       'recording, the first at t = 5.108000 s (the recorder lost them)')
    # without the requirement (a realtime sim may skip states) the loss is only counted
    mon = _window_run(states, diags, commands=kept)
    assert mon.missing_commands == 193
    assert mon.final(('completed', True, True)) == ('completed', True, True)


def test_commands_may_arrive_before_their_states() -> None:
    mon = StepWindowMonitor(0.0, 0.05, 0.1, 0.2, commands_required=True)
    mon.schedule(0)
    mon.open()
    for k in range(5):
        mon.keep('valve_command', object(), k * MS)
    for k in range(5):
        mon.keep('state', _State(sequence=k), k * MS)
    assert mon.missing_commands == 0 and mon.missing_reason() is None
    mon.keep('state', _State(sequence=5), 5 * MS)
    assert mon.missing_commands == 1


@pytest.mark.parametrize(('reason', 'verdict'), [
    (SafeReason.STALE_STATE, ('invalid: the controller commanded 0 V at t = 5.150000 s '
                              '(STALE_STATE)', False, False)),
    (SafeReason.NONFINITE_OUTPUT, ('aborted: the controller commanded 0 V at t = 5.150000 s '
                                   '(NONFINITE_OUTPUT)', False, True)),
    (SafeReason.PLANT_RESET, None),   # a note: the command was computed
])
def test_window_judges_the_controllers_safe_commands(reason: SafeReason, verdict: Verdict
                                                      ) -> None:
    states, diags = _clean_window()
    mon = _window_run(states, diags[:150] + [(150, 0.05)])
    mon.keep('controller_state', _Diag(0.05, int(reason)), mon.step_ns + 50 * MS)
    assert mon.verdict() == verdict


def test_profile_monitor_judges_the_controllers_safe_commands() -> None:
    mon = ProfileMonitor(step_profile(0.0, 0.05, 0.1), 0.3, published_m=0.0)
    mon.on_controller_state(0.0, False, 4 * MS, int(SafeReason.STALE_STATE))  # before: ignored
    assert mon.verdict() is None
    mon.on_state(_State(), 5 * MS, 0.0)
    mon.on_controller_state(0.0, False, 5 * MS, int(SafeReason.NO_SETPOINT))
    assert mon.verdict() == ('invalid: the controller commanded 0 V at t = 0.005000 s '
                             '(NO_SETPOINT)', False, False)


def test_state_gap_reason() -> None:
    t = [0.0, 0.001, 0.002, 0.030, 0.031]
    assert state_gap_reason(t, 0.02) == 'invalid: 0.0280 s without states (the runner lost them)'
    assert state_gap_reason(t, 0.03) is None
    assert state_gap_reason([0.0], 0.02) is None


def test_step_profile() -> None:
    r = step_profile(0.02, 0.1, 0.2)
    assert (r(0.0), r(0.199), r(0.2), r(1.0)) == (0.02, 0.02, pytest.approx(0.12),
                                                  pytest.approx(0.12))


def test_window_on_a_real_time_clock_takes_the_step_at_the_first_state_after_it() -> None:
    """States stamped off the schedule (a real-time sim's wall clock): the step is due at the
    first state at or after the scheduled instant; taken there it is valid, one state later
    it is not (the message names both instants)."""
    offset = 400_000  # 0.4 ms: no state carries the scheduled stamp
    states = [(k, _State(position=0.0 if k < 100 else 0.05, sequence=1000 + k))
              for k in range(301)]

    def run(taken: int) -> StepWindowMonitor:
        mon = StepWindowMonitor(0.0, 0.05, 0.1, 0.2)
        step_ns, _ = mon.schedule(5_000 * MS)
        mon.open()
        for k, s in states:
            t = 5_000 * MS + k * MS + offset
            mon.keep('state', s, t)
            mon.keep('controller_state', _Diag(0.0 if k < taken else 0.05), t)
        return mon

    ok = run(100)
    assert ok.due_ns == ok.step_ns + offset and ok.taken_ns == ok.due_ns
    assert ok.final(('completed', True, True)) == ('completed', True, True)
    late = run(101)
    message, _, valid = late.final(('completed', True, True))
    assert not valid and message == (
        f'invalid: the controller took the step at t_ns={late.step_ns + offset + MS}, not at '
        f'the scheduled {late.step_ns} (due at its first state, t_ns={late.step_ns + offset})')


def test_window_a_lost_scheduled_state_is_a_gap_not_a_late_step() -> None:
    """Lockstep, the recorder lost the state of the scheduled stamp: the step taken there is on
    time; the episode is invalid for the gap."""
    states, diags = _clean_window()
    del states[100]
    mon = _window_run(states, diags)
    assert mon.taken_ns == mon.step_ns and mon.due_ns == mon.step_ns + MS
    assert mon.final(('completed', True, True)) == (
        'invalid: 1 gap(s) in the state sequence (this node lost states: pace the sim with '
        'lockstep_max_rtf)', True, False)
