"""Measured table of the friction and overlap compensation on the realistic plant preset.

For each controller type (IT2, T1, PID), with and without compensation (the plain default
``ControllerConfig(controller_type=<type>)``, the gains of the shipped file
``src/it2flc_controller/config/realistic_32mm_<type>.yaml`` with every compensation field 0,
and that file), a +0.1 m and a -0.1 m step on
``src/pneu_plant_sim/config/realistic_32mm.yaml`` with its sensor model (batch loop, 1 ms,
3 s, noise seed ``--seed``). Printed per step: steady-state error (largest ``|r - x|`` of the
true position over the last second), hunting (its peak-to-peak there), overshoot and the 2 %
settling time (last exit from the band of 2 mm); with ``--corners`` also how many of the 64
corner runs (32 Table 1 corners of the preset x 2 directions) meet all three targets.
``--paper-plant`` runs the same on ``PlantParams.nominal()`` without sensor model instead (the
paper's plant: no friction, no overlap), where the overlap inverse is a relay. ``--ablation``
prints instead what each part of the compensation contributes on the move benchmark
(``ca_tuner.scoring.moves``, as ``bench/bench_moves.py``: 30 moves on the preset's 19 plants,
noise seed ``--seed``): the worst of the four ``MoveTargets()`` metrics for each shipped file
and for the file with one part removed (:data:`ABLATIONS`).

    python scripts/compensation_table.py [--seed 0] [--corners] [--paper-plant] [--ablation]

(run in the built workspace: ``source scripts/env.sh`` first). doc/controller.md, section
'Friction and overlap compensation', shows its output.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ca_tuner.scoring.closed_loop import simulate_closed_loop
from ca_tuner.scoring.moves import MoveTargets, move_plants, run_moves, standard_moves
from ca_tuner.scoring.profile import Profile
from ca_tuner.tuning.offline import load_params_yaml
from it2flc_controller import COMPENSATION_FIELDS, CONTROLLER_TYPES, ControllerConfig
from pneu_plant_sim.driver.preset import load_preset
from pneu_plant_sim.params import PlantParams, corners

ROOT = Path(__file__).resolve().parents[1]
PRESET = ROOT / 'src' / 'pneu_plant_sim' / 'config' / 'realistic_32mm.yaml'
CONFIG_DIR = ROOT / 'src' / 'it2flc_controller' / 'config'
T_END_S = 3.0
#: Targets: steady-state error [m], hunting peak-to-peak [m], overshoot [%].
TARGETS = (1.0e-4, 2.0e-5, 2.0)
#: --ablation: label -> the fields set to remove one part of the compensation
ABLATIONS = {
    'the file': {},
    '`hold_share = 0` (venting hold law)': {'hold_share': 0.0},
    '`k_rest = 0` (0 V hold)': {'k_rest': 0.0},
    '`e_rest = 0` (no rest zone)': {'e_rest': 0.0, 'e_rest_hyst': 0.0, 'u_breakaway': 0.0},
    '`kd_fine = 0`': {'kd_fine': 0.0},
    '`u_breakaway = 0`': {'u_breakaway': 0.0},
    '`k_pf = 0`': {'k_pf': 0.0},
    '`k_brake = 0` (no braking curve)': {'k_brake': 0.0},
    '`stall_rate = 0` (no stall ramp)': {'stall_rate': 0.0},
    '`u_fine_max = 0` (fine-zone damping unbounded)': {'u_fine_max': 0.0},
}


def figures(configs: list[ControllerConfig], plants: list, step_m: float, sensor: object,
            seed: int) -> np.ndarray:
    """(C, P, 4): steady-state error [m], hunting [m], overshoot [%], 2 % settling [s] of
    every config on every plant."""
    c, p = len(configs), len(plants)
    res = simulate_closed_loop([k for k in configs for _ in plants],
                               [q for _ in configs for q in plants], Profile.step(step_m),
                               T_END_S, sensor=sensor, rng=seed, record='minimal')
    t, x, r = res.t_s, res.position_m, res.setpoint_m
    tail = t > T_END_S - 1.0
    ss = np.max(np.abs(r[tail] - x[tail]), axis=0)
    pp = np.ptp(x[tail], axis=0)
    over = 100.0 * np.maximum(0.0, np.max((x - x[0]) / step_m, axis=0) - 1.0)
    outside = np.abs(r[-1] - x) > 0.02 * abs(step_m)
    last = len(t) - 1 - np.argmax(outside[::-1], axis=0)
    settle = np.where(outside[-1], np.inf, t[np.minimum(last + 1, len(t) - 1)])
    settle = np.where(outside.any(axis=0), settle, 0.0)
    return np.stack([ss, pp, over, settle], axis=-1).reshape(c, p, 4)


def meets(f: np.ndarray) -> np.ndarray:
    """Whether figures (..., 4) meet the three targets."""
    return (f[..., 0] <= TARGETS[0]) & (f[..., 1] <= TARGETS[1]) & (f[..., 2] <= TARGETS[2])


def ablation(seed: int) -> None:
    """Print the --ablation table (module docstring)."""
    sim = load_preset(PRESET)
    plants = move_plants(sim.params)
    moves = standard_moves(sim.params)
    targets = MoveTargets()
    print(f'move benchmark, realistic_32mm preset, 19 plants, 30 moves, noise seed {seed}; '
          'worst over moves and plants')
    print('| type | variant | hunting pp [mm] | ss error [mm] | overshoot [%] | '
          '100 mm settling [s] | targets met |')
    print('|---|---|---|---|---|---|---|')
    for kind in CONTROLLER_TYPES:
        path = CONFIG_DIR / f'realistic_32mm_{kind}.yaml'
        tuned = ControllerConfig.from_params(load_params_yaml(path))
        for label, changes in ABLATIONS.items():
            checks = targets.check(run_moves(tuned.replace(**changes), plants, moves,
                                             sensor=sim.sensor, seed=seed))
            h, ss, over, settle = (c.worst for c in checks)
            print(f'| {kind} | {label} | {h * 1e3:.3f} | {ss * 1e3:.3f} | {over:.2f} | '
                  f'{settle:.3f} | {sum(c.met for c in checks)}/4 |', flush=True)


def main() -> int:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seed', type=int, default=0, help='noise seed (default 0)')
    ap.add_argument('--corners', action='store_true',
                    help='also count the corner runs that meet the targets')
    ap.add_argument('--paper-plant', action='store_true',
                    help="the paper's plant (no friction, no overlap, no sensor model)")
    ap.add_argument('--ablation', action='store_true',
                    help='what each part contributes on the move benchmark (only this)')
    args = ap.parse_args()
    if args.ablation:
        ablation(args.seed)
        return 0
    sim = load_preset(PRESET)
    plant, sensor = sim.params, sim.sensor
    if args.paper_plant:
        plant, sensor = PlantParams.nominal(), None
    rows = []
    for kind in CONTROLLER_TYPES:
        path = CONFIG_DIR / f'realistic_32mm_{kind}.yaml'
        tuned = ControllerConfig.from_params(load_params_yaml(path))
        rows.append((kind, 'off (default gains)', ControllerConfig(controller_type=kind)))
        rows.append((kind, 'off (file gains)',
                     tuned.replace(**dict.fromkeys(COMPENSATION_FIELDS, 0.0))))
        rows.append((kind, f'on ({path.name})', tuned))
    configs = [c for _, _, c in rows]
    steps = (0.1, -0.1)
    nominal = {s: figures(configs, [plant], s, sensor, args.seed)[:, 0] for s in steps}
    plants = [q for _, q in corners(plant)]
    counts = None
    if args.corners:
        counts = sum(meets(figures(configs, plants, s, sensor, args.seed)).sum(axis=1)
                     for s in steps)
    where = ("the paper's plant PlantParams.nominal(), no sensor model" if args.paper_plant
             else f'realistic_32mm preset, sensor noise seed {args.seed}')
    print(f'{where}, 3 s, true position; targets: ss error <= 0.1 mm, hunting <= 0.02 mm pp, '
          'overshoot <= 2 %, 2 % settling <= 0.25 s')
    head = '| type | compensation | step | ss error [mm] | hunting pp [mm] | overshoot [%] | ' \
           '2 % settling [s] |'
    if counts is not None:
        head += ' corners meeting the targets |'
    print(head)
    print('|' + '---|' * (head.count('|') - 1))
    for i, (kind, label, _) in enumerate(rows):
        for s in steps:
            ss, pp, over, settle = nominal[s][i]
            line = (f'| {kind} | {label} | {s * 1e3:+.0f} mm | {ss * 1e3:.4f} | {pp * 1e3:.4f} '
                    f'| {over:.2f} | {settle:.3f} |')
            if counts is not None:
                line += f' {int(counts[i])}/64 |' if s > 0 else ' |'
            print(line)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
