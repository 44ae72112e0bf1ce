"""Measured table: tuning the gains only against the gains and the fuzzy set shapes.

For each controller structure, the same method, budget, cost and benchmark: the offline cost
of ``tune_offline`` (``make_cost``, default ``CostWeights``, a 0.1 m step, 1 ms, ``--t-end``
s) on the nominal plant (``mode='nominal'``) and on the worst of the 32 Table 1 corners
(``mode='worst'``), minimized by ``--method`` (default the cultural algorithm) with
``--population`` x ``--generations`` evaluations from the type's default controller:

* it2 gains only (kp, kd, ka) against ``it2_shapes`` (the gains and e/de spread, sigma,
  footprint);
* t1 gains only against ``t1_shapes`` (the same shapes without the footprint);
* pid kp, kd against the set ``pid`` (kp, kd, ki, tau_d), with ``--pid``.

Printed per row: the start cost, the best cost, start / best, the wall time and the best
values (ca_tuner.scoring.variables names the set-shape variables).

    python scripts/shape_tuning_table.py [--population 10] [--generations 20] [--seed 0]
        [--method ca] [--t-end 3] [--pid]

(run in the built workspace: ``source scripts/env.sh`` first). The ca_tuner README, section
'Set-shape variables', shows its output.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ca_tuner.optim.methods import METHODS, optimize
from ca_tuner.scoring.cost import make_cost
from ca_tuner.scoring.variables import VariableMap, expand_variables
from ca_tuner.tuning.offline import offline_space
from it2flc_controller import ControllerConfig

#: (label, controller type, variables) of the rows
ROWS = [('it2 gains', 'it2', ['gains']), ('it2 gains+shapes', 'it2', ['it2_shapes']),
        ('t1 gains', 't1', ['gains']), ('t1 gains+shapes', 't1', ['t1_shapes'])]
PID_ROWS = [('pid kp,kd', 'pid', ['kp', 'kd']), ('pid kp,kd,ki,tau_d', 'pid', ['pid'])]


def tune(ctype: str, names: list[str], mode: str, args: argparse.Namespace
         ) -> tuple[float, float, float, dict[str, float]]:
    """Start cost, best cost, wall time [s] and best values of one run."""
    names = expand_variables(names, ctype)
    base = ControllerConfig(controller_type=ctype)
    space = offline_space(names)
    cost = make_cost(space, base, mode=mode, t_end_s=args.t_end)  # type: ignore[arg-type]
    x0 = space.clip(np.asarray(VariableMap(names, ctype).values(base.to_params())))
    start = float(cost(x0[None, :])[0])
    t0 = time.perf_counter()
    res = optimize(cost, space, method=args.method, population=args.population,
                   iterations=args.generations - 1, rng=args.seed, x0=x0[None, :])
    return start, float(res.fun), time.perf_counter() - t0, res.x_dict


def main() -> None:
    """Print the table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--population', type=int, default=10)
    p.add_argument('--generations', type=int, default=20,
                   help='batches of --population evaluations (the first included)')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--method', choices=METHODS, default='ca')
    p.add_argument('--t-end', type=float, default=3.0, help='run length [s]')
    p.add_argument('--pid', action='store_true', help='also the PID rows')
    args = p.parse_args()
    rows = ROWS + (PID_ROWS if args.pid else [])
    print(f'method {args.method}, {args.population} x {args.generations} = '
          f'{args.population * args.generations} evaluations per run, seed {args.seed}, '
          f'{args.t_end:g} s 0.1 m step, tune_offline cost [m^2 s]')
    t_all = time.perf_counter()
    for mode in ('nominal', 'worst'):
        print(f'\n{mode}:')
        print(f'| {"structure":<20} | {"start":>10} | {"best":>10} | {"start/best":>10} | '
              f'{"wall s":>6} | best values')
        print(f'|{"-" * 22}|{"-" * 12}|{"-" * 12}|{"-" * 12}|{"-" * 8}|---')
        for label, ctype, names in rows:
            start, best, wall, x = tune(ctype, names, mode, args)
            values = ', '.join(f'{k} {v:.4g}' for k, v in x.items())
            print(f'| {label:<20} | {start:10.4e} | {best:10.4e} | {start / best:10.3f} | '
                  f'{wall:6.1f} | {values}', flush=True)
    print(f'\ntotal {time.perf_counter() - t_all:.0f} s')


if __name__ == '__main__':
    main()
