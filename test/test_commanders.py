"""One commander per valve over ROS: a second controller closes the valve, stopping it gives
control back (plant_sim's one-commander rule, package README of pneu_plant_sim)."""

from __future__ import annotations

import signal
from typing import Any

from rclpy.qos import QoSProfile

from pneu_msgs.msg import ActuatorState, ControllerState, PositionSetpoint

FLAG = ActuatorState.STATUS_COMMANDERS


def test_two_controllers_close_the_valve_and_one_gets_it_back(spawn: Any, probe: Any) -> None:
    """A second controller on the axis: every command refused (flag on every state, spool back
    to centre within the watchdog time of states); SIGINT to it: after the quiet time the
    first state flags a reset and the first controller moves the axis again."""
    spawn.start('pneu_plant_sim', 'plant_sim', ['--ros-args', '-p', 'commander_quiet_s:=0.3'],
                label='plant')
    spawn.start('it2flc_controller', 'controller', [], label='controller_a')
    node = probe.node
    states: list[ActuatorState] = []
    # reliable and deep: the one state that flags the reset must not be lost
    node.create_subscription(ActuatorState, 'state', states.append, QoSProfile(depth=10000))
    pub = node.create_publisher(PositionSetpoint, 'setpoint', QoSProfile(depth=10))
    diags: list[ControllerState] = []
    node.create_subscription(ControllerState, 'controller_state', diags.append,
                             QoSProfile(depth=10000))

    def at(position: float) -> bool:
        pub.publish(PositionSetpoint(position=position))  # again until every one has it
        return bool(states) and abs(states[-1].position - position) < 2e-3

    probe.wait_until(lambda: at(0.05), 30.0, 'the first controller at 0.05 m')
    assert not any(s.status & FLAG for s in states)
    second = spawn.start('it2flc_controller', 'controller',
                         ['--ros-args', '-r', '__node:=controller_b'], label='controller_b')
    probe.wait_until(lambda: any(s.status & FLAG for s in states[-50:]), 30.0,
                     'STATUS_COMMANDERS on the states')
    first = next(i for i, s in enumerate(states) if s.status & FLAG)
    probe.wait_until(lambda: len(states) > first + 100, 10.0, '100 states after the conflict')
    # valve commanded 0 V from the first flagged state: the spool is centred within the 20
    # states of the watchdog time, and stays there while the conflict lasts
    window = states[first:first + 100]
    assert all(s.status & FLAG for s in window)
    assert all(abs(s.spool_position) < 1e-6 for s in window[20:]), \
        max(abs(s.spool_position) for s in window[20:])
    # the controllers say so too (checked once a second), in their diagnostics and log
    probe.wait_until(lambda: any(d.command_publishers == 2 for d in diags[-200:]), 10.0,
                     'controller_state.command_publishers == 2')
    # the plant names the publishers' nodes once the graph knows them (under load that took
    # longer than the conflict otherwise lasts here)
    probe.wait_until(lambda: '/controller_b' in spawn.log('plant'), 30.0,
                     "the plant's error naming /controller_b")
    # and the first controller's warning (its graph view lagged on a loaded machine: the
    # diagnostics above may be the second controller's, which shares the topic)
    probe.wait_until(lambda: 'another node publishes valve_command' in spawn.log('controller_a'),
                     30.0, "the first controller's warning about the second commander")
    second.send_signal(signal.SIGINT)
    assert second.wait(timeout=10.0) == 0
    n = len(states)
    probe.wait_until(lambda: any(not s.status & FLAG for s in states[n:]), 30.0,
                     'the flag cleared after the second controller stopped')
    k = next(i for i in range(n, len(states)) if not states[i].status & FLAG)
    resumed = states[k]
    assert resumed.sequence == states[k - 1].sequence + 1  # none lost in between
    assert resumed.status & ActuatorState.STATUS_RESET
    probe.wait_until(lambda: at(-0.05), 30.0, 'the first controller moves the axis again')
    probe.wait_until(lambda: diags[-1].command_publishers == 1, 10.0,
                     'controller_state.command_publishers back to 1')
    assert diags[-1].setpoint_publishers == 1  # this test's node
    assert 'only commander on valve_command again' in spawn.log('controller_a')
    log = spawn.log('plant')
    assert 'publishers on /valve_command' in log, log[-2000:]
    assert 'one commander again' in log
