"""Tests of the node's policy without ROS: setpoint schedule, state checks, safe stops."""

import math

import pytest

from it2flc_controller import Controller, ControllerConfig
from it2flc_controller.control.controller import StepOutput
from it2flc_controller.supervisor import (
    LOCKED_PARAMS,
    NODE_PARAMS,
    LoopSupervisor,
    SafeReason,
    locked_reason,
)

P0 = 3.0e5
MS = 1_000_000  # 1 ms [ns]
T0 = 1_700_000_000 * 1_000_000_000  # an absolute stamp [ns]


def state(sup, t_ns, y=0.0, now_ns=None, p1=P0, p2=P0, velocity=0.0, reset=False):
    """One state stamped ``t_ns``, received at ``now_ns`` (default: at once)."""
    return sup.on_state(t_ns, t_ns if now_ns is None else now_ns, y, velocity, p1, p2, reset)


def test_supervisor_safe_reasons_are_the_message_constants():
    """SafeReason values equal pneu_msgs/ControllerState.SAFE_*."""
    msg = pytest.importorskip('pneu_msgs.msg')
    for reason in SafeReason:
        assert getattr(msg.ControllerState, f'SAFE_{reason.name}') == reason.value


def test_supervisor_no_setpoint_stops_and_counts():
    """Without a setpoint every state is a NO_SETPOINT stop, counted."""
    sup = LoopSupervisor(ControllerConfig(), now_ns=T0)
    res = state(sup, T0)
    assert (res.reason, res.note, res.output) == (SafeReason.NO_SETPOINT, SafeReason.NONE, None)
    assert sup.fault_count == 1


def test_supervisor_refused_setpoints_keep_the_last_valid():
    """NaN or absurd setpoints are refused and counted; the last valid one stays."""
    sup = LoopSupervisor(ControllerConfig(), now_ns=T0)
    assert not sup.on_setpoint(math.nan, 0)
    assert not sup.on_setpoint(5.0, 0)  # beyond max_abs_position_m = 1 m
    assert sup.refused_setpoints == 2 and sup.setpoint is None
    assert state(sup, T0).reason == SafeReason.NONFINITE_SETPOINT
    assert sup.on_setpoint(0.1, 0)
    assert not sup.on_setpoint(math.inf, 0)
    assert sup.setpoint == 0.1
    assert state(sup, T0 + MS).reason == SafeReason.NONE


@pytest.mark.parametrize('changes', [
    {'y': math.nan}, {'y': 2.0}, {'p1': -1.0}, {'p2': 3.0e6}, {'velocity': math.inf}])
def test_supervisor_absurd_state_stops(changes):
    """NaN/inf, a position beyond the limit or a pressure outside [0, max] give 0 V."""
    sup = LoopSupervisor(ControllerConfig(), now_ns=T0)
    sup.on_setpoint(0.1, 0)
    assert state(sup, T0, **changes).reason == SafeReason.NONFINITE_STATE


@pytest.mark.parametrize('offset_ns', [-51 * MS, 51 * MS])
def test_supervisor_stale_or_future_state_stops(offset_ns):
    """A state stamped more than stale_timeout_s from now, past or future, is stale."""
    sup = LoopSupervisor(ControllerConfig(), now_ns=T0)
    sup.on_setpoint(0.1, 0)
    assert state(sup, T0, now_ns=T0 - offset_ns).reason == SafeReason.STALE_STATE
    assert state(sup, T0 + MS, now_ns=T0 + MS + 49 * MS).reason == SafeReason.NONE


def test_supervisor_steps_on_time_since_reset():
    """The core gets the time since its last reset: the same stamps give the same commands
    at any absolute time, equal to a Controller stepped from t = 0."""
    ref = Controller(ControllerConfig())
    expected = [ref.step(k * MS * 1e-9, 0.1, 0.001 * k, P0, P0) for k in range(20)]
    for t0 in (0, T0):
        sup = LoopSupervisor(ControllerConfig(), now_ns=t0)
        sup.on_setpoint(0.1, 0)
        got = [state(sup, t0 + k * MS, 0.001 * k).output for k in range(20)]
        assert got == expected


def test_supervisor_scheduled_setpoint_applies_at_its_stamp():
    """A setpoint stamped ahead applies from the first state at or after its stamp; one
    stamped beyond max_setpoint_lead_s, or with stamp 0, applies at once."""
    sup = LoopSupervisor(ControllerConfig(), now_ns=T0)
    sup.on_setpoint(0.0, 0)
    state(sup, T0)
    sup.on_setpoint(0.1, T0 + 3 * MS)
    sup.on_setpoint(0.05, T0 + 2 * MS)
    state(sup, T0 + MS)
    assert sup.setpoint == 0.0
    state(sup, T0 + 2 * MS)
    assert sup.setpoint == 0.05
    state(sup, T0 + 3 * MS)
    assert sup.setpoint == 0.1
    sup.on_setpoint(0.2, T0 + 3 * MS + 11 * 10**9)  # beyond the 10 s lead
    assert sup.setpoint == 0.2
    sup.on_setpoint(0.3, 0)
    assert sup.setpoint == 0.3


def test_supervisor_clock_jump_and_plant_reset_reset_the_filters():
    """A stamp going backwards or a plant reset resets the filters and is noted."""
    fresh = Controller(ControllerConfig()).step(0.0, 0.1, 0.02, P0, P0)
    sup = LoopSupervisor(ControllerConfig(), now_ns=T0)
    sup.on_setpoint(0.1, 0)
    for k in range(5):
        state(sup, T0 + k * MS, 0.01 * k)
    res = state(sup, T0 + MS, 0.02)
    assert res.note == SafeReason.CLOCK_JUMP and res.reason == SafeReason.NONE
    assert res.previous_stamp_ns == T0 + 4 * MS
    assert res.output == fresh
    state(sup, T0 + 2 * MS, 0.03)
    res = state(sup, T0 + 3 * MS, 0.02, reset=True)
    assert res.note == SafeReason.PLANT_RESET and res.output == fresh
    assert sup.fault_count == 0


@pytest.mark.parametrize('kind', ['it2', 't1', 'pid'])
def test_supervisor_steps_the_integral_of_every_type_and_resets_it(kind):
    """With ki > 0 the supervised core integrates for every type (its outputs equal a
    Controller's); a plant reset forgets the integral (the next output is a fresh one's); a
    parameter change to ki = 0 is accepted and drops it."""
    cfg = ControllerConfig(controller_type=kind, ki=4.0)
    ref = Controller(cfg)
    sup = LoopSupervisor(cfg, now_ns=T0)
    sup.on_setpoint(0.1, 0)
    for k in range(30):
        out = state(sup, T0 + k * MS, 0.001 * k).output
        assert out == ref.step(k * MS * 1e-9, 0.1, 0.001 * k, P0, P0)
    assert ref.integral > 0.0
    res = state(sup, T0 + 30 * MS, 0.02, reset=True)
    fresh = Controller(cfg)
    assert res.output == fresh.step(0.0, 0.1, 0.02, P0, P0)
    assert state(sup, T0 + 31 * MS, 0.02).output == fresh.step(MS * 1e-9, 0.1, 0.02, P0, P0)
    assert fresh.integral > 0.0
    assert sup.set_parameters({'ki': 0.0}) is None and sup.config.ki == 0.0
    fresh.set_config(cfg.replace(ki=0.0))
    assert state(sup, T0 + 32 * MS, 0.02).output == fresh.step(2 * MS * 1e-9, 0.1, 0.02, P0,
                                                               P0)
    assert fresh.integral == 0.0


def test_supervisor_nonfinite_output_stops_and_resets(monkeypatch):
    """A non-finite computed command gives NONFINITE_OUTPUT and resets the filters."""
    sup = LoopSupervisor(ControllerConfig(), now_ns=T0)
    sup.on_setpoint(0.1, 0)
    state(sup, T0)
    bad = StepOutput(math.nan, math.nan, False, 0.1, 0.0, 0.0, 0.0, 0.0)
    monkeypatch.setattr(sup._core, 'step', lambda *args: bad)
    res = state(sup, T0 + MS)
    assert res.reason == SafeReason.NONFINITE_OUTPUT and res.output is None
    assert sup.fault_count == 1
    assert sup._core.last_output is None  # reset


def test_supervisor_watchdog_stops_after_the_timeout():
    """No state for stale_timeout_s: a counted stop every tick, the filters reset once."""
    sup = LoopSupervisor(ControllerConfig(), {'stale_timeout_s': 0.01}, now_ns=T0)
    sup.on_setpoint(0.1, 0)
    state(sup, T0)
    assert not sup.on_watchdog(T0 + 10 * MS)
    assert sup.on_watchdog(T0 + 11 * MS) and sup.on_watchdog(T0 + 21 * MS)
    assert sup.fault_count == 2 and sup._core.last_output is None
    assert state(sup, T0 + 22 * MS).reason == SafeReason.NONE
    assert not sup.on_watchdog(T0 + 23 * MS)


def test_supervisor_set_parameters_validates_as_a_whole():
    """A change is validated as a whole: any invalid part is refused with its reason and
    nothing changes; a valid one applies, keeping the filter states."""
    sup = LoopSupervisor(ControllerConfig(), now_ns=T0)
    sup.on_setpoint(0.1, 0)
    state(sup, T0, 0.0)
    config, limits = sup.config, sup.limits
    assert sup.set_parameters({'controller_type': 'fuzzy'}) == (
        "controller_type = 'fuzzy' must be one of ('it2', 't1', 'pid')")
    assert 'kp=-1.0 is outside' in sup.set_parameters({'kp': -1.0})
    assert sup.set_parameters({'kp': 7.0, 'stale_timeout_s': 99.0}) == (
        'stale_timeout_s = 99.0 is outside [0.0001, 10.0]')
    assert sup.config is config and sup.limits == limits
    assert sup.set_parameters({'kp': 7.0, 'stale_timeout_s': 0.1, 'use_sim_time': True}) is None
    assert sup.config.kp == 7.0 and sup.limits['stale_timeout_s'] == 0.1
    ref = Controller(ControllerConfig())
    ref.step(0.0, 0.1, 0.0, P0, P0)
    ref.set_config(ControllerConfig(kp=7.0))
    assert state(sup, T0 + MS, 0.001).output == ref.step(MS * 1e-9, 0.1, 0.001, P0, P0)


def test_supervisor_node_params_defaults():
    """The node parameters' defaults lie in their ranges and are the limits at start."""
    sup = LoopSupervisor(ControllerConfig())
    for name, p in NODE_PARAMS.items():
        assert p.min <= p.default <= p.max
        assert sup.limits[name] == p.default


def _every_field_changed() -> dict:
    """A valid change of every ControllerConfig field (each value differs from the default)."""
    changed = ControllerConfig(
        controller_type='t1', kp=7.0, kd=0.2, ka=9.0, ki=1.0, kt=50.0,
        antiwindup_strategy='none', e_centers=(-0.9, 0.1, 0.9), e_sigma_lower=(0.3, 0.3, 0.3),
        e_sigma_upper=(0.7, 0.7, 0.7), de_centers=(-0.8, 0.0, 0.8),
        de_sigma_lower=(0.35, 0.35, 0.35), de_sigma_upper=(0.65, 0.65, 0.65),
        levels_lower=(-1.1, -0.6, -0.1, 0.4, 0.9), levels_upper=(-0.9, -0.4, 0.1, 0.6, 1.1),
        universe_min=-1.2, universe_max=1.2, tau_d=0.003, derivative_on='error', u_min=-9.0,
        u_max=9.0, k_pf=0.01, tau_w=0.04, piston_area_m2=9.0e-4, u_overlap=0.2,
        u_overlap_band=0.005, e_rest=5e-5, e_rest_hyst=2e-5, k_rest=0.02, hold_share=0.5,
        e_fine=0.002, kd_fine=5.0, u_breakaway=0.01, v_stall=0.005, stall_rate=5.0,
        a_brake=20.0, k_brake=1.0, u_fine_max=0.3).to_params()
    default = ControllerConfig().to_params()
    assert set(changed) == set(default) and all(changed[k] != default[k] for k in changed)
    return changed


def test_supervisor_locked_params_are_every_config_field():
    """The locked set is every ControllerConfig field (all the tuner may set), and no node
    limit: those stay changeable."""
    assert LOCKED_PARAMS == set(ControllerConfig().to_params())
    assert not LOCKED_PARAMS & set(NODE_PARAMS)
    assert locked_reason(['stale_timeout_s', 'use_sim_time']) is None
    assert locked_reason(['stale_timeout_s', 'kd', 'e_sigma_upper']) == (
        "gains locked: ['e_sigma_upper', 'kd'] cannot change while gains_locked is true "
        '(read-only, set at start)')


def test_supervisor_gains_locked_refuses_every_config_change():
    """With gains_locked, a change of any single config field, or of all at once, is refused
    with 'gains locked' and changes nothing, even a value equal to the current one; the same
    changes apply to an unlocked supervisor; node limits still change; the commands stay
    those of the untouched configuration."""
    changed = _every_field_changed()
    locked = LoopSupervisor(ControllerConfig(), now_ns=T0, gains_locked=True)
    free = LoopSupervisor(ControllerConfig(), now_ns=T0)
    assert locked.gains_locked and not free.gains_locked
    for sup in (locked, free):
        sup.on_setpoint(0.1, 0)
        state(sup, T0, 0.0)
    config = locked.config
    for name, value in changed.items():
        reason = locked.set_parameters({name: value})
        assert reason is not None and reason.startswith('gains locked'), (name, reason)
        assert repr(name) in reason
    assert 'gains locked' in locked.set_parameters(changed)
    assert 'gains locked' in locked.set_parameters({'kp': config.kp})  # same value: refused too
    assert 'gains locked' in locked.set_parameters({'kp': 7.0, 'stale_timeout_s': 0.1})
    assert locked.config is config and locked.limits['stale_timeout_s'] == 0.05
    assert locked.set_parameters({'stale_timeout_s': 0.1, 'use_sim_time': True}) is None
    assert locked.limits['stale_timeout_s'] == 0.1
    assert free.set_parameters(changed) is None  # valid: refused above only for the lock
    assert free.config == ControllerConfig.from_params(changed)
    ref = Controller(ControllerConfig())
    ref.step(0.0, 0.1, 0.0, P0, P0)
    for k in range(1, 20):
        y = 0.002 * k
        assert state(locked, T0 + k * MS, y).output == ref.step(k * MS * 1e-9, 0.1, y, P0, P0)


def test_shared_topics_warns_once_per_change() -> None:
    """A second commander or setpoint source is said when it appears and when it is gone."""
    from it2flc_controller.supervisor import SharedTopics

    t = SharedTopics('/a/controller')
    assert t.update(['/a/controller'], ['/a/tuner']) == []
    assert (t.command_publishers, t.setpoint_publishers) == (1, 1)
    notes = t.update(['/a/controller', '/a/other'], ['/a/tuner', '/a/replay_bag'])
    assert notes == ["another node publishes valve_command: ['/a/other']; the valve driver "
                     'refuses every command while it does',
                     "2 nodes publish setpoint: ['/a/replay_bag', '/a/tuner']; the last message "
                     'wins']
    assert (t.command_publishers, t.setpoint_publishers) == (2, 2)
    assert t.update(['/a/other', '/a/controller'], ['/a/replay_bag', '/a/tuner']) == []
    assert t.update(['/a/controller'], ['/a/tuner']) == [
        'this controller is the only commander on valve_command again',
        'one setpoint source again']
    assert t.update(['/a/controller'], []) == []  # no setpoint source is not a conflict
