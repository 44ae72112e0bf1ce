"""The ``evaluate`` run: the paper's experiments (section 3, Figs 6-13, Table 5), one report.

``evaluate --out DIR [--quick] [--seed N] [--margins | --no-margins] [--from-tuning DIR ...]``
runs on the nonlinear plant
core (no ROS) and writes ``DIR/report.md`` (with PNG figures), ``DIR/report.json`` (every
number, stable keys, units in the key names) and the recorded traces ``DIR/data/*.npz`` from
which the report's figures and step metrics were computed.

Sections (doc/tuning.md, section 'Evaluation'):

1. open loop (paper Fig 6): voltage step and pulse without a controller;
2. tuning (Fig 7, Table 4): the IT2-FLC, the T1-FLC and a PID, each in the paper's structure
   (``k_pf = 0``) and with pressure feedback (``k_pf`` a decision variable), each tuned by the
   cultural algorithm on the same cost, on the nominal plant and robustly (worst over Table 1
   corners); the robust ones are the report's primary controllers. By default every robust
   slot and every slot with pressure feedback is tuned with the margin constraints
   (``MarginLimits()`` in the cost: phase margin >= 35 deg, gain margin >= 6 dB, delay margin
   >= 3 ms at the nominal plant and every corner, nominal phase margin >= 45 deg); the paper
   structure's nominal slots are tuned as the paper tuned them, without
   (:data:`~ca_tuner.evaluation.common.MARGIN_SLOTS`);
3. step responses 0.1 m (and 0.05, 0.2 m) from mid-stroke: position and control action;
4. tracking of an S-curve and a sine: RMS and peak error;
5. load-force step (15 % of the static force range ``A (Ps - Patm)``): recovery time and
   residual error;
6. parameter variation: all 32 corners and seeded random samples, spread of every metric;
7. Table 5 side by side with the paper's published figures;
8. the physical limit: minimum-time zero-overshoot bang-bang move of the same step;
9. linear analysis: poles, gain, phase and delay margins of the linearized loops, and what
   of the margin limits each slot misses;
10. the real axis: the move benchmark on the paper's plant and on the ``realistic_32mm``
    preset (:mod:`~ca_tuner.evaluation.real_axis`).

The parts: :mod:`~ca_tuner.evaluation.common` (constants, budgets, cost),
:mod:`~ca_tuner.evaluation.experiments` (the sections), :mod:`~ca_tuner.evaluation.analysis`
(limits, linear analysis), :mod:`~ca_tuner.evaluation.real_axis` (section 10),
:mod:`~ca_tuner.evaluation.figures` and
:mod:`~ca_tuner.evaluation.markdown`; this module runs them in order and writes the outputs. The
command line is :mod:`ca_tuner.cli.evaluate`.

Every number in the report comes from the run that writes it; the targets are
judged from the measured figures (section "Targets").
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ca_tuner.errors import TunerError
from ca_tuner.evaluation.common import (
    BB_SWITCHES,
    CONTROLLER_TYPES,
    PRIMARY,
    PRIMARY_MODE,
    REPORT_VERSION,
    STEP_SIZES_M,
    STRUCTURES,
    TUNING_MODES,
    Budget,
    cost_weights,
    json_clean,
    margin_constrained,
    margin_slots,
    member_cost,
    metrics_of,
    run_configs,
    slot_key,
    slot_label,
)
from ca_tuner.evaluation.experiments import (
    Tuned,
    judge_targets,
    load_tuning,
    run_disturbance,
    run_linear,
    run_open_loop,
    run_tracking,
    run_variation,
    table5_record,
    tune_slot,
)
from ca_tuner.evaluation.figures import write_figures
from ca_tuner.evaluation.markdown import markdown_report
from ca_tuner.evaluation.real_axis import run_real_axis
from ca_tuner.scoring.floor import bang_bang_limit
from ca_tuner.scoring.margins import MarginLimits
from ca_tuner.scoring.profile import Profile
from ca_tuner.tuning.offline import write_params_yaml
from pneu_plant_sim.params import PlantParams

__all__ = ['run_evaluation']

# ---------------------------------------------------------------------------- the run
def run_evaluation(out: Path, *, quick: bool = False, seed: int = 0,
                   from_tuning: Sequence[str | Path] = (), progress: bool = True,
                   command: Sequence[str] = ('evaluate',),
                   margins: bool | str = 'except_paper_nominal') -> None:
    """Run every section and write ``out/report.md``, ``out/report.json``, ``out/data``.

    Parameters
    ----------
    out : Path
        Output folder (created).
    quick : bool
        :meth:`Budget.quick` instead of :meth:`Budget.full`.
    seed : int
        Base seed of the tunings, the random plant samples and the bang-bang searches.
    from_tuning : sequence of path
        ``tune_offline`` output folders whose gains fill their slots instead of tuning them.
    progress : bool
        Progress lines on stderr.
    command : sequence of str
        The command line recorded in the report.
    margins : bool or str
        Which slots are tuned with the margin constraints ``MarginLimits()`` in their cost
        (gain, phase and delay margins at the nominal plant and the 32 corners; doc/tuning.md,
        'Margins and margin constraints'), one of
        :data:`~ca_tuner.evaluation.common.MARGIN_SLOTS`: ``'except_paper_nominal'`` (default:
        every slot but the paper structure's nominal ones), ``'all'`` (or ``True``), ``'none'``
        (or ``False``). Slots read with ``from_tuning`` keep their gains.

    Raises
    ------
    TunerError
        ``out`` cannot be created, a ``from_tuning`` folder is unusable or ``margins`` is not
        one of the choices.
    """
    slots = margin_slots(margins)
    t_start = time.perf_counter()
    try:
        (out / 'data').mkdir(parents=True, exist_ok=True)
    except OSError as err:
        msg = f'cannot create --out {str(out)!r}: {err}'
        raise TunerError(msg) from err

    def log(msg: str) -> None:
        if progress:
            print(msg, file=sys.stderr, flush=True)

    budget = Budget.quick() if quick else Budget.full()
    weights = cost_weights()
    limits = MarginLimits()
    loaded = [load_tuning(Path(d)) for d in from_tuning]
    walls: dict[str, float] = {}
    rep: dict[str, Any] = {
        'version': REPORT_VERSION, 'command': list(command), 'quick': bool(quick),
        'seed': int(seed),
        'generated_utc': _dt.datetime.now(_dt.UTC).isoformat(timespec='seconds'),
        'machine': {'python': platform.python_version(), 'platform': platform.platform(),
                    'processor': platform.processor() or platform.machine()},
        'budget': budget.to_dict(), 'cost': {
            'weights': weights.to_dict(),
            'definition': 'J = ISE + S^2 (w_os max(0, OS/100 - a_os) + w_sat sat_share + '
                          'w_sse sse/|S|) [m^2 s] (ca_tuner.scoring.cost.trajectory_cost), '
                          '0.1 m step at t = 0 from each plant\'s x_init',
            'tuning_run_s': budget.tune_t_end_s, 'evaluation_run_s': budget.step_t_end_s,
            'margin_limits': None if slots == 'none' else limits.to_dict(),
            'margin_slots': slots},
        'primary_mode': PRIMARY_MODE, 'primary_controller': PRIMARY,
    }
    nominal = PlantParams.nominal()
    force_range = nominal.A * (nominal.Ps - nominal.Patm)
    rep['plant'] = {'nominal': nominal.as_dict(), 'static_force_range_n': force_range}

    # 1 -------------------------------------------------------------- open loop (Fig 6)
    t0 = time.perf_counter()
    rep['open_loop'], ol_data = run_open_loop(nominal)
    # numpy's stub matches **kwds against its allow_pickle: bool keyword
    np.savez_compressed(out / 'data' / 'open_loop.npz', **ol_data)  # type: ignore[arg-type]
    walls['open_loop'] = time.perf_counter() - t0

    # 2 -------------------------------------------------------------------- tuning
    t0 = time.perf_counter()
    tuned: dict[str, Tuned] = {t.key: t for t in loaded}
    k = 0
    for mode in TUNING_MODES:
        for structure in STRUCTURES:
            for ctype in CONTROLLER_TYPES:
                key = slot_key(ctype, structure, mode)
                k += 1
                if key not in tuned:
                    warm = None
                    if mode != 'nominal' and slot_key(ctype, structure, 'nominal') in tuned:
                        warm = tuned[slot_key(ctype, structure, 'nominal')].config
                    tuned[key] = tune_slot(ctype, structure, mode, budget, seed + k, weights,
                                           log, warm,
                                           limits if margin_constrained(structure, mode, slots)
                                           else None)
    order = [slot_key(c, s, m) for m in TUNING_MODES for s in STRUCTURES for c in CONTROLLER_TYPES]
    configs = {key: tuned[key].config for key in order}
    rep['controllers'] = order
    rep['tuning'] = {key: tuned[key].record for key in order}
    # the slots whose tuning cost carried the margin limits (loaded slots: their own cost)
    rep['cost']['margin_constrained'] = [key for key in order
                                         if tuned[key].record.get('margin_limits') is not None]
    for key in order:
        write_params_yaml(out / 'data' / f'{key}.yaml', configs[key],
                          comment=f'evaluate: {slot_label(key)}')
    walls['tuning'] = time.perf_counter() - t0

    # 3 ------------------------------------------------------------------- steps
    t0 = time.perf_counter()
    rep['steps'] = {}
    step_data: dict[str, Any] = {}
    for size in STEP_SIZES_M:
        res, keys, _ = run_configs(configs, [nominal], Profile.step(size), budget.step_t_end_s)
        name = f'step_{round(size * 1000)}mm'
        sec = {}
        for i, key in enumerate(keys):
            m = metrics_of(res, i)
            sec[key] = {**m.to_dict(), 'cost_m2s': member_cost(res, i, m, weights),
                        'hit_stop': bool(res.hit_stop[i])}
        rep['steps'][name] = {'size_m': size, 't_end_s': budget.step_t_end_s,
                              'trace_file': f'data/{name}.npz', 'controllers': sec}
        assert res.pressure_1_pa is not None and res.pressure_2_pa is not None  # record 'full'
        np.savez_compressed(out / 'data' / f'{name}.npz', controllers=np.array(keys),
                            t_s=res.t_s, setpoint_m=res.setpoint_m, position_m=res.position_m,
                            command_v=res.command_v, saturated=res.saturated,
                            pressure_1_pa=res.pressure_1_pa, pressure_2_pa=res.pressure_2_pa)
        step_data[name] = (res, keys)
    walls['steps'] = time.perf_counter() - t0

    # 4 ---------------------------------------------------------------- tracking
    t0 = time.perf_counter()
    rep['tracking'], tr_data = run_tracking(configs, nominal, budget)
    for name, (res, keys) in tr_data.items():
        np.savez_compressed(out / 'data' / f'{name}.npz', controllers=np.array(keys),
                            t_s=res.t_s, setpoint_m=res.setpoint_m, position_m=res.position_m,
                            command_v=res.command_v)
    walls['tracking'] = time.perf_counter() - t0

    # 5 ------------------------------------------------------------- disturbance
    t0 = time.perf_counter()
    rep['disturbance'], dist_res = run_disturbance(configs, nominal, budget, force_range)
    res, keys, n_pl = dist_res
    cols = [i * n_pl for i in range(len(keys))]
    np.savez_compressed(out / 'data' / 'disturbance.npz', controllers=np.array(keys),
                        t_s=res.t_s, setpoint_m=res.setpoint_m[:, cols],
                        position_m=res.position_m[:, cols], command_v=res.command_v[:, cols])
    walls['disturbance'] = time.perf_counter() - t0

    # 6 --------------------------------------------------------- parameter variation
    t0 = time.perf_counter()
    rep['variation'], var_res = run_variation(configs, budget, seed, weights)
    walls['variation'] = time.perf_counter() - t0
    log(f'evaluate: sections 3-6 done ({time.perf_counter() - t_start:.1f} s so far)')

    # 8 ----------------------------------------------------------- physical limit
    t0 = time.perf_counter()
    lim = {}
    bb_traces = {}
    for n_sw in BB_SWITCHES:
        r = bang_bang_limit(nominal, 0.1, n_switch=n_sw, horizon_s=budget.bb_horizon_s,
                            maxiter=budget.bb_maxiter, seed=seed)
        bb_traces[n_sw] = {k2: r.pop(k2) for k2 in ('t_s', 'position_m', 'command_v')}
        lim[f'switches_{n_sw}'] = r
    feas = [v for v in lim.values() if v['feasible']]
    best_lim = min(feas, key=lambda v: v['settling_time_s']) if feas else None
    t_lim = best_lim['settling_time_s'] if best_lim else math.nan
    step100 = rep['steps']['step_100mm']['controllers']
    lim_rec: dict[str, Any] = {
        'step_m': 0.1, 'plant': 'nominal', 'searches': lim,
        'limit_settling_time_s': t_lim,
        'limit_n_switch': best_lim['n_switch'] if best_lim else None,
        'settling_time_multiple': {
            key: (step100[key]['settling_time_s'] / t_lim if math.isfinite(t_lim) and t_lim > 0
                  else math.nan) for key in order}}
    rep['physical_limit'] = lim_rec
    np.savez_compressed(out / 'data' / 'bang_bang.npz',
                        **{f'{k2}_{n}': v for n, d in bb_traces.items() for k2, v in d.items()})
    walls['physical_limit'] = time.perf_counter() - t0
    log(f'evaluate: physical limit {t_lim:.4g} s')

    # 9 ----------------------------------------------------------------- linear
    t0 = time.perf_counter()
    rep['linear'] = run_linear(configs, nominal, limits)
    walls['linear'] = time.perf_counter() - t0

    # 10 -------------------------------------------------------------- real axis
    t0 = time.perf_counter()
    rep['real_axis'] = run_real_axis(configs, quick=quick, seed=seed)
    walls['real_axis'] = time.perf_counter() - t0
    log(f'evaluate: real axis (move benchmark) {walls["real_axis"]:.1f} s')

    # 7 ------------------------------------------------------------------ Table 5
    rep['table5'] = table5_record(rep, order)
    rep['targets'] = judge_targets(rep)

    # figures and report
    t0 = time.perf_counter()
    figs = write_figures(out, rep, order, step_data, tr_data, dist_res, var_res, ol_data,
                    bb_traces, configs, nominal)
    rep['figures'] = figs
    walls['figures'] = time.perf_counter() - t0
    walls['total'] = time.perf_counter() - t_start
    rep['wall_time_s'] = walls
    (out / 'report.json').write_text(json.dumps(json_clean(rep), indent=1), encoding='utf-8')
    (out / 'report.md').write_text(markdown_report(rep, order), encoding='utf-8')
    log(f'evaluate: wrote {out / "report.md"} in {walls["total"]:.1f} s')
