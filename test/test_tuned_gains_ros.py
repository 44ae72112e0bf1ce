"""Gains tuned offline meet their own reported metrics when rerun through the nodes over ROS.

``tune_offline`` (a small CA budget) writes ``controller.yaml`` and ``tuning.json``; the
controller node is started with ``--params-file controller.yaml`` against plant_sim in lockstep,
a deterministic 0.1 m step episode is recorded to a bag, and the bag's step metrics must equal
the ones ``tuning.json`` reports for the best gains at nominal, within a few control periods.
"""

from __future__ import annotations

import json

from ca_tuner import tune_offline
from ca_tuner.bag import read_trace
from ca_tuner.episode_node import EpisodeRunner
from ca_tuner.metrics import step_metrics

STEP_M, RUN_S = 0.1, 1.0
TOL = {'rise_time_s': 0.003, 'settling_time_s': 0.01, 'overshoot_pct': 0.3,
       'steady_state_error_m': 1e-4}


def test_offline_tuned_gains_meet_their_metrics_over_ros(spawn, tmp_path) -> None:
    """tune_offline's YAML on the controller node reproduces tuning.json's step metrics."""
    import rclpy

    out = tmp_path / 'tune'
    assert tune_offline.main(['--out', str(out), '--population', '8', '--iterations', '3',
                              '--t-end', str(RUN_S), '--vars', 'Kp,Kd,Ka,k_pf', '--no-plots',
                              '--no-progress']) == 0
    reported = json.loads((out / 'tuning.json').read_text())['best']['metrics_nominal']
    spawn.start('pneu_plant_sim', 'plant_sim',
                ['--ros-args', '-p', 'clock_mode:=lockstep', '-p', 'lockstep_max_rtf:=1.5'],
                label='plant')
    spawn.start('it2flc_controller', 'controller',
                ['--ros-args', '-p', 'use_sim_time:=true', '--params-file',
                 str(out / 'controller.yaml')], label='controller')
    rclpy.init()
    runner = EpisodeRunner('', use_sim_time=True)
    try:
        runner.wait_for_axis(30.0)
        runner.confirm_setpoint(0.0)
        res = runner.run_reset_step(0.0, STEP_M, 0.1, RUN_S, tmp_path / 'bag')
    finally:
        runner.close()
        rclpy.try_shutdown()
    assert res.completed and res.valid, res.message
    trace = read_trace(res.bag)
    ros = step_metrics(trace.t_s, trace.setpoint_m, trace.position_m, trace.command_v)
    for name, tol in TOL.items():
        assert abs(getattr(ros, name) - reported[name]) <= tol, (name, getattr(ros, name),
                                                                  reported[name])
