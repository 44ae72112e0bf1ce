"""Episodes to a good tuning over ROS: the online part of bench_episodes.py, with the measured
wall time of an episode and the spread of the online cost.

Usage (from the repository root, after ``source scripts/env.sh``)::

    python bench/bench_episodes_online.py           # 3 seeds online, budget 300 (about 1 h)
    python bench/bench_episodes_online.py --quick   # 1 seed, budget 60, short parts (QUICK)

The episode is the ``tuner``'s default (0.2 s hold at 0, a 0.1 m step, 1.0 s scored after it)
scored with ``cost:=penalized`` (``CostWeights()``, the offline benchmark's cost). Its core
counterpart is the offline closed loop with the same profile
(``make_cost(profile=Profile.step(0.1, 0.2), t_end_s=1.2)``: the same metrics window, run
length and weights; over ROS in lockstep the two agree to about 2e-4 for the default gains).
Four parts, in order:

1. **Episode wall time in real time**: ``sim_axis`` (plant_sim and controller as separate
   processes, ``--clock-mode realtime``, so the plant moves in wall time as a rig does) and the
   ``tuner`` (cold CA, seed 0, ``--wall-episodes`` episodes), once with the sim's reset
   service and once reset-free (``reset_service:=false``: the return to the start under the
   incumbent's gains and the rest there, as on a rig); the figure is ``summary.json``'s
   ``episode_wall_s`` (gains set, return, rest or reset, hold, step, bag read back and scored).
   The reset-free mean is the hardware time per episode below (``--episode-wall-s`` overrides
   it; ``--wall-episodes 0`` skips the part and takes ``bench_episodes.EPISODE_WALL_S``).
2. **Spread of the online cost**: the default gains, ``--spread-episodes`` episodes of the
   tuner's kind (``EpisodeRunner``: confirm the start, wait for rest, reset step) on
   ``sim_axis --composed --clock-mode lockstep`` with the ``noisy_episodes`` preset, beside
   the offline ``EpisodeNoise`` (its defaults: the preset's settings) on the same episode.
3. **Offline (core loop)**: ``bench_episodes.run_one`` on this episode's cost for the CA and
   CMA-ES, 10 seeds, noise-free and noisy (``EpisodeNoise(seed)``, load window = the run),
   budget 1020. The reference is the best noise-free cost the CA reaches with its full
   budget (20 x 50 iterations) over those seeds; a run counts once its best-so-far
   candidate's noise-free cost is within 2 % of it.
4. **Online (over ROS)**: the ``tuner`` (``method`` cmaes at population 10 and ca at 20,
   ``--methods`` as in bench_episodes.py: ``name:population``, ``seed``)
   against ``sim_axis --composed --clock-mode lockstep`` (``lockstep_max_rtf`` 2), noise-free
   and with the noisy preset (``noise_seed`` = the seed), budget ``--budget`` episodes
   (``iterations = budget / population - 1``). The bench reads ``episodes.jsonl`` as it grows; the
   best-so-far candidate (lowest observed cost) is re-scored on the core cost (noise-free) and
   the run is stopped (SIGINT, the tuner's clean stop) once it is within 2 % of the
   reference; '>N' if not within the budget. The reset puts every lockstep episode at the
   same start, so the wait for rest before it is cut to 0.3 s (``settle_timeout_s``; it only
   saves wall time, the bag does not depend on it). An invalid episode (the runner lost states
   of the sim on a loaded machine, a setpoint arrived late) is rerun up to 10 times, and a
   tuner that gives up all the same is started again on its output folder, which resumes it
   (both counted in the table's last column).

The table gives per method, mode and loop the median and worst number of episodes, the runs
that got there, the wall time per run and episodes per minute (online), and the hardware time
of the median and the worst at the measured wall time of a rig-like episode.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))
sys.path.insert(0, str(ROOT / 'bench'))

import bench_episodes as offline  # noqa: E402
from ros_harness import ProcessGroup, isolated_domain  # noqa: E402

from ca_tuner.scoring.cost import BatchCost, CostWeights, make_cost  # noqa: E402
from ca_tuner.scoring.noise import EpisodeNoise  # noqa: E402
from ca_tuner.scoring.profile import Profile  # noqa: E402
from ca_tuner.tuning.offline import offline_space  # noqa: E402
from it2flc_controller import ControllerConfig  # noqa: E402
from pneu_plant_sim.driver.preset import load_preset, preset_path  # noqa: E402

#: the tuner's default episode: hold [s], scored time after the step [s], step [m]
HOLD_S, EPISODE_S, STEP_M = 0.2, 1.0, offline.STEP_M
T_END_S = HOLD_S + EPISODE_S
METHODS = ('cmaes:10', 'ca')
MODES = ('noise-free', 'noisy')
PRESET = 'noisy_episodes'
#: lockstep pace of the online runs [x real time] (0, unpaced, lost states here: reruns)
LOCKSTEP_RTF = 2.0
#: the wait for rest before a lockstep reset [s]
SETTLE_S = 0.3
#: poll period of episodes.jsonl [s]
POLL_S = 0.5
#: reruns of an invalid episode before the tuner gives up (its default is 3), and how often
#: a tuner that gave up is resumed
MAX_RETRIES, RESUMES = 10, 3


def judge_cost() -> BatchCost:
    """The noise-free core cost of the online episode (module docstring)."""
    return make_cost(offline_space(['Kp', 'Kd', 'Ka']), ControllerConfig(),
                     profile=Profile.step(STEP_M, HOLD_S), t_end_s=T_END_S)


def _tuner(group: ProcessGroup, out: Path, label: str, *, method: str, seed: int,
           population: int, iterations: int, extra: tuple[str, ...] = ()
           ) -> subprocess.Popen[bytes]:
    return group.start('ca_tuner', 'tuner', [
        '--ros-args', '-p', f'output_dir:={out}', '-p', f'method:={method}',
        '-p', f'seed:={seed}', '-p', f'population:={population}',
        '-p', f'iterations:={iterations}', '-p', 'cost:=penalized',
        '-p', f'hold_s:={HOLD_S}', '-p', f'episode_s:={EPISODE_S}',
        '-p', 'axis_timeout_s:=60.0', *extra], label=label)


def _lockstep_axis(group: ProcessGroup, label: str, noisy_seed: int | None) -> None:
    args = ['--composed', '--clock-mode', 'lockstep',
            f'--plant-arg=-p lockstep_max_rtf:={LOCKSTEP_RTF}']
    if noisy_seed is not None:
        args += [f'--plant-arg=--params-file {preset_path(PRESET)}',
                 f'--plant-arg=-p noise_seed:={noisy_seed}']
    group.start('pneu_bringup', 'sim_axis', args, label=label)


# ------------------------------------------------------------------ 1. episode wall time
def measure_wall(tmp: Path, n_episodes: int, reset: bool) -> dict[str, float]:
    """``episode_wall_s`` of a cold CA run of ``n_episodes`` in real time (module docstring)."""
    group = ProcessGroup(tmp)
    tag = 'reset' if reset else 'reset-free'
    try:
        group.start('pneu_bringup', 'sim_axis', ['--clock-mode', 'realtime'] + (
            [] if reset else ['--plant-arg=-p reset_service:=false']), label=f'axis-{tag}')
        population = max(2, n_episodes // 2)
        proc = _tuner(group, tmp / f'wall-{tag}', f'tuner-wall-{tag}', method='ca', seed=0,
                      population=population, iterations=1)
        rc = proc.wait(60 + 30 * n_episodes)
        if rc != 0:
            raise RuntimeError(f'tuner ({tag}) exited {rc}:\n'
                               f'{group.log(f"tuner-wall-{tag}")[-3000:]}')
    finally:
        group.stop_all()
    summary = json.loads((tmp / f'wall-{tag}' / 'summary.json').read_text())
    walls = summary['episode_wall_s']
    return {'n': walls['n'], 'mean': walls['mean'], 'median': walls['median'],
            'max': walls['max'], 'per_min': summary['episodes_per_min']}


# ------------------------------------------------------------------ 2. spread of the cost
def measure_spread(tmp: Path, n_episodes: int) -> tuple[list[float], list[int | None]]:
    """Costs of ``n_episodes`` default-gain episodes on the noisy lockstep sim, and the index
    of the reset whose draw each one ran with (None: not found).

    The draw is identified by the load force of the episode's last state (its
    ``disturbance_force``: the load is on by then, its window being the episode), exactly one
    of the draws of the preset's :class:`EpisodeVariation` with noise_seed 0; counting the
    resets is not enough, because a reset request that is answered late is sent again and
    the plant then resets twice."""
    import rclpy

    from ca_tuner.bags.io import read_messages, read_trace
    from ca_tuner.ros.episode_node import EpisodeRunner
    from ca_tuner.tuning.online import trace_cost

    variation = load_preset(PRESET).episodes
    group = ProcessGroup(tmp)
    costs: list[float] = []
    forces: list[float] = []
    try:
        _lockstep_axis(group, 'axis-spread', 0)
        rclpy.init()
        runner = EpisodeRunner('', use_sim_time=True)
        try:
            runner.wait_for_axis(60.0)
            for i in range(n_episodes):
                for attempt in range(4):  # as the tuner: an invalid episode is run again
                    runner.confirm_setpoint(0.0)
                    runner.wait_for_rest(0.0, timeout_s=2.0)
                    res = runner.run_reset_step(0.0, STEP_M, HOLD_S, EPISODE_S,
                                                tmp / f'spread{i}_{attempt}')
                    if res.valid:
                        break
                if not (res.valid and res.completed):
                    raise RuntimeError(f'spread episode {i}: {res.message}')
                costs.append(trace_cost(read_trace(res.bag), CostWeights()).cost)
                last = read_messages(res.bag).topics['state'][-1][1]
                forces.append(float(last.disturbance_force))
        finally:
            runner.close()
            rclpy.try_shutdown()
    finally:
        group.stop_all()
    draws = {variation.draw(0, r, 0.0).load_force_n: r for r in range(4 * n_episodes + 20)}
    return costs, [draws.get(f) for f in forces]


def offline_spread(n: int, calls: list[int | None] | None = None) -> NDArray[np.float64]:
    """Costs of default-gain episodes of the offline EpisodeNoise (defaults, seed 0): ``n`` in
    one call, or one in each of the ``calls`` (call c draws the start and the load that the
    sim's reset c draws with noise_seed 0)."""
    base = ControllerConfig()
    cost = make_cost(offline_space(['Kp', 'Kd', 'Ka']), base,
                     profile=Profile.step(STEP_M, HOLD_S), t_end_s=T_END_S,
                     noise=EpisodeNoise(seed=0))
    x = np.array([[base.kp, base.kd, base.ka]])
    if calls is None:
        return cost(np.repeat(x, n, axis=0))
    out = []
    for c in calls:
        if c is None:
            out.append(math.nan)
            continue
        cost.noise_calls = c
        out.append(float(cost(x)[0]))
    return np.array(out)


def spread_line(name: str, costs: NDArray | list[float], clean: float) -> str:
    c = np.asarray(costs, dtype=float)
    q = np.quantile(c / clean - 1.0, [0.0, 0.1, 0.5, 0.9, 1.0])
    return (f'{name:<30} {c.size:>5} {np.std(c) / np.mean(c):>8.2%} '
            f'{np.mean(c) / clean - 1:>+8.2%} ' + ' '.join(f'{v:>+8.2%}' for v in q))


# ------------------------------------------------------------------ 4. online runs
@dataclass
class OnlineRun:
    method: str
    seed: int
    mode: str
    hit: int | None
    episodes: int
    wall_s: float
    reruns: int
    resumes: int


def online_run(tmp: Path, method: str, seed: int, mode: str, threshold: float,
               judge: BatchCost, budget: int) -> OnlineRun:
    """One tuner run over ROS, stopped at the hit (module docstring). A tuner that gives up
    on invalid episodes (exit 1: a loaded machine, the runner lost states) is started again
    on the same output folder, which resumes it (up to :data:`RESUMES` times)."""
    group = ProcessGroup(tmp)
    out = tmp / f'{method}-{mode}-{seed}'
    label = f'tuner-{method}-{mode}-{seed}'
    name, population = offline.parse_method(method)
    names = [n.lower() for n in judge.space.names]
    n, hit, best, judged, starts = 0, None, math.inf, math.inf, 0
    t0 = time.monotonic()
    log = out / 'episodes.jsonl'
    try:
        _lockstep_axis(group, f'axis-{method}-{mode}-{seed}',
                       seed if mode == 'noisy' else None)
        proc = None
        while hit is None:
            if proc is None:
                starts += 1
                proc = _tuner(group, out, f'{label}-{starts}', method=name, seed=seed,
                              population=population, iterations=budget // population - 1,
                              extra=('-p', f'settle_timeout_s:={SETTLE_S}',
                                     '-p', f'max_retries:={MAX_RETRIES}'))
            done = proc.poll() is not None
            lines = log.read_text().splitlines() if log.exists() else []
            for line in lines[n:]:
                if not line.endswith('}'):
                    break  # a line being written: read it next time
                ep = json.loads(line)
                n += 1
                if ep['cost'] < best:
                    best = float(ep['cost'])
                    x = np.array([[ep['x'][k] for k in names]])
                    judged = float(judge(x)[0])
                if judged <= threshold:
                    hit = n
                    break
            if done and hit is None:
                if proc.returncode == 0:
                    break
                text = group.log(f'{label}-{starts}')
                if proc.returncode != 1 or 'invalid episodes in a row' not in text \
                        or starts > RESUMES:
                    raise RuntimeError(f'{label} exited {proc.returncode}:\n{text[-3000:]}')
                proc = None  # resumed from its checkpoint
                continue
            time.sleep(POLL_S)
        wall = time.monotonic() - t0
        reruns = sum(group.log(f'{label}-{i}').count('running it again')
                     for i in range(1, starts + 1))
    finally:
        group.stop_all()
    return OnlineRun(method, seed, mode, hit, n, wall, reruns, starts - 1)


# ------------------------------------------------------------------ table
def _n(v: float, budget: int) -> str:
    return f'>{budget}' if not math.isfinite(v) else f'{v:.0f}'


def _hw(v: float, budget: int, wall_s: float) -> str:
    if not math.isfinite(v):
        return f'>{budget * wall_s / 60:.0f} min'
    return f'{v * wall_s / 60:.0f} min'


def _stats(hits: list[int | None]) -> tuple[float, float, int]:
    n = np.array([math.inf if h is None else h for h in hits], dtype=float)
    return float(np.median(n)), float(n.max()), int(np.isfinite(n).sum())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true',
                    help='1 seed online, budget 60, 3 offline seeds, short parts (labelled)')
    ap.add_argument('--seeds', type=int, default=None,
                    help='online seeds (default 3; 0: no online runs)')
    ap.add_argument('--offline-seeds', type=int, default=None,
                    help='offline seeds (default 10)')
    ap.add_argument('--budget', type=int, default=None,
                    help='episodes per online run, a multiple of 20 (default 300)')
    ap.add_argument('--spread-episodes', type=int, default=None,
                    help='episodes of the spread measurement (default 25; 0: skip)')
    ap.add_argument('--wall-episodes', type=int, default=None,
                    help='episodes per wall-time run (default 10; 0: skip)')
    ap.add_argument('--episode-wall-s', type=float, default=None,
                    help='hardware wall time of one episode [s] (default: the measured '
                         'reset-free mean)')
    ap.add_argument('--out', default=None,
                    help='keep every run\'s folder (logs, bags, episodes.jsonl) here '
                         '(default: a temporary folder, removed)')
    ap.add_argument('--methods', default=','.join(METHODS),
                    help='online and offline methods (default %(default)s)')
    args = ap.parse_args()
    q = args.quick
    seeds = list(range(args.seeds if args.seeds is not None else (1 if q else 3)))
    off_seeds = list(range(args.offline_seeds if args.offline_seeds is not None
                           else (3 if q else 10)))
    budget = args.budget if args.budget is not None else (60 if q else 300)
    methods = [m.strip() for m in args.methods.split(',') if m.strip()]
    for method in methods:
        _, pop = offline.parse_method(method)
        if seeds and (budget % pop or budget < 2 * pop):
            ap.error(f'--budget {budget} must be a multiple of {method}\'s population {pop}, '
                     f'at least {2 * pop}')
    n_spread = args.spread_episodes if args.spread_episodes is not None else (8 if q else 25)
    n_wall = args.wall_episodes if args.wall_episodes is not None else (4 if q else 10)
    t_start = time.perf_counter()
    label = 'QUICK: ' if q else ''
    judge = judge_cost()
    base = ControllerConfig()
    clean = float(judge(np.array([[base.kp, base.kd, base.ka]]))[0])
    print(f'{label}episode: hold {HOLD_S} s, step {STEP_M} m, {EPISODE_S} s scored after it '
          f'(the tuner\'s defaults), cost penalized (CostWeights()); core counterpart '
          f'Profile.step({STEP_M}, {HOLD_S}) over {T_END_S:g} s; default gains '
          f'{clean:.5g} m^2 s', flush=True)
    keep = contextlib.nullcontext(args.out) if args.out else tempfile.TemporaryDirectory()
    with keep as tmp_dir, isolated_domain():
        tmp = Path(tmp_dir)
        tmp.mkdir(parents=True, exist_ok=True)
        # 1. wall time in real time
        hw = args.episode_wall_s
        if n_wall > 0:
            print(f'\n1. episode wall time in real time (sim_axis processes, clock_mode '
                  f'realtime, cold CA seed 0, {n_wall} episodes, tuner defaults)', flush=True)
            print(f'{"axis":<36} {"n":>3} {"mean":>7} {"median":>7} {"max":>7} {"ep/min":>7}')
            walls = {}
            for reset in (True, False):
                w = measure_wall(tmp, n_wall, reset)
                walls[reset] = w
                name = 'reset service' if reset else 'reset-free (reset_service:=false)'
                print(f'{name:<36} {w["n"]:>3} {w["mean"]:>6.2f}s {w["median"]:>6.2f}s '
                      f'{w["max"]:>6.2f}s {w["per_min"]:>7.1f}', flush=True)
            if hw is None:
                hw = walls[False]['mean']
        if hw is None:
            hw = offline.EPISODE_WALL_S
        source = ('given' if args.episode_wall_s is not None else
                  'measured reset-free mean' if n_wall > 0 else 'bench_episodes.EPISODE_WALL_S')
        print(f'hardware time per episode: {hw:.2f} s ({source})', flush=True)

        # 2. spread
        if n_spread > 0:
            print(f'\n2. spread of the cost of the default gains (noise-free core cost '
                  f'{clean:.5g} m^2 s; quantiles relative to it)', flush=True)
            print(f'{"episodes":<30} {"n":>5} {"std/mean":>8} {"mean":>8} {"min":>8} '
                  f'{"10 %":>8} {"median":>8} {"90 %":>8} {"max":>8}')
            ros, resets = measure_spread(tmp, n_spread)
            print(spread_line(f'ROS lockstep, {PRESET}', ros, clean), flush=True)
            paired = offline_spread(0, resets)
            found = np.isfinite(paired)
            print(spread_line('offline, the same draws', paired[found], clean))
            print(spread_line('offline EpisodeNoise()', offline_spread(4000), clean))
            a, b = np.array(ros)[found], paired[found]
            corr = float(np.corrcoef(a, b)[0, 1]) if a.size > 2 else math.nan
            print(f'(ROS vs offline with the same draws, {a.size} of {len(ros)} draws '
                  f'identified: correlation {corr:.3f}, median |difference| '
                  f'{np.median(np.abs(a / b - 1)):.2%}; the offline setpoint is relative to the '
                  f'drawn start, the tuner\'s start_m = 0 is absolute, so online the hold '
                  f'first pulls the axis back to 0)')
            cfg = load_preset(PRESET)
            print(f'({PRESET}: load +-{cfg.episodes.load_force_n} N in [0, '
                  f'{cfg.episodes.load_window_s}) s, start +-{cfg.episodes.start_jitter_m} m, '
                  f'q_position {cfg.sensor.q_position} m, noise_pressure '
                  f'{cfg.sensor.noise_pressure} Pa)', flush=True)

        # 3. offline
        print(f'\n3./4. episodes until the best-so-far is within {offline.WITHIN:.0%} of the '
              f'reference (offline {len(off_seeds)} seeds, budget {offline.BUDGET}; online '
              f'{len(seeds)} seed(s), budget {budget}; population {offline.POPULATION} or the '
              f'one named: name:population)',
              flush=True)
        ca_full = [offline.run_one('ca', s, 'noise-free', -math.inf, T_END_S, False, HOLD_S)
                   for s in off_seeds]
        ref = min(r.true_best[-1] for r in ca_full)
        thr = (1.0 + offline.WITHIN) * ref
        print(f'reference: best CA cost over {len(off_seeds)} seeds at {offline.BUDGET} '
              f'evaluations {ref:.5g} m^2 s (threshold {thr:.5g}); hardware time at '
              f'{hw:.2f} s per episode', flush=True)
        print(f'{"method":<8} {"mode":<10} {"loop":<8} {"seeds":>5} {"median":>7} {"worst":>7} '
              f'{"reached":>7} {"wall/run":>9} {"ep/min":>7} {"median hw":>10} '
              f'{"worst hw":>10}', flush=True)
        for mode in MODES:
            for method in methods:
                if method == 'ca' and mode == 'noise-free':
                    hits = [next((i + 1 for i, c in enumerate(r.true_best) if c <= thr), None)
                            for r in ca_full]
                    wall = statistics.fmean(r.wall_s for r in ca_full)
                else:
                    runs = [offline.run_one(method, s, mode, thr, T_END_S, True, HOLD_S)
                            for s in off_seeds]
                    hits = [r.hit for r in runs]
                    wall = statistics.fmean(r.wall_s for r in runs)
                med, worst, ok = _stats(hits)
                b = offline.BUDGET
                print(f'{method:<8} {mode:<10} {"offline":<8} {len(hits):>5} {_n(med, b):>7} '
                      f'{_n(worst, b):>7} {ok:>3}/{len(hits):<3} {wall:>8.1f}s {"":>7} '
                      f'{_hw(med, b, hw):>10} {_hw(worst, b, hw):>10}', flush=True)
        # 4. online
        for mode in MODES if seeds else ():
            for method in methods:
                runs = []
                for seed in seeds:
                    r = online_run(tmp, method, seed, mode, thr, judge, budget)
                    runs.append(r)
                    got = f'within at {r.hit}' if r.hit else f'not within {budget}'
                    print(f'  ({method} {mode} seed {seed}: {got}, {r.episodes} episodes in '
                          f'{r.wall_s:.0f} s, {r.reruns} reruns, resumed {r.resumes})',
                          flush=True)
                med, worst, ok = _stats([r.hit for r in runs])
                wall = statistics.fmean(r.wall_s for r in runs)
                per_min = 60.0 * sum(r.episodes for r in runs) / sum(r.wall_s for r in runs)
                reruns = sum(r.reruns for r in runs)
                resumes = sum(r.resumes for r in runs)
                print(f'{method:<8} {mode:<10} {"online":<8} {len(runs):>5} '
                      f'{_n(med, budget):>7} {_n(worst, budget):>7} {ok:>3}/{len(runs):<3} '
                      f'{wall:>8.0f}s {per_min:>7.1f} {_hw(med, budget, hw):>10} '
                      f'{_hw(worst, budget, hw):>10}   hits {[r.hit for r in runs]}, '
                      f'reruns {reruns}, resumed {resumes}', flush=True)
    print(f'\nwall time of this benchmark: {time.perf_counter() - t_start:.0f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
