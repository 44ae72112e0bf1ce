"""Wall time of offline tuning: the paper-sized run (nominal) and the robust run (32 corners).

Usage (from the repository root, after ``source scripts/env.sh``)::

    python bench/bench_tuning.py            # full runs: 20 x 51 evaluations each
    python bench/bench_tuning.py --quick    # a few generations, extrapolated (labelled)

Each run is the cultural algorithm (Table 3 defaults) on the batched cost of
``ca_tuner.cost.make_cost`` (3 s step of 0.1 m, 1 ms period), whose closed loop steps the
controller package's ``BatchController`` with its compiled engine (``engine='fast'``). Beside
it, measured in the same process: one generation evaluated by a plain per-member Python loop of
``Controller`` + ``PlantStepper`` (``ca_tuner.closed_loop.simulate_scalar``), and by the
batched loop with ``BatchController``'s numpy engine (``engine='reference'``), with the
ratios.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ca_tuner.optim.ca import CulturalAlgorithm
from ca_tuner.scoring.closed_loop import simulate_closed_loop, simulate_scalar
from ca_tuner.scoring.cost import make_cost
from ca_tuner.scoring.metrics import step_metrics
from ca_tuner.scoring.profile import Profile
from ca_tuner.tuning.offline import offline_space
from it2flc_controller import ControllerConfig


def run_ca(mode: str, iterations: int, t_end: float) -> tuple[float, float, int]:
    """Wall time [s] of a CA run with ``iterations`` generations, best cost, evaluations."""
    space = offline_space(['Kp', 'Kd', 'Ka'])
    cost = make_cost(space, mode=mode, t_end_s=t_end)  # type: ignore[arg-type]
    solver = CulturalAlgorithm(space, iterations=iterations, rng=0,
                               x0=np.array([[5.0, 0.1, 12.0]]))
    cost(solver.space.clip(np.array([[5.0, 0.1, 12.0]])))  # warm up (numba caches)
    t0 = time.perf_counter()
    while not solver.done:
        x = solver.ask()
        solver.tell(x, cost(x))
    wall = time.perf_counter() - t0
    res = solver.result()
    return wall, res.fun, res.nfev


def one_generation_baselines(plants: list, n_scalar: int, t_end: float
                             ) -> tuple[float, float]:
    """Seconds per generation (20 candidates x len(plants)) of the scalar and reference loops.

    The scalar loop is timed over ``n_scalar`` member runs and scaled to the generation.
    """
    rng = np.random.default_rng(0)
    cfgs = [ControllerConfig(kp=float(a), kd=float(b), ka=float(c))
            for a, b, c in zip(rng.uniform(3, 8, 20), rng.uniform(0.05, 0.2, 20),
                               rng.uniform(8, 16, 20), strict=True)]
    prof = Profile.step(0.1)
    members = [(c, p) for c in cfgs for p in plants]
    t0 = time.perf_counter()
    for c, p in members[:n_scalar]:
        tr = simulate_scalar(c, p, prof, t_end)
        step_metrics(tr.t_s, tr.setpoint_m, tr.position_m, tr.command_v, saturated=tr.saturated)
    scalar = (time.perf_counter() - t0) * len(members) / n_scalar
    t0 = time.perf_counter()
    res = simulate_closed_loop([c for c, _ in members], [p for _, p in members], prof, t_end,
                               engine='reference', record='minimal')
    for b in range(res.n_members):
        step_metrics(res.t_s, res.setpoint_m[:, b], res.position_m[:, b], res.command_v[:, b],
                     saturated=res.saturated[:, b])
    reference = time.perf_counter() - t0
    return scalar, reference


def main() -> None:
    """Print the wall times and ratios."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true',
                    help='run 3 (nominal) / 2 (robust) generations and extrapolate to 50')
    args = ap.parse_args()
    from pneu_plant_sim.params import PlantParams, corners

    t_end = 3.0
    full_gens = 50
    print(f'offline tuning, CA population 20, {full_gens} generations (1020 evaluations), '
          f'{t_end:g} s step of 0.1 m at 1 ms')
    for mode, plants, quick_gens in (('nominal', [PlantParams.nominal()], 3),
                                     ('worst', [p for _, p in corners()], 2)):
        gens = quick_gens if args.quick else full_gens
        wall, fun, nfev = run_ca(mode, gens, t_end)
        per_gen = wall / (gens + 1)
        total = per_gen * (full_gens + 1)
        label = (f'EXTRAPOLATED from {gens} generations ({nfev} evaluations, {wall:.2f} s)'
                 if args.quick else f'measured, {nfev} evaluations')
        n_scalar = 20 if mode == 'nominal' else (20 if args.quick else 64)
        scalar, reference = one_generation_baselines(plants, n_scalar, t_end)
        print(f'\n[{mode}: {len(plants)} plant set(s), {20 * len(plants)} closed loops per '
              f'generation]')
        print(f'  CA run (BatchController fast engine): {total:8.2f} s   ({label}; '
              f'best cost {fun:.4g})')
        print(f'  per generation:  batched, fast engine {per_gen:8.3f} s')
        print(f'                   batched, reference engine {reference:8.3f} s   '
              f'(x{reference / per_gen:.1f})')
        print(f'                   scalar Controller+PlantStepper loop {scalar:8.3f} s   '
              f'(x{scalar / per_gen:.1f}; timed on {n_scalar} of {20 * len(plants)} runs)')
        print(f'  => full run with the reference engine: {reference * (full_gens + 1):8.1f} s, '
              f'with the scalar loop: {scalar * (full_gens + 1):8.1f} s (extrapolated)')


if __name__ == '__main__':
    main()
