"""The settling floor of the 100 mm steps of the move benchmark on the realistic preset.

For every 100 mm step move of ``standard_moves`` (three start positions, both directions) on
every plant of ``move_plants`` of ``src/pneu_plant_sim/config/realistic_32mm.yaml`` (19
plants), :func:`ca_tuner.scoring.floor.settling_floor` (open loop, true position, the voltage
held over 0.25 ms): the reach time (full valve; the floor of any controller), the
brake-limited entry and the best three-phase bang-bang settling time found. Printed per move:
the worst and the mean over the plants of each, and beside them the worst 2 % settling of the
shipped files ``src/it2flc_controller/config/realistic_32mm_{it2,t1,pid}.yaml`` on the same
move (``run_moves`` of each file alone with the preset's sensor model, noise seed 0, the
benchmark's per-move noise streams: the figures of ``bench/bench_moves.py``).

    python scripts/settling_floor.py [--no-controllers] [--rounds 3]

(run in the built workspace: ``source scripts/env.sh`` first; about 4 min of CPU, one process).
doc/controller.md, section 'Friction and overlap compensation', 'Limits', shows its output.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ca_tuner.scoring.floor import FloorResult, settling_floor
from ca_tuner.scoring.moves import Move, MoveMetrics, move_plants, run_moves, standard_moves
from ca_tuner.tuning.offline import load_params_yaml
from it2flc_controller import CONTROLLER_TYPES, ControllerConfig
from pneu_plant_sim.driver.preset import load_preset
from pneu_plant_sim.params import PlantParams
from pneu_plant_sim.sensor import SensorModel

ROOT = Path(__file__).resolve().parents[1]
PRESET = ROOT / 'src' / 'pneu_plant_sim' / 'config' / 'realistic_32mm.yaml'
CONFIG_DIR = ROOT / 'src' / 'it2flc_controller' / 'config'
STEP_M = 0.1


def _is_big(move: Move) -> bool:
    return move.kind == 'step' and math.isclose(abs(move.size_m), STEP_M)


def _only_big(fn: Callable[[Any], Any], jobs: Sequence[Any]) -> list[Any]:
    """A ``run_moves`` mapper that runs the 100 mm steps only (the others give no metrics),
    so each move keeps the noise stream it has in the whole benchmark."""
    return [fn(job) if _is_big(job.move) else [[]] for job in jobs]


def controller_settling(plants: list[tuple[str, PlantParams]], moves: list[Move],
                        sensor: SensorModel | None
                        ) -> dict[str, dict[str, float]]:
    """``{type: {move name: worst settling over the plants [s]}}`` of the shipped files."""
    out: dict[str, dict[str, float]] = {}
    for kind in CONTROLLER_TYPES:
        config = ControllerConfig.from_params(
            load_params_yaml(CONFIG_DIR / f'realistic_32mm_{kind}.yaml'))
        res: list[MoveMetrics] = run_moves(config, plants, moves, sensor=sensor,
                                           seed=0, mapper=_only_big)
        per: dict[str, float] = {}
        for m in res:
            per[m.move] = max(per.get(m.move, 0.0), m.settling_time_s)
        out[kind] = per
    return out


def _fmt(v: float) -> str:
    return 'inf' if math.isinf(v) else f'{v:.3f}'


def main() -> int:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--no-controllers', action='store_true',
                    help='the floors only (no closed-loop runs of the shipped files)')
    ap.add_argument('--rounds', type=int, default=3,
                    help='rounds of the bang-bang switch-time search (default 3)')
    args = ap.parse_args()
    t0 = time.monotonic()
    sim = load_preset(PRESET)
    plants = move_plants(sim.params)
    moves = standard_moves(sim.params)
    big = [m for m in moves if _is_big(m)]
    floors: dict[str, list[tuple[str, FloorResult]]] = {}
    for move in big:
        floors[move.name] = [(name, settling_floor(p, move.start_m, move.size_m,
                                                   search_rounds=args.rounds))
                             for name, p in plants]
    ctrl = {} if args.no_controllers else controller_settling(plants, moves, sim.sensor)
    print(f'realistic_32mm preset, {len(plants)} plants (move_plants), 100 mm steps of the move '
          'benchmark; floors open loop, true position, 0.25 ms hold; band +-2 mm; '
          '[s], worst / mean over the plants (worst plant)')
    head = '| move | reach floor | brake-limited entry | bang-bang settling |'
    if ctrl:
        head += ' ' + ' | '.join(f'{k} worst' for k in ctrl) + ' |'
    print(head)
    print('|' + '---|' * (head.count('|') - 1))
    every: list[FloorResult] = []
    for move in big:
        rows = floors[move.name]
        every += [r for _, r in rows]
        cells = []
        for attr in ('reach_time_s', 'brake_entry_s', 'settle_s'):
            vals = np.array([getattr(r, attr) for _, r in rows])
            worst = int(np.argmax(vals))
            cells.append(f'{_fmt(float(vals[worst]))} / {_fmt(float(np.mean(vals)))} '
                         f'({rows[worst][0]})')
        line = f'| {move.name} | ' + ' | '.join(cells) + ' |'
        if ctrl:
            line += ' ' + ' | '.join(_fmt(ctrl[k][move.name]) for k in ctrl) + ' |'
        print(line, flush=True)
    cells = []
    for attr in ('reach_time_s', 'brake_entry_s', 'settle_s'):
        vals = np.array([getattr(r, attr) for r in every])
        cells.append(f'{_fmt(float(np.max(vals)))} / {_fmt(float(np.mean(vals)))}')
    line = '| all 100 mm steps | ' + ' | '.join(cells) + ' |'
    if ctrl:
        line += ' ' + ' | '.join(_fmt(max(ctrl[k].values())) for k in ctrl) + ' |'
    print(line)
    v_peak = max(r.peak_velocity_m_s for r in every)
    print(f'largest peak velocity of a reach run: {v_peak:.2f} m/s; '
          f'{time.monotonic() - t0:.0f} s')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
