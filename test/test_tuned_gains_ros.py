"""Gains tuned offline meet their own reported metrics when rerun through the nodes over ROS.

``tune_offline`` (a small CA budget) writes ``controller.yaml`` and ``tuning.json``; the
controller node is started with ``--params-file controller.yaml`` against plant_sim in lockstep,
a deterministic 0.1 m step episode is recorded to a bag (run again if reported invalid, as
the tuner does), and the bag's step metrics must equal
the ones ``tuning.json`` reports for the best gains at nominal, within a few control periods.
"""

from __future__ import annotations

import json

from ros_harness import lockstep_step_episode

from ca_tuner.bags.io import read_trace
from ca_tuner.cli import tune_offline
from ca_tuner.scoring.metrics import step_metrics

#: hold before the step [s of sim time]: see test_closed_loop_ros.py
STEP_M, RUN_S, HOLD_S = 0.1, 1.0, 1.0
TOL = {'rise_time_s': 0.003, 'settling_time_s': 0.01, 'overshoot_pct': 0.3,
       'steady_state_error_m': 1e-4}


def test_offline_tuned_gains_meet_their_metrics_over_ros(spawn, tmp_path) -> None:
    """tune_offline's YAML on the controller node reproduces tuning.json's step metrics."""
    out = tmp_path / 'tune'
    assert tune_offline.main(['--out', str(out), '--population', '8', '--iterations', '3',
                              '--t-end', str(RUN_S), '--vars', 'Kp,Kd,Ka,k_pf', '--no-plots',
                              '--no-progress']) == 0
    reported = json.loads((out / 'tuning.json').read_text())['best']['metrics_nominal']
    res = lockstep_step_episode(spawn, tmp_path, STEP_M, HOLD_S, RUN_S,
                                ['--params-file', str(out / 'controller.yaml')])
    assert res.completed and res.valid, res.message
    trace = read_trace(res.bag)
    ros = step_metrics(trace.t_s, trace.setpoint_m, trace.position_m, trace.command_v)
    for name, tol in TOL.items():
        assert abs(getattr(ros, name) - reported[name]) <= tol, (name, getattr(ros, name),
                                                                  reported[name])
