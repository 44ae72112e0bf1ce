"""IT2, T1 and PID each with and without integral action: margins, steps, a leaky valve, moves.

Every controller type has the same optional integral path (``ki``; doc/controller.md, section
'Integral action'): ``u = Ka z(Kp e, Kd de) + w`` for the fuzzy types, ``Ka (Kp e + Kd de) + w``
for the PID, with ``w`` the integral of ``Ka Ki e`` and back-calculation anti-windup. This
script compares each type's shipped default (``ki = 0``) with the same gains plus a moderate
integral, chosen the same way for every type:

1. *Margin grid*: integral gains ``Ka Ki`` of :data:`GRID_V_PER_M_S` [V/(m s)] (``ki`` =
   that / the type's ``Ka``) on the default gains; a point is feasible when the small-signal
   loop (``ca_tuner.scoring.margins``) meets ``MarginLimits()`` at the nominal plant and at
   every one of the 32 Table 1 corners. Printed: the worst margins and the largest feasible
   ``Ka Ki`` (bisection).
2. *Steps*: a 0.1 m step (batch loop, 1 ms, 3 s) on the nominal plant and on the 32 corners,
   for ``ki = 0`` and every feasible grid point: 2 % settling (last exit from the 2 mm band),
   overshoot, nominal and worst corner. The moderate ``ki`` of a type is the feasible grid
   point ``ki > 0`` whose worst corner settling is the shortest (ties: the larger ``ki``).
3. *Leaky valve under load*: the paper's plant with ``x_leak`` = 50 um (every metering edge
   open by 50 um at null, so a load needs a steady opening), holding its start position
   against a 40 N load applied at 0.2 s (4 s): the error over the last 0.5 s.
4. *Moves* (unless ``--no-moves``): the move benchmark (``ca_tuner.scoring.moves``, as
   ``bench/bench_moves.py``) on the ``realistic_32mm`` preset (its 19 plants, its sensor model,
   seed ``--seed``) for the defaults and the shipped realistic files, each with and without
   its type's moderate integral gain ``Ka Ki`` (for a file: ``ki`` = that / the file's ``Ka``;
   the row says whether the file's normal law then still meets the margin limits): the
   worst and the mean of the benchmark's metrics, the worst 2 % settling of the 100 mm steps,
   the steady-state error of the load hold (63.4 N against the motion) and how many of the four
   ``MoveTargets()`` are met; ``--quick``: only the 100 mm steps, the hold and the track.

    python scripts/integral_table.py [--quick] [--no-moves] [--seed 0]

(run in the built workspace: ``source scripts/env.sh`` first). doc/controller.md, section
'Integral action: measured', shows its output. Nothing is asserted here; the shipped defaults
keep ``ki = 0``.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from ca_tuner.scoring.closed_loop import simulate_closed_loop
from ca_tuner.scoring.margins import MarginLimits, margin_plants, margins_at_plants
from ca_tuner.scoring.moves import MoveTargets, move_plants, run_moves, standard_moves, summarize
from ca_tuner.scoring.profile import Profile
from ca_tuner.tuning.offline import load_params_yaml
from it2flc_controller import CONTROLLER_TYPES, ControllerConfig
from pneu_plant_sim.disturbance import Disturbance
from pneu_plant_sim.driver.preset import load_preset
from pneu_plant_sim.params import PlantParams

ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = ROOT / 'src' / 'it2flc_controller' / 'config'
#: Integral gains Ka Ki of the grid [V/(m s)].
GRID_V_PER_M_S = (8.0, 16.0, 32.0, 64.0, 96.0, 128.0)
STEP_M, T_END_S = 0.1, 3.0
#: The leaky-valve case: edge underlap [m], load [N] at LOAD_TIME_S [s], run length [s].
X_LEAK_M, LOAD_N, LOAD_TIME_S, LEAK_T_END_S = 5.0e-5, 40.0, 0.2, 4.0
#: Move benchmark columns: metric -> (title, scale).
COLUMNS = {'settling_time_s': ('settle s', 1.0), 'overshoot_pct': ('overshoot %', 1.0),
           'steady_state_error_m': ('ss err mm', 1e3), 'hunting_pp_m': ('hunt pp mm', 1e3),
           'peak_error_m': ('peak err mm', 1e3)}


def with_integral(config: ControllerConfig, ka_ki: float) -> ControllerConfig:
    """``config`` with ``ki`` such that ``Ka Ki = ka_ki`` [V/(m s)]."""
    return config.replace(ki=ka_ki / config.ka)


def margin_row(config: ControllerConfig) -> tuple[bool, float, float, float, float]:
    """(feasible, nominal PM [deg], worst PM [deg], worst GM [dB], worst DM [s]) over the
    nominal plant and the 32 corners."""
    named = margins_at_plants(config)
    ms = [m for _, m in named]
    feasible = MarginLimits().violation(ms[0], ms[1:]) == 0.0
    return (feasible, ms[0].phase_margin_deg, min(m.phase_margin_deg for m in ms),
            min(m.gain_margin_db for m in ms), min(m.delay_margin_s for m in ms))


def largest_feasible(config: ControllerConfig, hi: float = 1000.0) -> float:
    """The largest ``Ka Ki`` [V/(m s)] that keeps ``config``'s margins feasible (bisection,
    0.5 V/(m s); feasibility falls monotonically with ``Ka Ki`` on this grid)."""
    lo = 0.0
    while hi - lo > 0.5:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if margin_row(with_integral(config, mid))[0] else (lo, mid)
    return lo


def step_figures(configs: list[ControllerConfig]) -> np.ndarray:
    """(C, 33, 2): 2 % settling [s] and overshoot [%] of a 0.1 m step of every config on the
    nominal plant and the 32 corners (batch loop, 1 ms, 3 s)."""
    plants = [p for _, p in margin_plants()]
    res = simulate_closed_loop([c for c in configs for _ in plants],
                               [p for _ in configs for p in plants], Profile.step(STEP_M),
                               T_END_S, record='minimal')
    t, x = res.t_s, res.position_m - res.initial_position_m
    over = 100.0 * np.maximum(0.0, np.max(x / STEP_M, axis=0) - 1.0)
    outside = np.abs(STEP_M - x) > 0.02 * STEP_M
    last = len(t) - 1 - np.argmax(outside[::-1], axis=0)
    settle = np.where(outside[-1], np.inf, t[np.minimum(last + 1, len(t) - 1)])
    return np.stack([settle, over], axis=-1).reshape(len(configs), len(plants), 2)


def leak_errors(configs: list[ControllerConfig]) -> np.ndarray:
    """(C,) mean error [m] over the last 0.5 s of the leaky-valve hold under load."""
    plant = PlantParams.nominal().replace(x_leak=X_LEAK_M)
    res = simulate_closed_loop(configs, plant, Profile.step(0.0), LEAK_T_END_S,
                               disturbance=Disturbance(LOAD_TIME_S, LOAD_N), record='minimal')
    tail = res.t_s > LEAK_T_END_S - 0.5
    e = res.setpoint_m[tail] - res.position_m[tail]
    return np.asarray(e.mean(axis=0))


def _fmt(value: float, scale: float = 1.0, digits: int = 3) -> str:
    return 'inf' if math.isinf(value) else f'{value * scale:.{digits}g}'


def main() -> int:
    """Print the tables."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--quick', action='store_true',
                    help='moves: only the 100 mm steps, the hold and the track')
    ap.add_argument('--no-moves', action='store_true', help='skip the move benchmark')
    ap.add_argument('--seed', type=int, default=0, help='sensor noise seed of the moves')
    args = ap.parse_args()
    t0 = time.perf_counter()
    defaults = {k: ControllerConfig(controller_type=k) for k in CONTROLLER_TYPES}

    print('## 1. Margin grid (default gains + Ka Ki; worst of nominal and the 32 corners; '
          'MarginLimits(): PM >= 35 deg, GM >= 6 dB, DM >= 3 ms, nominal PM >= 45 deg)')
    print('| type | Ka Ki [V/(m s)] | ki [1/(m s)] | nominal PM [deg] | worst PM [deg] | '
          'worst GM [dB] | worst DM [ms] | limits met |')
    print('|---|---|---|---|---|---|---|---|')
    feasible: dict[str, list[float]] = {}
    for kind, base in defaults.items():
        feasible[kind] = []
        for ka_ki in (0.0, *GRID_V_PER_M_S):
            ok, pm_nom, pm, gm, dm = margin_row(with_integral(base, ka_ki))
            if ok and ka_ki > 0.0:
                feasible[kind].append(ka_ki)
            print(f'| {kind} | {ka_ki:g} | {ka_ki / base.ka:.4g} | {pm_nom:.1f} | {pm:.1f} | '
                  f'{gm:.2f} | {dm * 1e3:.0f} | {"yes" if ok else "no"} |')
    print('largest feasible Ka Ki [V/(m s)]: ' + ', '.join(
        f'{k} {largest_feasible(b):.1f} (ki {largest_feasible(b) / b.ka:.3g})'
        for k, b in defaults.items()))

    print(f'\n## 2. Steps of {STEP_M} m (batch loop, 1 ms, {T_END_S} s; 2 % band): '
          'nominal and worst of the 32 corners')
    print('| type | Ka Ki [V/(m s)] | ki [1/(m s)] | settling nominal [s] | overshoot nominal '
          '[%] | settling worst corner [s] | overshoot worst corner [%] |')
    print('|---|---|---|---|---|---|---|')
    chosen: dict[str, ControllerConfig] = {}
    for kind, base in defaults.items():
        gains = [0.0, *feasible[kind]]
        figs = step_figures([with_integral(base, g) for g in gains])
        best = None
        for g, f in zip(gains, figs, strict=True):
            worst_settle = float(f[1:, 0].max())
            print(f'| {kind} | {g:g} | {g / base.ka:.4g} | {_fmt(f[0, 0])} | {f[0, 1]:.2f} | '
                  f'{_fmt(worst_settle)} | {f[1:, 1].max():.2f} |')
            if g > 0.0 and (best is None or worst_settle <= best[1]):
                best = (g, worst_settle)
        if best is not None:
            chosen[kind] = with_integral(base, best[0])
    print('moderate ki (the feasible ki > 0 with the shortest worst-corner settling): '
          + ', '.join(f'{k} ki {c.ki:.4g} (Ka Ki {c.ka * c.ki:g} V/(m s))'
                      for k, c in chosen.items()))

    print(f'\n## 3. Leaky valve (x_leak = {X_LEAK_M * 1e6:.0f} um, paper plant) holding its '
          f'start against {LOAD_N:g} N from {LOAD_TIME_S} s: mean error over the last 0.5 s '
          f'of {LEAK_T_END_S} s')
    cases = [(k, 'ki = 0', defaults[k]) for k in CONTROLLER_TYPES]
    cases += [(k, f'ki = {c.ki:.4g}', c) for k, c in chosen.items()]
    errs = leak_errors([c for _, _, c in cases])
    print('| type | integral | error [mm] |')
    print('|---|---|---|')
    for (kind, label, _), e in sorted(zip(cases, errs, strict=True), key=lambda x: x[0][0]):
        print(f'| {kind} | {label} | {e * 1e3:.3g} |')

    if not args.no_moves:
        preset = load_preset('realistic_32mm')
        plants = move_plants(preset.params)
        moves = standard_moves(preset.params)
        if args.quick:
            moves = [m for m in moves if m.kind != 'step' or '100 mm' in m.name]
        targets = MoveTargets()
        print(f'\n## 4. Move benchmark on realistic_32mm ({len(plants)} plants, {len(moves)} '
              f'moves{", --quick" if args.quick else ""}, noise seed {args.seed}): worst / mean')
        print('| controller | ' + ' | '.join(t for t, _ in COLUMNS.values())
              + ' | 100 mm settle worst s | hold ss err mm | targets met |')
        print('|---|' + '---|' * (len(COLUMNS) + 3))
        rows: list[tuple[str, ControllerConfig]] = []
        for kind in CONTROLLER_TYPES:
            f = ControllerConfig.from_params(load_params_yaml(
                CONFIG_DIR / f'realistic_32mm_{kind}.yaml'))
            rows.append((f'default {kind}', defaults[kind]))
            if kind in chosen:
                rows.append((f'default {kind} + ki {chosen[kind].ki:.4g}', chosen[kind]))
            rows.append((f'realistic_32mm_{kind}', f))
            if kind in chosen:  # the same integral gain Ka Ki on the file's gains
                fi = with_integral(f, chosen[kind].ka * chosen[kind].ki)
                note = 'margins met' if margin_row(fi)[0] else 'margins MISSED'
                rows.append((f'realistic_32mm_{kind} + ki {fi.ki:.4g} ({note})', fi))
        for name, config in rows:
            res = run_moves(config, plants, moves, sensor=preset.sensor, seed=args.seed)
            s = summarize(res)
            checks = {c.name: c for c in targets.check(res)}
            cells = ' | '.join(f'{_fmt(s[k][0], sc)} / {_fmt(s[k][1], sc)}'
                               for k, (_, sc) in COLUMNS.items())
            hold = [m.steady_state_error_m for m in res if m.kind == 'hold']
            settle = checks['settling_time_s (100 mm)'].worst
            print(f'| {name} | {cells} | {_fmt(settle)} | {_fmt(max(hold), 1e3)} / '
                  f'{_fmt(float(np.mean(hold)), 1e3)} | '
                  f'{sum(c.met for c in checks.values())}/{len(checks)} |')
        print(f'targets: {targets.to_dict()}')
    print(f'\nwall time {time.perf_counter() - t0:.0f} s')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
