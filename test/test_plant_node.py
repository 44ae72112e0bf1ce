"""plant_sim as a process over ROS: lockstep determinism, watchdog, refusals, reset, params."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data

from pneu_msgs.msg import ActuatorState, ValveCommand
from pneu_msgs.srv import Reset
from pneu_plant_sim.driver.axis import SimAxis
from pneu_plant_sim.driver.config import SimConfig, parameter_table
from pneu_plant_sim.integrate import PlantStepper
from pneu_plant_sim.model import initial_state
from pneu_plant_sim.params import PlantParams

DT_NS = 1_000_000
PRESET = (Path(__file__).resolve().parents[1] / 'src' / 'pneu_plant_sim' / 'config'
          / 'realistic_32mm_delays.yaml')  # every plant effect, the delays too


def script(k: int, k0: int) -> float:
    """The scripted valve voltage for state k: 0 V until k0 (while the graph connects)."""
    if k < k0:
        return 0.0
    return 3.0 * math.sin(2 * math.pi * (k - k0) / 80.0) + (2.0 if (k // 50) % 2 else -1.0)


def run_scripted_lockstep(probe, scale: float, n_after: int) -> tuple[int, dict[int, np.ndarray]]:
    """Answer every state of a lockstep ``plant_sim`` with ``scale * script(k, k0)``.

    The script starts 5 steps after the loop is closed (``k0``: the first state that the
    plant reached with our command; until then it free-runs, flagging STATUS_UNCOMMANDED).
    Returns ``k0`` and the states by step ``k`` (position, velocity, P1, P2, spool, supply
    pressure) up to ``k0 + n_after``; fails if lockstep advanced without our command.
    """
    node = probe.node
    states: dict[int, np.ndarray] = {}
    pub = node.create_publisher(ValveCommand, 'valve_command', 10)
    start: list[int] = []
    flagged: list[int] = []

    def on_state(msg: ActuatorState) -> None:
        k = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) // DT_NS
        states[k] = np.array([msg.position, msg.velocity, msg.pressure_1, msg.pressure_2,
                              msg.spool_position, msg.supply_pressure])
        if msg.status & ActuatorState.STATUS_UNCOMMANDED:
            flagged.append(k)
        elif not start and pub.get_subscription_count() > 0:
            start.append(k + 5)
        cmd = ValveCommand(voltage=scale * script(k, start[0]) if start else 0.0)
        cmd.header = msg.header
        pub.publish(cmd)

    node.create_subscription(ActuatorState, 'state', on_state, QoSProfile(depth=100))
    probe.wait_until(lambda: bool(start), 30.0, 'the plant to match the command publisher')
    k0 = start[0]
    n_steps = k0 + n_after
    probe.wait_until(lambda: max(states, default=0) >= n_steps, 60.0, f'{n_steps} states')
    assert not [k for k in flagged if k >= k0], 'lockstep advanced without our command'
    for k in range(k0, n_steps + 1):
        assert k in states, f'state {k} missing'
    return k0, states


def test_lockstep_trajectory_equals_core_integrator(spawn, probe) -> None:
    """In lockstep, the published states equal PlantStepper fed the same commands."""
    spawn.start('pneu_plant_sim', 'plant_sim',
                ['--ros-args', '-p', 'clock_mode:=lockstep', '-p', 'initial_position:=0.02',
                 # this process answers the states; on a loaded machine it was seen starved
                 # for more than the default 2 s, and the plant then (rightly) went on alone
                 '-p', 'lockstep_timeout_s:=30.0'],
                label='plant')
    k0, states = run_scripted_lockstep(probe, 1.0, 400)
    n_steps = k0 + 400
    params = PlantParams.nominal()
    stepper = PlantStepper(params)
    stepper.reset(initial_state(params, 0.02))
    expected = {0: stepper.state}
    for k in range(1, n_steps + 1):
        expected[k] = stepper.step(script(k - 1, k0))
    for k in range(k0, n_steps + 1):
        np.testing.assert_allclose(states[k][:5], expected[k], rtol=1e-12, atol=1e-12,
                                   err_msg=f'state {k}')
    moved = max(abs(states[k][0] - 0.02) for k in range(k0, n_steps + 1))
    assert moved > 1e-3, 'the scripted commands did not move the piston'


def _flatten(tree: dict, prefix: str = '') -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def test_realistic_preset_in_lockstep_equals_the_core_axis(spawn, probe) -> None:
    """plant_sim starts with the realistic preset (friction, valve effects, a sagging supply,
    sensor noise, command and measurement delays) and its published states, the supply
    pressure included, equal the ROS-free SimAxis of the same parameters fed the same
    commands: the delays and the reservoir of the node are those of the core."""
    spawn.start('pneu_plant_sim', 'plant_sim',
                ['--ros-args', '--params-file', str(PRESET), '-p', 'clock_mode:=lockstep',
                 '-p', 'lockstep_timeout_s:=30.0'], label='plant')
    k0, states = run_scripted_lockstep(probe, 1.9, 300)
    n_steps = k0 + 300
    given = _flatten(yaml.safe_load(PRESET.read_text())['plant_sim']['ros__parameters'])
    values = {name: default for name, default, _, _ in parameter_table()}
    cfg = SimConfig.from_values({**values, **given, 'clock_mode': 'lockstep',
                                 'lockstep_timeout_s': 30.0})
    assert cfg.command_delay_steps > 0 and cfg.measurement_delay_steps > 0
    assert cfg.params.supply and cfg.sensor.noisy
    axis = SimAxis(cfg)
    expected = {}
    for k in range(n_steps + 1):
        s = axis.sample()
        expected[k] = np.append(s.state, s.supply_pressure)
        axis.watchdog.offer(1.9 * script(k, k0), axis.t_ns)
        axis.step(axis.t_ns)
    for k in range(k0, n_steps + 1):
        np.testing.assert_allclose(states[k], expected[k], rtol=1e-12, atol=1e-12,
                                   err_msg=f'state {k}')
    sag = cfg.params.Ps - min(states[k][5] for k in range(k0, n_steps + 1))
    assert sag > 1e3, 'the supply did not sag under the scripted moves'
    assert 'refused' not in spawn.log('plant')


def test_watchdog_and_refused_commands_close_the_valve(spawn, probe) -> None:
    """No command: watchdog bit set, spool closes; NaN and out-of-range commands are refused."""
    spawn.start('pneu_plant_sim', 'plant_sim', ['--ros-args', '-p', 'clock_mode:=realtime'],
                label='plant')
    node = probe.node
    last: list[ActuatorState] = []
    node.create_subscription(ActuatorState, 'state', lambda m: last.append(m),
                             qos_profile_sensor_data)
    probe.wait_until(lambda: len(last) > 50, 20.0, 'states')
    probe.wait_until(lambda: last[-1].status & ActuatorState.STATUS_WATCHDOG, 5.0, 'watchdog')
    assert abs(last[-1].spool_position) < 1e-12
    pub = node.create_publisher(ValveCommand, 'valve_command', qos_profile_sensor_data)
    probe.wait_until(lambda: pub.get_subscription_count() > 0, 10.0, 'plant subscription')
    for bad in (float('nan'), float('inf'), 25.0):
        last.clear()

        # published until the plant says it refused one: the first samples may go out before
        # the plant has matched this publisher (the subscription count is the publisher's view)
        def refused(bad: float = bad) -> bool:
            pub.publish(ValveCommand(voltage=bad))
            return any(m.status & ActuatorState.STATUS_COMMAND_REFUSED for m in last)
        probe.wait_until(refused, 5.0, f'refusal of {bad}')
        assert all(abs(m.spool_position) < 1e-12 for m in last)
    # a valid command stream opens the valve and clears both bits
    def good() -> bool:
        pub.publish(ValveCommand(voltage=2.0))
        return bool(last) and last[-1].status == 0 and last[-1].spool_position > 1e-5
    probe.wait_until(good, 5.0, 'valve opening on valid commands')
    assert 'refused valve command' in spawn.log('plant')
    assert 'no valid valve command' in spawn.log('plant')


def test_reset_service_and_parameter_refusal(spawn, probe) -> None:
    """~/reset restores the initial state; invalid parameters are refused with a reason."""
    spawn.start('pneu_plant_sim', 'plant_sim',
                ['--ros-args', '-p', 'clock_mode:=realtime', '-p', 'initial_position:=-0.05'],
                label='plant')
    node = probe.node
    last: list[ActuatorState] = []
    node.create_subscription(ActuatorState, 'state', lambda m: last.append(m),
                             qos_profile_sensor_data)
    probe.wait_until(lambda: len(last) > 10, 20.0, 'states')
    assert last[-1].position == pytest.approx(-0.05)
    setp = node.create_client(SetParameters, '/plant_sim/set_parameters')
    cases = [('plant.M', -1.0), ('plant.M', float('nan')), ('initial_position', 0.3),
             ('clock_mode', 'warp'), ('plant.Ps', 5.0e4)]
    for name, value in cases:
        req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        res = probe.call(setp, req).results[0]
        assert not res.successful, (name, value)
        assert res.reason, (name, value)
    req = SetParameters.Request(parameters=[
        Parameter('initial_position', value=0.04).to_parameter_msg()])
    assert probe.call(setp, req).results[0].successful
    res = probe.call(node.create_client(Reset, '/plant_sim/reset'), Reset.Request())
    assert res.success and '0.04' in res.message and 't_ns=' in res.message
    last.clear()
    probe.wait_until(lambda: len(last) > 5, 5.0, 'states after reset')
    assert last[-1].position == pytest.approx(0.04)
    flagged = [m for m in last if m.status & ActuatorState.STATUS_RESET]
    assert len(flagged) <= 1 and all(not m.status & ActuatorState.STATUS_RESET
                                     for m in last[1:])
    assert last[-1].pressure_1 == pytest.approx(PlantParams.nominal().P0)
