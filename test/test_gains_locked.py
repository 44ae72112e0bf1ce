"""``gains_locked`` over ROS: a locked controller refuses every config change and keeps
commanding as before; the tuner meets a locked controller with one error and exit code 2.

The twin test starts a locked controller and an unlocked twin with the same gains on two
namespaces, feeds both the same states from the in-process ``probe`` (each state republished
with its stamp until both answered, so both see the same sequence whatever the machine's load),
sends the locked one a ``set_parameters_atomically`` that changes every config field, and
compares the next 100 commands of the two.
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path
from typing import Any

import pytest

from it2flc_controller import Controller, ControllerConfig

LOCKED, TWIN = '/locked', '/twin'
P1, P2 = 3.7e5, 3.6e5  # chamber pressures of the fed states [Pa abs]
MS = 1_000_000  # [ns]
N_COMPARED = 100
#: start-up gains of both twins
GAINS = {'kp': 7.0, 'kd': 0.15, 'ka': 11.0, 'k_pf': 0.001}


def _every_field_changed() -> dict[str, Any]:
    """A valid change of every ControllerConfig field (each value differs from GAINS')."""
    changed = ControllerConfig(
        controller_type='t1', kp=9.0, kd=0.2, ka=9.0, ki=1.0, kt=50.0,
        antiwindup_strategy='none', e_centers=(-0.9, 0.1, 0.9), e_sigma_lower=(0.3, 0.3, 0.3),
        e_sigma_upper=(0.7, 0.7, 0.7), de_centers=(-0.8, 0.0, 0.8),
        de_sigma_lower=(0.35, 0.35, 0.35), de_sigma_upper=(0.65, 0.65, 0.65),
        levels_lower=(-1.1, -0.6, -0.1, 0.4, 0.9), levels_upper=(-0.9, -0.4, 0.1, 0.6, 1.1),
        universe_min=-1.2, universe_max=1.2, tau_d=0.003, derivative_on='error', u_min=-9.0,
        u_max=9.0, k_pf=0.01, tau_w=0.04, piston_area_m2=9.0e-4, u_overlap=0.2,
        u_overlap_band=0.005, e_rest=5e-5, e_rest_hyst=2e-5, k_rest=0.02, hold_share=0.5,
        e_fine=0.002, kd_fine=5.0, u_breakaway=0.01, v_stall=0.005, stall_rate=5.0,
        a_brake=20.0, k_brake=1.0, u_fine_max=0.3).to_params()
    start = ControllerConfig(**GAINS).to_params()
    assert set(changed) == set(start) and all(changed[k] != start[k] for k in changed)
    return changed


class Twins:
    """Feeds the same states to the controllers of ``namespaces``; collects their commands."""

    def __init__(self, probe: Any, namespaces: tuple[str, ...]) -> None:
        from rclpy.qos import QoSProfile

        from pneu_msgs.msg import ActuatorState, PositionSetpoint, ValveCommand

        self.probe, self.namespaces = probe, namespaces
        node = probe.node
        self.cmds: dict[str, dict[int, float]] = {ns: {} for ns in namespaces}
        self.state_pubs = {ns: node.create_publisher(ActuatorState, f'{ns}/state', 10)
                           for ns in namespaces}
        self.sp_pubs = {ns: node.create_publisher(PositionSetpoint, f'{ns}/setpoint', 10)
                        for ns in namespaces}
        for ns in namespaces:
            node.create_subscription(ValveCommand, f'{ns}/valve_command',
                                     lambda m, ns=ns: self._on_command(ns, m),
                                     QoSProfile(depth=1000))
        probe.wait_until(lambda: all(p.get_subscription_count() > 0 for p in
                                     (*self.state_pubs.values(), *self.sp_pubs.values())),
                         30.0, 'both controllers subscribed')

    def _on_command(self, ns: str, msg: Any) -> None:
        self.cmds[ns][msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec] = msg.voltage

    def setpoint(self, position: float) -> None:
        from pneu_msgs.msg import PositionSetpoint

        for pub in self.sp_pubs.values():
            pub.publish(PositionSetpoint(position=position))  # stamp 0: applies at once

    def step(self, stamp_ns: int, position: float, reset: bool = False,
             timeout_s: float = 10.0) -> dict[str, float]:
        """Publish one state to every controller, again every 0.2 s until each answered it
        (best effort may drop it; the same stamp again is a dt = 0 hold, no state change);
        returns each controller's command for it [V]."""
        from pneu_msgs.msg import ActuatorState

        msg = ActuatorState(position=position, velocity=0.0, pressure_1=P1, pressure_2=P2,
                            supply_pressure=6e5,
                            status=ActuatorState.STATUS_RESET if reset else 0)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10**9)
        sent = [-1.0]

        def answered() -> bool:
            if time.monotonic() - sent[0] > 0.2:
                for ns in self.namespaces:
                    if stamp_ns not in self.cmds[ns]:
                        self.state_pubs[ns].publish(msg)
                sent[0] = time.monotonic()
            return all(stamp_ns in self.cmds[ns] for ns in self.namespaces)
        self.probe.wait_until(answered, timeout_s, f'both commands for the state at {stamp_ns}')
        return {ns: self.cmds[ns][stamp_ns] for ns in self.namespaces}


def _params(probe: Any, ns: str, names: list[str]) -> dict[str, Any]:
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    client = probe.node.create_client(GetParameters, f'{ns}/controller/get_parameters')
    res = probe.call(client, GetParameters.Request(names=names))
    return {n: parameter_value_to_python(v) for n, v in zip(names, res.values, strict=True)}


def _set(probe: Any, ns: str, values: dict[str, Any], atomic: bool) -> list[Any]:
    from rcl_interfaces.srv import SetParameters, SetParametersAtomically
    from rclpy.parameter import Parameter

    params = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
    if atomic:
        client = probe.node.create_client(SetParametersAtomically,
                                          f'{ns}/controller/set_parameters_atomically')
        return [probe.call(client, SetParametersAtomically.Request(parameters=params)).result]
    client = probe.node.create_client(SetParameters, f'{ns}/controller/set_parameters')
    return list(probe.call(client, SetParameters.Request(parameters=params)).results)


def test_locked_controller_refuses_changes_and_commands_as_its_twin(spawn: Any, probe: Any
                                                                    ) -> None:
    """A set_parameters_atomically with every config field is refused by the locked
    controller with 'gains locked' (so are single set_parameters and a change of gains_locked
    itself); its parameters stay; its next 100 commands equal those of the untouched unlocked
    twin fed the same states, and the core Controller's with the start-up gains."""
    gain_args = [a for k, v in GAINS.items() for a in ('-p', f'{k}:={v}')]
    for ns, locked in ((LOCKED, 'true'), (TWIN, 'false')):
        spawn.start('it2flc_controller', 'controller', [
            '--ros-args', '-r', f'__ns:={ns}', '-p', f'gains_locked:={locked}',
            '-p', 'stale_timeout_s:=10.0', *gain_args], label=f'controller{ns.strip("/")}')
    twins = Twins(probe, (LOCKED, TWIN))
    changed = _every_field_changed()
    names = sorted(changed)
    before = _params(probe, LOCKED, names)
    assert before == _params(probe, TWIN, names)

    res = _set(probe, LOCKED, changed, atomic=True)[0]
    assert not res.successful and 'gains locked' in res.reason, res.reason
    for one in (_set(probe, LOCKED, {'kp': 3.0}, atomic=False)[0],
                _set(probe, LOCKED, {'e_sigma_upper': [0.8, 0.8, 0.8]}, atomic=False)[0]):
        assert not one.successful and 'gains locked' in one.reason, one.reason
    lock_change = _set(probe, LOCKED, {'gains_locked': False}, atomic=False)[0]
    assert not lock_change.successful and 'read-only' in lock_change.reason
    assert _params(probe, LOCKED, [*names, 'gains_locked']) == {**before, 'gains_locked': True}
    assert _params(probe, TWIN, ['gains_locked']) == {'gains_locked': False}

    def setpoint_taken() -> bool:
        """Setpoint again (the first ones can be lost right after discovery), then a state:
        both took it once both commands are non-zero (no setpoint yet gives 0 V)."""
        twins.setpoint(0.1)
        now_ns = probe.node.get_clock().now().nanoseconds
        return all(v != 0.0 for v in twins.step(now_ns, 0.0).values())
    probe.wait_until(setpoint_taken, 30.0, 'setpoint taken by both')
    # a reset-flagged state restarts both from clean filters: from here the twins see the same
    # sequence of states
    t0 = probe.node.get_clock().now().nanoseconds
    positions = [0.1 * (1.0 - (1.0 - k / N_COMPARED) ** 2) for k in range(N_COMPARED)]
    got = [twins.step(t0 + k * MS, y, reset=k == 0) for k, y in enumerate(positions)]
    locked_cmds = [c[LOCKED] for c in got]
    twin_cmds = [c[TWIN] for c in got]
    assert locked_cmds == twin_cmds  # bit for bit: the refused change did not apply

    start = Controller(ControllerConfig(**GAINS))
    expected = [start.step(k * MS * 1e-9, 0.1, y, P1, P2).command
                for k, y in enumerate(positions)]
    assert locked_cmds == expected
    other = Controller(ControllerConfig.from_params(changed))
    if_applied = [other.step(k * MS * 1e-9, 0.1, y, P1, P2).command
                  for k, y in enumerate(positions)]
    # discriminates
    assert sum(a != b for a, b in zip(if_applied, expected, strict=True)) > N_COMPARED // 2
    assert len(set(locked_cmds)) > N_COMPARED // 2  # a moving loop, not a constant 0 V

    log = spawn.log('controllerlocked')
    assert log.count('gains locked') == 1, log  # logged once at start
    assert 'gains locked' not in spawn.log('controllertwin')


def test_tuner_exits_2_before_any_episode_on_a_locked_controller(spawn: Any, tmp_path: Path
                                                                 ) -> None:
    """The tuner reads gains_locked of every axis' controller at start: one locked axis of
    two gives exit code 2, one error line naming that axis, no episode, no run folder."""
    for ns, locked in (('/free', 'false'), ('/held', 'true')):
        remap = ['-r', f'__ns:={ns}', '-r', f'/clock:={ns}/clock']
        spawn.start('pneu_plant_sim', 'plant_sim',
                    ['--ros-args', *remap, '-p', 'clock_mode:=lockstep',
                     '-p', 'lockstep_max_rtf:=1.0'], label=f'plant_sim{ns.strip("/")}')
        spawn.start('it2flc_controller', 'controller',
                    ['--ros-args', *remap, '-p', 'use_sim_time:=true',
                     '-p', f'gains_locked:={locked}'], label=f'controller{ns.strip("/")}')
    out = tmp_path / 'run'
    proc = spawn.start('ca_tuner', 'tuner', [
        '--ros-args', '-p', "namespaces:=['/free', '/held']", '-p', f'output_dir:={out}',
        '-p', 'population:=4', '-p', 'iterations:=1', '-p', 'axis_timeout_s:=60.0'],
        label='tuner')
    try:
        rc = proc.wait(120)
    except subprocess.TimeoutExpired:
        pytest.fail(f'tuner still running after 120 s:\n{spawn.log("tuner")[-4000:]}')
    log = spawn.log('tuner')
    assert rc == 2, log
    errors = [line for line in log.splitlines() if 'error' in line.lower()]
    assert len(errors) == 1, log
    assert errors[0].startswith("tuner: error: axis '/held': gains locked"), log
    assert "'/free'" not in errors[0]
    assert 'Traceback' not in log
    assert not out.exists(), sorted(p.name for p in out.iterdir())  # no episode, no checkpoint
    assert 'gen 0' not in log
