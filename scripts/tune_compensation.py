"""CMA-ES search of the gains and the friction and overlap compensation on the move benchmark.

How the shipped files ``src/it2flc_controller/config/realistic_32mm_<type>.yaml`` were found
(doc/controller.md, section 'Friction and overlap compensation'). For one controller type:

* decision variables (:func:`search_space`): the normal law's ``kp``, ``kd``, ``ka`` (``ka``
  fixed at 1 for the PID), ``k_pf``, and the compensation ``u_overlap_band``, ``e_rest``, the
  hysteresis as a share of what is left of 0.1 mm (``e_rest + e_rest_hyst <= 0.1 mm``),
  ``k_rest``, ``hold_share``, ``e_fine``, ``kd_fine``, ``u_breakaway``; ``u_overlap`` stays
  the valve's ``x_overlap / kv`` = 0.2 V and ``ki = 0``;
* tuning subset (:func:`tuning_moves`): the hold at 0 mm under the 63 N load step, the
  S-curve, steps of +-2, +-10 and +-100 mm from 0 mm and the 2 mm and 100 mm steps from the
  ends towards the near end stop (+2 and +100 mm from +125 mm, -2 and -100 mm from -125 mm),
  on the 19 plants of ``ca_tuner.scoring.moves.move_plants`` of
  ``src/pneu_plant_sim/config/realistic_32mm.yaml`` (preset, mass -+30 %, 16 corners) with the
  preset's sensor model: 12 of the 30 moves, 228 runs of 3 s;
* constraint: a candidate whose normal law misses ``MarginLimits()`` at the nominal plant or
  any of the 32 Table 1 corners is infeasible (cost ``INFEASIBLE`` plus the violation, no
  simulation);
* cost (:func:`move_cost`, the same for every type): per target of
  ``ca_tuner.scoring.moves.MoveTargets()`` the worst-case normalized excess
  ``min(CAP, max(0, worst / target - 1))``, plus ``W_MEAN`` times the mean of the same excess
  over the runs, plus ``W_SETTLE`` times the mean 2 % settling of the 100 mm steps over the
  0.25 s target;
* optimizer: ``ca_tuner.optim.methods.optimize(method='cmaes')``, warm-started at
  :data:`WARM_START` (the type's values before this search, tuned on +-0.1 m steps for the
  venting hold law; ``hold_share`` 0.5, the middle of its range), ``sigma0`` 0.25 of the box,
  population 12, 24 generations after the first, one re-evaluation of the incumbent per
  generation (``reevaluate=1``: the noise realization of a candidate depends on its place in
  the batch); budget 324 evaluations per type.

Choice of the result (:func:`robust`): the candidates observed at least twice, in the order of
their mean cost, each rounded to three significant digits; the first that passes the checks of
a shipped file with more noise seeds wins: +-0.1 m steps on the preset's 32 Table 1 corners
(settling <= 1 s, overshoot <= 5 %, the bounds of ``ca_tuner/test/scoring/test_defaults.py``)
and on the preset (steady-state error <= 0.1 mm, hunting <= 0.02 mm, overshoot <= 2 %, those
of ``test_compensation_presets.py``), noise seeds 0-3. (A candidate that meets the benchmark
with one noise realization may still, in the fine zone near an end stop, break into an
oscillation that grows until the piston leaves the zone, for another one.) It is run again on
the tuning subset (alone, noise seed 0) and, with ``--evaluate``, on the full benchmark beside
the shipped file (the figures of ``python bench/bench_moves.py``). The printed
``ros__parameters`` block is what the file holds.

    python scripts/tune_compensation.py --type it2 [--evaluate]

Options for a search from elsewhere: ``--warm-file FILE`` starts at a parameter file (its
``hold_share`` too) instead of :data:`WARM_START`, ``--sigma0`` sets the CMA-ES step (share of
the box), ``--settle-weight W`` multiplies the 100 mm settling target's excess terms in the
cost (1: the cost above), ``--law stall`` / ``--law brake`` (repeatable) add the decision
variables of the stall ramp (``v_stall`` in [1, 30] mm/s, log; ``stall_rate`` in [0, 20] V/s)
and of the braking curve (``a_brake`` in [3, 100] m/s^2, log; ``k_brake`` in [0, 10] V s/m)
and ``--law fine`` the bound of the fine-zone damping (``u_fine_max`` in [0.1, 5] V, log)
of :data:`LAW_TERMS` to the search and print them; a warm-start config without the term (0)
starts its rate or gain at 0 (off), its speed or deceleration at 5 mm/s or 20 m/s^2 and the
bound at 5 V (about unbounded).
Without ``--law`` the search is the one above. ``--add-move NAME`` (repeatable) adds a move
of the benchmark by its name to the tuning subset, e.g. ``'step +100 mm from -125 mm'``.

(run in the built workspace: ``source scripts/env.sh`` first; about 8 min of one core per
type, 1.5-2 s per candidate; the three types take the same budget).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ca_tuner.optim.methods import optimize
from ca_tuner.optim.reevaluation import IncumbentReevaluation
from ca_tuner.optim.space import SearchSpace, Variable
from ca_tuner.records import TuneResult
from ca_tuner.scoring.closed_loop import simulate_closed_loop
from ca_tuner.scoring.margins import MarginLimits, margins_at_plants
from ca_tuner.scoring.metrics import step_metrics
from ca_tuner.scoring.moves import (
    Move,
    MoveMetrics,
    MoveTargets,
    move_plants,
    run_moves,
    run_moves_batch,
    standard_moves,
)
from ca_tuner.scoring.profile import Profile
from ca_tuner.tuning.offline import load_params_yaml
from it2flc_controller import CONTROLLER_TYPES, ControllerConfig
from pneu_plant_sim.driver.config import SimConfig
from pneu_plant_sim.driver.preset import load_preset
from pneu_plant_sim.params import corners

ROOT = Path(__file__).resolve().parents[1]
PRESET = ROOT / 'src' / 'pneu_plant_sim' / 'config' / 'realistic_32mm.yaml'
CONFIG_DIR = ROOT / 'src' / 'it2flc_controller' / 'config'
#: valve overlap inverse [V]: the preset's x_overlap / kv = 5e-5 m / 2.5e-4 m/V
U_OVERLAP = 0.2
#: bound of e_rest + e_rest_hyst [m] (the steady-state target)
E_REST_TOTAL = 1.0e-4
#: cost of a candidate that misses the margin limits (plus its violation in [0, 4])
INFEASIBLE = 1.0e3
#: cap of one normalized excess, weight of the mean excess, weight of the mean settling
CAP, W_MEAN, W_SETTLE = 10.0, 1.0, 0.1
#: Start of the search per type: the realistic files' values before it (a random search on
#: +-0.1 m steps of the preset and its corners, hold law venting to 0 N).
WARM_START: dict[str, dict[str, float]] = {
    'it2': {'kp': 5.2, 'kd': 0.09, 'ka': 9.3, 'k_pf': 0.0027, 'u_overlap_band': 0.008,
            'e_rest': 6.5e-5, 'e_rest_hyst': 1.0e-5, 'k_rest': 0.05, 'e_fine': 0.002,
            'kd_fine': 7.0, 'u_breakaway': 0.012},
    't1': {'kp': 6.8, 'kd': 0.13, 'ka': 8.4, 'k_pf': 0.006, 'u_overlap_band': 0.008,
           'e_rest': 5.5e-5, 'e_rest_hyst': 1.5e-5, 'k_rest': 0.05, 'e_fine': 0.002,
           'kd_fine': 10.0, 'u_breakaway': 0.011},
    'pid': {'kp': 14.7, 'kd': 0.55, 'ka': 1.0, 'k_pf': 0.0062, 'u_overlap_band': 0.005,
            'e_rest': 6.0e-5, 'e_rest_hyst': 2.0e-5, 'k_rest': 0.03, 'e_fine': 0.001,
            'kd_fine': 10.0, 'u_breakaway': 0.02},
}
#: metric of MoveMetrics -> field of MoveTargets
TARGET_FIELDS = (('hunting_pp_m', 'hunting_pp_max_m'),
                 ('steady_state_error_m', 'steady_state_error_max_m'),
                 ('overshoot_pct', 'overshoot_max_pct'))


#: Optional terms of the compensation law (``--law``): the decision variables each adds and
#: the start of a variable whose warm-start config has it 0 (off); a zero rate or gain starts
#: the term off.
LAW_TERMS: dict[str, tuple[tuple[Variable, ...], dict[str, float]]] = {
    'stall': ((Variable('v_stall', 1.0e-3, 3.0e-2, 'm/s', log=True),
               Variable('stall_rate', 0.0, 20.0, 'V/s')), {'v_stall': 5.0e-3}),
    'brake': ((Variable('a_brake', 3.0, 100.0, 'm/s^2', log=True),
               Variable('k_brake', 0.0, 10.0, 'V s/m')), {'a_brake': 20.0}),
    'fine': ((Variable('u_fine_max', 0.1, 5.0, 'V', log=True),), {'u_fine_max': 5.0}),
}


def search_space(kind: str, terms: Sequence[str] = ()) -> SearchSpace:
    """The decision variables of ``kind`` (units in the module docstring's fields), plus
    those of the optional law ``terms`` (keys of :data:`LAW_TERMS`)."""
    if kind == 'pid':
        gains = [Variable('kp', 8.0, 40.0, 'V/m'), Variable('kd', 0.05, 1.0, 'V s/m', log=True)]
    else:
        gains = [Variable('kp', 3.0, 12.0, '1/m'), Variable('kd', 0.02, 0.3, 's/m', log=True),
                 Variable('ka', 5.0, 14.0, 'V')]
    return SearchSpace([
        *gains,
        Variable('k_pf', 0.0, 0.012, 'V/N'),
        Variable('u_overlap_band', 5.0e-4, 2.0e-2, 'V', log=True),
        Variable('e_rest', 2.0e-5, 9.0e-5, 'm'),
        Variable('hyst_share', 0.0, 1.0, '-'),  # e_rest_hyst / (E_REST_TOTAL - e_rest)
        Variable('k_rest', 3.0e-3, 0.3, 'V/N', log=True),
        Variable('hold_share', 0.0, 1.0, '-'),
        Variable('e_fine', 3.0e-4, 6.0e-3, 'm', log=True),
        Variable('kd_fine', 0.5, 30.0, 'V s/m', log=True),
        Variable('u_breakaway', 0.0, 0.04, 'V'),
        *(v for t in terms for v in LAW_TERMS[t][0]),
    ])


def fields_of(kind: str, values: dict[str, float]) -> dict[str, float]:
    """ControllerConfig fields of a point of :func:`search_space` (SI units)."""
    d = {k: float(v) for k, v in values.items() if k != 'hyst_share'}
    d['e_rest_hyst'] = float(values['hyst_share']) * (E_REST_TOTAL - d['e_rest'])
    d['u_overlap'] = U_OVERLAP
    if kind == 'pid':
        d['ka'] = 1.0
    return d


def point_of(kind: str, config: ControllerConfig, space: SearchSpace, *,
             hold_share: float | None = 0.5) -> np.ndarray:
    """The point of ``space`` nearest to ``config`` (warm start; ``hold_share`` 0.5, None:
    the config's)."""
    share = config.e_rest_hyst / max(E_REST_TOTAL - config.e_rest, 1e-12)
    values = {'hyst_share': share,
              'hold_share': config.hold_share if hold_share is None else hold_share}
    start = {k: v for _, s in LAW_TERMS.values() for k, v in s.items()}
    x = [values.get(v.name, getattr(config, v.name, 0.0) or start.get(v.name, 0.0))
         for v in space.variables]
    return space.clip(np.array(x, dtype=float))


def rounded(fields: dict[str, float], digits: int = 3) -> dict[str, float]:
    """Every field to ``digits`` significant digits (the values a parameter file holds)."""
    return {k: (0.0 if v == 0.0 else float(f'{v:.{digits}g}')) for k, v in fields.items()}


def tuning_moves(moves: Sequence[Move], extra: Sequence[str] = ()) -> list[Move]:
    """The tuning subset of the benchmark's moves (module docstring), plus the steps named in
    ``extra`` (:class:`ValueError` for a name that is not one of ``moves``)."""
    unknown = set(extra) - {m.name for m in moves}
    if unknown:
        msg = f'extra moves {sorted(unknown)!r} are not moves of the benchmark'
        raise ValueError(msg)
    keep = {'step +2 mm from +0 mm', 'step -2 mm from +0 mm', 'step +10 mm from +0 mm',
            'step -10 mm from +0 mm', 'step +100 mm from +0 mm', 'step -100 mm from +0 mm',
            'step +2 mm from +125 mm', 'step -2 mm from -125 mm',
            'step +100 mm from +125 mm', 'step -100 mm from -125 mm'}
    keep |= set(extra)
    return [m for m in moves if m.name in keep or m.kind != 'step']


def move_cost(metrics: Sequence[MoveMetrics], targets: MoveTargets, *,
              settle_weight: float = 1.0) -> float:
    """The scalar cost of one candidate's runs (module docstring): with every target met only
    the settling term is left, ``W_SETTLE`` times at most 1. ``settle_weight`` multiplies the
    settling target's excess terms (1: the cost of the shipped files' search)."""
    cost = 0.0
    for name, field in TARGET_FIELDS:
        limit = getattr(targets, field)
        v = np.array([getattr(m, name) for m in metrics], dtype=float)
        v = v[~np.isnan(v)]
        excess = np.minimum(CAP, np.maximum(0.0, v / limit - 1.0))
        cost += float(excess.max()) + W_MEAN * float(excess.mean())
    settle = np.array([m.settling_time_s for m in metrics
                       if m.kind == 'step' and '100 mm' in m.move])
    settle = np.minimum(settle, 3.0)
    excess = np.minimum(CAP, np.maximum(0.0, settle / targets.settling_100mm_max_s - 1.0))
    cost += settle_weight * (float(excess.max()) + W_MEAN * float(excess.mean()))
    cost += W_SETTLE * float(settle.mean()) / targets.settling_100mm_max_s
    return cost


#: noise seeds and bounds of the robustness check (:func:`robust`)
ROBUST_SEEDS = (0, 1, 2, 3)
CORNER_SETTLE_MAX_S, CORNER_OVERSHOOT_MAX_PCT = 1.0, 5.0
PRESET_SS_MAX_M, PRESET_HUNTING_MAX_M, PRESET_OVERSHOOT_MAX_PCT = 1.0e-4, 2.0e-5, 2.0


def robust(config: ControllerConfig, sim: SimConfig) -> tuple[bool, str]:
    """Whether ``config`` passes the shipped-file checks with :data:`ROBUST_SEEDS` (module
    docstring), and the worst figures."""
    named = corners(sim.params)
    cases = [(p, False) for _, p in named] + [(sim.params, True)]
    over = settle = ss = hunt = over_preset = 0.0
    for seed in ROBUST_SEEDS:
        for step in (0.1, -0.1):
            res = simulate_closed_loop([config] * len(cases), [p for p, _ in cases],
                                       Profile.step(step), 3.0, sensor=sim.sensor, rng=seed)
            tail = res.t_s > 2.0
            for (_, preset), tr in zip(cases, res.traces(), strict=True):
                m = step_metrics(tr.t_s, tr.setpoint_m, tr.position_m, tr.command_v,
                                 saturated=tr.saturated)
                if preset:
                    e = tr.setpoint_m[tail] - tr.position_m[tail]
                    ss = max(ss, float(np.max(np.abs(e))))
                    hunt = max(hunt, float(np.ptp(tr.position_m[tail])))
                    over_preset = max(over_preset, m.overshoot_pct)
                else:
                    over = max(over, m.overshoot_pct)
                    settle = max(settle, m.settling_time_s)
    ok = (settle <= CORNER_SETTLE_MAX_S and over <= CORNER_OVERSHOOT_MAX_PCT
          and ss <= PRESET_SS_MAX_M and hunt <= PRESET_HUNTING_MAX_M
          and over_preset <= PRESET_OVERSHOOT_MAX_PCT)
    text = (f'corners: settling {settle:.3f} s, overshoot {over:.2f} %; preset: ss error '
            f'{ss * 1e3:.4f} mm, hunting {hunt * 1e3:.4f} mm, overshoot {over_preset:.2f} %')
    return ok, text


def worst(metrics: Sequence[MoveMetrics], targets: MoveTargets) -> str:
    """The four targets' worst values, one line."""
    return '; '.join(f'{c.name} {c.worst * (1e3 if c.name.endswith("_m") else 1.0):.4g}'
                     f'{" mm" if c.name.endswith("_m") else ""} {"met" if c.met else "MISSED"}'
                     for c in targets.check(metrics))


def main() -> int:
    """Run the search for one type and print the result."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--type', choices=CONTROLLER_TYPES, required=True)
    ap.add_argument('--population', type=int, default=12)
    ap.add_argument('--iterations', type=int, default=24, help='generations after the first')
    ap.add_argument('--seed', type=int, default=0, help='optimizer and noise seed')
    ap.add_argument('--settle-weight', type=float, default=1.0,
                    help="weight of the 100 mm settling target's excess in the cost")
    ap.add_argument('--warm-file', type=Path,
                    help='start at this parameter file (e.g. the shipped one) instead of '
                         'WARM_START')
    ap.add_argument('--sigma0', type=float, default=0.25, help='CMA-ES step, share of the box')
    ap.add_argument('--law', choices=sorted(LAW_TERMS), action='append', default=[],
                    help='add the decision variables of an optional compensation term '
                         '(repeatable; default none: the shipped files\' search)')
    ap.add_argument('--add-move', action='append', default=[], metavar='NAME',
                    help="add a benchmark move to the tuning subset, e.g. 'step +50 mm from "
                         "+0 mm' (repeatable; default none)")
    ap.add_argument('--evaluate', action='store_true',
                    help='also run the full benchmark on the result and the shipped file')
    args = ap.parse_args()
    kind = args.type
    sim = load_preset(PRESET)
    plants = move_plants(sim.params)
    all_moves = standard_moves(sim.params)
    moves = tuning_moves(all_moves, args.add_move)
    targets, limits = MoveTargets(), MarginLimits()
    space = search_space(kind, args.law)
    shipped = ControllerConfig.from_params(
        load_params_yaml(CONFIG_DIR / f'realistic_32mm_{kind}.yaml'))
    base = ControllerConfig(controller_type=kind, u_overlap=U_OVERLAP, **WARM_START[kind])
    calls = [0]

    def fun_batch(x: np.ndarray) -> np.ndarray:
        costs = np.empty(len(x))
        feasible: list[tuple[int, ControllerConfig]] = []
        for i, row in enumerate(x):
            config = base.replace(**fields_of(kind, space.to_dict(row)))
            named = margins_at_plants(config)
            v = limits.violation(named[0][1], [m for _, m in named])
            costs[i] = INFEASIBLE + v
            if v == 0.0:
                feasible.append((i, config))
        if feasible:
            runs = run_moves_batch([c for _, c in feasible], plants, moves,
                                   sensor=sim.sensor, seed=args.seed * 1000 + calls[0])
            for (i, _), metrics in zip(feasible, runs, strict=True):
                costs[i] = move_cost(metrics, targets, settle_weight=args.settle_weight)
        calls[0] += 1
        return costs

    t0, cpu0 = time.perf_counter(), time.process_time()

    def report(res: TuneResult) -> None:
        print(f'generation {res.nit}: best cost {res.fun:.4g} after {res.nfev} evaluations, '
              f'{time.perf_counter() - t0:.0f} s ({time.process_time() - cpu0:.0f} s CPU)',
              flush=True)

    archive = IncumbentReevaluation(fun_batch)

    def keep(state: dict[str, Any]) -> None:
        archive.load_state(state['reevaluation'])

    x0 = (point_of(kind, base, space) if args.warm_file is None else point_of(
        kind, ControllerConfig.from_params(load_params_yaml(args.warm_file)), space,
        hold_share=None))
    res = optimize(fun_batch, space, method='cmaes', population=args.population,
                   iterations=args.iterations, rng=args.seed, x0=x0,
                   sigma0=args.sigma0, evaluate_x0=True, reevaluate=1, callback=report,
                   checkpoint=keep)
    print(f'{kind}: {res.message}; cost {res.fun:.4g}, {res.nfev} evaluations, '
          f'{time.perf_counter() - t0:.0f} s ({time.process_time() - cpu0:.0f} s CPU)')
    order = sorted((j for j in range(len(archive.candidates)) if archive.count(j) >= 2),
                   key=archive.mean)
    for rank, j in enumerate(order):
        best = rounded(fields_of(kind, space.to_dict(archive.candidates[j])))
        config = base.replace(**best)
        ok, text = robust(config, sim)
        print(f'candidate {rank} (mean cost {archive.mean(j):.4g} over {archive.count(j)}): '
              f'{"passes" if ok else "fails"} the robustness check; {text}', flush=True)
        if ok:
            break
    else:
        print('no candidate passes the robustness check: the last one is printed')
    named = margins_at_plants(config)
    every = [m for _, m in named]
    print('margins (nominal and 32 corners): '
          f'violation {limits.violation(named[0][1], every):.3g}, worst GM '
          f'{min(m.gain_margin_db for m in every):.1f} dB, PM '
          f'{min(m.phase_margin_deg for m in every):.1f} deg, DM '
          f'{min(m.delay_margin_s for m in every) * 1e3:.0f} ms')
    sub = run_moves(config, plants, moves, sensor=sim.sensor, seed=0)
    sub_cost = move_cost(sub, targets, settle_weight=args.settle_weight)
    print(f'tuning subset (noise seed 0): cost {sub_cost:.4g}; '
          f'{worst(sub, targets)}')
    print(json.dumps(best))
    print('controller:\n  ros__parameters:\n    controller_type: ' + kind)
    for name in ('kp', 'kd', 'ka', 'k_pf', 'u_overlap', 'u_overlap_band', 'e_rest',
                 'e_rest_hyst', 'k_rest', 'hold_share', 'e_fine', 'kd_fine', 'u_breakaway',
                 *(v.name for t in args.law for v in LAW_TERMS[t][0])):
        print(f'    {name}: {best[name]!r}')
    if args.evaluate:
        for label, c in (('shipped file', shipped), ('result', config)):
            full = run_moves(c, plants, all_moves, sensor=sim.sensor, seed=0)
            means = {n: float(np.nanmean([getattr(m, n) for m in full])) for n, _ in
                     TARGET_FIELDS}
            print(f'full benchmark, {label}: {worst(full, targets)}; mean ' + ', '.join(
                f'{n} {v * (1e3 if n.endswith("_m") else 1.0):.3g}' for n, v in means.items()))
    return 0 if math.isfinite(res.fun) else 1


if __name__ == '__main__':
    raise SystemExit(main())
