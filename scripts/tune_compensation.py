"""Random search of the gains and the friction and overlap compensation on the realistic preset.

How the shipped files ``src/it2flc_controller/config/realistic_32mm_<type>.yaml`` were found
(doc/controller.md, section 'Friction and overlap compensation'): candidates are drawn from
the boxes of :func:`sample`, those whose normal law misses the margin limits
(``ca_tuner.scoring.margins.MarginLimits()`` at the nominal plant and the 32 Table 1 corners)
are dropped, and each remaining one runs, in one batch per step, a +0.1 m and a -0.1 m step on
``src/pneu_plant_sim/config/realistic_32mm.yaml`` and on its 32 corners, and +-0.03 m and
+-0.01 m steps on the preset, all with the preset's sensor model (3 s). The score is the number
of those 70 runs that meet the targets (steady-state error <= 0.1 mm, hunting <= 0.02 mm pp,
overshoot <= 2 %); ties go to the faster worst settling. The best candidates are printed as
JSON, ready for a parameter file; the shipped values are rounded from them and checked again
(more noise seeds, corners, step sizes: ``scripts/compensation_table.py``).

    python scripts/tune_compensation.py --type it2 --rounds 10 --seed 2 [--batch 30]

(run in the built workspace: ``source scripts/env.sh`` first; about a minute per round of 30
candidates on one core).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from compensation_table import PRESET, figures, meets

from ca_tuner.scoring.margins import MarginLimits, margins_at_plants
from it2flc_controller import CONTROLLER_TYPES, ControllerConfig
from pneu_plant_sim.driver.preset import load_preset
from pneu_plant_sim.params import corners


def sample(kind: str, rng: np.random.Generator) -> dict[str, float]:
    """One candidate: gains of the normal law and the compensation fields (SI units)."""
    if kind == 'pid':
        d = {'kp': rng.uniform(10.0, 35.0), 'kd': rng.uniform(0.05, 0.6), 'ka': 1.0}
    else:
        d = {'kp': rng.uniform(3.5, 9.0), 'kd': rng.uniform(0.02, 0.15),
             'ka': rng.uniform(6.0, 12.0)}
    d['k_pf'] = 0.0 if rng.random() < 0.5 else rng.uniform(0.0, 0.008)
    d['u_overlap'] = rng.uniform(0.19, 0.22)  # around x_overlap / kv = 0.2 V
    d['u_overlap_band'] = 10.0 ** rng.uniform(-3.3, -2.0)
    d['e_rest'] = rng.uniform(3e-5, 8e-5)
    d['e_rest_hyst'] = rng.uniform(0.0, 1e-4 - d['e_rest'])  # e_rest + hyst <= 0.1 mm
    d['k_rest'] = 0.0 if rng.random() < 0.3 else 10.0 ** rng.uniform(-2.7, -1.3)
    d['e_fine'] = 10.0 ** rng.uniform(-3.3, -2.2)
    d['kd_fine'] = 0.0 if rng.random() < 0.2 else rng.uniform(1.0, 12.0)
    d['u_breakaway'] = 0.0 if rng.random() < 0.2 else rng.uniform(0.002, 0.015)
    return d


def main() -> int:
    """Run the search and print the best candidates."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--type', choices=CONTROLLER_TYPES, required=True)
    ap.add_argument('--rounds', type=int, default=10)
    ap.add_argument('--batch', type=int, default=30, help='candidates per round')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--top', type=int, default=5, help='candidates printed at the end')
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    sim = load_preset(PRESET)
    plants = [sim.params] + [q for _, q in corners(sim.params)]
    limits = MarginLimits()
    found: list[tuple[int, float, dict[str, float]]] = []
    for rd in range(args.rounds):
        cands: list[tuple[dict[str, float], ControllerConfig]] = []
        while len(cands) < args.batch:
            d = sample(args.type, rng)
            c = ControllerConfig(controller_type=args.type, **d)
            named = margins_at_plants(c)
            if limits.violation(named[0][1], [m for _, m in named]) == 0.0:
                cands.append((d, c))
        configs = [c for _, c in cands]
        score = np.zeros(len(configs), dtype=int)
        worst = np.zeros(len(configs))
        noise = args.seed * 1000 + rd
        for step in (0.1, -0.1):
            f = figures(configs, plants, step, sim.sensor, noise)
            score += meets(f).sum(axis=1)
            worst = np.maximum(worst, f[..., 3].max(axis=1))
        for step in (0.03, -0.03, 0.01, -0.01):
            score += meets(figures(configs, plants[:1], step, sim.sensor, noise))[:, 0]
        found += [(int(s), float(w), d) for s, w, (d, _) in zip(score, worst, cands,
                                                                 strict=True)]
        print(f'round {rd}: best {int(score.max())}/70', flush=True)
    found.sort(key=lambda x: (-x[0], x[1]))
    for s, w, d in found[:args.top]:
        print(f'{s}/70, worst settling {w:.3f} s:', json.dumps({k: float(f'{v:.4g}')
                                                                  for k, v in d.items()}))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
