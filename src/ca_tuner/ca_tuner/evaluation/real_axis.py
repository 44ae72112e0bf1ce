"""Section 10 of the ``evaluate`` report: the real axis, i.e. the move benchmark of every
report controller on the paper's plant and on the ``realistic_32mm`` preset of ``plant_sim``.

The moves, plants, metrics and targets are those of :mod:`ca_tuner.scoring.moves`
(doc/tuning.md, 'Move benchmark'). Full budget: every move on the 19 plants of each set;
quick: the 100 mm steps, the hold and the track on the base plant and its two masses. The
record holds, per plant set, the load step of the hold [N] and, per controller, the worst and
mean of each metric, the targets met or missed, and the worst settling time per step size (the
figure).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from typing import Any

from ca_tuner.scoring.moves import (
    Move,
    MoveMetrics,
    MoveTargets,
    move_plants,
    run_moves,
    standard_moves,
    summarize,
)
from it2flc_controller import ControllerConfig
from pneu_plant_sim.driver.preset import load_preset
from pneu_plant_sim.params import PlantParams
from pneu_plant_sim.sensor import SensorModel

__all__ = ['PRESET', 'run_real_axis', 'settling_by_size']

#: the plant preset of the realistic set
PRESET = 'realistic_32mm'


def settling_by_size(metrics: Sequence[MoveMetrics], moves: Sequence[Move]
                     ) -> dict[str, float]:
    """Worst 2 % settling time [s] over starts, directions and plants, per step size [mm]."""
    size_of = {m.name: round(abs(m.size_m) * 1e3) for m in moves if m.kind == 'step'}
    worst: dict[str, float] = defaultdict(float)
    for m in metrics:
        if m.kind == 'step':
            key = str(size_of[m.move])
            worst[key] = max(worst[key], m.settling_time_s)
    return dict(sorted(worst.items(), key=lambda kv: int(kv[0])))


def run_real_axis(configs: dict[str, ControllerConfig], *, quick: bool, seed: int
                  ) -> dict[str, Any]:
    """Section 10: the move benchmark of ``configs`` on the ideal and the realistic plant."""
    preset = load_preset(PRESET)
    sets: dict[str, tuple[PlantParams, SensorModel | None]] = {
        'ideal': (PlantParams.nominal(), None), 'realistic': (preset.params, preset.sensor)}
    targets = MoveTargets()
    rec: dict[str, Any] = {'preset': PRESET, 'targets': targets.to_dict(), 'sets': {}}
    for set_name, (base, sensor) in sets.items():
        plants = move_plants(base)
        moves = standard_moves(base)
        if quick:
            plants = plants[:3]
            moves = [m for m in moves if m.kind != 'step' or round(abs(m.size_m), 3) == 0.1]
        holds = [m.load_n for m in moves if m.kind == 'hold']
        sec: dict[str, Any] = {'plants': [n for n, _ in plants],
                               'moves': [m.name for m in moves],
                               'hold_load_n': holds[0] if holds else math.nan,
                               'controllers': {}}
        for key, config in configs.items():
            res = run_moves(config, plants, moves, sensor=sensor, seed=seed)
            checks = targets.check(res)
            sec['controllers'][key] = {
                'summary': {k: {'worst': w, 'mean': m} for k, (w, m) in summarize(res).items()},
                'targets': {c.name: {'worst': c.worst, 'limit': c.limit, 'met': c.met}
                            for c in checks},
                'targets_met': sum(c.met for c in checks),
                'settling_by_size_s': settling_by_size(res, moves),
                'stuck_moves': sum(m.kind == 'step' and math.isinf(m.settling_time_s)
                                   for m in res),
            }
        rec['sets'][set_name] = sec
    return rec
