"""The closed loop over ROS (plant_sim + controller processes, lockstep) against the core loop.

The same controller, gains and plant run once through the nodes and once through
``ca_tuner.scoring.closed_loop.simulate_scalar``; the step metrics must agree within the stated
tolerances. The episode is the deterministic one of the tuner (a reset-flagged start, the step
scheduled on the state stamps, lockstep paced so that the recorder keeps up), so the loops
differ only in the core loop's time arithmetic (k * dt against stamp differences).
"""

from __future__ import annotations

import pytest
from ros_harness import lockstep_step_episode

from ca_tuner.bags.io import read_trace
from ca_tuner.scoring.closed_loop import simulate_scalar
from ca_tuner.scoring.metrics import step_metrics
from ca_tuner.scoring.profile import Profile
from it2flc_controller import ControllerConfig
from pneu_plant_sim.params import PlantParams

#: a hold of 1 s of sim time before the step: the step setpoint, sent when the reset is
#: answered, must reach the controller before then (0.67 s of wall time at the 1.5x pace);
#: 0.1 s and 0.3 s were seen too short on a heavily loaded machine (load average over 14)
HOLD_S, STEP_M, RUN_S = 1.0, 0.1, 1.7
#: |ROS - core| allowed: the same loop, up to the rounding of the time arithmetic
TOL = {'rise_time_s': 1e-3, 'settling_time_s': 2e-3, 'overshoot_pct': 0.05,
       'steady_state_error_m': 1e-5}


@pytest.mark.parametrize('load', ['quiet', 'loaded'])
@pytest.mark.parametrize('gains', [dict(), dict(kp=6.7, kd=0.18, ka=60.0, k_pf=0.025)],
                         ids=['defaults', 'pressure-feedback'])
def test_ros_step_matches_core_loop(spawn, tmp_path, request, gains, load) -> None:
    """A 0.1 m step over ROS in lockstep meets the core loop's figures within TOL, also with
    every core saturated by busy loops (``loaded``): lockstep waits for each command."""
    if load == 'loaded':
        request.getfixturevalue('cpu_load')
    args = [a for k, v in gains.items() for a in ('-p', f'{k}:={v}')]
    res = lockstep_step_episode(spawn, tmp_path, STEP_M, HOLD_S, RUN_S - HOLD_S, args)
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
