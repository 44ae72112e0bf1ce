"""plant_sim's noisy-episode mode over ROS: the same gains score differently from one episode to
the next with the mode on, and exactly the same with it off.

plant_sim (lockstep) and a controller with the default gains run two of the tuner's
deterministic reset-step episodes (``EpisodeRunner.run_reset_step``) one after the other; each
bag is scored with the tuner's own cost (``online.trace_cost``). With the shipped preset
``config/noisy_episodes.yaml`` (rig sensor, a +-15 N load and a +-5 mm start drawn at every
reset) the two costs differ and the plant's log names each reset's draw; with the defaults
(mode off) the two bags give the same cost.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from ros_harness import lockstep_step_episodes

from ca_tuner.bags.io import read_trace
from ca_tuner.scoring.cost import CostWeights
from ca_tuner.tuning.online import trace_cost

PRESET = (Path(__file__).resolve().parents[1] / 'src' / 'pneu_plant_sim' / 'config'
          / 'noisy_episodes.yaml')
#: the episode: hold [s of sim time] (long enough that the step setpoint, sent when the reset
#: is answered, reaches the controller in time on a loaded machine), step [m], run after it [s]
HOLD_S, STEP_M, RUN_S = 0.5, 0.1, 0.7


def _costs(spawn, tmp_path: Path, plant_args: list[str]) -> list[float]:
    results = lockstep_step_episodes(spawn, tmp_path, STEP_M, HOLD_S, RUN_S, 2,
                                     plant_args=plant_args)
    costs = []
    for res in results:
        assert res.completed and res.valid, res.message
        costs.append(trace_cost(read_trace(res.bag), CostWeights()).cost)
    return costs


@pytest.mark.parametrize('mode', ['on', 'off'])
def test_same_gains_score_differently_only_with_the_mode_on(spawn, tmp_path, mode) -> None:
    """Two episodes of the default gains: different costs with the preset (each reset's draw
    logged by the plant), the same cost (1e-12) without it."""
    args = ['--params-file', str(PRESET)] if mode == 'on' else []
    a, b = _costs(spawn, tmp_path, args)
    log = spawn.log('plant')
    if mode == 'on':
        assert abs(a - b) > 1e-4 * a, (a, b)
        assert 'noisy episodes' in log
        assert 'episode 0: start' in log and 'episode 1: start' in log
    else:
        assert a == pytest.approx(b, rel=1e-12, abs=0.0)
        assert 'episode 0' not in log
