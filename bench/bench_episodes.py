"""Episodes to a good tuning: cost evaluations each method needs to get within 2 % of the CA.

Usage (from the repository root, after ``source scripts/env.sh``)::

    python bench/bench_episodes.py            # 10 seeds per method and mode
    python bench/bench_episodes.py --quick    # 3 seeds (labelled QUICK)
    python bench/bench_episodes.py --final    # + re-evaluation, the final gains (long)

Problem: ``tune_offline``'s default run (IT2, Kp/Kd/Ka in ``DEFAULT_BOUNDS``, the default gains
as the start ``x0``, 0.1 m step, 3 s run, default ``CostWeights``, nominal plant). Each method of
``ca_tuner.optim.methods`` is built by ``make_solver`` as ``tune_offline`` builds it (population
20, 50 iterations: a budget of 1020 evaluations = episodes; ``cmaes:10`` is CMA-ES at population
10 and 101 iterations, the same budget) and driven by ``run_solver``; a
recording wrapper of the cost counts the evaluations in order, and the ``run_solver`` callback
checks the count and stops a run once it has got there.

Reference: the best noise-free cost the CA reaches with its full paper budget (20 x 50
iterations = 1020 evaluations), the best over its seeds (one reference for every run). Per
run, the episodes until the best-so-far candidate's **noise-free** cost is within 2 % of it:

* ``noise-free``: the cost as observed (the same thing);
* ``noisy`` (``make_cost(..., noise=EpisodeNoise(seed=seed))``, the default rig-like noise):
  the best-so-far candidate is the one of lowest *observed* cost (what the method reports),
  and it counts once its noise-free cost is within 2 % (re-scored on the plant core, not an
  episode);
* ``noisy+re`` (with ``--final``): the same with ``IncumbentReevaluation(cost, repeats=1)``
  between method and cost: one re-evaluation of the lowest-mean candidate per batch, counted
  as an episode; the best-so-far candidate is its incumbent (lowest mean of at least 2
  observations).

A run that does not get there within 1020 episodes is '>1020'. Median and worst over the
seeds, and the hardware time of that many episodes at ``--episode-wall-s`` per episode (default
:data:`EPISODE_WALL_S`, measured by ``bench_episodes_online.py``, which also runs this
benchmark's online part: the tuner over ROS).
``--final`` adds the ``noisy+re`` mode and runs both noisy modes again over the full budget
without stopping, reporting the noise-free cost of the gains each run ends with (what a tuner
would deliver); it about triples the wall time, so ``make bench`` runs without it.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ca_tuner.optim.common import run_solver
from ca_tuner.optim.methods import METHODS, make_solver
from ca_tuner.optim.reevaluation import IncumbentReevaluation
from ca_tuner.records import TuneResult
from ca_tuner.scoring.cost import BatchCost, make_cost
from ca_tuner.scoring.noise import EpisodeNoise
from ca_tuner.scoring.profile import Profile
from ca_tuner.tuning.offline import offline_space
from it2flc_controller import ControllerConfig

POPULATION = 20
ITERATIONS = 50
BUDGET = POPULATION * (ITERATIONS + 1)
WITHIN = 0.02
#: the step [m]
STEP_M = 0.1
TARGET_MEDIAN = 150
TARGET_WORST = 300
MODES = ('noise-free', 'noisy')
#: the methods of a default run: every method at :data:`POPULATION`, and CMA-ES also at 10
#: (the same budget in more, smaller generations: fewer episodes to 2 % on this problem)
DEFAULT_METHODS = (*METHODS, 'cmaes:10')
MODE_RE = 'noisy+re'

#: Wall time of one episode on a rig-like axis [s], measured (``bench_episodes_online.py``, part
#: 1): the tuner's default episode (hold_s 0.2 + episode_s 1.0) against plant_sim and the
#: controller in real time without the reset service, as on a rig (gains set, the return to the
#: start under the incumbent's gains and the rest there, the step, the bag read back and
#: scored), the mean over the first 10 episodes of a cold CA run (``summary.json``'s
#: ``episode_wall_s``): 2.50 s and 2.32 s in two runs on the shared 2-core machine (2.71 s and
#: 2.61 s with the sim's reset service instead). ``--episode-wall-s`` overrides it.
EPISODE_WALL_S = 2.4


class EpisodeLog:
    """The cost seen by a method: records, per evaluation in order, the noise-free cost of the
    best-so-far candidate and the first evaluation (1-based) at which it is <= ``threshold``.

    Without ``reeval`` the best-so-far candidate is the one of lowest observed cost; with it,
    the incumbent of the :class:`IncumbentReevaluation` wrapped around ``cost``. ``judge`` is
    the noise-free cost (None: the observed cost is noise-free).
    """

    def __init__(self, cost: BatchCost, judge: BatchCost | None, threshold: float,
                 reeval: int = 0) -> None:
        self.cost = cost
        self.judge = judge
        self.threshold = threshold
        self.wrapper = IncumbentReevaluation(cost, repeats=reeval) if reeval else None
        self.n = 0
        self.best_obs = math.inf
        self.best_x: NDArray[np.float64] | None = None
        self.true_best: list[float] = []
        self.hit: int | None = None
        self.last_rows = 0
        self._judged: dict[int, float] = {}

    def __call__(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.wrapper is not None:
            return self._call_wrapped(x, self.wrapper)
        costs = np.asarray(self.cost(x), dtype=float)
        rows = []
        best = self.best_obs
        for i, c in enumerate(costs):
            if c < best:
                best = float(c)
                rows.append(i)
        true = {}
        if rows:
            judged = costs[rows] if self.judge is None else self.judge(x[rows])
            true = dict(zip(rows, judged.tolist()))
        current = self.true_best[-1] if self.true_best else math.inf
        for i, c in enumerate(costs):
            if i in true:
                self.best_obs, self.best_x, current = float(c), x[i].copy(), true[i]
            self._record(current)
        self.last_rows = len(costs)
        return costs

    def _call_wrapped(self, x: NDArray[np.float64], w: IncumbentReevaluation
                      ) -> NDArray[np.float64]:
        start = w.nfev
        costs = w(x)
        new = sorted({j for j in w.trace[start:] if j >= 0 and j not in self._judged})
        if new:
            assert self.judge is not None
            rows = np.array([w.candidates[j] for j in new])
            self._judged.update(zip(new, self.judge(rows).tolist()))
        for j in w.trace[start:]:
            self._record(self._judged[j] if j >= 0 else math.inf)
        self.last_rows = w.nfev - start
        return costs

    def _record(self, current: float) -> None:
        self.n += 1
        self.true_best.append(current)
        if self.hit is None and current <= self.threshold:
            self.hit = self.n

    def final_x(self, res: TuneResult) -> NDArray[np.float64]:
        """The gains the run ends with: the method's best, or the wrapper's incumbent."""
        return res.x if self.wrapper is None else self.wrapper.incumbent()[0]


@dataclass
class Run:
    method: str
    seed: int
    mode: str
    hit: int | None
    episodes: int
    true_best: list[float]
    final_true: float
    wall_s: float


def parse_method(spec: str) -> tuple[str, int]:
    """``'cmaes'`` -> ``('cmaes', POPULATION)``, ``'cmaes:10'`` -> ``('cmaes', 10)``."""
    name, _, pop = spec.partition(':')
    if name not in METHODS:
        raise SystemExit(f'bench_episodes: unknown method {name!r} in {spec!r} '
                         f'(one of {", ".join(METHODS)})')
    try:
        population = int(pop) if pop else POPULATION
    except ValueError:
        raise SystemExit(f'bench_episodes: population {pop!r} in {spec!r} is not an integer'
                         ) from None
    if not 2 <= population <= BUDGET // 2:
        raise SystemExit(f'bench_episodes: population {population} in {spec!r} is outside '
                         f'2..{BUDGET // 2}')
    return name, population


def run_one(method: str, seed: int, mode: str, threshold: float, t_end: float,
            stop_at_hit: bool, hold_s: float = 0.0) -> Run:
    """One run of ``method`` (seed ``seed``, ``mode``) on the 0.1 m step at ``hold_s`` [s] of
    a ``t_end`` [s] run, stopped at the hit if ``stop_at_hit`` (else the full budget).

    ``method`` is a name of :data:`METHODS`, optionally with a population (``'cmaes:10'``): the
    same budget of :data:`BUDGET` episodes, ``BUDGET // population - 1`` iterations.
    """
    name, population = parse_method(method)
    iterations = BUDGET // population - 1
    space = offline_space(['Kp', 'Kd', 'Ka'])
    base = ControllerConfig()
    x0 = space.clip(np.array([base.kp, base.kd, base.ka]))[None, :]
    profile = Profile.step(STEP_M, hold_s)
    judge = make_cost(space, base, profile=profile, t_end_s=t_end)
    noisy = mode != 'noise-free'
    cost = make_cost(space, base, profile=profile, t_end_s=t_end,
                     noise=EpisodeNoise(seed=seed) if noisy else None)
    log = EpisodeLog(cost, judge if noisy else None, threshold,
                     reeval=1 if mode == 'noisy+re' else 0)
    kw: dict[str, object] = {}
    if name == 'ca':
        kw = {'alpha': 0.3, 'beta': 0.5, 'acceptance': 0.35}
    solver = make_solver(name, space, rng=seed, x0=x0, population=population,
                         iterations=iterations, **kw)
    extra = 0 if log.wrapper is None else log.wrapper.repeats

    def callback(res: TuneResult) -> bool:
        episodes = res.nfev if log.wrapper is None else log.wrapper.nfev
        assert episodes == log.n, (episodes, log.n)
        over = log.n + log.last_rows + (extra if log.n == res.nfev else 0) > BUDGET
        return (stop_at_hit and log.hit is not None) or over

    t0 = time.perf_counter()
    res = run_solver(solver, space, log, callback)
    wall = time.perf_counter() - t0
    assert log.n <= BUDGET and (noisy or res.fun == log.best_obs)
    final = float(judge(log.final_x(res)[None, :])[0])
    return Run(method, seed, mode, log.hit, log.n, log.true_best, final, wall)


def fmt_n(v: float) -> str:
    return f'>{BUDGET}' if not math.isfinite(v) else f'{v:.0f}'


def fmt_h(v: float, wall: float) -> str:
    if not math.isfinite(v):
        return f'>{BUDGET * wall / 3600:.1f} h'
    return f'{v * wall / 60:.0f} min'


def summarize(runs: list[Run]) -> tuple[float, float, int]:
    n = np.array([math.inf if r.hit is None else r.hit for r in runs], dtype=float)
    return float(np.median(n)), float(n.max()), int(np.isfinite(n).sum())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='3 seeds instead of 10 (labelled)')
    ap.add_argument('--seeds', type=int, default=None, help='seeds per method (default 10)')
    ap.add_argument('--episode-wall-s', type=float, default=EPISODE_WALL_S,
                    help='hardware wall time of one episode [s] (default %(default)s)')
    ap.add_argument('--t-end', type=float, default=3.0, help='run length [s] (default 3)')
    ap.add_argument('--methods', default=','.join(DEFAULT_METHODS),
                    help='methods, comma separated, each optionally with its population '
                         f'(name:population; default {POPULATION}) (default %(default)s)')
    ap.add_argument('--final', action='store_true',
                    help='add the noisy+re mode and full-budget noisy runs (their final gains)')
    args = ap.parse_args()
    n_seeds = args.seeds if args.seeds is not None else (3 if args.quick else 10)
    seeds = list(range(n_seeds))
    methods = [m.strip() for m in args.methods.split(',') if m.strip()]
    for m in methods:
        parse_method(m)
    hw = args.episode_wall_s
    t_start = time.perf_counter()

    # the reference: the CA's full budget, noise-free, best over its seeds
    ca_runs = [run_one('ca', s, 'noise-free', -math.inf, args.t_end, False) for s in seeds]
    ref = min(r.true_best[-1] for r in ca_runs)
    thr = (1.0 + WITHIN) * ref
    label = f'QUICK: {n_seeds} seeds' if n_seeds < 10 else f'{n_seeds} seeds'
    print(f'episodes until the best-so-far is within {WITHIN:.0%} of the CA reference ({label}; '
          f'budget {BUDGET} episodes per run, population {POPULATION} or the one named: '
          f'name:population)')
    print(f'problem: IT2 Kp/Kd/Ka, nominal plant, 0.1 m step, {args.t_end:g} s run, start at '
          f'the default gains')
    print(f'reference: best CA cost over its {n_seeds} seeds at {BUDGET} evaluations '
          f'{ref:.5g} m^2 s (threshold {thr:.5g})')
    print('noisy: EpisodeNoise() defaults, the best-so-far judged by its noise-free cost'
          + ('; noisy+re: with IncumbentReevaluation(repeats=1), re-evaluations counted'
             if args.final else ''))
    print(f'hardware time at {hw:g} s per episode' + (
        ' (measured: the tuner\'s default episode, hold 0.2 s + 1.0 s, against the sim in real '
        'time without its reset: return and rest at the start, step, bag scored; '
        'bench_episodes_online.py)' if hw == EPISODE_WALL_S else ' (given)'))
    print()
    print(f'{"method":<9} {"mode":<10} {"median":>7} {"worst":>7} {"reached":>8} '
          f'{"median hw":>10} {"worst hw":>10} {"wall/run":>9}', flush=True)
    rows = []
    modes = (*MODES, MODE_RE) if args.final else MODES
    for mode in modes:
        for method in methods:
            if method == 'ca' and mode == 'noise-free':
                runs = []
                for r in ca_runs:
                    hit = next((i + 1 for i, c in enumerate(r.true_best) if c <= thr), None)
                    runs.append(Run('ca', r.seed, mode, hit, r.episodes, r.true_best,
                                    r.final_true, r.wall_s))
            else:
                runs = [run_one(method, s, mode, thr, args.t_end, True) for s in seeds]
            med, worst, ok = summarize(runs)
            wall = float(np.mean([r.wall_s for r in runs]))
            rows.append((method, mode, med, worst))
            print(f'{method:<9} {mode:<10} {fmt_n(med):>7} {fmt_n(worst):>7} '
                  f'{ok:>4}/{len(runs):<3} {fmt_h(med, hw):>10} {fmt_h(worst, hw):>10} '
                  f'{wall:8.1f}s', flush=True)
    print()
    for mode in modes:
        best = min((r for r in rows if r[1] == mode), key=lambda r: (r[2], r[3]))
        verdict = ['met' if best[2] <= TARGET_MEDIAN else 'MISSED',
                   'met' if best[3] <= TARGET_WORST else 'MISSED']
        print(f'targets, {mode}: best strategy {best[0]}: median {fmt_n(best[2])} <= '
              f'{TARGET_MEDIAN} {verdict[0]}, worst {fmt_n(best[3])} <= {TARGET_WORST} '
              f'{verdict[1]}')
    if args.final:
        print()
        print(f'final gains of full-budget noisy runs ({BUDGET} episodes, no stop): noise-free '
              f'cost / reference, median and worst over the seeds, runs within {WITHIN:.0%}')
        print(f'{"method":<9} {"mode":<10} {"median":>8} {"worst":>8} {"within":>7}',
              flush=True)
        for mode in ('noisy', MODE_RE):
            for method in methods:
                runs = [run_one(method, s, mode, thr, args.t_end, False) for s in seeds]
                ratio = np.array([r.final_true / ref for r in runs])
                print(f'{method:<9} {mode:<10} {np.median(ratio):8.4f} {ratio.max():8.4f} '
                      f'{int(np.sum(ratio <= 1.0 + WITHIN)):>3}/{len(runs):<3}', flush=True)
    print(f'\nwall time of this benchmark: {time.perf_counter() - t_start:.0f} s')
    sys.stdout.flush()


if __name__ == '__main__':
    main()
