"""Episodes saved by a warm start: tune on the model, then refine on a "rig" that differs.

Usage (from the repository root, after ``source scripts/env.sh``)::

    python bench/bench_warm_start.py                      # ca and cmaes, seeds 0-9
    python bench/bench_warm_start.py --quick              # seeds 0-2 (labelled QUICK)
    python bench/bench_warm_start.py --methods cmaes --seeds 3 --population 6

The README's rig workflow, seed by seed. The "model" is the nominal plant, the "rig" a plant
drawn inside Table 1's uncertainty (``pneu_plant_sim.params.sample(1, rng=100 + seed)``), both
scored with ``tune_offline``'s default cost (0.1 m step, 1 s run).

1. **Offline on the model**, as ``tune_offline --margins``: the CA (population 20, 25
   generations, from the shipped defaults) on the model's cost with the margin constraints
   (``make_cost(margin_limits=MarginLimits())``: a penalty for a candidate whose small-signal
   margins at the model's nominal plant or its 32 corners miss the limits).
2. **Cold on the rig**: the method from the shipped defaults over the whole box, every
   candidate an episode (a cold run's ``margin_check`` is off).
3. **Warm on the rig**, as ``tuner -p warm_start:=...``: from the offline optimum inside its
   trust region (``optimize(incumbent=..., trust_radius=...)``), every candidate pre-checked
   (:class:`~ca_tuner.tuning.warm_start.MarginCheck`, ``MarginLimits()``, on the model): a
   refused candidate costs :func:`~ca_tuner.tuning.online.refused_cost` and is **not** an
   episode (nothing reaches the axis), as in the tuner.

Both rig runs have the budget ``--population`` x (``--iterations`` + 1) candidates. The
reference of a seed is the best rig cost of a candidate that passes the margin check (a gain a
rig may keep), over both runs and a full-budget CA run on the rig's cost with the margin
constraints (population 20, 50 generations: 1020 evaluations, from the shipped defaults; its
best counts if it passes the check); a run's count is the episodes until its best such
candidate is within 2 % of it ('>N' if not within the budget). Printed per seed and
method: the counts, the episodes each run ran, the warm run's refusals and the widest step of
its candidates from the incumbent; then the median and worst over the seeds.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ca_tuner.optim.methods import METHODS, optimize
from ca_tuner.scoring.cost import BatchCost, CostWeights, make_cost
from ca_tuner.scoring.margins import MarginLimits
from ca_tuner.scoring.profile import Profile
from ca_tuner.tuning.offline import offline_space
from ca_tuner.tuning.online import refused_cost
from ca_tuner.tuning.warm_start import MarginCheck
from it2flc_controller import ControllerConfig
from pneu_plant_sim.params import PlantParams, sample

DEFAULTS = np.array([5.0, 0.1, 12.0])
WITHIN = 0.02
#: target of the warm start (median episodes to 2 %, the best method)
TARGET_WARM = 50


@dataclass
class RigRun:
    """The candidates of one rig run in order: values, cost, ran as an episode, passes the
    margin check."""

    xs: NDArray[np.float64]
    fs: NDArray[np.float64]
    ran: NDArray[np.bool_]
    ok: NDArray[np.bool_]

    def episodes_to(self, target: float) -> float:
        """Episodes until the best margin-passing candidate that ran is <= ``target``
        (inf if never)."""
        good = self.ran & self.ok & (self.fs <= target)
        if not good.any():
            return math.inf
        return float(np.cumsum(self.ran)[int(np.argmax(good))])

    def best_ok(self) -> float:
        sel = self.ran & self.ok
        return float(self.fs[sel].min()) if sel.any() else math.inf


class Rig:
    """The rig's cost as the tuner sees it: every candidate recorded; with ``precheck`` a
    refused candidate costs ``refused`` without an episode."""

    def __init__(self, cost: BatchCost, check: MarginCheck, names: list[str],
                 precheck: bool) -> None:
        self.cost, self.check, self.names, self.precheck = cost, check, names, precheck
        self.refused = refused_cost(CostWeights())
        self.rows: list[tuple[NDArray[np.float64], float, bool, bool]] = []

    def __call__(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        x = np.atleast_2d(np.asarray(x, dtype=float))
        ok = np.array([self.check.refusal(dict(zip(self.names, row, strict=True))) is None
                       for row in x])
        run = ok if self.precheck else np.ones(len(x), dtype=bool)
        f = np.full(len(x), self.refused)
        if run.any():
            f[run] = self.cost(x[run])
        self.rows.extend(zip(x.copy(), f.tolist(), run.tolist(), ok.tolist(), strict=True))
        return f

    def result(self) -> RigRun:
        xs, fs, ran, ok = zip(*self.rows, strict=True)
        return RigRun(np.array(xs), np.array(fs), np.array(ran), np.array(ok))


def one_seed(seed: int, methods: list[str], population: int, iterations: int,
             trust: float) -> dict[str, tuple[RigRun, RigRun, float, NDArray[np.float64]]]:
    """Offline on the model (once), then a cold and a warm rig run per method."""
    space = offline_space(['kp', 'kd', 'ka'])
    names = list(space.names)
    prof = Profile.step(0.1)
    base = ControllerConfig()
    model = make_cost(space, base, plants=PlantParams.nominal(), profile=prof, t_end_s=1.0,
                      margin_limits=MarginLimits())
    offline = optimize(model, space, method='ca', rng=seed, population=20, iterations=25,
                       x0=[DEFAULTS])
    rig_plant = sample(1, rng=100 + seed)[0]
    rig_cost = make_cost(space, base, plants=rig_plant, profile=prof, t_end_s=1.0)
    check = MarginCheck(MarginLimits(), base.to_params())
    rig_full = make_cost(space, base, plants=rig_plant, profile=prof, t_end_s=1.0,
                         margin_limits=MarginLimits())
    full = optimize(rig_full, space, method='ca', rng=seed, population=20, iterations=50,
                    x0=[DEFAULTS])
    full_ok = check.refusal(dict(zip(names, full.x, strict=True))) is None
    full_ref = float(rig_cost(full.x[None, :])[0]) if full_ok else math.inf
    out = {}
    for method in methods:
        runs = []
        for warm in (False, True):
            rig = Rig(rig_cost, check, names, precheck=warm)
            kw = {'population': population, 'iterations': iterations}
            if warm:
                optimize(rig, space, method=method, rng=seed, incumbent=offline.x,
                         trust_radius=trust, **kw)
            else:
                optimize(rig, space, method=method, rng=seed, x0=[DEFAULTS], **kw)
            runs.append(rig.result())
        ref = min(full_ref, *(r.best_ok() for r in runs))
        out[method] = (runs[0], runs[1], ref, offline.x)
    return out


def fmt(v: float, budget: int) -> str:
    return f'>{budget}' if not math.isfinite(v) else f'{v:.0f}'


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--methods', default='ca,cmaes',
                   help=f'comma separated, of {", ".join(METHODS)} (default %(default)s)')
    p.add_argument('--seeds', type=int, default=None, help='seeds 0..N-1 (default 10)')
    p.add_argument('--quick', action='store_true', help='3 seeds (labelled QUICK)')
    p.add_argument('--population', type=int, default=10)
    p.add_argument('--iterations', type=int, default=9)
    p.add_argument('--trust-region', type=float, default=0.3)
    a = p.parse_args()
    methods = [m.strip() for m in a.methods.split(',') if m.strip()]
    for m in methods:
        if m not in METHODS:
            p.error(f'unknown method {m!r} (one of {", ".join(METHODS)})')
    n = a.seeds if a.seeds is not None else (3 if a.quick else 10)
    budget = a.population * (a.iterations + 1)
    t0 = time.perf_counter()
    label = f'QUICK: {n} seeds' if n < 10 else f'{n} seeds'
    print(f'warm start against cold on a rig ({label}; budget {a.population} x '
          f'{a.iterations + 1} = {budget} candidates per run; trust region '
          f'{a.trust_region:g}; margin pre-check MarginLimits() on the warm run)')
    print(f'{"seed":>4} {"method":<6} {"cold":>6} {"warm":>6} {"cold ran":>8} '
          f'{"warm ran":>8} {"refused":>7} {"widest":>7}  reference')
    counts: dict[str, list[tuple[float, float, int]]] = {m: [] for m in methods}
    for seed in range(n):
        res = one_seed(seed, methods, a.population, a.iterations, a.trust_region)
        for method, (cold, warm, ref, inc) in res.items():
            thr = (1.0 + WITHIN) * ref
            nc, nw = cold.episodes_to(thr), warm.episodes_to(thr)
            refused = int((~warm.ran).sum())
            widest = float(np.max(np.abs(warm.xs / inc - 1.0)))
            counts[method].append((nc, nw, int(warm.ran.sum())))
            print(f'{seed:>4} {method:<6} {fmt(nc, budget):>6} {fmt(nw, budget):>6} '
                  f'{int(cold.ran.sum()):>8} {int(warm.ran.sum()):>8} {refused:>7} '
                  f'{widest:>7.3g}  {ref:.5g}', flush=True)
    print()
    print(f'{"method":<6} {"cold median":>11} {"cold worst":>10} {"warm median":>11} '
          f'{"warm worst":>10} {"warm reached":>12}')
    for method, rows in counts.items():
        c = np.array([r[0] for r in rows])
        w = np.array([r[1] for r in rows])
        print(f'{method:<6} {fmt(float(np.median(c)), budget):>11} {fmt(c.max(), budget):>10} '
              f'{fmt(float(np.median(w)), budget):>11} {fmt(w.max(), budget):>10} '
              f'{int(np.isfinite(w).sum()):>8}/{len(w)}')
    best = min(methods, key=lambda m: float(np.median([r[1] for r in counts[m]])))
    med = float(np.median([r[1] for r in counts[best]]))
    print(f'\ntarget: warm start median <= {TARGET_WARM} episodes: best {best} '
          f'{fmt(med, budget)} {"met" if med <= TARGET_WARM else "MISSED"}')
    print(f'wall time of this benchmark: {time.perf_counter() - t0:.0f} s')


if __name__ == '__main__':
    main()
