"""The Markdown text of the ``evaluate`` report (``report.md``) from the report record."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

from ca_tuner.evaluation.common import (
    PRIMARY,
    PRIMARY_MODE,
    STRUCTURES,
    fmt,
    slot_label,
    to_float,
)

__all__ = ['markdown_report']

# ------------------------------------------------------------------------- markdown
def _table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
    return '\n'.join(lines) + '\n'


def _structure_comparison(rep: dict[str, Any], order: Sequence[str]) -> str:
    """IT2 against T1 and PID, structure for structure: the worst-corner costs (section 6) of
    the robust-tuned slots and IT2's difference to the better of the others [%]."""
    var = rep['variation']['controllers']
    rows = []
    for structure in STRUCTURES:
        keys = {t: f'{t}_{structure}_worst' for t in ('it2', 't1', 'pid')}
        if not all(k in order for k in keys.values()):
            continue
        cost = {t: to_float(var[k]['worst_corner_cost_m2s']) for t, k in keys.items()}
        other = min(cost['t1'], cost['pid'])
        rel = 100.0 * (cost['it2'] - other) / other if other > 0 else math.nan
        rows.append([structure, fmt(cost['it2'], 4), fmt(cost['t1'], 4), fmt(cost['pid'], 4),
                     fmt(rel, 3)])
    if not rows:
        return ''
    robust = [k for k in order if k.endswith('_worst')]
    constrained = set(_constrained(rep)) & set(robust)
    how = ('all tuned with the margin constraints' if constrained == set(robust)
           else 'none tuned with the margin constraints' if not constrained
           else 'tuned with the margin constraints: '
                + ', '.join(f'`{k}`' for k in robust if k in constrained))
    return ('**Structure for structure** (robust-tuned, the same cost and budget for each; '
            f'{how}): worst-corner cost [m^2 s] and IT2 against the better of T1 and PID '
            '(negative: IT2 is better).\n\n'
            + _table(['structure', 'IT2', 'T1', 'PID', 'IT2 vs best other [%]'], rows))


def _constrained(rep: dict[str, Any]) -> list[str]:
    """The slots tuned with the margin constraints in their cost (report order)."""
    return list(rep['cost'].get('margin_constrained', []))


def _margin_text(rep: dict[str, Any], order: Sequence[str]) -> str:
    """Section 2's paragraph on the margin constraints: the limits and which slots had them."""
    ml = rep['cost'].get('margin_limits')
    con = _constrained(rep)
    if not ml or not con:
        why = ('(`--no-margins`)' if rep['cost'].get('margin_slots') == 'none'
               else '(the slots to constrain were loaded with `--from-tuning`)')
        return (f'**Margin constraints off** {why}: no tuning cost of this run carries them '
                '(section 9 shows the margins reached and what each slot misses).\n')
    free = [k for k in order if k not in con]
    which = {'all': 'every slot (`--margins`)',
             'except_paper_nominal': 'every robust-tuned slot and every slot with pressure '
                                     'feedback (the default)'}.get(
        rep['cost'].get('margin_slots', ''), 'the slots listed')
    text = (f'**Margin constraints** in the tuning cost of {len(con)} of {len(order)} slots, '
            f'{which}: a penalty unless the small-signal loop has phase margin >= '
            f'{ml["min_phase_margin_deg"]:g} deg, gain margin >= {ml["min_gain_margin_db"]:g} '
            f'dB and delay margin >= {ml["min_delay_margin_s"] * 1e3:g} ms at the nominal '
            f'plant and all 32 corners, and >= {ml["min_nominal_phase_margin_deg"]:g} deg of '
            'phase margin at the nominal plant (section 9 shows the margins reached and what '
            'each slot misses). Constrained: ' + ', '.join(f'`{k}`' for k in con) + '.')
    if free:
        text += ' Without the constraints: ' + ', '.join(f'`{k}`' for k in free)
        if all(k.endswith('_paper_nominal') for k in free):
            text += (' (the paper\'s own tuning reproduced: its structure on the nominal '
                     'plant, no margin constraint)')
        text += '. `--margins` constrains every slot, `--no-margins` none.'
    return text + '\n'


def _bb_horizon_s(lim: dict[str, Any]) -> float:
    """The simulated horizon [s] of the bang-bang searches (NaN if none ran)."""
    hs = [to_float(s.get('horizon_s')) for s in lim['searches'].values()]
    return hs[0] if hs else math.nan


def _hold_loads(ra: dict[str, Any]) -> str:
    """The load step of the benchmark's hold [N] as text: one figure if every plant set has
    the same, else one per set (``'<a> N (ideal), <b> N (realistic)'``)."""
    loads = {name: fmt(sec.get('hold_load_n')) for name, sec in ra['sets'].items()}
    if len(set(loads.values())) == 1:
        return f'{next(iter(loads.values()))} N'
    return ', '.join(f'{v} N ({name})' for name, v in loads.items())


def markdown_report(rep: dict[str, Any], order: list[str]) -> str:
    """The report text; every figure is read from ``rep`` (the JSON written beside it)."""
    b = rep['budget']
    primary = [k for k in order if k.endswith(PRIMARY_MODE)]
    md: list[str] = []
    add = md.append
    add('# pneu-servo evaluation report\n')
    add(f'Generated {rep["generated_utc"]} by `{" ".join(rep["command"])}` '
        f'({"QUICK smoke-test budgets" if rep["quick"] else "full budgets"}), seed '
        f'{rep["seed"]}, in {rep["wall_time_s"]["total"]:.1f} s wall on '
        f'{rep["machine"]["platform"]}. Every number below comes from this run and is in '
        '`report.json`; the traces behind the step figures are in `data/*.npz`, the tuned '
        'gains in `data/*.yaml` (ROS parameter files for the controller node).\n')
    add('Plant: the corrected nonlinear model of `pneu_plant_sim` (Table 1 nominal, 5 bar abs '
        'supply, +-10 V critical-centre valve, 1 ms control period, RK4). Controllers: '
        '`it2flc_controller` (IT2-FLC, its type-1 counterpart, PID with anti-windup).\n')

    # targets first: the summary
    add('## Targets\n')
    add(f'For `{PRIMARY}` ({slot_label(PRIMARY)}), 0.1 m step from mid-stroke. Judged from the '
        'measured figures of this run.\n')
    rows = []
    for t in rep['targets']:
        rows.append([t['id'], t['description'], f'{t["comparison"]} {fmt(t["threshold"])} '
                     f'{t["unit"]}', f'{fmt(t["measured"], 4)} {t["unit"]}',
                     '**met**' if t['met'] else '**missed**'])
    add(_table(['target', 'what', 'required', 'measured', 'result'], rows))

    # 1
    ol = rep['open_loop']
    add('## 1. Open loop (paper Fig 6)\n')
    add(f'![open loop](open_loop.png)\n\nWithout a controller the axis is an integrator (a '
        f'critical-centre valve passes flow, not pressure, per volt) with the lightly damped '
        f'pneumatic spring on top: a {ol["step_voltage_v"]} V step runs at '
        f'{fmt(ol["step_mean_velocity_m_s"])} m/s ({fmt(ol["step_velocity_per_volt_m_s_v"])} '
        f'm/s per V; linear model {fmt(ol["linear_velocity_per_volt_m_s_v"])}) into the end '
        f'stop after {fmt(ol["time_to_end_stop_s"])} s; a {ol["pulse_voltage_v"]} V, '
        f'{fmt(ol["pulse_duration_s"] * 1e3)} ms pulse leaves the piston '
        f'{fmt(ol["pulse_final_displacement_m"] * 1e3)} mm away, ringing at '
        f'{fmt(ol["pulse_ringing_frequency_hz"])} Hz with damping '
        f'{fmt(ol["pulse_ringing_damping"])} (linear spring mode '
        f'{fmt(ol["linear_spring_frequency_hz"])} Hz, {fmt(ol["linear_spring_damping"])}). '
        'The paper calls its Fig 6 "unstable with high oscillation"; on this model it is '
        'marginally stable (integrator) and oscillatory.\n')

    # 2
    add('## 2. Tuning: CA convergence (Fig 7) and the tuned gains (Table 4)\n')
    w = rep['cost']['weights']
    add(f'Cultural algorithm (Table 3: beta 0.5, alpha 0.3, acceptance 0.35), population '
        f'{b["population"]}, {b["iterations"]} iterations, started from the controller '
        f'defaults, for each of 3 controllers x {len(STRUCTURES)} structures x 2 costs = '
        f'{3 * len(STRUCTURES) * 2} tunings. '
        f'**One cost for all**: `{rep["cost"]["definition"]}` with w_os = {w["overshoot"]} s, '
        f'a_os = {w["overshoot_allow"]} (no overshoot allowance: the paper claims none), '
        f'w_sat = {w["saturation"]} s, w_sse = {w["sse"]} s, failures (end stop, divergence) '
        f'{w["failure"]:g}; tuning episodes {b["tune_t_end_s"]} s, evaluation runs '
        f'{b["step_t_end_s"]} s. *nominal*: the nominal plant; *worst* (robust): the maximum '
        f'over {b["robust_corners"]} of the 32 Table 1 corners'
        f'{" (all)" if b["robust_corners"] >= 32 else " (every 8th: a quick-mode reduction)"}'
        ', its initial population holding the defaults and the nominal-tuned gains. Chosen '
        'because the budget allows both: a robust tuning costs ~1 min here, a nominal one a '
        'few seconds. The robust-tuned controllers are the primary ones in sections 3-9. Decision '
        'variables, structure for structure and the same for every type: Kp, Kd, Ka (paper '
        'structure), + k_pf (pressure feedback, `pf`), + k_pf and Ki (pressure feedback and '
        'integral action, `pfi`: the fuzzy types with the PID\'s integral path). Bounds: '
        '`tune_offline.DEFAULT_BOUNDS` and `TYPE_BOUNDS`.\n')
    add(_margin_text(rep, order))
    add('![convergence](convergence.png)\n')
    rows = []
    con = set(_constrained(rep))
    for key in order:
        t = rep['tuning'][key]
        x = t['x']
        rows.append([f'`{key}`', fmt(x.get('Kp'), 4), fmt(x.get('Kd'), 4),
                     fmt(x.get('Ka'), 4), fmt(x.get('Ki'), 4) if 'Ki' in x else '-',
                     fmt(x.get('k_pf'), 4) if 'k_pf' in x else '0', fmt(t['cost_m2s'], 4),
                     str(t['nfev']), fmt(t['wall_s'], 3),
                     'this run' if t['source'] == 'tuned in this run' else 'loaded',
                     'yes' if key in con else 'no'])
    add(_table(['controller', 'Kp [1/m]', 'Kd [s/m]', 'Ka [V]', 'Ki [1/(m s)]', 'k_pf [V/N]',
                'cost [m^2 s]', 'evals', 'wall [s]', 'source', 'margin constraints'], rows))
    add('Paper Table 4: Kp = 3.999, Kd = 0.629, Ka = 6.899 in its own (unstated) scaling; ours '
        'scale e and de onto the universe [-1, 1] (controller README), so the numbers are not '
        'comparable one to one.\n')

    # 3
    add('## 3. Optimal step (Figs 8, 9)\n')
    for name in rep['steps']:
        add(f'![{name}]({name}.png)\n')
    for name, sec in rep['steps'].items():
        add(f'**{name.replace("_", " ")}** (nominal plant, from mid-stroke, {sec["t_end_s"]} s; '
            f'traces `{sec["trace_file"]}`):\n')
        rows = []
        for key in order:
            m = sec['controllers'][key]
            rows.append([f'`{key}`', fmt(m['rise_time_s'], 3, 1e3),
                         fmt(m['settling_time_s'], 3, 1e3), fmt(m['overshoot_pct']),
                         fmt(m['steady_state_error_m'], 3, 1e3), fmt(m['ise_m2s']),
                         fmt(m['effort_v2s']), fmt(m['saturation_share']),
                         fmt(m['cost_m2s'])])
        add(_table(['controller', 'rise [ms]', '2 % settling [ms]', 'overshoot [%]',
                    'ss error [mm]', 'ISE [m^2 s]', 'effort [V^2 s]', 'sat share',
                    'cost [m^2 s]'], rows))

    # 4
    add('## 4. Trajectory tracking (Fig 10)\n')
    add('![tracking](tracking.png)\n')
    tr = rep['tracking']
    rows = []
    for key in order:
        rows.append([f'`{key}`'] + [fmt(tr[n]['controllers'][key][f], 3, 1e3)
                                    for n in ('scurve', 'sine') for f in ('rms_m', 'peak_m')])
    sc, si = tr['scurve']['profile'], tr['sine']['profile']
    add(f'S-curve: minimum-jerk {sc["size"]} m in {sc["duration"]} s from t = {sc["time"]} s; '
        f'sine: {si["size"]} m amplitude, {si["frequency"]} Hz, from t = 0 (a setpoint velocity '
        'jump at the start). The controllers get no feed-forward.\n')
    add(_table(['controller', 'S-curve RMS [mm]', 'S-curve peak [mm]', 'sine RMS [mm]',
                'sine peak [mm]'], rows))

    # 5
    d = rep['disturbance']
    add('## 5. Disturbance rejection (Figs 11, 12)\n')
    add(f'The paper applies a disturbance of "15 % of the desired input" at t = 7 s without '
        f'saying of what. Its disturbance enters eq (2) as a force (Fd), and a force cannot be '
        f'a percentage of a position setpoint, so we read it as 15 % of the actuator\'s static '
        f'force range, the largest force the piston can hold: A (Ps - Patm) = '
        f'{fmt(d["static_force_range_n"], 4)} N, so Fd = {fmt(d["force_n"], 4)} N '
        f'(opposing extension), i.e. a pressure difference of '
        f'{fmt(d["force_n"] / rep["plant"]["nominal"]["A"] / 1e5)} bar. The axis holds '
        f'0.1 m; the load steps at t = {d["step_time_s"]:g} s'
        f'{"" if d["step_time_s"] == 7.0 else " (quick mode: earlier, same physics)"}; run '
        f'{d["t_end_s"]:g} s. Recovery time: last exit from the 2 % band '
        f'(+-{fmt(d["band_m"] * 1e3)} mm, 2 % of the step) after the load step, 0 if it never '
        f'leaves it; residual error: mean |e| over the last {d["residual_window_s"]} s. '
        'Corners: the same test on the 32 Table 1 corners (max shown).\n')
    add('![disturbance](disturbance.png)\n')
    rows = []
    for key in order:
        c = d['controllers'][key]
        rows.append([f'`{key}`', fmt(c['peak_deviation_m'], 3, 1e3),
                     fmt(c['recovery_time_s'], 3, 1e3), fmt(c['residual_error_m'], 3, 1e3),
                     fmt(c['corners_recovery_time_s']['max'], 3, 1e3),
                     fmt(c['corners_peak_deviation_m']['max'], 3, 1e3)])
    add(_table(['controller', 'peak deviation [mm]', 'recovery [ms]', 'residual [mm]',
                'corners: max recovery [ms]', 'corners: max peak [mm]'], rows))

    # 6
    v = rep['variation']
    add('## 6. Parameter variation (Fig 13)\n')
    add(f'0.1 m step on all {v["n_corners"]} Table 1 corners (M, b, tau_v, Cf via Kf, '
        f'operating position x_init) and {v["n_samples"]} uniform random samples (seed '
        f'{v["sample_seed"]}); min / median / max over all {v["n_corners"] + v["n_samples"]} '
        'plants.\n')
    add('![variation](variation.png)\n')
    rows = []
    for key in order:
        s = v['controllers'][key]['spread_all']

        def mmm(metric: str, scale: float = 1.0, s: Any = s) -> str:
            return ' / '.join(fmt(s[metric][q], 3, scale) for q in ('min', 'median', 'max'))

        rows.append([f'`{key}`', mmm('rise_time_s', 1e3), mmm('settling_time_s', 1e3),
                     mmm('overshoot_pct'), mmm('steady_state_error_m', 1e3), mmm('cost_m2s'),
                     str(v['controllers'][key]['failed_plants'])])
    add(_table(['controller', 'rise [ms]', 'settling [ms]', 'overshoot [%]', 'ss error [mm]',
                'cost [m^2 s]', 'failed'], rows))
    add('(Box plot: a run that has not settled is drawn at the run length. *failed*: end stop, '
        'divergence or a limit cycle larger than half the step.)\n')
    beaten = [k for k, v2 in v['robust_beaten_by_nominal'].items() if v2]
    con = set(_constrained(rep))

    def nominal_of(key: str) -> str:
        return key.rsplit('_', 1)[0] + '_nominal'

    unlike = [k for k in beaten if k in con and nominal_of(k) not in con]
    alike = [k for k in beaten if k not in unlike]
    if alike:
        add('**Tuner shortfall**: the robust tuning of ' + ', '.join(f'`{k}`' for k in alike)
            + ' ended with a higher worst-corner cost than the nominal-tuned controller of the '
            'same type and structure (which is in its initial population): the worst-case '
            'landscape defeated the CA within this budget (ca_tuner README, CA "Known weakness"'
            '), or the evaluation run (longer) differs from the tuning run.\n')
    if unlike:
        add('**Not like for like**: ' + ', '.join(f'`{k}`' for k in unlike)
            + ' (tuned with the margin constraints) has a higher worst-corner cost than its '
            'nominal-tuned counterpart, which was tuned without them: the counterpart\'s gains '
            'are in the robust run\'s initial population but carry the margin penalty there '
            'if they miss a limit (section 9).\n')
    if not beaten:
        add('Every robust tuning has a worst-corner cost at most that of its nominal-tuned '
            'counterpart.\n')

    # 7
    add('## 7. Table 5 side by side\n')
    p = rep['table5']['paper']
    rows = [['paper IT2-FLC', fmt(p['it2_flc']['rise_time_s']),
             f'< {p["it2_flc"]["settling_time_s_below"]}', 'none', 'paper'],
            ['paper IT1-FLC [16]', '-', f'< {p["it1_flc"]["settling_time_s_below"]}', 'yes',
             'paper'],
            ['paper QFT [6, 27]', '{} - {}'.format(*p['qft']['rise_time_s_range']),
             '{} - {}'.format(*p['qft']['settling_time_s_range']), '-', 'paper']]
    for key in order:
        o = rep['table5']['ours'][key]
        for where in ('nominal', 'worst_corner'):
            m = o[where]
            rows.append([f'`{key}`', fmt(m['rise_time_s']), fmt(m['settling_time_s']),
                         fmt(m['overshoot_pct']),
                         'nominal' if where == 'nominal' else f'worst corner `{m["corner"]}`'])
    add(_table(['controller', 'rise time [s]', '2 % settling [s]', 'overshoot [%]', 'plant'],
               rows))
    add('Worst corner: the corner with the highest cost for that controller. The paper\'s '
        'rise time is 10-90 % presumably; its settling band is not stated.\n')

    # 8
    lim = rep['physical_limit']
    add('## 8. The physical limit\n')
    add('Minimum-time zero-overshoot move of the same 0.1 m step on the nominal plant at '
        'saturated voltage: +10 V until t1, -10 V until t2 (with 3 or 4 switches: +10 V until '
        't3, -10 V until t4), then 0 V (closed valve: the piston comes to rest on its trapped '
        'air). scipy differential evolution over the switching durations (then Nelder-Mead) '
        'minimizes the 2 % settling time (the controllers\' metric) subject to zero overshoot, '
        'at 0.1 ms resolution; a sequence is feasible when it never overshoots and settles '
        f'within the {fmt(_bb_horizon_s(lim), 3, 1e3)} ms horizon. The limit is the best '
        'feasible sequence. With only two switches the closed valve leaves the pneumatic '
        'spring charged: the piston rings past the target or springs back short of it (final '
        'error), so that search may find no feasible move at all; it is reported anyway.\n')
    rows = []
    for name, s in lim['searches'].items():
        rows.append([name.replace('_', ' '),
                     ', '.join(f'{x * 1e3:.2f}' for x in s['switching_times_s']),
                     fmt(s['settling_time_s'], 4, 1e3), fmt(s['rise_time_s'], 3, 1e3),
                     fmt(s['overshoot_pct']), fmt(s['final_error_m'], 3, 1e3),
                     fmt(s['final_speed_m_s']), 'yes' if s['feasible'] else 'no',
                     str(s['nfev'])])
    add(_table(['sequence', 'switch times [ms]', '2 % settling [ms]', 'rise [ms]',
                'overshoot [%]', 'final error [mm]', 'final speed [m/s]', 'feasible',
                'simulations'], rows))
    add(f'**Limit: {fmt(lim["limit_settling_time_s"], 4, 1e3)} ms.** Settling time of each '
        'controller (0.1 m, nominal) as a multiple of it:\n')
    step = rep['steps']['step_100mm']['controllers']
    rows = [[f'`{k}`', fmt(step[k]['settling_time_s'], 4, 1e3),
             fmt(lim['settling_time_multiple'][k])] for k in order]
    add(_table(['controller', '2 % settling [ms]', 'x limit'], rows))
    add('![physical limit](physical_limit.png)\n')

    # 9
    lin = rep['linear']
    add('## 9. Linear analysis (paper requirement iv)\n')
    pp = ', '.join(f'{re:.4g}{im:+.4g}j' for re, im in lin['plant_poles_rad_s'])
    add(f'Plant poles (nominal, mid-stroke) [rad/s]: {pp}. The fuzzy controllers are '
        'linearized at the origin by the slopes of their control surface (du/de, du/d(de)), '
        'the pressure feedback through eq (2) (A (P1 - P2) = M x\'\' + b x\'), the 1 ms '
        'zero-order hold as a Pade(1) half-period delay; loop broken at the valve input. DM is '
        'the extra loop delay at which a closed-loop pole reaches the imaginary axis. '
        'Small-signal only: a 0.1 m step drives the fuzzy surfaces far from the origin.\n')
    rows = []
    for key in order:
        c = lin['controllers'][key]
        slow = c['closed_loop_poles_rad_s'][0]
        rows.append([f'`{key}`', fmt(c['du_de_v_per_m'], 4), fmt(c['du_dde_v_s_per_m'], 4),
                     fmt(c['gain_margin_db']), fmt(c['phase_margin_deg']),
                     fmt(c.get('delay_margin_s'), scale=1e3),
                     fmt(c['gain_crossover_rad_s']), f'{slow[0]:.4g}{slow[1]:+.4g}j',
                     'yes' if c['closed_loop_stable'] else 'NO',
                     fmt(20 * math.log10(c['corners_min_gain_margin'])
                          if 0 < to_float(c['corners_min_gain_margin']) < math.inf
                          else c['corners_min_gain_margin']),
                     fmt(c['corners_min_phase_margin_deg']),
                     fmt(c.get('corners_min_delay_margin_s'), scale=1e3),
                     str(c['corners_unstable']),
                     ('yes' if key in con else 'no') + ' / '
                     + ('met' if not c.get('margin_failures') else 'MISSED')])
    add(_table(['controller', 'du/de [V/m]', 'du/dde [V s/m]', 'GM [dB]', 'PM [deg]',
                'DM [ms]', 'w_gc [rad/s]', 'slowest CL pole', 'stable', 'corners min GM [dB]',
                'corners min PM [deg]', 'corners min DM [ms]', 'corners unstable',
                'constrained / limits'], rows))
    lm = lin.get('margin_limits')
    if lm:
        add(f'*Limits* (`MarginLimits()`, judged for every slot whether tuned with them or '
            f'not): PM >= {lm["min_phase_margin_deg"]:g} deg, GM >= '
            f'{lm["min_gain_margin_db"]:g} dB, DM >= {lm["min_delay_margin_s"] * 1e3:g} ms at '
            f'the nominal plant and every corner, nominal PM >= '
            f'{lm["min_nominal_phase_margin_deg"]:g} deg.\n')
        missed = [k for k in order if lin['controllers'][k].get('margin_failures')]
        bad = [k for k in missed if k in con]
        if bad:
            add('**Constraint not met**: ' + '; '.join(
                f'`{k}`: ' + ', '.join(lin['controllers'][k]['margin_failures']) for k in bad)
                + ' (the tuner found no feasible gains within its budget).\n')
        elif con:
            add('Every slot tuned with the margin constraints meets them.\n')
        free = [k for k in missed if k not in con]
        if free:
            add('Unconstrained slots that miss a limit: ' + '; '.join(
                f'`{k}`: ' + ', '.join(lin['controllers'][k]['margin_failures'])
                for k in free) + '.\n')
    add('![bode](bode.png)\n\n![surface](surface.png)\n')
    add('**The price of robustness**: the smallest phase margin over the 32 corners against '
        'the worst 2 % settling time of the 0.1 m step over them (section 6), one point per '
        'tuned controller (filled: tuned robust, open: tuned nominal).\n')
    add('![robustness](robustness.png)\n')
    add(_structure_comparison(rep, order))

    # 10
    ra = rep['real_axis']
    tg = ra['targets']
    add('## 10. The real axis: the move benchmark\n')
    add('The moves a user makes (doc/tuning.md, \'Move benchmark\'): steps of 2 to 200 mm both '
        'ways from three starts, a hold under a ' + _hold_loads(ra) + ' load step (15 % of '
        'A (Ps - Patm)), a 200 mm S-curve; on the '
        'paper\'s plant (*ideal*) and on the `' + ra['preset'] + '` preset of `plant_sim` '
        '(*realistic*: stiction, valve overlap and leakage, unequal flow gains, quantized and '
        'noisy sensors), each with its mass -+30 % and its Table 1 corners. Targets (worst '
        f'over moves and plants): hunting <= {fmt(tg["hunting_pp_max_m"], 3, 1e3)} mm peak to '
        f'peak, steady-state error <= {fmt(tg["steady_state_error_max_m"], 3, 1e3)} mm, '
        f'overshoot <= {fmt(tg["overshoot_max_pct"])} %, 2 % settling of the 100 mm steps <= '
        f'{fmt(tg["settling_100mm_max_s"])} s. Worst / mean over moves and plants.\n')
    for set_name, sec in ra['sets'].items():
        add(f'**{set_name}** ({len(sec["plants"])} plants, {len(sec["moves"])} moves)\n')
        rows = []
        for key in order:
            c = sec['controllers'][key]
            sm = c['summary']

            def wm(metric: str, scale: float = 1.0, sm: Any = sm) -> str:
                return (f'{fmt(sm[metric]["worst"], 3, scale)} / '
                        f'{fmt(sm[metric]["mean"], 3, scale)}')

            rows.append([f'`{key}`', wm('settling_time_s'), wm('overshoot_pct'),
                         wm('steady_state_error_m', 1e3), wm('hunting_pp_m', 1e3),
                         wm('peak_error_m', 1e3), str(c['stuck_moves']),
                         f'{c["targets_met"]} of {len(c["targets"])}'])
        add(_table(['controller', 'settling [s]', 'overshoot [%]', 'ss error [mm]',
                    'hunting [mm]', 'peak error [mm]', 'unsettled runs', 'targets met'], rows))
    add('(*peak error*: after the load step of the hold, or along the track. *Unsettled runs*: '
        'step runs, over moves and plants, that never stay in their band.)\n')
    add('![real axis](real_axis.png)\n')

    # notes
    add('## Budget and wall time\n')
    add(_table(['section', 'wall [s]'], [[k, f'{v2:.1f}'] for k, v2 in
                                         rep['wall_time_s'].items()]))
    add(f'Budgets: `{json.dumps(b)}`.\n')
    add('Primary controllers (figures): ' + ', '.join(f'`{k}`' for k in primary) + '.\n')
    return '\n'.join(md)
