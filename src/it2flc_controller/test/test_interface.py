"""Tests of the controller node's interface without ROS: parameters, diagnostics, log lines."""

import doctest
import math

import pytest

from it2flc_controller import DEFAULT_GAINS, ControllerConfig, FuzzyError, interface
from it2flc_controller.control.controller import StepOutput
from it2flc_controller.interface import (
    CONTROLLER_TYPE,
    GAINS_LOCKED,
    StopWarnings,
    clock_jump_line,
    declared_params,
    param_spec,
    refused_setpoint_line,
    split_values,
    startup_lines,
    step_diagnostics,
    stop_diagnostics,
)
from it2flc_controller.supervisor import LOCKED_PARAMS, NODE_PARAMS, SafeReason, StateOutcome

OUT = StepOutput(command=2.5, cmd_unsat=3.0, saturated=True, error=0.01, error_rate=-0.2,
                 z_lower=0.1, z_upper=0.3, pressure_term=0.05)


def test_doctests() -> None:
    assert doctest.testmod(interface).failed == 0


def test_param_spec_by_kind() -> None:
    """Node limits and float config fields carry their range, choices and the rest none."""
    p = NODE_PARAMS['stale_timeout_s']
    assert param_spec('stale_timeout_s', p.default) == (p.default, p.description,
                                                        (p.min, p.max), False)
    kp = param_spec('kp', 2.0)
    assert kp.float_range == (0.0, 1.0e4) and kp.description.endswith('[1/m]')
    assert param_spec('controller_type', 'it2').description == "one of ('it2', 't1', 'pid')"
    assert param_spec('e_centers', [0.0]).float_range is None  # an array: no range
    assert param_spec('no_such_name', 1) == (1, 'no_such_name', None, False)
    assert GAINS_LOCKED.default is False and GAINS_LOCKED.read_only
    assert CONTROLLER_TYPE.default == ControllerConfig.controller_type
    assert not CONTROLLER_TYPE.read_only


@pytest.mark.parametrize('ctype', ['it2', 't1', 'pid'])
def test_declared_params_order_and_defaults(ctype: str) -> None:
    """Every other config field with the defaults of the type, then the node limits."""
    specs = declared_params(ctype)
    fields = list(ControllerConfig().to_params())
    assert list(specs) == [*fields[1:], *NODE_PARAMS] and fields[0] == 'controller_type'
    for name, gain in DEFAULT_GAINS[ctype].items():
        assert specs[name].default == gain
    assert specs['max_pressure_pa'].default == NODE_PARAMS['max_pressure_pa'].default
    for name in ('ki', 'kt'):  # the integral of every type, described as such
        assert 'pid only' not in specs[name].description, name
    assert specs['ki'].description.endswith('[1/(m s)]') and specs['ki'].default == 0.0


def test_declared_params_bad_type_names_it() -> None:
    with pytest.raises(FuzzyError, match="'fuzzy'"):
        declared_params('fuzzy')


def test_split_values_config_and_limits() -> None:
    """The config fields make the config, the node limits the limits, others are left out."""
    values = {'controller_type': 'pid', 'kp': 4.0, 'stale_timeout_s': 0.2,
              'max_abs_position_m': 0.5, 'gains_locked': True}
    config, limits = split_values(values)
    assert config == ControllerConfig(controller_type='pid', kp=4.0)
    assert limits == {'stale_timeout_s': 0.2, 'max_abs_position_m': 0.5}
    with pytest.raises(FuzzyError, match='nan'):
        split_values({'kp': math.nan})


def test_startup_lines() -> None:
    config = ControllerConfig()
    lines = startup_lines(config, False)
    assert lines == [f'controller: it2, kp={config.kp} kd={config.kd} ka={config.ka} '
                     f'k_pf={config.k_pf}']
    fuzzy_pi = ControllerConfig(controller_type='t1', ki=2.5, kt=40.0)
    assert startup_lines(fuzzy_pi, False) == [
        f'controller: t1, kp={fuzzy_pi.kp} kd={fuzzy_pi.kd} ka={fuzzy_pi.ka} k_pf=0.0 ki=2.5 '
        '(back_calculation, kt=40.0)']
    locked = startup_lines(config, True)
    assert locked[0] == lines[0] and len(locked) == 2
    assert locked[1].startswith(f'gains locked (gains_locked is true): every change of '
                                f'{len(LOCKED_PARAMS)} controller parameters')


def test_refused_setpoint_and_clock_jump_lines() -> None:
    assert refused_setpoint_line(math.inf, 1.0, False, 3) == (
        'refused setpoint inf m (non-finite or beyond 1.0 m); still none: 0 V (3 refused so far)')
    assert 'keeping the last (1 refused' in refused_setpoint_line(2.0, 1.0, True, 1)
    jump = StateOutcome(SafeReason.NONE, SafeReason.CLOCK_JUMP, OUT, 2_500_000_000)
    assert clock_jump_line(jump, 1_000_000_000) == (
        'state stamp went backwards (2.500000 s -> 1.000000 s: plant restarted or clock '
        'reset): filters reset')
    with pytest.raises(FuzzyError, match='previous stamp'):
        clock_jump_line(jump._replace(previous_stamp_ns=None), 0)


def test_stop_warnings_throttled_per_reason() -> None:
    """One warning per reason and period; another reason is said at once."""
    w = StopWarnings(period_s=1.0)
    assert w.line(SafeReason.NO_SETPOINT, 10.0, 1) == (
        'commanding 0 V: no setpoint received yet (1 safe commands so far)')
    assert w.line(SafeReason.NO_SETPOINT, 10.9, 2) is None
    assert w.line(SafeReason.STALE_STATE, 10.9, 3) is not None
    assert w.line(SafeReason.NO_SETPOINT, 11.0, 4) is not None


def test_step_and_stop_diagnostics() -> None:
    """A step reports its output; a stop NaN for what was not computed and 0 V."""
    step = step_diagnostics(0.1, 0.09, OUT, SafeReason.PLANT_RESET, 2, 1)
    assert step == {'setpoint': 0.1, 'position': 0.09, 'error': 0.01, 'error_rate': -0.2,
                    'z_lower': 0.1, 'z_upper': 0.3, 'pressure_feedback': 0.05,
                    'command_unsaturated': 3.0, 'command': 2.5, 'saturated': True,
                    'safe_reason': 7, 'fault_count': 2, 'refused_setpoints': 1}
    stop = stop_diagnostics(None, math.inf, SafeReason.NONFINITE_STATE, 5, 0)
    assert set(stop) == set(step)
    assert all(math.isnan(stop[k]) for k in ('setpoint', 'position', 'error', 'error_rate',
                                             'z_lower', 'z_upper', 'pressure_feedback'))
    assert (stop['command'], stop['command_unsaturated'], stop['saturated']) == (0.0, 0.0, False)
    assert (stop['safe_reason'], stop['fault_count'], stop['refused_setpoints']) == (3, 5, 0)
    kept = stop_diagnostics(0.2, 0.15, SafeReason.STALE_STATE, 1, 0)
    assert (kept['setpoint'], kept['position']) == (0.2, 0.15)


def test_diagnostics_are_message_fields() -> None:
    """Every diagnostics key is a field of pneu_msgs/ControllerState of the value's type."""
    msg = pytest.importorskip('pneu_msgs.msg')
    d = msg.ControllerState()
    for name, value in step_diagnostics(0.1, 0.0, OUT, SafeReason.NONE, 0, 0).items():
        setattr(d, name, value)
    for name, value in stop_diagnostics(None, 0.0, SafeReason.SHUTDOWN, 0, 0).items():
        setattr(d, name, value)
    assert d.safe_reason == 8 and d.command == 0.0
