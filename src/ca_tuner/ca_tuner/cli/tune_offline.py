"""``tune_offline``: tune the controller gains against the plant core, without ROS.

The command line of :func:`ca_tuner.tuning.offline.run_offline` (outputs, checkpoint and
default bounds are described there). Exit codes: 0 success, 2 bad arguments (a one-line
message, no traceback).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from ca_tuner.errors import TunerError
from ca_tuner.optim.methods import METHODS
from ca_tuner.optim.trust import DEFAULT_RADIUS, DEFAULT_WIDEN
from ca_tuner.scoring.cost import MODES, CostWeights
from ca_tuner.tuning.offline import RUN_KEYS, run_offline

__all__ = ['build_parser', 'main']


# -------------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    """The command-line parser of ``tune_offline``."""
    p = argparse.ArgumentParser(
        prog='tune_offline',
        description='Tune the IT2-FLC (or t1 / pid baseline) gains offline with the cultural '
                    'algorithm (or DE, random search, CMA-ES, Bayesian optimization) against '
                    'the plant core (batched closed loop, no ROS).')
    p.add_argument('--out', default='out/tune', help='output folder (default: %(default)s)')
    p.add_argument('--controller-type', choices=('it2', 't1', 'pid'), default=None,
                   help='controller type (default: the base params, else it2)')
    p.add_argument('--mode', choices=MODES, default='nominal',
                   help='nominal plant, or worst / mean over the 32 Table 1 corners')
    p.add_argument('--method', choices=METHODS, default='ca',
                   help='optimizer: ca (cultural algorithm, default), de (scipy differential '
                        'evolution), random (random search), cmaes (CMA-ES), bo (Bayesian '
                        'optimization, TPE); the same budget population x (iterations + 1)')
    p.add_argument('--population', type=int, default=20,
                   help='candidates per generation (CA population, Table 3: 20)')
    p.add_argument('--iterations', type=int, default=50,
                   help='generations after the first (Table 3: 50)')
    p.add_argument('--alpha', type=float, default=0.3, help='CA step scale (Table 3: 0.3)')
    p.add_argument('--beta', type=float, default=0.5,
                   help='CA probability of situational influence (Table 3: 0.5)')
    p.add_argument('--acceptance', type=float, default=0.35,
                   help='CA accepted fraction (Table 3: 0.35)')
    p.add_argument('--seed', type=int, default=0, help='random seed (default: %(default)s)')
    p.add_argument('--step', type=float, default=0.1, help='step size [m] (default 0.1)')
    p.add_argument('--t-end', type=float, default=3.0, help='run length [s] (default 3)')
    p.add_argument('--bounds', nargs='+', action='extend', default=[], metavar='NAME=LO:HI',
                   help='override search bounds, e.g. Kp=1:20 Ka=2:50')
    p.add_argument('--vars', default='Kp,Kd,Ka',
                   help='decision variables, comma separated (default: %(default)s; e.g. '
                        'Kp,Kd,Ka,k_pf or e_sigma_upper[1]); set shapes e_spread, e_sigma, '
                        'e_sigma_mid, e_sigma_outer, e_fou (it2 only) and the same for de; '
                        'variable sets gains (kp,kd,ka), shapes (those of the controller '
                        'type), it2_shapes, t1_shapes (gains + shapes), pid (kp,kd,ki,tau_d)')
    p.add_argument('--base-params', default=None, metavar='YAML',
                   help='controller parameter file to start from (ROS 2 params YAML)')
    p.add_argument('--warm-start', default=None, metavar='YAML',
                   help='parameter file (e.g. the controller.yaml of an earlier run) whose '
                        'values of the tuned variables are the incumbent: evaluated first, '
                        'seeding the method, every candidate inside a trust region around it; '
                        'also the base parameters unless --base-params is given')
    p.add_argument('--trust-region', type=float, default=None, metavar='R',
                   help='with --warm-start: relative half width of the trust region (default '
                        f'{DEFAULT_RADIUS}: +-30 %% of each value; a linear variable near 0 gets '
                        'R times a tenth of its range)')
    p.add_argument('--trust-widen', type=float, default=None, metavar='F',
                   help='with --warm-start: factor on the radius each time the incumbent '
                        f'improves, up to the whole box (default {DEFAULT_WIDEN})')
    p.add_argument('--margins', action='store_true',
                   help='margin constraints in the cost (PM >= 35 deg, GM >= 6 dB, DM >= 3 ms '
                        'at the nominal plant and the 32 corners, PM >= 45 deg nominal): gains '
                        "that the online tuner's margin pre-check accepts")
    p.add_argument('--baselines', action='store_true',
                   help='also run random search and scipy DE with the same evaluation budget')
    p.add_argument('--resume', action='store_true',
                   help='continue from OUT/checkpoint.json (its settings are used)')
    p.add_argument('--no-plots', action='store_true', help='skip the PNG plots')
    p.add_argument('--ise-only', action='store_true',
                   help="the paper's plain ISE (eq 20): no overshoot / saturation / sse "
                        'penalties (failures still capped)')
    w = CostWeights()
    p.add_argument('--w-overshoot', type=float, default=w.overshoot,
                   help='overshoot penalty weight [s] (default %(default)s)')
    p.add_argument('--overshoot-allow', type=float, default=w.overshoot_allow,
                   help='overshoot allowance [fraction] (default %(default)s)')
    p.add_argument('--w-saturation', type=float, default=w.saturation,
                   help='saturation share penalty weight [s] (default %(default)s)')
    p.add_argument('--w-sse', type=float, default=w.sse,
                   help='steady-state error penalty weight [s] (default %(default)s)')
    p.add_argument('--noisy-episodes', action='store_true',
                   help='score every evaluation as a noisy rig episode (EpisodeNoise defaults: '
                        '1 um position steps, 300 Pa pressure noise, a load step within +-15 N '
                        'at a random time, start within +-5 mm), seeded by --seed; the result '
                        'also gives the best gains\' noise-free cost')
    p.add_argument('--reevaluate', type=int, default=0, metavar='N',
                   help='for a noisy cost: re-evaluate the incumbent N times in every batch '
                        'after the first; the result is then the candidate of lowest mean cost '
                        'over at least 2 evaluations, not the luckiest one (default 0: off)')
    p.add_argument('--dask', default=None, metavar='local|ADDRESS',
                   help='evaluate the populations on a Dask distributed cluster, in chunks of '
                        'rows, one per worker: local (a LocalCluster of worker processes on '
                        'this machine) or the scheduler address of a running cluster (e.g. '
                        'tcp://host:8786); the same results, bit for bit (default: in this '
                        'process)')
    p.add_argument('--dask-workers', type=int, default=None, metavar='N',
                   help='with --dask local: worker processes (default: every local core)')
    p.add_argument('--stop-after', type=int, default=None, metavar='N',
                   help='stop after N generations in this invocation, keep the checkpoint '
                        '(continue with --resume)')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    return p


# ---------------------------------------------------------------------------------- main
def main(argv: Sequence[str] | None = None) -> int:
    """Run ``tune_offline`` (see ``tune_offline --help``); returns the exit code."""
    parser = build_parser()
    try:
        ns = parser.parse_args(argv)
    except SystemExit as err:  # argparse: 2 on bad arguments, 0 for --help
        return int(err.code or 0)
    settings = None if ns.resume else {k: getattr(ns, k) for k in RUN_KEYS}
    try:
        return run_offline(Path(ns.out), settings, resume=ns.resume,
                           base_params_file=ns.base_params, baselines=ns.baselines,
                           plots=not ns.no_plots, progress=not ns.no_progress,
                           stop_after=ns.stop_after, dask=ns.dask,
                           dask_workers=ns.dask_workers)
    except TunerError as err:
        print(f'tune_offline: error: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
