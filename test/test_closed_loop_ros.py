"""The closed loop over ROS (plant_sim + controller processes, lockstep) against the core loop.

The same controller, gains and plant run once through the nodes and once through
``ca_tuner.closed_loop.simulate_scalar``; the step metrics must agree within the stated
tolerances. The episode is the deterministic one of the tuner (a reset-flagged start, the step
scheduled on the state stamps, lockstep paced so that the recorder keeps up), so the loops
differ only in the core loop's time arithmetic (k * dt against stamp differences).
"""

from __future__ import annotations

import pytest

from ca_tuner.bag import read_trace
from ca_tuner.closed_loop import Profile, simulate_scalar
from ca_tuner.episode_node import EpisodeRunner
from ca_tuner.metrics import step_metrics
from it2flc_controller.controller import ControllerConfig
from pneu_plant_sim.params import PlantParams

HOLD_S, STEP_M, RUN_S = 0.1, 0.1, 0.8
#: episodes tried until one is valid: on a loaded machine this recorder can lose states or
#: publish the step's schedule late; such an episode is reported invalid (and the tuner reruns
#: it); a valid one must match the core loop
ATTEMPTS = 3
#: |ROS - core| allowed: the same loop, up to the rounding of the time arithmetic
TOL = {'rise_time_s': 1e-3, 'settling_time_s': 2e-3, 'overshoot_pct': 0.05,
       'steady_state_error_m': 1e-5}


@pytest.mark.parametrize('load', ['quiet', 'loaded'])
@pytest.mark.parametrize('gains', [dict(), dict(kp=6.7, kd=0.18, ka=60.0, k_pf=0.025)],
                         ids=['defaults', 'pressure-feedback'])
def test_ros_step_matches_core_loop(spawn, tmp_path, request, gains, load) -> None:
    """A 0.1 m step over ROS in lockstep meets the core loop's figures within TOL, also with
    every core saturated by busy loops (``loaded``): lockstep waits for each command."""
    import rclpy

    if load == 'loaded':
        request.getfixturevalue('cpu_load')

    spawn.start('pneu_plant_sim', 'plant_sim', ['--ros-args', '-p', 'clock_mode:=lockstep',
                                                '-p', 'lockstep_max_rtf:=1.5'], label='plant')
    args = ['--ros-args', '-p', 'use_sim_time:=true']
    for k, v in gains.items():
        args += ['-p', f'{k}:={v}']
    spawn.start('it2flc_controller', 'controller', args, label='controller')
    rclpy.init()
    runner = EpisodeRunner('', use_sim_time=True)
    try:
        runner.wait_for_axis(30.0)
        for attempt in range(ATTEMPTS):  # an invalid episode is run again, as the tuner does
            runner.confirm_setpoint(0.0)
            res = runner.run_reset_step(0.0, STEP_M, HOLD_S, RUN_S - HOLD_S,
                                        tmp_path / f'bag{attempt}')
            if res.valid:
                break
    finally:
        runner.close()
        rclpy.try_shutdown()
    assert res.completed and res.valid, res.message
    trace = read_trace(res.bag)
    ros = step_metrics(trace.t_s, trace.setpoint_m, trace.position_m, trace.command_v)
    core_trace = simulate_scalar(ControllerConfig(**gains), PlantParams.nominal(),
                                 Profile.step(STEP_M, HOLD_S), RUN_S)
    core = step_metrics(core_trace.t_s, core_trace.setpoint_m, core_trace.position_m,
                        core_trace.command_v)
    for name, tol in TOL.items():
        assert abs(getattr(ros, name) - getattr(core, name)) <= tol, (
            name, getattr(ros, name), getattr(core, name))
    assert ros.ise_m2s == pytest.approx(core.ise_m2s, rel=1e-3)
    assert ros.overshoot_pct < 10.0 and ros.settling_time_s < 0.6  # a sane step at all
