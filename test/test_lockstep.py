"""Lockstep under faults: no commander, a silent commander, a paused controller mid-episode.

plant_sim in lockstep waits for the command of each state while the loop is closed; a state
reached without it carries ``STATUS_UNCOMMANDED``, and an episode that contains one is invalid.
"""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest
from rclpy.qos import QoSProfile

from ca_tuner.ros.episode_node import EpisodeRunner, step_profile
from pneu_msgs.msg import ActuatorState, ValveCommand

UNCOMMANDED = ActuatorState.STATUS_UNCOMMANDED


def stamp_of(msg: ActuatorState) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_lockstep_without_commander_free_runs_flagged(spawn, probe) -> None:
    """No publisher on valve_command: the sim does not hang; it runs near real-time pace with
    the valve closed by the watchdog, and every state says it was reached uncommanded."""
    spawn.start('pneu_plant_sim', 'plant_sim', ['--ros-args', '-p', 'clock_mode:=lockstep'],
                label='plant')
    states: list[ActuatorState] = []
    probe.node.create_subscription(ActuatorState, 'state', states.append, QoSProfile(depth=1000))
    # from the first state with the valve closed by the watchdog on (the first 20 ms of sim
    # time precede it; on a loaded machine this node may see only part of them at first)
    probe.wait_until(lambda: len(states) > 10 and any(
        s.status & ActuatorState.STATUS_WATCHDOG for s in states), 30.0, 'states')
    n0, t0, wall0 = len(states), stamp_of(states[-1]), time.monotonic()
    time.sleep(1.0)
    later = states[n0:]
    sim_s = (stamp_of(later[-1]) - t0) * 1e-9
    wall_s = time.monotonic() - wall0
    assert 0.1 * wall_s < sim_s < 1.5 * wall_s, (sim_s, wall_s)  # moving, not racing
    assert all(s.status & UNCOMMANDED for s in later)
    assert all(s.status & ActuatorState.STATUS_WATCHDOG for s in later)
    assert all(abs(s.spool_position) < 1e-12 for s in later)


def test_silent_commander_is_a_counted_fault_and_the_loop_recovers(spawn, probe) -> None:
    """A commander that stops answering: after lockstep_timeout_s the plant advances without
    it (flagged, logged with a count); once it answers again the loop closes again."""
    spawn.start('pneu_plant_sim', 'plant_sim', ['--ros-args', '-p', 'clock_mode:=lockstep',
                                                '-p', 'lockstep_timeout_s:=0.2'], label='plant')
    node = probe.node
    pub = node.create_publisher(ValveCommand, 'valve_command', 10)
    answering = threading.Event()
    answering.set()
    states: list[ActuatorState] = []

    def on_state(msg: ActuatorState) -> None:
        states.append(msg)
        if answering.is_set():
            cmd = ValveCommand(voltage=0.5)
            cmd.header = msg.header
            pub.publish(cmd)

    node.create_subscription(ActuatorState, 'state', on_state, QoSProfile(depth=1000))

    def closed_since(n: int) -> bool:
        return sum(1 for s in states[n:] if not s.status & UNCOMMANDED) > 50

    probe.wait_until(lambda: closed_since(0), 30.0, 'the loop to close')
    assert 'the loop is closed' in spawn.log('plant')
    answering.clear()
    n_pause = len(states)
    time.sleep(0.6)
    probe.wait_until(lambda: any(s.status & UNCOMMANDED for s in states[n_pause:]), 10.0,
                     'a state flagged STATUS_UNCOMMANDED after the timeout')
    first_flagged = next(s for s in states[n_pause:] if s.status & UNCOMMANDED)
    before = [s for s in states[n_pause:] if stamp_of(s) < stamp_of(first_flagged)]
    assert len(before) <= 1, 'the plant advanced past a state before the timeout'
    log = spawn.log('plant')
    assert 'lockstep_timeout_s = 0.2 s (timeout 1)' in log, log
    answering.set()
    n_resume = len(states)
    probe.wait_until(lambda: closed_since(n_resume), 30.0, 'the loop to close again')


@pytest.mark.parametrize('kind', ['reset_step', 'profile'])
def test_paused_controller_makes_the_episode_invalid(spawn, tmp_path, kind) -> None:
    """SIGSTOP the controller mid-episode for longer than lockstep_timeout_s: the plant
    advances without its commands, and the episode is reported invalid (both episode kinds)."""
    import rclpy

    spawn.start('pneu_plant_sim', 'plant_sim', ['--ros-args', '-p', 'clock_mode:=lockstep',
                                                '-p', 'lockstep_timeout_s:=0.2',
                                                '-p', 'lockstep_max_rtf:=1.0'], label='plant')
    ctrl = spawn.start('it2flc_controller', 'controller',
                       ['--ros-args', '-p', 'use_sim_time:=true'], label='controller')
    rclpy.init()
    runner = EpisodeRunner('', use_sim_time=True)

    def pause() -> None:
        # from the episode's start: a reset-step episode starts when the reset is answered,
        # a profile episode once its first setpoint is confirmed; either took over 0.3 s on a
        # loaded machine (the pause then fell before the episode)
        def started() -> bool:
            if kind == 'reset_step':
                return runner._step is not None and runner._step.window is not None
            return runner._monitor is not None

        deadline = time.monotonic() + 30.0
        while not started() and time.monotonic() < deadline:
            time.sleep(0.001)
        time.sleep(0.3)  # well inside the 1.5 s episode (paced at real time at most)
        os.kill(ctrl.pid, signal.SIGSTOP)
        time.sleep(0.6)
        os.kill(ctrl.pid, signal.SIGCONT)

    try:
        runner.wait_for_axis(30.0)
        runner.confirm_setpoint(0.0)
        pauser = threading.Thread(target=pause)
        pauser.start()
        if kind == 'reset_step':
            res = runner.run_reset_step(0.0, 0.05, 0.1, 1.4, tmp_path / 'bag')
        else:
            res = runner.run_episode(step_profile(0.0, 0.05, 0.1), 1.5, tmp_path / 'bag',
                                     step_size_m=0.05)
        pauser.join()
    finally:
        os.kill(ctrl.pid, signal.SIGCONT)
        runner.close()
        rclpy.try_shutdown()
    assert not res.valid, res.message
    assert 'STATUS_UNCOMMANDED' in res.message, res.message
    assert 'lockstep_timeout_s' in spawn.log('plant')
