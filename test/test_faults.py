"""Faults and bad input as a system: killed and restarted nodes, bad setpoints and parameters,
interrupted recordings (doc/ros.md, section 'Shutdown'; doc/tuning.md, section 'Bags')."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile

from ca_tuner.bags.io import read_trace
from ca_tuner.errors import BagError
from pneu_msgs.msg import ActuatorState, ControllerState, PositionSetpoint, ValveCommand

HERE = Path(__file__).resolve().parent
S = ControllerState


def stamp_of(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_bad_setpoints_are_refused_and_counted(spawn, probe) -> None:
    """NaN/inf/absurd setpoints: refused, counted, last setpoint kept; none yet -> 0 V."""
    spawn.start('pneu_plant_sim', 'plant_sim', ['--ros-args'], label='plant')
    spawn.start('it2flc_controller', 'controller', ['--ros-args'], label='controller')
    node = probe.node
    diags: list[ControllerState] = []
    node.create_subscription(ControllerState, 'controller_state', diags.append,
                             QoSProfile(depth=1000))
    pub = node.create_publisher(PositionSetpoint, 'setpoint', 10)
    probe.wait_until(lambda: pub.get_subscription_count() > 0 and diags, 20.0, 'controller')
    for bad in (math.nan, math.inf, -math.inf, 1e6):
        pub.publish(PositionSetpoint(position=bad))
    probe.wait_until(lambda: diags[-1].refused_setpoints == 4, 5.0, 'four refusals')
    probe.wait_until(lambda: diags[-1].safe_reason == S.SAFE_NONFINITE_SETPOINT, 5.0, '0 V')
    assert diags[-1].command == 0.0
    pub.publish(PositionSetpoint(position=0.03))
    probe.wait_until(lambda: diags[-1].safe_reason == S.SAFE_NONE, 5.0, 'control')
    pub.publish(PositionSetpoint(position=math.nan))
    probe.wait_until(lambda: diags[-1].refused_setpoints == 5, 5.0, 'fifth refusal')
    time.sleep(0.1)
    assert diags[-1].setpoint == 0.03 and diags[-1].safe_reason == S.SAFE_NONE
    assert all(math.isfinite(d.command) for d in diags)
    assert 'refused setpoint' in spawn.log('controller')


def test_invalid_parameter_sets_leave_behaviour_unchanged(spawn, probe) -> None:
    """Random invalid parameter sets are refused with a reason; the next 100 commands equal
    those of an untouched twin fed the same states."""
    for ns in ('a', 'b'):
        spawn.start('it2flc_controller', 'controller',
                    ['--ros-args', '-r', f'__ns:=/{ns}', '-p', 'stale_timeout_s:=10.0'],
                    label=f'controller-{ns}')
    node = probe.node
    cmds = {ns: {} for ns in 'ab'}
    pubs, sps = {}, {}
    for ns in 'ab':
        node.create_subscription(ValveCommand, f'/{ns}/valve_command',
                                 lambda m, ns=ns: cmds[ns].__setitem__(stamp_of(m), m.voltage),
                                 QoSProfile(depth=1000))
        pubs[ns] = node.create_publisher(ActuatorState, f'/{ns}/state', QoSProfile(depth=100))
        sps[ns] = node.create_publisher(PositionSetpoint, f'/{ns}/setpoint', 10)
    probe.wait_until(lambda: all(p.get_subscription_count() for p in [*pubs.values(),
                                                                       *sps.values()]),
                     20.0, 'both controllers')
    diags = {ns: [] for ns in 'ab'}
    for ns in 'ab':
        node.create_subscription(ControllerState, f'/{ns}/controller_state', diags[ns].append,
                                 QoSProfile(depth=1000))
    rng = np.random.default_rng(7)
    client = node.create_client(SetParametersAtomically, '/a/controller/set_parameters_atomically')
    single = node.create_client(SetParameters, '/a/controller/set_parameters')
    invalid = [
        [('kp', math.nan)], [('kd', -0.1)], [('ka', math.inf)], [('controller_type', 'pd')],
        [('e_sigma_lower', [0.9, 0.9, 0.9])], [('levels_lower', [2.0, 0.0, 0.0, 0.0, 0.0])],
        [('u_min', 5.0)], [('kp', 'big')], [('tau_w', 0.0)], [('e_centers', [1.0, 0.0, -1.0])],
        [('universe_min', 3.0)], [('stale_timeout_s', -1.0)], [('k_pf', 2.0)],
        [('e_sigma_upper', [0.1])],
    ]
    t0 = node.get_clock().now().nanoseconds

    def exchange(k: int, base: int = t0) -> None:
        msg = ActuatorState(position=0.02 * math.sin(k / 15), velocity=0.0,
                            pressure_1=3.7e5 + 1e3 * math.cos(k / 7), pressure_2=3.6e5)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(base + k * 1_000_000, 10**9)
        for ns in 'ab':
            pubs[ns].publish(msg)

        def answered() -> bool:
            if not all(stamp_of(msg) in cmds[ns] for ns in 'ab'):
                for ns in 'ab':
                    if stamp_of(msg) not in cmds[ns]:
                        pubs[ns].publish(msg)
                return False
            return True
        probe.wait_until(answered, 5.0, f'answers to state {k}')

    # warm up until both have the setpoint, on a timeline 2 s ahead; the compared run then
    # starts with a clock jump backwards, which resets both controllers' filters alike
    for j in range(1000):
        for ns in 'ab':
            sps[ns].publish(PositionSetpoint(position=0.1))
        exchange(j, base=t0 + 2 * 10**9)
        if all(d and d[-1].safe_reason == S.SAFE_NONE for d in diags.values()):
            break
    for k in range(20):
        exchange(k)
    assert all(d[-1].safe_reason in (S.SAFE_NONE, S.SAFE_CLOCK_JUMP) for d in diags.values())
    k = 20
    for _ in range(12):
        # one random invalid change mixed with valid-looking ones, sent atomically
        bad = invalid[rng.integers(len(invalid))]
        good = [('kp', float(rng.uniform(1, 20))), ('ka', float(rng.uniform(1, 50)))]
        params = [Parameter(n, value=v).to_parameter_msg() for n, v in good + bad]
        res = probe.call(client, SetParametersAtomically.Request(parameters=params)).result
        assert not res.successful and res.reason, bad
        res = probe.call(single, SetParameters.Request(parameters=[
            Parameter(n, value=v).to_parameter_msg() for n, v in bad])).results[0]
        assert not res.successful and res.reason, bad
        for _ in range(2):  # the node keeps controlling between the refused changes
            exchange(k)
            k += 1
    first = k
    for k in range(first, first + 100):
        exchange(k)
    stamps = [t0 + j * 1_000_000 for j in range(20, k + 1)]
    assert [cmds['a'][s] for s in stamps] == [cmds['b'][s] for s in stamps]
    assert any(abs(cmds['a'][s]) > 0.1 for s in stamps)


def test_controller_killed_valve_closes_and_restart_has_no_kick(spawn, probe) -> None:
    """Kill -9 the controller mid-move: the plant closes the valve within the watchdog time;
    a restarted controller resumes with a zero derivative on its first step."""
    spawn.start('pneu_plant_sim', 'plant_sim', ['--ros-args', '-p', 'watchdog_s:=0.02'],
                label='plant')
    # a low output gain makes a slow move (about a second), so that the kill lands mid-move
    # even when this test's own node lags behind the 1 kHz streams
    slow = ['--ros-args', '-p', 'ka:=1.5']
    ctrl = spawn.start('it2flc_controller', 'controller', slow, label='controller')
    node = probe.node
    latest: list[ActuatorState] = []  # depth 1: always the newest state, however slow we are
    states: list[ActuatorState] = []
    diags: list[ControllerState] = []
    def keep_latest(m: ActuatorState) -> None:
        latest[:] = [m]

    node.create_subscription(ActuatorState, 'state', keep_latest, QoSProfile(depth=1))
    pub = node.create_publisher(PositionSetpoint, 'setpoint', 10)
    probe.wait_until(lambda: pub.get_subscription_count() > 0 and latest, 20.0, 'loop up')

    def moving() -> bool:
        pub.publish(PositionSetpoint(position=0.15))
        return bool(latest) and abs(latest[-1].velocity) > 0.02
    probe.wait_until(moving, 10.0, 'moving')
    assert abs(latest[-1].position - 0.15) > 0.01, 'the move ended before the kill'
    node.create_subscription(ActuatorState, 'state', states.append, QoSProfile(depth=10000))
    time.sleep(0.05)
    kill_ns = node.get_clock().now().nanoseconds  # every command was sent before this
    os.killpg(ctrl.pid, signal.SIGKILL)
    ctrl.wait()
    probe.wait_until(lambda: states and stamp_of(states[-1]) > kill_ns + 300_000_000, 10.0,
                     'states after the kill')
    after = [s for s in states if stamp_of(s) > kill_ns]
    closed = [s for s in after if s.status & ActuatorState.STATUS_WATCHDOG]
    assert closed, 'the plant never reported the watchdog'
    # the safety property, in the plant's own periods (each realtime tick advances the sim by
    # one 1 ms period): after the last valid command the valve stays open for at most 20
    # periods, then closes. The stamps are the wall time of the ticks: a plant starved of CPU
    # ticks late, so a bound on the first closed stamp would time the machine, not the plant
    # (it read 28-35 ms with both cores loaded); 5 periods are allowed for commands sent before
    # the kill that the plant received after it
    seqs = [s.sequence for s in after[:after.index(closed[0]) + 1]]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), 'states lost: periods unseen'
    open_after = [s for s in after[:after.index(closed[0])]
                  if not s.status & ActuatorState.STATUS_WATCHDOG]
    assert len(open_after) <= 20 + 5, f'{len(open_after)} periods with the valve still open'
    assert all(s.status & ActuatorState.STATUS_WATCHDOG
               for s in after[after.index(closed[0]):]), 'the valve opened again'
    assert abs(after[-1].spool_position) < 1e-9  # spool back at centre
    node.create_subscription(ControllerState, 'controller_state', diags.append,
                             QoSProfile(depth=1000))
    n_diag = 0
    spawn.start('it2flc_controller', 'controller', slow, label='controller2')

    def controlling() -> bool:
        pub.publish(PositionSetpoint(position=0.15))  # until the new node has discovered us
        return any(d.safe_reason == S.SAFE_NONE for d in diags[n_diag:])
    probe.wait_until(controlling, 20.0, 'restarted controller controlling')
    first = next(d for d in diags[n_diag:] if d.safe_reason == S.SAFE_NONE)
    assert first.error_rate == 0.0  # no derivative kick
    assert abs(first.command) <= 10.0


def test_plant_restart_resets_controller_filters(spawn, probe) -> None:
    """A restarted lockstep plant (its clock starts again at 0): the controller resets its
    filters, says so, and keeps commanding finite voltages."""
    plant = spawn.start('pneu_plant_sim', 'plant_sim',
                        ['--ros-args', '-p', 'clock_mode:=lockstep'], label='plant')
    spawn.start('it2flc_controller', 'controller', ['--ros-args', '-p', 'use_sim_time:=true'],
                label='controller')
    node = probe.node
    diags: list[ControllerState] = []
    node.create_subscription(ControllerState, 'controller_state', diags.append,
                             QoSProfile(depth=1000))
    pub = node.create_publisher(PositionSetpoint, 'setpoint', 10)
    probe.wait_until(lambda: pub.get_subscription_count() > 0, 20.0, 'controller')
    pub.publish(PositionSetpoint(position=0.05))
    # 10 s of sim (lockstep runs faster than real time): the restarted plant free-runs at
    # real-time pace until the controller has discovered it, which must take less than that
    # for its clock to be seen going backwards
    probe.wait_until(lambda: diags and stamp_of(diags[-1]) > 10_000_000_000, 60.0,
                     '10 s of sim')
    spawn.stop(plant)
    spawn.start('pneu_plant_sim', 'plant_sim', ['--ros-args', '-p', 'clock_mode:=lockstep'],
                label='plant2')
    probe.wait_until(lambda: any(d.safe_reason == S.SAFE_CLOCK_JUMP for d in diags), 30.0,
                     'clock jump noticed')
    assert 'went backwards' in spawn.log('controller')
    i = next(i for i, d in enumerate(diags) if d.safe_reason == S.SAFE_CLOCK_JUMP)
    assert diags[i].error_rate == 0.0
    probe.wait_until(lambda: len(diags) > i + 50, 30.0, 'control after the restart')
    assert all(math.isfinite(d.command) for d in diags)


def test_killed_recording_is_marked_incomplete(spawn, tmp_path) -> None:
    """A recorder killed mid-episode leaves '<bag>.incomplete', refused when read."""
    spawn.start('pneu_plant_sim', 'plant_sim', ['--ros-args', '-p', 'clock_mode:=lockstep'],
                label='plant')
    spawn.start('it2flc_controller', 'controller', ['--ros-args', '-p', 'use_sim_time:=true'],
                label='controller')
    bag = tmp_path / 'episode'
    rec = subprocess.Popen([sys.executable, str(HERE / 'record_episode.py'), str(bag), '600'],
                           stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert rec.stdout is not None
        line = rec.stdout.readline()
        assert line.strip() == 'recording', line
        partial = tmp_path / 'episode.incomplete'
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not any(partial.glob('*')):
            time.sleep(0.1)
        time.sleep(1.0)
    finally:
        os.killpg(rec.pid, signal.SIGKILL)
        rec.wait()
    assert not bag.exists(), 'a killed recording must not look complete'
    assert partial.is_dir()
    with pytest.raises(BagError, match='incomplete'):
        read_trace(partial)
    out = subprocess.run([str(Path(os.environ['PNEU_ROOT']) / 'install' / 'ca_tuner' / 'lib' /
                          'ca_tuner' / 'score_bag'), str(tmp_path)], capture_output=True,
                         text=True)
    assert out.returncode == 1 and 'incomplete' in out.stderr
    assert 'Traceback' not in out.stderr
