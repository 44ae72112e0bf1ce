"""Wall time of the batched evaluations, in this process and on Dask distributed.

Usage (from the repository root, after ``source scripts/env.sh``)::

    python bench/bench_distributed.py            # the full problems, median of 3
    python bench/bench_distributed.py --quick    # small problems, one evaluation each (CI smoke)

Two measurements, each beside its baseline measured in the same run:

* **move benchmark**: one candidate (the default IT2 gains) over every move of
  :func:`ca_tuner.scoring.moves.standard_moves` on every plant of
  :func:`~ca_tuner.scoring.moves.move_plants` of the ``realistic_32mm`` preset, with its sensor
  model: ``run_moves`` (one batched closed loop per move over the plants, compiled engine)
  beside the scalar loop (``simulate_scalar``, one ``Controller`` + ``PlantStepper``
  trajectory at a time, what the nodes compute in lockstep). The scalar loop is timed on an
  evenly spread subset of the trajectories and extrapolated to all of them (labelled), its
  closed loop only (the metrics, a few percent, are left out, to its favour). The batched run
  is also timed on the 2-worker Dask cluster (one move per task, ``DaskCluster.map``).
* **population evaluation**: a CA-sized population (20 candidates) on the 32 Table 1 corners,
  ``mode='worst'``, the 3 s step of ``tune_offline`` (640 closed loops in one batch):
  ``BatchCost`` in this process beside a Dask ``LocalCluster`` of 1 and of 2 worker processes
  (``DaskEvaluator``: one chunk of rows per worker), median of 3 evaluations after one untimed
  call; starting the cluster and loading the numba kernels on its workers (the warm-up: they
  come from the cache that ``scripts/setup.sh`` filled) are timed apart. Every distributed
  result is checked equal to the in-process one, bit for bit.

Figures only, no timed asserts: the machine may be shared (the load average is printed).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ca_tuner.scoring.closed_loop import simulate_scalar
from ca_tuner.scoring.cost import make_cost
from ca_tuner.scoring.distributed import DaskCluster, DaskEvaluator, local_cores
from ca_tuner.scoring.moves import Move, move_plants, run_moves, standard_moves
from ca_tuner.tuning.offline import offline_space
from it2flc_controller import ControllerConfig
from pneu_plant_sim.driver.preset import load_preset
from pneu_plant_sim.params import corners


def _median_wall(fn: Callable[[], Any], reps: int) -> tuple[float, Any]:
    """Median wall time [s] of ``reps`` calls of ``fn`` and the last result."""
    walls, out = [], None
    for _ in range(reps):
        t0 = time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls), out


def bench_moves(cluster: DaskCluster, quick: bool) -> None:
    """The move benchmark: batched, scalar (extrapolated) and on the cluster."""
    preset = load_preset('realistic_32mm')
    plants = move_plants(preset.params)
    moves: list[Move] = standard_moves(preset.params)
    if quick:
        moves = [m for m in moves if m.kind != 'step' or '100 mm' in m.name]
    config = ControllerConfig()
    n_traj = len(moves) * len(plants)
    print(f'\n### move benchmark: default it2, {len(moves)} moves x {len(plants)} plants '
          f'(realistic_32mm) = {n_traj} trajectories of {moves[0].t_end_s:g} s')
    run_moves(config, plants, moves[:1], sensor=preset.sensor)  # load the kernels
    batched, here = _median_wall(
        lambda: run_moves(config, plants, moves, sensor=preset.sensor, seed=0), 1)
    n_sub = 4 if quick else 12
    pairs = [(m, p) for m in moves for _, p in plants]
    subset = pairs[::max(1, len(pairs) // n_sub)][:n_sub]
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for move, plant in subset:
        simulate_scalar(config, plant, move.profile(), move.t_end_s,
                        disturbance=move.disturbance(), initial_position=move.start_m,
                        sensor=preset.sensor, rng=rng)
    scalar = (time.perf_counter() - t0) / len(subset) * n_traj
    t0 = time.perf_counter()
    there = run_moves(config, plants, moves, sensor=preset.sensor, seed=0, mapper=cluster.map)
    dask_wall = time.perf_counter() - t0
    equal = len(here) == len(there) and all(
        _same_move(a, b) for a, b in zip(here, there, strict=True))
    print(f'{"engine":<44}{"wall s":>9}{"traj/s":>9}{"vs batched":>12}')
    print(f'{"batched (run_moves, compiled engine)":<44}{batched:>9.2f}{n_traj / batched:>9.1f}'
          f'{1.0:>11.2f}x')
    print(f'{"scalar loop (simulate_scalar), extrapolated":<44}{scalar:>9.2f}'
          f'{n_traj / scalar:>9.1f}{batched / scalar:>11.3f}x')
    print(f'{"batched on Dask LocalCluster, 2 workers":<44}{dask_wall:>9.2f}'
          f'{n_traj / dask_wall:>9.1f}{batched / dask_wall:>11.2f}x')
    print(f'scalar loop timed on {len(subset)} of the {n_traj} trajectories (spread over moves '
          f'and plants), closed loop only, scaled to all {n_traj}: batched is '
          f'{scalar / batched:.0f}x faster; on Dask one move per task, metrics equal to the '
          f'batched run bit for bit: {"yes" if equal else "NO"}')


def _same_move(a: Any, b: Any) -> bool:
    """Equal move metrics, NaN equal to NaN."""
    va, vb = vars(a), vars(b)
    return va.keys() == vb.keys() and all(
        va[k] == vb[k] or (isinstance(va[k], float) and np.isnan(va[k]) and np.isnan(vb[k]))
        for k in va)


def bench_population(quick: bool) -> DaskCluster:
    """The population evaluation in this process and on 1 and 2 workers; returns the 2-worker
    cluster (for the move benchmark)."""
    n_corners, t_end, reps = (8, 1.0, 1) if quick else (32, 3.0, 3)
    space = offline_space(['Kp', 'Kd', 'Ka'])
    plants = [p for _, p in corners()[:n_corners]]
    rng = np.random.default_rng(0)
    x = np.column_stack([rng.uniform(3, 8, 20), rng.uniform(0.05, 0.2, 20),
                         rng.uniform(8, 16, 20)])
    members = len(x) * len(plants)
    print(f'\n### population evaluation: 20 candidates x {len(plants)} corners (mode worst, '
          f'{t_end:g} s step, {members} closed loops), median of {reps} after one untimed call')
    local = make_cost(space, plants=plants, mode='worst', t_end_s=t_end)
    local(x)  # load the kernels
    base, want = _median_wall(lambda: local.evaluate(x), reps)
    rows = [('in-process (BatchCost, compiled engine)', base, None, None, None, True)]
    keep: DaskCluster | None = None
    for n in (1, 2):
        t0 = time.perf_counter()
        cluster = DaskCluster(n_workers=n, timeout_s=120.0)
        start = time.perf_counter() - t0
        cost = make_cost(space, plants=plants, mode='worst', t_end_s=t_end)
        ev = DaskEvaluator(cost, cluster)
        warm = max(ev.warm_up_s.values())
        t0 = time.perf_counter()
        ev.evaluate(x)
        first = time.perf_counter() - t0
        wall, got = _median_wall(lambda ev=ev: ev.evaluate(x), reps)
        equal = bool(np.array_equal(got.cost, want.cost)
                     and np.array_equal(got.member_cost, want.member_cost))
        rows.append((f'Dask LocalCluster, {n} worker{"s" if n > 1 else ""}', wall, first, start,
                     warm, equal))
        ev.close()
        if n == 2:
            keep = cluster
        else:
            cluster.close()
    head = (f'{"engine":<42}{"wall s":>8}{"vs in-process":>15}{"first call s":>14}'
            f'{"start s":>9}{"warm-up s":>11}{"equal":>7}')
    print(head)
    for name, wall, first, start, warm, equal in rows:
        cells = ''.join('' if v is None else f'{v:>{w}.2f}'
                        for v, w in ((first, 14), (start, 9), (warm, 11)))
        if first is None:
            cells = ' ' * 34
        print(f'{name:<42}{wall:>8.2f}{base / wall:>14.2f}x{cells}'
              f'{"yes" if equal else "NO":>7}')
    print('vs in-process: speed-up (in-process wall / wall); start: LocalCluster with its worker '
          'processes; warm-up: the slowest worker loading the compiled kernels; equal: costs '
          'and member costs bit for bit')
    assert keep is not None
    return keep


def main() -> int:
    """Print the tables; exit 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true',
                    help='small problems, one evaluation each (a smoke run)')
    args = ap.parse_args()
    load = ', '.join(f'{v:.2f}' for v in os.getloadavg())
    print(f'distributed benchmark{" (--quick)" if args.quick else ""}: {local_cores()} local '
          f'cores, load average {load} at the start')
    cluster = bench_population(args.quick)
    try:
        bench_moves(cluster, args.quick)
    finally:
        cluster.close()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
