"""Episodes saved by a warm start: tune on the model, then refine on a "rig" that differs.

Usage (from the repository root, after ``source scripts/env.sh``)::

    python bench/bench_warm_start.py                  # ca, seed 0
    python bench/bench_warm_start.py --method cmaes --seed 1

The "model" is the nominal plant, the "rig" a plant drawn inside Table 1's uncertainty
(``pneu_plant_sim.params.sample``, seeded), both scored with ``tune_offline``'s default cost
(0.1 m step, 1 s). First an offline tuning on the model (cold, from the shipped defaults,
population 20, 25 generations); then two runs on the rig with the same budget
(``--population`` x (``--iterations`` + 1) episodes): **cold** (from the shipped defaults as
``x0``, the whole box) and **warm** (``optimize(incumbent=...)``: from the model's optimum,
inside its trust region). Printed: the episodes each needs until its best is within 2 % of the
best cost either run found (the reference), the best after 20 and 40 episodes, the final best,
the widest step any evaluated candidate took from the incumbent (warm run), and how many
candidates fail the margin pre-check (``MarginLimits()`` defaults) in each run.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from ca_tuner.optim.methods import METHODS, optimize
from ca_tuner.scoring.cost import make_cost
from ca_tuner.scoring.margins import MarginLimits
from ca_tuner.scoring.profile import Profile
from ca_tuner.tuning.offline import offline_space
from ca_tuner.tuning.warm_start import MarginCheck
from it2flc_controller import ControllerConfig
from pneu_plant_sim.params import PlantParams, sample

DEFAULTS = np.array([5.0, 0.1, 12.0])


def recorded(cost):  # type: ignore[no-untyped-def]
    """``cost`` that also keeps every evaluated candidate and its cost, in order."""
    xs: list[np.ndarray] = []
    fs: list[float] = []

    def fun(x: np.ndarray) -> np.ndarray:
        f = cost(x)
        xs.extend(np.array(x))
        fs.extend(float(v) for v in f)
        return f
    return fun, xs, fs


def episodes_to(fs: list[float], target: float) -> float:
    """1-based count of evaluations until the best so far is <= target (inf if never)."""
    best = np.minimum.accumulate(fs)
    hit = np.nonzero(best <= target)[0]
    return float(hit[0] + 1) if hit.size else math.inf


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--method', choices=METHODS, default='ca')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--population', type=int, default=10)
    p.add_argument('--iterations', type=int, default=9)
    p.add_argument('--trust-region', type=float, default=0.3)
    a = p.parse_args()

    space = offline_space(['kp', 'kd', 'ka'])
    prof = Profile.step(0.1)
    model = make_cost(space, ControllerConfig(), plants=PlantParams.nominal(), profile=prof,
                      t_end_s=1.0)
    offline = optimize(model, space, method='ca', rng=a.seed, population=20, iterations=25,
                       x0=[DEFAULTS])
    rig_plant = sample(1, rng=100 + a.seed)[0]
    kw = {'population': a.population, 'iterations': a.iterations}
    runs = {}
    for label in ('cold', 'warm'):
        rig = make_cost(space, ControllerConfig(), plants=rig_plant, profile=prof, t_end_s=1.0)
        fun, xs, fs = recorded(rig)
        if label == 'cold':
            res = optimize(fun, space, method=a.method, rng=a.seed, x0=[DEFAULTS], **kw)
        else:
            res = optimize(fun, space, method=a.method, rng=a.seed, incumbent=offline.x,
                           trust_radius=a.trust_region, **kw)
        runs[label] = (res, np.array(xs), fs)
    ref = min(r.fun for r, _, _ in runs.values())
    check = MarginCheck(MarginLimits(), ControllerConfig().to_params())
    print(f'offline (model, nominal plant): ca 20 x 26, best {offline.fun:.5g} at '
          f'{ {k: round(v, 4) for k, v in offline.x_dict.items()} }')
    print(f'rig: Table 1 sample {100 + a.seed}; method {a.method}, seed {a.seed}, budget '
          f'{a.population} x {a.iterations + 1}; reference best {ref:.5g} m^2 s')
    print('run   episodes to 2 %   best@20     best@40     final       margin-refused  '
          'widest |x/x_inc - 1|')
    for label, (res, xs, fs) in runs.items():
        n = episodes_to(fs, 1.02 * ref)
        b20 = min(fs[:20])
        b40 = min(fs[:40])
        refused = sum(check.refusal(dict(zip(space.names, row, strict=True))) is not None
                      for row in xs)
        widest = float(np.max(np.abs(xs / offline.x - 1.0)))
        print(f'{label:5} {n:>15.0f}   {b20:.5g}  {b40:.5g}  {res.fun:.5g}  '
              f'{refused:>4} of {len(fs):<4}     {widest:.3g}')


if __name__ == '__main__':
    main()
