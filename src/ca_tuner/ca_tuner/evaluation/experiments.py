"""The experiments of the ``evaluate`` report (paper section 3), each a function that runs one
section on the plant core and returns its JSON record and the traces behind it: tuning
(section 2, or a ``tune_offline`` folder), open loop (1), tracking (4), disturbance (5),
parameter variation (6), linear analysis (9), Table 5 (7) and the targets.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ca_tuner.errors import TunerError
from ca_tuner.evaluation.analysis import disturbance_recovery, linear_record
from ca_tuner.evaluation.common import (
    DISTURBANCE_FRACTION,
    PAPER_TABLE5,
    PRIMARY,
    TUNING_MODES,
    Array,
    Budget,
    member_cost,
    metrics_of,
    robust_plants,
    run_configs,
    slot_key,
    slot_variables,
    spread,
)
from ca_tuner.optim.ca import CulturalAlgorithm
from ca_tuner.scoring.closed_loop import ClosedLoopResult
from ca_tuner.scoring.cost import CostWeights, Mode, make_cost
from ca_tuner.scoring.margins import MarginLimits, margins_at_plants
from ca_tuner.scoring.metrics import tracking_metrics
from ca_tuner.scoring.profile import Profile
from ca_tuner.tuning.offline import offline_space
from it2flc_controller import ControllerConfig
from pneu_plant_sim.disturbance import Disturbance
from pneu_plant_sim.integrate import simulate
from pneu_plant_sim.linear import operating_point, plant_tf, poles, spring_mode
from pneu_plant_sim.model import V, X
from pneu_plant_sim.params import PlantParams, corners, sample

__all__ = ['Tuned', 'judge_targets', 'load_tuning', 'run_disturbance', 'run_linear',
           'run_open_loop', 'run_tracking', 'run_variation', 'table5_record', 'tune_slot']

# --------------------------------------------------------------------------------- tuning
@dataclass
class Tuned:
    """A tuned report slot: its key and the controller configuration found."""

    key: str
    config: ControllerConfig
    record: dict[str, Any]


def tune_slot(ctype: str, structure: str, mode: Mode, budget: Budget, seed: int,
          weights: CostWeights, log: Callable[[str], None],
          warm: ControllerConfig | None = None,
          margin_limits: MarginLimits | None = None) -> Tuned:
    """One CA run; the first individual is the controller default, the second (robust runs)
    the nominal-tuned config ``warm`` of the same type and structure. With ``margin_limits``
    the cost carries the margin constraints (:func:`ca_tuner.scoring.cost.make_cost`)."""
    names = slot_variables(ctype, structure)
    space = offline_space(names, controller_type=ctype)
    base = ControllerConfig(controller_type=ctype)
    plants = None if mode == 'nominal' else robust_plants(budget.robust_corners)
    cost = make_cost(space, base, plants=plants, profile=Profile.step(0.1),
                     t_end_s=budget.tune_t_end_s, mode=mode, weights=weights,
                     margin_limits=margin_limits)
    x_base = space.clip(np.array([float(getattr(base, n.lower())) for n in names]))
    x0 = [x_base]
    if warm is not None:
        x0.append(space.clip(np.array([float(getattr(warm, n.lower())) for n in names])))
    solver = CulturalAlgorithm(space, population=budget.population,
                               iterations=budget.iterations, rng=seed, x0=np.array(x0))
    t0 = time.perf_counter()
    gens = []
    while not solver.done:
        x = solver.ask()
        solver.tell(x, cost(x))
        res = solver.result()
        gens.append({'nit': res.nit, 'nfev': res.nfev, 'best_cost_m2s': res.fun,
                     'wall_s': time.perf_counter() - t0})
    res = solver.result()
    wall = time.perf_counter() - t0
    cfg = cost.config_for(res.x)
    key = slot_key(ctype, structure, mode)
    log(f'evaluate: tuned {key}: cost {res.fun:.4g} m^2 s in {wall:.1f} s '
        f'({res.nfev} evaluations)')
    return Tuned(key, cfg, {
        'source': 'tuned in this run', 'controller_type': ctype, 'structure': structure,
        'mode': mode, 'variables': space.to_list(), 'x': res.x_dict, 'cost_m2s': res.fun,
        'nfev': res.nfev, 'nit': res.nit, 'message': res.message, 'seed': seed,
        'plants': cost.plant_names, 'history_m2s': list(res.history), 'generations': gens,
        'start_x': space.to_dict(x_base),
        'warm_start_x': None if warm is None else space.to_dict(x0[1]), 'wall_s': wall,
        'margin_limits': None if margin_limits is None else margin_limits.to_dict(),
        'config': cfg.to_params()})


def load_tuning(path: Path) -> Tuned:
    """A slot from a ``tune_offline`` output folder (its ``tuning.json``)."""
    f = path / 'tuning.json' if path.is_dir() else path
    try:
        d = json.loads(f.read_text(encoding='utf-8'))
        cfg = ControllerConfig.from_params(d['best']['config'])
        names = [v['name'] for v in d['space']]
        mode = d['settings']['mode']
    except (OSError, ValueError, KeyError, TypeError) as err:
        msg = f'--from-tuning {str(path)!r}: not a readable tune_offline tuning.json: {err}'
        raise TunerError(msg) from err
    if mode not in TUNING_MODES:
        msg = f'--from-tuning {str(path)!r}: mode {mode!r} is not one of {TUNING_MODES!r}'
        raise TunerError(msg)
    lowered = {n.lower() for n in names}
    structure = ('pfi' if 'ki' in lowered else 'pf') if 'k_pf' in lowered else 'paper'
    key = slot_key(cfg.controller_type, structure, mode)
    hist = [g['best_cost'] for g in d.get('generations', [])]
    return Tuned(key, cfg, {
        'source': f'loaded from {str(f)!r} (tune_offline; its own cost settings '
                  f'{d.get("weights")!r}, run {d["settings"].get("t_end")!r} s)',
        'controller_type': cfg.controller_type, 'structure': structure, 'mode': mode,
        'variables': d['space'], 'x': d['best']['x'], 'cost_m2s': d['best']['cost'],
        'nfev': d['best']['nfev'], 'nit': d['best']['nit'], 'message': d['best']['message'],
        'seed': d['settings'].get('seed'), 'plants': d.get('plants'), 'history_m2s': hist,
        'generations': d.get('generations', []), 'start_x': d.get('start', {}).get('x'),
        'wall_s': d.get('wall_s', {}).get('ca'), 'config': cfg.to_params()})


# ------------------------------------------------------------------------- sections
def run_open_loop(params: PlantParams) -> tuple[dict[str, Any], dict[str, Array]]:
    """Section 1: a 0.2 V voltage step (2 s) and a 1 V, 20 ms pulse (1 s), no controller."""
    dt = 1.0e-3
    u_step = 0.2
    t, xs = simulate(params, np.full(2000, u_step), dt=dt)
    y = xs[:, X] - params.x_init
    at_stop = np.nonzero(np.abs(xs[:, X]) >= params.x_stop - 1e-9)[0]
    t_stop = float(t[at_stop[0]]) if at_stop.size else math.inf
    moving = (t > 0.3) & (np.abs(xs[:, X]) < params.x_stop - 1e-3)
    v_ss = float(np.mean(xs[moving, V])) if np.any(moving) else math.nan
    pulse_s, pulse_v = 0.02, 1.0
    u_p = np.zeros(1000)
    u_p[:int(round(pulse_s / dt))] = pulse_v
    tp, xp = simulate(params, u_p, dt=dt)
    vp = xp[:, V]
    # ringing after the pulse: velocity peaks (local extrema of |v|) after the valve closed
    after = tp > pulse_s + 5 * params.tau_v
    idx = np.nonzero(after)[0]
    va = vp[idx]
    ext = [i for i in range(1, len(va) - 1)
           if abs(va[i]) >= abs(va[i - 1]) and abs(va[i]) > abs(va[i + 1])
           and abs(va[i]) > 1e-6]
    f_hz, zeta = math.nan, math.nan
    if len(ext) >= 3:
        tpk = tp[idx][ext]
        f_hz = float(1.0 / (2.0 * np.mean(np.diff(tpk))))
        amp = np.abs(va[ext])
        delta = float(np.mean(np.log(amp[:-1] / amp[1:])))   # per half period
        zeta = float(delta / math.sqrt(math.pi ** 2 + delta ** 2))
    op = operating_point(params)
    f_lin, z_lin = spring_mode(params, op)
    ng, dg = plant_tf(params, op)
    gain = float(ng[-1] / dg[-2]) if dg[-1] == 0 else math.nan   # velocity per volt (s -> 0)
    rec = {'step_voltage_v': u_step, 'step_run_s': 2.0, 'time_to_end_stop_s': t_stop,
           'step_mean_velocity_m_s': v_ss, 'step_velocity_per_volt_m_s_v': v_ss / u_step,
           'linear_velocity_per_volt_m_s_v': gain,
           'pulse_voltage_v': pulse_v, 'pulse_duration_s': pulse_s,
           'pulse_final_displacement_m': float(xp[-1, X] - params.x_init),
           'pulse_ringing_frequency_hz': f_hz, 'pulse_ringing_damping': zeta,
           'linear_spring_frequency_hz': f_lin, 'linear_spring_damping': z_lin,
           'open_loop_poles_rad_s': [[float(p.real), float(p.imag)] for p in poles(params, op)]}
    data = {'step_t_s': t, 'step_position_m': y, 'step_velocity_m_s': xs[:, V],
            'pulse_t_s': tp, 'pulse_position_m': xp[:, X] - params.x_init,
            'pulse_velocity_m_s': vp, 'pulse_command_v': np.append(u_p, 0.0)}
    return rec, data


def run_tracking(configs: dict[str, ControllerConfig], params: PlantParams, budget: Budget
              ) -> tuple[dict[str, Any], dict[str, tuple[ClosedLoopResult, list[str]]]]:
    """Section 4: minimum-jerk S-curve (0.1 m in 0.3 s from t = 0.1 s) and a 0.05 m, 1 Hz sine."""
    profiles = {'scurve': (Profile.scurve(0.1, 0.3, time=0.1), budget.scurve_t_end_s),
                'sine': (Profile.sine(0.05, 1.0), budget.sine_t_end_s)}
    rec: dict[str, Any] = {}
    data = {}
    for name, (prof, t_end) in profiles.items():
        res, keys, _ = run_configs(configs, [params], prof, t_end)
        rec[name] = {'profile': prof.to_dict(), 't_end_s': t_end,
                     'trace_file': f'data/tracking_{name}.npz', 'controllers': {
                         key: dict(tracking_metrics(res.t_s, res.setpoint_m[:, i],
                                                    res.position_m[:, i])._asdict())
                         for i, key in enumerate(keys)}}
        data[f'tracking_{name}'] = (res, keys)
    return rec, data


def run_disturbance(configs: dict[str, ControllerConfig], params: PlantParams, budget: Budget,
                 force_range_n: float) -> tuple[dict[str, Any], tuple[ClosedLoopResult,
                                                                      list[str], int]]:
    """Section 5: hold 0.1 m, then a load step of 15 % of ``A (Ps - Patm)`` (nominal, corners)."""
    force = DISTURBANCE_FRACTION * force_range_n
    dist = Disturbance(step_time=budget.dist_time_s, force=force)
    plants = [params] + [p for _, p in corners()]
    names = ['nominal'] + [n for n, _ in corners()]
    res, keys, n_pl = run_configs(configs, plants, Profile.step(0.1), budget.dist_t_end_s,
                           disturbance=dist, record='minimal')
    band = 0.02 * 0.1
    out: dict[str, Any] = {}
    for i, key in enumerate(keys):
        per = []
        for j in range(n_pl):
            b = i * n_pl + j
            per.append(disturbance_recovery(res.t_s, res.setpoint_m[:, b], res.position_m[:, b],
                                            budget.dist_time_s, band))
        corner_rec = [p['recovery_time_s'] for p in per[1:]]
        worst = int(np.argmax(corner_rec))
        out[key] = {**per[0], 'corners_recovery_time_s': spread(corner_rec),
                    'corners_peak_deviation_m': spread([p['peak_deviation_m'] for p in per[1:]]),
                    'corners_residual_error_m': spread([p['residual_error_m']
                                                         for p in per[1:]]),
                    'worst_corner': names[1 + worst]}
    rec = {'force_n': force, 'fraction_of_static_force_range': DISTURBANCE_FRACTION,
           'static_force_range_n': force_range_n, 'step_time_s': budget.dist_time_s,
           't_end_s': budget.dist_t_end_s, 'band_m': band, 'residual_window_s': 0.2,
           'hold_position_m': 0.1, 'trace_file': 'data/disturbance.npz', 'controllers': out}
    return rec, (res, keys, n_pl)


_VAR_METRICS = ('rise_time_s', 'settling_time_s', 'overshoot_pct', 'steady_state_error_m',
                'ise_m2s', 'effort_v2s', 'saturation_share', 'cost_m2s')


def run_variation(configs: dict[str, ControllerConfig], budget: Budget, seed: int,
               weights: CostWeights) -> tuple[dict[str, Any], tuple[ClosedLoopResult,
                                                                    list[str], int]]:
    """Section 6: the 0.1 m step on every Table 1 corner and on seeded random samples."""
    cs = corners()
    samples = sample(budget.n_samples, rng=seed)
    plants = [p for _, p in cs] + samples
    names = [n for n, _ in cs] + [f'sample {i}' for i in range(len(samples))]
    res, keys, n_pl = run_configs(configs, plants, Profile.step(0.1), budget.step_t_end_s,
                           record='minimal')
    n_c = len(cs)
    out: dict[str, Any] = {}
    for i, key in enumerate(keys):
        per: dict[str, list[float]] = {m: [] for m in _VAR_METRICS}
        for j in range(n_pl):
            b = i * n_pl + j
            m = metrics_of(res, b)
            d = m.to_dict()
            d['cost_m2s'] = member_cost(res, b, m, weights)
            for name in _VAR_METRICS:
                per[name].append(d[name])
        jw = int(np.argmax(per['cost_m2s'][:n_c]))
        out[key] = {
            'per_plant': per,
            'spread_all': {m: spread(v) for m, v in per.items()},
            'spread_corners': {m: spread(v[:n_c]) for m, v in per.items()},
            'spread_samples': {m: spread(v[n_c:]) for m, v in per.items()},
            'worst_corner': names[jw],
            'worst_corner_metrics': {m: per[m][jw] for m in _VAR_METRICS},
            'worst_corner_cost_m2s': per['cost_m2s'][jw],
            'max_overshoot_corners_pct': max(per['overshoot_pct'][:n_c]),
            'max_settling_time_corners_s': max(per['settling_time_s'][:n_c]),
            'max_steady_state_error_corners_m': max(per['steady_state_error_m'][:n_c]),
            'failed_plants': int(sum(1 for c in per['cost_m2s'] if c >= weights.failure)),
        }
    # a robust tuning should not lose to the nominal tuning on its own (worst-corner) cost
    beaten = {}
    for key in keys:
        ctype, structure, mode = key.split('_')
        nom = slot_key(ctype, structure, 'nominal')
        if mode == 'worst' and nom in out:
            beaten[key] = bool(out[nom]['worst_corner_cost_m2s']
                               < out[key]['worst_corner_cost_m2s'])
    rec = {'plants': names, 'n_corners': n_c, 'n_samples': len(samples), 'sample_seed': seed,
           'step_m': 0.1, 't_end_s': budget.step_t_end_s, 'controllers': out,
           'robust_beaten_by_nominal': beaten}
    return rec, (res, keys, n_pl)


def run_linear(configs: dict[str, ControllerConfig], nominal: PlantParams,
               limits: MarginLimits | None = None) -> dict[str, Any]:
    """Section 9: linearized loop at nominal, the smallest gain, phase and delay margins over
    the corners (:func:`ca_tuner.scoring.margins.margins_at_plants`) and, per slot,
    ``margin_failures``: what of ``limits`` (default ``MarginLimits()``) its margins at the
    nominal plant and the corners miss (:meth:`MarginLimits.failures`; empty: all met)."""
    lim = MarginLimits() if limits is None else limits
    op = operating_point(nominal)
    out: dict[str, Any] = {'plant_poles_rad_s': [[float(p.real), float(p.imag)]
                                                 for p in poles(nominal, op)],
                           'method': 'slopes of the control surface at e = de = 0, '
                                     'Pade(1) of the half-period ZOH delay', 'controllers': {}}
    cs = corners()
    for key, cfg in configs.items():
        rec = linear_record(cfg, nominal)
        named = margins_at_plants(cfg, [('nominal', nominal), *cs])
        at = [m for _, m in named[1:]]
        rec['corners_min_gain_margin'] = float(min(10.0 ** (m.gain_margin_db / 20.0)
                                                   for m in at))
        rec['corners_min_phase_margin_deg'] = float(min(m.phase_margin_deg for m in at))
        rec['corners_min_delay_margin_s'] = float(min(m.delay_margin_s for m in at))
        rec['corners_unstable'] = sum(not m.closed_loop_stable for m in at)
        rec['margin_failures'] = lim.failures(named)
        out['controllers'][key] = rec
    out['margin_limits'] = lim.to_dict()
    return out


def table5_record(rep: dict[str, Any], order: list[str]) -> dict[str, Any]:
    """The record behind the report's Table 5 (step figures and their spread per slot)."""
    step = rep['steps']['step_100mm']['controllers']
    var = rep['variation']['controllers']
    ours = {}
    for key in order:
        wc = var[key]['worst_corner_metrics']
        ours[key] = {
            'nominal': {'rise_time_s': step[key]['rise_time_s'],
                        'settling_time_s': step[key]['settling_time_s'],
                        'overshoot_pct': step[key]['overshoot_pct']},
            'worst_corner': {'corner': var[key]['worst_corner'],
                             'rise_time_s': wc['rise_time_s'],
                             'settling_time_s': wc['settling_time_s'],
                             'overshoot_pct': wc['overshoot_pct'],
                             'cost_m2s': wc['cost_m2s']}}
    return {'paper': PAPER_TABLE5, 'ours': ours}


def _target(tid: str, description: str, measured: float, threshold: float, cmp: str,
            unit: str) -> dict[str, Any]:
    met = bool(measured <= threshold) if cmp == '<=' else bool(measured < threshold)
    if math.isnan(measured):
        met = False
    return {'id': tid, 'description': description, 'measured': measured,
            'threshold': threshold, 'comparison': cmp, 'unit': unit, 'met': met}


def judge_targets(rep: dict[str, Any]) -> list[dict[str, Any]]:
    """The targets (doc/tuning.md, section 'Evaluation') for the primary controller (IT2-FLC +
    pressure feedback, robust)."""
    key = PRIMARY
    s = rep['steps']['step_100mm']['controllers'][key]
    v = rep['variation']['controllers'][key]
    d = rep['disturbance']['controllers'][key]
    t1 = PRIMARY.replace('it2', 't1')
    w_it2 = rep['variation']['controllers'][key]['worst_corner_cost_m2s']
    w_t1 = rep['variation']['controllers'][t1]['worst_corner_cost_m2s']
    return [
        _target('overshoot_nominal_pct', 'overshoot of the 0.1 m step, nominal plant',
                s['overshoot_pct'], 0.5, '<=', '%'),
        _target('overshoot_every_corner_pct', 'largest overshoot over the 32 Table 1 corners',
                v['max_overshoot_corners_pct'], 1.0, '<=', '%'),
        _target('settling_time_nominal_s', '2 % settling time, nominal plant',
                s['settling_time_s'], 0.12, '<=', 's'),
        _target('settling_time_worst_corner_s', 'largest 2 % settling time over the corners',
                v['max_settling_time_corners_s'], 0.2, '<=', 's'),
        _target('steady_state_error_m', 'steady-state error, nominal plant',
                s['steady_state_error_m'], 5.0e-5, '<', 'm'),
        _target('load_step_recovery_s', 'back inside the 2 % band after the load step, nominal',
                d['recovery_time_s'], 0.2, '<=', 's'),
        _target('it2_minus_t1_worst_corner_cost_m2s',
                'worst-corner cost IT2 minus T1 (both + pressure feedback, robust); < 0: IT2 '
                'beats T1', w_it2 - w_t1, 0.0, '<', 'm^2 s'),
    ]
