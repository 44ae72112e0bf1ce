"""Regression guard: the shipped realistic files keep their move-benchmark figures.

For each ``src/it2flc_controller/config/realistic_32mm_<type>.yaml`` a representative part of
the move benchmark (``ca_tuner.scoring.moves``; the full one is ``python bench/bench_moves.py``)
runs on ``src/pneu_plant_sim/config/realistic_32mm.yaml`` with its sensor model (noise seed 0):
the moves of :data:`MOVES` (the 63 N load hold, the 100 mm steps from mid-stroke and from the
ends, the 2 mm steps towards the ends) on the plants of :data:`PLANTS` (the preset, its mass
+30 % and three corners where the benchmark's worst figures fall), 45 runs per file. Each of
the four ``MoveTargets()`` metrics (worst over those runs) must be within its target, except
where the file misses the target on this subset: there it must stay within the figure
measured here (:data:`GUARDED`) plus :data:`REGRESSION_MARGIN` (a regression guard, not the
target).

Targets on the full benchmark (worst over 30 moves x 19 plants, noise seed 0; doc/controller.md,
'Friction and overlap compensation'):

* it2: every target met (hunting 0, steady-state error 0.055 mm, overshoot 1.91 %, 2 %
  settling of the 100 mm steps 0.231 s; held to the targets here);
* t1: hunting, steady-state error and overshoot met; 100 mm settling **missed** (0.374 s;
  guarded here);
* pid: steady-state error met; hunting **missed** (0.084 mm pp against 0.02 mm), overshoot
  **missed** (2.56 % against 2 %), 100 mm settling **missed** (0.363 s; guarded here). The
  hunting and the overshoot miss on single runs (a +100 mm and a +200 mm step on two corners)
  with the benchmark's noise realization; on this subset's they are within the targets, and
  are held to them.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from ca_tuner.scoring.moves import MoveTargets, move_plants, run_moves, standard_moves
from ca_tuner.tuning.offline import load_params_yaml
from it2flc_controller import ControllerConfig
from pneu_plant_sim.driver.preset import load_preset

_ROOT = Path(__file__).resolve().parents[4]
_CONFIG = _ROOT / 'src' / 'it2flc_controller' / 'config'
SIM = load_preset(_ROOT / 'src' / 'pneu_plant_sim' / 'config' / 'realistic_32mm.yaml')
NOISE_SEED = 0
MOVES = ('hold at 0 mm, 63 N load step', 'step +100 mm from +0 mm', 'step -100 mm from +0 mm',
         'step +100 mm from +125 mm', 'step -100 mm from +125 mm', 'step +100 mm from -125 mm',
         'step -100 mm from -125 mm', 'step +2 mm from +125 mm', 'step -2 mm from -125 mm')
PLANTS = ('preset', 'M +30%', 'M- b- tau_v+ Kf+', 'M+ b- tau_v+ Kf-', 'M+ b+ tau_v+ Kf+')
#: The four target metrics, in the order of ``MoveTargets.check``.
METRICS = ('hunting_pp_m', 'steady_state_error_m', 'overshoot_pct',
           'settling_time_s (100 mm)')
#: Slack of a guarded (missed) figure: relative, and absolute in the metric's unit.
REGRESSION_MARGIN = {'hunting_pp_m': (0.2, 5.0e-6), 'steady_state_error_m': (0.2, 5.0e-6),
                     'overshoot_pct': (0.2, 0.2), 'settling_time_s (100 mm)': (0.1, 0.02)}
#: Figures measured on this subset (noise seed 0) for the targets a file misses here:
#: file -> metric -> worst [m, %, s].
GUARDED: dict[str, dict[str, float]] = {
    'realistic_32mm_it2.yaml': {},
    'realistic_32mm_t1.yaml': {'settling_time_s (100 mm)': 0.340},
    'realistic_32mm_pid.yaml': {'settling_time_s (100 mm)': 0.362},
}


def _subset() -> tuple[list, list]:
    plants = dict(move_plants(SIM.params))
    moves = {m.name: m for m in standard_moves(SIM.params)}
    return [(n, plants[n]) for n in PLANTS], [moves[n] for n in MOVES]


def test_the_subset_is_part_of_the_benchmark() -> None:
    """Every move and plant named here is one of the benchmark's; one file per type."""
    plants, moves = _subset()
    assert len(plants) == len(PLANTS) and len(moves) == len(MOVES)
    assert sorted(GUARDED) == sorted(p.name for p in _CONFIG.glob('realistic_32mm_*.yaml'))
    for figures in GUARDED.values():
        assert set(figures) <= set(METRICS)


@pytest.mark.parametrize('name', sorted(GUARDED))
def test_shipped_realistic_file_keeps_its_move_figures(name: str) -> None:
    """Each target metric within its target, or (a target missed here) within the guarded
    figure plus the regression margin."""
    config = ControllerConfig.from_params(load_params_yaml(_CONFIG / name))
    plants, moves = _subset()
    checks = MoveTargets().check(run_moves(config, plants, moves, sensor=SIM.sensor,
                                           seed=NOISE_SEED))
    assert [c.name for c in checks] == list(METRICS)
    figures = ', '.join(f'{c.name} {c.worst:.4g}' for c in checks)
    for check in checks:
        if check.name in GUARDED[name]:
            rel, abs_ = REGRESSION_MARGIN[check.name]
            bound = GUARDED[name][check.name] * (1.0 + rel) + abs_
            assert check.worst <= bound, f'{name}: {check.name} regressed; {figures}'
        else:
            assert check.met, f'{name}: {check.name} misses its target; {figures}'
