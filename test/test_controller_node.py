"""controller as a process over ROS: thin shell over the core, safe 0 V, live parameters."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import pytest
from rcl_interfaces.srv import (
    DescribeParameters,
    GetParameters,
    SetParameters,
    SetParametersAtomically,
)
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from ros_harness import executable  # test/ is on sys.path (conftest.py)

from ca_tuner.tuning.offline import load_params_yaml
from it2flc_controller import COMPENSATION_FIELDS, PARAM_RANGES, Controller, ControllerConfig
from pneu_msgs.msg import ActuatorState, ControllerState, PositionSetpoint, ValveCommand

S = ControllerState
ROOT = Path(__file__).resolve().parents[1]


class Harness:
    """Publishes states/setpoints to the controller node and collects what it answers."""

    def __init__(self, probe, spawn, args=()) -> None:
        self.probe = probe
        self.proc = spawn.start('it2flc_controller', 'controller', ['--ros-args', *args],
                                label='controller')
        node = probe.node
        self.cmds: list[ValveCommand] = []
        self.diags: list[ControllerState] = []
        self.state_pub = node.create_publisher(ActuatorState, 'state', 10)
        self.sp_pub = node.create_publisher(PositionSetpoint, 'setpoint', 10)
        node.create_subscription(ValveCommand, 'valve_command', self.cmds.append,
                                 QoSProfile(depth=1000))
        node.create_subscription(ControllerState, 'controller_state', self.diags.append,
                                 QoSProfile(depth=1000))
        probe.wait_until(lambda: self.state_pub.get_subscription_count() > 0
                         and self.sp_pub.get_subscription_count() > 0, 20.0, 'controller up')
        self.set_srv = node.create_client(SetParameters, '/controller/set_parameters')
        self.atomic_srv = node.create_client(SetParametersAtomically,
                                             '/controller/set_parameters_atomically')
        self.get_srv = node.create_client(GetParameters, '/controller/get_parameters')

    def now_ns(self) -> int:
        return self.probe.node.get_clock().now().nanoseconds

    def state(self, position=0.0, p1=3.7e5, p2=3.7e5, stamp_ns=None, velocity=0.0) -> int:
        msg = ActuatorState(position=position, velocity=velocity, pressure_1=p1,
                            pressure_2=p2, supply_pressure=5e5)
        stamp_ns = self.now_ns() if stamp_ns is None else stamp_ns
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        self.state_pub.publish(msg)
        self.last_msg = msg
        return stamp_ns

    def answer(self, stamp_ns: int, timeout_s: float = 5.0) -> tuple[ValveCommand,
                                                                     ControllerState]:
        """The command and diagnostics for the state with ``stamp_ns``.

        The state goes over a best-effort subscription: it is republished (same stamp, so
        the controller holds its output, dt == 0) until answered.
        """
        last = [0.0]

        def find():
            import time
            if time.monotonic() - last[0] > 0.2:
                self.state_pub.publish(self.last_msg)
                last[0] = time.monotonic()
            c = [m for m in self.cmds if m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                 == stamp_ns]
            d = [m for m in self.diags if m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                 == stamp_ns]
            return (c[0], d[0]) if c and d else None
        last[0] = __import__('time').monotonic()
        self.probe.wait_until(lambda: find() is not None, timeout_s, f'answer to {stamp_ns}')
        return find()

    def set(self, **values) -> list:
        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                for k, v in values.items()])
        return self.probe.call(self.set_srv, req).results

    def get(self, *names) -> list:
        res = self.probe.call(self.get_srv, GetParameters.Request(names=list(names)))
        return [Parameter.from_parameter_msg(
            __import__('rcl_interfaces.msg', fromlist=['Parameter']).Parameter(name=n, value=v)
        ).value for n, v in zip(names, res.values, strict=True)]


@pytest.mark.parametrize(('arg', 'names'), [
    ('kp:=abc', ("'kp'", "'abc'")),  # a string for a double
    ('gains_locked:=7', ("'gains_locked'", "'7'")),  # an integer for a bool
    ('kp:=-1.0', ('kp', '-1.0')),  # outside the descriptor's range
    ('controller_type:=fuzzy', ('controller_type', "'fuzzy'")),  # refused by the core
])
def test_bad_parameter_at_start_one_error_line_exit_2(arg: str, names: tuple[str, ...]) -> None:
    """A bad parameter at start is one line ``controller: error: ...`` on stderr naming the
    parameter and its value, and exit code 2, without a traceback."""
    res = subprocess.run([str(executable('it2flc_controller', 'controller')), '--ros-args',
                          '-p', arg], capture_output=True, text=True, timeout=60)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2, res.stderr
    assert len(lines) == 1 and lines[0].startswith('controller: error: '), res.stderr
    assert all(name in lines[0] for name in names), lines[0]
    assert 'Traceback' not in res.stderr + res.stdout


def test_safe_zero_volt_cases(spawn, probe) -> None:
    """No setpoint, NaN/absurd state, stale state: 0 V with the reason; never a NaN command."""
    h = Harness(probe, spawn)
    cmd, diag = h.answer(h.state(0.0))
    assert cmd.voltage == 0.0 and diag.safe_reason == S.SAFE_NO_SETPOINT
    h.sp_pub.publish(PositionSetpoint(position=0.05))
    probe.wait_until(lambda: h.answer(h.state(0.0))[1].safe_reason == S.SAFE_NONE, 5.0,
                     'normal step after the setpoint')
    for bad in (dict(position=math.nan), dict(p1=math.inf), dict(position=50.0),
                dict(p2=-1.0), dict(velocity=math.nan)):
        cmd, diag = h.answer(h.state(**bad))
        assert cmd.voltage == 0.0 and diag.safe_reason == S.SAFE_NONFINITE_STATE, bad
    cmd, diag = h.answer(h.state(0.0, stamp_ns=h.now_ns() - 2_000_000_000))
    assert cmd.voltage == 0.0 and diag.safe_reason == S.SAFE_STALE_STATE
    cmd, diag = h.answer(h.state(0.0, stamp_ns=h.now_ns() + 3600 * 10**9))  # absurd stamp
    assert cmd.voltage == 0.0 and diag.safe_reason == S.SAFE_STALE_STATE
    assert all(math.isfinite(c.voltage) for c in h.cmds)
    assert diag.fault_count >= 8
    log = spawn.log('controller')
    assert 'no setpoint received yet' in log and 'state older' in log


def test_stalled_state_stream_gives_zero_volt_then_recovers(spawn, probe) -> None:
    """When states stop, the stale timer commands 0 V; when they return, control resumes."""
    h = Harness(probe, spawn, ['-p', 'stale_timeout_s:=0.05'])
    h.sp_pub.publish(PositionSetpoint(position=0.05))
    probe.wait_until(lambda: h.answer(h.state(0.0))[0].voltage > 0.0, 5.0, 'positive command')
    n = len(h.cmds)
    probe.wait_until(lambda: any(d.safe_reason == S.SAFE_STALE_STATE for d in h.diags[n:]),
                     3.0, 'stale 0 V command')
    assert all(c.voltage == 0.0 for c in h.cmds[n + 1:])
    cmd, diag = h.answer(h.state(0.0))
    assert diag.safe_reason == S.SAFE_NONE and cmd.voltage > 0.0


def test_commands_equal_core_controller_and_carry_state_stamp(spawn, probe) -> None:
    """The node is a thin shell: its commands equal Controller.step on the same inputs."""
    h = Harness(probe, spawn, ['-p', 'kp:=7.0', '-p', 'k_pf:=0.001',
                               '-p', 'stale_timeout_s:=10.0'])
    h.sp_pub.publish(PositionSetpoint(position=0.1))
    probe.wait_until(lambda: h.answer(h.state(0.0))[1].safe_reason == S.SAFE_NONE, 5.0, 'go')
    core = Controller(ControllerConfig(kp=7.0, k_pf=0.001))
    t0 = h.now_ns() - 10**9  # a clock jump backwards, as after a plant restart: filters reset
    for k in range(60):
        stamp = t0 + k * 1_000_000
        y, p1, p2 = 0.001 * k, 3.7e5 + 500.0 * k, 3.7e5 - 300.0 * k
        # the node counts time from its last filter reset (here the jump, at t0)
        expected = core.step((stamp - t0) * 1e-9, 0.1, y, p1, p2)
        cmd, diag = h.answer(h.state(y, p1, p2, stamp_ns=stamp))
        if k == 0:
            assert diag.safe_reason == S.SAFE_CLOCK_JUMP
        assert cmd.voltage == expected.command  # bit for bit
        assert diag.z_lower == expected.z_lower
        assert diag.error == pytest.approx(0.1 - y)


def test_fuzzy_controller_with_integral_equals_the_core(spawn, probe) -> None:
    """The IT2-FLC with ki > 0 (the PID-like FLC): ki is described for every type and the
    node's commands equal the core's bit for bit, integral included."""
    h = Harness(probe, spawn, ['-p', 'ki:=4.0', '-p', 'stale_timeout_s:=10.0'])
    client = probe.node.create_client(DescribeParameters, '/controller/describe_parameters')
    desc = probe.call(client, DescribeParameters.Request(names=['ki'])).descriptors[0]
    assert desc.description == f"{PARAM_RANGES['ki'].description} [1/(m s)]"
    assert 'pid only' not in desc.description
    h.sp_pub.publish(PositionSetpoint(position=0.1))
    probe.wait_until(lambda: h.answer(h.state(0.0))[1].safe_reason == S.SAFE_NONE, 5.0, 'go')
    core = Controller(ControllerConfig(ki=4.0))
    pd = Controller(ControllerConfig())
    t0 = h.now_ns() - 10**9  # a clock jump backwards: the node's filters reset here
    for k in range(40):
        stamp = t0 + k * 1_000_000
        expected = core.step((stamp - t0) * 1e-9, 0.1, 0.001 * k, 3.7e5, 3.7e5)
        without = pd.step((stamp - t0) * 1e-9, 0.1, 0.001 * k, 3.7e5, 3.7e5)
        cmd, _ = h.answer(h.state(0.001 * k, stamp_ns=stamp))
        assert cmd.voltage == expected.command, k  # bit for bit
    assert core.integral > 0.0 and expected.command > without.command
    assert h.set(ki=0.0)[0].successful and h.get('ki') == [0.0]


def test_parameters_refused_with_reason_and_applied_atomically(spawn, probe) -> None:
    """Invalid values change nothing and say why; an atomic set changes all at once."""
    h = Harness(probe, spawn)
    before = h.get('kp', 'kd', 'ka', 'e_sigma_lower', 'controller_type')
    for values in (dict(kp=math.nan), dict(kp=-1.0), dict(controller_type='fuzzy'),
                   dict(e_sigma_lower=[0.9, 0.9, 0.9]), dict(u_max=-5.0),
                   dict(ka=1e9), dict(kp='fast')):
        res = h.set(**values)
        assert not res[0].successful, values
        assert res[0].reason, values
    assert h.get('kp', 'kd', 'ka', 'e_sigma_lower', 'controller_type') == before
    req = SetParametersAtomically.Request(parameters=[
        Parameter('kp', value=8.0).to_parameter_msg(),
        Parameter('kd', value=0.2).to_parameter_msg(),
        Parameter('e_sigma_upper', value=[0.3, 0.3, 0.3]).to_parameter_msg()])
    res = probe.call(h.atomic_srv, req).result
    assert not res.successful and 'sigma' in res.reason  # upper below the default lower
    assert h.get('kp', 'kd') == before[:2]
    req = SetParametersAtomically.Request(parameters=[
        Parameter('kp', value=8.0).to_parameter_msg(),
        Parameter('kd', value=0.2).to_parameter_msg(),
        Parameter('ka', value=9.0).to_parameter_msg()])
    assert probe.call(h.atomic_srv, req).result.successful
    assert h.get('kp', 'kd', 'ka') == [8.0, 0.2, 9.0]


def test_scheduled_setpoints_and_reset_flag(spawn, probe) -> None:
    """A setpoint stamped ahead applies from the state with that stamp; a state flagged
    STATUS_RESET resets the filters (zero error rate on that step)."""
    h = Harness(probe, spawn, ['-p', 'stale_timeout_s:=10.0'])
    h.sp_pub.publish(PositionSetpoint(position=0.02))
    probe.wait_until(lambda: h.answer(h.state(0.0))[1].setpoint == 0.02, 5.0, 'first setpoint')
    t0 = h.now_ns()
    h.answer(h.state(0.0, stamp_ns=t0))
    ahead = PositionSetpoint(position=0.08)
    ahead.header.stamp.sec, ahead.header.stamp.nanosec = divmod(t0 + 5_000_000, 10**9)
    h.sp_pub.publish(ahead)
    import time
    time.sleep(0.3)  # delivered well before the states it is scheduled for
    seen = []
    for k in range(1, 11):
        seen.append(h.answer(h.state(0.001 * k, stamp_ns=t0 + k * 1_000_000))[1].setpoint)
    assert seen == [0.02] * 4 + [0.08] * 6
    msg_stamp = t0 + 11_000_000
    msg = ActuatorState(position=0.05, pressure_1=3.7e5, pressure_2=3.7e5,
                        status=ActuatorState.STATUS_RESET)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(msg_stamp, 10**9)
    h.state_pub.publish(msg)
    h.last_msg = msg
    cmd, diag = h.answer(msg_stamp)
    assert diag.safe_reason == S.SAFE_PLANT_RESET and diag.error_rate == 0.0
    assert cmd.voltage != 0.0


def test_compensation_parameters_declared_with_descriptors(spawn, probe) -> None:
    """Every compensation field is a ROS parameter with its unit, description and range; a
    realistic controller file loads through --params-file, and the node commands exactly as
    the core with that config (here the rest zone's 0 V hold and the overlap inverse)."""
    path = ROOT / 'src' / 'it2flc_controller' / 'config' / 'realistic_32mm_it2.yaml'
    h = Harness(probe, spawn, ['--params-file', str(path), '-p', 'stale_timeout_s:=10.0'])
    client = probe.node.create_client(DescribeParameters, '/controller/describe_parameters')
    res = probe.call(client, DescribeParameters.Request(names=list(COMPENSATION_FIELDS)))
    for name, desc in zip(COMPENSATION_FIELDS, res.descriptors, strict=True):
        rng = PARAM_RANGES[name]
        assert desc.name == name
        assert desc.description == f'{rng.description} [{rng.unit}]'
        assert (desc.floating_point_range[0].from_value,
                desc.floating_point_range[0].to_value) == (rng.min, rng.max)
    config = ControllerConfig.from_params(load_params_yaml(path))
    assert h.get(*COMPENSATION_FIELDS) == [getattr(config, n) for n in COMPENSATION_FIELDS]
    h.sp_pub.publish(PositionSetpoint(position=0.1))
    probe.wait_until(lambda: h.answer(h.state(0.0))[1].setpoint == 0.1, 5.0, 'setpoint')
    core = Controller(config)
    t0 = h.now_ns() - 10**9  # a clock jump backwards: the node's filters reset here
    for k, y in enumerate((0.0, 0.05, 0.0999, 0.09995, 0.1, 0.1)):
        stamp = t0 + k * 1_000_000
        expected = core.step((stamp - t0) * 1e-9, 0.1, y, 3.7e5, 3.6e5)
        cmd, _ = h.answer(h.state(y, 3.7e5, 3.6e5, stamp_ns=stamp))
        assert cmd.voltage == expected.command, k  # bit for bit
    assert core.at_rest and abs(expected.command) > 0.0  # the hold law vents the 10.6 N
