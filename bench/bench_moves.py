"""The move benchmark of every shipped controller: the moves a user makes, on two plant sets.

Usage (from the repository root, after ``source scripts/env.sh``)::

    python bench/bench_moves.py            # every move, every plant
    python bench/bench_moves.py --quick    # the 100 mm steps, the hold and the track only

For every shipped controller (the default of each ``controller_type`` and every controller
parameter file in ``src/*/config/``), the moves of :func:`ca_tuner.scoring.moves.standard_moves`
(28 steps of 2-200 mm from three starts, a hold under a 63.4 N load step, a 200 mm S-curve) run
on two sets of 19 plants (:func:`~ca_tuner.scoring.moves.move_plants`: the base, its mass
-+30 %, its 16 Table 1 corners):

* ``ideal``: the paper's plant (Table 1, viscous friction only, exact sensors);
* ``realistic``: the ``realistic_32mm`` preset of ``plant_sim`` (stiction, valve overlap and
  leakage, unequal flow gains, quantized and noisy sensors; seeded).

It prints the worst and the mean of each metric, then the real-axis targets of
:class:`~ca_tuner.scoring.moves.MoveTargets` as met or missed. Quality figures, not timings:
the ideal set is the baseline that the realistic set is compared with.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from ca_tuner.scoring.moves import (
    Move,
    MoveTargets,
    move_plants,
    run_moves,
    standard_moves,
    summarize,
)
from ca_tuner.scoring.presets import is_controller_params_file
from ca_tuner.tuning.offline import load_params_yaml
from it2flc_controller import CONTROLLER_TYPES, ControllerConfig
from pneu_plant_sim.driver.preset import load_preset
from pneu_plant_sim.params import PlantParams

ROOT = Path(__file__).resolve().parents[1]
#: metric -> (column title, scale of the printed value)
COLUMNS = {'settling_time_s': ('settle s', 1.0), 'overshoot_pct': ('overshoot %', 1.0),
           'steady_state_error_m': ('ss err mm', 1e3), 'hunting_pp_m': ('hunt pp mm', 1e3),
           'peak_error_m': ('peak err mm', 1e3), 'saturation_share': ('sat share', 1.0)}


def shipped_controllers() -> list[tuple[str, ControllerConfig]]:
    """The default of each type and every controller parameter file under ``src/*/config``."""
    out = [(f'default {t}', ControllerConfig(controller_type=t)) for t in CONTROLLER_TYPES]
    for path in sorted(ROOT.glob('src/*/config/**/*.yaml')):
        if not is_controller_params_file(path):
            continue  # a plant preset
        out.append((path.stem, ControllerConfig.from_params(load_params_yaml(path))))
    return out


def _fmt(value: float, scale: float) -> str:
    return 'inf' if math.isinf(value) else 'nan' if math.isnan(value) else f'{value * scale:.3g}'


def _target(name: str, worst: float) -> str:
    """A target's worst value in the table's units (mm for lengths)."""
    if name.endswith('_m'):
        return f'{name[:-2]} {_fmt(worst, 1e3)} mm'
    return f'{name} {_fmt(worst, 1.0)}'


def main() -> int:
    """Print the tables; exit 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='the 100 mm steps, hold and track')
    args = ap.parse_args()
    realistic = load_preset('realistic_32mm')
    sets = {'ideal': (PlantParams.nominal(), None), 'realistic': (realistic.params,
                                                                   realistic.sensor)}
    targets = MoveTargets()
    print(f'moves benchmark{" (--quick: 100 mm steps, hold, track)" if args.quick else ""}; '
          f'targets: {targets.to_dict()}')
    for set_name, (base, sensor) in sets.items():
        plants = move_plants(base)
        moves: list[Move] = standard_moves(base)
        if args.quick:
            moves = [m for m in moves if m.kind != 'step' or '100 mm' in m.name]
        print(f'\n### {set_name} plants ({len(plants)}), {len(moves)} moves, worst / mean')
        head = f'{"controller":<24}' + ''.join(f'{t:>22}' for t, _ in COLUMNS.values())
        print(head + f'{"wall s":>8}')
        verdicts = []
        for name, config in shipped_controllers():
            t0 = time.perf_counter()
            res = run_moves(config, plants, moves, sensor=sensor, seed=0)
            wall = time.perf_counter() - t0
            s = summarize(res)
            cells = ''.join(f'{_fmt(s[k][0], sc) + " / " + _fmt(s[k][1], sc):>22}'
                            for k, (_, sc) in COLUMNS.items())
            print(f'{name:<24}{cells}{wall:>8.1f}')
            verdicts.append((name, targets.check(res)))
        print('targets (worst over moves and plants):')
        for name, checks in verdicts:
            text = '; '.join(f'{_target(c.name, c.worst)} {"met" if c.met else "MISSED"}'
                             for c in checks)
            print(f'  {name:<22} {text}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
